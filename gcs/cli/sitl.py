"""``fwswarm sitl-lines MISSION``: the start lines of one ArduPlane SITL instance per aircraft of a mission, and the
parameter file they need.

Each aircraft ``i`` (mission order) gets an instance ``i`` whose home is the aircraft's place in the mission's
initial layout (``gcs.mission.vehicles``: the seeded start; with ``mavlink.start: ground`` facing the route's
direction) on the mission's geodetic origin at the origin's altitude (the ground), with compass heading
``90 - phi`` deg, and system id ``local + 1`` (its slot in its group: the groups are the networks). SITL instance
``i`` serves SERIAL0 on TCP ``5760 + 10 i`` (the ground station's link), SERIAL1 on ``+ 2`` (its group
controller's) and SERIAL2 on ``+ 3`` (free for MAVProxy), which is the layout ``fwswarm gcs --vehicles
tcp:HOST:P1-P2/10`` expects.

The system id is given with ``--sysid N`` (a command-line option of the SITL binary and of ``sim_vehicle.py``
in ArduPilot 4.6 and 4.7), never as a parameter: 4.7 renamed SYSID_THISMAV to MAV_SYSID and answers ``-P
SYSID_THISMAV=N`` with "Unknown parameter", 4.6 does not know MAV_SYSID. The parameter file
(:func:`sitl_params`, written to ``--param-file``) holds what the mission needs, under names both releases
share: the airspeed limits and cruise speed of the mission's airframe and route, ROLL_LIMIT_DEG, FS_GCS_ENABL
0 (a ground station that stops sending HEARTBEAT does not put the swarm into RTL), TKOFF_ALT (the altitude
the mission flies at), and for a ground start FLTMODE_CH 0 (no RC mode switch: SITL's RC inputs must not
change the mode the controllers set) and TKOFF_DIST 500 (the take-off climbs straight ahead, without the loiter it
starts at 200 m). Every start line names it after ArduPilot's own ``plane.parm``. The binary's
line gives ``--serial0 tcp:0``: SITL's default ``tcp:0:wait`` holds the instance's boot until a client connects.

Printed: comments, then both start lines (``sim_vehicle.py`` and the ``arduplane`` binary) per aircraft, then
the ``fwswarm gcs`` line. Exit status 0, or 2 for an invalid mission or a file that cannot be written (one
line).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission.vehicles import GROUND_TKOFF_DIST_M

__all__ = ["SitlInstance", "sitl_instances", "sitl_lines", "sitl_params", "write_param_file", "add_parser", "run"]

SITL_TCP_BASE = 5760
"""TCP port of instance 0's SERIAL0 (ArduPilot SITL's base port; instance i adds 10 i)."""
ROLL_LIMIT_DEG = 65.0
"""Bank limit (deg) of the parameter file: ArduPilot's SITL ``plane.parm`` value, far above the mission's turns
(``airframe.w_max`` at ``v_max`` needs atan(w v / g), 34 deg for the field mission)."""
TKOFF_DIST_M = GROUND_TKOFF_DIST_M
"""TKOFF_DIST (m) of a ground start (:data:`gcs.mission.vehicles.GROUND_TKOFF_DIST_M`)."""
MISSION_ALTITUDE_M = 100.0
"""Altitude above home (m) the missions fly at (the simulated vehicles' and the traffic relay's); TKOFF_ALT."""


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


def sitl_params(mission: Any) -> list[tuple[str, float, str]]:
    """The parameters ``mission`` needs on every SITL instance: ``(name, value, why)``, names that ArduPlane 4.6
    and 4.7 both know (module docstring)."""
    a = mission.airframe
    cruise = float(math.hypot(*mission.pr))
    out = [("AIRSPEED_MIN", float(a.v_min), "airframe.v_min (m/s)"),
           ("AIRSPEED_MAX", float(a.v_max), "airframe.v_max (m/s)"),
           ("AIRSPEED_CRUISE", round(cruise, 3), "|p^r|, the route's speed (m/s)"),
           ("ROLL_LIMIT_DEG", ROLL_LIMIT_DEG, "bank limit (deg), above the mission's turns"),
           ("FS_GCS_ENABL", 0.0, "no GCS failsafe: the controllers command GUIDED, the station only watches"),
           ("TKOFF_ALT", MISSION_ALTITUDE_M, "the altitude the mission flies at (m above home)")]
    if mission.mavlink_start == "ground":
        out.append(("FLTMODE_CH", 0.0, "no RC mode switch: the controllers set TAKEOFF, then GUIDED"))
        out.append(("TKOFF_DIST", TKOFF_DIST_M, "the take-off climbs straight ahead until GUIDED (it loiters "
                                                "once it has flown this far, m)"))
    return out


def write_param_file(mission: Any, path: str) -> None:
    """Write :func:`sitl_params` of ``mission`` as an ArduPilot parameter file (``NAME VALUE`` lines, ``#`` comments).

    Raises:
        OSError: the file cannot be written.
    """
    lines = [f"# fwswarm sitl-lines {mission.source}: the parameters mission {mission.name!r} needs "
             "(ArduPlane 4.6 and 4.7)"]
    for name, value, why in sitl_params(mission):
        lines.append(f"{name} {value:g}  # {why}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")


def sitl_lines(mission: Any, mission_path: str, host: str = "127.0.0.1", tcp_base: int = SITL_TCP_BASE,
               param_file: str = "fwswarm-sitl.parm") -> list[str]:
    """The lines ``fwswarm sitl-lines`` prints for ``mission`` (loaded from ``mission_path``), naming the parameter
    file ``param_file`` (written by :func:`write_param_file`) in every start line."""
    inst = sitl_instances(mission, tcp_base)
    start = "on the ground (mavlink.start: ground: the controllers take them off)" if mission.mavlink_start == "ground" \
        else "on the ground: take them off (TAKEOFF, arm) before fwswarm gcs, or fly a copy with mavlink.start: ground"
    lines = [f"# {mission.name}: {len(inst)} ArduPlane SITL instances, {start}",
             f"# parameters: {param_file} (" + ", ".join(f"{n} {v:g}" for n, v, _ in sitl_params(mission))
             + "); after ArduPilot's Tools/autotest/models/plane.parm",
             "# these lines start ArduPlane 4.7 and 4.6 alike (--sysid, not -P SYSID_THISMAV / MAV_SYSID); SITL "
             "listens on every interface: run it in a network namespace with only loopback up"]
    for x in inst:
        lines.append(f"# aircraft {x.i}: group {x.group}, sysid {x.sysid}; SERIAL0 tcp:{host}:{x.port} (ground "
                     f"station), SERIAL1 {x.port + 2} (controller), SERIAL2 {x.port + 3} (MAVProxy)")
        lines.append(f"sim_vehicle.py -v ArduPlane -I{x.i} --sysid {x.sysid} --no-mavproxy --custom-location={x.home} "
                     f"--add-param-file={param_file}")
        lines.append(f"arduplane --model plane --instance {x.i} --home {x.home} --defaults plane.parm,{param_file} "
                     f"--sysid {x.sysid} --serial0 tcp:0")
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
    p.add_argument("--param-file", default=None, metavar="PATH",
                   help="where to write the parameter file the start lines name (default: <mission name>-sitl.parm "
                        "in the current folder)")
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
    path = args.param_file or f"{m.name}-sitl.parm"
    try:
        write_param_file(m, path)
    except OSError as exc:
        sys.stderr.write(f"fwswarm sitl-lines: --param-file {path}: {exc.strerror or exc}\n")
        return 2
    sys.stdout.write("\n".join(sitl_lines(m, args.mission, args.host, args.tcp_base, path)) + "\n")
    return 0
