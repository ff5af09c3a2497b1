"""Equivalence: ``fwswarm sim`` with ``observation: mavlink`` (the autopilots, ground station and group
controllers in one process, :mod:`gcs.insim.loopback`) against ``fwswarm run`` in lockstep (separate processes,
real MAVLink 2 over UDP on loopback): the same trajectories, collisions, events and Table I outcome.

The cases cover what reaches the controllers only through the protocol: plain formation flight past an
obstacle, a breakdown (known to the controllers through the ground station's notices at its ticks; the
planner opens the lanes), collisions at the start (aircraft reported lost from their zero-speed reports), and
the ArduPlane adapter against the ``arduplane`` profile (two COMMAND_INTs a frame).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from run_helpers import background_priority, fwswarm_run

from gcs.report.diff import diff_runs

HERE = Path(__file__).parent
MINI = HERE / "mini.yaml"


def _cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *args], capture_output=True, text=True, timeout=timeout,
                          start_new_session=True, preexec_fn=background_priority)  # (in-process: CPU only)


def _both_ways(tmp: Path, mission: Path, *run_args: str,
               udp_run: tuple[Path, subprocess.CompletedProcess[str]] | None = None) -> tuple[Path, Path]:
    """The run over UDP (``udp_run`` if it was flown already) and the loopback run of ``mission``."""
    udp, loop = tmp / "udp", tmp / "loop"
    if udp_run is not None:
        udp, proc = udp_run
    else:
        proc = fwswarm_run(mission, udp, *run_args, timeout=600.0)
    assert proc.returncode == 0, proc.stderr[-2000:]
    sim_args = ["--profile", run_args[run_args.index("--profile") + 1]] if "--profile" in run_args else []
    proc = _cli("sim", str(mission), "--observation", "mavlink", "--no-figures", "--out", str(loop), *sim_args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return udp, loop


def _mission(tmp: Path, text: str) -> Path:
    path = tmp / "mission.yaml"
    path.write_text(text)
    return path


def _assert_same(udp: Path, loop: Path) -> None:
    d = diff_runs(udp, loop, tolerance_m=0.01)
    assert d.agree, "\n".join(d.lines())
    assert d.max_pos_m == 0.0 and d.first_diff is None, "\n".join(d.lines())
    assert d.events_equal, "\n".join(d.lines())
    assert not d.table_diff, d.table_diff
    # the physics' closest approach too (both write sim_truth.json), and the report says it
    assert d.closest is not None and d.closest[0] == d.closest[1], d.closest
    assert any(ln.startswith("closest approach (sim_truth.json): ") and ln.endswith(", same") for ln in d.lines())
    a = np.load(udp / "trajectory.npz")
    b = np.load(loop / "trajectory.npz")
    assert np.array_equal(a["log"], b["log"], equal_nan=True)
    assert np.array_equal(a["detour"], b["detour"])
    mu = json.loads((udp / "metrics.json").read_text())
    ml = json.loads((loop / "metrics.json").read_text())
    assert mu["transport"] == "mavlink" and ml["transport"] == "loopback" and ml["observation"] == "mavlink"


def test_reduced_mission_is_the_same_both_ways(tmp_path: Path,
                                              mini_lockstep_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    udp, loop = _both_ways(tmp_path, MINI, udp_run=mini_lockstep_run)  # the run of test_run.py's checks
    _assert_same(udp, loop)
    assert json.loads((loop / "metrics.json").read_text())["gamma"] == 1.0


_JAMMED_START = "initial: {position_jitter: 0.7, heading_jitter_deg: 90.0}\n"
"""Aircraft up to 0.7 m off their slots, headings 90 degrees apart: without the safety layer two collide."""


def _jammed(safety: bool) -> str:
    return (MINI.read_text().replace("t_end: 50.0", "t_end: 8.0").replace("seed: 1", "seed: 3") + _JAMMED_START
            + ("" if safety else "safety: {enabled: false}\n"))


@pytest.mark.parametrize("endpoints", ["network", "aircraft"])
def test_collisions_are_the_same_both_ways(tmp_path: Path, endpoints: str) -> None:
    """Also with every aircraft on its own port (``--endpoints aircraft``, as SITL instances): the same flight as
    the default one port per network, where each traffic report reaches a controller once instead of from every
    member that heard it."""
    udp, loop = _both_ways(tmp_path, _mission(tmp_path, _jammed(safety=False)), "--endpoints", endpoints)
    _assert_same(udp, loop)
    a = json.loads((udp / "sim_truth.json").read_text())["collisions"]
    b = json.loads((loop / "sim_truth.json").read_text())["collisions"]
    assert a, "the mission was meant to start with a collision"
    assert a == b


def _weak_law(safety: bool) -> str:
    """Aircraft-aircraft repulsion and approach damping off (only the in-group potential keeps group-mates
    apart), a jittered start: without the safety layer two group-mates collide at t = 1.6 s."""
    return (MINI.read_text().replace("t_end: 50.0", "t_end: 10.0").replace("seed: 1", "seed: 8")
            + "initial: {position_jitter: 0.5, heading_jitter_deg: 90.0}\nlaw: {aircraft_gain: 0.0, k_app: 0.0}\n"
            + f"safety: {{enabled: {'true' if safety else 'false'}}}\n")


def test_safety_layer_runs_in_the_controllers(tmp_path: Path) -> None:
    """A start that collides without the layer (checked in-process); with it the group controllers change their
    members' commands from what they observe over MAVLink, nobody collides, and the run over UDP and the
    loopback run are the same flight."""
    off = tmp_path / "off"
    proc = _cli("sim", str(_mission(tmp_path, _weak_law(safety=False))), "--no-figures", "--out", str(off))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((off / "metrics.json").read_text())["collisions"], "the mission was meant to collide"
    udp, loop = _both_ways(tmp_path, _mission(tmp_path, _weak_law(safety=True)))
    _assert_same(udp, loop)
    for run in (udp, loop):
        assert json.loads((run / "sim_truth.json").read_text())["collisions"] == []
        doc = json.loads((run / "metrics.json").read_text())
        assert doc["controllers"]["safety_modified_total"] > 0, doc["controllers"]
        assert doc["min_separation"] >= 0.4


@pytest.mark.parametrize("profile", ["arduplane"])
def test_arduplane_adapter_is_the_same_both_ways(tmp_path: Path, profile: str) -> None:
    text = MINI.read_text().replace("t_end: 50.0", "t_end: 15.0")
    udp, loop = _both_ways(tmp_path, _mission(tmp_path, text), "--profile", profile)
    _assert_same(udp, loop)


def test_diff_reports_the_first_difference(tmp_path: Path) -> None:
    """``fwswarm diff`` of the ideal in-process run against the loopback run: they differ (the observation
    model), the report names the first differing value, exit status 1; a missing folder is exit 2."""
    text = MINI.read_text().replace("t_end: 50.0", "t_end: 5.0")
    mission = _mission(tmp_path, text)
    ideal, loop = tmp_path / "ideal", tmp_path / "loop"
    assert _cli("sim", str(mission), "--no-figures", "--out", str(ideal)).returncode == 0
    assert _cli("sim", str(mission), "--observation", "mavlink", "--no-figures", "--out", str(loop)).returncode == 0
    proc = _cli("diff", str(ideal), str(loop), "--tolerance", "0")
    assert proc.returncode == 1, proc.stdout
    assert "first differing value: t = " in proc.stdout
    d = diff_runs(ideal, loop)
    assert d.first_diff is not None and 0.0 < d.max_pos_m < 0.05
    assert d.closest is None  # the in-process run has no simulator, so no sim_truth.json
    assert not [ln for ln in d.lines() if ln.startswith("closest approach")]
    proc = _cli("diff", str(ideal), str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and "fwswarm diff:" in proc.stderr


def test_ideal_only_commands_refuse_a_mavlink_observation(tmp_path: Path) -> None:
    mission = _mission(tmp_path, MINI.read_text() + "observation: mavlink\n")
    for cmd in ("compare", "sweep"):
        proc = _cli(cmd, str(mission), *(["--set", "law.c1=1"] if cmd == "sweep" else []), timeout=60)
        assert proc.returncode == 2, (cmd, proc.stderr)
        assert f"fwswarm {cmd}: " in proc.stderr and "observation: mavlink" in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    proc = _cli("sim", str(MINI), "--profile", "arduplane", "--out", str(tmp_path / "x"), timeout=60)
    assert proc.returncode == 2 and "--observation mavlink" in proc.stderr


def test_breakdown_with_a_late_join_is_the_same_both_ways(tmp_path: Path) -> None:
    """A group breaks down while another is joining: over UDP and through the loopback the same flight, both
    events, the planner's give-way, and no healthy aircraft lost; in-process (ideal observation) too. (This one
    run holds what a breakdown alone, a join alone and the planner were flown for separately before: 43 CPU
    seconds of the suite.)"""
    text = (HERE / "mini-join.yaml").read_text().replace("t_end: 50.0", "t_end: 25.0").replace(
        "join:", "breakdown: {t: 8.0, groups: [1]}\njoin:")
    mission = _mission(tmp_path, text)
    udp, loop = _both_ways(tmp_path, mission)
    _assert_same(udp, loop)
    ev = [json.loads(ln) for ln in (loop / "events.jsonl").read_text().splitlines()]
    assert [e["who"] for e in ev if e["kind"] == "join"] == [2]
    broke = {e["who"]: e["t"] for e in ev if e["kind"] == "breakdown"}
    assert sorted(broke) == list(range(9, 18)) and all(8.0 < t <= 9.0 for t in broke.values()), broke
    for run in (udp, loop):  # the simulator broke down the aircraft the station reported
        truth = json.loads((run / "sim_truth.json").read_text())
        assert sorted(b["i"] for b in truth["breakdowns"]) == list(range(9, 18)), run.name
    assert any(e["kind"] == "planner" for e in ev)
    ideal = tmp_path / "ideal"
    proc = _cli("sim", str(mission), "--no-figures", "--out", str(ideal))
    assert proc.returncode == 0, proc.stderr[-2000:]
    for run in (loop, ideal):
        m = json.loads((run / "metrics.json").read_text())
        assert m["n_collisions"] == 0 and m["healthy_survival"] == 1.0, (run.name, m["collisions"])
