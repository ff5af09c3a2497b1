"""A ground station that falls behind says so and does not declare everyone lost.

Real processes: ``fwswarm vehicles`` (SITL-like TCP serial ports, real time) and ``fwswarm gcs``; the station is
stopped (SIGSTOP) for 2 s in the middle of the formation flight while the vehicles and the controllers keep
sending. Sans-I/O: :class:`gcs.station.host.OverloadWatch`.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from run_helpers import free_base

from gcs.station.host import OverloadWatch

ROOT = Path(__file__).resolve().parents[2]
GROUND = ROOT / "tests" / "mavlink" / "sitl-ground.yaml"


def test_overload_watch_starts_once_and_ends_after_quiet() -> None:
    w = OverloadWatch(rate=10.0, clear_after=5.0)
    assert w.stall_s == 0.5
    detail = w.sign(10.0, "its loop stalled for 2.0 s")
    assert detail is not None and "its loop stalled for 2.0 s" in detail and "dashboard" in detail and w.active
    assert w.sign(11.0, "a backlog") is None  # one episode, one event
    assert w.over(15.5) is None and w.over(16.0) == pytest.approx(1.0) and not w.active
    assert w.sign(20.0, "again") is not None and w.count == 2


def _mission(tmp_path: Path) -> Path:
    """sitl-ground (2 groups of 9) started in the air, 24 s of formation flight, real time. (16 s was too short
    beside two busy loops: the stop comes at the first progress line past t = 4 s, up to 5 s of wall later, and no
    overload episode was recorded before the end.)"""
    data = yaml.safe_load(GROUND.read_text(encoding="utf-8"))
    data["name"] = "overload"
    data["mavlink"]["start"] = "air"
    data["scale"]["pinned"]["time"]["t_end"] = 24.0
    path = tmp_path / "overload.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _simulator_stalls(log: str) -> list[tuple[float, float]]:
    """``(t s, lag s)`` of every late-frame episode the vehicle simulator logged (``vehicle_sim.server``)."""
    return [(float(m.group(1)), float(m.group(2)))
            for m in re.finditer(r"frame \d+ \(t=([0-9.]+) s\) went out ([0-9.]+) s late", log)]


def test_a_station_stopped_for_2_s_says_so_and_loses_nobody(tmp_path: Path) -> None:
    import socket
    import stat

    mission = _mission(tmp_path)
    base = free_base(socket.SOCK_STREAM, (0, 2, 3), 18)
    sim = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--mission", str(mission), "--profile",
                            "arduplane-sitl", "--clock", "realtime", "--tcp-base", str(base), "--base-port", "0",
                            "--wait-controllers", "18", "--start-timeout", "300"],
                           # the aircraft wait at frame 0 for their controllers (started in the air, flying on
                           # uncontrolled while a loaded machine starts the ground side for 15 s, they collided); the
                           # held frame 0 is not silence to the station (arrival timing: their clocks stand still,
                           # tests/test_linkloss.py)
                           stdout=subprocess.DEVNULL, stderr=open(tmp_path / "vehicles.log", "wb"))
    out = tmp_path / "out"
    lines: list[str] = []
    gcs: subprocess.Popen[str] | None = None
    try:
        end = time.monotonic() + 180.0
        for i in range(18):  # until the simulator serves every port (a loaded machine: generous)
            while True:
                assert sim.poll() is None and time.monotonic() < end, "the vehicles did not come up"
                try:
                    socket.create_connection(("127.0.0.1", base + 10 * i), timeout=1.0).close()
                    break
                except OSError:
                    time.sleep(0.2)
        gcs = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "gcs", str(mission), "--no-dashboard",
                                "--no-figures", "--out", str(out), "--vehicles", f"tcp:127.0.0.1:{base}-{base + 170}/10"],
                               stdout=subprocess.PIPE, stderr=open(tmp_path / "gcs.log", "wb"), text=True)
        reader = threading.Thread(target=lambda: lines.extend(iter(gcs.stdout.readline, "")),  # type: ignore[union-attr]
                                  daemon=True)
        reader.start()

        def sim_time() -> float:
            ts = [float(m.group(1)) for ln in list(lines) if (m := re.search(r" t=([0-9.]+)/", ln))]
            return max(ts, default=-1.0)

        end = time.monotonic() + 300.0
        while sim_time() < 4.0:  # the formation flies (progress lines every 5 s of wall time)
            assert gcs.poll() is None, "".join(lines[-20:])
            assert time.monotonic() < end, "the formation flight did not start"
            time.sleep(0.2)
        os.kill(gcs.pid, signal.SIGSTOP)
        assert stat.S_ISDIR(os.stat(out).st_mode)
        time.sleep(2.0)  # the stop itself: the vehicles and controllers keep sending meanwhile
        os.kill(gcs.pid, signal.SIGCONT)
        code = gcs.wait(300)
        reader.join(10)
    finally:
        if gcs is not None and gcs.poll() is None:
            os.kill(gcs.pid, signal.SIGCONT)
            gcs.terminate()
            gcs.wait(10)
        sim.terminate()
        sim.wait(10)
    log = (tmp_path / "gcs.log").read_text()
    assert code == 0, log[-3000:]
    events: list[dict[str, Any]] = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    assert "controller_lost" not in kinds, events
    # no aircraft lost while the vehicles kept sending: a loss is allowed only where the simulator itself was
    # starved of CPU (it logs each frame it sent late, beside the other test workers) and the aircraft is back after
    stalls = _simulator_stalls((tmp_path / "vehicles.log").read_text())
    for e in events:
        if e["kind"] == "vehicle_lost":
            assert any(t - lag - 2.0 <= e["t"] <= t + 2.0 for t, lag in stalls if lag >= 0.5), (e, stalls)
            assert any(b["kind"] == "vehicle_back" and b["who"] == e["who"] and b["t"] > e["t"] for b in events), e
    # the stop was seen as the station's own stall (a loaded machine may show shorter ones besides)
    assert "overloaded" in kinds and "caught_up" in kinds, events
    assert any("OVERLOADED" in ln for ln in lines) or "overloaded swarm" in "".join(lines)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "end" and metrics["collisions"] == []
    assert metrics["overload"]["episodes"] >= 1 and 1.9 <= metrics["overload"]["longest_stall_s"] < 10.0
