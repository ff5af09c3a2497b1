"""What the tests of real ``fwswarm`` processes share: free port ranges, stopping a process group, checking
that nothing of a run is left running, reading a run's events, and the priority of the runs that only need CPU.

*Priority.* A lockstep run (and an in-process ``fwswarm sim``) waits for nothing but the CPU, so the suite starts
it at nice :data:`BACKGROUND_NICE`; a real-time run (simulated autopilots on the wall clock) keeps the normal
priority. Beside two busy loops and the other pytest workers on 2 cores, the real-time simulator of the field
mission got so little CPU that it fell 14 s behind the wall clock (every aircraft lost for silence, the formation
262 m off its slots); lockstep runs are only slower for it, never wrong."""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

BACKGROUND_NICE = 10
"""Niceness of the runs that only need CPU (lockstep, in-process), below the real-time ones."""


def background_priority() -> None:
    """``preexec_fn`` of a process that only needs CPU: lower its priority (:data:`BACKGROUND_NICE`)."""
    os.nice(BACKGROUND_NICE)


def _lockstep(mission: Path, extra: tuple[str, ...]) -> bool:
    """Whether ``fwswarm run MISSION *extra`` flies in lockstep (``--clock``, else the mission's ``mavlink.clock``)."""
    if "--clock" in extra:
        return extra[extra.index("--clock") + 1] == "lockstep"
    doc = yaml.safe_load(Path(mission).read_text(encoding="utf-8")) or {}
    return ((doc.get("mavlink") or {}).get("clock") or "lockstep") == "lockstep"


def free_base(kind: int, offsets: tuple[int, ...], count: int) -> int:
    """A base port B such that every B + 10 i + offset (i < count) can be bound now (``kind``: SOCK_STREAM or
    SOCK_DGRAM), below the system's ephemeral range (where the OS-assigned ports of other runs on the
    machine come and go)."""
    try:
        low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        base = rng.randrange(10000, max(10010, low - 10 * count - 10), 10)
        socks = []
        try:
            for i in range(count):
                for off in offsets:
                    s = socket.socket(socket.AF_INET, kind)
                    socks.append(s)
                    s.bind(("127.0.0.1", base + 10 * i + off))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise AssertionError("no free port range")


def stop(proc: subprocess.Popen[Any]) -> None:
    """SIGTERM the process group of ``proc`` (started with ``start_new_session``), SIGKILL after 5 s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(5)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(5)


def children_of(out: Path) -> list[str]:
    """Command lines of ``fwswarm`` processes still running whose arguments name ``out``."""
    res = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True)
    return [ln for ln in res.stdout.splitlines() if str(out) in ln and "gcs.cli.main" in ln]


def assert_nothing_left(out: Path, wait: float = 3.0) -> None:
    """Fail if a process of the run in ``out`` is still running after ``wait`` seconds."""
    deadline = time.monotonic() + wait
    while children_of(out) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = children_of(out)
    assert not left, f"processes left running: {left}"


def fwswarm_run(mission: Path, out: Path, *extra: str, timeout: float) -> subprocess.CompletedProcess[str]:
    """``fwswarm run MISSION --no-dashboard --no-figures --out OUT *extra`` as a real process (its own session,
    bounded by ``timeout`` wall seconds; a lockstep run at :data:`BACKGROUND_NICE`); fails if a process of the run
    is still running afterwards."""
    cmd = [sys.executable, "-m", "gcs.cli.main", "run", str(mission), "--no-dashboard", "--no-figures", "--out", str(out),
           *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, start_new_session=True,
                          preexec_fn=background_priority if _lockstep(mission, extra) else None)
    assert_nothing_left(out)
    return proc


def events(run: Path) -> list[dict[str, Any]]:
    """The objects of ``run/events.jsonl``."""
    return [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines() if line.strip()]


def flight_events(run: Path) -> list[dict[str, Any]]:
    """:func:`events` without the station's host-load ones (``overloaded``, ``caught_up``: they depend on the
    machine, not the flight), for comparing two runs of one flight."""
    from gcs.report.diff import HOST_EVENT_KINDS

    return [e for e in events(run) if e["kind"] not in HOST_EVENT_KINDS]
