"""Bring-up that names what is wrong (``mavlink.bringup_timeout``, ``mavlink.require_all``): an aircraft that never
answers, whose arming is refused or whose take-off falls short is named in a bounded time, the mission flies the
others, and one that comes back is brought up again.

Sans-I/O: a GroupController against the simulated autopilot core (messages encoded and decoded with real
headers), the ground station fed what the controller sends. Real processes: ``fwswarm vehicles`` (SITL-like TCP
serial ports) and ``fwswarm gcs`` with one aircraft's port closed.
"""

from __future__ import annotations

import json
import logging
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from pymavlink.dialects.v20 import common as mav
from run_helpers import free_base

from gcs.controller.group import GroupController, statustext_chunks
from gcs.dashboard.status import AIRCRAFT_LOST, AIRCRAFT_OK
from gcs.mission.load import load_mission, mission_from_mapping
from gcs.mission.schema import MissionError
from gcs.mission.vehicles import sim_config_from_mission
from gcs.station.core import ASSIGN_GRACE_S, GroundStation, StationConfig
from protocol.dialects import fwswarm as fwd
from vehicle_sim.core import AutopilotCore

ROOT = Path(__file__).resolve().parents[2]
GROUND = ROOT / "tests" / "mavlink" / "sitl-ground.yaml"
PREARM = "PreArm: Throttle (RC3) is not neutral; move the stick down to arm"  # > 50 characters: two chunks


def _mapping(**mavlink: Any) -> dict[str, Any]:
    data = yaml.safe_load(GROUND.read_text(encoding="utf-8"))
    data["mavlink"].update(mavlink)
    return data


def test_keys_are_checked_with_one_line_naming_them() -> None:
    m = mission_from_mapping(_mapping(), "g.yaml")
    assert m.mavlink_bringup_timeout == 60.0 and m.mavlink_require_all is False
    m = mission_from_mapping(_mapping(bringup_timeout=12, require_all=True), "g.yaml")
    assert m.mavlink_bringup_timeout == 12.0 and m.mavlink_require_all is True
    for key, bad in (("bringup_timeout", 0), ("bringup_timeout", "soon"), ("bringup_timeout", True),
                     ("require_all", "yes")):
        with pytest.raises(MissionError) as exc:
            mission_from_mapping(_mapping(**{key: bad}), "g.yaml")
        assert str(exc.value).startswith(f"g.yaml: mavlink.{key}: ") and "\n" not in str(exc.value)


def test_statustext_chunks_carry_a_long_line() -> None:
    chunks = statustext_chunks("aircraft 3: " + PREARM, 4, mav.MAV_SEVERITY_ERROR)
    assert len(chunks) == 2 and [int(c.chunk_seq) for c in chunks] == [0, 1] and {int(c.id) for c in chunks} == {4}
    exact = statustext_chunks("x" * 50, 1, mav.MAV_SEVERITY_ERROR)  # a full last chunk is followed by an empty one
    assert len(exact) == 2 and exact[1].text in (b"", "")


def _wire(msg: Any, sysid: int, compid: int, dialect: Any = mav) -> Any:
    """Encode ``msg`` as ``sysid``/``compid`` and decode it again (real headers)."""
    return dialect.MAVLink(None, 0, 0).decode(bytearray(msg.pack(dialect.MAVLink(None, sysid, compid))))


def _assign(st: GroundStation, ctl: GroupController, g: int, now: float, first: list[Any] | None = None) -> list[Any]:
    """The assignment (``first``, or what the station sends now), the fence and the route mission, station <->
    controller, over the fwswarm dialect; returns the station's assignment messages."""
    st.on_controller_message(g, fwd.MAVLink_fwswarm_group_status_message(0, g, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                             "ctl", now)
    first = list(st.assignment_messages(g, now)) if first is None else first
    to_ctl = list(first)
    while to_ctl:
        dec = _wire(to_ctl.pop(0), 255, 190, fwd)
        for _, r in ctl.on_gcs_message(dec, "gcs", now):
            to_ctl += st.on_controller_message(g, _wire(r, ctl.sysid, 191, fwd), "ctl", now)
    return first


def test_refused_arming_and_a_short_take_off_are_named_and_the_others_fly_then_it_comes_back() -> None:
    """Group 0 of sitl-ground (9 aircraft), bring-up timeout 45 s (the take-off takes ~30 s): member 0's autopilot
    refuses to arm (COMMAND_ACK FAILED and its pre-arm STATUSTEXT, as ArduPlane does), member 1 climbs no higher
    than 30 m. Both are named with
    the reason, the controller flies the other 7, the station loses the two (no collision recorded). Then member 0
    arms: it is brought up again, reported up, and the station has it back."""
    m = mission_from_mapping(_mapping(bringup_timeout=45), "g.yaml")
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", position="global"))
    st.names = [f"tcp:127.0.0.1:{5760 + 10 * i}" for i in range(st.n)]
    st.poll(0.0)
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(0, m, rate=10.0, lockstep=False, tick_every=st.cfg.tick_every)
    _assign(st, ctl, 0, 0.0)
    assert ctl.assigned
    core = AutopilotCore(sim_config_from_mission(m, profile="arduplane-sitl", clock="realtime"))
    fl = core.fleet
    members = ctl._members()
    glob = {mem.index: mem.aircraft for mem in members}
    refuse, short = glob[0], glob[1]
    refusing = [True]

    def to_member(k: int, msg: Any, now: float) -> list[tuple[Any, Any]]:
        i = glob[k]
        dec = _wire(msg, 250, 191)
        sysid = int(fl.ident.sysid[i])
        if (i == refuse and refusing[0] and dec.get_type() == "COMMAND_LONG"
                and int(dec.command) == mav.MAV_CMD_COMPONENT_ARM_DISARM):
            out = ctl.on_vehicle_message(k, _wire(mav.MAVLink_statustext_message(
                mav.MAV_SEVERITY_CRITICAL, PREARM[:50].encode()), sysid, 1), now)
            return out + ctl.on_vehicle_message(k, _wire(mav.MAVLink_command_ack_message(
                mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_FAILED), sysid, 1), now)
        out = []
        for r in core.handle_message(i, dec, "ctl", now):
            out += ctl.on_vehicle_message(k, _wire(r, sysid, 1), now)
        return out

    def to_station(msgs: list[Any], now: float) -> None:
        for msg in msgs:
            st.on_controller_message(0, _wire(msg, ctl.sysid, 191, fwd), "ctl", now)

    def fly(until: float, now: float, stop: Any) -> float:
        pending: list[tuple[Any, Any]] = []
        while now < until and not stop():
            pending += ctl.poll(now)
            while pending:
                k, msg = pending.pop(0)
                if isinstance(k, int):
                    pending += to_member(k, msg, now)
                elif k == "gcs":
                    to_station([msg], now)
            core.step_frame()
            now += 0.1
            for mem in members:
                i = glob[mem.index]
                for name in ("HEARTBEAT", "GLOBAL_POSITION_INT"):
                    msg = core.message_now(i, name)
                    if i == short and name == "GLOBAL_POSITION_INT":
                        msg.relative_alt = min(int(msg.relative_alt), 30_000)  # it cannot climb above 30 m
                    pending += ctl.on_vehicle_message(mem.index, _wire(msg, int(fl.ident.sysid[i]), 1), now)
            st.poll(now)
        return now

    now = fly(90.0, 0.0, lambda: ctl.flying and refuse in st.not_up and short in st.not_up)
    assert ctl.flying and ctl.state() == fwd.FWSWARM_CONTROLLER_FLYING
    assert 45.0 <= now < 50.0  # named at the deadline, not later
    by = {mem.aircraft: mem for mem in members}
    # what the controller told the station (a failed member that still sends HEARTBEAT is tried again at once)
    assert by[refuse].reported == "arming refused: " + PREARM[:50]
    assert by[short].reported == "take-off reached 30.0 m of 90 % TKOFF_ALT (90 m) in 45 s"
    assert all(mem.up for mem in members if mem.aircraft not in (refuse, short))
    assert st.not_up == {refuse: f"aircraft {refuse} (tcp:127.0.0.1:{5760 + 10 * refuse}): arming refused: "
                                 + PREARM[:50],
                         short: f"aircraft {short} (tcp:127.0.0.1:{5760 + 10 * short}): " + by[short].reported}
    lost = {e.who: e.detail for e in st.events if e.kind == "vehicle_lost"}
    assert lost == st.not_up and st.state[refuse] == st.state[short] == AIRCRAFT_LOST
    assert st.lost_events == []  # not brought up is not a collision
    # the controller now flies the members that are up, and does not command the two
    st.up_wall[1], st.ctl_assigned[1] = 0.0, True  # (group 1 is not part of this test)
    ctl.on_gcs_message(_wire(st.first_ticks()[0][-1], 255, 190, fwd), "gcs", now)
    ms = ctl.ready(now + 0.2)
    assert ms >= 0
    cmds = ctl.compute(ms, now + 0.2)
    assert {k for k, _ in cmds if isinstance(k, int)} == {mem.index for mem in members if mem.up}
    # its pre-arm problem clears: brought up again, reported up, back in the station's swarm
    refusing[0] = False
    now = fly(now + 90.0, now, lambda: st.state[refuse] == AIRCRAFT_OK)
    assert by[refuse].up and fl.s.armed[refuse] and st.state[refuse] == AIRCRAFT_OK and refuse not in st.not_up
    back = [e for e in st.events if e.kind == "vehicle_back"]
    assert [e.who for e in back] == [refuse] and "brought up again" in back[0].detail
    assert st.state[short] == AIRCRAFT_LOST


def test_a_never_heard_aircraft_is_named_and_its_group_assigned_without_it_then_heard_late() -> None:
    m = mission_from_mapping(_mapping(bringup_timeout=30), "g.yaml")
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", position="global"))
    st.names = [f"tcp:127.0.0.1:{5760 + 10 * i}" for i in range(st.n)]
    st.poll(0.0)
    missing = 4
    for i in range(st.n):
        if i != missing:
            st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    st.on_controller_message(0, fwd.MAVLink_fwswarm_group_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                             "ctl", 0.0)
    assert st.assignment_messages(0, ASSIGN_GRACE_S - 0.5) == []  # waits for its members a little ...
    assert st.startup_phase().startswith(f"identifying vehicles: {st.n - 1} / {st.n}")
    sent = st.poll(ASSIGN_GRACE_S)  # ... then is assigned without the silent one, so the others take off now
    assert st.not_up == {} and st.events == [] and st.silent_aircraft().tolist() == [missing]
    ctl = GroupController(0, m, rate=10.0, lockstep=False, tick_every=st.cfg.tick_every)
    slots = [x for x in _assign(st, ctl, 0, ASSIGN_GRACE_S, sent[0]) if x.get_type() == "FWSWARM_SLOT"]
    assert len(slots) == 9 and [int(x.sysid) for x in slots if int(x.aircraft) == missing] == [0]
    assert ctl.assigned
    ctl.poll(ASSIGN_GRACE_S)
    gone = next(mem for mem in ctl._members() if mem.aircraft == missing)
    assert gone.failed == "not heard by the ground station" and not ctl.flying  # the others: still to bring up
    st.on_controller_message(0, _wire(ctl.status_message(), ctl.sysid, 191, fwd), "ctl", ASSIGN_GRACE_S + 0.5)
    assert st.ctl_assigned[0]
    st.ctl_assigned[:] = True  # (the other group, too)
    st.up_wall[:] = 12.0  # every group airborne and up: tick 0 still waits for the silent one's deadline
    assert st.first_ticks() == {} and "1 not heard yet (aircraft 4; named in 20 s)" in st.startup_phase()
    st.poll(29.0)
    assert st.not_up == {}
    st.poll(30.0)  # the deadline names it
    line = f"aircraft {missing} (tcp:127.0.0.1:{5760 + 10 * missing}): no heartbeat for 30 s"
    assert st.not_up == {missing: line} and st.state[missing] == AIRCRAFT_LOST
    assert [(e.kind, e.who, e.detail) for e in st.events] == [("vehicle_lost", missing, line)]
    assert st.silent_aircraft().size == 0
    # it is heard at last: identified, and its controller gets its slot again with its system id
    st.identify(missing, int(st.local[missing]) + 1, 0)
    again = [x for x in st.poll(31.0).get(0, []) if x.get_type() == "FWSWARM_SLOT"]
    assert [(int(x.aircraft), int(x.sysid)) for x in again] == [(missing, int(st.local[missing]) + 1)]
    ctl.on_gcs_message(_wire(again[0], 255, 190, fwd), "gcs", 31.0)
    fresh = next(mem for mem in ctl._members() if mem.aircraft == missing)
    assert fresh.sysid == int(st.local[missing]) + 1 and not fresh.failed and not fresh.up


# ---------------------------------------------------------------- real processes
def _free_port_block(n: int) -> int:
    """A base port P with P + 10 i + 0..3 (i < n) free on loopback now: a random block (run_helpers.free_base), so
    two tests started at once on two pytest workers do not pick the same one (a fixed scan from 21000 did)."""
    return free_base(socket.SOCK_STREAM, (0, 1, 2, 3), n)


def _wait_listening(ports: list[int], proc: subprocess.Popen[bytes], deadline_s: float = 180.0) -> None:
    """Until every port accepts a TCP connection (the simulator is up; generous: a loaded machine)."""
    end = time.monotonic() + deadline_s
    left = list(ports)
    while left:
        assert proc.poll() is None, "the vehicle simulator exited"
        assert time.monotonic() < end, f"ports {left} not listening after {deadline_s} s"
        try:
            with socket.create_connection(("127.0.0.1", left[0]), timeout=1.0):
                left.pop(0)
        except OSError:
            time.sleep(0.2)


def _small_ground(tmp_path: Path, **mavlink: Any) -> Path:
    """2 groups of 4 from the ground (8 aircraft), 6 s of formation flight."""
    data = _mapping(**mavlink)
    data["name"] = "bringup"
    data["structure"] = {"a": 2, "b": 2, "block_size": [2, 2]}
    data["scale"]["pinned"]["time"]["t_end"] = 6.0
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("require_all", [False, True])
def test_gcs_names_a_vehicle_that_never_answers_and_flies_the_others(tmp_path: Path, require_all: bool) -> None:
    """Real processes: 8 SITL-like vehicles on TCP, aircraft 5's connection points at a closed port."""
    # a take-off takes ~30 s, within the deadline (45 s) when the others are to fly; when the run is to stop at the
    # deadline (require_all), a short one (15 s: after the 10 s at which a group goes on without a silent member)
    timeout = 15 if require_all else 45
    mission = _small_ground(tmp_path, bringup_timeout=timeout, require_all=require_all)
    base = _free_port_block(9)
    dead = base + 80  # nobody listens there (the vehicles serve base .. base + 73)
    sim = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--mission", str(mission), "--profile",
                            "arduplane-sitl", "--clock", "realtime", "--tcp-base", str(base),
                            "--base-port", "0"],  # (its UDP ports: the OS picks; tests run side by side)
                           stdout=subprocess.DEVNULL, stderr=open(tmp_path / "vehicles.log", "wb"))
    try:
        _wait_listening([base + 10 * i for i in range(8)], sim)
        conns = [f"tcp:127.0.0.1:{base + 10 * i}" for i in range(8)]
        conns[5] = f"tcp:127.0.0.1:{dead}"
        ctl = [c.rsplit(":", 1)[0] + f":{int(c.rsplit(':', 1)[1]) + 2}" for c in conns]
        out = tmp_path / "out"
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", "gcs", str(mission), "--no-dashboard",
                               "--no-figures", "--out", str(out), "--vehicles", *conns, "--controller-links", *ctl],
                              capture_output=True, text=True, timeout=400)
        wall = time.monotonic() - t0
    finally:
        sim.terminate()
        sim.wait(10)
    line = f"aircraft 5 (tcp:127.0.0.1:{dead}): no heartbeat for {timeout} s"
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    named = [e for e in events if e["kind"] == "vehicle_lost"]
    assert [(e["who"], e["detail"]) for e in named] == [(5, line)], proc.stderr[-2000:]
    assert f"vehicle_lost aircraft 5: {line}" in proc.stdout  # the progress lines name it too
    if require_all:
        assert proc.returncode == 1
        assert proc.stderr.strip().splitlines()[-1] == f"fwswarm gcs: {line} (mavlink.require_all)"
        assert wall < 60.0  # stopped at the deadline, not after a take-off and 6 s of flight
        assert not [e for e in events if e["kind"] == "airborne"]
        return
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "end" and metrics["collisions"] == []
    up = [e for e in events if e["kind"] == "airborne"]
    assert sorted(e["who"] for e in up) == [0, 1]  # both groups flew, group of aircraft 5 with its other 3
    assert not [e for e in events if e["kind"] in ("controller_lost", "breakdown")]
    from gcs.report.outputs import load_trajectory

    tr = load_trajectory(out / "trajectory.npz")
    alive = tr.f("alive")[-1] > 0.5
    assert alive.sum() == 7 and not alive[5]
    assert np.isfinite(tr.pos[-1][alive]).all()


def test_a_member_that_never_answers_autopilot_version_is_still_commanded(caplog: pytest.LogCaptureFixture) -> None:
    """AUTOPILOT_VERSION is optional in the bring-up (many autopilots do not answer REQUEST_MESSAGE): a member
    whose answer never comes goes on without it, gets its adapter from its HEARTBEAT and is commanded like the
    others. (Found at 1 008 and 1 980 aircraft: the answers lost under load left 355 and 1 369 members without an
    adapter; the controller never commanded them and the simulator held frame 0 for them for good.) The log says
    so in one line, and the group's bring-up in one more (not one per member)."""
    caplog.set_level(logging.INFO, logger="gcs.controller.group")
    m = load_mission(ROOT / "tests" / "mavlink" / "mini.yaml")
    st = GroundStation(m, StationConfig(rate=20.0, lockstep=True))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(0, m, rate=20.0, lockstep=True, tick_every=st.cfg.tick_every)
    _assign(st, ctl, 0, 0.0)
    assert ctl.assigned
    core = AutopilotCore(sim_config_from_mission(m, clock="lockstep"))
    fl = core.fleet
    members = ctl._members()
    glob = {mem.index: mem.aircraft for mem in members}
    silent_version = glob[0]

    def to_member(k: int, msg: Any, now: float) -> list[tuple[Any, Any]]:
        i = glob[k]
        dec = _wire(msg, 250, 191)
        if (i == silent_version and dec.get_type() == "COMMAND_LONG"
                and int(dec.command) == mav.MAV_CMD_REQUEST_MESSAGE):
            return []  # the request is lost, every time
        out = []
        for r in core.handle_message(i, dec, "ctl", now):
            out += ctl.on_vehicle_message(k, _wire(r, int(fl.ident.sysid[i]), 1), now)
        return out

    now = 0.0
    while not ctl.flying and now < 40.0:
        pending = ctl.poll(now)
        while pending:
            k, msg = pending.pop(0)
            if isinstance(k, int):
                pending += to_member(k, msg, now)
        for mem in members:
            i = glob[mem.index]
            ctl.on_vehicle_message(mem.index, _wire(core.message_now(i, "HEARTBEAT"), int(fl.ident.sysid[i]), 1), now)
        now += 0.1
    assert ctl.flying and all(mem.up for mem in members), now
    lines = [r.getMessage() for r in caplog.records if r.levelno >= logging.INFO]
    ups = [ln for ln in lines if "members up" in ln]
    aircraft = sorted(glob.values())
    assert len(ups) == 1, lines
    assert ups[0].startswith(f"group 0: {len(members)} of {len(members)} members up (aircraft {aircraft[0]}-"
                             f"{aircraft[-1]}), adapter speed_yawrate, "), ups
    assert ups[0].endswith(" s after the first bring-up step"), ups
    assert not [ln for ln in lines if ln.endswith("up, adapter speed_yawrate")], lines  # no line per member
    assert len([ln for ln in lines if "no AUTOPILOT_VERSION" in ln]) == 1, lines
    by = {mem.aircraft: mem for mem in members}
    assert by[silent_version].vendor_id is None  # it never said
    assert {mem.adapter.name for mem in members if mem.adapter} == {"speed_yawrate"}
    assert all(mem.adapter is not None for mem in members)
    for mem in members:  # the frame: every member reports it
        i = glob[mem.index]
        ctl.on_vehicle_message(mem.index, _wire(core.message_now(i, "LOCAL_POSITION_NED"), int(fl.ident.sysid[i]), 1),
                               now)
    st.ctl_assigned[:] = True  # (the other groups are not part of this test)
    ctl.on_gcs_message(_wire(st.first_ticks()[0][-1], 255, 190, fwd), "gcs", now)
    ms = ctl.ready(now)
    assert ms >= 0
    cmds = ctl.compute(ms, now)
    assert {k for k, _ in cmds if isinstance(k, int)} == {mem.index for mem in members}
