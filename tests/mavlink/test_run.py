"""End to end: ``fwswarm run`` with real processes (vehicle simulator, group controllers, ground station)
exchanging real MAVLink 2 over UDP on loopback.

Every run is bounded in wall time, and every test checks that no process of the run is left behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from run_helpers import assert_nothing_left, events, flight_events, fwswarm_run

from gcs.report.outputs import load_trajectory

HERE = Path(__file__).parent
MINI = HERE / "mini.yaml"
RUN_LIMIT = 600.0  # wall s for one run (generous: a loaded machine; pytest-timeout stops a hang at 900 s)
START_LIMIT = 300.0
"""Wall s for a run to fly its first simulated seconds (was 60 s: with the kernels to compile and beside a suite the
bring-up alone took 40 s; it is seconds with a warm cache on an idle machine)."""


def _run(tmp: Path, *extra: str, mission: Path = MINI, timeout: float = RUN_LIMIT) -> subprocess.CompletedProcess[str]:
    return fwswarm_run(mission, tmp, *extra, timeout=timeout)


def _read_tlog(path: Path) -> list[object]:
    """Every message of a tlog, with pymavlink's own reader (what mavlogdump.py uses)."""
    from pymavlink import mavutil

    os.environ.setdefault("MAVLINK20", "1")
    mlog = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        out.append(m)
    return out


@pytest.fixture(scope="module")
def mini_run(mini_lockstep_run: tuple[Path, subprocess.CompletedProcess[str]],
             ) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """The reduced mission flown once with the defaults (shared with test_equivalence: conftest.py)."""
    return mini_lockstep_run


def test_reduced_mission_reaches_b_in_formation(mini_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, proc = mini_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["transport"] == "mavlink"
    assert m["gamma"] == 1.0 and m["n_uav"] == 18
    assert m["reached_b"] == 1.0
    assert m["T_o"] is not None and m["T_o"] < 20.0, m["T_o"]
    assert m["e_pos_final_max"] < 0.1
    assert m["process"]["controllers"]["processes"] >= 1 and m["process"]["gcs"]["messages_in"] > 1000
    # TIMESYNC round trips to the vehicles and to each controller (wall ms on loopback)
    assert 0.0 < m["process"]["gcs"]["vehicle_latency_ms_median"] < 1000.0
    assert all(0.0 < g["latency_ms"] < 1000.0 for g in m["controllers"]["groups"].values())
    tr = load_trajectory(out / "trajectory.npz")
    assert tr.log.shape[1] == 18 and abs(float(tr.t[-1]) - 50.0) < 1e-6
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == [] and truth["breakdowns"] == []
    assert abs(truth["t_end"] - 50.0) < 0.5
    # --no-dashboard: progress lines on the terminal (stdout), not only in logs/gcs.log
    assert "mini (ltm, lockstep) finished at t=50.0/50.0 s" in proc.stdout, proc.stdout[-2000:]


def test_mavlink_run_follows_the_in_process_run(mini_run: tuple[Path, subprocess.CompletedProcess[str]],
                                                 tmp_path: Path) -> None:
    """The same controller kernel, observations through MAVLink's quantisation: the paths stay within
    a few centimetres of ``fwswarm sim`` with speed + turn-rate setpoints."""
    out, proc = mini_run
    assert proc.returncode == 0
    sim = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(MINI), "--no-figures", "--out",
                          str(tmp_path / "sim")], capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    a = load_trajectory(tmp_path / "sim" / "trajectory.npz")
    b = load_trajectory(out / "trajectory.npz")
    assert np.allclose(a.t, b.t)
    d = np.hypot(*(a.pos - b.pos).transpose(2, 0, 1))
    assert float(np.max(d)) < 0.25, float(np.max(d))
    assert float(np.max(d[-1])) < 0.05


def test_outputs_are_readable(mini_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, _ = mini_run
    tlogs = sorted((out / "tlog").glob("*.tlog"))
    assert [p.name for p in tlogs] == ["controllers.tlog", "net-00.tlog", "net-01.tlog"]
    msgs = _read_tlog(out / "tlog" / "net-01.tlog")
    names = {m.get_type() for m in msgs}
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_LONG", "COMMAND_ACK"} <= names
    srcs = {m.get_srcSystem() for m in msgs if m.get_type() == "LOCAL_POSITION_NED"}
    assert srcs == set(range(1, 10))
    for ev in events(out):
        assert set(ev) == {"t", "kind", "who", "detail"}


def test_lockstep_is_deterministic(mini_run: tuple[Path, subprocess.CompletedProcess[str]], tmp_path: Path) -> None:
    out, proc = mini_run
    assert proc.returncode == 0
    again = _run(tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    a = load_trajectory(out / "trajectory.npz")
    b = load_trajectory(tmp_path / "trajectory.npz")
    assert np.array_equal(a.log, b.log, equal_nan=True)
    assert flight_events(out) == flight_events(tmp_path)


def _mission_with(tmp: Path, extra: str, t_end: float | None = None) -> Path:
    text = MINI.read_text()
    if t_end is not None:
        text = text.replace("t_end: 50.0", f"t_end: {t_end}")
    path = tmp / "mission.yaml"
    path.write_text(text + extra)
    return path


def test_breakdown_is_detected_within_a_second(tmp_path: Path) -> None:
    mission = _mission_with(tmp_path, "breakdown: {t: 8.0, groups: [1]}\n", t_end=20.0)
    out = tmp_path / "out"
    proc = _run(out, mission=mission)
    assert proc.returncode == 0, proc.stderr[-2000:]
    truth = json.loads((out / "sim_truth.json").read_text())
    broken = {b["i"]: b["t"] for b in truth["breakdowns"]}
    assert sorted(broken) == list(range(9, 18))
    seen = {e["who"]: e["t"] for e in events(out) if e["kind"] == "breakdown"}
    assert sorted(seen) == sorted(broken)
    for i, t in seen.items():
        assert 0.0 <= t - broken[i] <= 1.0 + 1e-6, (i, t, broken[i])
    m = json.loads((out / "metrics.json").read_text())
    assert m["failed_groups"] == [1]


def test_killed_controller_is_detected_and_its_aircraft_fail_safe(tmp_path: Path) -> None:
    mission = _mission_with(tmp_path, "", t_end=20.0)
    out = tmp_path / "out"
    # real time at 2x: the flight lasts long enough (10 s of wall time) to kill a controller in it, and the other
    # controller may be descheduled for half a wall second (the suite beside it) before its aircraft's
    # GUID_SP_TIMEOUT of 1 s (simulated) fires: at 4x, a quarter of a second was enough, and group 0 failed safe
    cmd = [sys.executable, "-m", "gcs.cli.main", "run", str(mission), "--no-dashboard", "--no-figures", "--out", str(out),
           "--groups-per-process", "1", "--clock", "realtime", "--speedup", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        victim = _wait_flying_controller(out, group=1, timeout=START_LIMIT)
        killed_at = time.time()
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=RUN_LIMIT)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert_nothing_left(out)
    assert proc.returncode == 1, stderr[-2000:]
    assert "controller" in stderr and "SIGKILL" in stderr
    ev = events(out)
    lost = [e for e in ev if e["kind"] == "controller_lost"]
    assert [e["who"] for e in lost] == [1]
    failsafe = {e["who"]: e["t"] for e in ev if e["kind"] == "failsafe"}
    assert sorted(failsafe) == list(range(9, 18)), ev
    # the station saw the exit at once (the process's pidfd in its select loop), measured on the wall clock: in
    # simulated time the kill cannot be placed (a controller starved beside the suite stops sending before it is
    # killed, and its aircraft then fail safe GUID_SP_TIMEOUT after its last setpoint, before the kill)
    seen = _event_wall_time(out / "logs" / "gcs.log", "controller_lost group 1")
    assert 0.0 <= seen - killed_at <= 2.0, (seen - killed_at, lost[0])
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "end" and m["sim_time_s"] >= 19.9
    # the other group flew on under control
    assert not any(e["who"] < 9 for e in ev if e["kind"] in ("failsafe", "breakdown", "vehicle_lost"))


def _event_wall_time(log: Path, words: str) -> float:
    """Wall time (s since the epoch) of the ground station's log line of the event with ``words``."""
    import datetime

    for ln in log.read_text(encoding="utf-8", errors="replace").splitlines():
        if f" {words}" in ln and " event t=" in ln:
            return datetime.datetime.strptime(ln[:23], "%Y-%m-%d %H:%M:%S,%f").timestamp()
    raise AssertionError(f"no event {words!r} in {log}")


def _wait_flying_controller(out: Path, group: int, timeout: float) -> int:
    """PID of the controller process hosting ``group`` once the run has flown a few simulated seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _sim_time_seen(out) >= 5.0:
            res = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True)
            for ln in res.stdout.splitlines():
                hosted = re.search(r"--groups ([0-9,]+)", ln)  # (one process may host several groups)
                if str(out) in ln and " controller " in ln and hosted and str(group) in hosted[1].split(","):
                    return int(ln.split()[0])
        time.sleep(0.05)
    raise AssertionError(f"the run in {out} did not start flying within {timeout} s")


def _sim_time_seen(out: Path) -> float:
    """Latest frame (s) a controller reported to the ground station, from the controllers' tlog."""
    from protocol.codec import Parser
    from protocol.dialects import fwswarm as fwd
    from protocol.tlog import read_tlog

    path = out / "tlog" / "controllers.tlog"
    if not path.exists():
        return -1.0
    t = -1.0
    for _, msg in read_tlog(path, Parser(dialect=fwd)):
        if msg.get_type() == "FWSWARM_GROUP_STATUS":
            t = max(t, msg.time_boot_ms / 1000.0)
    return t


def test_ctrl_c_stops_everything_and_leaves_readable_logs(tmp_path: Path) -> None:
    mission = _mission_with(tmp_path, "", t_end=600.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "gcs.cli.main", "run", str(mission), "--no-dashboard", "--no-figures", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _wait_flying_controller(out, group=0, timeout=START_LIMIT)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
        _, stderr = proc.communicate(timeout=10.0)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr[-2000:]
    # fwswarm run gives its children 1.8 s after a Ctrl-C, then SIGKILLs the rest (5 s after any other end): the
    # bound is below 5 s, so a stop that waited as after a normal end fails, and above the 2.74 s a loaded machine
    # took (load average ~15 on 2 cores; the bound was 2.5 s)
    assert took < 4.5, took
    assert "Traceback" not in stderr
    assert_nothing_left(out)
    for tlog in (out / "tlog").glob("*.tlog"):
        msgs = _read_tlog(tlog)
        assert msgs, tlog
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["t_end"] > 4.0
    for line in (out / "events.jsonl").read_text().splitlines():
        json.loads(line)


@pytest.mark.parametrize("adapter", ["velocity"])
def test_other_adapters_fly(tmp_path: Path, adapter: str) -> None:
    mission = _mission_with(tmp_path, "", t_end=30.0)
    out = tmp_path / "out"
    proc = _run(out, "--adapter", adapter, mission=mission)
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["gamma"] == 1.0
    assert m["e_pos_final_max"] < 0.5, m["e_pos_final_max"]
    assert math.isfinite(m["P_u"])


def test_arduplane_adapter_flies_the_arduplane_profile(tmp_path: Path) -> None:
    """Against fwswarm's ``arduplane`` autopilot profile (only ArduPlane's GUIDED_CHANGE_HEADING / _SPEED, its
    measured heading and speed response) the controllers pick the ArduPlane adapter by themselves, every
    command is accepted, and the swarm flies along the route without a collision. (At the paper's scale
    ArduPlane's seconds-long roll-in and speed lags cannot hold a 1.5 m formation; that needs the real
    scale.)"""
    mission = _mission_with(tmp_path, "", t_end=30.0)
    out = tmp_path / "out"
    proc = _run(out, "--profile", "arduplane", mission=mission)
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["gamma"] == 1.0
    groups = m["controllers"]["groups"]
    assert [g["adapter"] for g in groups.values()] == [3, 3]  # FWSWARM_ADAPTER_ARDUPLANE
    assert all(g["rejected"] == 0 for g in groups.values())
    tr = load_trajectory(out / "trajectory.npz")
    c = np.nanmean(tr.pos, axis=1)
    route = tr.qr[-1] - tr.qr[0]
    assert float((c[-1] - c[0]) @ route / (route @ route)) > 0.4


def test_collided_aircraft_are_detected_as_lost_within_a_second(tmp_path: Path) -> None:
    """Aircraft that collide (a start with large jitter) are reported lost by the ground station from what
    they report, within 1 s of the simulator's own collision time, and no others."""
    text = MINI.read_text().replace("t_end: 50.0", "t_end: 10.0").replace("seed: 1", "seed: 3")
    mission = tmp_path / "mission.yaml"
    mission.write_text(text + "initial: {position_jitter: 0.7, heading_jitter_deg: 90.0}\n")
    out = tmp_path / "out"
    proc = _run(out, mission=mission)
    assert proc.returncode == 0, proc.stderr[-2000:]
    truth = json.loads((out / "sim_truth.json").read_text())
    hit: dict[int, float] = {}
    for c in truth["collisions"]:
        for k in (c["i"], c["j"]):
            if k is not None:
                hit.setdefault(int(k), float(c["t"]))
    assert hit, "the mission was meant to start with a collision"
    lost = {int(e["who"]): float(e["t"]) for e in events(out) if e["kind"] == "vehicle_lost"}
    assert sorted(lost) == sorted(hit)
    for i, t in lost.items():
        assert 0.0 <= t - hit[i] <= 1.0, (i, t, hit[i])
    m = json.loads((out / "metrics.json").read_text())
    assert m["gamma"] == (18 - len(hit)) / 18
