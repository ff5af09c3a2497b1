"""``fwswarm vehicles``: the simulated autopilots (:mod:`vehicle_sim.cli`), with ``--mission`` read here.

The simulator knows nothing of missions; this command turns a mission into its configuration
(:func:`gcs.mission.vehicles.sim_config_from_mission`) and hands it over.
"""

from __future__ import annotations

import argparse
from typing import Any

from vehicle_sim import cli as vcli
from vehicle_sim.config import SimConfig

__all__ = ["add_parser", "run", "config_from_args"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``fwswarm vehicles`` (the options of :func:`vehicle_sim.cli.add_parser`)."""
    p = vcli.add_parser(subparsers)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the simulator (:func:`vehicle_sim.cli.run`) with :func:`config_from_args`."""
    return vcli.run(args, build_config=config_from_args)


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The :class:`SimConfig` of ``fwswarm vehicles``: the mission's aircraft with ``--mission``, else
    :func:`vehicle_sim.cli.config_from_args`.

    Raises:
        ValueError: for invalid values or an invalid mission (with the reason).
    """
    if args.mission is None:
        return vcli.config_from_args(args)
    # imported only when asked for, so that `fwswarm --help` stays fast
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError
    from gcs.mission.vehicles import sim_config_from_mission

    try:
        m = load_mission(args.mission)
    except MissionError as exc:
        raise ValueError(str(exc)) from exc
    if args.count is not None and args.count != m.n_uav:
        raise ValueError(f"--count {args.count} disagrees with the mission's {m.n_uav} aircraft")
    extra_obstacles = [vcli.parse_obstacle(item) for item in args.obstacle]
    overrides = dict(host=args.host, base_port=args.base_port, endpoints=args.endpoints, rate=args.rate,
                     clock=args.clock,
                     speedup=args.speedup, lockstep_timeout=args.lockstep_timeout,
                     wait_controllers=args.wait_controllers, adsb_include_own_network=args.adsb_own_network,
                     start_timeout=args.start_timeout, profile=args.profile or m.mavlink_profile, **vcli.serial_args(args))
    if args.signing_passphrase is not None:  # the CLI overrides the mission's signing setting
        overrides["signing_passphrase"] = args.signing_passphrase
    cfg: SimConfig = sim_config_from_mission(m, **overrides)
    if extra_obstacles or args.breakdown:
        raise ValueError("--obstacle and --breakdown come from the mission when --mission is given")
    return cfg
