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
3. runs the event loop: telemetry into the station, frames closed, ticks and notices out, tlogs as ``--tlog``
   chooses (``tlog/net-GG.tlog`` per network: what the station sent, and with ``all`` what it received;
   ``tlog/controllers.tlog``), ``events.jsonl`` line by line, the dashboard;
4. at ``t_end`` (or on SIGINT / SIGTERM) stops the controllers and writes ``metrics.json``,
   ``trajectory.npz`` and the figures from the telemetry it received.

A station that falls behind says so and does not blame its peers: every byte is judged by when it was read off
its socket (the time of the read, not of the processing; ``GroundStation.arrival_time``), so a peer that kept
sending while the station was stopped or starved is not silent; signs of overload (the loop stalled, a socket
backlog, frames closed too late to use; :class:`OverloadWatch`) give an ``overloaded`` event and an OVERLOADED
note in the dashboard header and the progress lines, and shed the optional work first -- the dashboard refresh
(1 s), tlog and events flushing (5 s, 1 s) and, in real time, the planner (half rate) -- before the control loop; 5 s without a
sign give ``caught_up``.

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

from gcs.station.args import TLOG_CHOICES, add_station_arguments, default_out
from gcs.station.core import GroundStation, StationConfig
from gcs.station.rxbatch import DatagramBatch
from gcs.station.spawn import ForkedProcess, fork_controller
from gcs.station.wire import GCS_COMPID, GCS_SYSID, StationWire, overall_loss, vehicle_link_stats
from protocol.codec import Encoder
from protocol.connstr import Connection, companion_link, expand_connections
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import scan_network_datagram
from protocol.links import Link, SelectorSync, open_link
from protocol.rxfilter import split_by_source
from protocol.tlog import TlogWriter
from protocol.udp import nonblocking_udp_socket

__all__ = ["add_parser", "run", "expand_vehicle_args", "StationHost", "OverloadWatch", "write_outputs"]

log = logging.getLogger(__name__)

_SNAPSHOT_PERIOD = 0.25  # wall s
_FLUSH_PERIOD = 0.25  # wall s between tlog flushes (and the children check)
_SHED_SNAPSHOT_PERIOD = 1.0  # ... while overloaded (optional work first)
_SHED_FLUSH_PERIOD = 5.0
_UDP_BURST = 4096  # datagrams read from one socket per pass; a socket still full after it is a backlog
_TIMER_S = 0.02
"""Wall s between the loop's periodic work (:meth:`StationHost._timer_period`)."""
_FLYING_TIMER_S = 0.05
"""... once a lockstep flight runs, with every vehicle on a UDP address (a greeting is due once a second)."""
_LINGER_S = 0.001
"""Lockstep: wall s the station waits, once woken by a datagram, for the rest of its burst before it reads (unless
every vehicle network's socket is ready already): a frame's telemetry (one datagram per network) leaves the simulator
as a burst, the controllers' statuses leave each controller host as one, and read in one pass they cost one wake-up
and one batch instead of several (the station's CPU; a tick is needed only several ms later)."""


_NO_FRAME_S = 30.0
"""Wall seconds without a new frame, once flying, after which the station ends the flight."""
_NO_FRAME0_S = 630.0
"""The same before frame 1 (the flight runs), counted again from each aircraft that reaches GUIDED: the simulator
holds frame 0 until every aircraft's controller has answered it (its ``--start-timeout``, 600 s under ``fwswarm run``,
also counted from the last controller that answered), and the controllers' bring-up (heartbeat, version, stream
set-up, each ACK-checked and retried) of 360 aircraft on a loaded 2-core machine takes longer than 30 s after tick 0
(and of 1 980 aircraft more than 30 s on a quiet one: frame 0 had closed, the flight had not started)."""

MIN_GROUPS_PER_PROCESS = 4  # a controller process costs ~2 s of CPU to start (imports, compiled kernels), more
# than four groups of nine cost it per 50 s of lockstep flight (measured on mini.yaml: 1.9 s per process)


def default_groups_per_process(n_groups: int, cores: int) -> int:
    """Groups per controller process when ``--groups-per-process`` is not given: spread over as many processes
    as cores, but at least :data:`MIN_GROUPS_PER_PROCESS` groups in each (one process for a small mission)."""
    return max(1, math.ceil(n_groups / max(1, cores)), min(n_groups, MIN_GROUPS_PER_PROCESS))


class OverloadWatch:
    """Whether the ground station keeps up with its traffic (sans-I/O: fed what the host's loop sees).

    Signs of overload: the loop did not come round for ``stall_s`` wall seconds (the process was stopped or
    starved of CPU), a socket still held datagrams after a burst of reads (a backlog), frames the station
    closed too late to use (skipped). The first sign makes it *active* (:meth:`sign` returns the event's
    detail); :attr:`clear_after` seconds without one end it (:meth:`over` returns how long it lasted).

    Args:
        rate: the frame rate (Hz): a stall is longer than three frames, and at least 0.5 s.
        clear_after: wall seconds without a sign before the overload is over.
    """

    def __init__(self, rate: float, clear_after: float = 5.0, shed_planner: bool = True) -> None:
        self.stall_s = max(0.5, 3.0 / max(rate, 1e-9))
        self.shed_planner = shed_planner  # (never in lockstep: the planner's period is part of the flight there)
        self.clear_after = clear_after
        self.active = False
        self.why = ""
        self.since = math.nan
        self.last_sign = -math.inf
        self.count = 0
        """Overload episodes so far."""
        self.longest_stall_s = 0.0
        """The longest the host's loop did not come round (wall s; :meth:`stalled`)."""

    def stalled(self, now: float, gap_s: float) -> str | None:
        """The loop did not come round for ``gap_s`` wall seconds: a sign when longer than :attr:`stall_s`."""
        self.longest_stall_s = max(self.longest_stall_s, gap_s)
        return self.sign(now, f"its loop stalled for {gap_s:.1f} s") if gap_s > self.stall_s else None

    def sign(self, now: float, why: str) -> str | None:
        """A sign of overload at ``now`` (wall s); the detail of an ``overloaded`` event when one starts."""
        self.last_sign = now
        if self.active:
            return None
        self.active, self.why, self.since = True, why, now
        self.count += 1
        return (f"the ground station cannot keep up ({why}); shedding optional work: dashboard every "
                f"{_SHED_SNAPSHOT_PERIOD:g} s, tlog flush every {_SHED_FLUSH_PERIOD:g} s"
                + (", planner at half rate" if self.shed_planner else ""))

    def over(self, now: float) -> float | None:
        """Seconds the overload lasted, once it is over (``clear_after`` s without a sign); else None."""
        if not self.active or now - self.last_sign < self.clear_after:
            return None
        self.active = False
        return self.last_sign - self.since


def expand_vehicle_args(items: Sequence[str], what: str = "--vehicles") -> list[Connection]:
    """Connection strings, with ``KIND:HOST:P1-P2[/STEP]`` expanded to one per port
    (:func:`protocol.connstr.expand_connections`).

    Raises:
        ValueError: a malformed item (named).
    """
    return expand_connections(items, what)


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else 0


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n / 1e3:.0f} kB"


def written_summary(out: Path, tlog: str) -> str:
    """One line: how much was written where -- the outputs (metrics, trajectory, events, figures), the tlogs
    (with the ``--tlog`` choice) and the processes' logs."""
    tl, logs = _size(out / "tlog"), _size(out / "logs")
    rest = _size(out) - tl - logs
    return (f"fwswarm gcs: wrote {_mb(rest)} of outputs in {out}, {_mb(tl)} of tlogs (--tlog {tlog}) in "
            f"{out / 'tlog'}, {_mb(logs)} of logs in {out / 'logs'}")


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


class _ChildExit:
    """Selector key data of a controller process's pidfd: readable once the process has exited."""

    __slots__ = ("index",)

    def __init__(self, index: int) -> None:
        self.index = index


def _pidfd(pid: int) -> int | None:
    """A pidfd for ``pid`` (Linux 5.3+), or None where there is none (the periodic check then finds the exit)."""
    opener = getattr(os, "pidfd_open", None)
    if opener is None:
        return None
    try:
        return int(opener(pid))
    except OSError:
        return None


class StationHost:
    """The ground station's sockets, processes and files.

    Args:
        station: the sans-I/O station.
        vehicles: one connection per mission aircraft (``udpout``, ``udpin`` or ``tcp``).
        out_dir: output folder (tlog/, events.jsonl are written while flying).
        clock: ``lockstep`` or ``realtime`` (for the dashboard and the controllers).
        controller_links: the controllers' link to each aircraft (default :func:`protocol.connstr.companion_link`
            of each vehicle connection).
        tlog: what goes into ``tlog/`` (:data:`TLOG_CHOICES`): ``all`` every datagram the station sent and
            received, per vehicle network and on the controller link; ``station`` (default) the controller link
            and what the station sent to the vehicles, not the vehicles' telemetry (the trajectory holds their
            positions); ``none`` nothing.

    Raises:
        ValueError: wrong number of connections, or a vehicle's link cannot be opened (host unknown, port
            in use), naming the vehicle and its connection string. Nothing stays open.
    """

    def __init__(self, station: GroundStation, vehicles: list[Connection], out_dir: Path, clock: str,
                 controller_links: list[Connection] | None = None, tlog: str = "station") -> None:
        if tlog not in TLOG_CHOICES:
            raise ValueError(f"--tlog must be one of {', '.join(TLOG_CHOICES)}, got {tlog!r}")
        self.tlog = tlog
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
        self.addr_shared: dict[tuple[str, int], dict[int, int]] = {}
        """Addresses several vehicles share (``udpout:HOST:PORT#SYSID``): system id -> vehicle."""
        self.vaddr: dict[int, tuple[str, int]] = {}
        self.links: dict[int, Link] = {}
        """Per-vehicle links (tcp, udpin); udpout vehicles share their network's socket."""
        self.net_socks: list[socket.socket] = []
        try:
            for i, c in enumerate(vehicles):
                try:
                    if c.kind == "udpout":
                        addr = (socket.gethostbyname(c.host), c.port)
                        if c.sysid:
                            by_sys = self.addr_shared.setdefault(addr, {})
                            if c.sysid in by_sys:
                                raise ValueError(f"vehicles {by_sys[c.sysid]} and {i} are both {c}")
                            by_sys[c.sysid] = i
                        else:
                            if addr in self.addr_vehicle:
                                raise ValueError(f"vehicles {self.addr_vehicle[addr]} and {i} share {c}: name each "
                                                 "one's system id (udpout:HOST:PORT#SYSID)")
                            self.addr_vehicle[addr] = i
                        if addr in self.addr_vehicle and addr in self.addr_shared:
                            raise ValueError(f"vehicle {i} ({c}): an address is either one vehicle's or shared by "
                                             "vehicles named with #SYSID, not both")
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
        self._addr_row: dict[tuple[str, int], int] = {}
        """Each vehicle address's row of the batch's system id map (:class:`gcs.station.rxbatch.DatagramBatch`)."""
        self._row_addr: list[tuple[str, int]] = []
        vmap = []
        for addr, by_sys in self.addr_shared.items():
            row = [-1] * 256
            for sysid, i in by_sys.items():
                row[sysid] = i
            vmap.append(row)
            self._addr_row[addr] = len(self._row_addr)
            self._row_addr.append(addr)
        for addr, i in self.addr_vehicle.items():
            vmap.append([i] * 256)
            self._addr_row[addr] = len(self._row_addr)
            self._row_addr.append(addr)
        self.batch = DatagramBatch(np.array(vmap, dtype=np.int64).reshape(-1, 256))
        """The vehicles' datagrams of the read pass in progress (:meth:`_read_ready`)."""
        self._vehicle_socks = len({int(station.group[i]) for i in self.vaddr})
        """Network sockets that vehicle addresses send to."""
        self._linger = station.cfg.lockstep
        """Wait for the rest of a burst of telemetry before reading it (:data:`_LINGER_S`; lockstep only)."""
        station.names = [str(c) for c in vehicles]
        self.enc = Encoder(GCS_SYSID, GCS_COMPID, dialect=fwd)
        self.wire = StationWire(station, self.send_vehicle, self.send_controller)
        if self.addr_shared:
            first = {addr: min(by_sys.values()) for addr, by_sys in self.addr_shared.items()}
            self.wire.shared_with = [first.get(self.vaddr.get(i, ("", -1)), i) for i in range(n)]
        self.tlogs: list[TlogWriter | None] = [None] * self.n_groups
        """Per vehicle network: what the station sent (``station``), and received (``all``)."""
        self.ctl_tlog: TlogWriter | None = None
        self._tlog_rx = tlog == "all"
        if tlog != "none":
            (out_dir / "tlog").mkdir(parents=True, exist_ok=True)
            self.tlogs = [TlogWriter(out_dir / "tlog" / f"net-{g:02d}.tlog", append=False, buffered=True)
                          for g in range(self.n_groups)]
            self.ctl_tlog = TlogWriter(out_dir / "tlog" / "controllers.tlog", append=False, buffered=True)
        self.events_f = open(out_dir / "events.jsonl", "w", encoding="utf-8")
        self.procs: list[tuple[ForkedProcess, list[int], Path]] = []
        self.pidfds: list[int] = []
        """One pidfd per controller process where the kernel has them: the loop learns of an exit at once."""
        self.msgs_out = 0
        self.foreign_frames = 0
        """Runs of frames from a shared vehicle address whose system id names none of its vehicles (dropped)."""
        self.started_wall = time.monotonic()
        self.failed_children: list[str] = []
        self.overload = OverloadWatch(station.cfg.rate, shed_planner=not station.cfg.lockstep)
        """Whether the station keeps up (:class:`OverloadWatch`)."""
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
        if self.tlogs[g] is not None:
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
        if self.ctl_tlog is not None:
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
        """A datagram from a vehicle address on network ``g``'s socket: into the tlog (``--tlog all``) and the
        station, message by message."""
        key = (addr[0], addr[1])
        if key not in self._addr_row:
            return
        if self._tlog_rx:
            _write_datagram(self.tlogs[g], data, self._now_us())
        self._vehicle_datagram(data, key)

    def _read_vehicle(self, g: int, data: bytes, addr: tuple[str, int], t_read: float) -> None:
        """A datagram read off network ``g``'s socket at ``t_read``: into the tlog (``--tlog all``) and the batch of
        this read pass (:meth:`_flush_vehicles`)."""
        row = self._addr_row.get((addr[0], addr[1]))
        if row is None:
            return
        if self._tlog_rx:
            _write_datagram(self.tlogs[g], data, self._now_us())
        self.batch.add(data, row, t_read)

    def _flush_vehicles(self) -> None:
        """The batch of vehicle datagrams into the station (:meth:`gcs.station.wire.StationWire.on_vehicle_batch`):
        the usual traffic together, anything else datagram by datagram in its place."""
        batch = self.batch
        if not len(batch):
            return
        st = self.st

        def slow(d: int) -> None:
            st.arrival_time = batch.times[d]
            self._vehicle_datagram(batch.data[d], self._row_addr[batch.rows[d]])

        try:
            self.wire.on_vehicle_batch(batch, slow)
        finally:
            batch.clear()

    def _vehicle_datagram(self, data: bytes, key: tuple[str, int]) -> None:
        """A datagram from vehicle address ``key`` into the station, message by message (its tlog already written)."""
        i = self.addr_vehicle.get(key)
        if i is not None:
            self.wire.on_vehicle_data(i, data)
            return
        by_sys = self.addr_shared[key]
        runs = scan_network_datagram(data)  # the per-frame telemetry, in one walk
        if runs is not None:
            self.foreign_frames += self.wire.on_network_runs(runs, by_sys)
            return
        on_data = self.wire.on_vehicle_data
        for sysid, chunk in split_by_source(data):  # the vehicles behind one address, told apart by system id
            j = by_sys.get(sysid)
            if j is not None:
                on_data(j, chunk)
            else:
                self.foreign_frames += 1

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
        """Whole MAVLink frames from vehicle ``i`` (of group ``g``): into its network's tlog (``--tlog all``) and
        the station."""
        if self._tlog_rx:
            _write_datagram(self.tlogs[g], data, self._now_us())
        self.wire.on_vehicle_data(i, data)

    def _on_controller(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        if self.ctl_tlog is not None:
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
            p = fork_controller(cmd[3:], logf, cmd)  # (the words after `python -m gcs.cli.main`)
            self.procs.append((p, chunk, logf))
            fd = _pidfd(p.pid)
            if fd is not None:
                self.pidfds.append(fd)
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
        from gcs.dashboard.render import event_lines

        st = self.st
        sel = selectors.DefaultSelector()
        for g, s in enumerate(self.net_socks):
            sel.register(s, selectors.EVENT_READ, g)
        sel.register(self.ctl_sock, selectors.EVENT_READ, -1)
        for k, fd in enumerate(self.pidfds):
            sel.register(fd, selectors.EVENT_READ, _ChildExit(k))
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
        last_guided = 0
        last_tlog_flush = -math.inf
        watch = self.overload
        last_flush_events = -math.inf
        prev_loop: float | None = None
        try:
            while True:
                if stop.get("now"):
                    return "interrupted"
                now = time.monotonic()
                if prev_loop is not None:
                    self._overload_event(watch.stalled(now, now - prev_loop))
                prev_loop = now
                period = self._timer_period()
                wait = 0.01 if period <= _TIMER_S else min(period, max(0.0, last_timer + period - now))
                self._read_ready(sel, sync, wait)
                t = time.monotonic()
                self._overload_event(watch.stalled(t, t - now - wait))  # stopped in the select or the reads
                if watch.active:  # behind: read everything that is waiting before judging anyone's silence
                    drain_end = time.monotonic() + 0.2
                    while self._read_ready(sel, sync, 0.0) and time.monotonic() < drain_end:
                        pass
                st.arrival_time = None
                now = time.monotonic()
                if now - prev_loop > watch.stall_s + 0.01:  # stopped after the reads: what came meanwhile first
                    self._overload_event(watch.stalled(now, now - prev_loop))
                    drain_end = now + 0.2
                    while self._read_ready(sel, sync, 0.0) and time.monotonic() < drain_end:
                        pass
                    now = time.monotonic()
                skipped = st.frames_skipped
                while True:
                    f = st.closable(now)
                    if f < 0:
                        break
                    self._send_groups(st.close_frame(f, now))
                    if f >= end_frame:
                        st.final_ms = st.frame_ms(end_frame)
                        self._await_final_status(sel, sync, st.final_ms)
                        return "end"
                if st.frames_skipped > skipped:
                    self._overload_sign(now, f"{st.frames_skipped - skipped} frames closed too late to use")
                lasted = watch.over(now)
                if lasted is not None:
                    st.shed = False
                    st.event("caught_up", -1, f"the ground station keeps up again (overloaded for {lasted:.1f} s)")
                    log.info("caught up after %.1f s of overload", lasted)
                if now - last_timer >= period:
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
                new_events = st.drain_events()
                for ev in new_events:
                    self.events_f.write(json.dumps(ev.as_dict()) + "\n")
                for line in event_lines(new_events):
                    log.info("event %s", line)
                if new_events or now - last_flush_events >= _SHED_SNAPSHOT_PERIOD:  # shed: at most once a second
                    if not watch.active or now - last_flush_events >= _SHED_SNAPSHOT_PERIOD:
                        last_flush_events = now
                        self.events_f.flush()
                if st.require_all and st.not_up:  # mavlink.require_all: the first aircraft not brought up stops it
                    return next(iter(st.not_up.values())) + " (mavlink.require_all)"
                if now - last_children >= _FLUSH_PERIOD:
                    last_children = now
                    if not watch.active or now - last_tlog_flush >= _SHED_FLUSH_PERIOD:
                        last_tlog_flush = now
                        for tl in [*self.tlogs, self.ctl_tlog]:
                            if tl is not None:
                                tl.flush()
                    self.check_children()
                    if st.closed < 1:  # until the flight runs, the bring-up is progress too
                        guided = st.guided_count()
                        if guided > last_guided:
                            last_guided, last_progress = guided, now
                    if st.closed > last_closed:
                        last_closed, last_progress = st.closed, now
                    elif st._started_ticks and now - last_progress > (_NO_FRAME_S if st.closed >= 1 else _NO_FRAME0_S):
                        return f"the vehicles sent no frame for {now - last_progress:.0f} s"
                if now - last_snap >= (_SHED_SNAPSHOT_PERIOD if watch.active else _SNAPSHOT_PERIOD):
                    last_snap = now
                    dt = now - rate_t
                    if dt >= 1.0:
                        rtf = (st.sim_time - rate_sim) / dt
                        in_s, out_s = (self.msgs_in - rate_in) / dt, (self.msgs_out - rate_out) / dt
                        rate_t, rate_sim, rate_in, rate_out = now, st.sim_time, self.msgs_in, self.msgs_out
                    reporter.update(st.snapshot(
                        wall_time=now - self.started_wall, realtime_factor=rtf, msgs_in_per_s=in_s,
                        msgs_out_per_s=out_s, loss=self.loss(), clock=self.clock, notes=self.notes()))
        finally:
            sel.close()

    def _await_final_status(self, sel: selectors.BaseSelector, sync: SelectorSync, ms: int,
                            timeout: float = 2.0) -> None:
        """Read until every running controller has reported its status at the mission's last frame (``ms``,
        time_boot_ms), for at most ``timeout`` s: each controller sends one when it computes that frame, so
        that metrics.json counts every controller's frames to the same frame, not to whichever status
        happened to arrive before the flight ended."""
        deadline = time.monotonic() + timeout
        while self.st.controllers_behind(ms):
            if time.monotonic() >= deadline:
                log.warning("no final status from the controllers of groups %s within %.1f s (their counts in "
                            "metrics.json are from an earlier frame)", self.st.controllers_behind(ms), timeout)
                return
            self._read_ready(sel, sync, 0.01)

    def _read_ready(self, sel: selectors.BaseSelector, sync: SelectorSync, timeout: float) -> int:
        """Read every socket and link that is ready within ``timeout`` s into the station; returns how many were.
        Every byte is judged by when it was read off its socket (``GroundStation.arrival_time``), not by when it
        is processed."""
        st = self.st
        ready = sel.select(timeout)
        if timeout > 0 and self._linger and ready and self._vehicle_socks_ready(ready) < self._vehicle_socks:
            time.sleep(_LINGER_S)  # the rest of the burst is on its way (_LINGER_S; a controllers' burst too)
            ready = sel.select(0)
        count = 0
        for _ in range(_UDP_BURST):
            count += len(ready)
            if not self._read_round(sel, sync, ready):
                break
            ready = sel.select(0)  # the vehicle sockets still holding datagrams (and whatever came meanwhile)
            if not ready:
                break
        else:
            self._overload_sign(time.monotonic(), f"a backlog of more than {_UDP_BURST} datagrams on one socket")
        # the vehicles' datagrams of this pass together (their order among themselves kept; the controllers' were
        # read on another socket, in an order the kernel chose, and nothing of theirs depends on them)
        self._flush_vehicles()
        st.arrival_time = None
        return count

    def _read_round(self, sel: selectors.BaseSelector, sync: SelectorSync,
                    ready: list[tuple[selectors.SelectorKey, int]]) -> bool:
        """One round of :meth:`_read_ready` over the ``ready`` keys: one datagram from each vehicle network's socket
        (it gets one per network and frame: reading until it is empty cost a failed call, an exception, per socket
        and pass), the controllers' socket until it is empty, every ready link. Returns whether a vehicle socket gave
        a datagram (it may hold more: another round)."""
        st = self.st
        more = False
        for key, events in ready:
            t_read = time.monotonic()
            st.arrival_time = t_read
            data_key = key.data
            if isinstance(data_key, _ChildExit):  # a controller process exited: judged now, not at the next check
                sel.unregister(key.fileobj)
                self.check_children()
                continue
            if isinstance(data_key, tuple):  # a vehicle's own link (tcp, udpin)
                self._on_link(data_key[1], events, sync)
                continue
            sock = key.fileobj
            if data_key >= 0:
                try:
                    data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                except OSError:  # (BlockingIOError, InterruptedError: nothing after all)
                    continue
                self._read_vehicle(data_key, data, addr, t_read)
                more = True
                continue
            for _ in range(_UDP_BURST):
                try:
                    data, addr = sock.recvfrom(65535)  # type: ignore[union-attr]
                except OSError:  # (BlockingIOError, InterruptedError: empty)
                    break
                self._on_controller(data, addr, t_read)
            else:
                self._overload_sign(t_read, f"a backlog of more than {_UDP_BURST} datagrams on one socket")
        return more

    def _timer_period(self) -> float:
        """Wall s between the loop's periodic work (greetings, assignment repeats, link polls, tick 0):
        :data:`_TIMER_S`; :data:`_FLYING_TIMER_S` in a lockstep flight without links of their own (nothing of it
        is then waited for, and a loop that wakes for it costs CPU every time)."""
        st = self.st
        return _FLYING_TIMER_S if st.cfg.lockstep and st.flying and st.closed >= 1 and not self.links else _TIMER_S

    @staticmethod
    def _vehicle_socks_ready(ready: list[tuple[selectors.SelectorKey, int]]) -> int:
        """How many of the vehicle networks' sockets are among ``ready``."""
        return sum(1 for key, _ in ready if type(key.data) is int and key.data >= 0)

    def _overload_sign(self, now: float, why: str) -> None:
        """A sign that the station falls behind: the ``overloaded`` event when it starts, and shed optional work."""
        self._overload_event(self.overload.sign(now, why))

    def _overload_event(self, detail: str | None) -> None:
        if detail is not None:
            self.st.shed = True
            self.st.event("overloaded", -1, detail)
            log.warning("%s", detail)

    def notes(self) -> tuple[str, ...]:
        """What the dashboard header and the progress lines say beside the numbers: overload, aircraft not up."""
        out = []
        if self.overload.active:
            out.append(f"OVERLOADED: {self.overload.why}")
        if self.st.not_up:
            first = next(iter(self.st.not_up.values()))
            more = len(self.st.not_up) - 1
            out.append(f"not up: {first}" + (f" (+{more} more)" if more else ""))
        return tuple(out)

    def loss(self) -> float:
        """Overall loss: the share of packets lost, from sequence gaps, over every link the station hears
        (each vehicle's link and the controllers')."""
        return overall_loss(self.st, self.wire)

    def close(self) -> None:
        """Close sockets and logs (idempotent)."""
        for s in [*self.net_socks, self.ctl_sock]:
            s.close()
        self.net_socks = []
        for fd in self.pidfds:
            os.close(fd)
        self.pidfds = []
        for link in self.links.values():
            link.close()
        for t in [*self.tlogs, self.ctl_tlog]:
            if t is not None:
                t.close()
        self.tlogs = [None] * self.n_groups
        self.ctl_tlog = None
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
    if r == 0:  # the flight ended before its first record: what is known, no indicators (nothing to measure)
        doc = {"name": m.name, "method": m.method, "seed": m.seed, "transport": "mavlink", "records": 0,
               "sim_time_s": st.sim_time, "wall_time_s": wall_time_s,
               "note": "no frame was recorded: no trajectory, figures or Table I indicators", **extra}
        staging = OutputStaging(out)
        try:
            write_json(staging.path("metrics.json"), doc)
            staging.commit()
        finally:
            staging.discard()
        return doc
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
    qr = st.qr(t)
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


def run(args: argparse.Namespace) -> int:
    """``fwswarm gcs``: returns the exit status."""
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError, mavlink_group_problem

    try:
        m = load_mission(args.mission)
        why = mavlink_group_problem(m.structure.n_groups, args.mission)
        if why is not None:
            raise MissionError(why)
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
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        sys.stderr.write(f"fwswarm gcs: --speedup must be a positive number, got {args.speedup}\n")
        return 2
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
    from gcs.dashboard.render import event_lines

    rate = float(args.rate) if args.rate else 1.0 / m.time.control_period
    lockstep = args.clock == "lockstep"
    # lockstep: generous wall-clock timeouts (a loaded machine must not break the lockstep; a dead process
    # is detected by its exit and its silence in simulated time, not by these)
    cfg = StationConfig(rate=rate, lockstep=lockstep, frame_timeout=10.0 if lockstep else 2.0 / rate,
                        speedup=args.speedup)
    st = GroundStation(m, cfg)
    try:
        host = StationHost(st, vehicles, out, args.clock, getattr(args, "controller_conns", None),
                           tlog=getattr(args, "tlog", "station"))
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"fwswarm gcs: {exc}\n")
        return 2  # nothing started, nothing written (not even the log)
    (out / "logs").mkdir(exist_ok=True)
    fold = process_logging(out / "logs" / "gcs.log")
    log.info("ground station: mission %s (%s, seed %d), %d aircraft in %d groups, %s clock at %g Hz, outputs in %s",
             m.name, m.method, m.seed, m.n_uav, m.structure.n_groups, args.clock, rate, out)
    log.info("links open: %d vehicles (%s), controller socket on port %d", len(vehicles),
             ", ".join(sorted({c.kind for c in vehicles})), host.ctl_sock.getsockname()[1])
    gpp = args.groups_per_process or default_groups_per_process(st.n_groups, os.cpu_count() or 1)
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
        last = st.drain_events()
        for ev in last:
            host.events_f.write(json.dumps(ev.as_dict()) + "\n")
        for line in event_lines(last):
            log.info("event %s", line)
        host.close()
        reporter.update(st.snapshot(wall_time=wall, realtime_factor=st.sim_time / wall if wall > 0 else 0.0,
                                    msgs_in_per_s=host.msgs_in / wall if wall > 0 else 0.0,
                                    msgs_out_per_s=host.msgs_out / wall if wall > 0 else 0.0, loss=host.loss(),
                                    clock=args.clock))
        reporter.close(interrupted=outcome == "interrupted")
        extra = {"process": host.process_stats(), "vehicle_links": vehicle_link_stats(st, host.wire), "outcome": outcome,
                 "overload": {"episodes": host.overload.count, "frames_skipped": st.frames_skipped,
                              "longest_stall_s": round(host.overload.longest_stall_s, 3)},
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
    sys.stdout.write(written_summary(out, host.tlog) + "\n")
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
