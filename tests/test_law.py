"""Law (41) kernel against an independent per-UAV numpy implementation of algorithm.md 2.5-2.7 / Part 6."""

import math

import numpy as np
import pytest

from swarm import kernels as kn
from swarm import ufuncs as uf
from swarm.law import DIAG_C1, DIAG_C2, DIAG_INB, DIAG_P, N_DIAG, law41_kernel, pack_law_params
from swarm.ltm import ltm_eval
from swarm.neighbors import nearest_distances, neighbor_lists_py
from swarm.params import LawParams
from swarm.structure import build_structure, member_lists


def _reference_u(i, q, p, hdg, group, failed, slot, ml, obs, qr, pr, prm: LawParams):
    """Straightforward evaluation of the resolved law for UAV i (no compiled code)."""
    eps = prm.eps
    n = q.shape[0]
    others = [j for j in range(n) if j != i]
    # LTM occluders: all aircraft (disks r_uav) and obstacle circles within R_LTM
    occ_p = [q[j] for j in others] + [o[:2] for o in obs]
    occ_r = [prm.r_uav] * len(others) + [o[2] for o in obs]
    _, _, pprime, inb = ltm_eval(q[i], hdg[i], np.array(occ_p).reshape(-1, 2), np.array(occ_r),
                                 r_ltm=prm.r_ltm, frame=prm.ltm_frame, mode=prm.ltm_mode)
    dists = [np.linalg.norm(q[i] - q[j]) for j in others if group[j] != group[i] or failed[j]]
    dists += [np.linalg.norm(q[i] - o[:2]) - o[2] for o in obs]
    dmin = min([prm.r_ltm] + [max(d, 0.0) for d in dists if d < prm.r_ltm])
    lam = math.exp((prm.delta_b if inb else prm.delta_m) * dmin)
    pp = pprime * lam
    c1 = 1 + prm.tau1 * pp
    c2 = 1 + prm.tau2 / max(pp, prm.p_min)
    u = np.zeros(2)
    ra_s = uf.sigma_norm(prm.r_alpha, eps)
    for e in range(ml.ptr[i], ml.ptr[i + 1]):
        j = ml.idx[e]
        z = q[i] - q[j]
        s = kn.sigma_norm_vec(z, eps)
        if ml.pot[e]:
            u -= c1 * uf.bump(s / ra_s, prm.eta) * uf.w1(s, uf.sigma_norm(ml.d[e], eps), kn.w1_mode_code(prm.w1_mode),
                                                         prm.kappa) * kn.sigma_grad(z, eps)
        u += ml.adj[e] * (p[j] - p[i])

    obs_push = np.zeros(2)

    def push(z, dist_eff, gain, cut):
        s = max(uf.sigma_norm(max(dist_eff, 0.0), eps), prm.s_floor)
        de = uf.sigma_norm_inverse(s, eps)
        zeff = z / np.linalg.norm(z) * de
        return -gain * uf.psi_o_grad_scale(s, uf.sigma_norm(cut, eps)) * kn.sigma_grad(zeff, eps)

    for j in others:
        mate = group[j] == group[i] and not failed[j]
        z_gw = q[i] - q[j]
        if prm.give_way_gain > 0 and not mate and np.linalg.norm(z_gw) < prm.give_way_radius:
            w = p[j] - pr
            wn = np.linalg.norm(w)
            if wn > prm.give_way_speed:
                w = w / wn
                along = z_gw @ w
                if along > -0.5:
                    perp = z_gw - along * w
                    if np.linalg.norm(perp) < 1e-6:
                        perp = np.array([-w[1], w[0]])
                    gain = prm.give_way_gain * min(1.0, wn / 0.4) * uf.bump(np.linalg.norm(z_gw) / prm.give_way_radius,
                                                                           0.5)
                    u += gain * perp / np.linalg.norm(perp)
        if mate and not prm.all_aircraft_obstacles:
            continue
        z0 = q[i] - q[j]
        rv = p[i] - p[j]
        th = prm.lookahead_tau
        if prm.lookahead_mode == "cpa" and rv @ rv > 1e-12:
            th = float(np.clip(-(z0 @ rv) / (rv @ rv), 0.0, prm.lookahead_tau))
        z1 = z0 + th * rv
        z = z1 if np.linalg.norm(z1) < np.linalg.norm(z0) else z0
        limit = min(prm.mate_radius, prm.r_o) if mate else prm.r_o
        if np.linalg.norm(z) >= limit:
            continue
        m = prm.body_margin_uav
        f = push(z, np.linalg.norm(z) - m, prm.aircraft_gain or c2, limit - m)
        u += f
        obs_push += f
        d0 = np.linalg.norm(z0)
        if d0 < limit:
            closing = -(z0 @ rv) / d0
            if closing > 0:
                u += prm.k_app * closing * z0 / d0
    for cx, cy, rr in obs:
        c = np.array([cx, cy])
        v0 = q[i] - c
        th = prm.lookahead_tau
        if prm.lookahead_mode == "cpa":
            th = float(np.clip(-(v0 @ p[i]) / (p[i] @ p[i]), 0.0, prm.lookahead_tau))
        v1 = q[i] + th * p[i] - c
        d0 = np.linalg.norm(v0) - rr
        d1 = np.linalg.norm(v1) - rr
        v, d = (v1, d1) if d1 < d0 else (v0, d0)
        if d >= prm.r_o:
            continue
        f = push(v, d - prm.body_margin_obstacle, c2, prm.r_o - prm.body_margin_obstacle)
        u += f
        obs_push += f
        if d0 < prm.r_o:
            closing = -(v0 @ p[i]) / np.linalg.norm(v0)
            if closing > 0:
                u += prm.k_app * closing * v0 / np.linalg.norm(v0)
    qhat = q[i] - qr - slot[i]
    fade = 1.0
    if math.isfinite(prm.slot_gain_radius):
        fade = max(0.0, 1.0 - float(qhat @ qhat) / prm.slot_gain_radius**2) ** 2
    g = kn.psi_r_grad(qhat, eps) + prm.slot_gain * fade * qhat
    gn = np.linalg.norm(g)
    if gn > prm.u_r_max:
        g = g * (prm.u_r_max / gn)
    u -= g
    pull = -g
    if prm.slide_gain > 0 and qhat @ qhat > prm.slide_error**2 and np.linalg.norm(pull) > 0:
        pn = np.linalg.norm(pull)
        opp = -(obs_push @ pull) / pn
        if opp > 0:
            left = np.array([-pull[1], pull[0]]) / pn
            side = -1.0 if obs_push @ left < 0 else 1.0
            u += side * prm.slide_gain * min(opp, pn) * left
    u -= prm.c4 * (p[i] - pr)
    return u, pp, c1, c2, inb


def _scenario(seed, jitter, with_obstacle):
    s = build_structure((3, 3), (3, 3), 1.5, 1.5)  # 2 groups
    rng = np.random.default_rng(seed)
    q = s.slot + rng.uniform(-jitter, jitter, s.slot.shape)
    hdg = rng.uniform(-math.pi, math.pi, s.n_uav)
    v = rng.uniform(0.2, 1.0, s.n_uav)
    p = v[:, None] * np.c_[np.cos(hdg), np.sin(hdg)]
    obs = np.array([[2.0, 5.5, 0.8]]) if with_obstacle else np.zeros((0, 3))
    return s, q, p, hdg, obs


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("params", [
    LawParams(),
    LawParams(aircraft_gain=0.0, all_aircraft_obstacles=True),
    LawParams(w1_mode="plus", u_r_max=math.inf, lookahead_tau=0.0, k_app=0.0, all_aircraft_obstacles=False,
              aircraft_gain=0.0),
    LawParams(w1_mode="literal", body_margin_uav=0.2, mate_radius=0.8),
    LawParams(body_margin_uav=0.4, body_margin_obstacle=0.2, aircraft_gain=0.0),
    LawParams(lookahead_mode="cpa"),
    LawParams(slide_gain=1.5, slide_error=0.3, aircraft_gain=0.0),
    LawParams(give_way_gain=1.0, give_way_radius=3.0, give_way_speed=0.05),
    LawParams(slot_gain=0.3, w1_mode="hybrid"),
    LawParams(slot_gain=0.1, u_r_max=math.inf),
    LawParams(slot_gain=0.5, slot_gain_radius=0.4),
])
def test_kernel_matches_reference(seed, params):
    s, q, p, hdg, obs = _scenario(seed, 0.6, seed % 2 == 0)
    n = s.n_uav
    failed = np.zeros(n, dtype=bool)
    ml = member_lists(s, params.d_mode, params.d_single, params.neighbour_set, params.r_alpha)
    mem_ds = uf.sigma_norm(ml.d, params.eps)
    ptr, idx = neighbor_lists_py(q, params.search_radius(1.0) + 5.0)
    qr = np.array([0.1, -0.2])
    pr = np.array([0.24, 0.32])
    u = np.zeros((n, 2))
    diag = np.zeros((n, N_DIAG))
    law41_kernel(np.arange(n), q, p, hdg, s.group, failed, np.ones(n, dtype=bool), s.slot, ml.ptr, ml.idx,
                 ml.adj, ml.pot, mem_ds, ptr, idx, np.ascontiguousarray(obs[:, :2]), np.ascontiguousarray(obs[:, 2]),
                 qr, pr, pack_law_params(params), u, diag)
    for i in range(n):
        ref, pp, c1, c2, inb = _reference_u(i, q, p, hdg, s.group, failed, s.slot, ml, obs, qr, pr, params)
        assert diag[i, DIAG_INB] == float(inb)
        assert diag[i, DIAG_P] == pytest.approx(pp, rel=1e-9)
        assert diag[i, DIAG_C1] == pytest.approx(c1, rel=1e-9)
        assert diag[i, DIAG_C2] == pytest.approx(c2, rel=1e-9)
        np.testing.assert_allclose(u[i], ref, rtol=1e-7, atol=1e-9)


def test_ideal_formation_is_an_equilibrium():
    # at the slots, moving with p^r: no alpha, structure or damping force, no obstacle in range
    s = build_structure((3, 3, 3, 3), (3, 3), 1.5, 1.5)
    prm = LawParams()
    n = s.n_uav
    qr = np.array([5.0, 7.0])
    pr = np.array([0.24, 0.32])
    q = qr + s.slot
    p = np.tile(pr, (n, 1))
    hdg = np.full(n, math.atan2(pr[1], pr[0]))
    ml = member_lists(s)
    ptr, idx = neighbor_lists_py(q, prm.search_radius(1.0))
    u = np.ones((n, 2))
    diag = np.zeros((n, N_DIAG))
    law41_kernel(np.arange(n), q, p, hdg, s.group, np.zeros(n, dtype=bool), np.ones(n, dtype=bool), s.slot,
                 ml.ptr, ml.idx, ml.adj, ml.pot, uf.sigma_norm(ml.d, prm.eps), ptr, idx, np.zeros((0, 2)), np.zeros(0),
                 qr, pr, pack_law_params(prm), u, diag)
    np.testing.assert_allclose(u, 0.0, atol=1e-12)


def test_consensus_sign_flag():
    prm_lit = LawParams(consensus_sign=-1)
    assert pack_law_params(prm_lit)[19] == -1.0
    with pytest.raises(ValueError):
        LawParams(consensus_sign=2)


@pytest.mark.parametrize("layout", ["uniform", "clusters", "flat", "duplicates", "outlier"])
def test_nearest_distances_are_the_brute_force_ones(layout: str) -> None:
    """The station's separation check (``nearest_distances``, a grid of rings) against all pairs, on layouts that
    stress its grid: clustered groups far apart, a degenerate flat box, repeated points, one far outlier."""
    rng = np.random.default_rng(len(layout))
    for n in (2, 3, 17, 360, 1000):
        if layout == "uniform":
            p = rng.uniform(-100.0, 100.0, (n, 2))
        elif layout == "clusters":
            p = rng.uniform(-1e4, 1e4, (n, 2)).round(-3) + rng.normal(0.0, 1.0, (n, 2))
        elif layout == "flat":
            p = rng.uniform(0.0, 1.0, (n, 2)) * [1e5, 1e-3]
        elif layout == "duplicates":
            p = rng.integers(0, 3, (n, 2)).astype(float)
        else:
            p = rng.uniform(-10.0, 10.0, (n, 2))
            p[0] = (1e6, -1e6)
        act = rng.random(n) < 0.8
        act[:2] = True
        ref = np.full(n, np.inf)
        ii = np.flatnonzero(act)
        d = np.hypot(p[ii, None, 0] - p[None, ii, 0], p[ii, None, 1] - p[None, ii, 1])
        np.fill_diagonal(d, np.inf)
        ref[ii] = d.min(axis=1)
        assert np.array_equal(nearest_distances(p, act), ref)
    assert np.array_equal(nearest_distances(np.zeros((1, 2))), [np.inf])
