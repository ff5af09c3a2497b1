"""Table I indicators (swarm/metrics.py) against hand-built arrays with known answers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from swarm.metrics import (
    MetricInput,
    Tolerances,
    centroid_curvature,
    commanded_curvature,
    convergence_time,
    count_same_speed,
    curvature_stats,
    final_speeds,
    format_improvement,
    improvement,
    mean_path_length,
    obstacle_contact_window,
    path_curvature,
    planar_curvature,
    proximity_fractions,
    reached_area_in_formation,
    survival_rate,
    table1_indicators,
)

PR = np.array([0.24, 0.32])


def _formation_run(n_side: int = 2, t_end: float = 30.0, dt: float = 0.1, offset: np.ndarray | None = None,
                   obstacles: np.ndarray | None = None) -> MetricInput:
    """A perfect formation flying at p^r (optionally with a constant offset per UAV)."""
    t = np.arange(0.0, t_end + 1e-9, dt)
    gx, gy = np.meshgrid(np.arange(n_side) * 1.5, np.arange(n_side) * 1.5)
    slot = np.column_stack([gx.ravel(), gy.ravel()])
    n = slot.shape[0]
    qr = np.array([0.0, 0.0])[None, :] + PR[None, :] * t[:, None]
    pos = qr[:, None, :] + slot[None, :, :]
    if offset is not None:
        pos = pos + offset[None, :, :]
    r = t.size
    speed = np.full((r, n), float(np.hypot(*PR)))
    heading = np.full((r, n), math.atan2(PR[1], PR[0]))
    return MetricInput(
        t=t, pos=pos, speed=speed, n_psi=np.zeros((r, n)), n_psi_cmd=np.zeros((r, n)),
        alive=np.ones((r, n), dtype=bool), failed=np.zeros((r, n), dtype=bool), qr=qr, pr=PR, slot=slot,
        path=np.full(n, float(np.hypot(*PR)) * t_end), alive_end=np.ones(n, dtype=bool),
        obstacles=np.zeros((0, 3)) if obstacles is None else obstacles, area_b=(-100.0, 100.0, -100.0, 100.0),
        wall_time_s=1.5, heading=heading,
    )


def test_survival_rate() -> None:
    assert survival_rate(np.array([True, True, False, True])) == 0.75
    assert math.isnan(survival_rate(np.zeros(0, dtype=bool)))


def test_constant_speeds_give_n_u_equal_n() -> None:
    t = np.linspace(0, 20, 201)
    speed = np.full((201, 7), 0.4)
    v_fin = final_speeds(t, speed, 5.0)
    assert count_same_speed(v_fin, np.ones(7, dtype=bool), 0.01) == (7, pytest.approx(0.4))


def test_n_u_excludes_outliers_and_ineligible() -> None:
    v_fin = np.array([0.4, 0.4, 0.401, 0.43, 0.4])
    elig = np.array([True, True, True, True, False])
    n_u, v_star = count_same_speed(v_fin, elig, 0.01)
    assert n_u == 3 and v_star == pytest.approx(0.4005)
    assert count_same_speed(v_fin, elig, 0.01, v_star=0.43)[0] == 1
    assert count_same_speed(v_fin, np.zeros(5, dtype=bool), 0.01)[0] == 0


def test_final_speed_window_uses_last_seconds_only() -> None:
    t = np.arange(0.0, 10.01, 1.0)
    speed = np.where(t[:, None] < 5.5, 1.0, 0.4) * np.ones((1, 2))
    assert np.allclose(final_speeds(t, speed, 4.0), 0.4)


def test_perfect_formation_converges_immediately() -> None:
    ind = table1_indicators(_formation_run(), Tolerances())
    assert ind.gamma == 1.0 and ind.N_u == 4 and ind.N_u_ref == 4 and ind.N_u_vector == 4
    assert ind.T_o == pytest.approx(0.0)
    assert ind.e_pos_final_max == pytest.approx(0.0, abs=1e-12)
    assert ind.P_u == pytest.approx(0.4 * 30.0)
    assert ind.T_p == 1.5
    assert ind.k_u_traj == pytest.approx(0.0, abs=1e-9) and ind.k_u_cmd_p99 == 0.0
    assert ind.turn_cmd_saturated == 0.0
    assert ind.healthy_survival == 1.0 and ind.reached_b == 1.0 and ind.healthy_goal_met


def test_uav_that_never_converges_gives_nan() -> None:
    off = np.zeros((4, 2))
    off[2] = [1.0, 0.0]
    ind = table1_indicators(_formation_run(offset=off), Tolerances())
    assert math.isnan(ind.T_o) and math.isnan(ind.t_conv)
    assert ind.e_pos_final_max == pytest.approx(1.0)
    assert ind.reached_b_count == 3 and not ind.healthy_goal_met


def test_failed_uavs_are_excluded_from_formation_indicators() -> None:
    d = _formation_run()
    failed = np.zeros_like(d.failed)
    failed[100:, 1] = True
    pos = d.pos.copy()
    pos[100:, 1] += np.linspace(0, 30, pos.shape[0] - 100)[:, None]
    from dataclasses import replace

    ind = table1_indicators(replace(d, failed=failed, pos=pos), Tolerances())
    assert ind.N_u == 3 and ind.T_o == pytest.approx(0.0) and ind.healthy_survival == 1.0


def test_convergence_time_with_hold_window() -> None:
    t = np.arange(0.0, 30.01, 0.5)
    e = np.where(t < 10.0, 1.0, 0.05)
    v = np.zeros_like(t)
    assert convergence_time(t, e, v, 0.0, 0.15, 0.01, 5.0) == pytest.approx(10.0)
    assert convergence_time(t, e, v, 12.0, 0.15, 0.01, 5.0) == pytest.approx(12.0)
    # a blip inside the hold window delays convergence past it
    e2 = e.copy()
    e2[t == 13.0] = 1.0
    assert convergence_time(t, e2, v, 0.0, 0.15, 0.01, 5.0) == pytest.approx(13.5)
    # the hold window does not fit before the end
    assert math.isnan(convergence_time(t, np.where(t < 27.0, 1.0, 0.0), v, 0.0, 0.15, 0.01, 5.0))
    assert math.isnan(convergence_time(t, e, np.full_like(t, 0.02), 0.0, 0.15, 0.01, 5.0))


def test_obstacle_contact_window() -> None:
    t = np.arange(0.0, 20.01, 1.0)
    pos = np.zeros((t.size, 1, 2))
    pos[:, 0, 0] = t  # flies along x through an obstacle at x = 10, radius 1
    obs = np.array([[10.0, 3.0, 1.0]])
    alive = np.ones((t.size, 1), dtype=bool)
    # gap = hypot(x - 10, 3) - 1 < 2.5  <=>  |x - 10| < sqrt(3.5^2 - 9) = 1.80
    assert obstacle_contact_window(t, pos, alive, obs, 2.5) == (9.0, 11.0)
    assert obstacle_contact_window(t, pos, alive, np.zeros((0, 3)), 2.5) == (0.0, 0.0)
    assert obstacle_contact_window(t, pos, np.zeros_like(alive), obs, 2.5) == (0.0, 0.0)


def test_straight_line_path_length() -> None:
    path = np.array([150.0, 160.0, 999.0])
    assert mean_path_length(path, np.array([True, True, False])) == pytest.approx(155.0)
    assert math.isnan(mean_path_length(path, np.zeros(3, dtype=bool)))


@pytest.mark.parametrize("radius", [0.5, 2.0, 20.0])
def test_circle_curvature_is_one_over_r(radius: float) -> None:
    # turn rate / speed
    t = np.linspace(0.0, 60.0, 601)
    v = 0.4
    speed = np.full((t.size, 3), v)
    rate = np.full((t.size, 3), v / radius)
    kmax, k99 = curvature_stats(t, rate, speed, np.ones((t.size, 3), dtype=bool), 10.0)
    assert kmax == pytest.approx(1.0 / radius) and k99 == pytest.approx(1.0 / radius)
    # centroid path on a circle
    w = v / radius
    c = np.column_stack([radius * np.cos(w * t), radius * np.sin(w * t)])
    pos = c[:, None, :] + np.array([[0.0, 0.0], [1.5, 0.0], [0.0, 1.5]])[None, :, :]
    k_sw = centroid_curvature(t, pos, np.ones(3, dtype=bool), 10.0, 2.0)
    # a cubic over a 2 s window slightly under-resolves the tightest circle (0.8 rad per window)
    assert k_sw == pytest.approx(1.0 / radius, rel=1e-2 if radius >= 2.0 else 6e-2)
    d1 = np.column_stack([-radius * w * np.sin(w * t), radius * w * np.cos(w * t)])
    d2 = np.column_stack([-radius * w * w * np.cos(w * t), -radius * w * w * np.sin(w * t)])
    assert np.allclose(planar_curvature(d1, d2), 1.0 / radius)


def test_straight_centroid_has_zero_curvature() -> None:
    d = _formation_run()
    assert centroid_curvature(d.t, d.pos, np.ones(4, dtype=bool), 0.0) == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(centroid_curvature(d.t, d.pos, np.zeros(4, dtype=bool), 0.0))
    # a record without a member's position (a MAVLink run whose frames were never closed): NaN, no exception
    pos = np.array(d.pos, dtype=float)
    pos[len(d.t) // 2, 1] = np.nan
    assert math.isnan(centroid_curvature(d.t, pos, np.ones(4, dtype=bool), 0.0))


@pytest.mark.parametrize("radius", [0.5, 2.0, 20.0])
def test_flown_path_curvature_is_one_over_r_even_with_held_or_lost_reports(radius: float) -> None:
    """k_u_traj from headings and positions: 1/R on a circle at any spacing; a repeated (held) report or a lost
    one (a double step) does not inflate it, as a heading rate divided by one record's time step did."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.15, 400))  # uneven spacing (a real-time clock)
    w = 0.4 / radius
    ang = w * t
    pos = np.stack([radius * np.cos(ang), radius * np.sin(ang)], axis=-1)[:, None, :].repeat(2, axis=1)
    pos[:, 1] += 5.0
    phi = np.repeat((ang + np.pi / 2)[:, None], 2, axis=1)
    pos[100, 1], phi[100, 1] = pos[99, 1], phi[99, 1]  # aircraft 1: a held report (no new sample at record 100)
    pos, phi, t = np.delete(pos, 200, axis=0), np.delete(phi, 200, axis=0), np.delete(t, 200)  # record 200 lost
    mask = np.ones(pos.shape[:2], dtype=bool)
    kmax, k99 = path_curvature(t, pos, phi, mask, 0.0)
    h = 0.5 * w * 0.3  # half the turn over the longest step (0.15 s twice, the lost record)
    chord = h / math.sin(h)  # arc / chord of that step: the estimate's only excess, under 0.3 %
    assert 1.0 / radius <= k99 <= kmax <= chord / radius * 1.0001, (kmax, k99)
    straight = np.stack([0.4 * t, 0.0 * t], axis=-1)[:, None, :]
    assert path_curvature(t, straight, np.zeros((t.size, 1)), np.ones((t.size, 1), dtype=bool), 0.0)[0] == 0.0
    assert all(math.isnan(x) for x in path_curvature(t, pos, phi, np.zeros_like(mask), 0.0))


def test_flown_path_curvature_stays_within_the_airframe_limit_when_the_speed_jumps() -> None:
    """The engine's airframe may change speed within a step (no tangential limit): 1.0 -> 0.2 -> 1.0 m/s at the
    tightest turn. The flown path's curvature stays 1/R_min; a circle through three logged positions (the first
    version of this estimator) read 2.83 1/m there on scenario b."""
    dt, lim = 0.05, 0.5
    v = np.array([1.0] * 40 + [0.2, 0.2] + [1.0] * 40)
    x, y, ph = [0.0], [0.0], [0.0]
    for vi in v:
        ph.append(ph[-1] + (vi / lim) * dt)  # n_psi = v / R_min: the tightest turn at every speed
        x.append(x[-1] + vi * math.cos(ph[-1]) * dt)
        y.append(y[-1] + vi * math.sin(ph[-1]) * dt)
    pos = np.stack([x, y], axis=-1)[::2, None, :]  # logged every 2 steps
    phi = np.array(ph)[::2, None]
    t = np.arange(pos.shape[0]) * 2 * dt
    kmax, _ = path_curvature(t, pos, phi, np.ones(phi.shape, dtype=bool), 0.0)
    assert 1.0 / lim <= kmax <= 1.0 / lim * 1.003, kmax


def test_commanded_curvature_is_the_turn_the_airframe_can_fly() -> None:
    """A barrier term's 1e8 rad/s spike at one step is clipped to w_lim(v): k_u_cmd <= 1 / r_min, and the
    share of commands beyond the limit says how often the law asked for more."""
    tol = Tolerances()
    t = np.arange(0.0, 20.0, 0.1)
    speed = np.full((t.size, 2), 0.4)
    rate = np.full((t.size, 2), 0.1)  # 0.25 1/m
    rate[150, 0] = 1e8
    rate[160, 1] = -3.0
    kmax, k99, sat = commanded_curvature(t, rate, speed, np.ones_like(rate, dtype=bool), 10.0, tol)
    assert kmax == pytest.approx(1.0 / tol.r_min) and k99 <= kmax
    assert sat == pytest.approx(2 / (2 * np.count_nonzero(t >= 10.0)))
    assert all(math.isnan(x) for x in commanded_curvature(t, rate * np.nan, speed, np.ones_like(rate, dtype=bool),
                                                          10.0, tol))


def test_every_k_u_max_is_at_least_its_p99() -> None:
    rng = np.random.default_rng(5)
    d = _formation_run()
    pos = np.array(d.pos, dtype=float) + rng.normal(0.0, 0.01, np.shape(d.pos))
    run = dataclasses.replace(d, pos=pos, n_psi_cmd=rng.normal(0.0, 3.0, np.shape(d.speed)),
                              heading=rng.normal(0.0, 0.01, np.shape(d.speed)))
    ind = table1_indicators(run, Tolerances())
    assert ind.k_u_traj >= ind.k_u_traj_p99 > 0 and ind.k_u_cmd >= ind.k_u_cmd_p99 > 0
    assert ind.k_u_cmd <= 1.0 / Tolerances().r_min + 1e-12 and 0 < ind.turn_cmd_saturated < 1


def test_curvature_ignores_early_and_masked_samples() -> None:
    t = np.arange(0.0, 20.01, 1.0)
    rate = np.where(t[:, None] < 10.0, 5.0, 0.1) * np.ones((1, 2))
    rate[15, 1] = 9.0
    mask = np.ones((t.size, 2), dtype=bool)
    mask[15, 1] = False
    kmax, _ = curvature_stats(t, rate, np.ones_like(rate), mask, 10.0)
    assert kmax == pytest.approx(0.1)


def test_improvement_formulas() -> None:
    assert improvement(360, 337, True) == pytest.approx(23 / 337)
    assert improvement(15.3, 23.5, False) == pytest.approx(8.2 / 23.5)
    assert improvement(1.0, 0.97, True) == pytest.approx(0.03 / 0.97)
    assert math.isnan(improvement(4.5, math.nan, False))
    assert math.isnan(improvement(math.nan, 1.0, True))
    assert math.isnan(improvement(1.0, 0.0, False))
    assert format_improvement(math.nan) == "n/a"
    assert format_improvement(0.068) == "6.8%"


def test_reached_area_in_formation() -> None:
    slot = np.array([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]])
    qr = np.array([100.0, 100.0])
    pos = qr + slot + np.array([[0.1, 0.0], [0.0, 0.9], [0.0, 0.0]])
    area = (90.0, 102.0, 90.0, 140.0)  # the third UAV (x = 103) is outside
    cnt, frac = reached_area_in_formation(pos, qr, slot, np.ones(3, dtype=bool), area, 0.75)
    assert cnt == 1 and frac == pytest.approx(1 / 3)


def test_proximity_fractions() -> None:
    pos = np.array([[[0.0, 0.0], [0.35, 0.0], [5.0, 0.0]]])
    alive = np.ones((1, 3), dtype=bool)
    out = proximity_fractions(pos, alive, (0.3, 0.4))
    assert out == {"0.3": 0.0, "0.4": pytest.approx(2 / 3)}


def test_shape_errors_raise() -> None:
    d = _formation_run()
    from dataclasses import replace

    with pytest.raises(ValueError, match="per-UAV"):
        table1_indicators(replace(d, path=np.zeros(3)), Tolerances())
    with pytest.raises(ValueError, match="inconsistent"):
        table1_indicators(replace(d, qr=d.qr[:-1]), Tolerances())


def test_failed_aircraft_count_as_moving_obstacles_for_t_exit() -> None:
    from swarm.metrics import failed_contact_window

    t = np.arange(0.0, 10.01, 1.0)
    pos = np.zeros((t.size, 2, 2))
    pos[:, 1, 0] = 10.0 - 2.0 * t  # the broken-down UAV 1 passes UAV 0 at t = 5
    failed = np.zeros((t.size, 2), dtype=bool)
    failed[:, 1] = True
    alive = np.ones((t.size, 2), dtype=bool)
    assert failed_contact_window(t, pos, alive, failed, 2.5) == (4.0, 6.0)
    assert all(math.isnan(x) for x in failed_contact_window(t, pos, alive, np.zeros_like(failed), 2.5))


@pytest.mark.parametrize(("window", "order", "dt"), [(41, 3, 0.05), (5, 3, 0.1), (21, 2, 0.5)])
def test_savgol_interior_is_scipys_filter_where_its_window_fits(window: int, order: int, dt: float) -> None:
    """k_u_swarm's smoothing without scipy.signal: the same values as scipy's filter on every record whose window
    lies inside the log (the edges are left out of k_u_swarm)."""
    from scipy.signal import savgol_filter

    from swarm.metrics import _savgol_interior

    x = np.cumsum(np.random.default_rng(window).normal(size=(300, 2)), axis=0)
    half = window // 2
    for deriv in (1, 2):
        ref = savgol_filter(x, window, order, deriv=deriv, delta=dt, axis=0, mode="interp")[half:300 - half]
        got = _savgol_interior(x, window, order, deriv, dt)
        assert got.shape == ref.shape
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
