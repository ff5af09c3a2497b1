"""Start-up of ``fwswarm run``: wall seconds from the command to t = 0, this checkout against another one, interleaved.

Each run is ``fwswarm run MISSION --t-end T --no-dashboard --no-figures`` (T small: one second of flight by
default) in a fresh process tree. Reported per run: the whole command's wall time; the wall time at which the
ground station sent tick 0 (every controller assigned) and at which it closed the first frame, both from the
command's start (the station's own log lines, offset by when its process started); and the CPU seconds of the
tree. ``--against DIR`` runs another checkout's code the same way (its own ``.venv/bin/python`` if it has one,
else this interpreter with ``PYTHONPATH=DIR``), alternating with ours, run for run.

Example::

    python benchmarks/bench_startup.py missions/paper-b-obstacles.yaml --rounds 3 --against /work/perf-old
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _command(tree: Path) -> tuple[list[str], dict[str, str]]:
    py = tree / ".venv" / "bin" / "python"
    # every tree with its compiled bytecode (./fw keeps it; a PYTHONDONTWRITEBYTECODE shell would make the tree that
    # has no __pycache__ yet compile every module in every process, seconds of CPU per run)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if not py.exists():
        py = Path(sys.executable)
        env["PYTHONPATH"] = str(tree)
    module = "gcs.cli.main" if (tree / "gcs" / "cli" / "main.py").exists() else "gcs.cli"
    return [str(py), "-m", module], env


def run_once(tree: Path, mission: str, t_end: float) -> dict[str, float]:
    """One ``fwswarm run`` from ``tree``: whole command, tick 0 and first progress past t = 0 (wall s)."""
    exe, env = _command(tree)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        cmd = [*exe, "run", str(Path(mission).resolve()), "--t-end", str(t_end), "--no-dashboard", "--no-figures",
               "--out", str(out)]
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first_frame = float("nan")
        assert proc.stdout is not None
        for line in proc.stdout:  # progress lines: the first with t > 0 says the frames run
            m = re.search(r" t=([0-9.]+)/", line)
            if m and float(m.group(1)) > 0.0 and first_frame != first_frame:
                first_frame = time.monotonic() - t0
        proc.wait()
        total = time.monotonic() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.read()[-2000:]}")
        log = (out / "logs" / "gcs.log").read_text(errors="replace")
        tick = re.search(r"after ([0-9.]+) s; tick 0 sent", log)
    return {"total_s": total, "tick0_station_s": float(tick.group(1)) if tick else float("nan"),
            "first_progress_past_t0_s": first_frame,
            "cpu_s": (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--against", default=None, help="another checkout to time alternately")
    a = ap.parse_args()
    trees = {"ours": ROOT} | ({"other": Path(a.against).resolve()} if a.against else {})
    print(f"# {platform.node()} cores={os.cpu_count()} load={os.getloadavg()} mission={a.mission} t_end={a.t_end} "
          f"trees={ {k: str(v) for k, v in trees.items()} }", flush=True)
    res: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
    for r in range(a.rounds):
        order = list(trees) if r % 2 == 0 else list(reversed(trees))
        for k in order:
            row = run_once(trees[k], a.mission, a.t_end)
            res[k].append(row)
            print(f"round {r + 1} {k:5s} " + " ".join(f"{n}={v:.2f}" for n, v in row.items())
                  + f" load={os.getloadavg()[0]:.1f}", flush=True)
    for k, rows in res.items():
        tot = [x["total_s"] for x in rows]
        print(f"{k}: whole command fastest {min(tot):.1f} s median {statistics.median(tot):.1f} s; CPU median "
              f"{statistics.median(x['cpu_s'] for x in rows):.1f} s")
    if "other" in res:
        ratio = statistics.median(x["total_s"] for x in res["ours"]) / statistics.median(
            x["total_s"] for x in res["other"])
        print(f"ratio ours / other (median whole command): {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
