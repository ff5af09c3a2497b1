"""``fwswarm vehicles`` as a process: the startup line, SIGINT/SIGTERM, --truth, bad arguments."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from vehicle_sim.config import Obstacle, SimConfig
from vehicle_sim.server import VehicleSim


def _start(*args: str) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--base-port", "0", *args],
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    return proc, proc.stderr.readline()


def _wait_sim_time(proc: subprocess.Popen[str], line: str, t_s: float, timeout: float = 120.0) -> None:
    """Wait (at most ``timeout`` wall s, generous for a loaded machine) until aircraft 0 of the simulator that
    printed the startup ``line`` reports a simulated time of at least ``t_s``, as a ground station sees it."""
    from vehicle_sim.testing import connect

    port = int(line.rsplit("udpout:127.0.0.1:", 1)[1].split()[0])
    deadline = time.monotonic() + timeout
    m = None
    try:
        while time.monotonic() < deadline:
            assert proc.poll() is None, "simulator exited early"
            if m is None:
                try:
                    m = connect(port)
                except TimeoutError:
                    continue
            msg = m.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"], blocking=True, timeout=0.5)
            if msg is not None and msg.time_boot_ms >= 1000 * t_s:
                return
        raise AssertionError(f"the simulator did not reach t = {t_s} s within {timeout} s of wall time")
    finally:
        if m is not None:
            m.close()


def _ended_stderr(proc: subprocess.Popen[str]) -> str:
    """Kill ``proc`` if it still runs; its standard error, which must hold no traceback."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    err = proc.stderr.read() if proc.stderr else ""
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 0), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_cleanly_and_writes_truth(tmp_path: Path, sig: signal.Signals, status: int) -> None:
    truth = tmp_path / "truth.json"
    proc, line = _start("--count", "3", "--clock", "realtime", "--speedup", "20", "--breakdown", "1:0.3",
                        "--truth", str(truth))
    try:
        assert line.startswith("fwswarm vehicles: 3 aircraft, UDP 127.0.0.1")
        assert "clock realtime x20" in line and "mavproxy.py --master=udpout:127.0.0.1:" in line
        _wait_sim_time(proc, line, 0.5)  # past the breakdown at 0.3 s
        proc.send_signal(sig)
        assert proc.wait(timeout=10) == status
    finally:
        err = _ended_stderr(proc)
    assert f"stopped by {sig.name}" in err
    doc = json.loads(truth.read_text())
    assert set(doc) == {"t_end", "collisions", "breakdowns", "min_separation", "min_obstacle_gap"}
    assert doc["t_end"] > 0.3
    assert doc["breakdowns"] == [{"i": 1, "t": pytest.approx(0.3, abs=1e-9)}]
    assert not [p for p in tmp_path.iterdir() if p.name != "truth.json"]  # no temporary file left


def test_a_sigterm_while_the_truth_is_written_does_not_lose_it(tmp_path: Path) -> None:
    """After a Ctrl-C, ``fwswarm run`` sends the simulator a SIGTERM as well; one that arrives while --truth is being
    written (here: sent by the process to itself at that moment, with a second Ctrl-C) is noted, not fatal. (The
    handlers were put back before the writing, so such a SIGTERM ended the process without its truth: 1 in 100
    Ctrl-C + SIGTERM pairs on an idle machine, and the missing sim_truth.json of a run interrupted under load.)"""
    truth = tmp_path / "truth.json"
    driver = ("import os, signal, sys\nimport vehicle_sim.cli as cli\n_real = cli.write_truth\n"
              "def write_truth(path, doc):\n"
              "    os.kill(os.getpid(), signal.SIGTERM)\n    os.kill(os.getpid(), signal.SIGINT)\n"
              "    _real(path, doc)\n"
              "cli.write_truth = write_truth\nfrom gcs.cli.main import main\nsys.exit(main())\n")
    proc = subprocess.Popen([sys.executable, "-c", driver, "vehicles", "--base-port", "0", "--count", "2",
                             "--speedup", "20", "--truth", str(truth)], stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        _wait_sim_time(proc, line, 0.5)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        err = _ended_stderr(proc)
    assert "stopped by SIGINT" in err
    assert json.loads(truth.read_text())["t_end"] > 0.4  # (flown to 0.5 s: a sum of steps, 0.49999...)
    assert not [p for p in tmp_path.iterdir() if p.name != "truth.json"]  # no temporary file left


def test_duration_end_writes_truth_and_lockstep_startup_line(tmp_path: Path) -> None:
    truth = tmp_path / "truth.json"
    proc, line = _start("--count", "2", "--speedup", "50", "--duration", "2", "--truth", str(truth))
    assert "clock lockstep (real time x50 while no controller holds it" in line
    assert proc.wait(timeout=30) == 0
    assert json.loads(truth.read_text())["t_end"] == pytest.approx(2.0)


@pytest.mark.parametrize("argv, needle", [
    (["--obstacle", "1,2"], "--obstacle '1,2': expected X,Y,R"),
    (["--obstacle", "a,b,c"], "--obstacle 'a,b,c': expected X,Y,R"),
    (["--obstacle", "0,0,-1"], "--obstacle '0,0,-1': expected X,Y,R"),
    (["--breakdown", "3"], "--breakdown '3': expected I:T"),
])
def test_bad_arguments_name_the_option_and_form(argv: list[str], needle: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicles", "--count", "4", "--base-port", "0", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_truth_in_a_missing_folder_is_refused_before_starting(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicles", "--count", "1", "--base-port", "0", "--truth", str(tmp_path / "no" / "t.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--truth" in err and "does not exist" in err and len(err.splitlines()) == 1


def test_ground_truth_lists_aircraft_and_obstacle_collisions_by_global_index() -> None:
    pos = np.array([[0.0, 0.0], [0.1, 0.0], [20.0, 0.0], [40.0, 0.0]])
    cfg = SimConfig(count=4, base_port=0, networks="2", clock="realtime", speedup=100.0, initial_pos=pos,
                    initial_phi=np.zeros(4), obstacles=(Obstacle(40.0, 0.0, 1.0),), breakdown=((2, 0.1),))
    sim = VehicleSim(cfg)
    with sim:
        sim.run_for(frames=3)
    doc = sim.ground_truth()
    json.dumps(doc, allow_nan=False)
    kinds = {(c["kind"], c["i"], c["j"], c["obstacle"]) for c in doc["collisions"]}
    assert ("aircraft", 0, 1, None) in kinds and ("obstacle", 3, None, 0) in kinds
    assert doc["breakdowns"] == [{"i": 2, "t": pytest.approx(0.1, abs=1e-9)}]
    assert doc["t_end"] == pytest.approx(0.3)
    # the physics' closest approach: the collided pair's 0.1 m at the first substep; the obstacle gap below zero
    assert doc["min_separation"] == pytest.approx(0.1, abs=1e-9)
    assert doc["min_obstacle_gap"] is not None and doc["min_obstacle_gap"] < 0.0


def test_ground_truth_closest_approach_is_the_physics_minimum_or_none() -> None:
    """Two aircraft 30 m apart on parallel straight courses (both east) at d_coll 0.4 m: the tracking range is 2 m,
    so no closest approach is recorded (None, not inf: JSON). 1.5 m apart: it is 1.5 m (they fly parallel)."""
    for gap, want in ((30.0, None), (1.5, 1.5)):
        pos = np.array([[0.0, 0.0], [0.0, gap]])
        cfg = SimConfig(count=2, base_port=0, networks="1", clock="realtime", speedup=100.0, initial_pos=pos,
                        initial_phi=np.zeros(2))
        sim = VehicleSim(cfg)
        with sim:
            sim.run_for(frames=5)
        doc = sim.ground_truth()
        json.dumps(doc, allow_nan=False)
        assert doc["collisions"] == [] and doc["min_obstacle_gap"] is None
        if want is None:
            assert doc["min_separation"] is None
        else:
            assert doc["min_separation"] == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_truth_file_has_the_mode_of_every_other_output(tmp_path: Path, umask: int) -> None:
    """--truth (sim_truth.json of a run) is created like any other file: 0666 less the umask (0644 under 022),
    not the 0600 of the temporary file it is renamed from."""
    from vehicle_sim.cli import current_umask, write_truth

    old = os.umask(umask)
    try:
        assert current_umask() == umask
        write_truth(tmp_path / "sim_truth.json", {"t_end": 1.0, "collisions": [], "breakdowns": []})
        (tmp_path / "metrics.json").write_text("{}")  # how the other outputs are written
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "sim_truth.json").stat().st_mode)
    assert mode == 0o666 & ~umask
    assert mode == stat.S_IMODE((tmp_path / "metrics.json").stat().st_mode)
    assert json.loads((tmp_path / "sim_truth.json").read_text())["t_end"] == 1.0
