"""Sans-I/O tests of the ground start and TAKEOFF mode of the simulated autopilot (``vehicle_sim.autopilot``,
"Ground start"): what it reports on the ground, that nothing but TAKEOFF when armed makes it fly, the take-off
run, the climb at TECS_CLMB_MAX to TKOFF_ALT, the loiter about the point TKOFF_DIST ahead, GUIDED afterwards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from swarm.airframe import AirframeLimits
from vehicle_sim.autopilot import TKO_CLIMB, TKO_LOITER, TKO_NONE, PlaneMode
from vehicle_sim.config import SimConfig
from vehicle_sim.core import AutopilotCore
from vehicle_sim.telemetry import build_fields, traffic_lists

PEER = ("127.0.0.1", 40001)
LIMITS = AirframeLimits(v_min=10.0, v_max=30.0, r_min=100.0, w_max=0.22, n_max_g=1.0, a_v_max=0.5)
HEADING = math.radians(53.13)  # ENU, the field mission's route direction


class Gcs:
    """Encodes like a ground station (sysid 255) and hands the decoded messages to the core."""

    def __init__(self, core: AutopilotCore) -> None:
        self.core = core
        self.enc = Encoder(255, 190)
        self.parser = Parser()

    def send(self, i: int, msg: object) -> list:
        (m,) = self.parser.feed(self.enc.encode(msg))
        return self.core.handle_message(i, m, PEER, 0.0)

    def command(self, i: int, cmd: int, *p: float) -> int:
        params = list(p) + [0.0] * (7 - len(p))
        (ack,) = [r for r in self.send(i, mav.MAVLink_command_long_message(i + 1, 1, cmd, 0, *params))
                  if r.get_type() == "COMMAND_ACK"]
        assert int(ack.command) == cmd
        return int(ack.result)

    def mode(self, i: int, custom: int) -> int:
        return self.command(i, mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)

    def arm(self, i: int, on: bool = True) -> int:
        return self.command(i, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if on else 0.0)


def ground_core(n: int = 2, spacing: float = 60.0, profile: str = "arduplane", **kw: object) -> AutopilotCore:
    pos = np.stack([np.arange(n) * spacing, np.zeros(n)], axis=1)
    cfg = SimConfig(count=n, networks=f"0-{n - 1}", limits=LIMITS, initial_pos=pos, initial_phi=np.full(n, HEADING),
                    ground_start=True, profile=profile, dt=0.1, rate=10.0, clock="realtime",
                    params=(("AIRSPEED_CRUISE", 22.0), ("WP_LOITER_RAD", 120.0)), **kw)  # type: ignore[arg-type]
    return AutopilotCore(cfg)


def frames_for(core: AutopilotCore, seconds: float) -> None:
    for _ in range(int(round(seconds * core.config.rate))):
        core.step_frame()


def test_on_the_ground_it_reports_standby_in_manual_and_stays_put() -> None:
    core = ground_core()
    fl = core.fleet
    idx = np.arange(fl.n)
    start = fl.s.pos.copy()
    frames_for(core, 10.0)
    hb = build_fields(fl, "HEARTBEAT", idx, core.time_boot_ms)
    assert np.all(np.asarray(hb["custom_mode"]) == PlaneMode.MANUAL)
    assert np.all(np.asarray(hb["system_status"]) == mav.MAV_STATE_STANDBY)
    assert not np.any(np.asarray(hb["base_mode"]) & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    gp = build_fields(fl, "GLOBAL_POSITION_INT", idx, core.time_boot_ms)
    assert np.all(np.asarray(gp["relative_alt"]) == 0) and np.all(np.asarray(gp["vx"]) == 0)
    assert np.all(np.asarray(gp["vy"]) == 0)
    hud = build_fields(fl, "VFR_HUD", idx, core.time_boot_ms)
    assert np.all(np.asarray(hud["groundspeed"]) == 0.0) and np.all(np.asarray(hud["airspeed"]) == 0.0)
    assert np.array_equal(fl.s.pos, start) and not fl.s.airborne.any()
    # powered: it answers (a parameter read), but on the ground it is nobody's traffic
    (pv,) = Gcs(core).send(0, mav.MAVLink_param_request_read_message(1, 1, b"TKOFF_ALT", -1))
    assert pv.get_type() == "PARAM_VALUE" and pv.param_value == pytest.approx(100.0)
    assert traffic_lists(fl, idx)[1].size == 0


def test_guided_on_the_ground_does_not_take_off_and_a_disarm_there_is_accepted() -> None:
    core = ground_core()
    gcs = Gcs(core)
    fl = core.fleet
    start = fl.s.pos.copy()
    assert gcs.arm(0) == mav.MAV_RESULT_ACCEPTED and gcs.mode(0, PlaneMode.GUIDED) == mav.MAV_RESULT_ACCEPTED
    heading = mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0, 0, 90.0, 5.0, 0, 0,
                                              0, 0)
    (ack,) = gcs.send(0, heading)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    frames_for(core, 20.0)
    assert np.array_equal(fl.s.pos, start) and fl.s.alt[0] == 0.0 and fl.s.v[0] == 0.0 and not fl.s.airborne[0]
    assert int(fl.mav_state()[0]) == mav.MAV_STATE_ACTIVE  # armed
    assert gcs.arm(0, on=False) == mav.MAV_RESULT_ACCEPTED and not fl.s.armed[0]


def test_takeoff_runs_climbs_at_tecs_clmb_max_to_tkoff_alt_then_loiters_ahead() -> None:
    core = ground_core()
    gcs = Gcs(core)
    fl = core.fleet
    s = fl.s
    assert gcs.mode(0, PlaneMode.TAKEOFF) == mav.MAV_RESULT_ACCEPTED
    frames_for(core, 5.0)
    assert not s.airborne[0] and s.v[0] == 0.0  # disarmed in TAKEOFF: waits
    start = s.pos[0].copy()
    assert gcs.arm(0) == mav.MAV_RESULT_ACCEPTED
    assert any("Takeoff to 100m for 200.0m" in m.text for _, m in core.drain_outbox() if m.get_type() == "STATUSTEXT")
    t, alt, pos, speed = [], [], [], []
    for k in range(600):  # 60 s
        core.step_frame()
        t.append(k * 0.1 + 0.1)
        alt.append(float(s.alt[0]))
        pos.append(s.pos[0].copy())
        speed.append(float(s.v[0]))
    t_a, alt_a, pos_a, v_a = np.array(t), np.array(alt), np.array(pos), np.array(speed)
    # the run: on the ground along the heading until AIRSPEED_MIN (10 m/s at 3 m/s^2: ~3.4 s, ~17 m)
    rot = int(np.argmax(alt_a > 0.0))
    assert 3.0 <= t_a[rot] <= 4.0 and np.all(alt_a[:rot] == 0.0)
    run = pos_a[rot] - start
    assert 14.0 < np.linalg.norm(run) < 21.0
    assert math.atan2(run[1], run[0]) == pytest.approx(HEADING, abs=1e-6)
    assert fl.airborne_t[0] == pytest.approx(5.0 + t_a[rot], abs=0.11) and math.isnan(fl.airborne_t[1])
    # the climb: TECS_CLMB_MAX (5 m/s) up to TKOFF_ALT (100 m), and no higher
    rate = np.diff(alt_a[rot + 5:rot + 100]) / 0.1
    assert np.allclose(rate, 5.0)
    top = int(np.argmax(alt_a >= 100.0))
    assert t_a[top] == pytest.approx(t_a[rot] + 20.0, abs=0.3) and alt_a.max() == pytest.approx(100.0)
    # the speed target goes to AIRSPEED_CRUISE at the profile's slew
    assert v_a[-1] == pytest.approx(22.0, abs=0.2)
    # straight out until TKOFF_DIST (200 m) from the start, then the loiter about the point 200 m ahead (mode
    # stays TAKEOFF), at the radius ArduPlane flies for WP_LOITER_RAD (1.21 x 120 m)
    assert fl.tko_stage[0] == TKO_LOITER and s.mode[0] == PlaneMode.TAKEOFF
    gone = np.linalg.norm(pos_a - start, axis=1)
    out = int(np.argmax(gone >= 199.0))
    assert out > rot
    off = (pos_a[:out] - start) @ np.array([-math.sin(HEADING), math.cos(HEADING)])
    assert np.abs(off).max() < 1e-6
    centre = start + 200.0 * np.array([math.cos(HEADING), math.sin(HEADING)])
    r = np.linalg.norm(pos_a[-150:] - centre, axis=1)
    assert np.abs(r - fl.loiter_radius(0)).max() < 10.0 and fl.loiter_radius(0) == pytest.approx(145.2)
    # the other aircraft never moved
    assert s.alt[1] == 0.0 and not s.airborne[1] and fl.tko_stage[1] == TKO_NONE


def test_guided_after_the_takeoff_flies_the_guided_commands_at_the_altitude_reached() -> None:
    core = ground_core(n=1)
    gcs = Gcs(core)
    fl = core.fleet
    gcs.arm(0)
    gcs.mode(0, PlaneMode.TAKEOFF)
    while fl.s.alt[0] < 90.0:
        core.step_frame()
    assert fl.tko_stage[0] in (TKO_CLIMB, TKO_LOITER)  # past TKOFF_DIST: loitering up to TKOFF_ALT
    assert gcs.mode(0, PlaneMode.GUIDED) == mav.MAV_RESULT_ACCEPTED
    assert fl.tko_stage[0] == TKO_NONE
    held = float(fl.s.alt[0])
    # heading north (yaw 0 deg) at a 5 m/s^2 lateral limit: it turns there
    (ack,) = gcs.send(0, mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0, 0, 0.0,
                                                         5.0, 0, 0, 0, 0))
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    frames_for(core, 30.0)
    assert math.degrees(float(fl.s.phi[0])) == pytest.approx(90.0, abs=2.0)  # north in ENU
    assert fl.s.alt[0] == pytest.approx(held) and 90.0 <= held < 91.0
    # in the air a disarm is refused again
    assert gcs.arm(0, on=False) == mav.MAV_RESULT_FAILED


def test_takeoff_entered_in_the_air_climbs_or_loiters_where_it_is() -> None:
    cfg = SimConfig(count=2, limits=LIMITS, initial_pos=np.array([[0.0, 0.0], [0.0, 500.0]]),
                    initial_phi=np.zeros(2), initial_v=np.full(2, 22.0), initial_alt=np.array([100.0, 60.0]),
                    profile="arduplane", dt=0.1, rate=10.0, params=(("WP_LOITER_RAD", 120.0),))
    core = AutopilotCore(cfg)
    gcs = Gcs(core)
    fl = core.fleet
    assert fl.s.airborne.all()
    gcs.mode(0, PlaneMode.TAKEOFF)
    gcs.mode(1, PlaneMode.TAKEOFF)
    texts = [m.text for _, m in core.drain_outbox() if m.get_type() == "STATUSTEXT"]
    assert texts == ["Above TKOFF alt - loitering", "Climbing to TKOFF alt then loitering"]
    assert fl.tko_stage.tolist() == [TKO_LOITER, TKO_CLIMB]
    frames_for(core, 60.0)
    assert fl.s.alt.tolist() == pytest.approx([100.0, 100.0])
    r0 = np.linalg.norm(fl.s.pos[0] - [0.0, 0.0])  # about where it was
    assert abs(r0 - fl.loiter_radius(0)) < 15.0


def test_aircraft_on_the_ground_collide_with_nothing() -> None:
    core = ground_core(n=2, spacing=0.2)  # 0.2 m apart: inside the collision distance (0.4 m)
    fl = core.fleet
    frames_for(core, 2.0)
    assert fl.collisions == [] and fl.s.alive.all()
    # the same two in the air collide at once
    cfg = SimConfig(count=2, limits=LIMITS, initial_pos=np.array([[0.0, 0.0], [0.2, 0.0]]),
                    initial_phi=np.full(2, HEADING), profile="arduplane", dt=0.1, rate=10.0)
    air = AutopilotCore(cfg)
    air.step_frame()
    assert len(air.fleet.collisions) == 1


def test_air_start_keeps_every_aircraft_airborne_and_out_of_takeoff() -> None:
    cfg = SimConfig(count=3, limits=LIMITS, profile="arduplane", dt=0.1, rate=10.0)
    core = AutopilotCore(cfg)
    frames_for(core, 1.0)
    fl = core.fleet
    assert fl.s.airborne.all() and not fl.tko_stage.any() and np.all(fl.airborne_t == 0.0)
    assert np.all(fl.s.mode == PlaneMode.GUIDED) and np.all(fl.s.armed)
