"""``fwswarm controller``: host K group controllers in one process (the thin I/O around
:class:`gcs.controller.group.GroupController`).

The ground station writes an *assignment file* (JSON) and starts one or more controller processes on it::

    {"gcs": "udpout:127.0.0.1:PORT",          # the ground station's controller socket
     "rate": 20.0, "lockstep": true, "tick_every": 1, "adapter": "auto", "frame_timeout": 2.0,
     "groups": {"0": ["udpout:127.0.0.1:14600", ...], "1": [...]}}   # member links, in block order

Each hosted controller has its own sockets -- one towards the ground station, one shared by its ``udpout``
members and one link per ``tcp`` / ``udpin`` member (:mod:`protocol.links`: a TCP link reconnects with
backoff when the autopilot's serial port closes, a udpin link answers whoever sent last) -- its own MAVLink
encoders and parsers and its own state; controllers in one process share nothing but the event loop
(``selectors``). A member whose link goes down is not waited for until it reports again. The loop: read
every readable socket, hand the messages to their controller, compute every controller whose frame is
ready, send, and run the timers (heartbeats, status, retries) every 20 ms. SIGINT and SIGTERM stop it; so
does the death of the parent process (the ground station), checked every second.

Exit status: 0 after SIGTERM or a parent exit, 130 after SIGINT, 2 for invalid arguments.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import selectors
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

from gcs.controller.group import CONTROLLER_COMPONENT, VEHICLE_LINK_SYSID, GroupController, warm_up
from protocol.codec import Encoder, Parser
from protocol.connstr import Connection, parse_connection
from protocol.dialects import fwswarm as fwd
from protocol.links import Link, SelectorSync, open_link
from protocol.rxfilter import split_by_source
from protocol.udp import nonblocking_udp_socket

__all__ = ["add_parser", "run", "ControllerHost", "HostedController", "FoldRepeats", "process_logging"]

log = logging.getLogger(__name__)

_TIMER_PERIOD = 0.02  # wall s: frames that became ready by a timeout are computed at least this often
_POLL_PERIOD = 0.1
"""Wall s between two calls of each controller's timers (heartbeats 1 s, status 0.2 s, bring-up retries 0.5 s):
every 20 ms before, which cost 110 controllers of a 1 980-aircraft host about as much as their frames."""
_LINGER_S = 0.001
"""Lockstep: wall s a controller host waits, once woken by a datagram, for the rest of its burst before it reads
(unless every network socket it serves is ready already): a frame's telemetry leaves the simulator as one burst of
one datagram per network, and read in one pass it costs the host one wake-up instead of several, and the simulator
no switch to the host after each datagram it sends."""

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
"""The log-file line of the station and controller processes (one record a line, wall time first)."""


class FoldRepeats(logging.Filter):
    """Fold repeated warnings and errors: the first record of a kind (logger, level, message template, i.e.
    ``record.msg`` before its arguments) passes; the next ones within ``window_s`` seconds are counted, not
    written, and the first one after the window passes with the count appended ("... (and 359 more like this
    in 5 s)"). INFO and DEBUG records always pass (bring-up steps and events are each their own line).
    :meth:`pending` says what is still counted, for a last line at exit."""

    def __init__(self, window_s: float = 5.0) -> None:
        super().__init__()
        self.window_s = float(window_s)
        self._kinds: dict[tuple[str, int, str], list[float]] = {}  # kind -> [window start (s), folded count]

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        key = (record.name, record.levelno, str(record.msg))
        seen = self._kinds.get(key)
        if seen is not None and record.created - seen[0] < self.window_s:
            seen[1] += 1
            return False
        if seen is not None and seen[1]:
            record.msg = f"{record.msg} (and {int(seen[1])} more like this in the {self.window_s:g} s before)"
        self._kinds[key] = [record.created, 0]
        return True

    def pending(self) -> list[str]:
        """One line per kind with folded records not yet reported."""
        return [f"{int(n)} more like '{msg}' ({logging.getLevelName(level)}, {name}) folded"
                for (name, level, msg), (_, n) in self._kinds.items() if n]


def process_logging(log_file: Path | None = None) -> FoldRepeats:
    """The logging of a station or controller process: INFO and above (at least) written one line each, with
    :class:`FoldRepeats` on every handler of the root logger.

    Without ``log_file`` the process's stderr is its log (a controller's, ``fwswarm run``'s ground station): the
    root level is lowered to INFO if it was higher. With ``log_file`` (a ground station started by hand, its
    stderr the user's terminal) the handlers already there keep their level and INFO and above also go to
    ``log_file`` (appended) -- unless stderr already is that file, as under ``fwswarm run``.
    Returns the filter (its :meth:`FoldRepeats.pending` lines belong at the end of the log).
    """
    root = logging.getLogger()
    fold = FoldRepeats()
    if log_file is not None and not _stderr_is(log_file):
        for h in root.handlers:
            if h.level < root.level:
                h.setLevel(root.level)
        fh = logging.FileHandler(log_file, encoding="utf-8")
        fh.setLevel(logging.INFO)
        fh.setFormatter(logging.Formatter(LOG_FORMAT))
        root.addHandler(fh)
    else:
        for h in root.handlers:
            if isinstance(h, logging.StreamHandler) and h.formatter is not None:
                h.setFormatter(logging.Formatter(LOG_FORMAT))
    if root.level > logging.INFO or root.level == logging.NOTSET:
        root.setLevel(logging.INFO)
    for h in root.handlers:
        h.addFilter(fold)
    return fold


def _stderr_is(path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(sys.stderr.fileno()), os.stat(path))
    except (OSError, ValueError, AttributeError):
        return False


class HostedController:
    """One :class:`GroupController` with its sockets, encoders and parsers."""

    def __init__(self, ctl: GroupController, gcs: Connection, links: list[Connection]) -> None:
        self.ctl = ctl
        self.gcs_addr = gcs.address
        self.gcs_sock = nonblocking_udp_socket("127.0.0.1" if gcs.host in ("127.0.0.1", "localhost") else "0.0.0.0")
        self.gcs_enc = Encoder(ctl.sysid, CONTROLLER_COMPONENT, dialect=fwd)
        self.gcs_parser = Parser(fast=True, dialect=fwd)
        self.veh_enc = Encoder(VEHICLE_LINK_SYSID, CONTROLLER_COMPONENT)
        self.conns = links
        self.udp_sock: socket.socket | None = None
        self.udp_addr: dict[tuple[str, int], int] = {}
        self.udp_shared: dict[tuple[str, int], dict[int, int]] = {}
        """Addresses several members share (``udpout:HOST:PORT#SYSID``): system id -> member."""
        self.udp_parser = Parser(fast=True)
        self.links: dict[int, Link] = {}
        """Per-member links (tcp, udpin); udpout members share :attr:`udp_sock`."""
        self.member_addr: dict[int, tuple[str, int]] = {}
        self.msgs_in = 0
        self.msgs_out = 0
        try:
            for k, c in enumerate(links):
                if c.kind == "udpout":
                    if self.udp_sock is None:
                        local = "127.0.0.1" if c.host in ("127.0.0.1", "localhost") else "0.0.0.0"
                        self.udp_sock = nonblocking_udp_socket(local)
                    addr = (socket.gethostbyname(c.host), c.port)
                    if c.sysid:
                        self.udp_shared.setdefault(addr, {})[c.sysid] = k
                    else:
                        self.udp_addr[addr] = k
                    self.member_addr[k] = addr
                else:
                    self.links[k] = open_link(c, name=f"group {ctl.group} member {k} link {c}")
        except BaseException:
            self.close()
            raise

    def sockets(self) -> list[tuple[socket.socket, str, int]]:
        """``(socket, role, member)`` of the fixed sockets (role ``gcs``, ``udp``); the per-member links'
        sockets change (see :meth:`sync_links`)."""
        out = [(self.gcs_sock, "gcs", -1)]
        if self.udp_sock is not None:
            out.append((self.udp_sock, "udp", -1))
        return out

    def sync_links(self, sync: SelectorSync, now: float | None = None) -> None:
        """Start due (re)connections (with ``now``), handle link state changes, update the selector."""
        for k, link in self.links.items():
            if now is not None:
                link.poll(now)
            self._link_events(k, link)
            sync.sync(link, (self, "link", k))

    def _link_events(self, k: int, link: Link) -> None:
        for ev in link.drain_events():
            if ev == "down" and 0 <= k < len(self.ctl.members):
                m = self.ctl.members[k]
                if m is not None:
                    m.silent = True  # not waited for until it reports again

    def send(self, dest: Any, msg: Any) -> None:
        """Encode and send ``msg`` to ``"gcs"``, a peer address on the ground-station socket, or member k."""
        self.send_many(dest, [msg])

    def send_many(self, dest: Any, msgs: list[Any]) -> None:
        """Encode ``msgs`` and send them to ``dest`` (see :meth:`send`) in one datagram (one write on a TCP
        link), so that a lockstep autopilot handles all of them before it decides whether the frame is
        answered (the ArduPlane adapter sends two commands per frame)."""
        if not msgs:
            return
        try:
            if dest == "gcs" or isinstance(dest, tuple):
                data = b"".join(self.gcs_enc.encode(m) for m in msgs)
                self.gcs_sock.sendto(data, self.gcs_addr if dest == "gcs" else dest)
            else:
                data = b"".join(self.veh_enc.encode(m) for m in msgs)
                k = int(dest)
                link = self.links.get(k)
                if link is not None:
                    if not link.send(data):
                        return
                elif k in self.member_addr and self.udp_sock is not None:
                    self.udp_sock.sendto(data, self.member_addr[k])
                else:
                    return
            self.msgs_out += len(msgs)
        except OSError as exc:  # a peer went away: the monitor sees it; keep flying the others
            log.debug("group %d: send to %s failed: %s", self.ctl.group, dest, exc)

    def read(self, sock: Any, role: str, k: int, now: float, events: int = selectors.EVENT_READ) -> None:
        """Drain ``sock`` (role ``gcs`` or ``udp``) or member ``k``'s link (role ``link``) and feed its
        messages to the controller."""
        ctl = self.ctl
        if role == "link":
            link = self.links[k]
            for chunk in link.on_ready(events, now):
                self._member_data(k, chunk, now)
            self._link_events(k, link)
            return
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                log.debug("group %d: receive error on %s: %s", ctl.group, role, exc)
                return
            if role == "gcs":
                for msg in self.gcs_parser.feed(data):
                    self.msgs_in += 1
                    for dest, r in ctl.on_gcs_message(msg, addr, now):
                        self.send(dest, r)
                continue
            key = (addr[0], addr[1])
            member = self.udp_addr.get(key)
            if member is not None:
                self._member_data(member, data, now)
                continue
            by_sys = self.udp_shared.get(key)
            if by_sys is not None:  # members behind one address (one endpoint per network): by system id
                taken = ctl.on_network_data(by_sys, data)  # the per-frame telemetry, in one walk
                if taken is not None:
                    self.msgs_in += taken
                    continue
                got = ctl.on_network_frames(by_sys, data, now)  # ArduPlane's telemetry, COMMAND_ACKs, ...
                if got is not None:
                    self.msgs_in += got[0]
                    for dest, r in got[1]:
                        self.send(dest, r)
                    continue
                for sysid, chunk in split_by_source(data):
                    member = by_sys.get(sysid)
                    if member is not None:
                        self._member_data(member, chunk, now)

    def _member_data(self, member: int, data: bytes, now: float) -> None:
        """Whole MAVLink frames from member ``member``'s link."""
        n, replies = self.ctl.on_member_data(member, data, self.udp_parser, now)
        self.msgs_in += n
        for dest, r in replies:
            self.send(dest, r)

    def step(self, now: float) -> None:
        """Compute the controller's frame if it is ready."""
        ms = self.ctl.ready(now)
        if ms >= 0:
            batch: dict[Any, list[Any]] = {}
            for dest, msg in self.ctl.compute(ms, now):
                batch.setdefault(dest, []).append(msg)
            joined: dict[tuple[str, int], list[bytes]] = {}
            for dest, msgs in batch.items():
                addr = self.member_addr.get(dest) if self.udp_shared and type(dest) is int else None
                if addr is not None and addr in self.udp_shared:  # one datagram for every member behind it
                    enc = self.veh_enc.encode
                    joined.setdefault(addr, []).extend(enc(m) for m in msgs)
                    self.msgs_out += len(msgs)
                else:
                    self.send_many(dest, msgs)
            for addr, frames in joined.items():
                try:
                    assert self.udp_sock is not None
                    self.udp_sock.sendto(b"".join(frames), addr)
                except OSError as exc:  # the simulator went away: the monitor sees it
                    log.debug("group %d: send to %s failed: %s", self.ctl.group, addr, exc)

    def timers(self, now: float) -> None:
        """Heartbeats, status, bring-up retries."""
        greeted: set[tuple[str, int]] = set()
        for dest, msg in self.ctl.poll(now):
            if self.udp_shared and type(dest) is int and msg.get_type() == "HEARTBEAT":
                addr = self.member_addr.get(dest)
                if addr in self.udp_shared:  # one HEARTBEAT reaches every member behind a shared address
                    if addr in greeted:
                        continue
                    greeted.add(addr)
            self.send(dest, msg)

    def close(self) -> None:
        """Close every socket and link (idempotent)."""
        for s, _, _ in self.sockets():
            s.close()
        for link in self.links.values():
            link.close()


class ControllerHost:
    """The event loop over K hosted controllers.

    Args:
        controllers: the controllers with their sockets.
        parent_pid: stop when this process is no longer our parent (None: never).
    """

    def __init__(self, controllers: list[HostedController], parent_pid: int | None = None) -> None:
        self.controllers = controllers
        self.parent_pid = parent_pid
        self._stop = False
        self.stop_reason = ""

    def stop(self, reason: str) -> None:
        """Ask :meth:`run` to return."""
        self._stop = True
        self.stop_reason = reason

    def run(self) -> None:
        """Serve until :meth:`stop`."""
        sel = selectors.DefaultSelector()
        sync = SelectorSync(sel)
        for h in self.controllers:
            for s, role, k in h.sockets():
                sel.register(s, selectors.EVENT_READ, (h, role, k))
            h.sync_links(sync, time.monotonic())
        last_timer = last_poll = 0.0
        last_parent = time.monotonic()
        linger = bool(self.controllers) and all(h.ctl.lockstep for h in self.controllers)
        n_udp = sum(1 for h in self.controllers for _, role, _ in h.sockets() if role == "udp")  # network sockets
        try:
            while not self._stop:
                now = time.monotonic()
                timeout = max(0.0, _TIMER_PERIOD - (now - last_timer))
                events = sel.select(timeout)
                if linger and events and 0 < sum(1 for key, _ in events if key.data[1] == "udp") < n_udp:
                    time.sleep(_LINGER_S)  # the rest of the burst is on its way
                    events = sel.select(0)
                now = time.monotonic()
                touched: list[HostedController] = []
                for key, ev in events:
                    h, role, k = key.data
                    h.read(key.fileobj, role, k, now, ev)
                    if h not in touched:
                        touched.append(h)
                for h in touched:
                    h.step(now)
                    if h.links:
                        h.sync_links(sync)
                if now - last_timer >= _TIMER_PERIOD:
                    last_timer = now
                    polling = now - last_poll >= _POLL_PERIOD
                    if polling:
                        last_poll = now
                    for h in self.controllers:
                        if polling:
                            h.timers(now)
                        h.step(now)  # frames that became ready by timeout
                        if h.links:
                            h.sync_links(sync, now)
                if self.parent_pid is not None and now - last_parent > 1.0:
                    last_parent = now
                    if os.getppid() != self.parent_pid:
                        self.stop("the ground station (parent process) exited")
        finally:
            sel.close()
            for h in self.controllers:
                h.close()


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm controller``."""
    p = subparsers.add_parser("controller", help="host group controllers (started by the ground station)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file (gains, limits, method)")
    p.add_argument("--assign", required=True, help="assignment JSON written by the ground station")
    p.add_argument("--groups", default=None, help="comma-separated group ids to host (default: all in the file)")
    p.add_argument("--parent-pid", type=int, default=None, help="exit when this process is no longer the parent")
    p.set_defaults(func=run)


def build_controllers(mission: Any, assign: dict[str, Any], groups: list[int]) -> list[HostedController]:
    """The hosted controllers for ``groups`` from an assignment mapping.

    Raises:
        ValueError: for an assignment that names no such group or has a bad connection string.
    """
    gcs = parse_connection(assign["gcs"])
    out = []
    for g in groups:
        links = assign["groups"].get(str(g))
        if links is None:
            raise ValueError(f"assignment has no group {g}")
        ctl = GroupController(g, mission, rate=float(assign.get("rate", 20.0)),
                              lockstep=bool(assign.get("lockstep", True)),
                              frame_timeout=float(assign.get("frame_timeout", 2.0)),
                              tick_every=int(assign.get("tick_every", 1)), adapter=str(assign.get("adapter", "auto")))
        out.append(HostedController(ctl, gcs, [parse_connection(c) for c in links]))
    return out


def run(args: argparse.Namespace) -> int:
    """``fwswarm controller``: returns the exit status."""
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError

    fold = process_logging()
    try:
        mission = load_mission(args.mission)
        assign = json.loads(Path(args.assign).read_text())
        groups = ([int(g) for g in args.groups.split(",")] if args.groups
                  else sorted(int(g) for g in assign["groups"]))
        hosted = build_controllers(mission, assign, groups)
    except (MissionError, ValueError, KeyError, OSError) as exc:
        sys.stderr.write(f"fwswarm controller: {exc}\n")
        log.error("invalid arguments: %s", exc)
        return 2
    log.info("mission %s loaded, assignment %s read: groups %s, gcs %s, rate %g Hz, %s", mission.name, args.assign,
             groups, assign["gcs"], float(assign.get("rate", 20.0)),
             "lockstep" if assign.get("lockstep", True) else "real time")
    t0 = time.monotonic()
    warm_up()  # compiled kernels loaded before the first frame, not during it
    log.info("compiled kernels ready after %.1f s", time.monotonic() - t0)
    host = ControllerHost(hosted, args.parent_pid)
    status = {"code": 0}

    def on_signal(signum: int, _frame: Any) -> None:
        status["code"] = 130 if signum == signal.SIGINT else 0
        host.stop(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    log.info("hosting %d group controllers: %s", len(hosted), groups)
    host.run()
    log.info("controllers %s stopped (%s)", groups, host.stop_reason)
    for line in fold.pending():
        log.info("%s", line)
    return status["code"]
