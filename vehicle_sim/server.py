"""UDP server hosting N simulated autopilots in one process: the thin I/O around :class:`AutopilotCore`.

Each aircraft ``i`` is its own MAVLink endpoint on ``host:base_port + i`` (component id 1). An
endpoint learns its peers from incoming packets (MAVProxy, MAVSDK and controllers send first) and
sends telemetry to every peer heard within ``peer_timeout`` seconds (wall clock). With
``SimConfig.tcp_base`` / ``udp_client_base`` every aircraft also serves SITL-like TCP serial ports and
UDP client destinations (:mod:`vehicle_sim.serial_links`), waited on in the same epoll.

One frame (:meth:`VehicleSim.step_frame`)::

    launch the aircraft due (late groups; powered off before: they send and answer nothing)
    send frame k telemetry (time_boot_ms = k * 1000 / rate) and queued broadcasts
    lockstep: while a live controller exists (see vehicle_sim.clock): receive and handle input
              until every live controller answered frame k or the wall-clock timeout marks the
              missing ones silent (free-running); while none exists: receive and handle input
              until one frame period (divided by speedup) of wall time has passed (paced);
              frame 0 is additionally held until ``wait_controllers`` aircraft have a controller, and a
              frame in which aircraft were launched until each of them has one (``launch_timeout``)
    realtime: receive and handle input until the wall-clock time of frame k + 1 (scaled by speedup)
    physics: substeps of dt (collisions every substep), then k += 1

Input is read one datagram per readable endpoint per poll (level-triggered epoll); an endpoint
still readable at the next poll (a burst, a flood) is drained up to ``_BURST`` datagrams at once, so
a flood on one port delays nobody by more than the time to parse it. :meth:`stop` (e.g. from a
SIGINT/SIGTERM handler) ends the current wait within ``_STOP_POLL`` s; the interrupted frame is
not stepped.

Running in the background (for tests and the ground station)::

    sim = VehicleSim(SimConfig(count=9, base_port=0))
    sim.open()                      # binds every port (PortInUseError names host:port)
    thread = sim.start_background(duration=None)
    ...                             # talk to sim.ports[i]
    sim.stop(); thread.join()

or as a subprocess: ``fwswarm vehicles --count 9 --base-port 14600 --clock realtime``.
"""

from __future__ import annotations

import bisect
import itertools
import logging
import os
import select
import socket
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol._layout import x25_table
from protocol.batch import BatchEncoder, scan_datagram, unpack_payloads
from protocol.codec import Parser
from protocol.fastpath import CommandFrame, FastDecoder, scan_command_int
from protocol.signing import SigningConfig
from protocol.udp import UdpMux

from .autopilot import CollisionEvent
from .clock import LockstepClock
from .config import SimConfig, parse_networks
from .core import GUIDED_COMMANDS, AutopilotCore
from .serial_links import SerialLinks, SerialPeer

__all__ = ["VehicleSim"]

log = logging.getLogger(__name__)

_COMMAND_INT = 75
"""MAVLINK_MSG_ID_COMMAND_INT."""
_BURST = 256
"""Datagrams read at once from an endpoint that stayed readable since the previous poll."""
_STOP_POLL = 0.1
"""Longest single wait (s) between two checks of :meth:`VehicleSim.stop`."""
_PACE_MAX_LAG = 0.25
"""A paced lockstep frame this late (s) restarts the pacing schedule instead of catching up."""
_LATE_SEND = 0.25
"""Real-time clock: a frame sent this many wall seconds (or more) after it was due is counted late (the process
got too little CPU), and logged once per episode: what the peers saw as the vehicles' silence."""
_HOLD_RESEND = 0.5
"""Wall seconds between two sends of the held frame 0 (real-time clock, waiting for the controllers)."""
_SP_FIELDS = ("target_system", "target_component", "coordinate_frame", "type_mask", "vx", "yaw_rate")
"""The SET_POSITION_TARGET_LOCAL_NED fields :meth:`AutopilotCore.accept_setpoints` reads."""


class VehicleSim:
    """N simulated autopilots behind N UDP endpoints.

    Args:
        config: the configuration.
        wall_clock: monotonic clock (s), injectable for tests.

    Attributes:
        core: the sans-I/O autopilot core (state in ``core.fleet``).
        clock: the lockstep bookkeeping.
    """

    def __init__(self, config: SimConfig, *, wall_clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.signing = (SigningConfig.from_passphrase(config.signing_passphrase)
                        if config.signing_passphrase else None)
        self.core = AutopilotCore(config, self.signing)
        self.clock = LockstepClock(config.lockstep_timeout)
        self._now = wall_clock
        self._mux: UdpMux | None = None
        self._parsers: list[Parser] = []
        self._eps: list[Any] = []
        self._rx: list[socket.socket] = []
        self._epoll: Any = None
        self._fd_index: dict[int, int] = {}
        self._serial: SerialLinks | None = None
        self._serial_fresh: set[Hashable] = set()
        self._hello_at = -float("inf")
        """Serial peers connected but not heard yet: they get the current frame again when they first speak
        (a client that connected before it knew what to listen for, e.g. a controller not yet assigned)."""
        self._sp_layout = BatchEncoder("SET_POSITION_TARGET_LOCAL_NED").layout
        self._x25 = x25_table()
        self._cmd_decoder = FastDecoder(["COMMAND_INT"])
        """Decodes a COMMAND_INT of a command datagram that the batch path hands on (:meth:`_take_commands`)."""
        self._ack_frames: dict[tuple[int, int, int, int, int], bytes] = {}
        """(aircraft, command, result, requester system, component) -> its COMMAND_ACK encoded with sequence
        number 0 (:meth:`_take_commands`)."""
        self._shared = config.endpoints == "network"
        """One UDP endpoint per network (``SimConfig.endpoints``): datagrams are routed by target system."""
        nets = (parse_networks(config.networks, config.count) if self._shared
                else [range(i, i + 1) for i in range(config.count)])
        sysid = self.core.fleet.ident.sysid.tolist()
        self._ep_of: list[int] = [e for e, r in enumerate(nets) for _ in r]
        """[N] the endpoint of every aircraft (the aircraft itself unless endpoints are shared)."""
        self._ep_of_arr = np.array(self._ep_of, dtype=np.int64)
        self._ep_members: list[list[int]] = [list(r) for r in nets]
        """Per endpoint: its aircraft, ascending."""
        self._ep_sys: list[dict[int, int]] = [{sysid[i]: i for i in r} for r in nets]
        """Per endpoint: system id -> aircraft."""
        self._pending: list[_Setpoints] = []
        """Setpoint frames collected for :meth:`_flush_setpoints`, datagram by datagram."""
        self._pending_single: list[tuple[int, bytes, Hashable, int]] = []
        """Endpoints of one aircraft: ``(aircraft, datagram, sender, peer row)`` of each setpoint datagram collected
        (:meth:`_single_setpoints`)."""
        self._pending_mark = np.zeros(config.count, dtype=np.bool_)
        """[N] aircraft with a setpoint in :attr:`_pending`."""
        self._sys_lut = np.full((len(self._ep_sys), 256), -1, dtype=np.int64)
        """[endpoints, 256] the aircraft of every system id on each endpoint (-1: none)."""
        for e, m in enumerate(self._ep_sys):
            for sid, i in m.items():
                if 0 <= sid < 256:
                    self._sys_lut[e, sid] = i
        self._addr_rows: dict[tuple[int, Hashable], np.ndarray] = {}
        """(endpoint, sender) -> [N] the peer row of every aircraft with that sender (-1: none), while no row is
        added (:meth:`_rows_of_sender`)."""
        self._addr_rows_at = -1
        self._must_flush = False
        """A frame in the batch has not answered the clock yet: handle it at the end of the poll."""
        self._row_key_list: list[int] = []
        self._row_key = np.zeros(0, dtype=np.int64)
        """[P] the link key of every peer row (:meth:`_link_keys`)."""
        self._key_ids: dict[tuple[int, Hashable], int] = {}
        self._keys: list[tuple[int, Hashable]] = []
        self._ctl_rows_key: tuple[int, int] | None = None
        self._ctl_rows = np.zeros(0, dtype=np.bool_)
        self._catchup: list[int] = []
        """Peer rows that became active after their frame was sent: the frame's telemetry goes to them once the
        datagram that introduced them is handled (:meth:`_flush_outbox`), all of them in one
        :meth:`AutopilotCore.telemetry_due`."""
        self._stop = threading.Event()
        self._frame_sent = -1
        self._rt_start: float | None = None
        self.late_frames = 0
        """Real-time clock: frames sent :data:`_LATE_SEND` s or more after they were due."""
        self.max_lag = 0.0
        """Real-time clock: the latest a frame was sent after it was due (wall s)."""
        self._late_episode = False
        self._paced_until: float | None = None
        self._hot: set[int] = set()
        self._broken: set[int] = set()
        self._launching: list[int] = []
        self._before_step: np.ndarray | None = None
        self.launches: list[tuple[int, float]] = []
        """``(aircraft, sim time s)`` of every launch (late groups), in order."""
        self.breakdowns: list[tuple[int, float]] = []
        """``(aircraft, sim time s)`` at which the simulator started each breakdown, in order."""
        self.ports: list[int] = []
        self.datagrams_in = 0
        self.input_errors = 0
        """Datagrams dropped because handling them raised (0 unless there is a bug; logged)."""
        self._input_error_kinds: dict[str, int] = {}
        self.datagrams_out = 0
        self.messages_out = 0
        """MAVLink frames sent as replies and broadcasts (telemetry frames: ``core.frames_out``)."""

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Bind one UDP endpoint per aircraft.

        Raises:
            PortInUseError: if a ``host:port`` is taken (nothing stays bound).
        """
        cfg = self.config
        n_ep = len(self._ep_members)
        serial = (3 * 2 if self.config.tcp_base is not None else 0)  # a listener and a client per TCP port
        _raise_fd_limit((2 + serial) * n_ep + 64)
        mux = UdpMux()
        ports = [cfg.base_port + e if cfg.base_port else 0 for e in range(n_ep)]
        try:
            mux.bind_many(cfg.host, ports)
        except BaseException:
            mux.close()
            raise
        self._mux = mux
        ep_ports = [mux[e].address[1] for e in range(n_ep)]
        self.ports = [ep_ports[e] for e in self._ep_of]
        self._eps = [mux[e] for e in range(n_ep)]
        try:
            # Receive side: one duplicate of every endpoint's socket (the mux keeps owning the
            # originals) in our own epoll; one recvfrom per readable socket and poll (level-triggered),
            # instead of draining every socket until EAGAIN.
            self._epoll = select.epoll()
            for i, ep in enumerate(self._eps):
                rx = socket.socket(fileno=os.dup(ep.fileno()))
                self._rx.append(rx)
                self._epoll.register(rx.fileno(), select.EPOLLIN)
                self._fd_index[rx.fileno()] = i
            if cfg.tcp_base is not None or cfg.udp_client_base is not None:
                self._serial = SerialLinks(cfg, self._epoll)
                self._serial_fresh.update(key for _, key in self._serial.udp_peers)
        except BaseException:
            self._close_rx()
            mux.close()
            raise
        self._parsers = [Parser(self.signing, fast=True) for _ in range(n_ep)]
        log.debug("%d autopilots on %d endpoints %s:%d..%d (%s clock)", cfg.count, n_ep, cfg.host, ep_ports[0],
                  ep_ports[-1], cfg.clock)

    def close(self) -> None:
        """Close every socket (idempotent) and log the counters."""
        if self._mux is not None:
            self._close_rx()
            self._mux.close()
            self._mux = None
            self._eps = []
            self.core.fleet.flush_log()
            self.clock.flush_log()
            log.info("counters at t=%.2f s: %s", self.core.fleet.t, self.stats())

    @property
    def tcp_ports(self) -> list[list[int]]:
        """[N][3] TCP ports of every aircraft's SERIAL0..2 (empty without ``tcp_base``)."""
        return self._serial.tcp_ports if self._serial is not None else []

    def _close_rx(self) -> None:
        if self._serial is not None:
            self._serial.close()
            self._serial = None
        if self._epoll is not None:
            self._epoll.close()
            self._epoll = None
        for rx in self._rx:
            rx.close()
        self._rx = []
        self._fd_index = {}

    def _poll(self, timeout: float) -> list[tuple[int, bytes, Hashable]]:
        """Wait up to ``timeout`` s for data; then one datagram from every readable endpoint, as ``(endpoint,
        data, sender)`` (a serial port's chunks as ``(aircraft, data, peer)``)."""
        if self._epoll is None:
            return []
        events = self._epoll.poll(max(timeout, 0.0))
        out: list[tuple[int, bytes, Hashable]] = []
        rx = self._rx
        index = self._fd_index
        hot = self._hot
        now_hot: set[int] = set()
        for fd, mask in events:
            i = index.get(fd, -1)
            if i < 0:
                if self._serial is not None and fd in self._serial:
                    out += self._serial_event(fd, mask)
                continue
            n = _BURST if i in hot else 1
            now_hot.add(i)
            sock = rx[i]
            for _ in range(n):
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                    break
                out.append((i, data, addr))
        self._hot = now_hot
        return out

    def _serial_event(self, fd: int, mask: int) -> list[tuple[int, bytes, Hashable]]:
        """A TCP serial port is ready: its whole-frame chunks, after handling connects and disconnects."""
        assert self._serial is not None
        i, peer, chunks, events = self._serial.on_event(fd, mask)
        for ev in events:
            self._serial_state(i, peer, ev)
        return [(i, c, peer) for c in chunks]

    def _serial_state(self, i: int, peer: SerialPeer, ev: str) -> None:
        core = self.core
        if ev == "up":  # ArduPilot streams to a serial port's client whether it speaks or not
            row, new = core.peers.touch(i, peer, self._now(), core.frame)
            self._serial_fresh.add(peer)
            if new and self._frame_sent == core.frame:  # the frame already sent, for the newcomer
                self._send_telemetry([row])
        else:
            self._serial_fresh.discard(peer)
            core.peers.deactivate(i, peer)
            self.clock.drop(i, peer)

    def _udp_hello(self) -> None:
        """UDP client destinations not heard yet get the current frame again every 0.5 s wall (a SITL
        udpclient port streams whether anyone listens; here a held frame 0 would otherwise say nothing
        until the controllers took over)."""
        now = self._now()
        if now - self._hello_at < 0.5 or self._frame_sent != self.core.frame:
            return
        self._hello_at = now
        assert self._serial is not None
        core = self.core
        for i, key in self._serial.udp_peers:
            row = core.peers.rows.get((i, key)) if key in self._serial_fresh else None
            if row is None or not core.peers.active[row]:
                continue
            core.peers.next_due[row] = core.frame
            self._send_telemetry([row])

    def _keep_serial_alive(self, now: float) -> None:
        """Connected TCP clients and UDP client destinations never expire; handle late disconnects."""
        if self._serial is None:
            return
        for i, peer, ev in self._serial.drain_events():
            self._serial_state(i, peer, ev)
        frame = self.core.frame
        touch = self.core.peers.touch
        for k, key in self._serial.connected_peers():
            touch(k, key, now, frame)

    def __enter__(self) -> VehicleSim:
        if self._mux is None:
            self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stop(self) -> None:
        """Ask a running :meth:`run` (e.g. in a background thread) to return after the current frame."""
        self._stop.set()

    def start_background(self, duration: float | None = None) -> threading.Thread:
        """Run :meth:`run` in a daemon thread (open the sim first); stop with :meth:`stop`."""
        if self._mux is None:
            self.open()
        th = threading.Thread(target=self.run, kwargs={"duration": duration}, name="vehicle-sim", daemon=True)
        th.start()
        return th

    # ------------------------------------------------------------------ running
    def run(self, duration: float | None = None) -> None:
        """Step frames until ``duration`` seconds of sim time have passed (None: until :meth:`stop`)."""
        end_frame = None if duration is None else int(round(duration * self.config.rate))
        try:
            while not self._stop.is_set() and (end_frame is None or self.core.frame < end_frame):
                self.step_frame()
        finally:
            self.core.fleet.flush_log()
            self.clock.flush_log()
            log.info("run ended at t=%.2f s, frame %d", self.core.fleet.t, self.core.frame)

    def run_for(self, sim_seconds: float | None = None, *, frames: int | None = None) -> None:
        """Step ``frames`` frames (or ``sim_seconds`` worth of frames) in the configured clock."""
        n = frames if frames is not None else int(round((sim_seconds or 0.0) * self.config.rate))
        for _ in range(n):
            if self._stop.is_set():
                break
            self.step_frame()

    def step_frame(self) -> None:
        """Send the current frame, wait for answers (lockstep) or for the frame time (realtime), step.

        If :meth:`stop` is called during the wait, the frame is not stepped."""
        if self._mux is None:
            raise RuntimeError("VehicleSim.open() has not been called")
        core = self.core
        now = self._now()
        self._keep_serial_alive(now)
        core.peers.expire(now, self.config.peer_timeout)
        if self._frame_sent != core.frame:  # a frame interrupted by stop() is not sent twice
            in_step = self._launched_in_step()  # before launch_due: those are launched by the model's step
            self._launching = in_step + core.fleet.launch_due()
            self.launches += [(i, core.fleet.t) for i in self._launching]
            self._send_frame(now)
        if self.config.clock == "lockstep":
            self._wait_lockstep()
        else:
            if core.frame == 0 and self.config.wait_controllers > 0:
                self._hold_start()  # real time starts once the controllers have taken over
            self._wait_realtime()
        if self._stop.is_set():
            return
        t0 = core.fleet.t
        self._before_step = core.fleet.s.launched.copy() if self.config.launch else None
        core.step_frame()
        self._note_breakdowns(t0)
        self._flush_outbox()

    def _launched_in_step(self) -> list[int]:
        """Aircraft the vehicle model launched inside the physics of the previous frame (a launch time between
        two frames); they appear in this frame's telemetry like those launched at it."""
        before = self._before_step
        if before is None:
            return []
        self._before_step = None
        return np.flatnonzero(self.core.fleet.s.launched & ~before).tolist()

    def _note_breakdowns(self, t0: float) -> None:
        """Record breakdowns that started during the frame that began at sim time ``t0``: the first
        substep time ``t`` with ``breakdown_t <= t`` (the fleet's own test, same float sums)."""
        s = self.core.fleet.s
        new = np.flatnonzero(s.failed)
        if new.size == len(self._broken):
            return
        cfg = self.config
        for i in new.tolist():
            if i in self._broken:
                continue
            self._broken.add(i)
            bt, t, start = float(s.breakdown_t[i]), t0, None
            for _ in range(cfg.substeps):
                if bt <= t + 1e-12:
                    start = t
                    break
                t += cfg.dt
            self.breakdowns.append((i, self.core.fleet.t if start is None else start))

    def _send_frame(self, now: float) -> None:
        core = self.core
        self.clock.begin_frame(core.frame, core.time_boot_ms, now)
        self._frame_sent = core.frame
        self._send_telemetry(None, need_time=self._controller_rows())
        self._flush_outbox()

    def _send_telemetry(self, rows: list[int] | None, need_time: set[int] | np.ndarray | None = None) -> None:
        """Send the telemetry due now to peer ``rows`` (all active pairs if None; :meth:`AutopilotCore.telemetry_due`).
        With shared endpoints the datagrams of one endpoint to one peer are joined, in order, into datagrams of
        up to :data:`NETWORK_DATAGRAM` bytes (:meth:`AutopilotCore.telemetry_joined`)."""
        if not self._shared:
            for i, peer, data in self.core.telemetry_due(rows=rows, need_time=need_time):
                self._send(i, data, peer)
            return
        keys = self._link_keys()
        joined = self.core.telemetry_joined(self._row_key, NETWORK_DATAGRAM, rows=rows, need_time=need_time)
        self.datagrams_out += len(joined)
        eps = self._eps
        for k, data in joined:
            e, peer = keys[k]
            eps[e].send_to(data, peer)

    def _link_keys(self) -> list[tuple[int, Hashable]]:
        """Shared endpoints: ``(endpoint, peer)`` of every key of :attr:`_row_key` (the key of each peer row: the
        rows of one endpoint's aircraft to one peer share it), extended to the rows added since the last call."""
        peers = self.core.peers
        p = len(peers.peer)
        done = len(self._row_key_list)
        if done < p:
            ids = self._key_ids
            veh = peers.veh[done:p].tolist()
            for r, i in enumerate(veh, start=done):
                self._row_key_list.append(ids.setdefault((self._ep_of[i], peers.peer[r]), len(ids)))
            self._row_key = np.array(self._row_key_list, dtype=np.int64)
            self._keys = list(ids)
        return self._keys

    def _controller_rows(self) -> np.ndarray:
        """Bool mask over the peer rows: the links of the clock's controllers (kept until a controller or a row
        is added)."""
        rows = self.core.peers.rows
        keys = self.clock.controller_keys_view()
        if self._ctl_rows_key != (len(keys), len(rows)):
            self._ctl_rows_key = (len(keys), len(rows))
            mask = np.zeros(len(self.core.peers.peer), dtype=np.bool_)
            mask[[rows[k] for k in keys if k in rows]] = True
            self._ctl_rows = mask
        return self._ctl_rows

    def _wait_lockstep(self) -> None:
        """Receive and handle input until the frame may be stepped (see the module docstring); the setpoints
        collected meanwhile are applied before it returns."""
        try:
            self._wait_lockstep_loop()
        finally:
            self._flush_pending()

    def _wait_lockstep_loop(self) -> None:
        cfg = self.config
        clock = self.clock
        stop = self._stop
        hold_start = self.core.frame == 0 and cfg.wait_controllers > 0
        start_deadline = self._now() + cfg.start_timeout
        seen_ctl = 0
        launching = list(self._launching)
        launch_deadline = self._now() + cfg.launch_timeout
        if hold_start:
            log.info("frame 0 held until %d aircraft have a controller (at most %.0f s without one more)",
                     cfg.wait_controllers, cfg.start_timeout)
        self._pump(0.0)
        while not stop.is_set():
            now = self._now()
            if launching and not hold_start and clock.holding():
                # aircraft launched in this frame: simulated time stands still until each has a controller
                # that answered the frame (its controller brings it up meanwhile), so the join is deterministic
                if clock.ready() and all(clock.answered(i) for i in launching):
                    log.info("frame %d: %d launched aircraft controlled", self.core.frame, len(launching))
                    launching = []
                    continue
                if now >= launch_deadline:
                    log.warning("frame %d: %d launched aircraft without a controller after %.1f s; flying on",
                                self.core.frame, sum(not clock.answered(i) for i in launching), cfg.launch_timeout)
                    launching = []
                    continue
                self._pump(min(_STOP_POLL, launch_deadline - now))
                continue
            if hold_start:
                n_ctl = clock.controlled()
                if n_ctl > seen_ctl:  # progress: the wait for the others starts again
                    seen_ctl = n_ctl
                    start_deadline = max(start_deadline, now + cfg.start_timeout)
                if n_ctl >= cfg.wait_controllers and clock.ready():
                    self._paced_until = None
                    log.info("frame 0: %d aircraft have a controller after %.1f s; the clock runs", clock.controlled(),
                             now - start_deadline + cfg.start_timeout)
                    return
                if now >= start_deadline:
                    log.warning("starting without %d controllers (%d, none more for %.1f s)", cfg.wait_controllers,
                                n_ctl, cfg.start_timeout)
                    hold_start = False
                    continue
                self._pump(min(0.05, start_deadline - now))
                continue
            if clock.holding():  # free-running on the controllers' answers
                self._paced_until = None
                if clock.ready():
                    return
                if now >= clock.deadline():
                    clock.expire(now)
                    if clock.holding():
                        return
                    continue  # the last live controller fell silent: pace this frame
                self._pump(min(clock.deadline() - now, _STOP_POLL), defer=True)
                continue
            until = self._pace_deadline(now)  # nobody holds the clock: real time x speedup
            if now >= until:
                self._paced_until = until
                return
            self._pump(min(until - now, _STOP_POLL))

    def _hold_start(self) -> None:
        """Hold frame 0 until ``wait_controllers`` aircraft have a controller that answered it (or
        ``start_timeout`` wall seconds passed without one more); the real-time clock starts after it. The held frame goes to
        every peer again every :data:`_HOLD_RESEND` wall seconds: one lost datagram must not hold the start."""
        cfg = self.config
        deadline = self._now() + cfg.start_timeout
        seen_ctl = 0
        resent = self._now()
        core = self.core
        while not self._stop.is_set():
            now = self._now()
            n_ctl = self.clock.controlled()
            if n_ctl >= cfg.wait_controllers:
                return
            if n_ctl > seen_ctl:  # progress: the wait for the others starts again
                seen_ctl = n_ctl
                deadline = max(deadline, now + cfg.start_timeout)
            if now >= deadline:
                log.warning("starting without %d controllers (%d, none more for %.1f s)", cfg.wait_controllers,
                            n_ctl, cfg.start_timeout)
                return
            if now - resent >= _HOLD_RESEND:
                resent = now
                p = len(core.peers.peer)
                rows = np.flatnonzero(core.peers.active[:p])
                core.peers.next_due[rows] = core.frame
                self._send_telemetry(rows.tolist(), need_time=self._controller_rows())
            self._pump(min(0.05, deadline - now))

    def _pace_deadline(self, now: float) -> float:
        """Wall time at which a paced lockstep frame ends: one period (/ speedup) after the previous
        paced frame ended, or after this frame was sent when that is unknown or too long ago."""
        step = self.config.frame_period / self.config.speedup
        prev = self._paced_until
        if prev is None or prev + step < now - _PACE_MAX_LAG:
            prev = self.clock.started_at
            self._paced_until = prev
            return prev + step
        return prev + step

    def _wait_realtime(self) -> None:
        cfg = self.config
        if self._rt_start is None:
            self._rt_start = self._now() - self.core.frame * cfg.frame_period / cfg.speedup
        deadline = self._rt_start + (self.core.frame + 1) * cfg.frame_period / cfg.speedup
        lag = self._now() - (deadline - cfg.frame_period / cfg.speedup)  # how late this frame went out
        if lag >= _LATE_SEND:
            self.late_frames += 1
            self.max_lag = max(self.max_lag, lag)
            if not self._late_episode:
                log.warning("real time: frame %d (t=%.2f s) went out %.2f s late: this process got too little CPU, "
                            "and every peer heard nothing meanwhile", self.core.frame, self.core.fleet.t, lag)
            self._late_episode = True
        else:
            self._late_episode = False
        while not self._stop.is_set():
            left = deadline - self._now()
            self._pump(min(max(left, 0.0), _STOP_POLL))
            if left <= 0:
                return

    # ------------------------------------------------------------------ input
    def _pump(self, timeout: float, defer: bool = False) -> None:
        """Receive and handle everything that arrives within ``timeout`` s.

        Datagrams that are exactly one unsigned SET_POSITION_TARGET_LOCAL_NED frame from a known
        peer are collected (at most one per aircraft) and handled together by
        :meth:`_flush_setpoints`; any other datagram first flushes that batch, so every aircraft
        sees its messages in arrival order. The batch is handled at the end of the call, or with ``defer``
        (the lockstep clock free-running on its controllers' answers) later, once per frame, when every frame in
        it has already answered the clock (:meth:`_take_setpoints`): :meth:`_wait_lockstep` handles it before the
        frame is stepped.
        """
        if self._mux is None:
            return
        if self._serial_fresh and self._serial is not None and self._serial.udp_peers:
            self._udp_hello()
        batching = self.signing is None
        peers = self.core.peers  # not peers.active: a new peer's touch() in feed() may grow (replace) that array
        rows = peers.rows
        pending = self._pending
        single = self._pending_single
        mark = self._pending_mark
        for idx, data, addr in self._poll(timeout):
            try:
                if self._shared:
                    self._take_shared(idx, data, addr, batching)
                    continue
                if mark[idx]:  # keep this aircraft's arrival order
                    self._flush_setpoints()
                if (batching and 12 <= len(data) <= 65 and data[0] == 0xFD and data[2] == 0 and data[7] == 84
                        and data[8] == 0 and data[9] == 0 and len(data) == data[1] + 12):
                    row = rows.get((idx, addr))
                    if row is not None and peers.active[row]:
                        single.append((idx, data, addr, row))
                        mark[idx] = True
                        self._must_flush = True
                        continue
                if batching and data[:1] == b"\xfd" and self.core.fleet.powered(idx):
                    cmds = scan_command_int(data)
                    if cmds is not None:
                        self._take_commands(idx, data, addr, cmds)
                        continue
                self.feed(idx, data, addr)
            except Exception as exc:  # no datagram may end the simulator: log it, drop it, fly on
                self._input_error(idx, addr, exc)
        if (pending or single) and (not defer or self._must_flush):
            self._flush_pending()

    def _flush_pending(self) -> None:
        """:meth:`_flush_setpoints` of the batch collected so far, if any (an error is logged, never raised)."""
        if self._pending or self._pending_single:
            try:
                self._flush_setpoints()
            except Exception as exc:
                self._input_error(-1, None, exc)

    def _take_shared(self, e: int, data: bytes, addr: Hashable, batching: bool) -> None:
        """A datagram on shared endpoint ``e``: if it is nothing but unsigned SET_POSITION_TARGET_LOCAL_NED
        frames, each to an aircraft of ``e`` that has ``addr`` as an active peer, each frame joins the setpoint
        batch as if its aircraft had received it alone; anything else is handled message by message
        (:meth:`_feed_endpoint`) after the batch collected so far, so every aircraft sees its messages in
        arrival order."""
        pending = self._pending
        if batching:
            lay = self._sp_layout
            scan = scan_datagram(data, lay.msgid, lay.payload_len, lay.crc_extra, self._x25)
            if scan is not None and self._take_setpoints(e, data, addr, scan):
                return
        if pending:
            self._flush_setpoints()
        if batching:
            cmds = scan_command_int(data)
            if cmds is not None:
                self._take_commands(e, data, addr, cmds)
                return
        self._feed_endpoint(e, data, addr)

    def _take_setpoints(self, e: int, data: bytes, addr: Hashable,
                        scan: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
        """:meth:`_take_shared` of a datagram of nothing but SET_POSITION_TARGET_LOCAL_NED frames (``scan``:
        :func:`protocol.batch.scan_datagram`): if each frame is to an aircraft of ``e`` that has ``addr`` as an
        active peer, they join the batch and True is returned; else nothing is done (False).

        A frame answers the clock at once when it will reach the clock once the batch is handled (a correct CRC,
        the aircraft powered, a target component of 0 or 1; applied or not) and ``addr`` is already a controller
        of its aircraft (:meth:`LockstepClock.answer`); the batch then need not be handled before the frame is
        stepped. A second setpoint for an aircraft in the batch handles the batch before it, as when they
        arrive in two datagrams."""
        bounds, valid, payload = scan
        rec = payload.view(self._sp_layout.dtype).reshape(len(valid))
        idx = self._sys_lut[e][rec["target_system"]]
        if (idx < 0).any():
            return False
        rows = self._rows_of_sender(e, addr)[idx]
        peers = self.core.peers
        if (rows < 0).any() or not peers.active[rows].all():
            return False
        self.datagrams_in += 1
        eligible = valid & (rec["target_component"] <= 1) & self.core.fleet.s.launched[idx]
        noted = np.array(self.clock.answer_many(idx.tolist(), addr, rec["time_boot_ms"].tolist(), eligible.tolist()),
                         dtype=np.bool_)
        mark = self._pending_mark
        lo = 0
        k = len(idx)
        while lo < k:
            part = idx[lo:]
            again = mark[part]
            if part.size > 1:  # an aircraft twice in this datagram: its second frame comes after a flush
                _, first = np.unique(part, return_index=True)
                seen = np.ones(part.size, dtype=np.bool_)
                seen[first] = False
                again |= seen
            hi = lo + int(np.argmax(again)) if again.any() else k
            if hi == lo:
                self._flush_setpoints()
                hi = lo + 1
            self._pending.append(_Setpoints(idx[lo:hi], rows[lo:hi], payload[lo:hi], valid[lo:hi], noted[lo:hi], addr,
                                            data, bounds[lo:hi]))
            mark[idx[lo:hi]] = True
            if not noted[lo:hi].all():
                self._must_flush = True
            lo = hi
        return True

    def _single_setpoints(self) -> _Setpoints:
        """The datagrams of one setpoint frame each collected on endpoints of one aircraft (:meth:`_pump`), as one
        :class:`_Setpoints` (they are never collected with those of shared endpoints); empties the list."""
        items = list(self._pending_single)
        self._pending_single.clear()
        lay = self._sp_layout
        n = len(items)
        lens = np.fromiter((len(it[1]) for it in items), dtype=np.int64, count=n)
        bounds = np.zeros((n, 2), dtype=np.int64)
        np.cumsum(lens, out=bounds[:, 1])
        bounds[1:, 0] = bounds[:-1, 1]
        data = b"".join([it[1] for it in items])
        valid, payload = unpack_payloads(np.frombuffer(data, dtype=np.uint8), bounds[:, 0], lay.payload_len,
                                         lay.crc_extra, self._x25)
        return _Setpoints(np.fromiter((it[0] for it in items), dtype=np.int64, count=n),
                          np.fromiter((it[3] for it in items), dtype=np.int64, count=n), payload, valid,
                          np.zeros(n, dtype=np.bool_), None, data, bounds, [it[2] for it in items])

    def _rows_of_sender(self, e: int, addr: Hashable) -> np.ndarray:
        """[N] the peer row of ``addr`` at every aircraft of endpoint ``e`` (-1 elsewhere and where it is no peer),
        kept while the peer table gains no row."""
        peers = self.core.peers
        if self._addr_rows_at != len(peers.peer):
            self._addr_rows.clear()
            self._addr_rows_at = len(peers.peer)
        out = self._addr_rows.get((e, addr))
        if out is None:
            out = np.full(self.config.count, -1, dtype=np.int64)
            rows = peers.rows
            for i in self._ep_members[e]:
                out[i] = rows.get((i, addr), -1)
            self._addr_rows[(e, addr)] = out
        return out

    def _take_commands(self, e: int, data: bytes, addr: Hashable, cmds: list[CommandFrame]) -> None:
        """A datagram on endpoint ``e`` from ``addr`` that is nothing but unsigned COMMAND_INT frames with correct
        CRCs (:func:`protocol.fastpath.scan_command_int`; the ArduPlane adapter's GUIDED_CHANGE_HEADING and _SPEED),
        handled as :meth:`_feed_endpoint` (shared endpoints) or :meth:`feed` (one endpoint per aircraft, which the
        caller checked is powered) would, without message objects: each GUIDED_CHANGE_* addressed to an aircraft
        of ``e`` that has ``addr`` as an active peer goes to :meth:`AutopilotCore.guided_command_int` and is answered
        with the same COMMAND_ACK bytes (encoded once per aircraft, command, result and requester, then numbered on
        the link), the same counters and clock notes; every other frame is decoded as the parser would and handled
        message by message (:meth:`_route`), in the datagram's order."""
        self.datagrams_in += 1
        parser = self._parsers[e]
        st = parser.stats  # what Parser.feed counts for whole frames with good CRCs
        st.bytes_in += len(data)
        st.ok += len(cmds)
        parser.last_errors = []
        now = self._now()
        core = self.core
        fl = core.fleet
        peers = core.peers
        rows = peers.rows
        sysmap = self._ep_sys[e]
        fresh = self._serial_fresh
        note = self.clock.note_fields
        acks = self._ack_frames
        for sysid, compid, seq, start, plen, v in cmds:
            cmd = v[7]
            i = sysmap.get(v[8], -1) if cmd in GUIDED_COMMANDS else -1
            row = rows.get((i, addr)) if i >= 0 and fl.s.launched[i] and v[9] in (0, 1) else None
            if row is None or not peers.active[row] or (fresh and addr in fresh):
                msg = self._cmd_decoder.decode_verified(data, start, plen, _COMMAND_INT, sysid, compid, seq)
                self._route(e, msg, addr, now)
                continue
            peers.last_heard[row] = now  # PeerTable.touch of an active pair
            accepted = fl.counters["accepted_setpoints"]
            before = int(accepted[i])
            result = core.guided_command_int(i, addr, row, cmd, [v[0], v[1], v[2], v[3]], v[6], v[10])
            note(i, addr, True, None, int(accepted[i]) > before)
            if result is None:
                continue
            key = (i, cmd, result, sysid, compid)
            frame = acks.get(key)
            if frame is None:
                if len(acks) >= 65536:
                    acks.clear()
                msg = self._cmd_decoder.decode_verified(data, start, plen, _COMMAND_INT, sysid, compid, seq)
                frame = acks[key] = core.tx.encode_one(i, core._ack(msg, cmd, result))
            self._send(i, core.number_for(row, frame), addr)
            self.messages_out += 1
        self._flush_outbox()

    def _route(self, e: int, msg: Any, addr: Hashable, now: float) -> None:
        """One decoded message received on endpoint ``e``, to the aircraft it is for (:meth:`_feed_endpoint`); on
        an endpoint of one aircraft, to that aircraft (:meth:`feed`)."""
        if not self._shared:
            self._handle(e, msg, addr, now)
            return
        t = getattr(msg, "target_system", 0)
        members = self._ep_members[e]
        if t:
            i = self._ep_sys[e].get(int(t))
            self._handle(members[0] if i is None else i, msg, addr, now)
        else:
            for i in members:
                self._handle(i, msg, addr, now)

    def _feed_endpoint(self, e: int, data: bytes, addr: Hashable) -> None:
        """Handle one datagram received on shared endpoint ``e`` from ``addr``: each message by the aircraft its
        target system names (every aircraft of the endpoint for none or 0; a system id not on this endpoint is
        counted as a drop by the endpoint's first aircraft, as one aircraft counts a message for another)."""
        self.datagrams_in += 1
        now = self._now()
        for msg in self._parsers[e].feed(data):
            self._route(e, msg, addr, now)
        self._flush_outbox()

    def _input_error(self, i: int, addr: Hashable, exc: Exception) -> None:
        """A datagram whose handling raised (a bug, never expected): counted in ``stats()["input_errors"]``;
        the first of each exception type is logged with its traceback, later ones every 1000th, one line. The
        setpoints collected from other datagrams stay collected (:meth:`_flush_setpoints` takes its batch first)."""
        self.input_errors += 1
        key = type(exc).__name__
        n = self._input_error_kinds.get(key, 0) + 1
        self._input_error_kinds[key] = n
        if n == 1:
            log.error("aircraft %d: datagram from %s dropped, its handling raised %s: %s", i, addr, key, exc,
                      exc_info=exc)
        elif n % 1000 == 0:
            log.error("%d datagrams dropped so far because their handling raised %s (last: aircraft %d, from %s)",
                      n, key, i, addr)

    def _flush_setpoints(self) -> None:
        """Handle the collected setpoint datagrams: the ones with a correct CRC that
        :meth:`AutopilotCore.accept_setpoints` accepts are accounted here exactly as :meth:`feed`
        would; the rest go through :meth:`feed` (which counts and answers them)."""
        batch = list(self._pending)
        self._pending.clear()  # in place: _pump holds a reference
        if self._pending_single:
            batch.append(self._single_setpoints())
        self._must_flush = False
        if not batch:
            return
        for b in batch:
            self._pending_mark[b.idx] = False
        core = self.core
        now = self._now()
        shared = self._shared
        one = len(batch) == 1
        idx = batch[0].idx if one else np.concatenate([b.idx for b in batch])
        valid = batch[0].valid if one else np.concatenate([b.valid for b in batch])
        first = list(itertools.accumulate((len(b.idx) for b in batch), initial=0))  # each datagram's first item

        def frame_of(k: int) -> tuple[int, bytes, Hashable]:
            """Item ``k``: its aircraft, frame and sender."""
            j = bisect.bisect_right(first, k) - 1
            b, f = batch[j], k - first[j]
            return (int(b.idx[f]), b.data[int(b.bounds[f, 0]):int(b.bounds[f, 1])],
                    b.addr if b.senders is None else b.senders[f])

        good = np.flatnonzero(valid)
        if good.size < valid.size:
            for k in np.flatnonzero(~valid).tolist():
                self.feed(*frame_of(k), counted=shared)  # counts the bad CRC
            if good.size == 0:
                return
        payload = batch[0].payload if one else np.concatenate([b.payload for b in batch])
        rows = batch[0].rows if one else np.concatenate([b.rows for b in batch])
        noted = batch[0].noted if one else np.concatenate([b.noted for b in batch])
        bounds = batch[0].bounds if one else np.concatenate([b.bounds for b in batch])
        lens = bounds[:, 1] - bounds[:, 0]
        if good.size < valid.size:
            idx, payload, rows, noted, lens = idx[good], payload[good], rows[good], noted[good], lens[good]
        rec = payload.view(self._sp_layout.dtype).reshape(idx.size)
        ok = core.accept_setpoints(idx, {name: rec[name] for name in _SP_FIELDS}, np.ones(idx.size, dtype=np.bool_))
        applied = np.flatnonzero(ok)
        if applied.size:
            core.peers.last_heard[rows[applied]] = now
            if not shared:  # a shared endpoint's datagram was counted once for all its frames
                self.datagrams_in += int(applied.size)
            ep = self._ep_of_arr[idx[applied]]
            n_ok = np.bincount(ep, minlength=len(self._parsers))
            n_bytes = np.bincount(ep, weights=lens[applied], minlength=len(self._parsers))
            parsers = self._parsers
            for e in np.flatnonzero(n_ok).tolist():
                st = parsers[e].stats
                st.ok += int(n_ok[e])
                st.bytes_in += int(n_bytes[e])
            late = applied[~noted[applied]]  # applied, and not yet noted by the clock
            if late.size:
                self.clock.note_setpoints([frame_of(k)[::2] for k in good[late].tolist()],  # (aircraft, sender)
                                          rec["time_boot_ms"][late].tolist())
        if applied.size < ok.size:
            for k in good[~ok].tolist():
                self.feed(*frame_of(k), counted=shared)

    def feed(self, i: int, data: bytes, addr: Hashable, *, counted: bool = False) -> None:
        """Handle one datagram received by aircraft ``i`` from ``addr`` (also usable without sockets; with shared
        endpoints every message is taken as aircraft ``i``'s, through its endpoint's parser). ``counted``: the
        datagram was already counted in ``datagrams_in``."""
        if not counted:
            self.datagrams_in += 1
        core = self.core
        if not core.fleet.powered(i):  # not launched yet: the autopilot is off, nobody becomes its peer
            core.fleet.counters["unpowered_dropped"][i] += 1
            return
        now = self._now()
        for msg in self._parsers[self._ep_of[i]].feed(data):
            self._handle(i, msg, addr, now)
        self._flush_outbox()

    def _handle(self, i: int, msg: Any, addr: Hashable, now: float) -> None:
        """One decoded message for aircraft ``i`` from ``addr``: peer bookkeeping, the core, replies, the clock."""
        core = self.core
        if not core.fleet.powered(i):  # not launched yet: the autopilot is off, nobody becomes its peer
            core.fleet.counters["unpowered_dropped"][i] += 1
            return
        if not core.target_ok(i, msg):
            core.handle_message(i, msg, addr, now)  # counts the drop
            return
        accepted = core.fleet.counters["accepted_setpoints"]  # a setpoint applied counts here
        row, new = core.peers.touch(i, addr, now, core.frame)
        if self._serial_fresh and addr in self._serial_fresh:  # its first words since it connected:
            self._serial_fresh.discard(addr)  # everything due again, as for a new UDP peer
            core.peers.next_due[row] = core.frame
            new = True
        before = int(accepted[i])
        replies = core.handle_touched(i, msg, addr, row)
        self.clock.note(i, addr, msg, accepted=int(accepted[i]) > before)
        if replies:
            row = core.peers.rows[(i, addr)]
            for r in replies:
                self._send(i, core.encode_for(row, r), addr)
                self.messages_out += 1
        if new and self._frame_sent == core.frame:  # the frame already sent, for the newcomer (after this datagram)
            self._catchup.append(core.peers.rows[(i, addr)])

    def _flush_outbox(self) -> None:
        """The frame's telemetry to the peers that are new since it was sent (one call for every row a datagram
        introduced: a HEARTBEAT to a network's address makes its sender the new peer of all 9 aircraft behind it,
        and each call builds the traffic lists of the whole fleet), then the broadcasts of the core's outbox."""
        core = self.core
        if self._catchup:
            rows, self._catchup = self._catchup, []
            if self._frame_sent == core.frame:
                self._send_telemetry(rows)
        for i, msg in core.drain_outbox():
            rows = core.peers.rows_of(i)
            if not rows:
                continue
            data = core.tx.encode_one(i, msg)
            for r in rows:
                self._send(i, core.number_for(r, data), core.peers.peer[r])
                self.messages_out += 1

    def _send(self, i: int, data: bytes, addr: Any) -> None:
        if self._eps:
            self.datagrams_out += 1
            if type(addr) is SerialPeer:
                assert self._serial is not None
                self._serial.send(addr, data)
            else:
                self._eps[self._ep_of[i]].send_to(data, addr)

    # ------------------------------------------------------------------ introspection
    @property
    def collisions(self) -> list[CollisionEvent]:
        """Collision events so far."""
        return self.core.fleet.collisions

    def ground_truth(self) -> dict[str, Any]:
        """What happened so far, by global aircraft index (JSON-ready)::

            {"t_end": s, "collisions": [{"t": s, "i": idx, "j": idx | None, "obstacle": idx | None,
             "kind": "aircraft" | "obstacle", "distance": m}], "breakdowns": [{"i": idx, "t": s}],
             "min_separation": m | None, "min_obstacle_gap": m | None}

        ``min_separation`` is the physics' closest approach of two airborne aircraft (exact within max(2 m,
        5 d_coll); None: no two came that close), ``min_obstacle_gap`` the closest surface gap to an obstacle
        (None: none came near one) -- what the flight did, whatever the ground side saw of it.

        Breakdown times are when the simulator started the breakdown (a physics substep time). With late
        launches (``SimConfig.launch``) also ``"launches": [{"i": idx, "t": s}]`` (the frame time at which the
        aircraft first appeared in telemetry).
        """
        coll = []
        for e in self.collisions:
            is_ac = e.kind == "aircraft"
            coll.append({"t": float(e.t), "i": int(e.i), "j": int(e.j) if is_ac else None,
                         "obstacle": None if is_ac else int(e.j), "kind": e.kind, "distance": float(e.distance)})
        fleet = self.core.fleet
        out: dict[str, Any] = {"t_end": float(fleet.t), "collisions": coll,
                               "breakdowns": [{"i": int(i), "t": float(t)} for i, t in self.breakdowns],
                               "min_separation": _finite_or_none(fleet.min_separation),
                               "min_obstacle_gap": _finite_or_none(fleet.min_obstacle_gap)}
        if self.config.launch:
            out["launches"] = [{"i": int(i), "t": float(t)} for i, t in self.launches]
        return out

    def endpoint_stats(self, i: int) -> dict[str, int]:
        """Decode counters of aircraft ``i``'s endpoint (bad CRC, garbage, truncated, unsigned, ...)."""
        out = self._parsers[self._ep_of[i]].stats.as_dict() if self._parsers else {}
        for k, arr in self.core.fleet.counters.items():
            out[k] = int(arr[i])
        return out

    def stats(self) -> dict[str, int]:
        """Totals over all endpoints: decode counters, autopilot counters, datagrams, silenced controllers."""
        out: dict[str, int] = {}
        for p in self._parsers:
            for k, v in p.stats.as_dict().items():
                out[k] = out.get(k, 0) + v
        out.update(self.core.counters())
        out["datagrams_in"] = self.datagrams_in
        out["datagrams_out"] = self.datagrams_out
        out["messages_out"] = self.messages_out + self.core.frames_out
        out["controllers_silenced"] = self.clock.silenced
        out["input_errors"] = self.input_errors
        out["realtime_late_frames"] = self.late_frames
        out["realtime_max_lag_ms"] = int(round(self.max_lag * 1000.0))
        return out


@dataclass
class _Setpoints:
    """SET_POSITION_TARGET_LOCAL_NED frames of one datagram waiting for :meth:`VehicleSim._flush_setpoints`.

    Attributes:
        idx: [K] the aircraft of each frame (each at most once in the whole batch).
        rows: [K] its peer row of ``addr``.
        payload: [K, L] the frames' payloads, zero-padded (:func:`protocol.batch.scan_datagram`).
        valid: [K] a correct CRC and a payload of at most L bytes.
        noted: [K] already noted by the clock (:meth:`LockstepClock.answer`).
        addr: the sender.
        data: the datagram (or the datagrams of one frame each, back to back).
        bounds: [K, 2] each frame's place in ``data``.
        senders: [K] each frame's sender instead of ``addr`` (datagrams of one frame each from several senders).
    """

    idx: np.ndarray
    rows: np.ndarray
    payload: np.ndarray
    valid: np.ndarray
    noted: np.ndarray
    addr: Hashable
    data: bytes
    bounds: np.ndarray
    senders: list[Hashable] | None = None


NETWORK_DATAGRAM = 16384
"""Largest datagram a shared endpoint joins its aircraft's telemetry into (bytes; loopback's MTU is 64 kB, so one
datagram per peer and frame for a group of 9 there; a LAN fragments it at the IP level)."""


def _join_datagrams(chunks: list[bytes], limit: int) -> list[bytes]:
    """``chunks`` (whole frames each) joined in order into as few datagrams of at most ``limit`` bytes as
    possible without splitting a chunk (a chunk longer than ``limit`` goes alone)."""
    if len(chunks) == 1:
        return chunks
    out: list[bytes] = []
    cur: list[bytes] = []
    size = 0
    for c in chunks:
        if cur and size + len(c) > limit:
            out.append(b"".join(cur))
            cur, size = [], 0
        cur.append(c)
        size += len(c)
    if cur:
        out.append(b"".join(cur))
    return out


def _raise_fd_limit(want: int) -> None:
    """Raise RLIMIT_NOFILE towards ``want`` (one socket per aircraft); best effort."""
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        if soft < want:
            new = want if hard == resource.RLIM_INFINITY else min(want, hard)
            resource.setrlimit(resource.RLIMIT_NOFILE, (new, hard))
            if new < want:
                log.warning("open-file limit %d < %d sockets needed; raise ulimit -n", new, want)
    except (ImportError, ValueError, OSError) as exc:  # pragma: no cover - platform dependent
        log.debug("cannot raise the open-file limit: %s", exc)


def _finite_or_none(x: float) -> float | None:
    """``x``, or None when it is inf or NaN (JSON has no infinity)."""
    return float(x) if np.isfinite(x) else None
