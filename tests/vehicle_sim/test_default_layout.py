"""The default layout of ``fwswarm vehicles --count N`` flies collision-free with nobody commanding it (issue 17, 1).

The configuration is what the command builds from its arguments (:func:`vehicle_sim.cli.config_from_args`);
the simulator is the real :class:`VehicleSim` on loopback ports, stepped in its lockstep clock (no controller
holds it, so it paces itself at ``--speedup``; a huge speedup makes 60 simulated seconds take well under a second
of waiting). A peer that only listens sees every aircraft keep flying: armed, GUIDED, active, at cruise speed.
"""

from __future__ import annotations

import argparse
import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from vehicle_sim import cli
from vehicle_sim.autopilot import Fleet, PlaneMode, default_spawn_spacing
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim


def _config(*argv: str) -> SimConfig:
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    return cli.config_from_args(parser.parse_args(["vehicles", *argv]))


@pytest.mark.parametrize("count", [1, 4, 9, 360])
def test_default_layout_flies_60_s_uncommanded_without_collision(count: int) -> None:
    cfg = _config("--count", str(count), "--base-port", "0", "--speedup", "1e6")
    sim = VehicleSim(cfg)
    sim.open()
    try:
        lim = cfg.limits
        s = sim.core.fleet.s
        min_sep = math.inf
        for _ in range(60):  # 60 s, the separation checked every simulated second besides the collision check
            sim.run_for(1.0)
            if count > 1:
                d = np.hypot(*(s.pos[:, None, :] - s.pos[None, :, :]).transpose(2, 0, 1))
                min_sep = min(min_sep, float(d[np.triu_indices(count, 1)].min()))
        assert sim.core.fleet.t == pytest.approx(60.0)
        assert sim.collisions == []
        assert bool(s.alive.all()) and not s.failed.any()
        assert min_sep > 2 * cfg.d_coll  # not merely no collision: the circles never come near each other
        assert (s.mode == PlaneMode.GUIDED).all() and s.armed.all()
        assert np.all(s.v >= lim.v_min)  # flying, not stopped
        radius = sim.core.fleet.loiter_radius(0)
        # still loitering on the circle about home it started on
        np.testing.assert_allclose(np.hypot(*(s.pos - s.home).T), radius, atol=0.05 * radius)
    finally:
        sim.close()


def test_listener_sees_every_aircraft_active_and_flying() -> None:
    cfg = _config("--count", "4", "--base-port", "0", "--speedup", "50")
    sim = VehicleSim(cfg)
    sim.open()
    th = sim.start_background()
    try:
        enc, parser = Encoder(255, 190), Parser()
        seen: dict[int, tuple[int, int, float]] = {}
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(0.5)
            hb: dict[int, tuple[int, int]] = {}
            end = time.monotonic() + 60.0
            next_hb = 0.0
            while len(seen) < 4 and time.monotonic() < end:
                if time.monotonic() >= next_hb:  # a ground station's 1 Hz heartbeat: the first may precede the sim's start
                    next_hb = time.monotonic() + 1.0
                    for port in sim.ports:
                        sock.sendto(enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), ("127.0.0.1", port))
                try:
                    data, _ = sock.recvfrom(65535)
                except TimeoutError:
                    continue
                for m in parser.feed(data):
                    src = m.get_srcSystem()
                    if m.get_type() == "HEARTBEAT":
                        hb[src] = (m.system_status, m.custom_mode)
                    elif m.get_type() == "VFR_HUD" and src in hb and sim.core.fleet.t > 5.0:
                        seen[src] = (*hb[src], m.groundspeed)
        assert sorted(seen) == [1, 2, 3, 4]
        for status, mode, speed in seen.values():
            assert status == mav.MAV_STATE_ACTIVE and mode == PlaneMode.GUIDED and speed >= cfg.limits.v_min
        assert sim.collisions == []
    finally:
        sim.stop()
        th.join(timeout=10)
        sim.close()


def test_default_spacing_keeps_a_loiter_entered_from_the_circle_clear() -> None:
    f = Fleet(SimConfig(count=4, base_port=0))
    r, d = f.loiter_radius(0), f.config.d_coll
    spacing = default_spawn_spacing(r, d)
    np.testing.assert_allclose(np.diff(np.sort(np.unique(f.s.home[:, 0]))), spacing)
    # worst case: two neighbours each re-enter LOITER at the points of their circles nearest each other
    assert spacing - 2 * r - 2 * r >= 2 * d - 1e-12
    for i in range(4):  # everyone does, wherever it is on its circle: still no collision for 60 s
        f.step(0.05 * (1 + 3 * i))
        f.set_mode(i, int(PlaneMode.LOITER))
    for _ in range(1200):
        f.step(0.05)
    assert f.collisions == []


@pytest.mark.parametrize("profile", ["arduplane", "arduplane-sitl"])
def test_default_layout_is_safe_in_the_arduplane_profiles(profile: str) -> None:
    f = Fleet(SimConfig(count=360, base_port=0, profile=profile))
    for _ in range(1200):  # 60 s
        f.step(0.05)
    assert f.collisions == []
    r = f.loiter_radius(0)
    np.testing.assert_allclose(np.hypot(*(f.s.pos - f.s.home).T), r, atol=0.05 * r)
