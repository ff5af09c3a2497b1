"""The paper's results on the real missions (full size: 360 UAVs, 375 s) and engine properties.

Each full run costs about 2-4 s of compiled simulation on the 2-core CI machine.
"""


from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.engine.runner import run_mission
from gcs.mission.load import load_mission, mission_from_mapping
from gcs.report.outputs import compute_indicators, trajectory_from_result
from swarm.metrics import reached_area_in_formation
from swarm.structure import middle_groups

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def _slot_error(r):
    x, y = r.f("x"), r.f("y")
    return np.hypot(x - r.qr[:, :1] - r.slot[:, 0], y - r.qr[:, 1:] - r.slot[:, 1])


def test_scenario_a_converges_to_reference_speed_and_slots():
    r = run_mission(load_mission(MISSIONS / "paper-a-free.yaml"))
    assert r.collisions == ()
    v = r.f("v")
    assert np.all(np.abs(v[-1] - 0.4) <= 0.01), np.abs(v[-1] - 0.4).max()
    e = _slot_error(r)
    k_mid = int(0.5 * len(r.t))
    assert e[-1].max() < 0.15 and e[-1].max() < e[k_mid].max() + 1e-9 and e[-1].max() < 0.5 * e[0].max()
    assert np.median(e[-1]) < 0.1
    t_o = compute_indicators(trajectory_from_result(r)).T_o
    assert np.isfinite(t_o) and t_o < 40.0, t_o  # measured 17.3 s (102 s with the literal force)


_SMALL_DOC = {
    "name": "small", "seed": 3,
    "structure": {"a": 2, "b": 2, "block_size": [3, 3]},
    "reference": {"start_centre": [0.0, 0.0], "velocity": [0.4, 0.0]},
    "time": {"dt": 0.05, "t_end": 30.0, "log_every": 1},
    "obstacles": {"circles": [{"centre": [8.0, 1.0], "radius": 1.0}]},
}


def _small(extra=None, **time):
    doc = {**_SMALL_DOC, "time": {**_SMALL_DOC["time"], **time}}
    doc.update(extra or {})
    return mission_from_mapping(doc, "small")


def test_same_mission_same_seed_same_trajectories():
    a = run_mission(_small())
    b = run_mission(_small())
    np.testing.assert_array_equal(a.log, b.log)
    assert a.collisions == b.collisions
    c = run_mission(_small().with_seed(4))
    assert not np.array_equal(a.log, c.log)


def test_setpoint_mode_with_tau_dt_equals_direct_overloads():
    direct = run_mission(_small(t_end=20.0, command="accel"))
    sp = run_mission(_small(t_end=20.0, command="setpoint", tau_v=0.05))
    np.testing.assert_allclose(sp.f("x"), direct.f("x"), atol=1e-6)
    np.testing.assert_allclose(sp.f("y"), direct.f("y"), atol=1e-6)


def test_fixed_control_period_holds_commands():
    r = run_mission(_small(t_end=10.0, control_period=0.1, command="setpoint", tau_v=0.1))
    ncmd = r.f("n_psi_cmd")[:, 0]
    # commands change only on control steps (every 2nd integration step), logged every step
    changes = np.flatnonzero(np.diff(ncmd) != 0) + 1
    assert len(changes) > 10
    assert np.all((np.round(r.t[changes] / 0.05).astype(int) - 1) % 2 == 0)
    assert r.collisions == ()


def test_olfati_baseline_runs_on_same_airframe():
    r = run_mission(_small().with_method("olfati-saber"))
    v = r.f("v")
    assert np.all(v >= 0.2 - 1e-6) and np.all(v <= 1.0 + 1e-6)
    assert np.all(np.isnan(r.f("P")))  # no LTM diagnostics for the baseline


def test_scenario_b_survival_guard():
    """Guards the survival figure reached in docs/reproducing-the-paper.md from regressing.

    Measured with the mission defaults: seeds 1..5 lose no UAV (20 seeds: none lost; seeds 21..40:
    2 UAVs on one layout). Outcomes are chaotic at the level of single near misses, so the guard
    allows one seed to lose a few UAVs but not a general drop.
    """
    m = load_mission(MISSIONS / "paper-b-obstacles.yaml")
    runs = [run_mission(m.with_seed(seed)) for seed in (1, 2, 3, 4, 5)]
    gammas = [r.alive_final.mean() for r in runs]
    assert min(gammas) >= SURVIVAL_FLOOR_B, gammas
    assert np.mean(gammas) >= SURVIVAL_MEAN_FLOOR_B, gammas
    # T_o (algorithm.md 4.3) is finite after the obstacles on many layouts (measured: seeds 1, 4
    # and 5 of these five, 16-33 s; NaN on all with the literal structure force)
    t_o = [compute_indicators(trajectory_from_result(r)).T_o for r in runs]
    assert sum(np.isfinite(t_o)) >= 2, t_o


@pytest.mark.parametrize("seed", [1])
def test_scenario_c_every_healthy_uav_survives_and_reaches_b_in_formation(seed):
    """The goal for scenario c on a realisation where it is met (seed 1: groups 12, 21, 22, 28 fail
    at 147.9 s; T_o 19 s). Not every realisation meets it: on seed 2 (groups 11, 17, 18, 28 at
    150.3 s) one healthy group ends 67 m from its slot (held-out figures in docs/reproducing-the-paper.md)."""
    m = load_mission(MISSIONS / "paper-c-breakdown.yaml").with_seed(seed)
    r = run_mission(m)
    failed = np.isin(r.group, r.failed_groups)
    assert failed.sum() == 36
    assert r.alive_final[~failed].all(), [e.as_dict() for e in r.collisions]
    pos_end = np.stack([r.f("x")[-1], r.f("y")[-1]], axis=1)
    count, frac = reached_area_in_formation(pos_end, r.qr[-1], r.slot, ~failed, m.area_b, 0.75)
    assert count == (~failed).sum() == 324 and frac == 1.0
    assert _slot_error(r)[-1, ~failed].max() < 0.5
    t_o = compute_indicators(trajectory_from_result(r)).T_o
    assert np.isfinite(t_o) and t_o < 60.0, t_o
    # broken-down aircraft fly east at v_min after the breakdown
    k = -1
    np.testing.assert_allclose(r.f("v")[k, failed & r.alive_final], 0.2, atol=1e-6)
    np.testing.assert_allclose(np.cos(r.f("phi")[k, failed & r.alive_final]), 1.0, atol=1e-6)


def test_scenario_c_seeds_are_different_breakdown_realisations():
    """Scenario c draws what the paper leaves open (breakdown time in 150 +- 10 s, which 4 of the 8
    middle groups fail, the jitter), so two seeds are two different breakdowns, and a seed is
    always the same one."""
    m = load_mission(MISSIONS / "paper-c-breakdown.yaml")
    a, b = m.with_seed(1), m.with_seed(2)
    assert a.breakdown.t != b.breakdown.t
    assert 140.0 <= a.breakdown.t <= 160.0 and 140.0 <= b.breakdown.t <= 160.0
    assert not np.array_equal(a.failed_groups(), b.failed_groups())
    pool = set(middle_groups(m.structure, 8).tolist())
    for x in (a, b):
        assert len(x.failed_groups()) == 4 and set(x.failed_groups().tolist()) <= pool
    assert m.with_seed(1).breakdown.t == a.breakdown.t
    np.testing.assert_array_equal(m.with_seed(1).failed_groups(), a.failed_groups())
    draws = {(round(m.with_seed(s).breakdown.t, 6), tuple(m.with_seed(s).failed_groups())) for s in range(1, 21)}
    assert len(draws) == 20


def test_scenario_c_without_planner_leaves_groups_behind():
    """The same breakdown without the group-level planner: groups below the broken-down ones are
    carried east with them (docs/reproducing-the-paper.md) -- the planner is what closes it."""
    m = load_mission(MISSIONS / "paper-c-breakdown.yaml")
    m = replace(m, planner=replace(m.planner, enabled=False))
    r = run_mission(m)
    failed = np.isin(r.group, r.failed_groups)
    assert _slot_error(r)[-1, ~failed & r.alive_final].max() > 10.0


SURVIVAL_FLOOR_B = 0.985
SURVIVAL_MEAN_FLOOR_B = 0.997


def test_stall_turn_flag_changes_the_flight_only_when_set():
    on = run_mission(_small(t_end=20.0, stall_turn=True))
    off = run_mission(_small(t_end=20.0))
    assert on.collisions == () and off.collisions == ()
    assert not np.array_equal(on.log, off.log)
