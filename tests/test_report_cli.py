"""Run outputs (gcs/report/outputs.py) and the ``fwswarm sim`` / ``compare`` subcommands on a tiny mission."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.cli.main import main
from gcs.engine.runner import run_mission
from gcs.mission.load import mission_from_mapping
from gcs.report.outputs import REQUIRED_KEYS, json_safe, load_trajectory, trajectory_from_result

TINY = {
    "name": "tiny-test",
    "seed": 5,
    "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
    "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
    "time": {"dt": 0.05, "t_end": 20.0, "log_every": 2},
    "obstacles": {"circles": [{"centre": [29.0, 1.0], "radius": 1.0}]},
}


def _strict_json(path: Path) -> dict:
    def reject(token: str) -> None:
        raise AssertionError(f"non-standard JSON token {token} in {path}")

    return json.loads(path.read_text(), parse_constant=reject)


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("mission") / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


@pytest.fixture(scope="module")
def sim_out(tiny_file: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    out = tmp_path_factory.mktemp("sim") / "run"
    rc = main(["sim", str(tiny_file), "--out", str(out), "--seed", "7"])
    return rc, out


def test_sim_writes_metrics_trajectory_and_figures(sim_out: tuple[int, Path]) -> None:
    rc, out = sim_out
    assert rc == 0
    for name in ("metrics.json", "trajectory.npz", "speed.png", "position_error.png", "paths.png", "energy.png",
                 "planner.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    doc = _strict_json(out / "metrics.json")
    for key in REQUIRED_KEYS:
        assert key in doc, key
    assert doc["n_uav"] == 18 and doc["method"] == "ltm" and doc["seed"] == 7
    assert isinstance(doc["collisions"], list)
    assert doc["sim_time_s"] == pytest.approx(20.0)
    assert 0.0 <= doc["gamma"] <= 1.0
    assert doc["T_o"] is None or doc["T_o"] >= 0.0
    assert set(doc["planner"]) == {"groups_shifted_max", "groups_shifted_ever", "largest_offset_m", "active_s"}


def test_trajectory_roundtrip(sim_out: tuple[int, Path]) -> None:
    _, out = sim_out
    tr = load_trajectory(out / "trajectory.npz")
    r, n, f = tr.log.shape
    assert n == 18 and f == len(tr.fields) and tr.t.shape == (r,) and tr.qr.shape == (r, 2)
    assert tr.log.dtype == np.float32 and tr.name == "tiny-test" and tr.seed == 7
    assert tr.obstacles.shape == (1, 3) and tr.path.shape == (18,)
    assert np.all(tr.path > 0)
    assert "x" in tr.fields and tr.f("alive").shape == (r, n)
    assert tr.detour is not None and tr.detour.shape[0] == r and tr.detour.shape[2] == 2


def test_sim_with_no_figures_and_method(tiny_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "os"
    assert main(["sim", str(tiny_file), "--method", "olfati-saber", "--out", str(out), "--no-figures"]) == 0
    assert (out / "metrics.json").is_file() and not (out / "paths.png").exists()
    assert _strict_json(out / "metrics.json")["method"] == "olfati-saber"


def test_invalid_mission_gives_exit_2_and_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = dict(TINY, time={"dt": -1, "t_end": 20.0})
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(bad))
    assert main(["sim", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "time.dt" in err and len(err.splitlines()) == 1


def test_missing_mission_file_gives_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", str(tmp_path / "nope.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "nope.yaml" in err and len(err.splitlines()) == 1


def test_compare_two_seeds(tiny_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", str(tiny_file), "--seeds", "2", "--out", str(out)]) == 0
    md = (out / "table1.md").read_text()
    doc = _strict_json(out / "table1.json")
    assert doc["seeds"] == [5, 6]
    assert {(r["method"], r["seed"]) for r in doc["per_seed"]} == {("ltm", 5), ("ltm", 6), ("olfati-saber", 5),
                                                                    ("olfati-saber", 6)}
    keys = [r["key"] for r in doc["rows"]]
    for k in ("N_u", "gamma", "T_o", "T_p", "P_u", "k_u_traj", "k_u_cmd", "k_u_swarm"):
        assert k in keys
    gamma = next(r for r in doc["rows"] if r["key"] == "gamma")
    assert len(gamma["proposed"]["values"]) == 2 and gamma["paper"]["baseline"] == "97%"
    assert "(b - p) / b" in md and "mixed bases" in md and "| N_u |" in md
    assert (out / "ltm-seed5" / "metrics.json").is_file()


def test_json_safe_maps_nan_to_null() -> None:
    out = json_safe({"a": math.nan, "b": [np.float32(1.5), np.inf], "c": np.int64(3), "d": (True, None)})
    assert out == {"a": None, "b": [1.5, None], "c": 3, "d": [True, None]}
    json.dumps(out, allow_nan=False)


def test_trajectory_from_result_alive_end_matches_collisions() -> None:
    m = mission_from_mapping(dict(TINY, time={"dt": 0.05, "t_end": 5.0}))
    res = run_mission(m)
    tr = trajectory_from_result(res)
    assert tr.collisions.shape == (len(res.collisions), 6)
    assert np.array_equal(tr.alive_end, res.alive_final)


def test_percent_cells_never_round_a_loss_up_to_100() -> None:
    from gcs.cli.compare import _cell

    agg = {"mean": 0.99972, "worst": 0.99444, "best": 1.0, "n_nan": 0}
    assert _cell(agg, 1, True) == "99.97%"
    assert _cell(agg, 3, True) == "99.97% / 99.4% / 100.0%"


def test_planner_summary_counts_shifted_groups() -> None:
    from gcs.report.outputs import planner_summary

    t = np.arange(5) * 0.1
    det = np.zeros((5, 3, 2))
    det[1:3, 0, 0] = 1.0
    det[2, 2, 1] = -2.0
    ps = planner_summary(t, det)
    assert ps == {"groups_shifted_max": 2, "groups_shifted_ever": 2, "largest_offset_m": 2.0,
                  "active_s": pytest.approx(0.2)}
