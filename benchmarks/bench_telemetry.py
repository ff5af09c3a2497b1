"""Telemetry encoding benchmark: ``AutopilotCore.telemetry_due`` for N aircraft with P peers each.

Times the sans-I/O step that builds every datagram of a frame (the batch encoding, the per-peer gather and,
since the per-link sequence numbers, the restamping of each copy), without sockets. With ``--against DIR``
the same measurement runs alternately in this tree and in the tree DIR (another checkout, e.g. the commit
before a change: ``git worktree add /tmp/base <commit>``), each in its own fresh process, and the ratio
ours / theirs is printed per round, with the fastest and the median.

Example::

    git worktree add /tmp/base HEAD~1
    python benchmarks/bench_telemetry.py --count 360 --peers 2 --frames 400 --rounds 5 --against /tmp/base
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def measure(count: int, peers: int, frames: int) -> dict[str, float]:
    """Seconds per frame of ``telemetry_due`` (median of the frames after a warm-up), and bytes per frame."""
    import time

    import numpy as np

    from vehicle_sim.config import SimConfig
    from vehicle_sim.core import AutopilotCore

    side = int(np.ceil(np.sqrt(count)))
    pos = np.stack(np.divmod(np.arange(count), side), axis=1).astype(float) * 1.5
    core = AutopilotCore(SimConfig(count=count, base_port=0, initial_pos=pos, initial_phi=np.zeros(count),
                                   initial_v=np.full(count, 0.4)))
    for i in range(count):
        for p in range(peers):
            core.peers.touch(i, ("127.0.0.1", 40000 + p), 0.0, 0)
    times = []
    nbytes = 0
    for f in range(frames + 20):
        t0 = time.perf_counter()
        out = core.telemetry_due()
        dt = time.perf_counter() - t0
        if f >= 20:
            times.append(dt)
            nbytes += sum(len(d) for _, _, d in out)
        core.step_frame()
    return {"s_per_frame": statistics.median(times), "bytes_per_frame": nbytes / frames}


def _child(tree: Path, count: int, peers: int, frames: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = (f"import json, sys; sys.path.insert(0, {str(HERE / 'benchmarks')!r}); from bench_telemetry import measure; "
            f"print(json.dumps(measure({count}, {peers}, {frames})))")
    res = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=360)
    ap.add_argument("--peers", type=int, default=2)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--against", type=Path, default=None, help="another checkout to compare with")
    a = ap.parse_args()
    ours, theirs = [], []
    for r in range(a.rounds):
        o = _child(HERE, a.count, a.peers, a.frames)
        ours.append(o["s_per_frame"])
        line = f"round {r + 1}: ours {o['s_per_frame'] * 1e3:.3f} ms/frame ({o['bytes_per_frame']:.0f} B)"
        if a.against is not None:
            t = _child(a.against.resolve(), a.count, a.peers, a.frames)
            theirs.append(t["s_per_frame"])
            line += f", theirs {t['s_per_frame'] * 1e3:.3f} ms/frame, ratio {o['s_per_frame'] / t['s_per_frame']:.3f}"
        sys.stdout.write(line + "\n")
    sys.stdout.write(f"ours: fastest {min(ours) * 1e3:.3f}, median {statistics.median(ours) * 1e3:.3f} ms/frame\n")
    if theirs:
        ratios = [o / t for o, t in zip(ours, theirs, strict=True)]
        sys.stdout.write(f"theirs: fastest {min(theirs) * 1e3:.3f}, median {statistics.median(theirs) * 1e3:.3f} ms/frame; "
                         f"ratio ours/theirs: fastest-to-fastest {min(ours) / min(theirs):.3f}, "
                         f"median of rounds {statistics.median(ratios):.3f}\n")


if __name__ == "__main__":
    main()
