"""Parallel runs (gcs/insim/parallel.py), held-out statistics (gcs/report/heldout.py) and the perturbations of
``fwswarm compare``: serial, process-pool and Dask-local runs give identical metrics run for run."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.cli.compare import perturbed
from gcs.cli.main import main
from gcs.insim.parallel import WALL_CLOCK_KEYS, RunSpec, run_all
from gcs.mission.initial import initial_state, neighbour_reach
from gcs.mission.load import mission_from_mapping
from gcs.report.heldout import bootstrap_mean, lattice_irregularity, parse_seeds, separation_distribution, wilson
from gcs.report.outputs import json_safe

TINY = {
    "name": "tiny-parallel",
    "seed": 3,
    "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
    "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
    "time": {"dt": 0.05, "t_end": 12.0, "log_every": 2},
    "obstacles": {"circles": [{"centre": [27.0, -2.0], "radius": 1.0}]},
}


def _specs(tmp: Path) -> list[RunSpec]:
    m0 = mission_from_mapping(TINY)
    grid = [(s, meth, k) for s in (3, 4) for meth in ("ltm", "olfati-saber") for k in (1.0, 2.0)]
    out = []
    for s, meth, k in grid:
        m = dataclasses.replace(m0, baseline=dataclasses.replace(m0.baseline, c1_gamma=k))
        out.append(RunSpec(m.with_seed(s).with_method(meth), f"baseline.c1_gamma={k}", str(tmp / f"{meth}-{s}-{k}")))
    return out


def _canon(doc: dict | None) -> str:
    assert doc is not None
    return json.dumps(json_safe({k: v for k, v in doc.items() if k not in WALL_CLOCK_KEYS}), sort_keys=True)


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[RunSpec], list]:
    specs = _specs(tmp_path_factory.mktemp("serial"))
    return specs, run_all(specs, workers=1)


def test_serial_runs_are_distinct_and_ok(serial: tuple[list[RunSpec], list]) -> None:
    specs, outs = serial
    assert [o.index for o in outs] == list(range(len(specs)))
    assert all(o.ok for o in outs)
    assert [(o.seed, o.method) for o in outs] == [(s.mission.seed, s.mission.method) for s in specs]
    # the grid is a real grid: the gain changes the baseline's paths
    assert _canon(outs[2].metrics) != _canon(outs[3].metrics)


def test_process_pool_identical_to_serial(serial: tuple[list[RunSpec], list], tmp_path: Path) -> None:
    specs, ref = serial
    seen: list[int] = []
    outs = run_all(specs, workers=2, on_outcome=lambda o: seen.append(o.index))
    assert sorted(seen) == list(range(len(specs)))
    for a, b in zip(ref, outs, strict=True):
        assert _canon(a.metrics) == _canon(b.metrics)


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed not installed")
def test_dask_local_identical_to_serial(serial: tuple[list[RunSpec], list]) -> None:
    specs, ref = serial
    outs = run_all(specs[:4], workers=2, dask="local")
    for a, b in zip(ref[:4], outs, strict=True):
        assert _canon(a.metrics) == _canon(b.metrics)


def test_failed_run_is_reported_and_the_rest_go_on(tmp_path: Path) -> None:
    m0 = mission_from_mapping(TINY)
    bad = dataclasses.replace(m0, obstacles=dataclasses.replace(m0.obstacles, random_count=40, min_gap=500.0))
    specs = [RunSpec(m0, "good", str(tmp_path / "a")), RunSpec(bad.with_seed(9), "impossible", str(tmp_path / "b")),
             RunSpec(m0.with_seed(4), "good", str(tmp_path / "c"))]
    outs = run_all(specs, workers=2)
    assert outs[0].ok and outs[2].ok and not outs[1].ok
    assert outs[1].seed == 9 and "cannot place" in (outs[1].error or "")
    assert "seed 9" in outs[1].describe() and "impossible" in outs[1].describe()


def test_sweep_cli_reports_failure_and_writes_the_rest(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = dict(TINY, obstacles={"random": {"count": 3, "min_gap": 8.0, "arc": [5.0, 25.0]}})
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(mission))
    out = tmp_path / "sw"
    rc = main(["sweep", str(p), "--set", "obstacles.min_gap=1.0,500.0", "--seeds", "1", "--workers", "2",
               "--out", str(out)])
    assert rc == 1
    text = capsys.readouterr().out
    assert "run failed" in text and "seed 3" in text and "min_gap=500.0" in text
    doc = json.loads((out / "sweep.json").read_text())
    by = {r["label"]: r for r in doc["rows"]}
    assert by["obstacles.min_gap=1.0"]["n_runs"] == 1
    assert by["obstacles.min_gap=500.0"]["n_runs"] == 0 and by["obstacles.min_gap=500.0"]["failed"][0]["seed"] == 3
    assert (out / "combo000-seed3" / "metrics.json").is_file()


def test_baseline_neighbour_reach_follows_its_own_parameters() -> None:
    m = mission_from_mapping(TINY)
    ltm = neighbour_reach(m)
    assert ltm == pytest.approx(m.law.search_radius(m.airframe.v_max))
    os_m = m.with_method("olfati-saber")
    # with the safety layer on (the default), the list also reaches as far as the layer looks
    layer = m.safety.d_uav + 2.0 * m.airframe.v_max * m.safety.horizon
    assert neighbour_reach(os_m) == pytest.approx(max(m.baseline.r, 2.0, layer))
    off = dataclasses.replace(os_m, safety=dataclasses.replace(m.safety, enabled=False))
    assert neighbour_reach(off) == pytest.approx(max(m.baseline.r, 2.0))
    wide = dataclasses.replace(os_m, baseline=dataclasses.replace(m.baseline, r=3.3))
    assert neighbour_reach(wide) == pytest.approx(3.3)
    # the baseline's range does not widen the proposed method's list any more, and vice versa
    assert neighbour_reach(dataclasses.replace(m, baseline=wide.baseline)) == pytest.approx(ltm)
    assert neighbour_reach(os_m) < ltm
    assert neighbour_reach(perturbed(os_m, "cell")) == pytest.approx(neighbour_reach(os_m) + 1.0)


def test_relabelling_is_a_permutation_of_the_same_mission() -> None:
    m = mission_from_mapping(TINY)
    r = m.relabelled(1)
    order = r.uav_order()
    assert sorted(order.tolist()) == list(range(m.n_uav)) and not np.array_equal(order, np.arange(m.n_uav))
    np.testing.assert_array_equal(r.structure.slot, m.structure.slot[order])
    np.testing.assert_array_equal(r.structure.group, m.structure.group[order])
    for a, b in zip(initial_state(m), initial_state(r), strict=True):
        np.testing.assert_array_equal(a[order], b)
    assert r.relabelled(0).relabel == 0
    np.testing.assert_array_equal(r.relabelled(0).structure.slot, m.structure.slot)


def test_relabelled_run_has_the_same_outcome_up_to_round_off(tmp_path: Path) -> None:
    m = mission_from_mapping(TINY)
    a, b = run_all([RunSpec(m, "", str(tmp_path / "a")), RunSpec(m.relabelled(2), "", str(tmp_path / "b"))])
    assert a.metrics is not None and b.metrics is not None
    assert a.metrics["gamma"] == b.metrics["gamma"]
    assert b.metrics["P_u"] == pytest.approx(a.metrics["P_u"], abs=1e-6)
    assert b.metrics["min_separation"] == pytest.approx(a.metrics["min_separation"], abs=1e-6)


def test_wilson_and_bootstrap() -> None:
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(95, 100)
    assert lo == pytest.approx(0.8883, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)
    assert all(math.isnan(x) for x in wilson(0, 0))
    vals = [1.0, 2.0, 3.0, 4.0, 10.0]
    lo, hi = bootstrap_mean(vals, seed=1)
    assert lo < np.mean(vals) < hi and (lo, hi) == bootstrap_mean(vals, seed=1)
    assert bootstrap_mean([2.0, 2.0]) == (2.0, 2.0)
    sd = separation_distribution([0.3, 0.45, 0.9, 1.0])
    assert sd["below"] == {"0.4": 1, "0.5": 2, "0.6": 2, "0.8": 2} and sd["quantiles"]["min"] == 0.3


def test_lattice_irregularity_zero_on_a_perfect_lattice() -> None:
    xs, ys = np.meshgrid(np.arange(4) * 1.5, np.arange(3) * 1.5)
    grid = np.stack([xs.ravel(), ys.ravel()], axis=1)
    assert lattice_irregularity(grid, 1.5, 1.8) == pytest.approx(0.0, abs=1e-12)
    assert lattice_irregularity(grid * 1.1, 1.5, 1.8) > 0.005


def test_parse_seeds() -> None:
    assert parse_seeds("3", 5) == [5, 6, 7]
    assert parse_seeds("101-103", 1) == [101, 102, 103]
    assert parse_seeds("4,9", 1) == [4, 9]
    for bad in ("0", "5-2", "x", "1,1"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad, 1)


def test_compare_intervals_on_a_reduced_mission(tmp_path: Path) -> None:
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "held"
    rc = main(["compare", str(p), "--seeds", "21-23", "--intervals", "--perturb", "cell", "--perturb", "relabel",
               "--perturb-methods", "ltm", "--workers", "1", "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "heldout.json").read_text())
    assert doc["seeds"] == [21, 22, 23] and set(doc["perturbations"]) == {"none", "cell", "relabel"}
    assert set(doc["perturbations"]["cell"]["methods"]) == {"ltm"}
    assert set(doc["perturbations"]["none"]["methods"]) == {"ltm", "olfati-saber"}
    # a pure round-off perturbation: same survivors, paths equal to round-off on this small mission
    for pert in ("cell", "relabel"):
        other = doc["perturbations"][pert]["methods"]["ltm"]["indicators"]
        assert other["gamma"]["mean"] == doc["perturbations"]["none"]["methods"]["ltm"]["indicators"]["gamma"]["mean"]
        assert other["P_u"]["mean"] == pytest.approx(
            doc["perturbations"]["none"]["methods"]["ltm"]["indicators"]["P_u"]["mean"], abs=1e-6)
    sec = doc["perturbations"]["none"]["methods"]["ltm"]
    g = sec["indicators"]["gamma"]
    assert g["ci"][0] <= g["mean"] <= g["ci"][1]
    assert sec["survival_aircraft"]["n"] == 3 * mission_from_mapping(TINY).n_uav
    assert len(sec["survival_aircraft"]["wilson95"]) == 2
    assert sec["layouts_with_loss"]["n"] == 3 and "quantiles" in sec["min_separation"]
    md = (out / "heldout.md").read_text()
    assert "95 %" in md and "Wilson" in md and "n/a (a flock has no slots)" in md and "Perturbation: cell" in md
    assert "not flown" in md
    t1 = json.loads((out / "table1.json").read_text())
    t_o = next(r for r in t1["rows"] if r["key"] == "T_o")
    assert t_o["baseline_text"].startswith("n/a")
    assert (out / "cell" / "ltm-seed21" / "metrics.json").is_file()


def test_tables_into_a_pipe_are_not_cut_at_80_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    from gcs.cli.runs import table_console

    monkeypatch.delenv("COLUMNS", raising=False)
    c = table_console()
    assert not c.is_terminal and c.width == 200
    monkeypatch.setenv("COLUMNS", "90")
    assert table_console().width == 90


def test_k_u_improvement_is_a_ratio_when_the_values_differ_by_orders() -> None:
    from gcs.cli.compare import improvement_text
    from swarm.metrics import improvement

    imp = improvement(6.7e8, 2354.0, False)
    assert improvement_text(6.7e8, 2354.0, imp) == "2.85e+05x [34]"
    assert improvement_text(32.5, 102.0, improvement(32.5, 102.0, False)) == "68.1%"
