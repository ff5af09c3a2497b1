"""Losses and formation indicators of the proposed method over seeds and perturbations (issue 18).

``python benchmarks/safety_eval.py MISSION --seeds 1-100 [--perturb none,cell,relabel]
[--set SECTION.KEY=V ...] [--workers 2] [--out FILE.json]``

Flies the proposed method only (the `fwswarm compare --perturb-methods ltm` runs without the
baseline's), with the same perturbations as ``fwswarm compare`` (:func:`gcs.cli.compare.perturbed`)
and the same ``--set`` overrides as ``fwswarm sweep`` (one value each), and writes one line per
perturbation: layouts with a loss (UAVs lost), closest approach, UAVs in B within 0.75 m of their
slot at T_end, layouts with every UAV so, T_o finite, N_u, P_u and the safety layer's outcome counts;
then the seeds with a loss and their infeasible-step counts. Per-run rows go to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, fly the runs and write the summary to stdout; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission")
    ap.add_argument("--seeds", default="1-100")
    ap.add_argument("--perturb", default="none,cell,relabel")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)

    from gcs.engine.jitcache import configure_jit_cache

    configure_jit_cache()  # before numba is imported
    from gcs.cli.compare import perturbed
    from gcs.cli.sim import load_for_cli
    from gcs.cli.sweep import apply_setting, parse_set
    from gcs.insim.parallel import RunSpec, run_all

    m0 = load_for_cli(a.mission, "ltm", None)
    if m0 is None:
        return 2
    settings = tuple((s, k, v[0]) for s, k, v in (parse_set(t) for t in a.sets))
    m0 = apply_setting(m0, settings)
    perts = a.perturb.split(",")
    specs = []
    import dataclasses
    for p in perts:
        for s in _seeds(a.seeds):
            m = perturbed(dataclasses.replace(m0, seed=s), p)
            specs.append(RunSpec(mission=m, label=p, out_dir="/tmp/unused"))
    t0 = time.time()
    def line(o: Any) -> None:  # one line per finished run (stderr), so that a long evaluation shows its progress
        d = o.metrics or {}
        lost = d.get("n_uav", 0) - d.get("n_survived", 0) if d else None
        sys.stderr.write(f"{o.label} seed {o.seed}: lost {lost} min_sep {d.get('min_separation')} "
                         f"safety {d.get('safety')} {o.error or ''}\n")
        sys.stderr.flush()

    outs = run_all(specs, workers=a.workers, on_outcome=line)
    rows: list[dict[str, Any]] = []
    for o in outs:
        d = o.metrics or {}
        rows.append({"perturb": o.label, "seed": o.seed, "error": o.error,
                     "lost": (d.get("n_uav", 0) - d.get("n_survived", 0)) if d else None,
                     "n_collisions": d.get("n_collisions"), "min_sep": d.get("min_separation"),
                     "min_obs_gap": d.get("min_obstacle_gap"), "reached_b": d.get("reached_b"),
                     "healthy_goal_met": d.get("healthy_goal_met"), "T_o": d.get("T_o"), "N_u": d.get("N_u"),
                     "P_u": d.get("P_u"), "safety": d.get("safety"), "T_p": d.get("T_p")})
    wall = time.time() - t0
    print(f"{a.mission} seeds {a.seeds} sets {a.sets} ({len(specs)} runs, {wall:.0f} s)")
    print("| perturbation | layouts with a loss (UAVs) | closest approach | in B in formation | every UAV | "
          "T_o finite | N_u | P_u | modified / infeasible |")
    for p in perts:
        r = [x for x in rows if x["perturb"] == p and x["error"] is None]
        loss = [x for x in r if x["lost"]]
        sep = min(x["min_sep"] for x in r)
        rb = sum(x["reached_b"] for x in r) / len(r)
        goal = sum(1 for x in r if x["healthy_goal_met"])
        to = sum(1 for x in r if x["T_o"] is not None and math.isfinite(x["T_o"]))
        nu = sum(x["N_u"] for x in r) / len(r)
        pu = sum(x["P_u"] for x in r) / len(r)
        mod = sum(x["safety"]["modified"] for x in r)
        inf = sum(x["safety"]["infeasible"] for x in r)
        print(f"| {p} ({len(r)}) | {len(loss)} ({sum(x['lost'] for x in loss)}) | {sep:.3f} m | {100 * rb:.2f} % | "
              f"{goal} | {to} | {nu:.1f} | {pu:.2f} | {mod} / {inf} |")
        for x in loss:
            print(f"    loss: seed {x['seed']} lost {x['lost']} min_sep {x['min_sep']:.3f} "
                  f"obs_gap {x['min_obs_gap']:.3f} infeasible {x['safety']['infeasible']}")
        n_inf = sum(1 for x in r if x["safety"]["infeasible"])
        print(f"    runs with an infeasible step: {n_inf}")
    errs = [x for x in rows if x["error"]]
    for x in errs:
        print(f"    error: {x['perturb']} seed {x['seed']}: {x['error']}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"mission": a.mission, "seeds": a.seeds, "sets": a.sets, "wall_s": wall, "rows": rows}, f)
    return 1 if errs else 0


if __name__ == "__main__":
    sys.exit(main())
