"""In-process benchmark: paper scenario b for both methods, side by side, and N scaling.

Usage:
    python benchmarks/bench_insim.py paper            # scenario b, ltm vs olfati-saber
    python benchmarks/bench_insim.py scaling          # N = 360, 1440, 5760, 23040
    python benchmarks/bench_insim.py all

Prints wall time of the main loop (T_p: control, LTM, integration, collision checks,
logging; JIT compile and output writing excluded), simulated seconds per wall second,
UAV-steps per second and the ratio ours / baseline; for scaling, the cost per UAV-step
at each N and its ratio to N = 360. ``paper`` interleaves the two methods run by run and
prints the fastest and the median of ``--repeats`` (default 7); scaling prints medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.engine.jitcache import configure_jit_cache  # noqa: E402

configure_jit_cache()
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from gcs.engine.runner import run_mission  # noqa: E402
from gcs.mission.load import load_mission  # noqa: E402
from swarm.structure import scaled_structure  # noqa: E402


def _runs(mission, repeats: int):
    """Wall times (s) of ``repeats`` runs of the main loop, and the last result."""
    walls = []
    res = None
    for _ in range(repeats):
        res = run_mission(mission)
        walls.append(res.wall_time_s)
    return walls, res


def _median_run(mission, repeats: int):
    walls, res = _runs(mission, repeats)
    return statistics.median(walls), res


def bench_paper(repeats: int) -> None:
    """Both methods on scenario b, interleaved: repeat r flies ltm then olfati-saber (odd r: the
    other way round), so machine noise lands on both; fastest and median of ``repeats``."""
    from gcs.mission.initial import neighbour_reach

    m = load_mission(ROOT / "missions" / "paper-b-obstacles.yaml")
    methods = ("ltm", "olfati-saber")
    missions = {meth: m.with_method(meth) for meth in methods}
    for meth in methods:  # compile / load every kernel before the first timed run
        run_mission(dataclasses.replace(missions[meth], time=dataclasses.replace(m.time, t_end=1.0)))
    walls: dict[str, list[float]] = {meth: [] for meth in methods}
    last = {}
    for r in range(repeats):
        for meth in (methods if r % 2 == 0 else methods[::-1]):
            res = run_mission(missions[meth])
            walls[meth].append(res.wall_time_s)
            last[meth] = res
    print(f"paper scenario b: N = {m.n_uav}, {m.time.t_end:g} s simulated, dt = {m.time.dt} s, "
          f"{repeats} interleaved repeats (fastest and median)")
    print(f"{'method':<14}{'reach m':>8}{'fastest s':>10}{'median s':>10}{'sim s/wall s':>14}{'UAV-steps/s':>14}"
          f"{'gamma':>8}")
    for meth in methods:
        w, res = walls[meth], last[meth]
        med = statistics.median(w)
        print(f"{meth:<14}{neighbour_reach(missions[meth]):>8.2f}{min(w):>10.3f}{med:>10.3f}"
              f"{res.sim_time_s / med:>14.1f}{m.n_uav * res.n_steps / med:>14.3e}{res.alive_final.mean():>8.3f}")
    ratios = [a / b for a, b in zip(walls["ltm"], walls["olfati-saber"], strict=True)]
    print(f"ratio ours / baseline: fastest {min(walls['ltm']) / min(walls['olfati-saber']):.3f}, "
          f"median {statistics.median(walls['ltm']) / statistics.median(walls['olfati-saber']):.3f}, "
          f"per repeat pair {min(ratios):.3f} .. {max(ratios):.3f}")


def bench_scaling(repeats: int, t_end: float) -> None:
    base = load_mission(ROOT / "missions" / "paper-b-obstacles.yaml")
    print(f"scaling: same structure, more blocks; scenario b obstacles; {t_end:g} s simulated; median of {repeats}")
    print(f"{'N':>7}{'wall s':>9}{'us per UAV-step':>17}{'ratio to N=360':>16}")
    first = None
    for factor in (1, 2, 4, 8):
        s = scaled_structure(factor)
        m = dataclasses.replace(base, structure=s, time=dataclasses.replace(base.time, t_end=t_end, log_every=10))
        wall, res = _median_run(m, repeats)
        cost = wall / (s.n_uav * res.n_steps) * 1e6
        first = first or cost
        print(f"{s.n_uav:>7}{wall:>9.3f}{cost:>17.3f}{cost / first:>16.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("paper", "scaling", "all"))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--scaling-t-end", type=float, default=60.0, help="simulated seconds per scaling run")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    if args.what in ("paper", "all"):
        bench_paper(args.repeats)
    if args.what in ("scaling", "all"):
        bench_scaling(args.repeats, args.scaling_t_end)


if __name__ == "__main__":
    main()
