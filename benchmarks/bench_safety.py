"""The safety layer's cost: main loop of ``fwswarm sim`` (scenario b) against another checkout, side by side.

Usage:
    python benchmarks/bench_safety.py BASE_CHECKOUT [--seeds 101,150] [--repeats 5]

For every repeat and seed it starts, one after the other (interleaved, so that a noisy machine hits every
column alike), one process per column -- BASE_CHECKOUT with its own ``.venv`` (e.g. b050253, before the
layer), this checkout with the layer off (``safety.enabled: false``) and this checkout with the mission's
defaults (the layer on) -- and each process flies the mission twice and reports the second run's main-loop
wall time (T_p: JIT compile excluded). Prints fastest and median per column and the ratios to the base
column. Needs BASE_CHECKOUT/.venv (``./fw setup`` there).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import dataclasses, json, sys
sys.path.insert(0, ".")
try:
    from gcs.engine.jitcache import configure_jit_cache
except ImportError:
    from gcs.jitcache import configure_jit_cache
configure_jit_cache()
try:  # the layout since issue 14
    from gcs.mission.load import load_mission
    from gcs.engine.runner import run_mission
except ImportError:  # before it (b050253)
    from gcs.mission import load_mission
    from gcs.sim import run_mission
m = load_mission("missions/paper-b-obstacles.yaml").with_seed(int(sys.argv[1]))
if sys.argv[2] == "off":
    m = dataclasses.replace(m, safety=dataclasses.replace(m.safety, enabled=False))
run_mission(m)
r = run_mission(m)
print(json.dumps({"wall": r.wall_time_s, "min_sep": r.min_separation, "lost": len(r.collisions)}))
"""


def _one(checkout: Path, seed: int, mode: str) -> dict[str, float]:
    out = subprocess.run([str(checkout / ".venv" / "bin" / "python"), "-c", _CHILD, str(seed), mode], cwd=checkout,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", type=Path, help="the other checkout (with its .venv)")
    ap.add_argument("--seeds", default="101,150")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    cols = {"base": (a.base.resolve(), "default"), "ours, layer off": (ROOT, "off"), "ours (layer on)": (ROOT, "default")}
    seeds = [int(s) for s in a.seeds.split(",")]
    times: dict[str, dict[int, list[float]]] = {c: {s: [] for s in seeds} for c in cols}
    for _ in range(a.repeats):
        for s in seeds:
            for c, (path, mode) in cols.items():
                times[c][s].append(_one(path, s, mode)["wall"])
    sys.stdout.write(f"machine: {platform.node()} {platform.machine()} python {platform.python_version()}; "
                     f"base {a.base}; repeats {a.repeats}\n")
    for s in seeds:
        b = times["base"][s]
        for c in cols:
            t = times[c][s]
            sys.stdout.write(f"seed {s:4d}  {c:18s} fastest {min(t):6.3f} s  median {statistics.median(t):6.3f} s"
                             f"   ratio to base: fastest {min(t) / min(b):.2f}  median "
                             f"{statistics.median(t) / statistics.median(b):.2f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
