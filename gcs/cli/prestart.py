"""Processes started before their command line is known: ``fwswarm run`` starts the vehicle simulator's and the
ground station's interpreters at once, and each imports its command's modules and loads its compiled kernels while
the others start; the command line follows on its stdin (the station's needs the simulator's ports).

``python -m gcs.cli.main --prestart COMMAND [MISSION]``: imports what ``fwswarm COMMAND`` needs (:data:`WARM`),
then reads one line from stdin, a JSON list of arguments (``["gcs", "MISSION", "--vehicles", ...]``), and runs
``fwswarm`` with them as if they had been its command line (stdin then reads ``/dev/null``). End of file instead
(the parent gave up: the simulator did not start, Ctrl-C) ends the process with status 0 and nothing done.

:func:`start` and :func:`hand_over` are the parent's side. Measured on this project's 2-core machine
(``benchmarks/RESULTS.md``, start-up): the station's imports and kernels (1.2 s of CPU) no longer wait for the
simulator's ports, nor the simulator's (0.8 s) for the parent's mission checks.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import IO, Any

__all__ = ["WARM", "start", "hand_over", "prestart_main"]


def _warm_vehicles() -> None:
    """The simulator's modules, and its fleet kernels loaded (or compiled) on a two-aircraft fleet."""
    import gcs.cli.vehicles  # noqa: F401  (the command's own module)
    import gcs.mission.load  # noqa: F401
    import gcs.mission.vehicles  # noqa: F401
    from vehicle_sim.cli import _warm_up
    from vehicle_sim.config import SimConfig
    from vehicle_sim.server import VehicleSim

    cfg = SimConfig(count=2)
    VehicleSim(cfg)  # its telemetry encoders' and the fleet's kernels (no socket opened)
    _warm_up(cfg)


def _warm_station() -> None:
    """The ground station's modules (the station, the mission loader, the dashboard, the outputs' writer) and the
    planner's kernels."""
    import gcs.dashboard.render  # noqa: F401
    import gcs.mission.load  # noqa: F401
    import gcs.report.outputs  # noqa: F401
    import gcs.station.host  # noqa: F401  (the command's own module)
    from gcs.station.core import warm_up

    warm_up()


WARM: dict[str, Callable[[], None]] = {"vehicles": _warm_vehicles, "gcs": _warm_station}
"""What a prestarted process of each command does before its command line comes."""


def start(command: str, mission: str, exe: Sequence[str], **popen: Any) -> subprocess.Popen[bytes]:
    """Start a ``fwswarm`` process for ``command`` (one of :data:`WARM`) before its arguments are known.

    Args:
        command: the subcommand.
        mission: the mission file (named on its command line only so that ``ps`` says what it is for).
        exe: how to start ``fwswarm`` (``[python, -m, gcs.cli.main, -v...]``).
        popen: :class:`subprocess.Popen` keyword arguments (``stdin`` is a pipe).
    """
    return subprocess.Popen([*exe, "--prestart", command, mission], stdin=subprocess.PIPE, **popen)


def hand_over(proc: subprocess.Popen[bytes], argv: Sequence[str]) -> bool:
    """Give a process from :func:`start` its command line (``argv``: the words after ``fwswarm``, options included);
    False when it is no longer there to take it (it failed while warming up: its log says why)."""
    assert proc.stdin is not None
    try:
        proc.stdin.write((json.dumps(list(argv)) + "\n").encode())
        proc.stdin.close()
    except (BrokenPipeError, OSError):
        return False
    return proc.poll() is None


def _read_command(stream: IO[str]) -> list[str] | None:
    line = stream.readline()
    if not line.strip():
        return None
    argv = json.loads(line)
    if not isinstance(argv, list) or not all(isinstance(w, str) for w in argv):
        raise ValueError("--prestart: the command line must be a JSON list of strings")
    return argv


def prestart_main(command: str, run: Callable[[list[str]], int]) -> int:
    """The prestarted process: warm up for ``command``, wait for the command line, run it with ``run(argv)``.

    Returns:
        ``run``'s exit status; 0 without a command line (end of file on stdin); 2 for an unknown command.
    """
    warm = WARM.get(command)
    if warm is None:
        sys.stderr.write(f"fwswarm --prestart: no prestart for {command!r} (known: {', '.join(WARM)})\n")
        return 2
    importlib.import_module("gcs.cli.main")
    warm()
    argv = _read_command(sys.stdin)
    if argv is None:
        return 0
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    return run(argv)
