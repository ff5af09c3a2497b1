"""ArduPlane behaviour a ground-station user relies on (issue 8), sans-I/O through the MAVLink codec.

Commands, arming, AUTO missions with home at seq 0, fences from the mission's obstacles, stream
rates, capabilities, and a property test: random floats (NaN, inf, huge, negative) in every
parameter of every accepted COMMAND_LONG / COMMAND_INT get exactly one COMMAND_ACK.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from protocol import frames
from protocol.codec import Encoder, Parser
from vehicle_sim.autopilot import PlaneMode
from vehicle_sim.config import Obstacle, SimConfig
from vehicle_sim.core import AutopilotCore

PEER = ("127.0.0.1", 1)
ACCEPTED_COMMANDS = (
    mav.MAV_CMD_GUIDED_CHANGE_SPEED, mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mav.MAV_CMD_GUIDED_CHANGE_HEADING,
    mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_REQUEST_MESSAGE,
    mav.MAV_CMD_GET_HOME_POSITION, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAV_CMD_DO_REPOSITION, mav.MAV_CMD_DO_CHANGE_SPEED,
    mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_MISSION_START)


class Gcs:
    """Encodes like MAVProxy (sysid 255) and decodes the replies, so every value crosses the wire."""

    def __init__(self, core: AutopilotCore) -> None:
        self.core = core
        self.enc = Encoder(255, 190)
        self.back = Encoder(1, 1)
        self.parser = Parser()

    def send(self, msg, i: int = 0) -> list:
        (m,) = self.parser.feed(self.enc.encode(msg))
        replies = self.core.handle_message(i, m, PEER, 0.0)
        for r in replies:  # every reply must encode (field ranges)
            self.back.encode(r)
        return replies

    def long(self, cmd: int, *p: float) -> int:
        ps = list(p) + [0.0] * (7 - len(p))
        (ack,) = [r for r in self.send(mav.MAVLink_command_long_message(1, 1, cmd, 0, *ps))
                  if r.get_type() == "COMMAND_ACK"]
        assert ack.command == cmd
        return int(ack.result)

    def cint(self, cmd: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> int:
        (ack,) = [r for r in self.send(mav.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))
                  if r.get_type() == "COMMAND_ACK"]
        return int(ack.result)

    def outbox(self) -> list:
        return [m for _, m in self.core.drain_outbox()]


def make(n: int = 1, **kw) -> tuple[AutopilotCore, Gcs]:
    kw.setdefault("initial_pos", np.zeros((n, 2)))
    kw.setdefault("initial_phi", np.zeros(n))
    kw.setdefault("initial_v", np.full(n, 0.6))
    kw.setdefault("sp_timeout", 0.0)
    core = AutopilotCore(SimConfig(count=n, base_port=0, **kw))
    return core, Gcs(core)


def fly(core: AutopilotCore, seconds: float) -> None:
    for _ in range(int(round(seconds * core.config.rate))):
        core.step_frame()


def latlon(core: AutopilotCore, x: float, y: float) -> tuple[int, int]:
    lat, lon = frames.enu_to_latlon_e7(np.array([x, y]), core.config.origin)
    return int(lat), int(lon)


def test_disarm_in_flight_refused_unless_forced() -> None:
    core, g = make()
    assert g.long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0) == mav.MAV_RESULT_FAILED
    assert core.fleet.s.armed[0]
    assert g.long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0) == mav.MAV_RESULT_ACCEPTED
    assert not core.fleet.s.armed[0]
    assert any("Disarmed" in m.text for m in g.outbox() if m.get_type() == "STATUSTEXT")
    # disarmed: no setpoints, holds course at AIRSPEED_MIN
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0.0, 0.9) == mav.MAV_RESULT_FAILED
    fly(core, 5.0)
    assert core.fleet.s.v[0] == pytest.approx(core.fleet.params.get(0, "AIRSPEED_MIN"))
    assert core.fleet.s.phi[0] == pytest.approx(0.0, abs=1e-9)
    assert not core.message_now(0, "HEARTBEAT").base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert g.long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mav.MAV_RESULT_ACCEPTED


def test_change_heading_range_and_speed_acceleration() -> None:
    core, g = make()
    for bad in (360.0, -1.0, math.nan, math.inf):
        assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0.0, bad, 1.0) == mav.MAV_RESULT_DENIED
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0.0, 359.9, 1.0) == mav.MAV_RESULT_ACCEPTED
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, math.nan, 0.8) == mav.MAV_RESULT_DENIED
    # speed reached at the given acceleration (0.02 m/s^2: 0.6 -> 0.8 in 10 s)
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0.0, 0.8, 0.02) == mav.MAV_RESULT_ACCEPTED
    fly(core, 5.0)
    assert core.fleet.s.v_tgt[0] == pytest.approx(0.7, abs=0.01)
    fly(core, 6.0)
    assert core.fleet.s.v[0] == pytest.approx(0.8, abs=0.01)
    # held with no timeout (GUID_SP_TIMEOUT 1 s would have fired long ago)
    core2, g2 = make(sp_timeout=1.0)
    assert g2.cint(mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0.0, 180.0, 1.0) == mav.MAV_RESULT_ACCEPTED
    fly(core2, 20.0)
    assert frames.heading_to_yaw(core2.fleet.s.phi[0]) == pytest.approx(math.pi, abs=1e-3)
    assert core2.fleet.s.faults[0] == 0


def test_change_altitude_rejects_ground() -> None:
    core, g = make()
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, rel, z=0.0) == mav.MAV_RESULT_DENIED
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, rel, z=-5.0) == mav.MAV_RESULT_DENIED
    amsl = core.config.origin.alt0
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mav.MAV_FRAME_GLOBAL_INT, z=amsl) == mav.MAV_RESULT_DENIED
    assert g.cint(mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, rel, z=110.0) == mav.MAV_RESULT_ACCEPTED


def test_setspeed_reposition_rtl_loiter() -> None:
    core, g = make(initial_pos=np.array([[20.0, 0.0]]))
    assert g.long(mav.MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.9, -1.0) == mav.MAV_RESULT_ACCEPTED
    fly(core, 2.0)
    assert core.fleet.s.v[0] == pytest.approx(0.9, abs=1e-3)
    lat, lon = latlon(core, 20.0, 20.0)
    assert g.cint(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.0, 1.0, 0.0, 0.0, lat, lon,
                  100.0) == mav.MAV_RESULT_ACCEPTED
    fly(core, 90.0)
    rad = core.fleet.loiter_radius(0)
    assert rad == pytest.approx(1.21 * core.fleet.params.get(0, "WP_LOITER_RAD"))
    rel = core.fleet.s.pos[0] - np.array([20.0, 20.0])
    assert np.hypot(*rel) == pytest.approx(rad, rel=0.05)
    vel = core.fleet.ground_velocity()[0]
    assert rel[0] * vel[1] - rel[1] * vel[0] < 0  # clockwise
    assert g.long(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mav.MAV_RESULT_ACCEPTED
    assert core.fleet.s.mode[0] == PlaneMode.RTL
    fly(core, 90.0)
    assert np.hypot(*(core.fleet.s.pos[0] - core.fleet.s.home[0])) == pytest.approx(rad, rel=0.05)
    assert core.fleet.s.v[0] == pytest.approx(core.fleet.params.get(0, "AIRSPEED_CRUISE"))  # RTL at cruise
    assert g.long(mav.MAV_CMD_NAV_LOITER_UNLIM) == mav.MAV_RESULT_ACCEPTED
    assert core.fleet.s.mode[0] == PlaneMode.LOITER


def _upload(core: AutopilotCore, g: Gcs, mtype: int, items: list) -> None:
    (req,) = g.send(mav.MAVLink_mission_count_message(1, 1, len(items), mtype))
    for k, it in enumerate(items):
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == k
        (req,) = g.send(it)
    assert req.get_type() == "MISSION_ACK" and req.type == mav.MAV_MISSION_ACCEPTED


def _download(g: Gcs, mtype: int) -> list:
    (cnt,) = g.send(mav.MAVLink_mission_request_list_message(1, 1, mtype))
    out = []
    for k in range(cnt.count):
        (it,) = g.send(mav.MAVLink_mission_request_int_message(1, 1, k, mtype))
        out.append(it)
    return out


def test_auto_flies_two_waypoints_in_order_then_rtl() -> None:
    core, g = make()
    assert [it.command for it in _download(g, 0)] == [mav.MAV_CMD_NAV_WAYPOINT]  # home at seq 0
    wps = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]
    items = []
    for k, (x, y) in enumerate(wps):
        lat, lon = latlon(core, x, y)
        items.append(mav.MAVLink_mission_item_int_message(1, 1, k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                          mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon,
                                                          100.0, 0))
    _upload(core, g, 0, items)
    down = _download(g, 0)
    assert len(down) == 3 and (down[1].x, down[1].y) == (items[1].x, items[1].y)
    assert g.long(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PlaneMode.AUTO) == 0
    reached, current = [], []
    for _ in range(600):
        core.step_frame()
        for m in g.outbox():
            if m.get_type() == "MISSION_ITEM_REACHED":
                reached.append(m.seq)
            elif m.get_type() == "MISSION_CURRENT":
                current.append(m.seq)
    assert reached == [1, 2]
    assert current[:3] == [1, 2, 3]
    assert core.fleet.s.mode[0] == PlaneMode.RTL


def test_fences_are_the_obstacles_and_breach_is_reported() -> None:
    core, g = make(initial_pos=np.array([[-5.0, 0.0]]), obstacles=(Obstacle(3.0, 0.0, 1.0),), r_uav=0.0)
    fence = _download(g, mav.MAV_MISSION_TYPE_FENCE)
    assert [f.command for f in fence] == [mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION] and fence[0].param1 == 1.0
    assert core.message_now(0, "AUTOPILOT_VERSION").capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    status = []
    for _ in range(200):
        core.step_frame()
        status += [m for m in g.outbox() if m.get_type() in ("FENCE_STATUS", "STATUSTEXT")]
    fs = [m for m in status if m.get_type() == "FENCE_STATUS"]
    assert fs[0].breach_status == 1 and fs[0].breach_type == mav.FENCE_BREACH_BOUNDARY
    assert any("Fence breach" in m.text for m in status if m.get_type() == "STATUSTEXT")
    assert not core.fleet.s.alive[0]  # flew into the obstacle: the fence is the obstacle's circle
    # writable: a larger exclusion circle is breached before the obstacle; FENCE_ACTION 1 -> RTL
    core, g = make(initial_pos=np.array([[-8.0, 0.0]]), obstacles=(Obstacle(3.0, 0.0, 1.0),), r_uav=0.0)
    core.fleet.params.set(0, "FENCE_ACTION", 1)
    lat, lon = latlon(core, 3.0, 0.0)
    _upload(core, g, mav.MAV_MISSION_TYPE_FENCE, [mav.MAVLink_mission_item_int_message(
        1, 1, 0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0, 1, 4.0, 0, 0, 0, lat, lon, 0,
        mav.MAV_MISSION_TYPE_FENCE)])
    assert _download(g, mav.MAV_MISSION_TYPE_FENCE)[0].param1 == 4.0
    for _ in range(200):
        core.step_frame()
        if core.fleet.s.mode[0] == PlaneMode.RTL:
            break
    assert core.fleet.s.mode[0] == PlaneMode.RTL and core.fleet.s.alive[0]
    assert any(m.get_type() == "FENCE_STATUS" and m.breach_status == 1 for m in g.outbox())
    g.send(mav.MAVLink_mission_count_message(1, 1, 0, mav.MAV_MISSION_TYPE_FENCE))
    assert _download(g, mav.MAV_MISSION_TYPE_FENCE) == []


def test_stream_rate_above_frame_rate_answered_with_delivered_rate() -> None:
    core, g = make()
    assert g.long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 50.0) == 0  # 50 Hz asked
    replies = g.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                                      mav.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0))
    (iv,) = [r for r in replies if r.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == int(1e6 / core.config.rate)  # 10 Hz delivered (the frame rate)
    g.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_EXTRA2, 7, 1))  # 7 Hz: 10/1 frames
    replies = g.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                                      mav.MAVLINK_MSG_ID_VFR_HUD, 0, 0, 0, 0, 0, 0))
    (iv,) = [r for r in replies if r.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == int(1e6 / core.config.rate)


_FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                    st.sampled_from([0.0, 1.0, -1.0, 2.0, 4.0, 21196.0, 1e30, -1e30, 359.99, 360.0]))


@settings(max_examples=300, deadline=None)
@given(cmd=st.sampled_from(ACCEPTED_COMMANDS), p=st.lists(_FLOATS, min_size=7, max_size=7),
       use_int=st.booleans(), frame=st.integers(0, 255), xy=st.tuples(st.integers(-2**31, 2**31 - 1),
                                                                      st.integers(-2**31, 2**31 - 1)),
       mode=st.sampled_from([int(m) for m in PlaneMode]), profile=st.sampled_from(["fwswarm", "arduplane"]))
def test_every_command_is_acked_whatever_its_floats(cmd, p, use_int, frame, xy, mode, profile) -> None:
    core, g = make(profile=profile)
    core.fleet.set_mode(0, mode)
    if use_int:
        res = g.cint(cmd, frame, p[0], p[1], p[2], p[3], xy[0], xy[1], p[6])
    else:
        res = g.long(cmd, *p)
    assert res in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_FAILED, mav.MAV_RESULT_UNSUPPORTED)
    core.step_frame()
    core.step_frame()
    assert np.isfinite(core.fleet.s.pos).all() and np.isfinite(core.fleet.s.v).all()
    for m in g.outbox():
        g.back.encode(m)
