"""The simulator's log: bring-up steps and events at INFO, one line each, per-aircraft repeats folded (issue 17, 7)."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vehicle_sim.autopilot import Fleet
from vehicle_sim.clock import LockstepClock
from vehicle_sim.config import SimConfig
from vehicle_sim.logfold import FoldedLog, index_ranges
from vehicle_sim.testing import EchoController, body_rate_setpoint, connect


def test_index_ranges() -> None:
    assert index_ranges([5, 0, 1, 2, 8, 7, 7]) == "0-2,5,7-8"
    assert index_ranges([3]) == "3"
    assert index_ranges([]) == ""


def test_folded_log_one_line_per_text(caplog: pytest.LogCaptureFixture) -> None:
    fold = FoldedLog(logging.getLogger("vehicle_sim.test"))
    with caplog.at_level(logging.INFO, logger="vehicle_sim.test"):
        for i in range(360):
            fold.add(logging.WARNING, i, "controller silent for 5.00 s at frame 7501", f"127.0.0.1:{5000 + i // 9}")
        fold.add(logging.INFO, 3, "Launched")
        assert caplog.records == []  # nothing before the flush
        fold.flush()
        fold.flush()  # nothing twice
    lines = [r.getMessage() for r in caplog.records]
    assert lines == ["360 aircraft (0-359): controller silent for 5.00 s at frame 7501 "
                     "[40 peers: 127.0.0.1:5000, 127.0.0.1:5001, 127.0.0.1:5002, ...]",
                     "aircraft 3: Launched"]
    assert [r.levelno for r in caplog.records] == [logging.WARNING, logging.INFO]


def test_silent_controllers_are_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    clock = LockstepClock(timeout=5.0)
    clock.begin_frame(7501, 750100, now=0.0)
    with caplog.at_level(logging.INFO, logger="vehicle_sim.clock"):
        for i in range(360):
            clock.note(i, ("127.0.0.1", 6000 + i // 9), body_rate_setpoint(750100, 0.6, 0.0))
        clock.begin_frame(7502, 750200, now=0.1)
        assert clock.expire(now=5.2) == 360
        clock.flush_log()
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [
        "360 aircraft (0-359): a controlling peer holds the clock from frame 7501 "
        "[40 peers: 127.0.0.1:6000, 127.0.0.1:6001, 127.0.0.1:6002, ...]",
        "360 aircraft (0-359): controller silent for 5.00 s at frame 7502; not holding the clock "
        "[40 peers: 127.0.0.1:6000, 127.0.0.1:6001, 127.0.0.1:6002, ...]"]


def test_fleet_failsafe_of_360_aircraft_is_one_line(caplog: pytest.LogCaptureFixture) -> None:
    n = 360
    f = Fleet(SimConfig(count=n, base_port=0, sp_timeout=1.0))
    f.s.last_sp_t[:] = 0.0  # every aircraft had a setpoint at t = 0 and none since
    with caplog.at_level(logging.INFO, logger="vehicle_sim.autopilot"):
        for _ in range(30):
            f.step(0.05)
        f.flush_log()
    texts = [r.getMessage() for r in caplog.records]
    assert texts == [f"{n} aircraft (0-{n - 1}): Failsafe: no setpoint 1s, holding course and speed"]
    assert len(f.drain_announcements()) == n  # every aircraft still says it to its own peers


def test_vehicles_log_has_bring_up_at_info_and_ends_without_repeats(tmp_path: Path) -> None:
    """``fwswarm vehicles`` (no -v) with 9 aircraft whose controller answers 1 s of simulated time, then falls
    silent: its stderr has the bring-up steps at INFO and one line for the 9 silent controllers. (The controller
    stops answering at 1 s itself: a test thread that closed it on seeing 1 s was too late on a loaded machine,
    where the free-running clock flew all 3 s first.)"""
    ports_file = tmp_path / "ports.json"
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--count", "9", "--base-port", "0",
                             "--wait-controllers", "9", "--lockstep-timeout", "0.5", "--speedup", "4",
                             "--ports-file", str(ports_file), "--duration", "3"], stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 120
        while not ports_file.exists():
            assert proc.poll() is None and time.monotonic() < end, "the simulator did not bind its ports"
            time.sleep(0.05)
        with EchoController(json.loads(ports_file.read_text())["ports"], until_ms=1000) as ctl:
            end = time.monotonic() + 120
            while min(ctl.last_ms) < 1000 and time.monotonic() < end:
                time.sleep(0.05)
            assert min(ctl.last_ms) >= 1000, "the controller did not fly 1 s"
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    lines = err.splitlines()
    assert lines[0].startswith("fwswarm vehicles: 9 aircraft, UDP 127.0.0.1"), err  # the startup line comes first
    info = [ln for ln in lines if ln.startswith("INFO vehicle_sim")]
    for words in ("fleet step compiled", "frame 0 held until 9 aircraft have a controller",
                  "frame 0: 9 aircraft have a controller", "9 aircraft (0-8): a controlling peer holds the clock "
                  "from frame 0 [127.0.0.1:", "run ended at t=3.00 s", "counters at t=3.00 s",
                  "default layout: 9 aircraft in GUIDED until commanded, each loitering on its own 10.5 m cell"):
        assert sum(words in ln for ln in info) == 1, (words, err)
    silent = [ln for ln in lines if "silent for" in ln]
    assert len(silent) == 1 and silent[0].startswith("WARNING vehicle_sim.clock: 9 aircraft (0-8): controller silent "
                                                     "for 0.50 s at frame"), err
    assert len(lines) < 20, err  # no per-aircraft repeats


def test_a_starved_real_time_simulator_says_how_late_its_frames_went_out(tmp_path: Path) -> None:
    """Stopped for 1 s (SIGSTOP, as a process that gets no CPU), the real-time simulator logs one warning for the
    episode, naming the first late frame and its lag, and counts the late frames: what a peer saw as silence."""
    import os
    import re
    import signal

    ports_file = tmp_path / "ports.json"
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--count", "2", "--base-port", "0",
                             "--clock", "realtime", "--ports-file", str(ports_file), "--duration", "6"],
                            stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 120
        while not ports_file.exists():
            assert proc.poll() is None and time.monotonic() < end, "the simulator did not bind its ports"
            time.sleep(0.05)
        # until its real-time clock runs (it binds its ports before it loads its kernels: a fixed 1.5 s here was
        # still the loading on a loaded machine, and a stop then is no late frame)
        gcs = connect(json.loads(ports_file.read_text())["ports"][0], timeout=120)
        try:
            while True:
                assert proc.poll() is None and time.monotonic() < end, "the simulator's clock did not run"
                msg = gcs.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"], blocking=True, timeout=0.5)
                if msg is not None and msg.time_boot_ms >= 1000:
                    break
        finally:
            gcs.close()
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    late = re.findall(r"WARNING vehicle_sim.server: real time: frame \d+ \(t=[0-9.]+ s\) went out ([0-9.]+) s late", err)
    assert late and 0.8 <= max(map(float, late)) < 5.0, err
    counters = re.search(r"'realtime_late_frames': (\d+), 'realtime_max_lag_ms': (\d+)", err)
    assert counters is not None, err
    assert int(counters.group(1)) >= 4 and int(counters.group(2)) >= 800, err  # the 1 s stop's frames, caught up
