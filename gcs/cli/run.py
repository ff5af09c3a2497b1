"""``fwswarm run MISSION``: fly a mission over MAVLink -- simulated autopilots, group-controller processes
and the ground station with its dashboard, all on loopback, started and stopped here.

Processes: ``fwswarm vehicles --mission`` (every aircraft a MAVLink 2 UDP endpoint), then ``fwswarm gcs``
against them, which starts the ``fwswarm controller`` processes. Outputs in ``--out`` (default: a new folder
for each run, ``runs/<mission>-<method>-mavlink-seed<N>-<YYYYMMDD-HHMMSS>``; an ``--out`` that already holds
files is refused before anything starts, unless ``--force``): ``metrics.json`` (``fwswarm sim``'s keys plus ``transport``,
per-process CPU and message counts), ``trajectory.npz``, ``events.jsonl``, ``sim_truth.json`` (the
simulator's ground truth: collisions, breakdowns), ``tlog/`` (``--tlog``: see ``fwswarm gcs``), ``logs/`` (every
process's log) and the figures.

Exit status: 0 the mission ran to its end; 1 a process failed (which one and how is printed, with its
last log lines); 2 invalid input (nothing started); 130 interrupted (Ctrl-C stops everything within 2 s).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

TAKEOFF_ALLOWANCE = 600.0
"""Simulated seconds the vehicle simulator runs beyond ``t_end`` with ``mavlink.start: ground`` (the bring-up and
take-off happen before the formation's t = 0; the run still ends when the ground station does)."""

PORTS_TIMEOUT_S = 900.0
"""Wall seconds ``fwswarm run`` waits for the vehicle simulator's ports while the simulator runs: its start includes
loading its compiled kernels, and the first run after an install compiles them (measured 116 s and more on a
2-core machine beside a test suite; 120 s was the limit once and the run failed with an unclear message)."""

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm run``."""
    from gcs.cli.sim import add_flight_arguments
    from gcs.station.args import add_station_arguments

    p = subparsers.add_parser("run", help="fly a mission over MAVLink: vehicles, controllers, ground station",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_station_arguments(p)
    add_flight_arguments(p)
    p.add_argument("--base-port", type=int, default=0,
                   help="first UDP port of the vehicles (default 0: ports chosen by the system)")
    p.add_argument("--endpoints", choices=("aircraft", "network"), default=None,
                   help="network: one UDP port per group's network, its aircraft told apart by system id "
                        "(udpout:HOST:PORT#SYSID), one datagram per network and frame each way (default); aircraft: "
                        "every simulated aircraft on its own UDP port, as separate SITL instances (the default with "
                        "--profile arduplane-sitl); the flight is the same either way")
    p.add_argument("--profile", choices=("fwswarm", "arduplane", "arduplane-sitl"), default=None,
                   help="autopilot profile of the simulated vehicles (arduplane: only ArduPlane's guided commands; "
                        "arduplane-sitl: also as separate ArduPlane SITL instances behave, docs/scale.md; "
                        "default: the mission's mavlink.profile, else fwswarm)")
    p.set_defaults(func=run)


def _tail(path: Path, lines: int = 5) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def _how(code: int) -> str:
    return f"exit status {code}" if code >= 0 else f"killed by {signal.Signals(-code).name}"


def run(args: argparse.Namespace) -> int:
    """``fwswarm run``: returns the exit status."""
    from gcs.cli.sim import load_for_cli
    from gcs.report.outdir import claim_output_dir, run_stem

    m = load_for_cli(args.mission, args.method, args.seed, t_end=args.t_end, mavlink=True)
    if m is None:
        return 2
    args.clock = args.clock or m.mavlink_clock
    args.profile = args.profile or m.mavlink_profile
    args.endpoints = args.endpoints or ("aircraft" if args.profile == "arduplane-sitl" else "network")
    if m.mavlink_start == "ground" and args.clock != "realtime":
        sys.stderr.write(f"fwswarm run: {m.source}: mavlink.start: ground needs --clock realtime (the take-off runs "
                         "before the formation's t = 0, on the autopilots' own clocks)\n")
        return 2
    if args.profile == "arduplane-sitl" and args.clock != "realtime":
        sys.stderr.write("fwswarm run: --profile arduplane-sitl needs --clock realtime (each vehicle has its own boot "
                         "clock, as SITL instances; the lockstep frames need one clock)\n")
        return 2
    if args.speedup <= 0 or not math.isfinite(args.speedup):
        sys.stderr.write(f"fwswarm run: --speedup must be a positive number, got {args.speedup}\n")
        return 2
    claimed, why = claim_output_dir(args.out, args.force, run_stem(m, "mavlink"), subdir="logs")
    if claimed is None:
        sys.stderr.write(f"fwswarm run: {why}\n")
        return 2
    out = claimed
    vlog = out / "logs" / "vehicles.log"
    glog = out / "logs" / "gcs.log"
    # the simulator's and the station's interpreters start now, and import and load their kernels while this
    # process writes the mission and the simulator opens its ports (gcs.cli.prestart); their command lines follow
    base = [sys.executable, "-m", "gcs.cli.main"]
    verbose = ["-" + "v" * args.verbose] if getattr(args, "verbose", 0) else []
    pre: dict[str, subprocess.Popen[bytes]] = {}
    try:
        return _run(args, m, out, vlog, glog, base, verbose, pre)
    finally:
        for p in pre.values():  # never given their command line (a failure before): nothing to wait for
            if p.poll() is None:
                p.terminate()
            p.wait()


def _prestart(pre: dict[str, subprocess.Popen[bytes]], kind: str, mission: str, base: list[str], log: Path,
              **popen: Any) -> None:
    from gcs.cli.prestart import start

    with open(log, "wb") as lf:
        pre[kind] = start(kind, mission, base, stderr=lf, **popen)


def _launch(pre: dict[str, subprocess.Popen[bytes]], kind: str, base: list[str], argv: list[str], log: Path,
            **popen: Any) -> subprocess.Popen[bytes]:
    """The process of ``fwswarm ARGV``: the prestarted one of ``kind`` given its command line, or (it is gone) a new
    one."""
    from gcs.cli.prestart import hand_over

    p = pre.pop(kind, None)
    if p is not None and hand_over(p, argv):
        return p
    if p is not None:
        p.wait()
    with open(log, "ab") as lf:
        return subprocess.Popen([*base, *argv], stderr=lf, stdin=subprocess.DEVNULL, **popen)


def _run(args: argparse.Namespace, m: Any, out: Path, vlog: Path, glog: Path, base: list[str], verbose: list[str],
         pre: dict[str, subprocess.Popen[bytes]]) -> int:
    from gcs.cli.sim import mission_data_as_flown

    _prestart(pre, "vehicles", args.mission, base, vlog, stdout=subprocess.DEVNULL)
    _prestart(pre, "gcs", args.mission, base, glog)
    rate = float(args.rate) if args.rate else 1.0 / m.time.control_period
    ports_file = out / "logs" / "vehicle-ports.json"
    if ports_file.exists():
        ports_file.unlink()
    t_end = float(m.time.t_end)  # --t-end applied by load_for_cli
    # the mission as flown (seed, method, t_end applied) for every child
    mission_file = out / "mission.yaml"
    _write_mission(args.mission, mission_file, m.seed, m.method, t_end, mission_data_as_flown)
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError

    try:
        n_start = load_mission(mission_file).n_base  # frame 0 waits for these (not for the late groups)
    except MissionError as exc:
        sys.stderr.write(f"fwswarm run: {exc}\n")
        return 2
    # a ground start takes off before the formation's t = 0: the simulator's clock runs from the start (the
    # take-off needs it; nothing sends setpoints before t = 0 to hold frame 0 for) and that much longer
    duration = t_end + 2.0 / rate + (TAKEOFF_ALLOWANCE if m.mavlink_start == "ground" else 0.0)
    if m.mavlink_start == "ground":
        n_start = 0
    vcmd = [*verbose, "vehicles", "--mission", str(mission_file), "--rate", f"{rate:g}", "--clock", args.clock,
            "--speedup", f"{args.speedup:g}", "--base-port", str(args.base_port), "--wait-controllers",
            str(n_start), "--start-timeout", "600", "--lockstep-timeout", "5", "--duration", f"{duration:.6f}",
            "--ports-file", str(ports_file), "--truth", str(out / "sim_truth.json"), "--profile", args.profile,
            "--endpoints", args.endpoints]
    procs: dict[str, subprocess.Popen[bytes]] = {}
    interrupted = {"flag": False}

    def on_sigint(signum: int, _frame: Any) -> None:
        interrupted["flag"] = True

    old = signal.signal(signal.SIGINT, on_sigint)
    old_term = signal.signal(signal.SIGTERM, on_sigint)
    code = 1
    try:
        procs["vehicles"] = _launch(pre, "vehicles", base, vcmd, vlog, stdout=subprocess.DEVNULL)
        ports = _wait_ports(ports_file, procs["vehicles"], interrupted, say=_starting_lines(m.n_uav))
        if ports is None:
            if interrupted["flag"]:
                return 130
            p = procs["vehicles"]
            status = p.poll()
            why = (_how(status) if status is not None else
                   f"no ports opened within {PORTS_TIMEOUT_S:g} s, stopped; a first run compiles its kernels, which on "
                   "a loaded machine can take minutes")
            sys.stderr.write(f"fwswarm run: the vehicle simulator failed to start ({why}):\n{_tail(vlog)}\n")
            return 1
        links = vehicle_links(ports, _read_sysids(ports_file) if args.endpoints == "network" else None)
        gcmd = [*verbose, "gcs", str(mission_file), "--clock", args.clock, "--rate", f"{rate:g}", "--out", str(out),
                "--speedup", f"{args.speedup:g}", "--force",  # --force: the folder is this run's (logs/, mission.yaml)
                "--vehicles", *links]
        for flag, val in (("--groups-per-process", args.groups_per_process), ("--adapter", args.adapter),
                          ("--tlog", args.tlog)):
            if val is not None:
                gcmd += [flag, str(val)]
        for flag in ("no_dashboard", "no_figures"):
            if getattr(args, flag):
                gcmd.append("--" + flag.replace("_", "-"))
        procs["gcs"] = _launch(pre, "gcs", base, gcmd, glog)
        code = _supervise(procs, vlog, glog, interrupted)
        return code
    finally:
        _stop_all(procs, 1.8 if interrupted["flag"] else 5.0, settle=1.8 if interrupted["flag"] else 15.0)
        signal.signal(signal.SIGINT, old)
        signal.signal(signal.SIGTERM, old_term)
        if interrupted["flag"]:
            sys.stderr.write(f"fwswarm run: interrupted; logs and partial outputs in {out}\n")


def _write_mission(src: str, dst: Path, seed: int, method: str, t_end: float, as_flown: Any) -> None:
    """The mission as flown: seed, method and t_end applied (``as_flown``: :func:`gcs.cli.sim.mission_data_as_flown`,
    which also leaves out the groups of ``join`` that would take off at or after the end of the run)."""
    import yaml

    data = as_flown(yaml.safe_load(Path(src).read_text(encoding="utf-8")), t_end)
    data["seed"] = seed
    data["method"] = method
    dst.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")



def jit_cache_cold() -> bool:
    """True when the compiled-kernel cache (``NUMBA_CACHE_DIR``, set by the CLI) holds none of this install's
    vehicle-model kernels yet: the first run after an install or an edit of the compiled code compiles them (a
    minute or more on 2 cores). Numba keeps a source directory's kernels in ``<dir name>_<sha1 of its path>``."""
    import hashlib
    import os

    import vehicle_sim

    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d:
        return False
    src = os.path.dirname(os.path.abspath(vehicle_sim.__file__))
    sub = Path(d) / f"{os.path.basename(src)}_{hashlib.sha1(src.encode()).hexdigest()}"
    try:
        return not any(sub.glob("*.nbi"))
    except OSError:
        return False


def _starting_lines(n: int) -> Any:
    """A function of the elapsed wall seconds that returns the line saying what the run waits for while the
    vehicle simulator starts (its kernels compile or load before it opens its ports)."""
    cold = jit_cache_cold()
    what = ("compiling kernels (first run after an install or a code change; a minute or more, once)" if cold
            else "loading compiled kernels")

    def line(elapsed: float) -> str:
        return f"fwswarm run: starting the vehicle simulator ({n} aircraft): {what}; {elapsed:.0f} s"

    return line


def vehicle_links(ports: list[int], sysids: list[int] | None = None, host: str = "127.0.0.1") -> list[str]:
    """The ground station's ``--vehicles`` for the simulator's per-aircraft ``ports`` (aircraft order): one range
    where they are consecutive; with ``sysids`` (vehicles sharing a port, told apart by system id) one
    ``udpout:HOST:PORT#S1-S2`` per run of consecutive system ids on one port."""
    if sysids is None:
        if ports == list(range(ports[0], ports[0] + len(ports))):
            return [f"udpout:{host}:{ports[0]}-{ports[-1]}"]
        return [f"udpout:{host}:{p}" for p in ports]
    out: list[str] = []
    k = 0
    while k < len(ports):
        j = k
        while j + 1 < len(ports) and ports[j + 1] == ports[k] and sysids[j + 1] == sysids[j] + 1:
            j += 1
        out.append(f"udpout:{host}:{ports[k]}#{sysids[k]}" + (f"-{sysids[j]}" if j > k else ""))
        k = j + 1
    return out


def _read_sysids(path: Path) -> list[int]:
    return [int(s) for s in json.loads(path.read_text())["sysid"]]


def _wait_ports(path: Path, proc: subprocess.Popen[bytes], interrupted: dict[str, bool],
                timeout: float = PORTS_TIMEOUT_S, say: Any = None, every: float = 5.0) -> list[int] | None:
    """The vehicles' UDP ports once the simulator has written them (None: it exited, or ``timeout``); with
    ``say`` (elapsed s -> line) a progress line on stdout at once and every ``every`` wall seconds."""
    t0 = time.monotonic()
    deadline = t0 + timeout
    said = -math.inf
    while time.monotonic() < deadline and not interrupted["flag"]:
        now = time.monotonic()
        if say is not None and now - said >= every:
            said = now
            sys.stdout.write(say(now - t0) + "\n")
            sys.stdout.flush()
        if path.exists():
            try:
                return [int(p) for p in json.loads(path.read_text())["ports"]]
            except (ValueError, KeyError):
                pass
        if proc.poll() is not None:
            return None
        time.sleep(0.05)
    return None


def _gcs_result(gc: int, glog: Path) -> int:
    """Exit status of the run from the ground station's, with its own report when it is not 0."""
    if gc in (0, 130):
        return gc
    if gc == 1:  # the ground station ran, but something it supervised failed (it says what)
        lines = [ln for ln in _tail(glog, 40).splitlines() if ln.startswith("fwswarm gcs:")]
        sys.stderr.write("fwswarm run: " + ("\n".join(lines) or "the ground station reported a failure") + "\n")
        return 1
    sys.stderr.write(f"fwswarm run: the ground station failed ({_how(gc)}); last log lines:\n{_tail(glog)}\n")
    return 1


def _supervise(procs: dict[str, subprocess.Popen[bytes]], vlog: Path, glog: Path, interrupted: dict[str, bool]) -> int:
    """Wait for the ground station; report a child that dies. Returns the exit status."""
    v, g = procs["vehicles"], procs["gcs"]
    while True:
        if interrupted["flag"]:
            return 130
        gc = g.poll()
        if gc is not None:
            return _gcs_result(gc, glog)
        vc = v.poll()
        if vc is not None:
            # the simulator ends on its own just after t_end; give the ground station time to finish (its
            # outputs and figures of 360 aircraft took more than 30 s beside a test suite: exit 1 after a full run)
            try:
                gc = g.wait(300.0)
            except subprocess.TimeoutExpired:
                gc = None
            if vc == 0 and gc is not None:
                return _gcs_result(gc, glog)
            sys.stderr.write(f"fwswarm run: the vehicle simulator exited ({_how(vc)}) before the ground station "
                             f"finished; last log lines:\n{_tail(vlog)}\n")
            return 1
        time.sleep(0.1)


def _stop_all(procs: dict[str, subprocess.Popen[bytes]], grace: float, settle: float = 2.0) -> None:
    """Stop every child: SIGINT to the ground station (it writes its outputs and stops its controllers), after
    ``grace`` - 2 s SIGTERM to the simulator (it writes its ground truth), SIGKILL to what is left ``settle`` s
    later (on a normal end 15 s: beside a test suite the simulator's sim_truth.json took more than 2 s and was
    lost)."""
    g = procs.get("gcs")
    v = procs.get("vehicles")
    if g is not None and g.poll() is None:
        g.send_signal(signal.SIGINT)
    if v is not None and v.poll() is None:
        if g is not None and g.poll() is None and grace > 2.5:
            # a normal end: let the station finish with the vehicles still answering
            try:
                g.wait(grace - 2.0)
            except subprocess.TimeoutExpired:
                pass
        v.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + settle
    for p in procs.values():
        try:
            p.wait(max(0.01, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
