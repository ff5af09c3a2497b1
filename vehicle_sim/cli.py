"""``fwswarm vehicles``: run N simulated autopilots in one process.

Example: ``fwswarm vehicles --count 360 --networks 9 --base-port 14600 --clock lockstep``.
Exit status: 0 normal end, 2 invalid arguments or a UDP port in use (one line naming host:port).
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from protocol.errors import PortInUseError

from .config import Obstacle, SimConfig
from .server import VehicleSim

__all__ = ["add_parser", "run", "config_from_args"]

log = logging.getLogger(__name__)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``vehicles`` subcommand to ``subparsers`` (``func=run``)."""
    p = subparsers.add_parser("vehicles", help="run N simulated fixed-wing autopilots (MAVLink 2 over UDP)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=None, help="number of aircraft N (required without --mission)")
    p.add_argument("--mission", default=None,
                   help="take N, networks (one per group), dt, limits, seeded initial state, obstacles and "
                        "breakdown from this mission YAML")
    p.add_argument("--base-port", type=int, default=14600, help="aircraft i listens on base-port + i (0 = any)")
    p.add_argument("--networks", default=None,
                   help="MAVLink networks: K (groups of K consecutive aircraft) or ranges '0-8,9-17'")
    p.add_argument("--host", default="127.0.0.1", help="address to bind")
    p.add_argument("--dt", type=float, default=0.05, help="physics step (s)")
    p.add_argument("--rate", type=float, default=10.0, help="telemetry frame rate (Hz)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speedup", type=float, default=1.0, help="real-time factor (realtime clock)")
    p.add_argument("--duration", type=float, default=None, help="sim seconds to run (default: forever)")
    p.add_argument("--signing-passphrase", default=None, help="MAVLink 2 signing key = SHA-256(passphrase)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial conditions")
    p.add_argument("--lockstep-timeout", type=float, default=1.0,
                   help="wall seconds before a controller that did not answer a frame is marked silent")
    p.add_argument("--wait-controllers", type=int, default=0,
                   help="lockstep: hold frame 0 until this many aircraft have a controller")
    p.add_argument("--breakdown", action="append", default=[], metavar="I:T",
                   help="aircraft I breaks down at sim time T s (repeatable)")
    p.add_argument("--obstacle", action="append", default=[], metavar="X,Y,R",
                   help="circular obstacle, ENU centre and radius in m (repeatable)")
    p.add_argument("--profile", choices=("fwswarm", "arduplane"), default="fwswarm",
                   help="autopilot profile: fwswarm (setpoints + GUIDED_CHANGE_*) or arduplane (only what ArduPlane "
                        "accepts, with its measured guided response)")
    p.add_argument("--adsb-own-network", action="store_true",
                   help="also report aircraft of the receiver's own network as ADSB traffic")
    p.set_defaults(func=run)
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """Build the :class:`SimConfig` from parsed arguments.

    Raises:
        ValueError: for invalid values (with the reason).
    """
    if args.mission is not None:
        return _config_from_mission(args)
    if args.count is None:
        raise ValueError("--count is required without --mission")
    breakdown = []
    for item in args.breakdown:
        i, _, t = item.partition(":")
        breakdown.append((int(i), float(t)))
    obstacles = []
    for item in args.obstacle:
        x, y, r = (float(v) for v in item.split(","))
        obstacles.append(Obstacle(x, y, r))
    return SimConfig(count=args.count, host=args.host, base_port=args.base_port, networks=args.networks,
                     dt=args.dt, rate=args.rate, clock=args.clock, speedup=args.speedup, seed=args.seed,
                     signing_passphrase=args.signing_passphrase, lockstep_timeout=args.lockstep_timeout,
                     wait_controllers=args.wait_controllers, breakdown=tuple(breakdown),
                     obstacles=tuple(obstacles), adsb_include_own_network=args.adsb_own_network,
                     profile=args.profile)


def _config_from_mission(args: argparse.Namespace) -> SimConfig:
    # The mission layer lives in gcs/; imported here, at the CLI edge, only when asked for.
    from gcs.mission import MissionError, load_mission
    from gcs.vehicles_from_mission import sim_config_from_mission

    try:
        m = load_mission(args.mission)
    except MissionError as exc:
        raise ValueError(str(exc)) from exc
    if args.count is not None and args.count != m.n_uav:
        raise ValueError(f"--count {args.count} disagrees with the mission's {m.n_uav} aircraft")
    extra_obstacles = []
    for item in args.obstacle:
        x, y, r = (float(v) for v in item.split(","))
        extra_obstacles.append(Obstacle(x, y, r))
    overrides = dict(host=args.host, base_port=args.base_port, rate=args.rate, clock=args.clock,
                     speedup=args.speedup, lockstep_timeout=args.lockstep_timeout,
                     wait_controllers=args.wait_controllers, adsb_include_own_network=args.adsb_own_network,
                     profile=args.profile)
    if args.signing_passphrase is not None:  # the CLI overrides the mission's signing setting
        overrides["signing_passphrase"] = args.signing_passphrase
    cfg: SimConfig = sim_config_from_mission(m, **overrides)
    if extra_obstacles or args.breakdown:
        raise ValueError("--obstacle and --breakdown come from the mission when --mission is given")
    return cfg


def run(args: argparse.Namespace) -> int:
    """Run the simulator; returns the exit status."""
    try:
        config = config_from_args(args)
    except ValueError as exc:
        sys.stderr.write(f"fwswarm vehicles: invalid arguments: {exc}\n")
        return 2
    sim = VehicleSim(config)
    try:
        sim.open()
    except PortInUseError as exc:
        sys.stderr.write(f"fwswarm vehicles: UDP port {exc.host}:{exc.port} is already in use\n")
        return 2
    except OSError as exc:
        sys.stderr.write(f"fwswarm vehicles: cannot bind {config.host}: {exc}\n")
        return 2
    try:
        sim.run(duration=args.duration)
    except KeyboardInterrupt:
        log.info("interrupted")
    finally:
        sim.close()
        log.warning("vehicles: t=%.2f s, %d collisions, counters %s", sim.core.fleet.t, len(sim.collisions),
                    sim.stats())
    return 0
