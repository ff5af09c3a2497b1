"""Benchmark of the MAVLink path: ``fwswarm run`` (vehicle simulator, controller processes, ground station).

For each requested clock the harness runs ``fwswarm run MISSION --t-end T --no-dashboard --no-figures``
``--repeats`` times, interleaved (lockstep, realtime, lockstep, ...), and prints per run: wall time of the
flight (the ground station's loop, start-up excluded) and of the whole command, real-time factor, CPU
seconds of the ground station and of the controller processes, messages per wall second in and out of the
ground station, and the controllers' late frames and worst compute time per frame. Fastest and median
per clock at the end. The in-process ``fwswarm sim`` of the same mission and T is timed alongside, as the
baseline the ratio is given against; with ``--loopback`` also ``fwswarm sim --observation mavlink`` (the same
autopilots, ground station and controllers in one process, MAVLink bytes through memory).

``--variant NAME=ARGS`` (repeatable) flies each named set of extra ``fwswarm run`` arguments in turn inside every
repeat (A, B, A, B, ...) and prints the ratio of their medians; ``tree_cpu_s`` is the CPU of the whole process
tree (simulator, station, controllers and the parent), ``sim_cpu_s`` what is left of it after the station and
the controllers (the simulator's, with the parent's ~1 s).

Example::

    python benchmarks/bench_run.py missions/paper-b-obstacles.yaml --t-end 375 --repeats 3
    python benchmarks/bench_run.py missions/paper-b-obstacles.yaml --t-end 60 --clocks lockstep,realtime
    python benchmarks/bench_run.py missions/paper-b-obstacles.yaml --t-end 60 --no-sim \
        --variant network=--endpoints=network --variant aircraft=--endpoints=aircraft
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run_once(mission: str, clock: str, t_end: float, speedup: float, extra: list[str]) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        cmd = [sys.executable, "-m", "gcs.cli.main", "run", mission, "--t-end", str(t_end), "--no-dashboard",
               "--no-figures", "--out", str(out), "--clock", clock, "--speedup", str(speedup), *extra]
        t0 = time.perf_counter()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        total = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            keep = Path(tempfile.mkdtemp(prefix="bench_run-failed-"))
            for log in (out / "logs").glob("*.log"):
                (keep / log.name).write_bytes(log.read_bytes())
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}; its logs in {keep}):\n{proc.stderr[-3000:]}")
        m = json.loads((out / "metrics.json").read_text())
    p = m["process"]
    wall = float(m["wall_time_s"])
    ctl = m["controllers"]
    tree = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)  # every descendant, once waited for
    return {"wall_s": wall, "tree_cpu_s": tree,
            "sim_cpu_s": tree - p["gcs"]["cpu_s"] - p["controllers"]["cpu_s"], "total_s": total,
            "rtf": float(m["sim_time_s"]) / wall, "gcs_cpu_s": p["gcs"]["cpu_s"],
            "controllers_cpu_s": p["controllers"]["cpu_s"], "msgs_in_per_s": p["gcs"]["messages_in"] / wall,
            "msgs_out_per_s": p["gcs"]["messages_out"] / wall, "late_frames": ctl["late_frames_total"],
            "compute_ms_max": ctl["compute_us_max"] / 1000.0, "gamma": float(m["gamma"])}


def sim_once(mission: str, t_end: float) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "m.yaml"
        import yaml

        data = yaml.safe_load(Path(mission).read_text())
        data.setdefault("time", {})["t_end"] = t_end
        data["time"]["command"] = "setpoint"
        cfg.write_text(yaml.safe_dump(data))
        proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(cfg), "--no-figures", "--out",
                               str(Path(tmp) / "o")], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
        return float(json.loads((Path(tmp) / "o" / "metrics.json").read_text())["wall_time_s"])


def loopback_once(mission: str, t_end: float) -> float:
    """Wall seconds of ``fwswarm sim --observation mavlink`` (the whole run, bring-up included)."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "m.yaml"
        import yaml

        data = yaml.safe_load(Path(mission).read_text())
        data.setdefault("time", {})["t_end"] = t_end
        cfg.write_text(yaml.safe_dump(data))
        proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(cfg), "--observation", "mavlink",
                               "--no-figures", "--out", str(Path(tmp) / "o")], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
        return float(json.loads((Path(tmp) / "o" / "metrics.json").read_text())["wall_time_s"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission")
    ap.add_argument("--t-end", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--clocks", default="lockstep")
    ap.add_argument("--speedup", type=float, default=2.5, help="speed-up of the realtime runs")
    ap.add_argument("--loopback", action="store_true", help="also time fwswarm sim --observation mavlink")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=ARGS",
                    help="a named set of extra fwswarm run arguments (space-separated; repeat for A/B, interleaved)")
    ap.add_argument("--no-sim", action="store_true", help="do not time the in-process fwswarm sim alongside")
    ap.add_argument("extra", nargs="*", help="more fwswarm run arguments (after --)")
    a = ap.parse_args()
    if a.variant:
        return compare_variants(a)
    clocks = [c.strip() for c in a.clocks.split(",") if c.strip()]
    print(f"# {platform.node()} {platform.processor() or platform.machine()} cores={os.cpu_count()} "
          f"python={platform.python_version()} mission={a.mission} t_end={a.t_end}")
    res: dict[str, list[dict[str, float]]] = {c: [] for c in clocks}
    sims = []
    loops: list[float] = []
    for r in range(a.repeats):
        for c in clocks:
            row = run_once(a.mission, c, a.t_end, a.speedup, a.extra)
            res[c].append(row)
            print(f"run {r + 1} {c:9s} " + " ".join(f"{k}={v:.3g}" for k, v in row.items()), flush=True)
        sims.append(sim_once(a.mission, a.t_end))
        print(f"run {r + 1} in-process fwswarm sim (setpoint) main loop {sims[-1]:.3f} s", flush=True)
        if a.loopback:
            loops.append(loopback_once(a.mission, a.t_end))
            print(f"run {r + 1} fwswarm sim --observation mavlink {loops[-1]:.2f} s", flush=True)
    for c, rows in res.items():
        walls = [x["wall_s"] for x in rows]
        print(f"{c}: flight wall fastest {min(walls):.2f} s median {statistics.median(walls):.2f} s; rtf best "
              f"{max(x['rtf'] for x in rows):.2f}; ratio to fwswarm sim (median) "
              f"{statistics.median(walls) / statistics.median(sims):.1f}x")
    if loops:
        lock = [x["wall_s"] for x in res.get("lockstep", [])]
        vs = f"; ratio to the lockstep run (median) {statistics.median(loops) / statistics.median(lock):.2f}x" if lock else ""
        print(f"loopback: wall fastest {min(loops):.2f} s median {statistics.median(loops):.2f} s{vs}")
    return 0


def compare_variants(a: argparse.Namespace) -> int:
    """``--variant``: every variant once per repeat and clock, interleaved; fastest, median and the ratios."""
    variants = []
    for v in a.variant:
        name, sep, args = v.partition("=")
        if not sep:
            raise SystemExit(f"--variant {v!r}: want NAME=ARGS")
        variants.append((name, args.split()))
    clocks = [c.strip() for c in a.clocks.split(",") if c.strip()]
    print(f"# {platform.node()} {platform.processor() or platform.machine()} cores={os.cpu_count()} "
          f"python={platform.python_version()} mission={a.mission} t_end={a.t_end} load={os.getloadavg()[0]:.1f}")
    res: dict[tuple[str, str], list[dict[str, float]]] = {}
    for r in range(a.repeats):
        for c in clocks:
            for name, args in variants:
                row = run_once(a.mission, c, a.t_end, a.speedup, [*a.extra, *args])
                res.setdefault((c, name), []).append(row)
                print(f"run {r + 1} {c:9s} {name:10s} " + " ".join(f"{k}={v:.3g}" for k, v in row.items()), flush=True)
    keys = ("wall_s", "total_s", "tree_cpu_s", "sim_cpu_s", "gcs_cpu_s", "controllers_cpu_s")
    for c in clocks:
        base = variants[0][0]
        for name, _ in variants:
            rows = res[(c, name)]
            parts = []
            for k in keys:
                vals = [x[k] for x in rows]
                ratio = statistics.median(vals) / statistics.median([x[k] for x in res[(c, base)]])
                parts.append(f"{k} fastest {min(vals):.1f} median {statistics.median(vals):.1f}"
                             + (f" ({ratio:.2f}x {base})" if name != base else ""))
            print(f"{c} {name}: " + "; ".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
