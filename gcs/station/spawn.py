"""Controller processes forked from the ground station: real processes that skip the interpreter's start.

A controller process started with ``python -m gcs.cli.main controller ...`` spends about a second of CPU importing
numpy, numba, pymavlink and the project, and loading compiled kernels, before it hosts a group (paper b's two took
3.7 s of wall time to be ready, beside the station and the simulator starting on the same two cores). The station
has imported nearly all of that already (its own core imports the group controller), so it forks: the child is a
separate process with its own memory, sockets and log, talking to the station and its members over UDP exactly as an
exec'd one; only its start is cheaper.

The child, before it runs ``fwswarm controller``'s code (:func:`gcs.controller.host.run`):

* stdin and stdout on ``/dev/null``, stderr on its own log file (created, or truncated);
* every other file descriptor the station had open closed (its sockets, its log files, its pidfds): the station's
  Python objects for them stay unused in the child and are never closed twice, since the child ends with
  :func:`os._exit` and runs none of the station's clean-up; ``sys.stdin``, ``sys.stdout`` and ``sys.stderr`` new
  objects on descriptors 0, 1 and 2;
* the signal dispositions of a fresh interpreter, a logging configuration of its own (the station's handlers
  dropped, not closed), and the command line of the exec'd form as its process title (``ps`` and tests find
  ``controller ... --groups 0,1`` as before: :mod:`setproctitle`);
* :func:`gc.freeze`: the station's objects are left out of the child's garbage collections, which would otherwise
  write to (and so copy) every inherited page.

:class:`ForkedProcess` is the station's handle: the part of :class:`subprocess.Popen` it uses (``pid``, ``poll``,
``wait``, ``terminate``, ``kill``, ``returncode``: a negative signal number for a signal death).
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["ForkedProcess", "fork_controller"]

log = logging.getLogger(__name__)

class ForkedProcess:
    """A child of this process made by :func:`fork_controller`: the :class:`subprocess.Popen` calls the station uses."""

    def __init__(self, pid: int, args: Sequence[str]) -> None:
        self.pid = pid
        self.args = list(args)
        self.returncode: int | None = None

    def _reap(self, flags: int) -> int | None:
        if self.returncode is not None:
            return self.returncode
        try:
            pid, status = os.waitpid(self.pid, flags)
        except ChildProcessError:  # reaped elsewhere: its status is lost
            self.returncode = 255
            return self.returncode
        if pid == 0:
            return None
        self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def poll(self) -> int | None:
        """The exit status once the process has ended (negative: the signal that ended it), else None."""
        return self._reap(os.WNOHANG)

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the end (at most ``timeout`` s: then :class:`subprocess.TimeoutExpired`)."""
        import subprocess

        if timeout is None:
            code = self._reap(0)
            assert code is not None
            return code
        deadline = time.monotonic() + timeout
        delay = 0.0005
        while True:
            code = self.poll()
            if code is not None:
                return code
            left = deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            delay = min(delay * 2, left, 0.05)
            time.sleep(delay)

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` (nothing once the process has been reaped)."""
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        """SIGTERM."""
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL."""
        self.send_signal(signal.SIGKILL)


def fork_controller(words: Sequence[str], log_path: Path, title: Sequence[str]) -> ForkedProcess:
    """Fork a process that runs ``fwswarm controller`` with ``words`` (what follows ``fwswarm``: ``[-v,]
    controller MISSION --assign ...``), its stderr (its log) on ``log_path``; ``title``: the command line ``ps``
    shows for it (the exec'd form's).

    Call it only from the station's main thread, with no other thread running (a fork keeps one thread)."""
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 1
        try:
            _become_controller(fd, title)
            code = _run_controller(words)
        except SystemExit as exc:  # argparse's refusal: its message is on stderr
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException:  # noqa: BLE001  (the child's last word, in its own log)
            import traceback

            traceback.print_exc()
        finally:
            try:
                logging.shutdown()
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code)
    os.close(fd)
    return ForkedProcess(pid, title)


def _become_controller(log_fd: int, title: Sequence[str]) -> None:
    gc.freeze()
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    os.dup2(log_fd, 2)
    os.closerange(3, _max_fd())
    # Python's streams on the new 0, 1, 2 (the inherited objects may write to a descriptor of the station's, as a
    # test runner's capture does); the old ones stay referenced (sys.__stderr__ ...) and are never closed here
    sys.stdin = open(0, closefd=False)  # noqa: SIM115
    sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD, signal.SIGUSR1, signal.SIGUSR2, signal.SIGALRM):
        signal.signal(sig, signal.SIG_DFL)
    root = logging.getLogger()
    level = root.getEffectiveLevel()
    root.handlers = []  # the station's: dropped, not closed (their files are the station's)
    root.filters = []
    root.setLevel(logging.NOTSET)
    from gcs.controller.host import LOG_FORMAT

    logging.basicConfig(level=level, format=LOG_FORMAT, stream=sys.stderr)
    from setproctitle import setproctitle

    setproctitle(" ".join(title))


def _max_fd() -> int:
    try:
        return min(int(os.sysconf("SC_OPEN_MAX")), 1 << 20)
    except (ValueError, OSError):
        return 1 << 16


def _run_controller(words: Sequence[str]) -> int:
    from gcs.controller import host

    parser = argparse.ArgumentParser(prog="fwswarm")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    sub = parser.add_subparsers(dest="command", required=True)
    host.add_parser(sub)
    args = parser.parse_args(list(words))
    return int(args.func(args))
