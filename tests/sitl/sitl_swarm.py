"""Real ArduPlane SITL instances for the ``sitl`` tests and the measurement of ``docs/scale.md``.

SITL listens on every interface, so everything -- the instances and the ground side with them -- runs in a network
namespace of its own with only loopback up (``ip netns add``; needs root). The instances are started with the lines
``fwswarm sitl-lines`` prints (the ``arduplane`` binary line: home, ``--sysid``, the parameter file it writes),
the binary and ArduPilot's ``plane.parm`` taken from the environment:

* ``FWSWARM_SITL_BINARY``: the ``arduplane`` SITL binary (required; the tests are skipped without it);
* ``FWSWARM_SITL_DEFAULTS``: ArduPilot's ``Tools/autotest/models/plane.parm`` (default: found from the binary's
  ``build/sitl/bin`` folder).

Each instance runs in a fresh working folder (its own ``eeprom.bin``: ArduPlane persists stream rates set by a
ground station). CPU time of every process is read from ``/proc/PID/stat``.

Run as a script, it flies a mission against N instances and writes ``sitl_cpu.json`` beside the run's outputs::

    python tests/sitl/sitl_swarm.py missions/arduplane-field.yaml --start ground --out runs/sitl36 [--skip 7]
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
_TICK = os.sysconf("SC_CLK_TCK")


def sitl_binary() -> Path | None:
    """The SITL binary named by ``FWSWARM_SITL_BINARY`` (None when unset or not an executable file)."""
    name = os.environ.get("FWSWARM_SITL_BINARY")
    if not name:
        return None
    p = Path(name)
    return p if p.is_file() and os.access(p, os.X_OK) else None


def plane_defaults(binary: Path) -> Path:
    """ArduPilot's plane.parm: ``FWSWARM_SITL_DEFAULTS``, or ``Tools/autotest/models/plane.parm`` of the binary's tree."""
    env = os.environ.get("FWSWARM_SITL_DEFAULTS")
    if env:
        return Path(env)
    return binary.resolve().parents[3] / "Tools" / "autotest" / "models" / "plane.parm"


def cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` (s); NaN when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / _TICK


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc/*/stat ppid)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


@dataclass
class Netns:
    """A network namespace with only loopback up (created on enter, deleted on exit)."""

    name: str = field(default_factory=lambda: f"fwsitl{os.getpid()}")

    def __enter__(self) -> Netns:
        subprocess.run(["ip", "netns", "add", self.name], check=True, capture_output=True)
        subprocess.run(["ip", "netns", "exec", self.name, "ip", "link", "set", "lo", "up"], check=True,
                       capture_output=True)
        return self

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["ip", "netns", "delete", self.name], capture_output=True)

    def cmd(self, argv: list[str]) -> list[str]:
        """``argv`` run inside the namespace."""
        return ["ip", "netns", "exec", self.name, *argv]

    def links(self) -> list[str]:
        """The namespace's network interfaces (only ``lo``)."""
        out = subprocess.run(self.cmd(["ip", "-o", "link"]), capture_output=True, text=True, check=True).stdout
        return [ln.split(":")[1].strip() for ln in out.splitlines() if ln.strip()]


def sitl_lines_for(mission: Path, work: Path) -> tuple[list[list[str]], str, Path]:
    """``fwswarm sitl-lines MISSION``: the argv of every instance's ``arduplane`` line, the ``fwswarm gcs`` line and
    the parameter file it wrote (in ``work``)."""
    parm = work / "fwswarm-sitl.parm"
    out = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sitl-lines", str(mission), "--param-file", str(parm)],
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout.splitlines()
    starts = [shlex.split(ln) for ln in out if ln.startswith("arduplane ")]
    gcs = next(ln for ln in out if ln.startswith("fwswarm gcs "))
    return starts, gcs, parm


class SitlSwarm:
    """N ArduPlane SITL instances in ``ns``, started with the ``sitl-lines`` argv (``skip``: instances not started).

    Args:
        binary: the SITL binary; defaults: plane.parm.
        starts: argv of each instance (``arduplane ...`` as printed).
        work: a folder for the instances' working folders and logs.
        ns: the network namespace.
        skip: instance indices not started (a vehicle that never answers).
    """

    def __init__(self, binary: Path, defaults: Path, starts: list[list[str]], work: Path, ns: Netns,
                 skip: frozenset[int] = frozenset()) -> None:
        self.procs: dict[int, subprocess.Popen[bytes]] = {}
        self.cpu0: dict[int, float] = {}
        for i, argv in enumerate(starts):
            if i in skip:
                continue
            d = work / f"sitl-{i:02d}"
            d.mkdir(parents=True, exist_ok=True)
            a = [str(binary), *argv[1:]]
            k = a.index("--defaults") + 1
            a[k] = a[k].replace("plane.parm", str(defaults), 1)
            with open(d / "sitl.log", "wb") as log:
                self.procs[i] = subprocess.Popen(ns.cmd(a), cwd=d, stdout=log, stderr=subprocess.STDOUT,
                                                 stdin=subprocess.DEVNULL, start_new_session=True)

    def pids(self) -> dict[int, int]:
        """Instance -> pid of the arduplane process (below ``ip netns exec``, which execs it: the same pid)."""
        return {i: p.pid for i, p in self.procs.items()}

    def cpu(self) -> dict[int, float]:
        """CPU seconds of every instance so far."""
        return {i: cpu_seconds(pid) for i, pid in self.pids().items()}

    def alive(self) -> list[int]:
        """Instances still running."""
        return [i for i, p in self.procs.items() if p.poll() is None]

    def stop(self) -> None:
        """SIGTERM every instance, SIGKILL what is left after 5 s."""
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        end = time.monotonic() + 5.0
        for p in self.procs.values():
            try:
                p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


_DRAIN = """
import json, socket, sys, time
ports, secs = json.loads(sys.argv[1]), float(sys.argv[2])
socks = []
for p in ports:
    for _ in range(200):
        try:
            socks.append(socket.create_connection(("127.0.0.1", p), timeout=1.0)); break
        except OSError:
            time.sleep(0.1)
for s in socks:
    s.setblocking(False)
got, end = [0] * len(socks), time.monotonic() + secs
while time.monotonic() < end:
    time.sleep(0.05)
    for k, s in enumerate(socks):
        try:
            while True:
                b = s.recv(65536)
                if not b:
                    break
                got[k] += b.count(bytes([0xFD]))
        except BlockingIOError:
            pass
print(json.dumps({"connected": len(socks), "frames_per_s": [g / secs for g in got]}))
"""


def default_streams_phase(ns: Netns, swarm: SitlSwarm, ports: list[int], secs: float) -> dict[str, Any]:
    """Connect a client that only reads to every port (SERIAL0 and SERIAL1 of every instance) for ``secs`` s: the
    instances stream their defaults. Returns the instances' CPU share over it (of one core, per instance) and the
    frames per second each port sent (MAVLink 2 start bytes counted: an upper bound)."""
    c0, t0 = swarm.cpu(), time.monotonic()
    out = subprocess.run(ns.cmd([sys.executable, "-c", _DRAIN, json.dumps(ports), str(secs)]), capture_output=True,
                         text=True, timeout=secs + 120)
    c1, t1 = swarm.cpu(), time.monotonic()
    res: dict[str, Any] = json.loads(out.stdout) if out.returncode == 0 else {"error": out.stderr[-500:]}
    res["sitl_cpu_share"] = sum(c1[i] - c0[i] for i in c1) / (t1 - t0) / max(1, len(c1))
    return res


def mission_copy(src: Path, work: Path, **changes: Any) -> Path:
    """``src`` with ``mavlink.*`` / ``time.t_end`` changes, written to ``work`` (``t_end`` in the pinned times when the
    mission is scaled)."""
    data = yaml.safe_load(src.read_text(encoding="utf-8"))
    t_end = changes.pop("t_end", None)
    data.setdefault("mavlink", {}).update(changes)
    if t_end is not None:
        if "scale" in data and "time" in data["scale"].get("pinned", {}):
            data["scale"]["pinned"]["time"]["t_end"] = float(t_end)
        else:
            data.setdefault("time", {})["t_end"] = float(t_end)
    out = work / src.name
    out.write_text(yaml.safe_dump(data))
    return out


def fly(mission: Path, work: Path, *, skip: frozenset[int] = frozenset(), settle_s: float = 20.0,
        timeout_s: float = 1800.0, extra: list[str] | None = None, default_streams_s: float = 0.0) -> dict[str, Any]:
    """Fly ``mission`` against real SITL instances in a namespace of its own; returns what was measured:
    ``returncode``, ``out`` (the run's folder), ``stderr`` tail, CPU seconds of every instance (before the ground
    side connected, during the run) and of the ground side (station + controllers), wall times, load average."""
    binary = sitl_binary()
    if binary is None:
        raise RuntimeError("FWSWARM_SITL_BINARY does not name the arduplane SITL binary")
    defaults = plane_defaults(binary)
    starts, gcs_line, _ = sitl_lines_for(mission, work)
    out = work / "out"
    if out.exists():
        shutil.rmtree(out)
    res: dict[str, Any] = {"instances": len(starts) - len(skip), "skipped": sorted(skip),
                           "loadavg_before": os.getloadavg()}
    with Netns() as ns:
        res["netns_links"] = ns.links()
        swarm = SitlSwarm(binary, defaults, starts, work, ns, skip)
        try:
            t0 = time.monotonic()
            time.sleep(settle_s)  # the instances boot with nobody connected: their idle CPU
            idle = swarm.cpu()
            res["sitl_cpu_share_idle"] = sum(idle.values()) / (time.monotonic() - t0) / max(1, len(idle))
            if default_streams_s > 0:  # before fwswarm sets the streams: what the instances send by default
                ports = [int(a[a.index("--instance") + 1]) * 10 + 5760 + off for i, a in enumerate(starts)
                         if i not in skip for off in (0, 2)]
                res["default_streams"] = default_streams_phase(ns, swarm, ports, default_streams_s)
            idle = swarm.cpu()
            t1 = time.monotonic()
            res["sitl_alive_at_start"] = swarm.alive()
            argv = shlex.split(gcs_line)[2:]  # MISSION --vehicles ...
            cmd = ns.cmd([sys.executable, "-m", "gcs.cli.main", "gcs", *argv, "--no-dashboard", "--no-figures",
                          "--out", str(out), *(extra or [])])
            with open(work / "gcs.stdout", "wb") as so, open(work / "gcs.stderr", "wb") as se:
                gcs = subprocess.Popen(cmd, cwd=ROOT, stdout=so, stderr=se, stdin=subprocess.DEVNULL)
                try:
                    code = gcs.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    gcs.terminate()
                    code = gcs.wait(30)
            t2 = time.monotonic()
            during = swarm.cpu()
            res["sitl_alive_at_end"] = swarm.alive()
        finally:
            swarm.stop()
    res.update(returncode=code, out=str(out), loadavg_after=os.getloadavg(),
               stderr_tail=(work / "gcs.stderr").read_text(errors="replace").splitlines()[-5:],
               idle_s=t1 - t0, run_s=t2 - t1,
               sitl_cpu_idle_s={i: idle[i] for i in idle}, sitl_cpu_run_s={i: during[i] - idle[i] for i in during})
    n = max(1, len(during))
    res["sitl_cpu_share_run"] = sum(during[i] - idle[i] for i in during) / (t2 - t1) / n
    m = out / "metrics.json"
    if m.exists():
        proc = json.loads(m.read_text()).get("process", {})
        res["gcs_cpu_s"] = proc.get("gcs", {}).get("cpu_s")
        res["controllers_cpu_s"] = proc.get("controllers", {}).get("cpu_s")
    return res


def formation_error(out: Path, times: tuple[float, ...]) -> dict[str, tuple[float, float, int]]:
    """Formation error (m: distance of each aircraft alive to q^r(t) + its slot) at the logged times nearest
    ``times``: t -> (mean, max, aircraft counted), from the station's trajectory."""
    import numpy as np

    from gcs.report.outputs import load_trajectory

    tr = load_trajectory(out / "trajectory.npz")
    res: dict[str, tuple[float, float, int]] = {}
    if tr.t.size == 0:
        return res
    alive = tr.f("alive") > 0.5
    for t in times:
        k = int(np.argmin(np.abs(tr.t - t)))
        target = tr.qr[k][None, :] + tr.slot
        err = np.hypot(*(tr.pos[k] - target).T)
        ok = alive[k] & np.isfinite(err)
        res[f"{tr.t[k]:.1f}"] = (float(err[ok].mean()), float(err[ok].max()), int(ok.sum())) if ok.any() else (
            float("nan"), float("nan"), 0)
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission")
    p.add_argument("--out", required=True, help="work folder (instances, logs, the run's outputs in out/)")
    p.add_argument("--start", default=None, help="mavlink.start of the copy flown (e.g. ground)")
    p.add_argument("--t-end", type=float, default=None)
    p.add_argument("--bringup-timeout", type=float, default=None)
    p.add_argument("--skip", type=int, action="append", default=[], help="an instance not started")
    p.add_argument("--timeout", type=float, default=1800.0, help="wall seconds before fwswarm gcs is stopped")
    p.add_argument("--default-streams", type=float, default=0.0, metavar="S",
                   help="first read every instance's default streams for S s (CPU and frames/s before fwswarm's "
                        "stream configuration)")
    a = p.parse_args(argv)
    work = Path(a.out).resolve()
    work.mkdir(parents=True, exist_ok=True)
    changes: dict[str, Any] = {}
    if a.start:
        changes["start"] = a.start
    if a.t_end is not None:
        changes["t_end"] = a.t_end
    if a.bringup_timeout is not None:
        changes["bringup_timeout"] = a.bringup_timeout
    mission = mission_copy(Path(a.mission), work, **changes)
    res = fly(mission, work, skip=frozenset(a.skip), default_streams_s=a.default_streams, timeout_s=a.timeout)
    out = Path(res["out"])
    if (out / "trajectory.npz").exists():
        res["formation_error_m"] = formation_error(out, (0.0, 10.0, 30.0, 60.0, 120.0, 180.0, 240.0, 300.0))
    (work / "sitl_cpu.json").write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if not k.startswith("sitl_cpu_") or k.startswith("sitl_cpu_share")},
                     indent=1))
    return int(res["returncode"])


if __name__ == "__main__":
    sys.exit(main())
