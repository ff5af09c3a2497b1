"""CPU seconds per process kind of one ``fwswarm run``, and when its start-up steps happened.

Runs ``fwswarm run MISSION --t-end T --no-dashboard --no-figures`` from a checkout (its ``.venv/bin/python``),
reads ``/proc/PID/stat`` of every process of its tree every 20 ms (the last reading of a process that exited
counts: up to 20 ms of its CPU may be missed) and sums utime + stime per kind (``run``, ``vehicles``, ``gcs``,
``controller``). From the station's log (its lines carry wall-clock stamps): when the station started, every
vehicle was identified, tick 0 was sent and frame 1 was closed (frame 0 answered by every controller and
stepped: the flight runs), all in seconds from the command's start.

Example::

    python benchmarks/startup_cpu.py missions/paper-b-obstacles.yaml --tree /work/base --rounds 3
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")
KINDS = ("run", "vehicles", "gcs", "controller")


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", "rb") as f:
                s = f.read().decode(errors="replace")
        except OSError:
            continue
        ppid = int(s[s.rindex(")") + 2:].split()[1])
        kids.setdefault(ppid, []).append(int(d))
    return kids


def _cpu(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            s = f.read().decode(errors="replace")
    except OSError:
        return None
    fields = s[s.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _kind(pid: int) -> str:
    try:
        # (split on blanks too: a controller forked by the station shows its command line as one string)
        words = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").replace("\0", " ").split()
    except OSError:
        return "?"
    for w in words:
        if w in KINDS:
            return w
    return "?"


def _stamp(log: str, pattern: str) -> float | None:
    for line in log.splitlines():
        if re.search(pattern, line):
            t = datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
            return t.timestamp()
    return None


def run_once(tree: Path, mission: str, t_end: float, nice: int) -> dict[str, float]:
    py = tree / ".venv" / "bin" / "python"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        module = "gcs.cli.main" if (tree / "gcs" / "cli" / "main.py").exists() else "gcs.cli"  # (older trees)
        cmd = ["nice", "-n", str(nice), str(py), "-m", module, "run", str(Path(mission).resolve()),
               "--t-end", str(t_end), "--no-dashboard", "--no-figures", "--out", str(out)]
        t0 = time.time()
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # (as ./fw: bytecode kept)
        proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        last: dict[int, tuple[str, float]] = {}
        while proc.poll() is None:
            kids = _children()
            todo, seen = [proc.pid], []
            while todo:
                p = todo.pop()
                seen.append(p)
                todo += kids.get(p, [])
            for p in seen:
                c = _cpu(p)
                if c is not None:
                    kind = _kind(p)  # (each time: a child's first reading may precede its exec, an exiting one has none)
                    last[p] = (kind if kind != "?" or p not in last else last[p][0], c)
            time.sleep(0.02)
        total = time.time() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.read()[-2000:]}")
        log = (out / "logs" / "gcs.log").read_text(errors="replace")
    row: dict[str, float] = {"wall_s": total}
    for k in KINDS:
        row[f"cpu_{k}"] = sum(c for kind, c in last.values() if kind == k)
    for name, pat in (("gcs_start", r"ground station: mission"), ("identified", r"every vehicle identified"),
                      ("tick0", r"tick 0 sent"), ("frame1", r"frame 1 closed")):
        ts = _stamp(log, pat)
        row[name] = ts - t0 if ts is not None else float("nan")
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--tree", action="append", default=None, help="checkout(s) to run (default: this one)")
    ap.add_argument("--nice", type=int, default=10)
    a = ap.parse_args()
    trees = [Path(t).resolve() for t in (a.tree or [str(ROOT)])]
    print(f"# load={os.getloadavg()} mission={a.mission} t_end={a.t_end}", flush=True)
    res: dict[Path, list[dict[str, float]]] = {t: [] for t in trees}
    for r in range(a.rounds):
        for t in (trees if r % 2 == 0 else trees[::-1]):
            try:
                row = run_once(t, a.mission, a.t_end, a.nice)
            except RuntimeError as exc:  # a failed run is reported, and left out of the summary
                print(f"round {r + 1} {t}: FAILED: {str(exc)[-300:]}", flush=True)
                continue
            res[t].append(row)
            print(f"round {r + 1} {t}: " + " ".join(f"{k}={v:.2f}" for k, v in row.items())
                  + f" load={os.getloadavg()[0]:.1f}", flush=True)
    for t, rows in res.items():
        if not rows:
            continue
        print(f"{t}: " + " ".join(f"{k} min {min(x[k] for x in rows):.2f} med {statistics.median(x[k] for x in rows):.2f}"
                                  for k in rows[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
