"""Where the time of ``fwswarm run`` goes, per process kind (vehicle simulator, ground station, controller host).

Two tools, each over the whole process tree of one ``fwswarm run MISSION --no-dashboard --no-figures``:

* ``--tool py-spy`` (``pip install py-spy``, in the dev extra): samples every process (``py-spy record
  --subprocesses --format raw``) and prints, per process kind, the functions with the most samples of their
  own ("self") and the call sites that hold the most samples below them ("incl"). Samples of waiting in
  ``select``/``epoll`` are counted as py-spy sees them (py-spy leaves out idle threads by default, so what is
  left is time the process was runnable or in a system call).
* ``--tool strace`` (``strace -c -f``): system calls of the whole tree, counted and timed, and per frame
  (divided by the frames flown: ``t_end x rate``).

The run's own ``metrics.json`` gives the per-process CPU seconds and messages; the summary prints them beside the
profile, with bytes per second per link from the tlogs' sizes.

Example::

    python benchmarks/profile_run.py missions/paper-b-obstacles.yaml --t-end 30 --tool py-spy
    python benchmarks/profile_run.py missions/paper-b-obstacles.yaml --t-end 30 --tool strace
    python benchmarks/profile_run.py --summarise /tmp/profile.txt        # an existing py-spy raw file
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KINDS = ("vehicles", "controller", "gcs", "run")


def process_kind(frame: str) -> str:
    """``vehicles`` / ``controller`` / ``gcs`` / ``run`` from py-spy's ``process PID:"command line"`` frame."""
    for k in KINDS:
        if f" {k} " in frame:
            return k
    return frame[:40]


def summarise_pyspy(path: Path, top: int = 15) -> str:
    """Top self and inclusive costs per process kind of a py-spy ``--format raw`` file (collapsed stacks)."""
    total: collections.Counter[str] = collections.Counter()
    own: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    incl: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for line in path.read_text(errors="replace").splitlines():
        stack, _, n_s = line.rstrip().rpartition(" ")
        if not stack or not n_s.isdigit():
            continue
        n = int(n_s)
        frames = stack.split(";")
        procs = [i for i, f in enumerate(frames) if f.startswith("process ")]
        if not procs:
            continue
        kind = process_kind(frames[procs[-1]])
        frames = frames[procs[-1] + 1:]
        total[kind] += n
        if frames:
            own[kind][frames[-1]] += n
        for f in set(frames):
            incl[kind][f] += n
    out = []
    for kind, n in total.most_common():
        out.append(f"== {kind}: {n} samples")
        for f, c in own[kind].most_common(top):
            out.append(f"  self {100.0 * c / n:5.1f} %  {f[:150]}")
        skip = re.compile(r"<frozen|runpy|gcs/cli/main.py|^<module>")
        shown = 0
        for f, c in incl[kind].most_common():
            if skip.search(f):
                continue
            out.append(f"  incl {100.0 * c / n:5.1f} %  {f[:150]}")
            shown += 1
            if shown >= top:
                break
    return "\n".join(out)


def _metrics_summary(out: Path, frames: int) -> str:
    m = json.loads((out / "metrics.json").read_text())
    p = m["process"]
    wall = float(m["wall_time_s"])
    lines = [f"flight wall {wall:.1f} s for {m['sim_time_s']} sim s ({frames} frames); ground station CPU "
             f"{p['gcs']['cpu_s']:.1f} s, controllers CPU {p['controllers']['cpu_s']:.1f} s "
             f"({p['controllers']['processes']} processes)",
             f"station messages in {p['gcs']['messages_in']} ({p['gcs']['messages_in'] / frames:.0f} per frame), "
             f"out {p['gcs']['messages_out']} ({p['gcs']['messages_out'] / frames:.0f} per frame)"]
    tl = out / "tlog"
    if tl.is_dir():
        net = sorted(tl.glob("net-*.tlog"))
        ctl = tl / "controllers.tlog"
        nb = sum(f.stat().st_size for f in net)
        lines.append(f"tlogs: {len(net)} networks {nb / 1e6:.1f} MB ({nb / float(m['sim_time_s']) / 1e3:.0f} kB per "
                     f"sim s, station <-> vehicles incl. 8-byte tlog stamps), controllers.tlog "
                     f"{(ctl.stat().st_size if ctl.exists() else 0) / 1e6:.1f} MB")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mission", nargs="?")
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--tool", choices=("py-spy", "strace"), default="py-spy")
    ap.add_argument("--rate", type=int, default=50, help="py-spy samples per second")
    ap.add_argument("--keep", default=None, help="write the raw profile / strace output here")
    ap.add_argument("--summarise", default=None, help="only summarise this py-spy raw file")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("extra", nargs="*", help="more fwswarm run arguments (after --)")
    a = ap.parse_args()
    if a.summarise:
        print(summarise_pyspy(Path(a.summarise), a.top))
        return 0
    if not a.mission:
        ap.error("a mission is needed")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        raw = Path(a.keep) if a.keep else Path(tmp) / "profile.txt"
        run = [sys.executable, "-m", "gcs.cli.main", "run", a.mission, "--t-end", str(a.t_end), "--no-dashboard",
               "--no-figures", "--out", str(out), *a.extra]
        if a.tool == "py-spy":
            exe = shutil.which("py-spy") or str(Path(sys.executable).parent / "py-spy")
            cmd = [exe, "record", "--subprocesses", "--rate", str(a.rate), "--format", "raw", "-o", str(raw), "--",
                   *run]
        else:
            cmd = ["strace", "-c", "-f", "-o", str(raw), *run]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not (out / "metrics.json").exists():
            sys.stderr.write(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}\n")
            return 1
        rate = 20.0
        try:
            import yaml

            rate = 1.0 / float(yaml.safe_load((out / "mission.yaml").read_text())["time"]["control_period"])
        except (OSError, KeyError, TypeError, ValueError):
            pass
        frames = int(round(a.t_end * rate))
        print(f"# {' '.join(run)}\n# whole command {wall:.1f} s under {a.tool}")
        print(_metrics_summary(out, frames))
        if a.tool == "py-spy":
            print(summarise_pyspy(raw, a.top))
        else:
            text = raw.read_text()
            print(text)
            for line in text.splitlines():
                parts = line.split()
                if len(parts) >= 5 and parts[-1] in ("sendto", "recvfrom", "epoll_wait", "poll", "select",
                                                     "write", "pselect6"):
                    calls = int(parts[3])
                    print(f"{parts[-1]}: {calls / frames:.0f} per frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
