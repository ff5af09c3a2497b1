"""Send Ctrl-C (SIGINT) to ``fwswarm sim`` at many random moments; print every run that did not end cleanly.

Clean: exit 0 (it finished first), or exit 130 / killed by SIGINT with at most one line on stderr and no traceback.
The mission is the 18-UAV one of ``tests/test_cli_robust.py``; each run writes into the same folder (``--force``).

    python benchmarks/ctrl_c_moments.py DIR RUNS [--from S] [--to S] [--seed N]

(issue 17 item 8, benchmarks/RESULTS.md: 260 moments gave 3 tracebacks before gcs/cli/interrupt.py.)
"""

from __future__ import annotations

import argparse
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

TINY = {
    "name": "tiny-robust", "seed": 5,
    "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
    "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
    "time": {"dt": 0.05, "t_end": 20.0, "log_every": 2},
    "obstacles": {"circles": [{"centre": [29.0, 1.0], "radius": 1.0}]},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", type=Path, help="scratch folder (the mission and the runs' outputs)")
    ap.add_argument("runs", type=int)
    ap.add_argument("--from", dest="lo", type=float, default=0.0, help="earliest moment, s after the start")
    ap.add_argument("--to", dest="hi", type=float, default=4.0, help="latest moment, s after the start")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--limit", type=float, default=60.0, help="wall s a run may take after the SIGINT")
    a = ap.parse_args()
    a.dir.mkdir(parents=True, exist_ok=True)
    mission = a.dir / "tiny.yaml"
    mission.write_text(yaml.safe_dump(TINY))
    rng = random.Random(a.seed)
    bad = 0
    for k in range(a.runs):
        when = rng.uniform(a.lo, a.hi)
        p = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "sim", str(mission), "--out", str(a.dir / "run"),
                              "--seed", str(k), "--force"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        time.sleep(when)
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        try:
            _, err = p.communicate(timeout=a.limit)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
            err = f"(still running {a.limit:g} s after the SIGINT: killed)\n{err}"
        lines = [ln for ln in err.splitlines() if ln.strip()]
        if not (p.returncode == 0 or (p.returncode in (130, -signal.SIGINT) and "Traceback" not in err
                                      and len(lines) <= 1)):
            bad += 1
            print(f"--- run {k}: SIGINT at {when:.3f} s, exit {p.returncode}\n{err}", flush=True)
    print(f"{a.runs} runs, {bad} not clean")
    return 0


if __name__ == "__main__":
    sys.exit(main())
