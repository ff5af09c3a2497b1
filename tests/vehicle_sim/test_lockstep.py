"""Lockstep over real UDP: controllers hold the clock; same seed + same inputs -> same telemetry bytes."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from vehicle_sim.autopilot import Fault
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim
from vehicle_sim.testing import EchoController, body_rate_setpoint, connect, wait_msg

mav = mavutil.mavlink


def _policy(k: int, ms: int):
    return body_rate_setpoint(ms, 0.4 + 0.1 * k, 0.3 * (-1) ** k)


def _run_once(n: int, frames: int) -> tuple[list[list[bytes]], VehicleSim]:
    sim = VehicleSim(SimConfig(count=n, base_port=0, networks="2", seed=7, wait_controllers=n,
                               lockstep_timeout=2.0, start_timeout=10.0))
    sim.open()
    try:
        with EchoController(sim.ports, policy=_policy, record=True) as ctl:
            sim.run_for(frames=frames)
            time.sleep(0.2)
        return ctl.received, sim
    finally:
        sim.close()


def test_lockstep_deterministic_and_held_by_controller():
    a, sim_a = _run_once(3, 40)
    b, sim_b = _run_once(3, 40)
    assert sim_a.clock.silenced == 0 and sim_b.clock.silenced == 0
    for k in range(3):
        assert len(a[k]) >= 40
        assert a[k] == b[k]
    assert sim_a.core.fleet.counters["accepted_setpoints"].min() >= 40
    assert (sim_a.core.fleet.s.faults == 0).all()
    # the commanded speeds were flown
    speeds = sim_a.core.fleet.s.v
    assert abs(speeds[0] - 0.4) < 1e-6 and abs(speeds[2] - 0.6) < 1e-6


def test_silent_controller_times_out_and_gcs_does_not_hold(sim_factory):
    sim = sim_factory(clock="lockstep", lockstep_timeout=0.2, sp_timeout=0.5, speedup=10.0)
    gcs = connect(sim.ports[0])  # plain GCS: heartbeats only, never holds the clock
    t0, w0 = sim.core.fleet.t, time.monotonic()
    time.sleep(0.5)
    ran, wall = sim.core.fleet.t - t0, time.monotonic() - w0
    assert 0.3 * 10 * wall < ran <= 10 * (wall + 0.25) + 0.1  # paced to real time x speedup, not free-running
    # a controller that sends one setpoint and then goes quiet holds the clock only for the timeout
    gcs.mav.set_position_target_local_ned_send(sim.core.time_boot_ms, 1, 1, mav.MAV_FRAME_BODY_NED, 1479,
                                               0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 30
    while sim.clock.silenced == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sim.clock.silenced >= 1
    # setpoints stopped -> failsafe in sim time, announced by STATUSTEXT and CRITICAL heartbeats
    wait_msg(gcs, "HEARTBEAT", cond=lambda h: h.system_status == mav.MAV_STATE_CRITICAL)
    assert sim.core.fleet.s.faults[0] & Fault.SETPOINT_TIMEOUT
    gcs.close()


def _run_with_launch(frames: int, t_launch: float) -> tuple[list[list[bytes]], VehicleSim]:
    """Aircraft 1 is launched at ``t_launch``: powered off before, its first frame held until it is controlled."""
    sim = VehicleSim(SimConfig(count=2, base_port=0, seed=7, wait_controllers=1, lockstep_timeout=2.0,
                               start_timeout=10.0, launch=((1, t_launch),), launch_timeout=10.0))
    sim.open()
    try:
        with EchoController(sim.ports, policy=_policy, record=True) as ctl:
            sim.run_for(frames=frames)
            time.sleep(0.2)
        return ctl.received, sim
    finally:
        sim.close()


@pytest.mark.parametrize("t_launch, first_ms", [(1.0, 1000), (1.05, 1100)])  # at a frame; between two (10 Hz)
def test_a_late_aircraft_is_silent_until_launched_and_its_launch_frame_is_held(t_launch: float, first_ms: int):
    a, sim = _run_with_launch(30, t_launch)
    assert sim.clock.silenced == 0
    assert [(i, round(t, 6)) for i, t in sim.launches] == [(1, first_ms / 1000.0)]
    assert sim.ground_truth()["launches"] == [{"i": 1, "t": sim.launches[0][1]}]
    c = sim.core.fleet.counters
    assert c["unpowered_dropped"][1] >= 1 and c["unpowered_dropped"][0] == 0  # the first heartbeat found it off
    # nothing came from aircraft 1 before its launch frame; from it on it streamed and was controlled
    from protocol.codec import Parser

    got = [m for d in a[1] for m in Parser().feed(d)]
    stamps = [m.time_boot_ms for m in got if hasattr(m, "time_boot_ms")]
    assert stamps and min(stamps) == first_ms and max(stamps) == 2900
    assert c["accepted_setpoints"][1] == 30 - first_ms // 100  # every frame from the first: none missed
    assert abs(sim.core.fleet.s.v[1] - 0.5) < 1e-6  # _policy(1, .) flies 0.5 m/s
    b, _ = _run_with_launch(30, t_launch)
    assert a == b  # deterministic, launch included


def test_start_timeout_counts_again_from_each_new_controller():
    """``start_timeout`` is a wait without progress: controllers that come one after another, each within the
    timeout of the one before, all fly from frame 0 although the last comes after the first timeout."""
    import threading

    sim = VehicleSim(SimConfig(count=2, base_port=0, seed=7, wait_controllers=2, lockstep_timeout=5.0,
                               start_timeout=1.5))
    sim.open()
    ctls = [EchoController([p], policy=_policy) for p in sim.ports]
    timers = [threading.Timer(delay, c.start) for delay, c in zip((1.0, 2.0), ctls, strict=True)]
    try:
        t0 = time.monotonic()
        for t in timers:
            t.start()
        sim.run_for(frames=5)
        held = time.monotonic() - t0
        # the second controller came 2.0 s in, after the first 1.5 s had passed: waited for, not started without
        assert held >= 1.9
        assert sim.core.fleet.counters["accepted_setpoints"].min() >= 4
    finally:
        for t in timers:
            t.cancel()
        for c in ctls:
            if c._thread is not None:
                c.stop()
        sim.close()
