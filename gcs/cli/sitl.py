"""``fwswarm sitl-lines MISSION``: the start lines of one ArduPlane SITL instance per aircraft of a mission.

Each aircraft ``i`` (mission order) gets an instance ``i`` whose home is the aircraft's place in the mission's
initial layout (``gcs.mission.vehicles``: the seeded start; with ``mavlink.start: ground`` facing the route's
direction) on the mission's geodetic origin at the origin's altitude (the ground), with compass heading
``90 - phi`` deg, and system id ``local + 1`` (its slot in its group: the groups are the networks). SITL instance
``i`` serves SERIAL0 on TCP ``5760 + 10 i`` (the ground station's link), SERIAL1 on ``+ 2`` (its group
controller's) and SERIAL2 on ``+ 3`` (free for MAVProxy), which is the layout ``fwswarm gcs --vehicles
tcp:HOST:P1-P2/10`` expects. Printed: a comment and both start lines (``sim_vehicle.py`` and the ``arduplane``
binary) per aircraft, then the ``fwswarm gcs`` line. Exit status 0, or 2 for an invalid mission (one line).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SitlInstance", "sitl_instances", "sitl_lines", "add_parser", "run"]

SITL_TCP_BASE = 5760
"""TCP port of instance 0's SERIAL0 (ArduPilot SITL's base port; instance i adds 10 i)."""


@dataclass(frozen=True)
class SitlInstance:
    """One SITL instance of a mission's aircraft.

    Attributes:
        i: aircraft (= SITL instance) index, mission order.
        group: its group; sysid: its system id (its slot in the group + 1).
        lat, lon: home (deg); alt: home altitude (m AMSL, the mission origin's); heading: compass deg (0 north,
            clockwise).
        port: TCP port of its SERIAL0 (the ground station's); SERIAL1 = port + 2, SERIAL2 = port + 3.
    """

    i: int
    group: int
    sysid: int
    lat: float
    lon: float
    alt: float
    heading: float
    port: int

    @property
    def home(self) -> str:
        """``LAT,LON,ALT,HDG`` as SITL's ``--home`` and sim_vehicle.py's ``--custom-location`` take it."""
        return f"{self.lat:.7f},{self.lon:.7f},{self.alt:.1f},{self.heading:.1f}"


def sitl_instances(mission: Any, tcp_base: int = SITL_TCP_BASE) -> list[SitlInstance]:
    """The SITL instances of ``mission`` (module docstring), aircraft by aircraft."""
    from gcs.mission.vehicles import sim_config_from_mission
    from gcs.station.core import StationConfig
    from protocol import frames

    cfg = sim_config_from_mission(mission)
    origin = StationConfig().origin  # the ground station's (and the simulated vehicles') geodetic origin
    pos = np.asarray(cfg.initial_pos, dtype=float).reshape(-1, 2)
    phi = np.asarray(cfg.initial_phi, dtype=float).reshape(-1)
    latlon = frames.enu_to_latlon(pos, origin)
    s = mission.structure
    out = []
    for i in range(pos.shape[0]):
        hdg = (90.0 - math.degrees(float(phi[i]))) % 360.0
        out.append(SitlInstance(i=i, group=int(s.group[i]), sysid=int(s.local[i]) + 1, lat=float(latlon[i, 0]),
                                lon=float(latlon[i, 1]), alt=float(origin.alt0), heading=hdg, port=tcp_base + 10 * i))
    return out


def sitl_lines(mission: Any, mission_path: str, host: str = "127.0.0.1", tcp_base: int = SITL_TCP_BASE) -> list[str]:
    """The lines ``fwswarm sitl-lines`` prints for ``mission`` (loaded from ``mission_path``)."""
    inst = sitl_instances(mission, tcp_base)
    start = "on the ground (mavlink.start: ground: the controllers take them off)" if mission.mavlink_start == "ground" \
        else "on the ground: take them off (TAKEOFF, arm) before fwswarm gcs, or fly a copy with mavlink.start: ground"
    lines = [f"# {mission.name}: {len(inst)} ArduPlane SITL instances, {start}",
             "# parameters that matter: AIRSPEED_MIN/MAX/CRUISE as the mission's airframe, FS_GCS_ENABL 0 "
             "(docs/scale.md \"Flying it against ArduPlane SITL\")"]
    for x in inst:
        lines.append(f"# aircraft {x.i}: group {x.group}, sysid {x.sysid}; SERIAL0 tcp:{host}:{x.port} (ground "
                     f"station), SERIAL1 {x.port + 2} (controller), SERIAL2 {x.port + 3} (MAVProxy)")
        lines.append(f"sim_vehicle.py -v ArduPlane -I{x.i} --sysid {x.sysid} --no-mavproxy --custom-location={x.home}")
        lines.append(f"arduplane --model plane --instance {x.i} --home {x.home} --defaults plane.parm "
                     f"-P SYSID_THISMAV={x.sysid}")
    last = inst[-1].port if inst else tcp_base
    lines.append(f"fwswarm gcs {mission_path} --vehicles tcp:{host}:{tcp_base}-{last}/10")
    return lines


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm sitl-lines``."""
    p = subparsers.add_parser("sitl-lines", help="print one ArduPlane SITL start line per aircraft of a mission",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML")
    p.add_argument("--host", default="127.0.0.1", help="host the SITL instances serve on (default 127.0.0.1)")
    p.add_argument("--tcp-base", type=int, default=SITL_TCP_BASE,
                   help=f"TCP port of instance 0's SERIAL0 (default {SITL_TCP_BASE}; instance i adds 10 i)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``fwswarm sitl-lines``: returns the exit status."""
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError

    if not 1 <= args.tcp_base <= 65535:
        sys.stderr.write(f"fwswarm sitl-lines: --tcp-base must be a TCP port, got {args.tcp_base}\n")
        return 2
    try:
        m = load_mission(args.mission)
    except MissionError as exc:
        sys.stderr.write(f"fwswarm sitl-lines: {exc}\n")
        return 2
    if args.tcp_base + 10 * (m.n_uav - 1) + 3 > 65535:
        sys.stderr.write(f"fwswarm sitl-lines: --tcp-base {args.tcp_base}: {m.n_uav} instances need ports up to "
                         f"{args.tcp_base + 10 * (m.n_uav - 1) + 3}\n")
        return 2
    sys.stdout.write("\n".join(sitl_lines(m, args.mission, args.host, args.tcp_base)) + "\n")
    return 0
