"""The command-line arguments ``fwswarm gcs`` and ``fwswarm run`` share. Nothing heavy is imported here: ``fwswarm
run`` builds its parser from this without loading the station (numpy, numba, the dialects)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["TLOG_CHOICES", "add_station_arguments", "default_out"]

TLOG_CHOICES = ("all", "station", "none")
"""``--tlog`` choices (:class:`gcs.station.host.StationHost`)."""


def add_station_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``fwswarm gcs`` and ``fwswarm run``."""
    p.add_argument("mission", help="mission YAML file")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default=None,
                   help="how the vehicles' clock runs (the ground station and controllers adapt; default: the "
                        "mission's mavlink.clock, else lockstep)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="real-time factor of the vehicles' realtime clock (the station's own frame clock with "
                        "mavlink.timing: arrival runs at it; SITL's --speedup)")
    p.add_argument("--rate", type=float, default=None,
                   help="telemetry and control rate in Hz (default: 1 / the mission's control_period)")
    p.add_argument("--groups-per-process", type=int, default=None,
                   help="group controllers per controller process (default: spread over as many processes as cores, "
                        "at least 4 groups in each)")
    p.add_argument("--adapter", default=None, choices=("auto", "speed_yawrate", "velocity", "arduplane"),
                   help="command adapter (default: the mission's mavlink.adapter, else auto)")
    p.add_argument("--no-dashboard", action="store_true", help="plain log lines and a progress line instead")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: a new folder for each run, "
                        "runs/<mission>-<method>-mavlink-seed<N>-<YYYYMMDD-HHMMSS>); refused if it already holds files, "
                        "unless --force")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it already holds files (a run's outputs are replaced)")
    p.add_argument("--tlog", choices=TLOG_CHOICES, default="station",
                   help="MAVLink telemetry logs in OUT/tlog: all (every datagram the station sent and received; "
                        "about 200 MB for paper b), station (default: the controller link and what the station sent "
                        "to the vehicles, not their telemetry), none. Figures, metrics and trajectory never need them")


def default_out(m: Any) -> Path:
    """``runs/<mission>-<method>-mavlink-seed<N>``: the stem of a run's default folder (a new folder per run is
    :func:`gcs.report.outputs.new_run_dir` of it)."""
    from gcs.report.outputs import run_stem

    return Path("runs") / run_stem(m, "mavlink")
