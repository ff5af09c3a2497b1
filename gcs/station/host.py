"""``fwswarm gcs``: the ground station process -- sockets, controller processes, logs and the dashboard
around :class:`gcs.station.core.GroundStation`.

``fwswarm gcs MISSION --vehicles CONN...`` flies the mission with vehicles that are already running
(connection strings as MAVProxy's ``--master``), one per mission aircraft, in mission order:

* ``udpout:HOST:PORT`` -- we send first (fwswarm's simulated autopilots, ``fwswarm vehicles``);
* ``udpin:HOST:PORT`` -- we listen, the vehicle sends first (SITL ``--serial0 udpclient:HOST:PORT``), we
  answer whoever sent last;
* ``tcp:HOST:PORT`` -- we connect to the vehicle's TCP serial port (ArduPilot SITL instance i: SERIAL0 on
  5760 + 10 i), and reconnect with backoff when it closes (logged); a vehicle whose link stays down for
  1 s of simulated time is reported lost (``vehicle_lost``) and the mission flies on.

``KIND:HOST:P1-P2`` is a range (one vehicle per port), ``KIND:HOST:P1-P2/STEP`` every STEP-th port
(``tcp:127.0.0.1:5760-5930/10``: 18 SITL instances). Each group controller talks to its members over its
own links (``--controller-links``, same forms; default: a udpout link's own address, and for tcp and udpin
the port 2 higher: SITL's SERIAL1, 5762 + 10 i), because an ArduPilot serial port serves one peer at a
time. That leaves SERIAL2 (tcp 5763 + 10 i) for a person's MAVProxy. ``fwswarm vehicles --tcp-base 5760``
serves exactly this layout without ArduPilot.

The station:

1. opens one UDP socket per vehicle network for its udpout vehicles (a group's aircraft are one MAVLink
   network), one link per tcp / udpin vehicle, and one UDP socket for the controllers; greets every
   vehicle (HEARTBEAT), learns its system id and ICAO address (HEARTBEAT, AUTOPILOT_VERSION) and sets its
   streams (LOCAL_POSITION_NED at the frame rate; ADSB, ATTITUDE, VFR_HUD and GLOBAL_POSITION_INT off on
   this link; again after a reconnection);
2. writes the controllers' assignment file and starts ``fwswarm controller`` processes (``--groups-per-process``
   groups each; default: as many processes as cores);
3. runs the event loop: telemetry into the station, frames closed, ticks and notices out, a tlog per network
   (``tlog/net-GG.tlog`` with everything the station sent and received on that network, and
   ``tlog/controllers.tlog``), ``events.jsonl`` line by line, the dashboard;
4. at ``t_end`` (or on SIGINT / SIGTERM) stops the controllers and writes ``metrics.json``,
   ``trajectory.npz`` and the figures from the telemetry it received.

Exit status: 0 the mission ran to its end; 1 a controller process died or the vehicles went silent; 2
invalid input (nothing started); 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs.station.core import GroundStation, StationConfig
from gcs.station.wire import GCS_COMPID, GCS_SYSID, StationWire, overall_loss, vehicle_link_stats
from protocol.codec import Encoder
from protocol.connstr import Connection, companion_link, expand_connections
from protocol.dialects import fwswarm as fwd
from protocol.links import Link, SelectorSync, open_link
from protocol.tlog import TlogWriter
from protocol.udp import nonblocking_udp_socket

__all__ = ["add_parser", "run", "expand_vehicle_args", "StationHost", "write_outputs"]

log = logging.getLogger(__name__)

_SNAPSHOT_PERIOD = 0.25  # wall s


def expand_vehicle_args(items: Sequence[str], what: str = "--vehicles") -> list[Connection]:
    """Connection strings, with ``KIND:HOST:P1-P2[/STEP]`` expanded to one per port
    (:func:`protocol.connstr.expand_connections`).

    Raises:
        ValueError: a malformed item (named).
    """
    return expand_connections(items, what)


def _write_datagram(tlog: TlogWriter | None, data: bytes, t_us: int) -> None:
    """Append every MAVLink frame of a datagram to a tlog (one record each)."""
    if tlog is None:
        return
    i, n = 0, len(data)
    while i < n:
        if data[i] == 0xFD and i + 1 < n:
            flen = data[i + 1] + 12 + (13 if i + 2 < n and data[i + 2] & 1 else 0)
        elif data[i] == 0xFE and i + 1 < n:
            flen = data[i + 1] + 8
        else:
            return
        if i + flen > n:
            return
        tlog.write(data[i:i + flen], t_us)
        i += flen


class StationHost:
    """The ground station's sockets, processes and files.

    Args:
        station: the sans-I/O station.
        vehicles: one connection per mission aircraft (``udpout``, ``udpin`` or ``tcp``).
        out_dir: output folder (tlog/, events.jsonl are written while flying).
        clock: ``lockstep`` or ``realtime`` (for the dashboard and the controllers).
        controller_links: the controllers' link to each aircraft (default :func:`protocol.connstr.companion_link`
            of each vehicle connection).

    Raises:
        ValueError: wrong number of connections, or a vehicle's link cannot be opened (host unknown, port
            in use), naming the vehicle and its connection string. Nothing stays open.
    """

    def __init__(self, station: GroundStation, vehicles: list[Connection], out_dir: Path, clock: str,
                 controller_links: list[Connection] | None = None) -> None:
        self.st = station
        self.clock = clock
        self.out = out_dir
        n = station.n
        if len(vehicles) != n:
            raise ValueError(f"{len(vehicles)} vehicle connections for a mission of {n} aircraft")
        if controller_links is None:
            controller_links = [companion_link(c) for c in vehicles]
        if len(controller_links) != n:
            raise ValueError(f"{len(controller_links)} controller links for a mission of {n} aircraft")
        self.vehicles = vehicles
        self.ctl_links = controller_links
        self.n_groups = station.n_groups
        self.addr_vehicle: dict[tuple[str, int], int] = {}
        self.vaddr: dict[int, tuple[str, int]] = {}
        self.links: dict[int, Link] = {}
        """Per-vehicle links (tcp, udpin); udpout vehicles share their network's socket."""
        self.net_socks: list[socket.socket] = []
        try:
            for i, c in enumerate(vehicles):
                try:
                    if c.kind == "udpout":
                        addr = (socket.gethostbyname(c.host), c.port)
                        self.addr_vehicle[addr] = i
                        self.vaddr[i] = addr
                    else:
                        self.links[i] = open_link(c, name=f"vehicle {i} link {c}")
                except OSError as exc:
                    raise ValueError(f"vehicle {i} ({c}): {exc.strerror or exc}") from None
            self.net_socks = [nonblocking_udp_socket(buffer_bytes=8 << 20) for _ in range(self.n_groups)]
            self.ctl_sock = nonblocking_udp_socket(buffer_bytes=8 << 20)
        except BaseException:
            for link in self.links.values():
                link.close()
            for sk in self.net_socks:
                sk.close()
            raise
        self.enc = Encoder(GCS_SYSID, GCS_COMPID, dialect=fwd)
        self.wire = StationWire(station, self.send_vehicle, self.send_controller)
        (out_dir / "tlog").mkdir(parents=True, exist_ok=True)
        self.tlogs = [TlogWriter(out_dir / "tlog" / f"net-{g:02d}.tlog", append=False, buffered=True)
                      for g in range(self.n_groups)]
        self.ctl_tlog = TlogWriter(out_dir / "tlog" / "controllers.tlog", append=False, buffered=True)
        self.events_f = open(out_dir / "events.jsonl", "w", encoding="utf-8")
        self.procs: list[tuple[subprocess.Popen[bytes], list[int], Path]] = []
        self.msgs_out = 0
        self.started_wall = time.monotonic()
        self.failed_children: list[str] = []
        self.stopping = False
        """Set when the station itself stops the controllers (their exit is then not a failure)."""

    # ------------------------------------------------------------------ send
    def _now_us(self) -> int:
        return int(time.time() * 1e6)

    def send_vehicle(self, i: int, msg: Any) -> None:
        """Send ``msg`` to vehicle ``i`` over its link (or its network's socket)."""
        g = int(self.st.group[i])
        data = self.enc.encode(msg)
        link = self.links.get(i)
        if link is not None:
            if not link.send(data):
                return
        else:
            try:
                self.net_socks[g].sendto(data, self.vaddr[i])
            except OSError as exc:
                log.debug("send to vehicle %d failed: %s", i, exc)
                return
        self.msgs_out += 1
        _write_datagram(self.tlogs[g], data, self._now_us())

    def send_controller(self, g: int, msg: Any) -> None:
        """Send ``msg`` to group ``g``'s controller (once its address is known)."""
        addr = self.st.ctl_addr.get(g)
        if addr is None:
            return
        data = self.enc.encode(msg)
        try:
            self.ctl_sock.sendto(data, addr)
        except OSError as exc:
            log.debug("send to controller %d failed: %s", g, exc)
            return
        self.msgs_out += 1
        _write_datagram(self.ctl_tlog, data, self._now_us())

    def _send_groups(self, msgs: dict[int, list[Any]]) -> None:
        for g, lst in msgs.items():
            for m in lst:
                self.send_controller(g, m)

    # ------------------------------------------------------------------ vehicles
    @property
    def msgs_in(self) -> int:
        """MAVLink messages received from the vehicles and the controllers."""
        return self.wire.msgs_in

    def _on_vehicle(self, g: int, data: bytes, addr: tuple[str, int]) -> None:
        i = self.addr_vehicle.get((addr[0], addr[1]))
        if i is None:
            return
        self._on_vehicle_data(i, g, data)

    def _on_link(self, i: int, events: int, sync: SelectorSync) -> None:
        """Vehicle ``i``'s own link is ready: its whole frames into the station, then its state changes."""
        link = self.links[i]
        g = int(self.st.group[i])
        for chunk in link.on_ready(events):
            self._on_vehicle_data(i, g, chunk)
        self._link_events(i, link)
        sync.sync(link, ("v", i))

    def _link_events(self, i: int, link: Link) -> None:
        for ev in link.drain_events():
            if ev == "down":  # stop waiting for its frames now; lost after lost_after of silence
                self.st.link_down(i)
            elif ev == "up":  # a (re)connection: greet again and set its streams again
                self.wire.link_up(i)

    def _poll_links(self, now: float, sync: SelectorSync) -> None:
        for i, link in self.links.items():
            link.poll(now)
            self._link_events(i, link)
            sync.sync(link, ("v", i))

    def _on_vehicle_data(self, i: int, g: int, data: bytes) -> None:
        """Whole MAVLink frames from vehicle ``i`` (of group ``g``): into its network's tlog and the station."""
        _write_datagram(self.tlogs[g], data, self._now_us())
        self.wire.on_vehicle_data(i, data)

    def _on_controller(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        _write_datagram(self.ctl_tlog, data, self._now_us())
        self.wire.on_controller_data(data, addr, now)

    # ------------------------------------------------------------------ controllers
    def start_controllers(self, mission_path: str, groups_per_process: int, adapter: str, lockstep: bool,
                          frame_timeout: float) -> None:
        """Write the assignment file and start the controller processes."""
        port = self.ctl_sock.getsockname()[1]
        links: dict[str, list[str]] = {}
        for g in range(self.n_groups):
            links[str(g)] = [str(self.ctl_links[i]) for i in np.flatnonzero(self.st.group == g).tolist()]
        assign = {"gcs": f"udpout:127.0.0.1:{port}", "rate": self.st.cfg.rate, "lockstep": lockstep,
                  "tick_every": self.st.cfg.tick_every, "adapter": adapter, "frame_timeout": frame_timeout,
                  "groups": links}
        path = self.out / "assignment.json"
        path.write_text(json.dumps(assign, indent=1))
        (self.out / "logs").mkdir(exist_ok=True)
        groups = list(range(self.n_groups))
        k = max(1, groups_per_process)
        exe = _fwswarm_command()
        for c in range(0, len(groups), k):
            chunk = groups[c:c + k]
            logf = self.out / "logs" / f"controller-{chunk[0]:02d}-{chunk[-1]:02d}.log"
            cmd = [*exe, "controller", mission_path, "--assign", str(path), "--groups", ",".join(map(str, chunk)),
                   "--parent-pid", str(os.getpid())]
            with open(logf, "wb") as lf:
                p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=lf, stdin=subprocess.DEVNULL)
            self.procs.append((p, chunk, logf))
        log.info("started %d controller processes for %d groups", len(self.procs), len(groups))

    def check_children(self) -> None:
        """Notice controller processes that exited."""
        for p, chunk, logf in self.procs:
            code = p.poll()
            if code is None or self.stopping or all(self.st.ctl_exited[g] for g in chunk):
                continue
            how = f"exit status {code}" if code >= 0 else f"killed by {signal.Signals(-code).name}"
            tail = _tail(logf)
            self.failed_children.append(f"controller groups {chunk[0]}-{chunk[-1]}: {how}")
            for g in chunk:
                self.st.controller_exited(g, how + (f"; last log: {tail}" if tail else ""))

    def stop_controllers(self, timeout: float = 1.5) -> None:
        """SIGTERM every controller process, then SIGKILL what is left after ``timeout`` s."""
        self.check_children()  # a controller that died before this is still a failure
        self.stopping = True
        for p, _, _ in self.procs:
            if p.poll() is None:
                p.terminate()
        deadline = time.monotonic() + timeout
        for p, _, _ in self.procs:
            left = deadline - time.monotonic()
            try:
                p.wait(max(left, 0.01))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    # ------------------------------------------------------------------ loop
    def run(self, reporter: Any, stop: dict[str, bool]) -> str:
        """Fly until the mission ends or ``stop['now']``; returns ``"end"``, ``"interrupted"`` or a failure."""
        from gcs.dashboard.render import event_line

        st = self.st
        sel = selectors.DefaultSelector()
        for g, s in enumerate(self.net_socks):
            sel.register(s, selectors.EVENT_READ, g)
        sel.register(self.ctl_sock, selectors.EVENT_READ, -1)
        sync = SelectorSync(sel)
        self._poll_links(time.monotonic(), sync)
        end_frame = int(round(st.m.time.t_end * st.cfg.rate))
        last_snap = -math.inf
        last_children = time.monotonic()
        last_timer = -math.inf
        last_ctl_sync = -math.inf
        rate_t, rate_sim, rate_in, rate_out = time.monotonic(), 0.0, 0, 0
        rtf = in_s = out_s = 0.0
        last_progress = time.monotonic()
        last_closed = -1
        try:
            while True:
                if stop.get("now"):
                    return "interrupted"
                now = time.monotonic()
                for key, events in sel.select(0.01):
                    if isinstance(key.data, tuple):  # a vehicle's own link (tcp, udpin)
                        self._on_link(key.data[1], events, sync)
                        continue
                    sock = key.fileobj
                    for _ in range(4096):
                        try:
                            data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                        except (BlockingIOError, InterruptedError):
                            break
                        except OSError:
                            break
                        if key.data >= 0:
                            self._on_vehicle(key.data, data, addr)
                        else:
                            self._on_controller(data, addr, now)
                now = time.monotonic()
                while True:
                    f = st.closable(now)
                    if f < 0:
                        break
                    self._send_groups(st.close_frame(f, now))
                    if f >= end_frame:
                        return "end"
                if now - last_timer >= 0.02:
                    last_timer = now
                    self._poll_links(now, sync)
                    self.wire.greet(now)
                    if now - last_ctl_sync >= 1.0 and st.flying:  # latency of the controller links
                        last_ctl_sync = now
                        self.wire.probe_controllers()
                    self._send_groups(st.poll(now))
                    first = st.first_ticks()
                    if first:
                        log.info("every controller assigned%s after %.2f s; tick 0 sent",
                                 " and every aircraft airborne" if st.ground_start else "", now - self.started_wall)
                        last_progress = now  # the frames' watchdog starts with tick 0 (a ground start's take-off)
                    self._send_groups(first)
                for ev in st.drain_events():
                    self.events_f.write(json.dumps(ev.as_dict()) + "\n")
                    self.events_f.flush()
                    log.info("event %s", event_line(ev))
                if now - last_children >= 0.25:
                    last_children = now
                    for tl in [*self.tlogs, self.ctl_tlog]:
                        tl.flush()
                    self.check_children()
                    if st.closed > last_closed:
                        last_closed, last_progress = st.closed, now
                    elif st._started_ticks and now - last_progress > 30.0:
                        return "the vehicles sent no frame for 30 s"
                if now - last_snap >= _SNAPSHOT_PERIOD:
                    last_snap = now
                    dt = now - rate_t
                    if dt >= 1.0:
                        rtf = (st.sim_time - rate_sim) / dt
                        in_s, out_s = (self.msgs_in - rate_in) / dt, (self.msgs_out - rate_out) / dt
                        rate_t, rate_sim, rate_in, rate_out = now, st.sim_time, self.msgs_in, self.msgs_out
                    reporter.update(st.snapshot(
                        wall_time=now - self.started_wall, realtime_factor=rtf, msgs_in_per_s=in_s,
                        msgs_out_per_s=out_s, loss=self.loss(), clock=self.clock))
        finally:
            sel.close()

    def loss(self) -> float:
        """Overall loss: the share of packets lost, from sequence gaps, over every link the station hears
        (each vehicle's link and the controllers')."""
        return overall_loss(self.st, self.wire)

    def close(self) -> None:
        """Close sockets and logs (idempotent)."""
        for s in [*self.net_socks, self.ctl_sock]:
            s.close()
        self.net_socks = []
        for link in self.links.values():
            link.close()
        for t in [*self.tlogs, self.ctl_tlog]:
            t.close()
        self.tlogs = []
        if not self.events_f.closed:
            self.events_f.close()

    def process_stats(self) -> dict[str, Any]:
        """CPU seconds and message counts of this process and its controller children."""
        import resource

        ru = resource.getrusage(resource.RUSAGE_SELF)
        rc = resource.getrusage(resource.RUSAGE_CHILDREN)
        return {"gcs": {"cpu_s": ru.ru_utime + ru.ru_stime, "messages_in": self.msgs_in, "messages_out": self.msgs_out,
                        "controller_link_seq_lost": self.wire.ctl_seq.lost,
                        "vehicle_latency_ms_median": (float(np.nanmedian(self.st.rtt_ms))
                                                      if np.isfinite(self.st.rtt_ms).any() else None)},
                "controllers": {"cpu_s": rc.ru_utime + rc.ru_stime, "processes": len(self.procs)}}


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(text[-lines:])


def _fwswarm_command() -> list[str]:
    """How to start a fwswarm subcommand with the running interpreter (at this process's log level)."""
    level = logging.getLogger().getEffectiveLevel()
    verbose = ["-vv"] if level <= logging.DEBUG else (["-v"] if level <= logging.INFO else [])
    return [sys.executable, "-m", "gcs.cli.main", *verbose]


def write_outputs(st: GroundStation, out: Path, *, wall_time_s: float, figures: bool,
                  extra: dict[str, Any]) -> dict[str, Any]:
    """metrics.json, trajectory.npz (and the figures) from what the station recorded, put in place together
    (:class:`gcs.report.outputs.OutputStaging`: an interrupted write leaves the folder's previous outputs).

    The trajectory has ``fwswarm sim``'s layout (:data:`gcs.engine.core.LOG_FIELDS`); fields the ground station
    cannot observe (commands, LTM gains) are NaN. ``alive`` / ``failed`` are the station's own conclusions
    (a late group's aircraft: alive from their launch frame on, positions NaN before).
    """
    from gcs.dashboard.status import AIRCRAFT_BROKEN, AIRCRAFT_LOST
    from gcs.engine.core import LOG_FIELDS
    from gcs.report.outputs import (
        OutputStaging,
        Trajectory,
        compute_indicators,
        metrics_dict,
        save_trajectory,
        tolerances_from,
        write_json,
    )

    m = st.m
    r = len(st.rec_t)
    f_idx = {name: k for k, name in enumerate(LOG_FIELDS)}
    logarr = np.full((r, st.n, len(LOG_FIELDS)), np.nan, dtype=np.float32)
    if r:
        rec = np.stack(st.rec_pos)
        state = np.stack(st.rec_state)
        logarr[:, :, f_idx["x"]] = rec[:, :, 0]
        logarr[:, :, f_idx["y"]] = rec[:, :, 1]
        logarr[:, :, f_idx["phi"]] = np.arctan2(rec[:, :, 3], rec[:, :, 2])
        logarr[:, :, f_idx["v"]] = np.hypot(rec[:, :, 2], rec[:, :, 3])
        phi = np.unwrap(np.arctan2(rec[:, :, 3], rec[:, :, 2]).astype(float), axis=0)
        t_arr = np.asarray(st.rec_t)
        if r > 1:
            logarr[1:, :, f_idx["n_psi"]] = np.diff(phi, axis=0) / np.diff(t_arr)[:, None]
        alive = state != AIRCRAFT_LOST
        if st.late.any():  # a late group's aircraft exist from the first record after their launch that has them
            frames = np.rint(np.asarray(st.rec_t) * st.cfg.rate).astype(np.int64)
            alive &= (frames[:, None] >= st.first_frame[None, :]) & np.isfinite(rec[:, :, 0])
        logarr[:, :, f_idx["alive"]] = alive.astype(np.float32)
        ever_failed = np.maximum.accumulate(state == AIRCRAFT_BROKEN, axis=0)
        logarr[:, :, f_idx["failed"]] = ever_failed.astype(np.float32)
    t = np.asarray(st.rec_t, dtype=float)
    qr = np.asarray(m.qr0, dtype=float)[None, :] + np.asarray(m.pr, dtype=float)[None, :] * t[:, None]
    failed_groups = np.unique(st.group[st.state == AIRCRAFT_BROKEN]) if r else np.zeros(0, dtype=np.int64)
    coll = np.array([[e["t"], e["i"], 0, -1, -1, 0.0] for e in st.lost_events], dtype=float).reshape(-1, 6)
    tr = Trajectory(
        name=m.name, method=m.method, seed=m.seed, t=t, qr=qr, log=logarr, fields=tuple(LOG_FIELDS), group=st.group,
        slot=st.slot, path=st.path, alive_end=st.state != AIRCRAFT_LOST, obstacles=st.obstacles,
        failed_groups=failed_groups, collisions=coll, pr=np.asarray(m.pr, dtype=float), area_a=m.area_a,
        area_b=m.area_b,
        scalars={"k_traj_max": st.k_traj_max, "k_cmd_max": math.nan, "min_separation": st.min_sep,
                 "min_obstacle_gap": math.nan, "wall_time_s": wall_time_s, "sim_time_s": st.sim_time},
        tolerances=tolerances_from(m.metrics, m.airframe),
        detour=np.stack(st.rec_off) if st.rec_off else np.zeros((0, st.n_groups, 2), dtype=np.float32),
        launch_t=m.launch_times() if m.join else None)
    ind = compute_indicators(tr)
    doc = metrics_dict(tr, ind, st.lost_events, mission=m)
    doc["transport"] = "mavlink"
    doc.update(extra)
    staging = OutputStaging(out)
    try:
        save_trajectory(tr, staging.path("trajectory.npz"))
        if figures and r > 1:
            from gcs.report import figures as fig
            from swarm.energy import energy_series
            from swarm.structure import member_lists

            ml = member_lists(m.structure, m.law.d_mode, m.law.d_single, m.law.neighbour_set, m.law.r_alpha)
            es = energy_series(tr.t, tr.pos, tr.vel, tr.qr, tr.pr, tr.f("alive") > 0.5, tr.f("failed") > 0.5,
                               tr.group, tr.slot, ml, tr.obstacles, m.law, every_s=1.0)
            for name, draw in fig.figure_jobs(tr, ind, es):
                draw(staging.path(name))
        write_json(staging.path("metrics.json"), doc)
        staging.commit()
    finally:
        staging.discard()
    return doc


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm gcs``."""
    p = subparsers.add_parser("gcs", help="ground station + group controllers against running vehicles",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_station_arguments(p)
    p.add_argument("--vehicles", nargs="+", required=True, metavar="CONN",
                   help="one connection per mission aircraft, in mission order: udpout:HOST:PORT (we send first), "
                        "udpin:HOST:PORT (the vehicle sends first), tcp:HOST:PORT (a TCP serial port, e.g. SITL "
                        "SERIAL0 5760+10i; reconnects); KIND:HOST:P1-P2 is a range, KIND:HOST:P1-P2/STEP every "
                        "STEP-th port (tcp:127.0.0.1:5760-5930/10)")
    p.add_argument("--controller-links", nargs="+", default=None, metavar="CONN",
                   help="the group controllers' link to each aircraft, same forms (default: udpout links as given; "
                        "tcp and udpin links on the port 2 higher, SITL's SERIAL1 5762+10i, since a SITL serial port "
                        "serves one client; SERIAL2 5763+10i is left for MAVProxy)")
    p.set_defaults(func=run)


def add_station_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``fwswarm gcs`` and ``fwswarm run``."""
    p.add_argument("mission", help="mission YAML file")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default=None,
                   help="how the vehicles' clock runs (the ground station and controllers adapt; default: the "
                        "mission's mavlink.clock, else lockstep)")
    p.add_argument("--rate", type=float, default=None,
                   help="telemetry and control rate in Hz (default: 1 / the mission's control_period)")
    p.add_argument("--groups-per-process", type=int, default=None,
                   help="group controllers per controller process (default: spread over as many processes as cores)")
    p.add_argument("--adapter", default=None, choices=("auto", "speed_yawrate", "velocity", "arduplane"),
                   help="command adapter (default: the mission's mavlink.adapter, else auto)")
    p.add_argument("--no-dashboard", action="store_true", help="plain log lines and a progress line instead")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: a new folder for each run, "
                        "runs/<mission>-<method>-mavlink-seed<N>-<YYYYMMDD-HHMMSS>); refused if it already holds files, "
                        "unless --force")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it already holds files (a run's outputs are replaced)")


def default_out(m: Any) -> Path:
    """``runs/<mission>-<method>-mavlink-seed<N>``: the stem of a run's default folder (a new folder per run is
    :func:`gcs.report.outputs.new_run_dir` of it)."""
    from gcs.report.outputs import run_stem

    return Path("runs") / run_stem(m, "mavlink")


def run(args: argparse.Namespace) -> int:
    """``fwswarm gcs``: returns the exit status."""
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError

    try:
        m = load_mission(args.mission)
        vehicles = expand_vehicle_args(args.vehicles)
        ctl = getattr(args, "controller_links", None)
        args.controller_conns = expand_vehicle_args(ctl, "--controller-links") if ctl else None
        if len(vehicles) != m.n_uav:
            raise ValueError(f"--vehicles: {len(vehicles)} connections for the mission's {m.n_uav} aircraft")
        if args.controller_conns is not None and len(args.controller_conns) != m.n_uav:
            raise ValueError(f"--controller-links: {len(args.controller_conns)} connections for the mission's "
                             f"{m.n_uav} aircraft")
    except (MissionError, ValueError) as exc:
        sys.stderr.write(f"fwswarm gcs: {exc}\n")
        return 2
    args.clock = args.clock or m.mavlink_clock
    if m.mavlink_start == "ground" and args.clock != "realtime":
        sys.stderr.write(f"fwswarm gcs: {m.source}: mavlink.start: ground needs --clock realtime (the take-off runs "
                         "before the formation's t = 0, on the autopilots' own clocks)\n")
        return 2
    from gcs.report.outputs import claim_output_dir, release_if_empty

    out, why = claim_output_dir(args.out, args.force, default_out(m).name)
    if out is None:
        sys.stderr.write(f"fwswarm gcs: {why}\n")
        return 2
    try:
        return fly(m, args, vehicles, out)
    finally:
        release_if_empty(out)  # a station that could not start leaves no empty folder


def fly(m: Any, args: argparse.Namespace, vehicles: list[Connection], out: Path) -> int:
    """Run the ground station and its controllers; returns the exit status."""
    handlers = list(logging.getLogger().handlers)
    try:
        return _fly(m, args, vehicles, out)
    finally:
        for h in logging.getLogger().handlers:
            if h not in handlers:  # the log file of a station started by hand
                logging.getLogger().removeHandler(h)
                h.close()


def _fly(m: Any, args: argparse.Namespace, vehicles: list[Connection], out: Path) -> int:
    from gcs.controller.host import process_logging
    from gcs.dashboard.render import event_line

    rate = float(args.rate) if args.rate else 1.0 / m.time.control_period
    lockstep = args.clock == "lockstep"
    # lockstep: generous wall-clock timeouts (a loaded machine must not break the lockstep; a dead process
    # is detected by its exit and its silence in simulated time, not by these)
    cfg = StationConfig(rate=rate, lockstep=lockstep, frame_timeout=10.0 if lockstep else 2.0 / rate)
    st = GroundStation(m, cfg)
    try:
        host = StationHost(st, vehicles, out, args.clock, getattr(args, "controller_conns", None))
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"fwswarm gcs: {exc}\n")
        return 2  # nothing started, nothing written (not even the log)
    (out / "logs").mkdir(exist_ok=True)
    fold = process_logging(out / "logs" / "gcs.log")
    log.info("ground station: mission %s (%s, seed %d), %d aircraft in %d groups, %s clock at %g Hz, outputs in %s",
             m.name, m.method, m.seed, m.n_uav, m.structure.n_groups, args.clock, rate, out)
    log.info("links open: %d vehicles (%s), controller socket on port %d", len(vehicles),
             ", ".join(sorted({c.kind for c in vehicles})), host.ctl_sock.getsockname()[1])
    cores = os.cpu_count() or 1
    gpp = args.groups_per_process or max(1, math.ceil(st.n_groups / cores))
    adapter = args.adapter or m.mavlink_adapter
    stop = {"now": False}
    old = {}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["now"] = True

    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, on_signal)
    from gcs.dashboard.render import make_reporter

    reporter = make_reporter(not args.no_dashboard, stream=sys.stdout, out_dir=out)  # fwswarm run: stderr is the log
    wall0 = time.monotonic()
    outcome = "interrupted"
    try:
        host.start_controllers(args.mission, gpp, adapter, cfg.lockstep, frame_timeout=10.0 if cfg.lockstep else 0.5)
        outcome = host.run(reporter, stop)
    finally:
        wall = time.monotonic() - wall0
        log.info("flight ended (%s) at t = %.2f s after %.1f s wall; stopping the controllers", outcome, st.sim_time, wall)
        host.stop_controllers(0.5 if outcome == "interrupted" else 1.5)
        host.check_children()
        for ev in st.drain_events():
            host.events_f.write(json.dumps(ev.as_dict()) + "\n")
            log.info("event %s", event_line(ev))
        host.close()
        reporter.update(st.snapshot(wall_time=wall, realtime_factor=st.sim_time / wall if wall > 0 else 0.0,
                                    msgs_in_per_s=host.msgs_in / wall if wall > 0 else 0.0,
                                    msgs_out_per_s=host.msgs_out / wall if wall > 0 else 0.0, loss=host.loss(),
                                    clock=args.clock))
        reporter.close(interrupted=outcome == "interrupted")
        extra = {"process": host.process_stats(), "vehicle_links": vehicle_link_stats(st), "outcome": outcome,
                 "clock": args.clock, "rate_hz": rate,
                 "controller_failures": host.failed_children, "controllers": st.controller_summary()}
        try:
            write_outputs(st, out, wall_time_s=wall, figures=not args.no_figures and outcome != "interrupted",
                          extra=extra)
            log.info("outputs written to %s", out)
        except Exception:  # keep the logs that were written; say what failed
            log.exception("writing the outputs failed")
            outcome = outcome if outcome != "end" else "output writing failed"
        for line in fold.pending():
            log.info("%s", line)
        for sig, h in old.items():
            signal.signal(sig, h)
    if outcome == "interrupted":
        sys.stderr.write(f"fwswarm gcs: interrupted at t={st.sim_time:.2f} s; outputs in {out}\n")
        return 130
    if outcome != "end":
        sys.stderr.write(f"fwswarm gcs: {outcome}\n")
        return 1
    if host.failed_children:
        sys.stderr.write("fwswarm gcs: " + "; ".join(host.failed_children) + "\n")
        return 1
    return 0
