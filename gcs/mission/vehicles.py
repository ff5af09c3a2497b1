"""Build the simulated autopilots' configuration from a mission (``fwswarm vehicles --mission``).

The same seeded initial state, obstacles, breakdown and airframe limits as the in-process
runner, so a MAVLink run starts from exactly what ``fwswarm sim`` flies. One MAVLink network
per group (the group's aircraft get system ids 1..9 inside it).
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from gcs.mission.initial import initial_state, neighbour_reach
from gcs.mission.schema import Mission, generate_obstacles

__all__ = ["GROUND_TKOFF_DIST_M", "sim_config_from_mission", "ADSB_RADIUS_PAPER", "adsb_radius"]

GROUND_TKOFF_DIST_M = 500.0
"""TKOFF_DIST (m) of a ground start, the largest ArduPlane takes, on the simulated autopilots and in the parameter
file of ``fwswarm sitl-lines``: TAKEOFF mode loiters about the point this far ahead once it gets there, and at the
default 200 m an ArduPlane SITL got there at 65 m of its 100 m climb, so that the aircraft circled on overlapping
circles, each at its own phase, before the controllers took them to GUIDED (``docs/scale.md``); at 500 m they are
still climbing straight on their parallel runs at 90 % of TKOFF_ALT."""

ADSB_RADIUS_PAPER = 5.0
"""ADSB_LIST_RADIUS (m) at the paper's scale, where the controllers' reach is 4.2 m. A mission's vehicles get
max(5 m x scale.length, the engine's neighbour reach + 0.5 m x scale.length): a scaled mission's image of
the 5 m, or more when the mission widens the law's reach (a longer look-ahead, faster aircraft)."""


def adsb_radius(m: Mission) -> float:
    """ADSB_LIST_RADIUS (m) of mission ``m``'s vehicles (see :data:`ADSB_RADIUS_PAPER`); also the range of the
    ground station's traffic relay (``mavlink.traffic: relay``)."""
    return max(ADSB_RADIUS_PAPER * m.scale[0], neighbour_reach(m) + 0.5 * m.scale[0])


def sim_config_from_mission(m: Mission, **overrides: Any) -> Any:
    """A :class:`vehicle_sim.config.SimConfig` for mission ``m``.

    Args:
        m: the mission (its seed fixes initial state and obstacles).
        overrides: any SimConfig field (host, base_port, rate, clock, signing_passphrase, ...).

    Returns:
        The SimConfig: count = N, networks = consecutive groups, dt = mission dt, airframe
        limits, collision sizes, initial positions/headings/speeds, obstacles, breakdown, the late
        launches of the mission's ``join`` groups (launched where and how the mission says), the ground start
        of ``mavlink.start: ground`` (every aircraft at its place in the layout, facing the route's direction) and,
        when the mission names ``mavlink.signing_passphrase_env``, signing with that passphrase.

    Raises:
        ValueError: the mission asks for signing but the named environment variable is unset.
    """
    from vehicle_sim.config import Obstacle, SimConfig

    s = m.structure
    pos, phi, v = initial_state(m)
    if m.mavlink_start == "ground":  # lined up along the route to take off (the jittered headings of an air start
        phi = np.full_like(phi, math.atan2(m.pr[1], m.pr[0]))  # would cross the climb-outs of neighbours)
    sizes = np.bincount(s.group)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    networks = ",".join(f"{a}-{b - 1}" for a, b in zip(starts[:-1], starts[1:], strict=True))
    breakdown: tuple[tuple[int, float], ...] = ()
    if math.isfinite(m.breakdown.t):
        failed = np.flatnonzero(np.isin(s.group, m.failed_groups()))
        breakdown = tuple((int(i), float(m.breakdown.t)) for i in failed)
    obstacles = tuple(Obstacle(float(x), float(y), float(r)) for x, y, r in generate_obstacles(m))
    lt = m.launch_times()
    launch = tuple((int(i), float(lt[i])) for i in np.flatnonzero(np.isfinite(lt)))
    passphrase = None
    if m.signing_passphrase_env:
        passphrase = os.environ.get(m.signing_passphrase_env)
        if not passphrase:
            raise ValueError(f"{m.source}: mavlink.signing_passphrase_env: environment variable "
                             f"{m.signing_passphrase_env} is not set")
    base = SimConfig(count=s.n_uav, signing_passphrase=passphrase, networks=networks, dt=m.time.dt, seed=m.seed,
                     limits=m.airframe,
                     initial_pos=pos, initial_phi=phi, initial_v=v, d_coll=m.metrics.d_coll,
                     r_uav=m.metrics.r_uav, obstacles=obstacles, breakdown=breakdown, tau_v=m.time.tau_v,
                     launch=launch, ground_start=m.mavlink_start == "ground",
                     params=(("TKOFF_DIST", GROUND_TKOFF_DIST_M),) if m.mavlink_start == "ground" else (),
                     adsb_radius=adsb_radius(m))
    return dataclasses.replace(base, **overrides)
