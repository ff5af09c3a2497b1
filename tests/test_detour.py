"""Group-level planner (swarm/detour.py): give-way lanes, detours around obstacles, rate limits."""

import math

import numpy as np
import pytest

from gcs.engine.runner import run_mission
from gcs.mission.load import mission_from_mapping
from swarm.detour import N_PLAN_STATE, _give_way, _ray_blocked, pack_planner_params, plan_detours
from swarm.params import PlannerParams

NO_AIR = np.zeros((0, 2))


def _row(xs, y=0.0):
    """Block centres of one row (offsets from q^r = 0)."""
    return np.array([[x, y] for x in xs], dtype=float)


def _failed_block(cx, cy, v=(0.2, 0.0)):
    """A broken-down 3x3 block (1.5 m spacing) centred at (cx, cy), all flying at v."""
    pts = np.array([[cx + dx, cy + dy] for dy in (-1.5, 0.0, 1.5) for dx in (-1.5, 0.0, 1.5)])
    return pts, np.tile(np.asarray(v, dtype=float), (9, 1))


def test_give_way_opens_a_lane_and_neighbours_keep_their_spacing():
    # row at y = 0: groups at x = -9, 0, 9; a broken-down block at (0, 9) sweeps down the formation
    # (formation at p^r = (0, 0.4), failed at (0, 0.0): relative velocity (0, -0.4))
    centre = np.vstack([_row([-9.0, 0.0, 9.0]), [[0.0, 9.0]]])
    healthy = np.array([True, True, True, False])
    air, air_v = _failed_block(0.0, 9.0, v=(0.0, 0.0))
    out = np.zeros((4, 2))
    _give_way(centre, healthy, np.zeros(2), np.array([0.0, 0.4]), air, air_v, np.full(9, 3), 9,
              3.5, 40.0, 4.5, out)
    # lane: failed members span x in [-1.5, 1.5], widened by 3.5 -> [-5, 5]; the middle group
    # steps to the right edge (a tie goes right), its right neighbour moves on to keep 4.5 m
    np.testing.assert_allclose(out[1], [5.0, 0.0])
    np.testing.assert_allclose(out[2], [0.5, 0.0])
    np.testing.assert_allclose(out[0], [0.0, 0.0])
    np.testing.assert_allclose(out[3], [0.0, 0.0])  # the broken-down group itself is not moved


def test_give_way_ignores_a_group_that_has_passed_or_is_beyond_the_horizon():
    centre = _row([0.0])
    healthy = np.array([True])
    out = np.zeros((1, 2))
    for fy in (-8.0, 30.0):  # passed (below the row) / 30 m upstream: 75 s away at 0.4 m/s > 40 s
        air, air_v = _failed_block(0.0, fy, v=(0.0, 0.0))
        _give_way(centre, healthy, np.zeros(2), np.array([0.0, 0.4]), air, air_v, np.zeros(9, dtype=np.int64), 9,
                  3.5, 40.0, 4.5, out)
        np.testing.assert_allclose(out, 0.0)


def test_ray_blocked_by_inflated_circle_and_inside_rule():
    obs_c = np.array([[5.0, 0.0]])
    obs_r = np.array([1.0])
    args = (obs_c, obs_r, 3.0, 15.0, 0.8, NO_AIR, 0, 0.2)
    assert _ray_blocked(0.0, 0.0, 1.0, 0.0, 10.0, *args)          # straight through
    assert not _ray_blocked(0.0, 4.5, 1.0, 0.0, 10.0, *args)      # passes 4.5 m from the centre > 1 + 3
    assert not _ray_blocked(0.0, 0.0, -1.0, 0.0, 10.0, *args)     # heading away
    assert not _ray_blocked(0.0, 0.0, 1.0, 0.0, 1.0, *args)       # too short to reach it
    # inside the inflated circle (surface gap 1.5 m < 3): along the obstacle is allowed, deeper is not
    assert not _ray_blocked(5.0, 2.5, 1.0, 0.0, 5.0, *args)
    assert _ray_blocked(5.0, 2.5, 0.0, -1.0, 5.0, *args)
    # a broken-down aircraft is an obstacle circle too
    air = np.array([[0.0, 5.0]])
    assert _ray_blocked(0.0, 0.0, 0.0, 1.0, 10.0, obs_c, obs_r, 3.0, 15.0, 0.8, air, 1, 0.2)


def _one_group(c_pos, prm: PlannerParams, obs=((5.0, 0.0, 1.5),), state=None, offset=None):
    """A single 1-UAV 'group' at c_pos whose block centre is at the origin (q^r = 0)."""
    pos = np.array([c_pos], dtype=float)
    vel = np.zeros((1, 2))
    obs_a = np.array(obs, dtype=float).reshape(-1, 3)
    state = np.zeros((1, N_PLAN_STATE)) if state is None else state
    offset = np.zeros((1, 4)) if offset is None else offset
    plan_detours(pos, vel, np.array([True]), np.array([False]), np.zeros(1, dtype=np.int64), np.zeros((1, 2)),
                 np.array([10.0, 0.0]) * 0.0, np.array([0.4, 0.0]), np.ascontiguousarray(obs_a[:, :2]),
                 np.ascontiguousarray(obs_a[:, 2]), pack_planner_params(prm), state, offset)
    return state, offset


def test_stuck_group_gets_a_detour_clear_of_the_obstacle_and_rate_limited():
    prm = PlannerParams(stuck_s=3.0, offset_rate=0.3, period=1.0)
    state, offset = None, None
    for _ in range(2):  # not stuck yet (2 s without progress < stuck_s): no offset
        state, offset = _one_group((10.0, 0.0), prm, state=state, offset=offset)
        np.testing.assert_allclose(offset, 0.0)
    state, offset = _one_group((10.0, 0.0), prm, state=state, offset=offset)
    assert state[0, 0] != 0.0  # a side was chosen
    assert math.hypot(*offset[0, :2]) == pytest.approx(0.3)  # moved toward the plan at 0.3 m/s for 1 s
    for _ in range(60):
        state, offset = _one_group((10.0, 0.0), prm, state=state, offset=offset)
    # the planned waypoint W = T + offset is off the line through the obstacle
    w = offset[0, :2]
    seg = w - np.array([10.0, 0.0])
    assert not _ray_blocked(10.0, 0.0, *(seg / np.linalg.norm(seg)), float(np.linalg.norm(seg)),
                            np.array([[5.0, 0.0]]), np.array([1.5]), 3.0, 15.0, 0.8, NO_AIR, 0, 0.2)


def test_group_with_a_clear_way_gets_no_detour():
    prm = PlannerParams(stuck_s=0.0)
    state, offset = _one_group((0.0, 10.0), prm)
    np.testing.assert_allclose(offset, 0.0)


def _small_c(planner):
    doc = {
        "name": "small-c", "seed": 2,
        "structure": {"a": 4, "b": 4, "block_size": [3, 3]},
        "reference": {"start_centre": [0.0, 0.0], "velocity": [0.24, 0.32]},
        "time": {"dt": 0.05, "t_end": 120.0},
        "breakdown": {"t": 20.0, "middle": 1},
        "planner": planner,
    }
    return mission_from_mapping(doc, "small-c")


def test_disabled_planner_never_shifts_a_slot():
    r = run_mission(_small_c({"enabled": False}))
    assert np.all(r.detour == 0.0)


def test_give_way_shifts_slots_only_while_a_broken_down_group_crosses():
    r = run_mission(_small_c({}))
    shift = np.hypot(r.detour[:, :, 0], r.detour[:, :, 1])
    assert shift.max() > 1.0  # some group opened a lane
    assert np.all(shift[r.t < 20.0] == 0.0)  # nothing before the breakdown
    np.testing.assert_allclose(shift[-1], 0.0)  # and every lane closed again
    # offsets move at most offset_rate (0.3 m/s) x planning period (1 s) between plans
    step = np.abs(np.diff(r.detour, axis=0)).max()
    assert step <= 0.3 + 1e-6


def test_let_through_moves_only_the_groups_on_the_lagging_groups_way():
    from swarm.detour import _let_through

    # block centres (q^r = 0): group 0 lags 12 m south of its block at (0, 0); group 1 sits on
    # its way at (0, -6), group 2 beside the way at (9, -6), group 3 beyond the target at (0, 6)
    centre = np.array([[0.0, 0.0], [0.0, -6.0], [9.0, -6.0], [0.0, 6.0]])
    pos = np.array([[0.0, -12.0], [0.0, -6.0], [9.0, -6.0], [0.0, 6.0]])
    group = np.arange(4)
    alive = np.ones(4, dtype=bool)
    failed = np.zeros(4, dtype=bool)
    cnt = np.ones(4, dtype=np.int64)
    out = np.zeros((4, 2))
    lagging = np.array([True, False, False, False])
    _let_through(pos, alive, failed, group, centre, cnt, pos[:, 0].copy(), pos[:, 1].copy(), np.zeros(2),
                 lagging, 3.5, 4.5, out)
    # the lagging group's half-width is 0 here (one member), so group 1 steps 3.5 m across the
    # track, along the x axis; nobody else moves
    assert abs(out[1, 0]) == pytest.approx(3.5) and out[1, 1] == 0.0
    np.testing.assert_allclose(out[[0, 2, 3]], 0.0)
    # no lagging group lets nothing happen
    out[:] = 0.0
    _let_through(pos, alive, failed, group, centre, cnt, pos[:, 0].copy(), pos[:, 1].copy(), np.zeros(2),
                 np.zeros(4, dtype=bool), 3.5, 4.5, out)
    np.testing.assert_allclose(out, 0.0)


def _plan_groups(pos, centre, prm: PlannerParams, state, offset, obs=((60.0, 60.0, 1.0),)):
    """One planning step for 1-UAV groups (group g = UAV g) with block centres ``centre`` (q^r = 0)."""
    n = pos.shape[0]
    obs_a = np.array(obs, dtype=float).reshape(-1, 3)
    plan_detours(np.ascontiguousarray(pos, dtype=float), np.zeros((n, 2)), np.ones(n, dtype=bool),
                 np.zeros(n, dtype=bool), np.arange(n, dtype=np.int64), centre, np.zeros(2), np.array([0.4, 0.0]),
                 np.ascontiguousarray(obs_a[:, :2]), np.ascontiguousarray(obs_a[:, 2]), pack_planner_params(prm),
                 state, offset)


@pytest.mark.parametrize("rejoin", [0.0, 3.0])
def test_a_group_left_behind_after_its_detour_is_released_is_let_through_again(rejoin):
    # group 0 is 8 m south of its block at (0, 0) after a detour (side +1, 20 s without progress);
    # its straight way is clear of obstacles (one far away) but group 1 sits on it, on its own
    # block at (0, -4); group 2 is elsewhere (beside the way, 9 m east)
    centre = np.array([[0.0, 0.0], [0.0, -4.0], [9.0, -4.0]])
    pos = np.array([[0.0, -8.0], [0.0, -4.0], [9.0, -4.0]])
    prm = PlannerParams(stuck_s=10.0, release_s=5.0, rejoin_error=rejoin)
    state = np.zeros((3, N_PLAN_STATE))
    state[0] = [1.0, 0.0, 8.0, 20.0, 0.0]  # side left, clear 0 s, reference error 8 m, stalled 20 s
    offset = np.zeros((3, 4))
    sides = []
    shift1 = []
    for _ in range(12):  # the group does not move: no progress
        _plan_groups(pos, centre, prm, state, offset)
        sides.append(state[0, 0])
        shift1.append(float(np.hypot(*offset[1, :2])))
    # the obstacle detour is released after release_s of a clear direct way, the group stays behind
    assert sides[3] == 1.0 and sides[4] == 0.0
    np.testing.assert_allclose(offset[[0, 2]], 0.0)
    if rejoin == 0.0:  # the old planner: nothing re-engages it
        np.testing.assert_allclose(shift1, 0.0)
        assert state[0, 4] == 0.0
        return
    # once released (side 0) and still stalled far behind: rejoining, the group on its way steps aside
    assert state[0, 4] == 1.0
    assert shift1[3] == 0.0 and shift1[-1] > 1.0
    assert abs(offset[1, 0]) > 1.0 and offset[1, 1] == 0.0  # across the track (along x)
    # back within min_error of its block: the flag drops and the other group returns to its block
    pos[0] = [0.0, -0.5]
    for _ in range(30):
        _plan_groups(pos, centre, prm, state, offset)
    assert state[0, 4] == 0.0
    np.testing.assert_allclose(offset, 0.0)


def test_rejoin_error_is_validated_and_scales_as_a_length():
    from gcs.mission.scale import factor_of

    with pytest.raises(ValueError, match="rejoin_error"):
        PlannerParams(rejoin_error=-1.0)
    assert factor_of(PlannerParams, "rejoin_error", 50.0, 20.0) == pytest.approx(50.0)


def test_gap_circles_close_only_the_gaps_narrower_than_the_width() -> None:
    from swarm.detour import gap_circles

    # radii 1 and 2, centres 7 m apart: a 4 m gap between x = 1 and x = 5
    obs_c = np.array([[0.0, 0.0], [7.0, 0.0], [30.0, 0.0]])
    obs_r = np.array([1.0, 2.0, 1.0])
    cc, rr = gap_circles(obs_c, obs_r, 4.6)
    np.testing.assert_allclose(cc, [[3.0, 0.0]])
    np.testing.assert_allclose(rr, [2.0])  # it touches both surfaces
    assert gap_circles(obs_c, obs_r, 4.0)[1].shape == (0,)
    assert gap_circles(obs_c, obs_r, -np.inf)[1].shape == (0,)


def test_a_pinch_closed_to_the_planner_blocks_the_ray_through_it() -> None:
    from swarm.detour import gap_circles

    obs_c = np.array([[0.0, 10.0], [7.0, 10.0]])
    obs_r = np.array([1.0, 2.0])
    args = (3.0, 15.0, 0.8, NO_AIR, 0, 0.2)
    # straight up through the middle of the 4 m gap (x = 3): 2 m from both surfaces, already blocked by the
    # 3 m clearance; from inside the inflated circles (1.5 m below the gap) only a ray that gets deeper is blocked
    start = (3.0, 8.5)
    assert not _ray_blocked(*start, 0.0, 1.0, 8.0, obs_c, obs_r, *args)  # the inside rule lets it through
    cc, rr = gap_circles(obs_c, obs_r, 4.6)
    assert _ray_blocked(*start, 0.0, 1.0, 8.0, np.vstack([obs_c, cc]), np.concatenate([obs_r, rr]), *args)
    assert PlannerParams().pinch_gap == 0.0 and PlannerParams().pinch_lane == 0.0 and PlannerParams().gap_single == 0.0
    with pytest.raises(ValueError, match="pinch_lane"):
        PlannerParams(pinch_lane=-1.0)
