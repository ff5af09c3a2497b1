"""Aircraft that start on the ground (``mavlink.start: ground``, as ArduPlane SITL instances do): the mission key's
checks, the controller's take-off steps against the simulated autopilot sans-I/O (arm, TAKEOFF, the climb to
90 % of TKOFF_ALT, GUIDED; every command ACK-checked and retried when its ACK is lost), the station starting the
formation flight only when every group is up, and ``tests/mavlink/sitl-ground.yaml`` (2 groups of 9) flown
through ``fwswarm run`` against the ``arduplane-sitl`` profile with real processes and UDP."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav
from run_helpers import fwswarm_run

from gcs.controller.group import BRINGUP_GROUND, CLIMB_SHARE, GroupController
from gcs.mission.load import load_mission, mission_from_mapping
from gcs.mission.schema import MissionError
from gcs.mission.vehicles import sim_config_from_mission
from gcs.report.outputs import load_trajectory
from gcs.station.core import GroundStation, StationConfig
from protocol.dialects import fwswarm as fwd
from vehicle_sim.autopilot import PlaneMode
from vehicle_sim.core import AutopilotCore

ROOT = Path(__file__).resolve().parents[2]
GROUND = ROOT / "tests" / "mavlink" / "sitl-ground.yaml"


def _mapping() -> dict[str, Any]:
    return yaml.safe_load(GROUND.read_text(encoding="utf-8"))


@pytest.mark.parametrize("change, words", [
    ({"start": "runway"}, "must be air or ground"),
    ({"clock": "lockstep"}, "realtime"),
    ({"timing": "frames"}, "timing: arrival"),
])
def test_start_key_is_checked_with_one_line_naming_it(change: dict[str, str], words: str) -> None:
    data = _mapping()
    data["mavlink"].update(change)
    with pytest.raises(MissionError) as exc:
        mission_from_mapping(data, "g.yaml")
    msg = str(exc.value)
    assert msg.startswith("g.yaml: mavlink.start: ") and words in msg and "\n" not in msg


def test_start_defaults_to_air_and_ground_refuses_join_groups() -> None:
    assert load_mission(ROOT / "missions" / "arduplane-field.yaml").mavlink_start == "air"
    assert load_mission(GROUND).mavlink_start == "ground"
    data = _mapping()
    data["join"] = [{"t": 5.0, "at": [-20.0, -20.0], "velocity": [0.24, 0.32]}]
    with pytest.raises(MissionError, match="mavlink.start: ground cannot be combined with join"):
        mission_from_mapping(data, "g.yaml")


@pytest.mark.parametrize("cmd", [["run", "--clock", "lockstep", "--no-dashboard"], ["sim", "--observation", "mavlink"],
                                 ["gcs", "--clock", "lockstep", "--no-dashboard", "--vehicles",
                                  "udpout:127.0.0.1:5760-5777"]])
def test_ground_start_needs_real_time(cmd: list[str], tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", cmd[0], str(GROUND), *cmd[1:], "--out", str(out),
                           "--no-figures"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "mavlink.start: ground" in lines[0] and "real" in lines[0], proc.stderr
    assert not (out / "metrics.json").exists()


# ---------------------------------------------------------------- the controller's take-off steps, sans-I/O
def _wire(msg: Any, sysid: int, compid: int) -> Any:
    """Encode ``msg`` as ``sysid``/``compid`` and decode it again (real headers)."""
    return mav.MAVLink(None, 0, 0).decode(bytearray(msg.pack(mav.MAVLink(None, sysid, compid))))


def _assigned_controller(m: Any, g: int = 0) -> tuple[GroupController, GroundStation]:
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival"))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(g, m, rate=10.0, lockstep=False, tick_every=st.cfg.tick_every)
    st.on_controller_message(g, fwd.MAVLink_fwswarm_group_status_message(0, g, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                             "ctl", 0.0)
    gcs_end, ctl_end = fwd.MAVLink(None, 255, 190), fwd.MAVLink(None, ctl.sysid, 191)
    to_ctl = list(st.assignment_messages(g, 0.0))
    while to_ctl:  # the assignment, the fence and the route mission, answered both ways
        dec = ctl_end.decode(bytearray(to_ctl.pop(0).pack(gcs_end)))
        for _, r in ctl.on_gcs_message(dec, "gcs", 0.0):
            to_ctl += st.on_controller_message(g, gcs_end.decode(bytearray(r.pack(ctl_end))), "ctl", 0.0)
    assert ctl.assigned and ctl.steps == BRINGUP_GROUND
    return ctl, st


def _member_streams(ctl: GroupController, core: AutopilotCore, glob: dict[int, int], now: float) -> list[Any]:
    """Every member's streams of one frame, heartbeat and position (with its altitude), fed to ``ctl``: replies."""
    out: list[Any] = []
    for k, i in glob.items():
        for name in ("HEARTBEAT", "GLOBAL_POSITION_INT"):
            out += ctl.on_vehicle_message(k, _wire(core.message_now(i, name), int(core.fleet.ident.sysid[i]), 1), now)
    return out


def test_controller_takes_off_then_switches_to_guided_retrying_lost_acks() -> None:
    m = load_mission(GROUND)
    ctl, st = _assigned_controller(m)
    core = AutopilotCore(sim_config_from_mission(m, profile="arduplane-sitl", clock="realtime"))
    fl = core.fleet
    members = ctl._members()
    glob = {mem.index: mem.aircraft for mem in members}
    dropped: set[tuple[int, str]] = set()
    got: dict[int, list[tuple[str, float]]] = {i: [] for i in glob.values()}  # commands each aircraft received

    def to_member(k: int, msg: Any, now: float) -> list[tuple[Any, Any]]:
        i = glob[k]
        dec = _wire(msg, 250, 191)
        if dec.get_type() == "COMMAND_LONG":
            cmd = int(dec.command)
            if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                got[i].append(("arm", float(fl.s.alt[i])))
            elif cmd == mav.MAV_CMD_DO_SET_MODE:
                got[i].append((f"mode{int(dec.param2)}", float(fl.s.alt[i])))
        out: list[tuple[Any, Any]] = []
        for r in core.handle_message(i, dec, "ctl", now):
            if r.get_type() == "COMMAND_ACK":
                what = {mav.MAV_CMD_COMPONENT_ARM_DISARM: "arm", mav.MAV_CMD_DO_SET_MODE: "mode"}.get(int(r.command))
                key = (i, f"{what}{int(fl.s.mode[i])}")
                if what is not None and key not in dropped and (what == "arm" or fl.s.mode[i] == 13):
                    dropped.add(key)  # the first ACK of the arm and of TAKEOFF is lost on the link
                    continue
            out += ctl.on_vehicle_message(k, _wire(r, int(fl.ident.sysid[i]), 1), now)
        return out

    now = 0.0
    pending: list[tuple[Any, Any]] = []
    for _ in range(1200):  # up to 120 s
        pending += ctl.poll(now)
        while pending:
            k, msg = pending.pop(0)
            if isinstance(k, int):
                pending += to_member(k, msg, now)
        core.step_frame()
        now += 0.1
        pending += _member_streams(ctl, core, glob, now)
        if ctl.flying:
            break
    assert ctl.flying and ctl.state() == fwd.FWSWARM_CONTROLLER_FLYING
    for mem in members:
        i = glob[mem.index]
        assert mem.up and mem.tkoff_alt == pytest.approx(100.0)  # read back from the autopilot
        assert fl.s.mode[i] == PlaneMode.GUIDED and fl.s.armed[i] and fl.s.airborne[i]
        seq = [c for c, _ in got[i]]
        # arm and TAKEOFF sent twice each (their first ACK was lost), GUIDED once, in that order
        assert seq == ["arm", "arm", "mode13", "mode13", "mode15"], seq
        assert {(i, "arm0"), (i, "mode13")} <= dropped
        # everything before GUIDED happened on the ground or in the climb; GUIDED only at >= 90 % of TKOFF_ALT
        assert got[i][0][1] == 0.0 and got[i][2][1] == 0.0
        assert got[i][-1][1] >= CLIMB_SHARE * 100.0 - 0.6
    assert not ctl.ready(now) >= 0  # no formation frame before the station's tick 0


def test_members_up_before_t0_fly_the_routes_course_not_a_loiter() -> None:
    """ArduPlane loiters where it enters GUIDED: aircraft 60 m apart on overlapping circles start the formation
    with scrambled headings. Until tick 0 the controller turns each member that is up onto the route's course."""
    m = load_mission(GROUND)
    ctl, _ = _assigned_controller(m)
    core = AutopilotCore(sim_config_from_mission(m, profile="arduplane-sitl", clock="realtime"))
    fl = core.fleet
    members = ctl._members()
    glob = {mem.index: mem.aircraft for mem in members}
    headings: list[int] = []
    now, pending, up_at = 0.0, [], None
    for _ in range(2000):
        pending += ctl.poll(now)
        while pending:
            k, msg = pending.pop(0)
            if not isinstance(k, int):
                continue
            dec = _wire(msg, 250, 191)
            if dec.get_type() == "COMMAND_INT" and int(dec.command) == mav.MAV_CMD_GUIDED_CHANGE_HEADING:
                headings.append(k)
            for r in core.handle_message(glob[k], dec, "ctl", now):
                pending += ctl.on_vehicle_message(k, _wire(r, int(fl.ident.sysid[glob[k]]), 1), now)
        core.step_frame()
        now += 0.1
        pending += _member_streams(ctl, core, glob, now)
        if ctl.flying and up_at is None:
            up_at = now
        if up_at is not None and now - up_at >= 60.0:
            break
    assert up_at is not None and now - up_at >= 60.0
    assert sorted(set(headings)) == sorted(glob)  # every member was sent the course
    route = np.degrees(np.arctan2(m.pr[1], m.pr[0]))
    idx = list(glob.values())
    course = np.degrees(np.arctan2(fl.s.v[idx] * np.sin(fl.s.phi[idx]), fl.s.v[idx] * np.cos(fl.s.phi[idx])))
    off = (course - route + 180.0) % 360.0 - 180.0
    assert np.abs(off).max() < 5.0, off  # on the route's course after a minute, not circling
    assert ctl.ready(now) < 0  # and still no formation frame before the station's tick 0


# ---------------------------------------------------------------- the station: flight starts when all are up
def _status(g: int, state: int) -> Any:
    return fwd.MAVLink_fwswarm_group_status_message(0, g, state, 1, 9, 0, 0, 0, 0, 0, 0, 0, 0)


def test_station_starts_the_formation_only_when_every_group_is_airborne() -> None:
    m = load_mission(GROUND)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", position="global"))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    for g in range(st.n_groups):
        st.on_controller_message(g, _status(g, fwd.FWSWARM_CONTROLLER_BRINGUP), "ctl", 1.0)
    assert st.ctl_assigned.all()
    st.poll(2.0)
    assert st.first_ticks() == {} and st.closable(2.0) == -1  # assigned, but still taking off
    # on the ground and climbing the aircraft report zero or little ground speed: no frame is judged before t = 0
    for i in range(st.n):
        st.on_vehicle_message(i, mav.MAVLink_global_position_int_message(1000, 473977420, 85455940, 488000, 0, 0, 0,
                                                                         0, 0))
    st.on_controller_message(0, _status(0, fwd.FWSWARM_CONTROLLER_FLYING), "ctl", 10.0)
    st.poll(11.0)
    assert st.first_ticks() == {} and st.closable(11.0) == -1
    st.on_controller_message(1, _status(1, fwd.FWSWARM_CONTROLLER_FLYING), "ctl", 12.0)
    st.poll(12.5)
    ticks = st.first_ticks()
    assert sorted(ticks) == [0, 1] and ticks[0][-1].get_type() == "FWSWARM_TICK"
    up = [(e.who, e.t) for e in st.events if e.kind == "airborne"]
    assert up == [(0, pytest.approx(-2.5)), (1, pytest.approx(-0.5))]
    assert not [e for e in st.events if e.kind == "vehicle_lost"]


def test_the_formation_flight_starts_where_the_take_off_left_the_aircraft() -> None:
    """At tick 0 of a ground start the reference moves along its own line by the aircraft's median along-track
    error (the take-off runs and the course hold leave them hundreds of metres ahead), so that the formation does
    not start 300-800 m off its slots; the controllers get the moved FWSWARM_ROUTE with the tick and accept it
    against the route mission uploaded before the take-off."""
    from protocol import frames

    m = load_mission(GROUND)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", position="global"))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    u = np.asarray(m.pr) / np.hypot(*m.pr)
    ahead = 300.0 + 20.0 * np.arange(st.n) / st.n  # 300-320 m ahead of its slot, 7 m to the side
    pos = np.asarray(m.qr0) + st.slot + ahead[:, None] * u + 7.0 * np.array([-u[1], u[0]])
    lat, lon = frames.enu_to_latlon_e7(pos, st.cfg.origin)
    for g in range(st.n_groups):
        st.on_controller_message(g, _status(g, fwd.FWSWARM_CONTROLLER_BRINGUP), "ctl", 1.0)
    for i in range(st.n):
        st.on_vehicle_message(i, mav.MAVLink_global_position_int_message(1000, int(lat[i]), int(lon[i]), 588000,
                                                                         100000, 1760, 1320, 0, 3690))
    for g in range(st.n_groups):
        st.on_controller_message(g, _status(g, fwd.FWSWARM_CONTROLLER_FLYING), "ctl", 10.0)
    st.poll(10.5)
    ticks = st.first_ticks()
    assert sorted(ticks) == [0, 1]
    speed = float(np.hypot(*m.pr))
    assert st.route_shift_s * speed == pytest.approx(float(np.median(ahead)), abs=0.1)
    route = [x for x in ticks[0] if x.get_type() == "FWSWARM_ROUTE"]
    assert len(route) == 1 and route[0].t0_ms == 0
    q0 = np.array([route[0].q0_x, route[0].q0_y])
    assert np.allclose(q0, np.asarray(m.qr0) + np.asarray(m.pr) * st.route_shift_s)
    err = np.hypot(*(pos - (st.qr(0.0) + st.slot)).T)
    assert err.max() < 15.0  # against 300-320 m before the shift
    # the controller takes the moved route with the tick, and it agrees with the route mission of the assignment
    ctl, _ = _assigned_controller(m)
    assert ctl.route_mismatch == ""
    gcs_end, ctl_end = fwd.MAVLink(None, 255, 190), fwd.MAVLink(None, ctl.sysid, 191)
    ctl.on_gcs_message(ctl_end.decode(bytearray(route[0].pack(gcs_end))), "gcs", 11.0)
    assert ctl.route is not None and ctl.route[1:3] == pytest.approx(tuple(q0))
    assert ctl.route_mismatch == ""
    moved = fwd.MAVLink_fwswarm_route_message(ctl.sysid, 191, 0, float(q0[0]) + 5.0, float(q0[1]) - 5.0,
                                              float(m.pr[0]), float(m.pr[1]), st.cfg.origin.lat0,
                                              st.cfg.origin.lon0, st.cfg.origin.alt0)
    ctl.on_gcs_message(ctl_end.decode(bytearray(moved.pack(gcs_end))), "gcs", 11.1)
    assert "not q^r(0)" in ctl.route_mismatch  # off the line: still a configuration error


# ---------------------------------------------------------------- the whole mission, real processes
FORMATION_S = 15.0
"""Seconds of formation flight after the take-off (the mission's t_end is 30 s: shortened for the suite's wall time)."""


@pytest.fixture(scope="module")
def ground_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """sitl-ground.yaml against SITL-like vehicles: ~25 s of take-off, then :data:`FORMATION_S` of formation (~45 s
    of wall time)."""
    out = tmp_path_factory.mktemp("ground") / "out"
    return out, fwswarm_run(GROUND, out, "--profile", "arduplane-sitl", "--tlog", "all", "--t-end", str(FORMATION_S),
                            timeout=600)


def _tlog_states(path: Path) -> tuple[dict[int, list[tuple[int, bool, int]]], dict[int, list[float]]]:
    """Per vehicle system id: the distinct (custom_mode, armed, system_status) of its heartbeats in order, and the
    relative altitudes (m) of its GLOBAL_POSITION_INT, from a station tlog."""
    mlog = mavutil.mavlink_connection(str(path))
    modes: dict[int, list[tuple[int, bool, int]]] = {}
    alts: dict[int, list[float]] = {}
    while True:
        msg = mlog.recv_match()
        if msg is None:
            break
        if msg.get_srcComponent() != 1:
            continue
        s = msg.get_srcSystem()
        if msg.get_type() == "HEARTBEAT":
            x = (int(msg.custom_mode), bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED), int(msg.system_status))
            seq = modes.setdefault(s, [])
            if not seq or seq[-1] != x:
                seq.append(x)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            alts.setdefault(s, []).append(msg.relative_alt / 1000.0)
    return modes, alts


def test_the_swarm_takes_off_from_the_ground_and_flies(
        ground_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, proc = ground_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    events = [json.loads(ln) for ln in (out / "events.jsonl").read_text().splitlines()]
    up = {e["who"]: e["t"] for e in events if e["kind"] == "airborne"}
    assert sorted(up) == [0, 1] and all(t <= 0.0 for t in up.values())
    assert not [e for e in events if e["kind"] in ("vehicle_lost", "collision", "breakdown", "controller_lost")]
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == []
    m = json.loads((out / "metrics.json").read_text())
    assert m["gamma"] == 1.0 and m["n_survived"] == 18
    assert all(g["rejected"] == 0 for g in m["controllers"]["groups"].values())
    # every aircraft: on the ground in MANUAL, disarmed, STANDBY; then TAKEOFF armed; then GUIDED, at 90-100 m
    for net in (0, 1):
        modes, alts = _tlog_states(out / "tlog" / f"net-{net:02d}.tlog")
        assert sorted(modes) == list(range(1, 10))
        for s, seq in modes.items():
            assert seq[0] == (0, False, mav.MAV_STATE_STANDBY), (net, s, seq)
            names = [c for c, _, _ in seq]
            assert names.index(13) < names.index(15) and names[-1] == 15, (net, s, seq)
            assert alts[s][0] == 0.0 and 89.5 <= max(alts[s]) <= 100.5 and alts[s][-1] >= 89.5, (net, s)
    # the formation flight: FORMATION_S in formation, never near a collision
    mission = load_mission(GROUND)
    tr = load_trajectory(out / "trajectory.npz")
    assert tr.t[-1] > FORMATION_S - 1.0
    d = np.linalg.norm(tr.pos[:, :, None, :] - tr.pos[:, None, :, :], axis=3)
    d[:, np.arange(18), np.arange(18)] = np.inf
    assert np.nanmin(d) > 1.5 * mission.metrics.d_coll
    err = np.linalg.norm(tr.pos - tr.qr[:, None, :] - tr.slot[None], axis=2).mean(axis=1)
    # it starts where the take-off left it (the reference moved ~300 m along its line) and keeps its slots
    assert err[0] < 40.0 and err.max() < 60.0 and err[-1] <= err[0] + 5.0, (err[0], err.max(), err[-1])
