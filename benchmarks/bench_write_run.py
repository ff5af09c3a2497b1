"""Time the "writing outputs" phase of ``fwswarm sim`` (metrics, energy, figures, trajectory.npz).

Flies the mission once, then writes its outputs repeatedly, interleaving

* ``before``: the sequential writer this project had before issue 8 (numpy's ``savez_compressed``,
  level 6, after the figures; files written in place), reproduced here from the same functions;
* ``now``: :func:`gcs.report.outputs.write_run` (staged atomic set, trajectory at deflate level 1 in a
  thread while the figures are drawn).

Prints fastest and median wall seconds, median CPU seconds (all threads) and the trajectory.npz
sizes. Example::

    nice -n 10 python benchmarks/bench_write_run.py missions/paper-b-obstacles.yaml --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _before(res: object, out: Path) -> None:
    from gcs.report import figures as fig
    from gcs.report.outputs import outputs as report

    out.mkdir(parents=True, exist_ok=True)
    tr = report.trajectory_from_result(res)  # type: ignore[arg-type]
    ind = report.compute_indicators(tr)
    doc = report.metrics_dict(tr, ind, [e.as_dict() for e in res.collisions])  # type: ignore[attr-defined]
    es = report.compute_energy(res, 1.0)  # type: ignore[arg-type]
    np.savez_compressed(out / "energy.npz", t=es.t, j_alpha=es.j_alpha, j_o=es.j_o, j_r=es.j_r, k=es.k, l=es.l,
                        j_alpha_c=es.j_alpha_c, j_o_c=es.j_o_c)
    fig.write_figures(tr, ind, es, out)
    (out / "metrics.json").write_text(str(doc))
    arrays = dict(t=tr.t, qr=tr.qr, log=tr.log, group=tr.group, slot=tr.slot, path=tr.path, alive_end=tr.alive_end,
                  obstacles=tr.obstacles, collisions=tr.collisions)
    np.savez_compressed(out / "trajectory.npz", **arrays)


def _now(res: object, out: Path) -> None:
    from gcs.report.outputs import write_run

    write_run(res, out)  # type: ignore[arg-type]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission", nargs="?", default="missions/paper-b-obstacles.yaml")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    from gcs.engine.jitcache import configure_jit_cache

    configure_jit_cache()
    from gcs.engine.runner import run_mission
    from gcs.mission.load import load_mission

    res = run_mission(load_mission(args.mission))
    times: dict[str, list[float]] = {"before": [], "now": []}
    cpu: dict[str, list[float]] = {"before": [], "now": []}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="bench-write-") as tmp:
        _now(res, Path(tmp) / "warm")  # matplotlib import and font cache, kernels
        for k in range(args.repeats):
            for name, fn in (("before", _before), ("now", _now)) if k % 2 == 0 else (("now", _now), ("before", _before)):
                out = Path(tmp) / f"{name}{k}"
                t0, c0 = time.perf_counter(), time.process_time()
                fn(res, out)
                times[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
                sizes[name] = (out / "trajectory.npz").stat().st_size
    for name, ts in times.items():
        print(f"{name:7s} wall fastest {min(ts):6.2f} s  median {statistics.median(ts):6.2f} s  "
              f"CPU median {statistics.median(cpu[name]):6.2f} s  trajectory.npz {sizes[name] / 1e6:.1f} MB  "
              f"({len(ts)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
