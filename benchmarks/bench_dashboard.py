"""Dashboard rendering cost: ms per frame of :func:`gcs.dashboard.render.render` at 80x24 and 200x60.

A frame is the whole pipeline the live display runs 4 times per second: ``render(snapshot, w, h)``
(layout, map raster, segments) *and* rich turning it into the terminal's bytes
(``Console.print`` into a string buffer, truecolor). Synthetic 360-aircraft snapshots of the paper
mission (:func:`gcs.dashboard.demo.demo_snapshot`, built before timing) at several sim times; the sizes are
interleaved, each repeat renders every snapshot once per size; reported: fastest and median ms per
frame over the repeats, for ``render`` alone and for render + print.

Example::

    python benchmarks/bench_dashboard.py
    python benchmarks/bench_dashboard.py --repeats 50 --factor 2     # 1440 aircraft, 160 groups
"""

from __future__ import annotations

import argparse
import io
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rich.console import Console  # noqa: E402

from gcs.dashboard.demo import demo_snapshot  # noqa: E402
from gcs.dashboard.render import render  # noqa: E402

SIZES = ((80, 24), (200, 60))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30, help="rounds over all snapshots and sizes (default 30)")
    ap.add_argument("--factor", type=int, default=1, help="structure scale: 360 factor^2 aircraft (default 1)")
    args = ap.parse_args()
    snaps = [demo_snapshot(t, seed=3, factor=args.factor) for t in (0.0, 60.0, 150.0, 300.0)]
    consoles = {size: Console(width=size[0], height=size[1], file=io.StringIO(), color_system="truecolor",
                              force_terminal=True) for size in SIZES}
    render_ms: dict[tuple[int, int], list[float]] = {s: [] for s in SIZES}
    frame_ms: dict[tuple[int, int], list[float]] = {s: [] for s in SIZES}
    for snap in snaps:  # warm-up
        for w, h in SIZES:
            consoles[(w, h)].print(render(snap, w, h))
    for _ in range(args.repeats):
        for snap in snaps:
            for size in SIZES:  # interleaved
                con = consoles[size]
                con.file = io.StringIO()
                t0 = time.perf_counter()
                scr = render(snap, *size)
                t1 = time.perf_counter()
                con.print(scr)
                t2 = time.perf_counter()
                render_ms[size].append(1e3 * (t1 - t0))
                frame_ms[size].append(1e3 * (t2 - t0))
    n = len(snaps[0].state)
    print(f"dashboard render, {n} aircraft / {len(snaps[0].groups)} groups, {args.repeats} x {len(snaps)} frames per size; "
          f"python {platform.python_version()}, {platform.machine()}")
    print(f"{'size':>8s} {'render min':>11s} {'median':>8s} {'+print min':>11s} {'median':>8s}  (ms per frame)")
    for size in SIZES:
        r, f = render_ms[size], frame_ms[size]
        print(f"{size[0]:>4d}x{size[1]:<3d} {min(r):11.2f} {statistics.median(r):8.2f} {min(f):11.2f} "
              f"{statistics.median(f):8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
