"""Flying against ArduPlane SITL without ArduPilot: the ``arduplane-sitl`` profile and what the ground side does
about it (``mavlink.position: global``, ``mavlink.traffic: relay``, ``mavlink.timing: arrival``, the ArduPlane
adapter's airspeed correction; ``docs/scale.md`` "Flying it against ArduPlane SITL").

The profile's behaviours are checked one by one on the simulated autopilot (each switchable), the station's
and controller's answers to them sans-I/O, and a reduced ``missions/arduplane-field.yaml`` (60 s of real time,
all 36 aircraft) flies through ``fwswarm run --profile arduplane-sitl`` with real processes and UDP.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav
from run_helpers import fwswarm_run

from gcs.controller.group import GroupController
from gcs.mission.load import load_mission
from gcs.mission.vehicles import sim_config_from_mission
from gcs.report.outputs import load_trajectory
from gcs.station.core import GroundStation, StationConfig
from protocol import frames
from protocol.dialects import fwswarm as fwd
from vehicle_sim.core import AutopilotCore
from vehicle_sim.profiles import SITL_MACHINE_ID
from vehicle_sim.telemetry import build_fields, traffic_lists

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "arduplane-field.yaml"


def _core(quirks: tuple[str, ...] | None, profile: str = "arduplane-sitl") -> AutopilotCore:
    m = load_mission(MISSION)
    return AutopilotCore(sim_config_from_mission(m, profile=profile, sitl_quirks=quirks, clock="realtime"))


def test_sitl_profile_reports_each_aircraft_in_its_own_frame_and_clock() -> None:
    core = _core(None)
    fl = core.fleet
    assert fl.quirks == {"own_origin", "boot_clock", "no_adsb", "eas2tas", "shared_uid", "sitl_streams"}
    for _ in range(20):
        core.step_frame()
    idx = np.arange(fl.n)
    loc = build_fields(fl, "LOCAL_POSITION_NED", idx, core.time_boot_ms)
    glob = build_fields(fl, "GLOBAL_POSITION_INT", idx, core.time_boot_ms)
    # own EKF origin: the local position is the displacement from the aircraft's own start ...
    moved = frames.enu_to_ned(fl.s.pos - fl.s.home)
    assert np.allclose(loc["x"], moved[:, 0]) and np.allclose(loc["y"], moved[:, 1])
    # ... while GLOBAL_POSITION_INT is on the shared geodetic origin (degE7 ~ 1 cm)
    enu = frames.latlon_e7_to_enu(glob["lat"], glob["lon"], fl.config.origin)
    assert np.abs(enu - fl.s.pos).max() < 0.02
    assert np.abs(fl.s.pos - fl.s.home).max() > 30.0  # so the two frames really differ
    # own boot clock: time_boot_ms of one frame does not line up across aircraft, nor with the frame grid
    tb = np.asarray(loc["time_boot_ms"])
    assert np.array_equal(tb, glob["time_boot_ms"]) and len(set(tb.tolist())) > 30
    assert np.all(tb >= core.time_boot_ms + 5000) and np.any((tb - core.time_boot_ms) % 100 != 0)
    st = build_fields(fl, "SYSTEM_TIME", idx, core.time_boot_ms)  # the Unix clock stays common
    assert np.array_equal(st["time_boot_ms"], tb) and np.ndim(st["time_unix_usec"]) == 0
    # no ADSB between instances
    ptr, heard = traffic_lists(fl, idx)
    assert heard.size == 0 and ptr[-1] == 0
    # EAS2TAS: VFR_HUD groundspeed / airspeed is the ratio, and the ground speed is what the model flies
    hud = build_fields(fl, "VFR_HUD", idx, core.time_boot_ms)
    assert np.allclose(np.asarray(hud["groundspeed"]) / np.asarray(hud["airspeed"]), 1.066)
    assert np.allclose(hud["groundspeed"], fl.s.v)


@pytest.mark.parametrize("quirk", ["own_origin", "boot_clock", "no_adsb", "eas2tas", "shared_uid"])
def test_each_sitl_behaviour_is_switchable(quirk: str) -> None:
    only = _core((quirk,))
    plain = _core((), profile="arduplane")
    for c in (only, plain):
        for _ in range(20):
            c.step_frame()
    fl, fp = only.fleet, plain.fleet
    idx = np.arange(fl.n)
    assert fl.quirks == {quirk} and fp.quirks == frozenset()
    loc = build_fields(fl, "LOCAL_POSITION_NED", idx, only.time_boot_ms)
    loc0 = build_fields(fp, "LOCAL_POSITION_NED", idx, plain.time_boot_ms)
    assert (not np.allclose(loc["x"], loc0["x"])) == (quirk == "own_origin")
    assert (not np.array_equal(loc["time_boot_ms"], loc0["time_boot_ms"])) == (quirk == "boot_clock")
    assert (traffic_lists(fl, idx)[1].size == 0) == (quirk == "no_adsb")
    assert traffic_lists(fp, idx)[1].size > 0
    hud = build_fields(fl, "VFR_HUD", idx, only.time_boot_ms)
    ratio = np.asarray(hud["groundspeed"]) / np.asarray(hud["airspeed"])
    assert np.allclose(ratio, 1.066 if quirk == "eas2tas" else 1.0)
    ver = build_fields(fl, "AUTOPILOT_VERSION", idx, only.time_boot_ms)
    ver0 = build_fields(fp, "AUTOPILOT_VERSION", idx, plain.time_boot_ms)
    assert len(set(np.atleast_1d(ver0["uid"]).tolist())) == fl.n  # one simulator: an address per aircraft
    if quirk == "shared_uid":  # SITL: uid 0, the machine's id in uid2, the same for all
        assert np.all(np.asarray(ver["uid"]) == 0)
        assert bytes(np.asarray(ver["uid2"])[5][:16]) == SITL_MACHINE_ID
        assert len({bytes(r) for r in np.asarray(ver["uid2"])}) == 1
    else:
        assert np.array_equal(ver["uid"], ver0["uid"])


def test_station_gives_unique_addresses_to_vehicles_that_report_none_or_the_same() -> None:
    m = load_mission(MISSION)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False))
    st.identify(0, 1, 0xF10000)
    st.identify(1, 2, 0)  # ArduPilot: uid 0
    st.identify(2, 3, 0xF10000)  # the same as vehicle 0's
    st.identify(3, 4, 0xF00001)  # what the station gave vehicle 1: taken
    st.identify(4, 5, 0xF10004)
    assert st.icao[:5].tolist() == [0xF10000, 0xF00001, 0xF00002, 0xF00003, 0xF10004]
    info = [(e.who, e.detail) for e in st.events if e.kind == "info"]
    assert [w for w, _ in info] == [1, 2, 3] and "no address (uid 0)" in info[0][1]
    assert info[0][1].endswith("calls it F00000 + its index")  # the rule, in words: the same line for every such one
    assert "F10000 of another vehicle" in info[1][1] and info[1][1].endswith("calls it F00000 + its index")
    assert info[2][1].endswith("calls it F00000 + its index")
    st.identify(5, 6, 0xF00006)  # its own address, which is the rule's name of vehicle 6
    st.identify(6, 7, 0)
    assert st.icao[6] == 0xF01006  # the rule's F00006 is taken: the next free one, named as it is
    assert st.events[-1].detail.endswith("calls it F01006")


def test_eas2tas_commands_airspeed_and_flies_true_airspeed() -> None:
    core = _core(("eas2tas",))
    fl = core.fleet
    cmd = mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0,
                                          mav.SPEED_TYPE_AIRSPEED, 20.0, 0, 0, 0, 0, 0)
    core.handle_message(0, cmd, ("peer", 1), 0.0)
    assert fl.s.v_sp[0] == pytest.approx(20.0 * 1.066)
    for _ in range(300):  # 30 s: the airspeed has settled
        core.step_frame()
    hud = build_fields(fl, "VFR_HUD", np.array([0]), core.time_boot_ms)
    assert float(np.asarray(hud["airspeed"])[0]) == pytest.approx(20.0, abs=0.05)
    assert float(fl.s.v[0]) == pytest.approx(21.32, abs=0.05)
    # the limits are airspeed too: AIRSPEED_MAX 30 is accepted, 30.5 is not
    ok = mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 0, 30.0, 0, 0, 0, 0, 0)
    core.handle_message(0, ok, ("peer", 1), 0.0)
    assert fl.s.v_sp[0] == pytest.approx(30.0 * 1.066)


def _station(**kw: str) -> GroundStation:
    m = load_mission(MISSION)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=True, **kw))  # type: ignore[arg-type]
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    return st


def _global_msg(ms: int, east: float, north: float, ve: float, vn: float, origin: frames.MissionOrigin) -> object:
    lat, lon = frames.enu_to_latlon_e7(np.array([east, north]), origin)
    return mav.MAVLink_global_position_int_message(ms, int(lat), int(lon), 0, 100000, int(round(vn * 100)),
                                                   int(round(ve * 100)), 0, 0)


def test_station_places_aircraft_from_global_position_and_relays_traffic() -> None:
    st = _station(position="global", traffic="relay")
    assert st.position_global and st.relay and st.position_msgid == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    st.ctl_assigned[:] = True
    st.first_ticks()
    want = st.slot + np.array([3.0, -2.0])
    for i in range(st.n):
        st.on_vehicle_position(i, 0, 1e4, 1e4, 0.0, 0.0)  # LOCAL_POSITION_NED: not the position any more
        st.on_vehicle_message(i, _global_msg(0, *want[i], 22.0, 0.0, st.cfg.origin))
    assert st.closable(0.0) == 0
    out = st.close_frame(0, 0.0)
    assert np.abs(st.pos - want).max() < 0.02 and np.allclose(st.vel, [22.0, 0.0])
    assert out == {}  # frame 1 is not a tick frame; the relay comes with the ticks
    relay = st.relay_messages()
    for g in range(st.n_groups):
        msgs = relay.get(g, [])
        icao = [int(r.ICAO_address) for r in msgs]
        assert icao == sorted(icao)
        mine = set((0xF10000 + np.flatnonzero(st.group == g)).tolist())
        assert not mine & set(icao)
        # exactly the others within the ADSB radius of a member
        mem = st.pos[st.group == g]
        d = np.linalg.norm(st.pos[:, None] - mem[None], axis=2).min(axis=1)
        near = (st.group != g) & (d < st.relay_radius)
        assert set(icao) == set((0xF10000 + np.flatnonzero(near)).tolist())
        for r in msgs:
            j = int(r.ICAO_address) - 0xF10000
            e, n = frames.latlon_e7_to_enu(int(r.lat), int(r.lon), st.cfg.origin)
            assert math.hypot(e - want[j, 0], n - want[j, 1]) < 0.03 and int(r.hor_velocity) == 2200
    assert sum(len(v) for v in relay.values()) > 0
    # the relay is sent with every tick, before the FWSWARM_TICK
    ticks = st._ticks(5)
    assert any(t.get_type() == "ADSB_VEHICLE" for t in ticks[0]) and ticks[0][-1].get_type() == "FWSWARM_TICK"


def test_a_missing_report_is_dead_reckoned_for_the_relay_and_the_planner() -> None:
    st = _station(position="global", traffic="relay")
    st.ctl_assigned[:] = True
    st.first_ticks()
    want = st.slot + np.array([3.0, -2.0])
    for i in range(st.n):
        st.on_vehicle_message(i, _global_msg(0, *want[i], 22.0, 0.0, st.cfg.origin))
    st.close_frame(0, 0.0)
    j = 4  # frame 1 comes from everyone but aircraft 4 (a link that dropped it)
    for i in range(st.n):
        if i != j:
            st.on_vehicle_message(i, _global_msg(100, want[i, 0] + 2.2, want[i, 1], 22.0, 0.0, st.cfg.origin))
    st.close_frame(1, 0.1)
    assert abs(st.pos[j, 0] - want[j, 0]) < 0.02  # (the record: its last report)
    assert st.pos_frame[j] == 0 and st.pos_frame[j + 1] == 1
    est = st.estimated_positions()
    assert abs(est[j, 0] - (want[j, 0] + 2.2)) < 0.02 and abs(est[j, 1] - want[j, 1]) < 0.02
    others = np.arange(st.n) != j
    assert np.array_equal(est[others], st.pos[others])  # (reported this frame: exactly the report)
    relayed = {int(r.ICAO_address) - 0xF10000: r for msgs in st.relay_messages().values() for r in msgs}
    assert j in relayed
    e, n = frames.latlon_e7_to_enu(int(relayed[j].lat), int(relayed[j].lon), st.cfg.origin)
    assert math.hypot(e - want[j, 0] - 2.2, n - want[j, 1]) < 0.03


def test_station_arrival_timing_uses_its_own_frame_clock() -> None:
    m = load_mission(MISSION)
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=False, timing="arrival", position="global"))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    st.ctl_assigned[:] = True
    st.poll(100.0)
    st.first_ticks()  # frame 0 starts now (wall 100 s)
    boot = np.random.default_rng(3).integers(5000, 65000, size=st.n)  # every vehicle its own boot clock
    st.closable(100.03)
    for i in range(st.n):
        st.on_vehicle_message(i, _global_msg(int(boot[i]), *st.slot[i], 22.0, 0.0, st.cfg.origin))
    assert st.closable(100.12) == -1  # frame 0 closes half a frame after its end
    assert st.closable(100.16) == 0
    st.close_frame(0, 100.16)
    assert np.isfinite(st.pos).all() and st.reports_missing == 0
    # frame 1: a third of the vehicles report twice (the latest wins), a third not at all
    st.closable(100.17)
    for i in range(st.n):
        if i % 3 != 2:
            st.on_vehicle_message(i, _global_msg(int(boot[i]) + 100, *(st.slot[i] + 2.2), 22.0, 0.0, st.cfg.origin))
        if i % 3 == 0:
            st.on_vehicle_message(i, _global_msg(int(boot[i]) + 150, *(st.slot[i] + 3.3), 22.0, 0.0, st.cfg.origin))
    assert st.closable(100.26) == 1
    st.close_frame(1, 100.26)
    k = np.arange(st.n) % 3
    shift = np.where(k == 0, 3.3, np.where(k == 1, 2.2, 0.0))
    assert np.abs(st.pos - (st.slot + shift[:, None])).max() < 0.03
    assert st.reports_missing == int((k == 2).sum())


def _flying_controller(**mission_mavlink: str) -> GroupController:
    m = load_mission(MISSION)
    import dataclasses

    m = dataclasses.replace(m, **{f"mavlink_{k}": v for k, v in mission_mavlink.items()})
    st = GroundStation(m, StationConfig(rate=10.0, lockstep=True))
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(0, m, rate=10.0, lockstep=False, tick_every=st.cfg.tick_every)
    st.on_controller_message(0, fwd.MAVLink_fwswarm_group_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                             "ctl", 0.0)
    gcs_end, ctl_end = fwd.MAVLink(None, 255, 190), fwd.MAVLink(None, ctl.sysid, 191)

    def wire(msg: object, src: object, dst: object) -> object:  # encoded and decoded: real headers
        return dst.decode(bytearray(msg.pack(src)))  # type: ignore[attr-defined]

    to_ctl = list(st.assignment_messages(0, 0.0))
    while to_ctl:  # the assignment, the fence and the route mission, answered both ways
        for _, r in ctl.on_gcs_message(wire(to_ctl.pop(0), gcs_end, ctl_end), "gcs", 0.0):
            to_ctl += st.on_controller_message(0, wire(r, ctl_end, gcs_end), "ctl", 0.0)
    assert ctl.assigned
    for mem in ctl._members():
        mem.up, mem.heard = True, True
        from gcs.controller.adapters import make_adapter

        mem.adapter = make_adapter("arduplane")
    return ctl


def test_arduplane_adapter_commands_airspeed_from_the_vfr_hud_ratio() -> None:
    ctl = _flying_controller(position="global")
    o = ctl.origin
    assert o is not None
    for k, mem in enumerate(ctl._members()):
        hud = mav.MAVLink_vfr_hud_message(20.0, 21.32, 90, 50, 588.0, 0.0)
        hud._header = mav.MAVLink_header(0, srcSystem=mem.sysid, srcComponent=1)  # as decoded from the member
        ctl.on_vehicle_message(k, hud, 0.0)
        assert ctl.route is not None
        q0 = np.array(ctl.route[1:3])
        pos = _global_msg(12345 + 7 * k, *(q0 + mem.slot), *ctl.mission.pr, o)
        pos._header = mav.MAVLink_header(0, srcSystem=mem.sysid, srcComponent=1)  # type: ignore[attr-defined]
        ctl.on_vehicle_message(k, pos, 0.0)
        assert mem.gs_ratio == pytest.approx(1.066) and mem.x == pytest.approx(q0[0] + mem.slot[0], abs=0.02)
    ctl._ticks[0] = fwd.MAVLink_fwswarm_tick_message(ctl.sysid, 191, 0, 0, 0, 0.0, 0.0, 0.0, 0.0)
    out = ctl.compute(0, 0.0)
    speeds = [float(msg.param2) for _, msg in out if getattr(msg, "command", None) == mav.MAV_CMD_GUIDED_CHANGE_SPEED]
    assert len(speeds) == 9
    # in its slot at the reference's velocity the law asks for ~22 m/s over the ground: 22 / 1.066 of airspeed
    assert np.all(np.abs(np.array(speeds) * 1.066 - 22.0) < 0.5), speeds


def test_controller_uses_relayed_traffic_dead_reckoned_after_its_members_reports() -> None:
    ctl = _flying_controller(position="global", traffic="relay")
    o = ctl.origin
    assert o is not None
    lat, lon = frames.enu_to_latlon_e7(np.array([500.0, 0.0]), o)
    far = (0xABCDE, int(lat), int(lon), 9000, 2200)  # heading 90 deg (east) in cdeg of yaw, 22 m/s
    ctl.on_gcs_message(mav.MAVLink_adsb_vehicle_message(*far[:3], 0, 0, far[3], far[4], 0, b"", 0, 0, 0, 0),
                       "gcs", 0.0)
    tick = fwd.MAVLink_fwswarm_tick_message(ctl.sysid, 191, 500, 0, 0, 0.0, 0.0, 0.0, 0.0)
    ctl.on_gcs_message(tick, "gcs", 0.0)
    assert ctl._tick_relay[500] == [far]
    ctl._apply_ground_station(500)
    assert ctl.relay == [far] and ctl.relay_ms == 400
    assert ctl.route is not None
    for k, mem in enumerate(ctl._members()):
        mem.x, mem.y = ctl.route[1] + mem.slot[0], ctl.route[2] + mem.slot[1]
        mem.vx, mem.vy = ctl.mission.pr
        mem.traffic = [far] if k == 0 else []  # a member hears it too: its report is used, not the relay
    ctl.compute(500, 0.0)
    assert ctl.n_traffic == 1


def _events(out: Path) -> list[dict[str, object]]:
    return [json.loads(ln) for ln in (out / "events.jsonl").read_text().splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def sitl_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """The field mission, unchanged, against the SITL-like vehicles, in real time for 75 s (~85 s of wall time).

    (75 s, not 60: beside the suite and two busy loops the simulator fell 4.3 s behind real time at ~45 s and flew
    the missed frames on the last setpoints; the formation was 11 m ahead of its slots at 48 s and closed at
    ~0.45 m/s, to 5.8 m at 60 s.)"""
    out = tmp_path_factory.mktemp("sitl") / "out"
    return out, fwswarm_run(MISSION, out, "--profile", "arduplane-sitl", "--t-end", "75", timeout=600)


def test_the_field_mission_flies_unchanged_against_sitl_like_vehicles(
        sitl_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, proc = sitl_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["transport"] == "mavlink" and m["clock"] == "realtime" and m["n_uav"] == 36
    groups = m["controllers"]["groups"]
    assert [g["adapter"] for g in groups.values()] == [fwd.FWSWARM_ADAPTER_ARDUPLANE] * 4
    assert all(g["rejected"] == 0 for g in groups.values())
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == [] and m["gamma"] == 1.0 and m["n_survived"] == 36
    mission = load_mission(MISSION)
    tr = load_trajectory(out / "trajectory.npz")
    assert tr.t[-1] > 74.0
    # the flight's closest approach is the physics' (sim_truth.json): at least 1.5 d_coll. Measured 2026-12-21:
    # 33.51 m, the same with the station, the controllers or the simulator stopped for 3 s at t = 29 s, and beside
    # four busy loops. The station's record (10 Hz, from telemetry) read 33.507 m then; it is held to d_coll only: a
    # run beside the suite and two busy loops once recorded 18.95 m with the station overloaded for 8 s from t = 29 s
    # (before the physics' figure was kept; not reproduced), and a station that falls behind shows old positions.
    d = np.linalg.norm(tr.pos[:, :, None, :] - tr.pos[:, None, :, :], axis=3)
    d[:, np.arange(36), np.arange(36)] = np.inf
    seen = float(np.nanmin(d))
    flown = truth["min_separation"]
    why = (seen, flown, [e for e in _events(out) if e["kind"] in ("overloaded", "caught_up")])
    assert flown is not None and flown > 1.5 * mission.metrics.d_coll, why
    assert seen > mission.metrics.d_coll, why
    # the station's positions are in the mission's frame (GLOBAL_POSITION_INT), and the groups close up on
    # their slots: measured at 60 s, mean 1.3 m, max 2.5 m, and at 75 s 2.1 / 8.3 m (the seeded start is 10 m / 37 m
    # off; 2026-12-21, load 3.5)
    err = np.linalg.norm(tr.pos[-1] - tr.qr[-1] - tr.slot, axis=1)
    assert err.max() < 15.0 and err.mean() < 5.0, (err.max(), err.mean())
    # and the ground speed is the reference's 22 m/s although the vehicles fly 1.066 x the airspeed commanded
    speed = np.linalg.norm(tr.vel[-1], axis=1)
    assert np.abs(speed - 22.0).max() < 1.0, speed


@pytest.mark.parametrize("cmd", [["run", "--clock", "lockstep"], ["sim", "--observation", "mavlink"]])
def test_sitl_like_vehicles_need_real_time(cmd: list[str], tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", cmd[0], str(MISSION), *cmd[1:], "--profile",
                           "arduplane-sitl", "--out", str(out), "--no-figures"]
                          + (["--no-dashboard"] if cmd[0] == "run" else []),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "arduplane-sitl" in lines[0] and "realtime" in lines[0], proc.stderr
    assert not (out / "metrics.json").exists()
