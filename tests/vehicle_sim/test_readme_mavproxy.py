"""The README's example: ``fwswarm vehicles --count 4`` and a real MAVProxy on aircraft 0 (issue 17, items 1 and 2).

The simulator is the configuration the command builds (free ports instead of 14600, which may be taken on a
shared machine), run in a thread; MAVProxy is a real subprocess typing commands. With nobody else commanding
them the aircraft fly on: MAVProxy sees aircraft 0 armed in GUIDED, MAV_STATE_ACTIVE, at speed; a refused
``setspeed`` (in LOITER) prints the reason as ``AP: ...``; in GUIDED it is accepted; nobody collides.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from test_interop_mavproxy import MavProxy

from vehicle_sim import cli
from vehicle_sim.server import VehicleSim


def test_readme_example_flies_and_explains_refusals(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    cfg = cli.config_from_args(parser.parse_args(["vehicles", "--count", "4", "--base-port", "0"]))
    sim = VehicleSim(cfg)
    sim.open()
    th = sim.start_background()
    mp = MavProxy(sim.ports[0], tmp_path, interactive=True)
    try:
        mp.wait_for(r"Received (\d+) parameters", 60)
        mark = mp.mark()
        mp.send("status HEARTBEAT")
        hb = mp.wait_for(r"HEARTBEAT \{.*custom_mode : (\d+), system_status : (\d+)", 20, start=mark)
        assert (int(hb.group(1)), int(hb.group(2))) == (15, 4)  # GUIDED, MAV_STATE_ACTIVE
        mark = mp.mark()
        mp.send("status VFR_HUD")
        hud = mp.wait_for(r"VFR_HUD \{.*groundspeed : ([0-9.]+)", 20, start=mark)
        assert float(hud.group(1)) >= cfg.limits.v_min
        assert "ARMED" in mp.text()

        mark = mp.mark()
        mp.send("mode LOITER")
        mp.wait_for(r"DO_SET_MODE: ACCEPTED", 20, start=mark)
        mark = mp.mark()
        mp.send("setspeed 0.9")
        mp.wait_for(r"DO_CHANGE_SPEED: FAILED", 20, start=mark)
        mp.wait_for(re.escape("AP: Change speed refused in LOITER: GUIDED/AUTO only"), 20, start=mark)

        mark = mp.mark()
        mp.send("mode GUIDED")
        mp.wait_for(r"DO_SET_MODE: ACCEPTED", 20, start=mark)
        mark = mp.mark()
        mp.send("setspeed 0.9")
        mp.wait_for(r"DO_CHANGE_SPEED: ACCEPTED", 20, start=mark)
        mp.wait_for(re.escape("AP: Set airspeed 0.9 m/s"), 20, start=mark)
        assert sim.collisions == []
        assert bool(sim.core.fleet.s.alive.all())
    finally:
        mp.kill()
        sim.stop()
        th.join(timeout=10)
        sim.close()
