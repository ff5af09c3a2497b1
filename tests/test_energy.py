"""Energy (51), C-free (swarm/energy.py): quadrature table, closed forms, ideal formation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from swarm.energy import energy_series, energy_terms, pair_list, phi_alpha_table, phi_o, w2
from swarm.kernels import w1_mode_code
from swarm.params import LawParams, sigma_norm_scalar
from swarm.structure import build_structure, member_lists
from swarm.ufuncs import bump, psi_alpha_unit, psi_o, w1

LAW = LawParams()
D_S = np.array([sigma_norm_scalar(d, LAW.eps) for d in (1.5, 2.1213, 3.0, 3.3541, 4.2426)])


def test_phi_alpha_table_matches_closed_form_for_plus() -> None:
    tab = phi_alpha_table(D_S, LAW.r_alpha_s, LAW.eta, "plus", LAW.kappa)
    s_rho1 = LAW.eta * LAW.r_alpha_s  # rho = 1 below this
    # the closed form needs the whole interval [d_s, s] inside the rho = 1 region: true for
    # every pair up to 3.35 m, not for the 4.24 m corner-to-corner pair
    inside = D_S[D_S <= s_rho1]
    assert inside.size == 4
    for d in inside:
        s = np.linspace(0.0, s_rho1, 57)
        got = tab.evaluate(s, np.full(s.shape, int(tab.index_of(np.array([d]))[0])))
        assert np.allclose(got, psi_alpha_unit(s, d), atol=1e-6)


@pytest.mark.parametrize("mode", ["plus", "hybrid", "literal"])
def test_phi_alpha_derivative_is_rho_w1(mode: str) -> None:
    tab = phi_alpha_table(D_S, LAW.r_alpha_s, LAW.eta, mode, LAW.kappa)
    row = 0
    d = tab.d_s[row]
    s = np.linspace(0.3, LAW.r_alpha_s - 0.3, 200)
    h = 1e-3
    num = (tab.evaluate(s + h, np.full(s.shape, row)) - tab.evaluate(s - h, np.full(s.shape, row))) / (2 * h)
    ref = bump(s / LAW.r_alpha_s, LAW.eta) * w1(s, d, w1_mode_code(mode), LAW.kappa)
    # kinks of the clamped literal w1 make the central difference locally less exact
    assert np.allclose(num, ref, atol=5e-3 if mode == "plus" else 5e-2)
    assert tab.evaluate(np.array([d]), np.array([row]))[0] == pytest.approx(0.0, abs=1e-9)
    # constant beyond r_alpha (property 1)
    far = tab.evaluate(np.array([LAW.r_alpha_s, LAW.r_alpha_s + 5.0]), np.array([row, row]))
    assert far[0] == pytest.approx(far[1])


def test_phi_alpha_table_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        phi_alpha_table(D_S, -1.0, LAW.eta, "plus", LAW.kappa)
    with pytest.raises(ValueError):
        phi_alpha_table(np.array([100.0]), LAW.r_alpha_s, LAW.eta, "plus", LAW.kappa)
    with pytest.raises(ValueError):
        phi_alpha_table(D_S, LAW.r_alpha_s, LAW.eta, "nope", LAW.kappa)


@pytest.mark.parametrize("s", [0.05, 0.2, 0.5, 0.69])
def test_phi_o_closed_form_is_integral_of_w2(s: float) -> None:
    r = LAW.r_o_s
    integral, _ = quad(lambda x: float(w2(np.array(x), r)), r, s)
    assert float(phi_o(np.array(s), r)) == pytest.approx(integral, rel=1e-8)
    assert float(phi_o(np.array(s), r)) == pytest.approx(float(psi_o(s, r)), rel=1e-12)


def test_phi_o_is_zero_outside_range() -> None:
    r = LAW.r_o_s
    assert np.all(phi_o(np.array([r, r + 0.1, 5.0]), r) == 0.0)


def _ideal(t_n: int = 3) -> dict[str, np.ndarray]:
    s = build_structure((3, 3), (3, 3), 1.5, 1.5)
    t = np.arange(t_n, dtype=float)
    pr = np.array([0.24, 0.32])
    qr = np.array([1.0, -2.0])[None, :] + pr[None, :] * t[:, None]
    pos = qr[:, None, :] + s.slot[None, :, :]
    vel = np.broadcast_to(pr, pos.shape).copy()
    n = s.n_uav
    return {"structure": s, "t": t, "pr": pr, "qr": qr, "pos": pos, "vel": vel,
            "alive": np.ones((t_n, n), dtype=bool), "failed": np.zeros((t_n, n), dtype=bool)}


def test_energy_terms_vanish_at_ideal_formation() -> None:
    d = _ideal()
    s = d["structure"]
    ml = member_lists(s, "pair", 1.5, "all", LAW.r_alpha)
    es = energy_series(d["t"], d["pos"], d["vel"], d["qr"], d["pr"], d["alive"], d["failed"], s.group, s.slot, ml,
                       np.zeros((0, 3)), LAW)
    assert es.t.size == 3
    for arr in (es.j_alpha, es.j_o, es.j_r, es.k, es.l):
        assert np.allclose(arr, 0.0, atol=1e-9)


def test_energy_terms_positive_when_perturbed() -> None:
    d = _ideal(1)
    s = d["structure"]
    ml = member_lists(s, "pair", 1.5, "all", LAW.r_alpha)
    pairs = pair_list(ml, LAW.eps)
    tab = phi_alpha_table(pairs[2], LAW.r_alpha_s, LAW.eta, LAW.w1_mode, LAW.kappa)
    pos = d["pos"][0].copy()
    vel = d["vel"][0].copy()
    pos[0] += [0.4, 0.0]
    vel[3] += [0.1, 0.0]
    counted = np.ones(s.n_uav, dtype=bool)
    obstacles = np.array([[pos[5, 0] + 1.0, pos[5, 1], 0.5]])  # surface 0.5 m from UAV 5
    c1 = np.full(s.n_uav, 2.0)
    ja, jo, jr, k, jac, joc = energy_terms(pos, vel, d["qr"][0], d["pr"], counted, counted, s.group, s.slot, pairs,
                                           tab, obstacles, LAW, c1=c1, c2=np.ones(s.n_uav))
    assert ja > 0 and jo > 0 and jr > 0
    assert k == pytest.approx(0.5 * 0.1**2)
    assert jac == pytest.approx(2.0 * ja) and joc == pytest.approx(jo)
    # only one qhat is non-zero: J_r = 0.5 ||qhat||_s^2
    assert jr == pytest.approx(0.5 * sigma_norm_scalar(0.4, LAW.eps) ** 2)
    # obstacle term: UAV 5 at surface distance 0.5 m (other-group UAVs are > r_o away)
    assert jo == pytest.approx(float(phi_o(np.array(sigma_norm_scalar(0.5, LAW.eps)), LAW.r_o_s)))


def test_broken_down_uavs_are_not_summed() -> None:
    d = _ideal(1)
    s = d["structure"]
    ml = member_lists(s, "pair", 1.5, "all", LAW.r_alpha)
    pos = d["pos"].copy()
    pos[0, 0] += [3.0, 3.0]
    failed = d["failed"].copy()
    failed[0, 0] = True
    es = energy_series(d["t"], pos, d["vel"], d["qr"], d["pr"], d["alive"], failed, s.group, s.slot, ml,
                       np.zeros((0, 3)), LAW)
    assert es.j_r[0] == pytest.approx(0.0, abs=1e-12) and es.j_alpha[0] == pytest.approx(0.0, abs=1e-9)
