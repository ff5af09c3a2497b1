"""``fwswarm vehicles``: run N simulated autopilots in one process.

Example: ``fwswarm vehicles --count 360 --networks 9 --base-port 14600 --clock lockstep``.
Aircraft i is MAVLink system (network, sysid) on UDP base-port + i; connect a ground station with
e.g. ``mavproxy.py --master=udpout:127.0.0.1:14600``.

Like ArduPilot SITL: ``--tcp-base 5760`` also serves aircraft i on TCP ports 5760 + 10 i (SERIAL0),
5762 + 10 i (SERIAL1) and 5763 + 10 i (SERIAL2), one client per port at a time (``fwswarm gcs --vehicles
tcp:127.0.0.1:5760-5930/10`` uses SERIAL0 for the ground station and SERIAL1 for the controllers;
``mavproxy.py --master=tcp:127.0.0.1:5763`` fits beside them); ``--udp-client-base 14550`` makes aircraft
i send first to UDP 14550 + 10 i and 14552 + 10 i (SITL's ``udpclient`` serial ports; ``fwswarm gcs
--vehicles udpin:127.0.0.1:14550-14720/10`` listens there).

Clocks: ``lockstep`` (default) free-runs only while controllers hold it (a controller is a peer
whose setpoint an aircraft accepted; the next frame starts when every live controller answered the
current one, see docs/protocol.md "Clocks"); while no controller holds it, it paces itself to real
time times --speedup, so a ground station alone sees a real-time aircraft. ``realtime`` always
paces to real time times --speedup.

Exit status: 0 normal end (--duration reached or SIGTERM), 130 Ctrl-C (SIGINT), 2 invalid arguments
or a UDP or TCP port in use (one line naming host:port), 1 if --truth cannot be written at exit. --truth is
written at every exit after the start.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from protocol.errors import PortInUseError

from .autopilot import PlaneMode
from .config import ENDPOINT_CHOICES, Obstacle, SimConfig, parse_networks
from .profiles import PROFILES, SITL_QUIRKS
from .server import VehicleSim

__all__ = ["add_parser", "run", "config_from_args", "serial_args", "parse_obstacle"]

log = logging.getLogger(__name__)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``vehicles`` subcommand to ``subparsers`` (``func=run``)."""
    p = subparsers.add_parser("vehicles", help="run N simulated fixed-wing autopilots (MAVLink 2 over UDP)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=None, help="number of aircraft N (required without --mission)")
    p.add_argument("--mission", default=None,
                   help="take N, networks (one per group), dt, limits, seeded initial state, obstacles and "
                        "breakdown from this mission YAML")
    p.add_argument("--base-port", type=int, default=14600, help="aircraft i listens on base-port + i (0 = any)")
    p.add_argument("--networks", default=None,
                   help="MAVLink networks: K (groups of K consecutive aircraft) or ranges '0-8,9-17'")
    p.add_argument("--endpoints", choices=ENDPOINT_CHOICES, default="aircraft",
                   help="aircraft: one UDP endpoint per aircraft, as SITL instances (default); network: one per MAVLink "
                        "network, its aircraft behind one address (network k on base-port + k), every datagram "
                        "routed by target system and the telemetry to a peer joined into one datagram per frame")
    p.add_argument("--host", default="127.0.0.1", help="address to bind")
    p.add_argument("--dt", type=float, default=0.05, help="physics step (s)")
    p.add_argument("--rate", type=float, default=10.0, help="telemetry frame rate (Hz)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: free-run while controllers answer every frame, real time x speedup while "
                        "none does; realtime: always real time x speedup (default lockstep)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="real-time factor (realtime clock, and lockstep while no controller holds it)")
    p.add_argument("--duration", type=float, default=None, help="sim seconds to run (default: forever)")
    p.add_argument("--signing-passphrase", default=None, help="MAVLink 2 signing key = SHA-256(passphrase)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial conditions")
    p.add_argument("--lockstep-timeout", type=float, default=1.0,
                   help="wall seconds before a controller that did not answer a frame is marked silent")
    p.add_argument("--wait-controllers", type=int, default=0,
                   help="lockstep: hold frame 0 until this many aircraft have a controller")
    p.add_argument("--breakdown", action="append", default=[], metavar="I:T",
                   help="aircraft I breaks down at sim time T s (repeatable)")
    p.add_argument("--obstacle", action="append", default=[], metavar="X,Y,R",
                   help="circular obstacle, ENU centre and radius in m (repeatable)")
    p.add_argument("--profile", choices=PROFILES, default=None,
                   help="autopilot profile: fwswarm (setpoints + GUIDED_CHANGE_*), arduplane (only what ArduPlane "
                        "accepts, with its measured guided response) or arduplane-sitl (arduplane behaving like "
                        "separate ArduPlane SITL instances: own EKF origin, own boot clock, no ADSB, EAS2TAS)")
    p.add_argument("--sitl-quirks", default=None, metavar="LIST",
                   help="comma-separated SITL behaviours to emulate (" + ", ".join(SITL_QUIRKS) + "; 'none' for "
                        "none); default: all of them for --profile arduplane-sitl, none otherwise")
    p.add_argument("--adsb-own-network", action="store_true",
                   help="also report aircraft of the receiver's own network as ADSB traffic")
    p.add_argument("--start-timeout", type=float, default=10.0,
                   help="lockstep: wall seconds to hold frame 0 for --wait-controllers before starting anyway "
                        "(counted again from each aircraft whose controller answers)")
    p.add_argument("--tcp-base", type=int, default=None, metavar="PORT",
                   help="also serve aircraft i on TCP PORT+10i (SERIAL0), PORT+10i+2 (SERIAL1), PORT+10i+3 (SERIAL2), "
                        "one client per port at a time, as ArduPilot SITL (5760); 0 = ports chosen by the system")
    p.add_argument("--udp-client-base", type=int, default=None, metavar="PORT",
                   help="also send first to UDP PORT+10i (SERIAL0) and PORT+10i+2 (SERIAL1) on --udp-client-host, as "
                        "SITL's udpclient serial ports (a ground station listens there with udpin:)")
    p.add_argument("--udp-client-host", default="127.0.0.1", help="where --udp-client-base sends")
    p.add_argument("--ports-file", default=None, metavar="PATH",
                   help="once every port is bound, write {\"ports\": [...]} (aircraft order) to PATH (for --base-port 0)")
    p.add_argument("--truth", default=None, metavar="PATH",
                   help="at exit (end, --duration, SIGINT, SIGTERM) write the ground truth as JSON: t_end, "
                        "collisions, breakdowns (global aircraft indices)")
    p.set_defaults(func=run)
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """Build the :class:`SimConfig` from parsed arguments.

    Raises:
        ValueError: for invalid values (with the reason).
    """
    if args.mission is not None:  # missions belong to the ground side: gcs.cli.vehicles builds that config
        raise ValueError("--mission is read by the fwswarm command (fwswarm vehicles --mission FILE)")
    if args.count is None:
        raise ValueError("--count is required without --mission")
    breakdown = [_parse_breakdown(item) for item in args.breakdown]
    obstacles = [parse_obstacle(item) for item in args.obstacle]
    return SimConfig(count=args.count, host=args.host, base_port=args.base_port, networks=args.networks,
                     endpoints=args.endpoints,
                     dt=args.dt, rate=args.rate, clock=args.clock, speedup=args.speedup, seed=args.seed,
                     signing_passphrase=args.signing_passphrase, lockstep_timeout=args.lockstep_timeout,
                     wait_controllers=args.wait_controllers, start_timeout=args.start_timeout,
                     breakdown=tuple(breakdown),
                     obstacles=tuple(obstacles), adsb_include_own_network=args.adsb_own_network,
                     profile=args.profile or "fwswarm", **serial_args(args))


def serial_args(args: argparse.Namespace) -> dict[str, Any]:
    """The SimConfig fields of the TCP / UDP-client serial ports (absent options: off) and the SITL quirks."""
    out: dict[str, Any] = {}
    quirks = getattr(args, "sitl_quirks", None)
    if quirks is not None:
        out["sitl_quirks"] = tuple(q.strip() for q in quirks.split(",") if q.strip() and q.strip() != "none")
    if getattr(args, "tcp_base", None) is not None:
        out["tcp_base"] = int(args.tcp_base)
    if getattr(args, "udp_client_base", None) is not None:
        out["udp_client_base"] = int(args.udp_client_base)
        out["udp_client_host"] = str(getattr(args, "udp_client_host", "127.0.0.1"))
    return out


def parse_obstacle(item: str) -> Obstacle:
    """``--obstacle X,Y,R`` (m) -> :class:`Obstacle`."""
    parts = item.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        x, y, r = (float(v) for v in parts)
        return Obstacle(x, y, r)
    except ValueError:
        raise ValueError(f"--obstacle {item!r}: expected X,Y,R (ENU centre and radius in m, finite, "
                         f"R > 0), e.g. --obstacle 30,0,2") from None


def _parse_breakdown(item: str) -> tuple[int, float]:
    """``--breakdown I:T`` -> (aircraft index, sim time s)."""
    i, sep, t = item.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(i), float(t)
    except ValueError:
        raise ValueError(f"--breakdown {item!r}: expected I:T (aircraft index, sim time in s), "
                         f"e.g. --breakdown 3:20") from None


def startup_line(config: SimConfig, ports: list[int], tcp_ports: list[list[int]] | None = None) -> str:
    """The one line printed at start: aircraft, ports, networks, clock and how to connect."""
    nets = parse_networks(config.networks, config.count)
    sizes = {len(r) for r in nets}
    if len(nets) == 1:
        net = f"1 network (sysids 1-{len(nets[0])})"
    elif len(sizes) == 1:
        net = f"{len(nets)} networks of {sizes.pop()} (sysids 1-{len(nets[0])} in each)"
    else:
        net = f"{len(nets)} networks ({','.join(f'{r.start}-{r.stop - 1}' for r in nets)})"
    eps = list(dict.fromkeys(ports)) if config.endpoints == "network" else ports
    if config.endpoints == "network" and len(eps) == len(nets):
        where = (f"UDP {config.host}:{eps[0]}" if len(eps) == 1 else
                 f"UDP {config.host}:{eps[0]}-{eps[-1]} (network k on port {eps[0]}+k)"
                 if eps == list(range(eps[0], eps[0] + len(eps))) else
                 f"UDP {config.host}, OS-assigned ports (network 0 on {eps[0]}, {len(eps) - 1} more)")
        where += ", one endpoint per network"
    elif len(ports) == 1:
        where = f"UDP {config.host}:{ports[0]}"
    elif ports == list(range(ports[0], ports[0] + len(ports))):
        where = f"UDP {config.host}:{ports[0]}-{ports[-1]} (aircraft i on port {ports[0]}+i)"
    else:
        where = f"UDP {config.host}, OS-assigned ports (aircraft 0 on {ports[0]}, {len(ports) - 1} more)"
    x = f"{config.speedup:g}"
    if config.clock == "lockstep":
        clock = (f"clock lockstep (real time x{x} while no controller holds it, free-running while "
                 f"controllers answer every frame"
                 + (f", frame 0 held for {config.wait_controllers} controlled aircraft" if config.wait_controllers
                    else "") + ")")
    else:
        clock = f"clock realtime x{x}"
    reach = "127.0.0.1" if config.host in ("0.0.0.0", "") else config.host
    serial = ""
    master = f"udpout:{reach}:{ports[0]}"
    if tcp_ports:
        first = tcp_ports[0]
        serial += (f", TCP {config.host}:{first[0]}/{first[1]}/{first[2]} (SERIAL0/1/2 of aircraft 0"
                   + (", +10 per aircraft)" if config.tcp_base else ", OS-assigned)"))
        master = f"tcp:{reach}:{first[2]}"
    if config.udp_client_base is not None:
        serial += (f", sending first to UDP {config.udp_client_host}:{config.udp_client_base}"
                   f"+10i and +10i+2")
    return (f"fwswarm vehicles: {config.count} aircraft, {where}{serial}, {net}, {clock}; "
            f"connect: mavproxy.py --master={master}")


def write_truth(path: Path, truth: dict[str, Any]) -> None:
    """Write ``truth`` as JSON to ``path`` atomically (a temporary file in the same folder, renamed), with the
    permissions of any file the process creates (0666 less the umask: 0644 under the usual 022), not
    :func:`tempfile.mkstemp`'s 0600."""
    data = json.dumps(truth, indent=1, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def current_umask() -> int:
    """The process's file-mode creation mask (read from /proc on Linux; elsewhere set and restored at once)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _check_truth_path(path: Path) -> str | None:
    """Why ``--truth`` cannot be written there (None if it can)."""
    if path.is_dir():
        return f"--truth {path}: is a directory"
    parent = path.parent
    if not parent.is_dir():
        return f"--truth {path}: folder {parent} does not exist"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"--truth {path}: folder {parent} is not writable"
    return None


def _warm_up(config: SimConfig) -> None:
    """Compile (or load from the cache) the fleet step on a throwaway two-aircraft fleet, so that the
    first physics step of the run is not seconds long (the controllers and ground station are waiting)."""
    import dataclasses

    from .autopilot import Fleet

    t0 = time.monotonic()
    tiny = dataclasses.replace(config, count=2, networks=None, initial_pos=None, initial_phi=None, initial_v=None,
                               initial_alt=None, breakdown=(), launch=(), base_port=0,
                               spawn_spacing=None)  # the default layout: no collision
    Fleet(tiny).step(config.dt)
    _warm_frame_paths()
    log.info("fleet step compiled (or loaded from the cache), with the per-frame paths, in %.1f s",
             time.monotonic() - t0)


def _warm_frame_paths() -> None:
    """Compile (or load) the kernels of a lockstep frame's telemetry and setpoint paths on a two-aircraft core with
    a station and a controller peer: the joined telemetry (traffic filter, datagram cuts, gather), the setpoint scan
    and the compiled acceptance, so that no frame of the run waits for them."""
    import numpy as np

    from protocol._layout import x25_table
    from protocol.batch import BatchEncoder, scan_datagram
    from protocol.codec import Encoder

    from .core import MAX_DATAGRAM, AutopilotCore
    from .testing import body_rate_setpoint

    core = AutopilotCore(SimConfig(count=2, base_port=0, initial_pos=np.array([[0.0, 0.0], [1.5, 0.0]]),
                                   initial_phi=np.zeros(2), initial_v=np.full(2, 0.4), networks="0-1",
                                   endpoints="network"))
    station, controller = ("127.0.0.1", 1), ("127.0.0.1", 2)
    for i in range(2):
        core.peers.touch(i, station, 0.0, 0)
        core.peers.touch(i, controller, 0.0, 0)
    need = np.zeros(len(core.peers.peer), dtype=np.bool_)
    core.telemetry_due()
    core.telemetry_joined(np.zeros(len(core.peers.peer), dtype=np.int64), MAX_DATAGRAM, need_time=need)
    lay = BatchEncoder("SET_POSITION_TARGET_LOCAL_NED").layout
    data = Encoder(255, 190).encode(body_rate_setpoint(0, 0.45, 0.0, 1))
    scan = scan_datagram(data, lay.msgid, lay.payload_len, lay.crc_extra, x25_table())
    if scan is None:
        raise RuntimeError("the setpoint scan refused a well-formed SET_POSITION_TARGET_LOCAL_NED datagram")
    rec = scan[2].view(lay.dtype).reshape(1)
    core.accept_setpoints(np.zeros(1, dtype=np.int64), {k: rec[k] for k in lay.wire_fields}, np.ones(1, dtype=np.bool_))


def run(args: argparse.Namespace, build_config: Callable[[argparse.Namespace], SimConfig] | None = None) -> int:
    """Run the simulator; returns the exit status (0 end or SIGTERM, 130 SIGINT, 2 bad input).

    ``build_config`` turns the arguments into the :class:`SimConfig` (default :func:`config_from_args`;
    ``fwswarm vehicles`` passes one that also reads ``--mission``). While it runs the ``vehicle_sim`` loggers
    log at INFO at least (its bring-up steps, events and errors, one line each, per-aircraft lines folded),
    whatever the process's level; ``-vv`` (DEBUG) still reaches them."""
    pkg_log = logging.getLogger("vehicle_sim")
    pkg_level = pkg_log.level
    if pkg_log.getEffectiveLevel() > logging.INFO:
        pkg_log.setLevel(logging.INFO)
    try:
        return _run(args, build_config)
    finally:
        pkg_log.setLevel(pkg_level)


def _run(args: argparse.Namespace, build_config: Callable[[argparse.Namespace], SimConfig] | None) -> int:
    try:
        config = (build_config or config_from_args)(args)
    except ValueError as exc:
        sys.stderr.write(f"fwswarm vehicles: invalid arguments: {exc}\n")
        return 2
    truth_path = Path(args.truth) if getattr(args, "truth", None) else None
    if truth_path is not None:
        why = _check_truth_path(truth_path)
        if why:
            sys.stderr.write(f"fwswarm vehicles: {why}\n")
            return 2
    sim = VehicleSim(config)
    try:
        sim.open()
    except PortInUseError as exc:
        sys.stderr.write(f"fwswarm vehicles: {exc.proto} port {exc.host}:{exc.port} is already in use\n")
        return 2
    except OSError as exc:
        sys.stderr.write(f"fwswarm vehicles: cannot bind {config.host}: {exc}\n")
        return 2
    if getattr(args, "ports_file", None):
        ports_path = Path(args.ports_file)
        tmp = ports_path.with_name(ports_path.name + ".tmp")
        tmp.write_text(json.dumps({"ports": sim.ports, "host": config.host, "tcp": sim.tcp_ports,
                                   "sysid": sim.core.fleet.ident.sysid.tolist(), "endpoints": config.endpoints}))
        os.replace(tmp, ports_path)
    got: list[int] = []
    finishing: list[bool] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if got and signum == signal.SIGINT and not finishing:  # a second Ctrl-C while stopping: stop now
            raise KeyboardInterrupt
        got.append(signum)
        sim.stop()

    # our handlers stay until the last line is written: `fwswarm run` sends a SIGTERM right after a Ctrl-C reached
    # every process, and under the default handler one that came before --truth was in place ended the process
    # without it (seen under load: no sim_truth.json after a Ctrl-C); meanwhile a signal is only noted
    previous = _install(on_signal)
    status = 0
    try:
        sys.stderr.write(startup_line(config, sim.ports, sim.tcp_ports) + "\n")
        sys.stderr.flush()
        if config.initial_pos is None and not config.ground_start:
            fl = sim.core.fleet
            cell = float(fl.s.home[1, 0] - fl.s.home[0, 0]) if config.count > 1 else 0.0
            log.info("default layout: %d aircraft in %s until commanded, each loitering on its own %.1f m cell "
                     "(circle radius %.2f m about its home; cell 0 centred on the origin)", config.count,
                     PlaneMode(config.initial_mode).name, cell, fl.loiter_radius(0))
        _warm_up(config)
        sim.run(duration=args.duration)
    except KeyboardInterrupt:
        got.append(signal.SIGINT)
    finally:
        stopped_by = list(got)  # (a signal that comes after the run ended changes nothing)
        finishing.append(True)
        try:
            sim.close()
            if truth_path is not None:
                try:
                    write_truth(truth_path, sim.ground_truth())
                except OSError as exc:
                    sys.stderr.write(f"fwswarm vehicles: cannot write --truth {truth_path}: {exc.strerror or exc}\n")
                    status = 1
            why = f"stopped by {signal.Signals(stopped_by[0]).name}" if stopped_by else "ended"
            if stopped_by and status == 0:
                status = 130 if stopped_by[0] == signal.SIGINT else 0
            sys.stderr.write(f"fwswarm vehicles: {why} at t={sim.core.fleet.t:.2f} s, {len(sim.collisions)} "
                             f"collisions, {len(sim.breakdowns)} breakdowns"
                             + (f"; truth in {truth_path}" if truth_path else "") + "\n")
        finally:
            _restore(previous)
    return status


def _install(handler: Any) -> dict[int, Any]:
    """Install ``handler`` for SIGINT and SIGTERM (main thread only); return the previous handlers."""
    prev: dict[int, Any] = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave the process's handlers alone
        pass
    return prev


def _restore(prev: dict[int, Any]) -> None:
    for sig, h in prev.items():
        signal.signal(sig, h)
