"""Integration tests over real UDP on loopback with a pymavlink client."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from protocol.errors import PortInUseError
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim
from vehicle_sim.testing import connect, wait_msg

mav = mavutil.mavlink


def test_heartbeat_mode_and_arm(sim_factory):
    sim = sim_factory(count=2, initial_armed=False)
    m = connect(sim.ports[1])
    hb = wait_msg(m, "HEARTBEAT")
    assert hb.type == mav.MAV_TYPE_FIXED_WING and hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.get_srcSystem() == 2 and hb.get_srcComponent() == 1
    assert mavutil.mode_string_v10(hb) == "GUIDED"
    assert hb.system_status == mav.MAV_STATE_STANDBY
    m.mav.command_long_send(2, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait_msg(m, "COMMAND_ACK")
    assert (ack.command, ack.result) == (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == (255, 0)
    hb = wait_msg(m, "HEARTBEAT", cond=lambda h: h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == mav.MAV_STATE_ACTIVE
    # mode change both ways: DO_SET_MODE (pymavlink set_mode) and the old SET_MODE message
    m.set_mode(m.mode_mapping()["LOITER"])
    ack = wait_msg(m, "COMMAND_ACK")
    assert ack.command == mav.MAV_CMD_DO_SET_MODE and ack.result == mav.MAV_RESULT_ACCEPTED
    wait_msg(m, "HEARTBEAT", cond=lambda h: mavutil.mode_string_v10(h) == "LOITER")
    m.mav.set_mode_send(2, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    ack = wait_msg(m, "COMMAND_ACK")
    assert ack.command == 11 and ack.result == mav.MAV_RESULT_ACCEPTED
    wait_msg(m, "HEARTBEAT", cond=lambda h: mavutil.mode_string_v10(h) == "GUIDED")
    m.mav.command_long_send(2, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 99, 0, 0, 0, 0, 0)
    assert wait_msg(m, "COMMAND_ACK").result == mav.MAV_RESULT_FAILED
    m.mav.command_long_send(2, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_msg(m, "COMMAND_ACK").result == mav.MAV_RESULT_FAILED  # in flight: only a forced disarm
    m.mav.command_long_send(2, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    assert wait_msg(m, "COMMAND_ACK").result == mav.MAV_RESULT_ACCEPTED
    wait_msg(m, "HEARTBEAT", cond=lambda h: not h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    m.mav.command_long_send(2, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_msg(m, "COMMAND_ACK").result == mav.MAV_RESULT_UNSUPPORTED
    m.close()


def test_request_messages_and_sys_status(sim_factory):
    sim = sim_factory()
    m = connect(sim.ports[0])
    m.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                            0, 0, 0, 0, 0, 0)
    av = wait_msg(m, "AUTOPILOT_VERSION")
    for bit in ("MAVLINK2", "COMMAND_INT", "MISSION_INT", "SET_POSITION_TARGET_LOCAL_NED"):
        assert av.capabilities & getattr(mav, f"MAV_PROTOCOL_CAPABILITY_{bit}")
    assert av.flight_sw_version != 0
    m.mav.command_long_send(1, 1, mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    home = wait_msg(m, "HOME_POSITION")
    assert abs(home.latitude - 473977420) < 20000
    m.mav.command_int_send(1, 1, 0, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 0, 1, 0, 0, 0, 0, 0, 0)
    wait_msg(m, "AUTOPILOT_VERSION")
    ss = wait_msg(m, "SYS_STATUS", timeout=3)
    need = mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_GEOFENCE | mav.MAV_SYS_STATUS_PREARM_CHECK
    assert ss.onboard_control_sensors_health & need == need
    m.mav.timesync_send(0, 12345)
    ts = wait_msg(m, "TIMESYNC", cond=lambda t: t.ts1 == 12345)
    assert ts.tc1 > 0
    m.close()


def test_params_change_behaviour(sim_factory):
    sim = sim_factory(initial_v=[0.9])
    m = connect(sim.ports[0])
    m.mav.param_request_list_send(1, 1)
    names = set()
    deadline = time.monotonic() + 3
    count = None
    while time.monotonic() < deadline and (count is None or len(names) < count):
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if pv:
            names.add(pv.param_id)
            count = pv.param_count
    assert {"AIRSPEED_MIN", "AIRSPEED_MAX", "GUID_SP_TIMEOUT", "ADSB_LIST_RADIUS", "SR0_POSITION"} <= names
    assert len(names) == count
    m.mav.param_request_read_send(1, 1, b"AIRSPEED_MAX", -1)
    assert wait_msg(m, "PARAM_VALUE", cond=lambda p: p.param_id == "AIRSPEED_MAX").param_value == pytest.approx(1.0)
    m.mav.param_set_send(1, 1, b"AIRSPEED_MAX", 0.5, mav.MAV_PARAM_TYPE_REAL32)
    pv = wait_msg(m, "PARAM_VALUE", cond=lambda p: p.param_id == "AIRSPEED_MAX")
    assert pv.param_value == pytest.approx(0.5)
    # out of range: refused, unchanged value + STATUSTEXT
    m.mav.param_set_send(1, 1, b"AIRSPEED_MAX", 50.0, mav.MAV_PARAM_TYPE_REAL32)
    pv = wait_msg(m, "PARAM_VALUE", cond=lambda p: p.param_id == "AIRSPEED_MAX")
    assert pv.param_value == pytest.approx(0.5)
    assert "refused" in wait_msg(m, "STATUSTEXT").text
    # a setpoint asking for 0.9 m/s is now beyond tolerance; 0.5 is flown
    m.mav.set_position_target_local_ned_send(0, 1, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, 0.5, 0, 0,
                                             0, 0, 0, 0, 0)
    wait_msg(m, "VFR_HUD", timeout=4, cond=lambda h: abs(h.airspeed - 0.5) < 0.01)
    m.close()


def test_stream_rates_per_peer(sim_factory):
    sim = sim_factory(speedup=4.0)
    a = connect(sim.ports[0])
    b = connect(sim.ports[0])
    # peer a: ATTITUDE off via SET_MESSAGE_INTERVAL, VFR_HUD to 2 Hz via REQUEST_DATA_STREAM
    a.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mav.MAVLINK_MSG_ID_ATTITUDE, -1,
                            0, 0, 0, 0, 0)
    assert wait_msg(a, "COMMAND_ACK").result == mav.MAV_RESULT_ACCEPTED
    a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA2, 2, 1)
    a.mav.command_long_send(1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0, mav.MAVLINK_MSG_ID_VFR_HUD, 0, 0, 0, 0,
                            0, 0)
    # no settling wait: both changes were made before the autopilot answered (in order on the same socket), and
    # wait_msg read and dropped everything sent before the answer
    assert wait_msg(a, "MESSAGE_INTERVAL").interval_us == 500000
    counts = {id(a): {}, id(b): {}}
    t0 = sim.core.fleet.t
    deadline = time.monotonic() + 1.5
    while time.monotonic() < deadline:
        for c in (a, b):
            msg = c.recv_match(blocking=False)
            if msg is not None:
                counts[id(c)][msg.get_type()] = counts[id(c)].get(msg.get_type(), 0) + 1
            else:
                time.sleep(0.002)
    for c in (a, b):
        while (msg := c.recv_match(blocking=False)) is not None:
            counts[id(c)][msg.get_type()] = counts[id(c)].get(msg.get_type(), 0) + 1
    span = sim.core.fleet.t - t0
    ca, cb = counts[id(a)], counts[id(b)]
    assert ca.get("ATTITUDE", 0) == 0 and cb["ATTITUDE"] >= 0.7 * 10 * span
    assert 1.4 * span <= ca["VFR_HUD"] <= 2.6 * span + 2 and cb["VFR_HUD"] >= 0.7 * 10 * span
    a.close()
    b.close()


def test_wrong_target_and_malformed_counted(sim_factory):
    sim = sim_factory()
    m = connect(sim.ports[0])
    m.mav.command_long_send(7, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    m.mav.set_position_target_local_ned_send(0, 9, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, 0.5, 0, 0,
                                             0, 0, 0, 0, 0)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.sendto(b"\x00\x01garbage" * 10, ("127.0.0.1", sim.ports[0]))
    good = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav.MAVLink(None, 255, 0))
    s.sendto(good[:-3] + b"\x00\x00\x00", ("127.0.0.1", sim.ports[0]))  # bad CRC
    s.sendto(good[:8], ("127.0.0.1", sim.ports[0]))  # truncated
    s.close()
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        st = sim.endpoint_stats(0)
        if st["wrong_target"] >= 2 and st["bad_crc"] >= 1 and st["truncated"] >= 1 and st["garbage_bytes"] > 0:
            break
        time.sleep(0.05)
    st = sim.endpoint_stats(0)
    assert st["wrong_target"] == 2 and st["bad_crc"] >= 1 and st["truncated"] >= 1 and st["garbage_bytes"] > 0
    assert not sim.core.fleet.s.armed[0] or sim.config.initial_armed
    assert sim.core.fleet.counters["accepted_setpoints"][0] == 0
    wait_msg(m, "HEARTBEAT")  # still alive
    m.close()


def test_signing(sim_factory):
    sim = sim_factory(signing_passphrase="swarm-secret", initial_armed=False)
    s = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.ports[0]}", source_system=255)
    s.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)  # unsigned
    deadline = time.monotonic() + 30  # (generous: a loaded machine; the loop ends on the condition)
    while sim.endpoint_stats(0)["unsigned_rejected"] < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sim.endpoint_stats(0)["unsigned_rejected"] >= 1 and not sim.core.fleet.s.armed[0]
    import hashlib

    s.setup_signing(hashlib.sha256(b"swarm-secret").digest(), sign_outgoing=True)
    s.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait_msg(s, "COMMAND_ACK", timeout=30)  # (3 s was too short beside the first kernel compile of a fresh clone)
    assert ack.result == mav.MAV_RESULT_ACCEPTED and ack.get_signed()
    assert sim.core.fleet.s.armed[0]
    s.close()


def test_port_in_use():
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    port = blocker.getsockname()[1]
    sim = VehicleSim(SimConfig(count=2, base_port=port - 1))
    with pytest.raises(PortInUseError) as ei:
        sim.open()
    assert ei.value.port == port
    code = ("import argparse,sys\nfrom vehicle_sim import cli\np=argparse.ArgumentParser();"
            "s=p.add_subparsers();cli.add_parser(s)\na=p.parse_args(sys.argv[1:]);sys.exit(a.func(a))")
    r = subprocess.run([sys.executable, "-c", code, "vehicles", "--count", "2", "--base-port", str(port - 1),
                        "--duration", "0.1"], capture_output=True, text=True, timeout=60)
    blocker.close()
    assert r.returncode == 2
    assert f"127.0.0.1:{port}" in r.stderr and len(r.stderr.strip().splitlines()) == 1
