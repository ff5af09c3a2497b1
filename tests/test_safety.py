"""Safety layer on the final command (swarm/safety.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs.engine.runner import run_mission
from gcs.mission.load import mission_from_mapping
from gcs.mission.schema import MissionError
from swarm.params import SafetyParams
from swarm.safety import (
    SAFETY_INFEASIBLE,
    SAFETY_MODIFIED,
    SAFETY_NOMINAL,
    SAFETY_SCREENED,
    command_margin_s,
    filter_lists,
    horizon_s,
    pack_safety_params,
    safety_filter_s,
    safety_reach,
    safety_screen_many,
    safety_screen_s,
)
from vehicle_sim.airframe import AirframeLimits, limits_array

LIM = limits_array(AirframeLimits())
SP = pack_safety_params(SafetyParams(enabled=True), 0.2)


def _world(gap: float, heading_b: float = math.pi, speed: float = 0.5):
    """Two aircraft on the x axis, ``gap`` m apart; A flies east, B with ``heading_b``; both at ``speed`` m/s."""
    pos = np.array([[0.0, 0.0], [gap, 0.0]])
    phi = np.array([0.0, heading_b])
    v = np.array([speed, speed])
    vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    alive = np.ones(2, dtype=np.bool_)
    nb_ptr = np.array([0, 1, 2], dtype=np.int64)
    nb_idx = np.array([1, 0], dtype=np.int64)
    return pos, phi, v, vel, alive, nb_ptr, nb_idx, np.zeros((0, 2)), np.zeros(0)


def _margin(world, i: int, nv: float, npsi: float, sp: np.ndarray = SP) -> float:
    pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r = world
    return command_margin_s(i, pos[i, 0], pos[i, 1], phi[i], v[i], nv, npsi, pos, vel, alive, nb_ptr, nb_idx, obs_c,
                            obs_r, LIM, sp)


def _filter(world, i: int, nv: float, npsi: float, sp: np.ndarray = SP):
    pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r = world
    return safety_filter_s(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, nv, npsi, LIM, sp)


def test_far_apart_the_command_is_untouched_and_nothing_predicted() -> None:
    assert _filter(_world(10.0), 0, 0.1, -0.2) == (0.1, -0.2, SAFETY_SCREENED)


def test_formation_neighbours_at_cruise_are_screened_out() -> None:
    # 1.5 m spacing, one behind the other at 0.4 m/s: the straight-line closest approach is the spacing
    world = _world(1.5, heading_b=0.0, speed=0.4)
    assert _filter(world, 0, 0.0, 0.0)[2] == SAFETY_SCREENED
    assert _filter(world, 0, 2.0, 0.0)[2] == SAFETY_SCREENED  # speeding up to v_max: 0.6 m closer at most
    # 0.85 m behind, a hard turn could bend the path by up to 0.5 x 0.4 x 2 x 1 x 1.05 = 0.42 m: not provably
    # clear (0.45 + 0.42 > 0.85), so it is predicted -- and found harmless
    assert _filter(_world(0.85, heading_b=0.0, speed=0.4), 0, 0.0, 2.0)[2] == SAFETY_NOMINAL


def test_head_on_the_layer_turns_away_minimally_and_keeps_v_min() -> None:
    world = _world(1.2)
    m_nom = _margin(world, 0, 0.0, 0.0)
    assert m_nom < 0.0  # straight on: they meet within the 1 s horizon
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0)
    assert outcome == SAFETY_MODIFIED
    assert abs(npsi) > 0.3  # a real turn
    assert _margin(world, 0, nv, npsi) >= 0.0  # admissible
    assert 0.5 + nv * 0.5 >= AirframeLimits().v_min - 1e-12  # speed target (tau 0.5 s) never below v_min
    # the bisection brought it back towards the nominal command: the grid command it started from is
    # farther from (0, 0) than what is flown, and half-way between them is not admissible
    sp0 = SP.copy()
    sp0[8] = 0.0  # refine = 0: the grid command itself
    nv0, npsi0, _ = _filter(world, 0, 0.0, 0.0, sp0)
    assert math.hypot(nv, npsi) <= math.hypot(nv0, npsi0) + 1e-12


def test_boxed_in_the_largest_margin_is_flown_and_reported() -> None:
    # four aircraft converge on A from every side, 0.45 m away: no command escapes within 0.5 m
    pos = np.array([[0.0, 0.0], [0.45, 0.0], [-0.45, 0.0], [0.0, 0.45], [0.0, -0.45]])
    phi = np.array([0.0, math.pi, 0.0, -math.pi / 2, math.pi / 2])
    v = np.full(5, 0.5)
    vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    nb_ptr = np.array([0, 4, 4, 4, 4, 4], dtype=np.int64)
    nb_idx = np.array([1, 2, 3, 4], dtype=np.int64)
    world = (pos, phi, v, vel, np.ones(5, dtype=np.bool_), nb_ptr, nb_idx, np.zeros((0, 2)), np.zeros(0))
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0)
    assert outcome == SAFETY_INFEASIBLE
    assert _margin(world, 0, nv, npsi) >= _margin(world, 0, 0.0, 0.0)


def test_escape_horizon_prefers_a_command_that_stays_clear_longer() -> None:
    """With ``escape_horizon`` E the kept command is admissible over H and, when one exists, over E too; the
    screen and the check are the same (a command admissible over H is flown as it is)."""
    sp_e = pack_safety_params(SafetyParams(enabled=True, escape_horizon=2.0), 0.2)
    sp_long = pack_safety_params(SafetyParams(enabled=True, horizon=2.0), 0.2)
    # A at 0.5 m/s closes on B 0.7 m ahead, same heading, at v_min: a command that stays clear for 2 s exists
    pos = np.array([[0.0, 0.0], [0.7, 0.0]])
    v = np.array([0.5, 0.2])
    world = (pos, np.zeros(2), v, np.stack([v, np.zeros(2)], axis=1), np.ones(2, dtype=np.bool_),
             np.array([0, 1, 2], dtype=np.int64), np.array([1, 0], dtype=np.int64), np.zeros((0, 2)), np.zeros(0))
    assert _margin(world, 0, 0.0, 0.0) < 0.0
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0, sp_e)
    assert outcome == SAFETY_MODIFIED
    assert _margin(world, 0, nv, npsi) >= 0.0
    assert _margin(world, 0, nv, npsi, sp_long) >= 0.0
    assert _filter(_world(10.0), 0, 0.1, -0.2, sp_e) == (0.1, -0.2, SAFETY_SCREENED)
    with pytest.raises(ValueError, match="escape_horizon"):
        SafetyParams(escape_horizon=0.5)


def test_an_obstacle_ahead_is_avoided() -> None:
    pos, phi, v, vel, alive, nb_ptr, nb_idx, _, _ = _world(50.0)
    world = (pos, phi, v, vel, alive, nb_ptr, nb_idx, np.array([[1.0, 0.0]]), np.array([0.3]))
    assert _margin(world, 0, 0.0, 0.0) < 0.0
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0)
    assert outcome in (SAFETY_MODIFIED, SAFETY_INFEASIBLE)
    assert _margin(world, 0, nv, npsi) > _margin(world, 0, 0.0, 0.0)


def test_screening_never_skips_a_conflict() -> None:
    """The screen's claim: nothing within reach => the nominal command's margin is >= 0. Checked on
    random neighbourhoods and commands (seeded)."""
    rng = np.random.default_rng(18)
    lo, hi = AirframeLimits().v_min, AirframeLimits().v_max
    for _ in range(3000):
        k = int(rng.integers(1, 6))
        pos = rng.uniform(-2.5, 2.5, size=(k + 1, 2))
        pos[0] = 0.0
        phi = rng.uniform(-math.pi, math.pi, size=k + 1)
        v = rng.uniform(lo, hi, size=k + 1)
        vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        nb_ptr = np.zeros(k + 2, dtype=np.int64)
        nb_ptr[1:] = k
        nb_idx = np.arange(1, k + 1, dtype=np.int64)
        obs_c = rng.uniform(-4.0, 4.0, size=(1, 2))
        obs_r = rng.uniform(0.3, 1.5, size=1)
        world = (pos, phi, v, vel, np.ones(k + 1, dtype=np.bool_), nb_ptr, nb_idx, obs_c, obs_r)
        nv, npsi = float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-2.0, 2.0))
        out = _filter(world, 0, nv, npsi)
        if out[2] == SAFETY_SCREENED:
            assert _margin(world, 0, nv, npsi) >= 0.0
        if out[2] == SAFETY_MODIFIED:
            assert _margin(world, 0, out[0], out[1]) >= 0.0


def _screen_reference(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, nv, npsi, lim, sp_obj, r_uav):
    """The screen as docs/algorithm.md 5.1 states it, in plain Python: the straight-line closest approach over
    [0, H] of every live neighbour against d_uav + e, and every obstacle against v_bound H + r_uav + d_obstacle."""
    hor = sp_obj.horizon
    v0 = v[i]
    v_end = min(max(v0 + nv * hor, lim[0]), lim[1])
    v_bound = max(v0, v_end)
    dev = abs(v_end - v0) * hor + 0.5 * v_bound * min(abs(npsi), lim[3]) * hor * (hor + sp_obj.substep)
    need = sp_obj.d_uav + dev + 1e-9
    u = v0 * np.array([math.cos(phi[i]), math.sin(phi[i])])
    for e in range(nb_ptr[i], nb_ptr[i + 1]):
        j = nb_idx[e]
        if j == i or not alive[j]:
            continue
        d = pos[j] - pos[i]
        if d @ d >= (sp_obj.d_uav + v_bound * hor + 1e-9 + v[j] * hor) ** 2:
            continue
        w = vel[j] - u
        t = 0.0 if w @ w == 0.0 else min(max(-(d @ w) / (w @ w), 0.0), hor)
        c = d + w * t
        if c @ c < need * need:
            return True
    for o in range(obs_c.shape[0]):
        d = pos[i] - obs_c[o]
        if d @ d < (obs_r[o] + sp_obj.d_obstacle + r_uav + v_bound * hor) ** 2:
            return True
    return False


def test_screen_of_many_uavs_is_the_screen_of_each() -> None:
    """safety_screen_many (the engine's one call per control step, with its shortcuts that skip the closest-approach
    division) flags exactly the UAVs the plain closest-approach screen flags, and the one-UAV safety_screen_s agrees,
    with one limits row for all and one per UAV; seeded random swarms, commands and obstacles."""
    rng = np.random.default_rng(1801)
    lo, hi = AirframeLimits().v_min, AirframeLimits().v_max
    sp_obj = SafetyParams(enabled=True)
    flagged = cleared = 0
    for _ in range(200):
        n = int(rng.integers(2, 30))
        pos = rng.uniform(-4.0, 4.0, size=(n, 2))
        phi = rng.uniform(-math.pi, math.pi, size=n)
        v = rng.uniform(lo, hi, size=n)
        vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        alive = rng.uniform(size=n) > 0.1
        nb_ptr = np.arange(n + 1, dtype=np.int64) * (n - 1)
        nb_idx = np.array([j for i in range(n) for j in range(n) if j != i], dtype=np.int64)
        k = int(rng.integers(0, 3))
        obs_c = rng.uniform(-6.0, 6.0, size=(k, 2))
        obs_r = rng.uniform(0.3, 1.5, size=k)
        nv = rng.uniform(-3.0, 3.0, size=n)
        npsi = rng.uniform(-2.5, 2.5, size=n)
        rows = np.flatnonzero(alive).astype(np.int64)
        lims = np.repeat(LIM[None, :], n, axis=0)  # one row per UAV: different top speeds and turn rates
        lims[:, 1] = rng.uniform(0.6, hi, size=n)
        lims[:, 3] = rng.uniform(1.0, 2.0, size=n)
        for lim2 in (LIM[None, :], lims):
            near = np.zeros(rows.size, dtype=np.bool_)
            count = safety_screen_many(rows, nv, npsi, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, lim2,
                                       SP, near)
            row = [lim2[0 if lim2.shape[0] == 1 else i] for i in range(n)]
            want = [_screen_reference(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, nv[i], npsi[i],
                                      row[i], sp_obj, 0.2) for i in rows]
            assert near.tolist() == want
            assert count == sum(want)
            assert [safety_screen_s(i, pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r, nv[i], npsi[i],
                                    row[i], SP) for i in rows] == want
        flagged += sum(want)
        cleared += len(want) - sum(want)
    assert flagged > 100 and cleared > 100  # both outcomes exercised


def test_filter_lists_keeps_the_near_entries_in_order() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0], [0.0, 2.9]])
    nb_ptr = np.array([0, 3, 4, 5, 6], dtype=np.int64)
    nb_idx = np.array([3, 2, 1, 0, 0, 0], dtype=np.int64)
    out_ptr = np.zeros(5, dtype=np.int64)
    out_idx = np.full(6, -1, dtype=np.int64)
    filter_lists(pos, nb_ptr, nb_idx, 3.0, out_ptr, out_idx)
    assert out_ptr.tolist() == [0, 2, 3, 3, 4]
    assert out_idx[:4].tolist() == [3, 1, 0, 0]


def test_layer_in_a_mission_changes_only_what_it_must(tmp_path) -> None:
    tiny = {"name": "t", "seed": 3, "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
            "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
            "time": {"dt": 0.05, "t_end": 8.0, "log_every": 2}, "safety": {"enabled": False}}
    m = mission_from_mapping(tiny)
    off = run_mission(m)
    quiet = run_mission(dataclasses.replace(m, safety=SafetyParams(enabled=True)))
    np.testing.assert_array_equal(off.log, quiet.log)  # nobody comes within reach: never modifies
    assert quiet.safety_outcomes[SAFETY_MODIFIED] == quiet.safety_outcomes[SAFETY_INFEASIBLE] == 0
    assert sum(quiet.safety_outcomes) > 0 and off.safety_outcomes == (0, 0, 0, 0)
    strict = run_mission(dataclasses.replace(m, safety=SafetyParams(enabled=True, d_uav=1.45)))
    assert not np.array_equal(off.log, strict.log)
    assert strict.safety_outcomes[SAFETY_MODIFIED] > 0
    assert strict.min_separation >= off.min_separation - 1e-9


def test_safety_section_is_validated() -> None:
    with pytest.raises(MissionError, match="safety"):
        mission_from_mapping({"safety": {"n_turn": 1}}, "m.yaml")
    with pytest.raises(MissionError, match="safety.nope"):
        mission_from_mapping({"safety": {"nope": 1}}, "m.yaml")
    with pytest.raises(MissionError, match="refine must be an integer"):
        mission_from_mapping({"safety": {"refine": -1}}, "m.yaml")
    assert not mission_from_mapping({"safety": {"enabled": False}}, "m.yaml").safety.enabled


def test_obstacle_pinches_name_the_gaps_narrower_than_a_groups_turning_corridor() -> None:
    from gcs.mission.initial import obstacle_pinches, turning_corridor

    m = mission_from_mapping({"structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]}})
    # a 3 x 3 block at 1.5 m (3 m) + a turning circle (1 m) + the body and the layer's clearance on both sides
    assert turning_corridor(m) == pytest.approx(3.0 + 2 * 0.5 + 2 * (0.2 + 0.1))
    obstacles = np.array([[0.0, 0.0, 1.0], [6.0, 0.0, 1.0], [30.0, 0.0, 2.0]])  # gaps 4.0 m, 22 m, 27 m
    assert [(i, j, round(g, 6)) for i, j, g in obstacle_pinches(m, obstacles)] == [(0, 1, 4.0)]


def test_a_mission_with_a_pinch_is_flagged_before_flight(tmp_path, capsys) -> None:
    from gcs.cli.sim import load_for_cli

    path = tmp_path / "pinch.yaml"
    path.write_text("name: pinch\nstructure: {a: 2, b: 2, block_size: [3, 3], spacing: [1.5, 1.5]}\n"
                    "obstacles:\n  circles: [{centre: [40.0, 20.0], radius: 1.0}, {centre: [44.0, 20.0], radius: 1.0}]\n")
    assert load_for_cli(str(path), None, None) is not None  # flagged, not refused
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning" in err and "2.00 m" in err and "obstacles 0 and 1" in err
    path.write_text(path.read_text().replace("44.0", "60.0"))
    assert load_for_cli(str(path), None, None) is not None
    assert capsys.readouterr().err == ""


def test_turn_bias_makes_a_symmetric_head_on_turn_right() -> None:
    """``turn_bias`` (the right-hand rule, off by default): head-on, exactly symmetric, the kept command turns
    right (negative turn rate); without it the tie goes to the first grid command found."""
    world = _world(1.2)
    sp_b = pack_safety_params(SafetyParams(enabled=True, turn_bias=0.5), 0.2)
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0, sp_b)
    assert outcome == SAFETY_MODIFIED
    assert npsi < 0.0
    assert _margin(world, 0, nv, npsi) >= 0.0
    assert pack_safety_params(SafetyParams(), 0.2)[11] == 0.0  # off by default
    with pytest.raises(ValueError, match="turn_bias"):
        SafetyParams(turn_bias=-1.0)


def _world_ab(gap: float, speed_a: float, speed_b: float):
    """Head-on: A at the origin flying east at ``speed_a``, B ``gap`` m east of it flying west at ``speed_b``."""
    pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r = _world(gap)
    v = np.array([speed_a, speed_b])
    vel = v[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    return pos, phi, v, vel, alive, nb_ptr, nb_idx, obs_c, obs_r


def test_horizon_path_sees_a_slow_head_on_while_there_is_room_to_turn() -> None:
    """``horizon_path`` L (off by default): a UAV at speed v predicts over max(horizon, L / v). Head-on, both at
    v_min (closing at 0.4 m/s) and 1.2 m apart: over 1 s the straight-line closest approach is 0.8 m, so the layer
    screens the pair out and would see the conflict only at 0.85 m, less than the ~1.1 m two turns of radius
    R_min need; with L = 0.4 m (2 s at v_min) it is seen now, and the kept command is admissible over 2 s. At
    0.4 m/s and above the horizon is the 1 s of the default."""
    sp_l = pack_safety_params(SafetyParams(enabled=True, horizon_path=0.4), 0.2)
    world = _world(1.2, speed=0.2)
    assert _filter(world, 0, 0.0, 0.0) == (0.0, 0.0, SAFETY_SCREENED)
    nv, npsi, outcome = _filter(world, 0, 0.0, 0.0, sp_l)
    assert outcome == SAFETY_MODIFIED
    assert _margin(world, 0, 0.0, 0.0, sp_l) < 0.0 <= _margin(world, 0, nv, npsi, sp_l)
    assert horizon_s(sp_l, 0.2) == pytest.approx(2.0) and horizon_s(SP, 0.2) == 1.0
    assert horizon_s(sp_l, 0.4) == horizon_s(sp_l, 1.0) == 1.0
    # the layer's lists must reach what a slow UAV predicts: 2 v_max x 2 s beyond d_uav
    assert safety_reach(sp_l, 1.0, 0.2) == pytest.approx(0.45 + 4.0) and safety_reach(SP, 1.0, 0.2) == 2.45
    assert pack_safety_params(SafetyParams(), 0.2)[13] == 0.0  # off by default
    with pytest.raises(ValueError, match="horizon_path"):
        SafetyParams(horizon_path=-0.1)


def test_shrink_keeps_clear_for_longest_when_nothing_is_admissible() -> None:
    """``shrink`` n (off by default): when no grid command is admissible over H, the layer flies, of the commands
    admissible over the longest of H/2 .. H/2^n, the one with the largest margin over H. A at v_min head-on with
    B at v_max 1.2 m away: nothing is admissible over 1 s; the default's largest-margin command is already
    inadmissible over 0.5 s, the kept one is not."""
    sp_s = pack_safety_params(SafetyParams(enabled=True, shrink=3), 0.2)
    sp_half = pack_safety_params(SafetyParams(enabled=True, horizon=0.5), 0.2)
    world = _world_ab(1.2, 0.2, 1.0)
    nv0, npsi0, out0 = _filter(world, 0, 0.0, 0.0)
    nv, npsi, out = _filter(world, 0, 0.0, 0.0, sp_s)
    assert out0 == out == SAFETY_INFEASIBLE
    assert _margin(world, 0, nv0, npsi0, sp_half) < 0.0 <= _margin(world, 0, nv, npsi, sp_half)
    assert _margin(world, 0, nv, npsi) < 0.0  # still infeasible over the whole horizon
    # where a command admissible over 1 s exists (head-on at 0.5 m/s each, 1.2 m apart), shrink changes nothing
    kept = _filter(_world(1.2), 0, 0.0, 0.0)
    assert kept[2] == SAFETY_MODIFIED and _filter(_world(1.2), 0, 0.0, 0.0, sp_s) == kept
    assert pack_safety_params(SafetyParams(), 0.2)[12] == 0.0
    with pytest.raises(ValueError, match="shrink"):
        SafetyParams(shrink=7)
