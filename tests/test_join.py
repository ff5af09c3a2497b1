"""Late groups (a mission's ``join:``): mission validation and the block picker, the one vehicle model's
launch, the in-process run, the metrics, the ground station (sans-I/O) and the dashboard with groups
that appear during the flight."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rich.console import Console

from gcs.engine.runner import run_mission
from gcs.mission.initial import initial_state
from gcs.mission.load import load_mission, mission_from_mapping
from gcs.mission.schema import MissionError
from gcs.report.outputs import compute_indicators, join_summary, trajectory_from_result
from swarm.metrics import in_formation
from vehicle_sim.layout import allocate
from vehicle_sim.model import (
    SP_RATE,
    FleetParams,
    apply_launches,
    drain_collisions,
    fleet_step,
    limits_uniform,
    new_collision_log,
    new_pair_work,
    new_state,
    new_stats,
)

ROOT = Path(__file__).resolve().parents[1]
MINI_JOIN = ROOT / "tests" / "mavlink" / "mini-join.yaml"
PAPER_A = ROOT / "missions" / "paper-a-free.yaml"


def _paper_a(join: list[dict[str, Any]]) -> dict[str, Any]:
    data = yaml.safe_load(PAPER_A.read_text())
    data["join"] = join
    return data


# ------------------------------------------------------------------ mission


def test_join_groups_get_blocks_and_are_the_last_rows() -> None:
    m = mission_from_mapping(_paper_a([{"t": 30.0, "at": [10.0, -40.0]}, {"t": 60.0, "at": [-15.0, -20.0]},
                                       {"t": 90.0, "at": [35.0, -30.0], "block": [1, 5]}]), "x.yaml")
    assert m.n_base == 360 and m.n_uav == 387 and m.structure.n_groups == 43
    assert [(j.group, j.block, j.picked) for j in m.join] == [(40, (1, 1), True), (41, (3, 1), True),
                                                             (42, (1, 5), False)]
    # the structure's own aircraft keep their rows, slots and groups; the joins are appended block by block
    base = mission_from_mapping(_paper_a([]), "x.yaml")
    assert np.array_equal(m.structure.slot[:360], base.structure.slot)
    assert np.array_equal(m.structure.group[360:], np.repeat([40, 41, 42], 9))
    lt = m.launch_times()
    assert np.all(np.isneginf(lt[:360])) and np.array_equal(lt[360:], np.repeat([30.0, 60.0, 90.0], 9))
    # block (1, 1) holds the slots of global rows/columns 1..3
    assert np.allclose(np.sort(m.structure.slot[m.structure.group == 40], axis=0).max(axis=0), [3.0, 3.0])
    # the initial draws of the others are those of the same mission without the joins
    pos, phi, v = initial_state(m)
    pb, phb, vb = initial_state(base)
    assert np.array_equal(pos[:360], pb) and np.array_equal(phi[:360], phb) and np.array_equal(v[:360], vb)
    # the joiners wait in their block's pattern about `at`, with the reference velocity
    assert np.allclose(pos[360:369].mean(axis=0), [10.0, -40.0])
    assert np.allclose(v[360:], 0.4) and np.allclose(phi[360:], math.atan2(0.32, 0.24))


def test_block_picker_takes_named_blocks_first_then_the_nearest_in_launch_order() -> None:
    # the second join (launched first) picks before the first; the third names (1, 1), the nearest to both
    m = mission_from_mapping(_paper_a([{"t": 60.0, "at": [10.0, -40.0]}, {"t": 30.0, "at": [10.0, -40.0]},
                                       {"t": 90.0, "at": [60.0, -60.0], "block": [1, 1]}]), "x.yaml")
    picked = {j.group: j.block for j in m.join}
    assert picked[42] == (1, 1)
    assert picked[41] == (1, 3) and picked[40] == (1, 5), picked  # edge blocks first, then the nearest
    again = mission_from_mapping(_paper_a([{"t": 60.0, "at": [10.0, -40.0]}, {"t": 30.0, "at": [10.0, -40.0]},
                                           {"t": 90.0, "at": [60.0, -60.0], "block": [1, 1]}]), "x.yaml")
    assert [j.block for j in again.join] == [j.block for j in m.join]


@pytest.mark.parametrize("join, field, words", [
    ({"t": 400.0, "at": [0.0, -60.0]}, "join[0].t", "inside the run"),
    ({"t": 0.0, "at": [0.0, -60.0]}, "join[0].t", "inside the run"),
    ({"t": 30.01, "at": [0.0, -60.0]}, "join[0].t", "multiple of time.dt"),
    ({"at": [0.0, -60.0]}, "join[0].t", "is required"),
    ({"t": 30.0}, "join[0].at", "is required"),
    ({"t": 30.0, "at": [0.0]}, "join[0].at", "list of 2 numbers"),
    ({"t": 30.0, "at": [0.0, -60.0], "velocity": [2.0, 0.0]}, "join[0].velocity", "outside the airframe"),
    ({"t": 30.0, "at": [0.0, -60.0], "block": [1, 2]}, "join[0].block", "l + k odd"),
    ({"t": 30.0, "at": [0.0, -60.0], "block": [9, 1]}, "join[0].block", "outside the 8 x 10 structure"),
    ({"t": 30.0, "at": [0.0, -60.0], "block": [1]}, "join[0].block", "[l, k]"),
    ({"t": 30.0, "at": [0.0, -60.0], "block": [1, 1], "block_size": [3, 2]}, "join[0].block_size", "holds 3 x 3"),
    ({"t": 30.0, "at": [0.0, -60.0], "block_size": [2, 2]}, "join[0].block", "no free reserved block of 2 x 2"),
    ({"t": 30.0, "at": [0.0, -60.0], "colour": "red"}, "join[0].colour", "unknown key"),
    ({"t": 30.0, "at": [32.2, 4.6]}, "join[0].at", "nominal slots"),
])
def test_invalid_join_entries_name_the_field(join: dict[str, Any], field: str, words: str) -> None:
    with pytest.raises(MissionError) as ei:
        mission_from_mapping(_paper_a([join]), "m.yaml")
    msg = str(ei.value)
    assert msg.startswith(f"m.yaml: {field}: ") and words in msg and "\n" not in msg, msg


def test_invalid_join_lists() -> None:
    cases = [
        ({"join": {"t": 1}}, "m.yaml: join: must be a list"),
        ({"join": [5]}, "m.yaml: join[0]: must be a mapping"),
        ({"join": [{"t": 30.0, "at": [0.0, -60.0], "block": [1, 1]}, {"t": 60.0, "at": [-30.0, -20.0], "block": [1, 1]}]},
         "m.yaml: join[1].block: block (1, 1) is already given to join[0]"),
        ({"join": [{"t": 30.0, "at": [0.0, -60.0]}, {"t": 32.0, "at": [0.5, -60.0]}]},
         "m.yaml: join[1]: its launch overlaps join[0]'s"),
        ({"join": [{"t": 30.0, "at": [0.0, -60.0]}], "obstacles": {"circles": [{"centre": [1.0, -61.0], "radius": 1.0}]}},
         "m.yaml: join[0].at: the launch layout comes within"),
    ]
    for extra, start in cases:
        data = _paper_a([])
        data.update(extra)
        with pytest.raises(MissionError) as ei:
            mission_from_mapping(data, "m.yaml")
        assert str(ei.value).startswith(start), (extra, str(ei.value))


def test_a_full_structure_has_no_block_left() -> None:
    data = yaml.safe_load(MINI_JOIN.read_text())  # 2 x 2 blocks: two reserved blocks, (1, 1) and (2, 2)
    data["join"] = [{"t": 5.0, "at": [-9.0, -4.0]}, {"t": 10.0, "at": [-20.0, -4.0]}, {"t": 15.0, "at": [-30.0, -4.0]}]
    with pytest.raises(MissionError, match=r"join\[2\]\.block: no free reserved block is left"):
        mission_from_mapping(data, "m.yaml")


def test_relabelling_a_join_mission_is_refused() -> None:
    with pytest.raises(MissionError, match="relabel"):
        load_mission(MINI_JOIN).relabelled(1)


def test_run_drops_joins_after_its_end(tmp_path: Path) -> None:
    from gcs.cli.run import _write_mission
    from gcs.cli.sim import mission_data_as_flown

    out = tmp_path / "m.yaml"
    _write_mission(str(ROOT / "missions" / "paper-d-join.yaml"), out, 1, "ltm", 70.0, mission_data_as_flown)
    m = load_mission(out)
    assert [j.t for j in m.join] == [30.0, 60.0] and m.time.t_end == 70.0


# ------------------------------------------------------------------ the vehicle model


def _fleet(pos: np.ndarray, launch_t: np.ndarray) -> tuple[Any, ...]:
    n = pos.shape[0]
    s = new_state(n, pos=pos, phi=np.zeros(n), v=np.full(n, 0.4), sp_kind=np.full(n, SP_RATE), launch_t=launch_t)
    lim = np.tile(np.array([0.2, 1.0, 0.5, 2.0, 98.0665, np.inf]), (n, 1))
    fp = allocate(FleetParams, {"N": n, "K": 0}, dt=0.05, d_coll=0.4, r_coll=0.2, lim_uniform=limits_uniform(lim),
                  lim=lim, obs_c=np.zeros((0, 2)), obs_r=np.zeros(0))
    return s, fp, new_pair_work(n), new_collision_log(16), new_stats()


def test_an_aircraft_waiting_for_its_launch_is_not_there() -> None:
    """Aircraft 1 waits on top of aircraft 0's path: nothing sees it, nothing hits it, it does not move, until
    its launch; then it flies from where it waited (and here collides at once)."""
    s, fp, pw, ev, st = _fleet(np.array([[0.0, 0.0], [0.2, 0.0]]), np.array([-math.inf, 1.0]))
    assert list(s.launched) == [True, False] and list(s.alive) == [True, False]
    for k in range(20):  # 0.0 .. 0.95 s
        assert fleet_step(k * 0.05, s, fp, pw, ev, st) == 0
    assert drain_collisions(ev) == [] and st.min_sep[0] == math.inf
    assert np.allclose(s.pos[1], [0.2, 0.0]) and s.path[1] == 0.0 and not s.alive[1]
    assert fleet_step(20 * 0.05, s, fp, pw, ev, st) == 0  # t = 1.0: launched at the start of the step
    assert s.launched[1]
    hits = drain_collisions(ev)
    assert [(e.i, e.j, e.kind) for e in hits] == [(0, 1, "aircraft")] and abs(hits[0].t - 1.05) < 1e-9
    # a collided aircraft is never launched again
    assert apply_launches(s, 2.0) == 0 and not s.alive[1] and not s.alive[0]


def test_launches_are_applied_once_and_cheaply() -> None:
    s, *_ = _fleet(np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), np.array([-math.inf, 2.0, 3.0]))
    assert apply_launches(s, 1.0) == 0 and s.ln_next[0] == 2.0
    assert apply_launches(s, 2.0) == 1 and s.ln_next[0] == 3.0
    assert apply_launches(s, 3.0) == 1 and s.ln_next[0] == math.inf and s.alive.all()
    assert apply_launches(s, 4.0) == 0


# ------------------------------------------------------------------ in-process


@pytest.fixture(scope="module")
def mini_join_run() -> Any:
    return run_mission(load_mission(MINI_JOIN))


def test_joined_group_flies_into_its_block_in_process(mini_join_run: Any) -> None:
    res = mini_join_run
    tr = trajectory_from_result(res)
    assert res.collisions == ()
    doc = join_summary(tr, res.mission)
    (g,) = doc["groups"]
    assert g["group"] == 2 and g["block"] == [1, 1] and g["block_picked"] and g["t_launch"] == 5.0
    assert g["alive_end"] == 9 and g["in_formation_end"] == 9 and g["e_pos_final_max"] < 0.05, g
    assert math.isfinite(g["time_to_slots"]) and g["time_to_slots"] < 40.0
    # before its launch the group is not alive in the log; afterwards it is
    alive = tr.f("alive")[:, 18:]
    assert not alive[tr.t < 5.0 - 1e-9].any() and alive[tr.t > 5.0 + 1e-9].all()
    ind = compute_indicators(tr)
    assert ind.gamma == 1.0 and ind.reached_b == 1.0 and ind.e_pos_final_max < 0.05


def test_the_structure_flies_unchanged_until_the_launch(mini_join_run: Any) -> None:
    """Aircraft waiting for their launch are invisible: until t = 5 s the structure's own aircraft fly exactly
    (bit for bit) what they fly in the same mission without the join."""
    data = yaml.safe_load(MINI_JOIN.read_text())
    del data["join"]
    plain = run_mission(mission_from_mapping(data, "plain.yaml"))
    res = mini_join_run
    before = res.t <= 5.0 + 1e-9
    assert np.array_equal(res.log[before][:, :18], plain.log[before]), "a waiting aircraft changed the others' flight"
    assert not np.array_equal(res.log[~before][:, :18], plain.log[~before])  # after it, the joiners are sensed


def test_in_formation_mask_counts_a_joiner_from_when_it_reaches_its_slot() -> None:
    t = np.arange(6.0)
    qr = np.zeros((6, 2))
    slot = np.zeros((2, 2))
    pos = np.zeros((6, 2, 2))
    pos[:, 1, 0] = [5.0, 5.0, 3.0, 0.5, 1.0, 0.1]  # launched at t = 1, within 0.75 m first at t = 3
    mask = in_formation(t, pos, qr, slot, np.array([-math.inf, 1.0]), 0.75)
    assert mask[:, 0].all() and list(mask[:, 1]) == [False, False, False, True, True, True]


# ------------------------------------------------------------------ ground station (sans-I/O) and dashboard


def _status(g: int, assigned: bool) -> Any:
    from protocol.dialects import fwswarm as fwd

    return fwd.MAVLink_fwswarm_group_status_message(0, g, 0, int(assigned), 9, 9, 1, 0, 0, 0, 0, 0, 0)


def test_ground_station_waits_for_a_late_group_from_its_launch_frame() -> None:
    from gcs.dashboard.render import render
    from gcs.station.core import GroundStation, StationConfig

    m = load_mission(MINI_JOIN)
    st = GroundStation(m, StationConfig(rate=20.0, lockstep=True, tick_every=5))
    assert list(st.first_frame[:18]) == [0] * 18 and list(st.first_frame[18:]) == [100] * 9
    for i in range(18):
        st.identify(i, i % 9 + 1, 0xF10000 + i)
    now = 0.0
    for g in range(3):
        st.on_controller_message(g, _status(g, assigned=g < 2), ("127.0.0.1", 9000 + g), now)
    ticks = st.first_ticks()  # the late group's controller is not assigned: the start does not wait for it
    assert sorted(ticks) == [0, 1, 2]
    pos, _, _ = initial_state(m)

    def report(i: int, f: int) -> None:  # NED, as the vehicles send it
        st.on_vehicle_position(i, st.frame_ms(f), float(pos[i, 1]), float(pos[i, 0]), 0.32, 0.24)

    snaps = []
    for f in range(0, 101):
        for i in range(18):
            report(i, f)
        if f == 100:
            assert st.closable(now) == -1 and st.closable(now + 1.0) == -1  # waits for the late group
            assert st.waiting_for(100)[18:].all() and not st.waiting_for(100)[:18].any()
            for i in range(18, 27):
                st.identify(i, i - 17, 0xF10000 + i)
                report(i, f)
        assert st.closable(now) == f
        st.close_frame(f, now)
        if f == 99:
            assert [g.state for g in st.group_statuses()] == ["ok", "ok", "waiting"]
            snaps.append(st.snapshot(wall_time=1.0, realtime_factor=1.0, msgs_in_per_s=0.0, msgs_out_per_s=0.0,
                                     loss=0.0))
    joins = [e for e in st.events if e.kind == "join"]
    assert [(e.t, e.who) for e in joins] == [(5.0, 2)] and "block (1, 1)" in joins[0].detail
    assert [g.state for g in st.group_statuses()] == ["ok", "ok", "ok"]
    snaps.append(st.snapshot(wall_time=2.0, realtime_factor=1.0, msgs_in_per_s=0.0, msgs_out_per_s=0.0, loss=0.0))
    # its controller is assigned its block's slots once its members are known
    slots = [msg for msg in st.assignment_messages(2, now) if msg.get_type() == "FWSWARM_SLOT"]
    assert len(slots) == 9 and sorted((s.slot_x, s.slot_y) for s in slots)[0] == (0.0, 0.0)
    assert max(s.slot_x for s in slots) == 3.0 and {s.group_id for s in slots} == {2}
    # the dashboard draws the group waiting (no positions yet) and after it appeared
    for snap in snaps:
        for w, h in ((80, 24), (200, 60)):
            con = Console(width=w, height=h, record=True, color_system="truecolor", force_terminal=True)
            con.print(render(snap, w, h))
            text = con.export_text()
            assert len(text.splitlines()) <= h
    assert "waiting" in _full_text(snaps[0]) and "waiting" not in _full_text(snaps[1])


def _full_text(snap: Any) -> str:
    from gcs.dashboard.render import render

    con = Console(width=200, height=60, record=True, force_terminal=True)
    con.print(render(snap, 200, 60))
    return con.export_text()


def test_join_summary_of_a_run_without_join_is_absent(mini_join_run: Any) -> None:
    from gcs.report.outputs import metrics_dict

    tr = trajectory_from_result(mini_join_run)
    doc = metrics_dict(tr, compute_indicators(tr), mission=mini_join_run.mission)
    assert doc["join"]["n_groups"] == 1 and doc["join"]["all_in_formation_end"]
    plain = copy.copy(tr)
    object.__setattr__(plain, "launch_t", None)
    assert "join" not in metrics_dict(plain, compute_indicators(plain))
