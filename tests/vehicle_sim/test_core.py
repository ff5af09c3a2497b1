"""Sans-I/O tests of the autopilot core: no sockets, explicit time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol import frames
from protocol.codec import Encoder, Parser
from vehicle_sim.autopilot import Fault
from vehicle_sim.clock import LockstepClock
from vehicle_sim.config import Obstacle, SimConfig, make_identity, parse_networks
from vehicle_sim.core import AutopilotCore
from vehicle_sim.testing import body_rate_setpoint, velocity_setpoint

PEER = ("127.0.0.1", 40000)


class Client:
    """Encodes like a GCS (sysid 255) and hands decoded messages to the core."""

    def __init__(self, core: AutopilotCore) -> None:
        self.core = core
        self.enc = Encoder(255, 190)
        self.parser = Parser()

    def send(self, i: int, msg) -> list:
        (m,) = self.parser.feed(self.enc.encode(msg))
        return self.core.handle_message(i, m, PEER, 0.0)

    def texts(self) -> list[str]:
        return [m.text.decode() if isinstance(m.text, bytes) else m.text
                for _, m in self.core.drain_outbox() if m.get_type() == "STATUSTEXT"]


def make(n: int = 1, **kw) -> tuple[AutopilotCore, Client]:
    kw.setdefault("initial_pos", np.arange(n * 2, dtype=float).reshape(n, 2) * 50.0)
    kw.setdefault("initial_phi", np.zeros(n))
    kw.setdefault("initial_v", np.full(n, 0.6))
    core = AutopilotCore(SimConfig(count=n, base_port=0, **kw))
    return core, Client(core)


def run(core: AutopilotCore, seconds: float, feed=None) -> None:
    for _ in range(int(round(seconds * core.config.rate))):
        if feed:
            feed()
        core.step_frame()


def test_body_rate_setpoint_respects_limits():
    core, c = make()
    lim = core.config.limits
    s = core.fleet.s
    # ask for 5 rad/s clockwise: saturates to v / R_min
    run(core, 3.0, lambda: c.send(0, body_rate_setpoint(core.time_boot_ms, 1.0, 5.0)))
    assert s.v[0] == pytest.approx(lim.v_max)
    assert s.n_psi[0] == pytest.approx(-min(lim.w_max, lim.v_max / lim.r_min))
    radius = s.v[0] / abs(s.n_psi[0])
    assert radius >= lim.r_min - 1e-9
    run(core, 2.0, lambda: c.send(0, body_rate_setpoint(core.time_boot_ms, 0.25, 0.0)))
    assert s.v[0] == pytest.approx(0.25) and s.n_psi[0] == 0.0


def test_velocity_setpoint_tracks_course():
    core, c = make()
    # fly north-east in NED terms: vn = 0.5, ve = 0 -> north, ENU heading pi/2
    run(core, 5.0, lambda: c.send(0, velocity_setpoint(core.time_boot_ms, 0.5, 0.0)))
    assert core.fleet.s.phi[0] == pytest.approx(math.pi / 2, abs=1e-3)
    assert core.fleet.s.v[0] == pytest.approx(0.5)
    gpi = core.message_now(0, "GLOBAL_POSITION_INT")
    assert gpi.vx == 50 and abs(gpi.vy) <= 1 and (gpi.hdg <= 5 or gpi.hdg >= 35995)


@pytest.mark.parametrize("sp", [
    body_rate_setpoint(0, math.nan, 0.0), body_rate_setpoint(0, 0.5, math.inf), body_rate_setpoint(0, 5.0, 0.0),
    body_rate_setpoint(0, 0.5, 50.0), velocity_setpoint(0, 0.01, 0.0),
    mav.MAVLink_set_position_target_local_ned_message(0, 0, 1, 1, 3576, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0),
])
def test_bad_setpoints_rejected(sp):
    core, c = make()
    before = (core.fleet.s.v_sp[0], core.fleet.s.chi_sp[0])
    c.send(0, sp)
    assert core.fleet.counters["rejected_setpoints"][0] == 1
    assert (core.fleet.s.v_sp[0], core.fleet.s.chi_sp[0]) == before
    assert any("rejected" in t for t in c.texts())


def test_setpoint_outside_guided_and_wrong_target():
    core, c = make(initial_mode=12)
    c.send(0, body_rate_setpoint(0, 0.5, 0.0))
    c.send(0, body_rate_setpoint(0, 0.5, 0.0))
    assert core.fleet.counters["setpoints_not_guided"][0] == 2
    assert sum("not in GUIDED" in t for t in c.texts()) == 1
    c.send(0, body_rate_setpoint(0, 0.5, 0.0, target_system=3))
    assert core.fleet.counters["wrong_target"][0] == 1


def test_guided_change_commands():
    core, c = make(initial_mode=0)
    cmd = mav.MAV_CMD_GUIDED_CHANGE_HEADING
    ack = c.send(0, mav.MAVLink_command_int_message(1, 1, 0, cmd, 0, 0, 0, 90, 0, 0, 0, 0, 0))[0]
    assert ack.result == mav.MAV_RESULT_FAILED  # not GUIDED
    core.fleet.set_mode(0, 15)
    ack = c.send(0, mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 1, 0.5,
                                                    0, 0, 0, 0, 0))[0]
    assert ack.result == mav.MAV_RESULT_DENIED  # groundspeed type
    ack = c.send(0, mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 0, 5.0,
                                                    0, 0, 0, 0, 0))[0]
    assert ack.result == mav.MAV_RESULT_FAILED  # beyond AIRSPEED_MAX
    ack = c.send(0, mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 0, 0.4,
                                                    0, 0, 0, 0, 0))[0]
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    ack = c.send(0, mav.MAVLink_command_int_message(1, 1, 0, cmd, 0, 0, 0, 180, 0, 0, 0, 0, 0))[0]
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    core.fleet.params.set(0, "GUID_SP_TIMEOUT", 0)
    run(core, 6.0)
    assert frames.heading_to_yaw(core.fleet.s.phi[0]) == pytest.approx(math.pi, abs=1e-3)  # south
    assert core.fleet.s.v[0] == pytest.approx(0.4)


@pytest.mark.parametrize("action", [0, 1])
def test_failsafe_on_timeout_and_recovery(action):
    core, c = make()
    core.fleet.params.set(0, "GUID_FS_ACTION", action)
    run(core, 1.0, lambda: c.send(0, body_rate_setpoint(core.time_boot_ms, 0.8, -0.3)))
    c.texts()
    run(core, 2.0)
    s = core.fleet.s
    assert s.faults[0] & Fault.SETPOINT_TIMEOUT
    assert core.message_now(0, "HEARTBEAT").system_status == mav.MAV_STATE_CRITICAL
    assert any("Failsafe" in t for t in c.texts())
    if action == 0:
        assert s.n_psi[0] == pytest.approx(0.0, abs=1e-6) and s.v[0] == pytest.approx(0.8)
    else:
        assert s.v[0] / abs(s.n_psi[0]) == pytest.approx(core.fleet.params.get(0, "TURN_RADIUS_MIN"))
    c.send(0, body_rate_setpoint(core.time_boot_ms, 0.5, 0.0))
    assert not s.faults[0] & Fault.SETPOINT_TIMEOUT
    assert core.message_now(0, "HEARTBEAT").system_status == mav.MAV_STATE_ACTIVE


def test_breakdown_flies_east_at_vmin():
    core, c = make(initial_phi=[2.0], breakdown=((0, 1.0),))
    run(core, 4.0, lambda: c.send(0, body_rate_setpoint(core.time_boot_ms, 1.0, 1.0)))
    s = core.fleet.s
    assert s.failed[0] and core.fleet.fault_bits()[0] & Fault.BREAKDOWN
    assert s.phi[0] == pytest.approx(0.0, abs=1e-6) and s.v[0] == pytest.approx(core.config.limits.v_min)
    assert core.fleet.counters["ignored_broken"][0] > 0
    assert core.message_now(0, "HEARTBEAT").system_status == mav.MAV_STATE_EMERGENCY


def test_collisions_aircraft_and_obstacle():
    pos = [[0.0, 0.0], [2.0, 0.0], [0.0, 10.0]]
    core, c = make(3, initial_pos=pos, initial_phi=[0.0, math.pi, 0.0], sp_timeout=0.0,
                   obstacles=(Obstacle(3.0, 10.0, 1.0),))
    run(core, 4.0)
    ev = {(e.kind, e.i, e.j) for e in core.fleet.collisions}
    assert ("aircraft", 0, 1) in ev and ("obstacle", 2, 0) in ev
    s = core.fleet.s
    assert not s.alive.any() and all(core.fleet.fault_bits() & Fault.COLLIDED)
    assert np.hypot(*(s.pos[0] - s.pos[1])) < 0.4 + 1.0 * core.config.dt * 2
    assert np.hypot(s.pos[2, 0] - 3.0, s.pos[2, 1] - 10.0) - 1.0 < 0.2
    frozen = s.pos.copy()
    run(core, 1.0)
    assert np.array_equal(frozen, s.pos)
    assert core.message_now(0, "HEARTBEAT").system_status == mav.MAV_STATE_FLIGHT_TERMINATION
    assert np.all(core.fleet.ground_velocity() == 0.0)


def test_adsb_traffic():
    pos = [[0, 0], [3, 0], [0, 8], [30, 0], [1, 1]]
    core, c = make(5, initial_pos=pos, networks="0-0,1-4", sp_timeout=0.0)
    core.peers.touch(0, PEER, 0.0, 0)
    core.peers.touch(1, PEER, 0.0, 0)
    core.fleet.params.set(0, "ADSB_LIST_RADIUS", 10.0)
    dgrams = core.telemetry_due()
    msgs = {i: [m for d in (g for j, _, g in dgrams if j == i) for m in Parser().feed(d)] for i in (0, 1)}
    adsb0 = [m for m in msgs[0] if m.get_type() == "ADSB_VEHICLE"]
    icao = core.fleet.ident.icao
    assert [m.ICAO_address for m in adsb0] == [icao[4], icao[1], icao[2]]  # nearest first, 30 m one not heard
    en = frames.latlon_e7_to_enu(adsb0[1].lat, adsb0[1].lon, core.config.origin)
    assert np.allclose(en, [3, 0], atol=0.05)
    assert adsb0[1].hor_velocity == 60 and adsb0[1].heading == 9000
    # aircraft 1 is in network 1 with 2, 3, 4: only aircraft 0 is traffic for it
    assert [m.ICAO_address for m in msgs[1] if m.get_type() == "ADSB_VEHICLE"] == [icao[0]]
    core.fleet.params.set(0, "ADSB_LIST_MAX", 1)
    core.frame += 1
    dg = core.telemetry_due()
    assert [m.ICAO_address for d in dg if d[0] == 0 for m in Parser().feed(d[2])
            if m.get_type() == "ADSB_VEHICLE"] == [icao[4]]


def test_params_and_missions():
    core, c = make()
    (pv,) = c.send(0, mav.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert pv.param_id == "AIRSPEED_MIN" and pv.param_count == len(core.fleet.params.table)
    c.send(0, mav.MAVLink_param_set_message(1, 1, b"AIRSPEED_MIN", 2.0, 9))
    out = core.drain_outbox()
    assert any(m.get_type() == "STATUSTEXT" for _, m in out)
    assert core.fleet.params.get(0, "AIRSPEED_MIN") == pytest.approx(0.2)
    for mtype in (0, 1, 2):
        (cnt,) = c.send(0, mav.MAVLink_mission_request_list_message(1, 1, mtype))
        # the mission starts with home at seq 0 (ArduPlane); no obstacles here, so no fence
        assert cnt.count == (1 if mtype == 0 else 0) and cnt.mission_type == mtype and cnt.target_system == 255
    (ack,) = c.send(0, mav.MAVLink_mission_clear_all_message(1, 1, 255))
    assert ack.type == mav.MAV_MISSION_ACCEPTED
    (req,) = c.send(0, mav.MAVLink_mission_count_message(1, 1, 2, 1))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    item = mav.MAVLink_mission_item_int_message(1, 1, 0, 5, 5004, 0, 1, 4, 0, 0, 0, 473977420, 85455940, 0, 1)
    (req,) = c.send(0, item)
    assert req.seq == 1
    item.seq = 1
    (ack,) = c.send(0, item)
    assert ack.type == mav.MAV_MISSION_ACCEPTED and ack.mission_type == 1
    assert c.send(0, mav.MAVLink_mission_request_list_message(1, 1, 1))[0].count == 2
    (ack,) = c.send(0, mav.MAVLink_mission_count_message(1, 1, 3, 7))
    assert ack.type == mav.MAV_MISSION_UNSUPPORTED
    (ftp,) = c.send(0, mav.MAVLink_file_transfer_protocol_message(0, 1, 1, [1, 0, 0, 4] + [0] * 247))
    assert ftp.payload[3] == 129 and ftp.payload[5] == 4


def test_networks_and_identity():
    assert [len(r) for r in parse_networks("9", 20)] == [9, 9, 2]
    assert [len(r) for r in parse_networks(None, 600)] == [254, 254, 92]
    with pytest.raises(ValueError):
        parse_networks("0-4,6-9", 10)
    ident = make_identity(SimConfig(count=360, networks="9", base_port=0))
    assert ident.sysid.max() == 9 and ident.network.max() == 39
    assert len(set(ident.icao.tolist())) == 360 and ident.icao.max() < 1 << 24
    with pytest.raises(ValueError):
        SimConfig(count=300, networks="0-299")


def test_lockstep_clock_rules():
    clk = LockstepClock(0.5)
    clk.begin_frame(0, 0, 100.0)
    hb = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    assert not clk.note(0, PEER, hb) and clk.ready()  # a plain GCS does not hold the clock
    assert clk.note(0, PEER, body_rate_setpoint(0, 0.5, 0.0)) and clk.ready()
    clk.begin_frame(1, 100, 100.1)
    assert not clk.ready()
    assert not clk.note(0, PEER, body_rate_setpoint(0, 0.5, 0.0))  # stale echo does not answer
    assert clk.expire(100.3) == 0 and clk.expire(100.7) == 1 and clk.ready()
    clk.begin_frame(2, 200, 101.0)
    assert clk.ready()  # silent controller does not hold
    assert clk.note(0, PEER, body_rate_setpoint(200, 0.5, 0.0))
    clk.begin_frame(3, 300, 101.1)
    assert not clk.ready()  # live again


@pytest.mark.parametrize("signed", [False, True])
def test_every_peer_link_numbers_its_own_packets(signed: bool) -> None:
    """Two peers of two aircraft, different streams (one peer asks for LOCAL_POSITION_NED only): each
    (aircraft, peer) link gets consecutive sequence numbers across telemetry, replies and broadcasts, through
    the 255 -> 0 wrap, so a receiver's gaps are losses; signed frames verify."""
    from protocol.signing import SigningConfig

    sig = SigningConfig(secret_key=bytes(range(32)), initial_timestamp=1) if signed else None
    core = AutopilotCore(SimConfig(count=2, base_port=0, initial_pos=np.array([[0.0, 0.0], [50.0, 0.0]]),
                                   initial_phi=np.zeros(2), initial_v=np.full(2, 0.6)), signing=sig)
    a, b = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
    gcs = Encoder(255, 190)
    seen: dict[tuple[int, object], list[int]] = {}
    parsers = {(i, p): Parser(sig) for i in range(2) for p in (a, b)}

    def deliver(i: int, peer: object, data: bytes) -> None:
        for m in parsers[(i, peer)].feed(data):
            seen.setdefault((i, peer), []).append(m.get_seq())

    def ask(i: int, peer: object, msg) -> None:  # as VehicleSim.feed: the reply numbered on the asker's link
        (m,) = Parser().feed(gcs.encode(msg))
        row, _ = core.peers.touch(i, peer, 0.0, core.frame)
        for r in core.handle_message(i, m, peer, 0.0):
            deliver(i, peer, core.encode_for(row, r))

    for i in range(2):
        for p in (a, b):
            core.peers.touch(i, p, 0.0, 0)
    for i in range(2):  # peer b: only the position, at the frame rate
        ask(i, b, mav.MAVLink_request_data_stream_message(i + 1, 1, mav.MAV_DATA_STREAM_ALL, 0, 0))
        ask(i, b, mav.MAVLink_request_data_stream_message(i + 1, 1, mav.MAV_DATA_STREAM_POSITION, 20, 1))
    for f in range(400):
        for i, peer, data in core.telemetry_due():
            deliver(i, peer, data)
        if f % 7 == 0:
            ask(f % 2, a, mav.MAVLink_param_request_read_message(f % 2 + 1, 1, b"SR0_POSITION", -1))
        if f % 50 == 0:  # a PARAM_SET: the new value goes to every peer of the aircraft
            ask(0, b, mav.MAVLink_param_set_message(1, 1, b"SR0_EXTRA3", 2.0, mav.MAV_PARAM_TYPE_REAL32))
        for i, msg in core.drain_outbox():
            data = core.tx.encode_one(i, msg)
            for r in core.peers.rows_of(i):
                deliver(i, core.peers.peer[r], core.number_for(r, data))
        core.step_frame()
    assert set(seen) == set(parsers)
    counts = {k: len(v) for k, v in seen.items()}
    assert counts[(0, a)] > counts[(0, b)] + 400 and counts[(0, b)] > 400  # different traffic, past the wrap
    for key, seqs in seen.items():
        gaps = [(x, y) for x, y in zip(seqs, seqs[1:], strict=False) if (y - x) & 0xFF != 1]
        assert seqs[0] == 0 and not gaps, (key, gaps[:5])
    if signed:
        assert all(p.signing_counters()["goodsig_count"] == counts[k] for k, p in parsers.items())
