"""A group that joins in flight, end to end through ``fwswarm run`` (real processes, real MAVLink 2 over UDP on
loopback): its vehicles are silent until they take off, the ground station discovers them, gives the group its
block and logs the join, their controller brings them up and flies them into the formation; in lockstep the
whole run is the same twice.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from run_helpers import events, flight_events, fwswarm_run

from gcs.report.outputs import load_trajectory

HERE = Path(__file__).parent
MINI_JOIN = HERE / "mini-join.yaml"
RUN_LIMIT = 600.0  # wall s for one run (generous: a loaded machine; pytest-timeout stops a hang at 900 s)


def _run(out: Path) -> subprocess.CompletedProcess[str]:
    return fwswarm_run(MINI_JOIN, out, timeout=RUN_LIMIT)


@pytest.fixture(scope="module")
def join_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    out = tmp_path_factory.mktemp("join-run")
    return out, _run(out)


def test_a_late_group_joins_over_mavlink(join_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, proc = join_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    joins = [e for e in events(out) if e["kind"] == "join"]
    assert [(e["t"], e["who"]) for e in joins] == [(5.0, 2)] and "block (1, 1)" in str(joins[0]["detail"])
    assert not [e for e in events(out) if e["kind"] in ("vehicle_lost", "breakdown", "controller_lost")]
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_uav"] == 27 and m["gamma"] == 1.0
    (g,) = m["join"]["groups"]
    assert g["group"] == 2 and g["block"] == [1, 1] and g["t_launch"] == 5.0
    assert g["in_formation_end"] == 9 and g["e_pos_final_max"] < 0.05, g
    assert m["reached_b"] == 1.0 and m["e_pos_final_max"] < 0.1
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == []
    assert sorted(x["i"] for x in truth["launches"]) == list(range(18, 27))
    assert all(abs(x["t"] - 5.0) < 1e-6 for x in truth["launches"])
    # the ground station heard nothing from them before the launch, and all of them from it on
    tr = load_trajectory(out / "trajectory.npz")
    before = tr.t < 5.0 - 1e-9
    assert np.isnan(tr.pos[before][:, 18:]).all() and np.isfinite(tr.pos[~before]).all()
    assert (tr.f("alive")[before][:, 18:] == 0).all() and (tr.f("alive")[~before] == 1).all()
    # their controller (running since the start) brought them up and controlled every frame from the launch on
    ctl = m["controllers"]["groups"]
    assert ctl["2"]["late_frames"] == 0
    assert ctl["0"]["frames"] - ctl["2"]["frames"] == 100, ctl  # all but frames 0..99 (its last status: same frame)


def test_the_join_flies_as_in_process(join_run: tuple[Path, subprocess.CompletedProcess[str]],
                                      tmp_path: Path) -> None:
    out, proc = join_run
    assert proc.returncode == 0
    sim = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(MINI_JOIN), "--no-figures", "--out",
                          str(tmp_path / "sim")], capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    a = load_trajectory(tmp_path / "sim" / "trajectory.npz")
    b = load_trajectory(out / "trajectory.npz")
    flying = b.t > 5.0 + 1e-9  # the in-process log shows the launch one record later (after the step)
    d = np.hypot(*(a.pos[flying] - b.pos[flying]).transpose(2, 0, 1))
    assert float(np.max(d)) < 0.25 and float(np.max(d[-1])) < 0.05, (float(np.max(d)), float(np.max(d[-1])))


def test_a_lockstep_join_is_deterministic(join_run: tuple[Path, subprocess.CompletedProcess[str]],
                                          tmp_path: Path) -> None:
    out, proc = join_run
    assert proc.returncode == 0
    again = _run(tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    a = load_trajectory(out / "trajectory.npz")
    b = load_trajectory(tmp_path / "trajectory.npz")
    assert np.array_equal(a.log, b.log, equal_nan=True)
    assert flight_events(out) == flight_events(tmp_path)
