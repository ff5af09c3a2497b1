"""``fwswarm`` command line.

Subcommands register themselves through ``add_parser(subparsers)`` / ``run(args) -> int``
functions in their own modules, imported lazily so that ``fwswarm --help`` stays fast.
Exit status: 0 success, 1 run failure, 2 invalid input (mission, arguments, ports), 130 Ctrl-C
(one line, no traceback).
"""

from __future__ import annotations

# first the Ctrl-C handling (installed by main() before anything else is imported); argparse, importlib and logging
# where they are used: a Ctrl-C during `import logging` here gave the interpreter's traceback
from gcs.cli.interrupt import SafeInterrupt  # isort: skip

import signal
import sys
import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

__all__ = ["main", "build_parser"]

_SUBCOMMANDS = {
    "sim": "gcs.cli.sim",
    "compare": "gcs.cli.compare",
    "sweep": "gcs.cli.sweep",
    "vehicles": "gcs.cli.vehicles",
    "run": "gcs.cli.run",
    "gcs": "gcs.station.host",
    "controller": "gcs.controller.host",
    "diff": "gcs.report.diff",
    "sitl-lines": "gcs.cli.sitl",
    "schema": "gcs.cli.schema",
}


_KERNEL_COMMANDS = frozenset({"sim", "compare", "sweep", "vehicles", "gcs", "controller"})
"""The commands whose process runs compiled kernels (the others, ``fwswarm run``'s parent among them, never load
numba)."""


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Build the top-level parser with every registered subcommand, or only with ``command``'s when it is one
    (a process started for one command -- the simulator, the station, each controller host -- then imports
    only what that command needs: importing every command's module cost each process seconds at start-up)."""
    import argparse
    import importlib

    parser = argparse.ArgumentParser(prog="fwswarm", description="Large fixed-wing UAV swarm SITL (MAVLink 2)")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    modules = [_SUBCOMMANDS[command]] if command in _SUBCOMMANDS else list(_SUBCOMMANDS.values())
    for module in modules:
        importlib.import_module(module).add_parser(sub)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named on a command line: its first word that is not an option (None: none)."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fwswarm`` console script; returns the exit status.

    ``argv`` None means the process's own command line: once the command has returned, SIGINTs are
    ignored while the process exits (no traceback or signal death from interpreter shutdown), and the processes
    of a MAVLink run end at once (:data:`_FAST_EXIT_COMMANDS`)."""
    words = list(sys.argv[1:] if argv is None else argv)
    command: str | None = None
    # as a program: a Ctrl-C is raised only where it can be caught, from the first import of the command on (a
    # command with its own signal handlers installs them meanwhile); gcs.cli.interrupt
    interrupts = SafeInterrupt().install() if argv is None else None
    try:
        if words[:1] == ["--prestart"] and len(words) >= 2:  # started before its command line: gcs.cli.prestart
            command = words[1]
            try:
                status = _prestart(command)
            except KeyboardInterrupt:
                status = 130
        else:
            command = _command_of(words)
            status = _main(words)
    finally:
        if interrupts is not None:
            interrupts.restore()
    if argv is None:
        _quiet_exit()
        if command in _FAST_EXIT_COMMANDS:
            _exit_now(status)
    return status


def _prestart(command: str) -> int:
    from gcs.cli.prestart import prestart_main
    from gcs.engine.jitcache import configure_jit_cache, preload_blas_probe

    configure_jit_cache()
    preload_blas_probe()
    return prestart_main(command, _main)


def _main(words: Sequence[str]) -> int:
    command = "fwswarm"
    try:
        from gcs.engine.jitcache import configure_jit_cache, preload_blas_probe

        configure_jit_cache()
        words = list(words)
        if _command_of(words) in _KERNEL_COMMANDS:
            preload_blas_probe()  # numba's BLAS check without all of scipy.linalg: 0.1-0.25 s of CPU per process
        parser = build_parser(_command_of(words))
        args = parser.parse_args(words)
        command = f"fwswarm {args.command}"
        import logging

        level = logging.WARNING - 10 * min(args.verbose, 2)
        logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
        return int(args.func(args))
    except KeyboardInterrupt:
        sys.stderr.write(f"{command}: interrupted\n")
        return 130


_FAST_EXIT_COMMANDS = frozenset({"run", "vehicles", "gcs", "controller", "sim"})
"""The processes of a MAVLink run and ``fwswarm sim`` (no worker pools), which end without the interpreter's
clean-up once their command has returned (:func:`_exit_now`): every file they write is closed by then (the trajectory
writer's thread joined), and tearing down numpy, numba and LLVM took each of them about 0.35 s of CPU, one after the
other at the end of every run."""


def _exit_now(status: int) -> None:
    """Flush the logs and the standard streams and end the process with ``status`` at once (:func:`os._exit`)."""
    import logging
    import os

    try:
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(status)


def _quiet_exit() -> None:
    """Ignore Ctrl-C while the process exits."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
