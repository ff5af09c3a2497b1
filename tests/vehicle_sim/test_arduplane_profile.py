"""The arduplane profile replays the commands measured on a SITL ArduPlane (tests/data/arduplane-guided).

Every command of ``commands.json`` is sent (through the MAVLink codec) to a simulated aircraft of the
``arduplane`` profile configured with the SITL's ``params.json``; the step responses are measured the
way ``summary.json`` measured the SITL's (10 Hz samples) and must lie within 20 % of it: t90 and peak
turn rate of every heading step with param3 > 0, t90 and speed-target slew of every speed step, and
the DO_REPOSITION loiter radius. Heading steps with param3 = 0 (ArduPlane raises it to 0.05 m/s^2)
must never reach 90 % and turn less than 10 deg, as measured (2.0-7.7 deg).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol import frames
from protocol.codec import Encoder, Parser
from protocol.identity import autopilot_profile
from vehicle_sim.airframe import AirframeLimits
from vehicle_sim.config import SimConfig
from vehicle_sim.core import AutopilotCore

DATA = Path(__file__).resolve().parent.parent / "data" / "arduplane-guided"
COMMANDS = json.loads((DATA / "commands.json").read_text())
PARAMS = json.loads((DATA / "params.json").read_text())
SUMMARY = json.loads((DATA / "summary.json").read_text())
PEER = ("127.0.0.1", 1)
V0 = 22.0  # m/s, the SITL's airspeed before every step
TOL = 0.20


def _core(compass_deg: float = 0.0) -> AutopilotCore:
    lim = AirframeLimits(v_min=PARAMS["AIRSPEED_MIN"], v_max=PARAMS["AIRSPEED_MAX"], r_min=5.0, w_max=3.0)
    names = ("AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "WP_LOITER_RAD", "RTL_RADIUS", "WP_RADIUS", "TECS_CLMB_MAX",
             "TECS_SINK_MAX")
    cfg = SimConfig(count=1, base_port=0, profile="arduplane", limits=lim, initial_pos=np.zeros((1, 2)),
                    initial_phi=np.array([frames.yaw_to_heading(math.radians(compass_deg))]),
                    initial_v=np.array([V0]), params=tuple((n, float(PARAMS[n])) for n in names))
    return AutopilotCore(cfg)


def _send(core: AutopilotCore, msg) -> list:
    (m,) = Parser().feed(Encoder(255, 190).encode(msg))
    return core.handle_message(0, m, PEER, 0.0)


def _command_int(c: dict) -> mav.MAVLink_command_int_message:
    return mav.MAVLink_command_int_message(1, 1, int(c["frame"]), int(c["command"]), 0, 0, float(c["param1"]),
                                           float(c["param2"]), float(c["param3"]), float(c["param4"]), int(c["x"]),
                                           int(c["y"]), float(c["z"]))


def _ack(replies: list) -> int:
    (ack,) = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    return int(ack.result)


def _fly(core: AutopilotCore, seconds: float, probe) -> np.ndarray:
    out = []
    for _ in range(int(round(seconds * core.config.rate))):
        core.step_frame()
        out.append(probe(core))
    return np.array(out)


def _rel(x: float, ref: float) -> float:
    return abs(x - ref) / abs(ref)


HEADING = [c for c in COMMANDS if c.get("command") == 43002]
SPEED = [c for c in COMMANDS if c.get("command") == 43000]


@pytest.mark.parametrize("c", HEADING, ids=[c["experiment"] for c in HEADING])
def test_heading_step_matches_sitl(c: dict) -> None:
    sm = SUMMARY[c["experiment"]]
    step = float(sm["step_deg"])
    core = _core(compass_deg=(c["param2"] - step) % 360.0)
    assert _ack(_send(core, _command_int(c))) == c["ack_result"]
    seconds = min(float(sm["duration_s"]), 90.0)
    course = _fly(core, seconds, lambda k: k.fleet.s.phi[0])
    turned = np.abs(np.degrees(np.unwrap(np.r_[course[0], course] - course[0])))[1:]  # deg, every 0.1 s
    t = np.arange(1, turned.size + 1) / core.config.rate
    rate = (turned[20:] - turned[:-20]) / 2.0  # deg/s over a 2 s window
    reached = turned >= 0.9 * abs(step)
    if c["param3"] > 0:
        t90 = float(t[np.argmax(reached)])
        assert reached.any() and _rel(t90, sm["t90_s"]) <= TOL, (t90, sm["t90_s"])
        assert _rel(float(rate.max()), sm["peak_turn_rate_dps"]) <= TOL, (rate.max(), sm["peak_turn_rate_dps"])
        # held with no timeout (the silent run: nothing sent for 90 s)
        assert abs(turned[-1] - abs(step)) < 1.0
    else:
        assert not reached.any() and turned[-1] < 10.0, turned[-1]


@pytest.mark.parametrize("c", SPEED, ids=[c["experiment"] for c in SPEED])
def test_speed_step_matches_sitl(c: dict) -> None:
    sm = SUMMARY[c["experiment"]]
    core = _core()
    assert _ack(_send(core, _command_int(c))) == c["ack_result"]
    vt = _fly(core, 40.0, lambda k: (k.fleet.s.v[0], k.fleet.s.v_tgt[0]))
    v, tgt = vt[:, 0], vt[:, 1]
    t = np.arange(1, v.size + 1) / core.config.rate
    f = (v - V0) / (sm["to_mps"] - V0)
    t90 = float(t[np.argmax(f >= 0.9)])
    assert _rel(t90, sm["t90_s"]) <= TOL, (t90, sm["t90_s"])
    g = (tgt - V0) / (sm["to_mps"] - V0)
    t10, t90t = float(t[np.argmax(g >= 0.1)]), float(t[np.argmax(g >= 0.9)])
    slew = 0.8 * abs(sm["to_mps"] - V0) / (t90t - t10)
    assert _rel(slew, sm["target_airspeed_slew_mps2"]) <= TOL, (slew, sm["target_airspeed_slew_mps2"])
    assert abs(v[-1] - sm["to_mps"]) < 0.1


def test_reposition_loiters_clockwise_at_sitl_radius() -> None:
    (c,) = [c for c in COMMANDS if c.get("experiment") == "reposition_500m_clean.csv"]
    sm = SUMMARY[c["experiment"]]
    core = _core(compass_deg=0.0)  # north; the point is start_distance to the right (east)
    point = np.array([sm["start_distance_m"], 0.0])
    lat, lon = frames.enu_to_latlon_e7(point, core.config.origin)
    cmd = dict(c, x=int(lat), y=int(lon))
    assert _ack(_send(core, _command_int(cmd))) == c["ack_result"]
    pos = _fly(core, 150.0, lambda k: k.fleet.s.pos[0].copy())
    d = np.hypot(*(pos - point).T)
    t = np.arange(1, d.size + 1) / core.config.rate
    radius = float(d[t >= 60.0].mean())
    assert _rel(radius, sm["loiter_radius_mean_m_after60s"]) <= TOL, radius
    assert _rel(float(t[np.argmax(d < 100.0)]), sm["t_within_100m_s"]) <= TOL
    rel = pos[t >= 60.0] - point
    turn = rel[:-1, 0] * rel[1:, 1] - rel[:-1, 1] * rel[1:, 0]  # z of the 2-D cross product
    assert (turn < 0).all()  # clockwise (ENU)


def test_velocity_setpoints_are_ignored_without_ack() -> None:
    core = _core()
    before = core.fleet.s.phi[0], core.fleet.s.v[0]
    for c in [c for c in COMMANDS if c.get("message") == "SET_POSITION_TARGET_LOCAL_NED"]:
        msg = mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, int(c["frame"]), int(c["type_mask"]), 0, 0, 0,
                                                                 float(c["vx"]), float(c["vy"]), float(c["vz"]), 0,
                                                                 0, 0, 0, 0)
        assert _send(core, msg) == []
        core.step_frame()
    assert (core.fleet.s.phi[0], core.fleet.s.v[0]) == pytest.approx(before)


def test_profiles_are_told_apart_from_autopilot_version() -> None:
    for profile, expected in (("arduplane", "arduplane"), ("fwswarm", "fwswarm")):
        core = AutopilotCore(SimConfig(count=1, base_port=0, profile=profile))
        hb = core.message_now(0, "HEARTBEAT")
        av = core.message_now(0, "AUTOPILOT_VERSION")
        assert autopilot_profile(hb.autopilot, hb.type, av.vendor_id, av.product_id) == expected
        assert autopilot_profile(hb.autopilot, hb.type, None, None) == "arduplane"
    assert autopilot_profile(mav.MAV_AUTOPILOT_PX4, mav.MAV_TYPE_FIXED_WING, None, None) == "px4"
    assert autopilot_profile(mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_TYPE_QUADROTOR, 0, 0) == "unknown"


def test_cli_profile_flag() -> None:
    import argparse

    from vehicle_sim import cli

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    cli.add_parser(sub)
    args = p.parse_args(["vehicles", "--count", "2", "--profile", "arduplane"])
    assert cli.config_from_args(args).profile == "arduplane"
    args = p.parse_args(["vehicles", "--count", "2"])
    assert cli.config_from_args(args).profile == "fwswarm"
