"""The MAVLink system in one process: ``observation: mavlink`` of ``fwswarm sim``.

Theory of operation
-------------------
``fwswarm run`` flies a mission with three kinds of processes talking MAVLink 2 over UDP: the simulated
autopilots (:class:`vehicle_sim.server.VehicleSim` around :class:`vehicle_sim.core.AutopilotCore`), the
group controllers (:class:`gcs.controller.group.GroupController`) and the ground station
(:class:`gcs.station.core.GroundStation`). Each of those is a sans-I/O object; the processes only move bytes.

:class:`LoopbackRun` runs the *same objects* in one thread and moves the *same bytes* between them through
in-memory queues instead of sockets. Every observation a controller makes is therefore quantised exactly as
on the wire (LOCAL_POSITION_NED float32 metres, ADSB_VEHICLE lat/lon in degE7, heading in cdeg, speed in cm/s,
the receiver's ADSB list radius and length), every command is what the adapter encoded (float32 speed and
yaw rate, or ArduPlane's COMMAND_INTs), breakdowns and collisions reach the controllers only through the
ground station's notices at its tick frames, and the planner runs in the ground station on the telemetry it
received. That is the observation model of the MAVLink path, with no second copy of any of it.

Time: a virtual wall clock (seconds) replaces ``time.monotonic`` for every party. Inside a lockstep frame it
stands still (every answer arrives "at once"); it moves on by one frame period after each frame (so that
heartbeats, assignment repeats and other wall-clock timers keep their rates), and, when nobody has anything
to send, by the timeout the simulator waits for (bring-up retries, pacing). The lockstep protocol makes the
trajectories independent of how fast the parties answer, so a lockstep ``fwswarm run`` of the same mission
gives the same trajectories and events (``tests/mavlink/test_equivalence.py``; the full-size comparison is
in ``docs/equivalence.md``).

Message order within a virtual instant: the simulator's datagrams are delivered in the order it sent them;
the station and then every controller (in group order) handle what they received, repeatedly, until nobody
sends anything more; then the simulator gets its datagrams in the order they were sent.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any

import numpy as np

from gcs.controller.group import CONTROLLER_COMPONENT, VEHICLE_LINK_SYSID, GroupController, warm_up
from gcs.mission.schema import Mission
from gcs.station.core import GroundStation, StationConfig
from gcs.station.wire import GCS_COMPID, GCS_SYSID, StationWire
from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim

__all__ = ["LoopbackRun", "LoopbackResult", "run_loopback"]

log = logging.getLogger(__name__)

_TIMER_PERIOD = 0.02  # virtual s between timer runs (as the hosts' 20 ms)


class _VirtualClock:
    """A wall clock that moves only when told to (seconds)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class _MemSim(VehicleSim):
    """:class:`VehicleSim` with its sockets replaced by the loopback's queues."""

    def __init__(self, config: SimConfig, clock: _VirtualClock, run: LoopbackRun) -> None:
        super().__init__(config, wall_clock=clock)
        self._run = run

    def open(self) -> None:
        cfg = self.config
        self._mux = _NoMux()  # type: ignore[assignment]
        self.ports = list(range(cfg.count))
        self._parsers = [Parser(self.signing, fast=True) for _ in range(cfg.count)]

    def close(self) -> None:
        self._mux = None

    def _poll(self, timeout: float) -> list[tuple[int, bytes, Hashable]]:
        return self._run.service(timeout)

    def _send(self, i: int, data: bytes, addr: Any) -> None:
        self.datagrams_out += 1
        self._run.from_vehicle(i, data, addr)


class _NoMux:
    """Stands for the socket multiplexer (``VehicleSim`` checks that one is open)."""


class _Controller:
    """One group controller and its encoders and parsers (as :class:`gcs.controller.host.HostedController`)."""

    def __init__(self, ctl: GroupController, members: list[int]) -> None:
        self.ctl = ctl
        self.members = members
        self.member_of = {i: k for k, i in enumerate(members)}
        self.gcs_enc = Encoder(ctl.sysid, CONTROLLER_COMPONENT, dialect=fwd)
        self.gcs_parser = Parser(fast=True, dialect=fwd)
        self.veh_enc = Encoder(VEHICLE_LINK_SYSID, CONTROLLER_COMPONENT)
        self.veh_parser = Parser(fast=True)
        self.inbox: deque[tuple[str, int, bytes]] = deque()
        self.addr = ("ctl", ctl.group)


class LoopbackResult:
    """What a loopback run produced.

    Attributes:
        station: the ground station (its records are the trajectory and metrics).
        truth: the simulator's ground truth (``VehicleSim.ground_truth``).
        outcome: ``"end"`` or why it stopped.
        wall_time_s: wall seconds of the run.
        frames: frames stepped.
    """

    def __init__(self, station: GroundStation, truth: dict[str, Any], outcome: str, wall_time_s: float,
                 frames: int) -> None:
        self.station = station
        self.truth = truth
        self.outcome = outcome
        self.wall_time_s = wall_time_s
        self.frames = frames


class LoopbackRun:
    """The simulator, the ground station and every group controller of ``mission`` in this thread.

    Args:
        mission: the mission (as ``fwswarm run`` flies it: lockstep, the mission's control rate).
        profile: autopilot profile of the simulated vehicles (``fwswarm`` or ``arduplane``).
        adapter: command adapter (``auto`` or a name of :data:`gcs.controller.adapters.ADAPTER_NAMES`); default the
            mission's ``mavlink.adapter``.
        events_path: write the ground station's events here, one JSON line each, as they happen.
    """

    def __init__(self, mission: Mission, *, profile: str = "fwswarm", adapter: str | None = None,
                 events_path: Path | None = None) -> None:
        from gcs.mission.vehicles import sim_config_from_mission

        self.m = mission
        self.rate = 1.0 / mission.time.control_period
        self.clock = _VirtualClock()
        cfg = sim_config_from_mission(mission, clock="lockstep", rate=self.rate, wait_controllers=mission.n_base,
                                      start_timeout=300.0, lockstep_timeout=5.0, profile=profile)
        self.sim = _MemSim(cfg, self.clock, self)
        scfg = StationConfig(rate=self.rate, lockstep=True, frame_timeout=10.0)
        self.st = GroundStation(mission, scfg)
        adapter = adapter or mission.mavlink_adapter
        self.ctls: list[_Controller] = []
        for g in range(self.st.n_groups):
            ctl = GroupController(g, mission, rate=self.rate, lockstep=True, frame_timeout=10.0,
                                  tick_every=scfg.tick_every, adapter=adapter)
            self.ctls.append(_Controller(ctl, np.flatnonzero(self.st.group == g).tolist()))
        self.enc = Encoder(GCS_SYSID, GCS_COMPID, dialect=fwd)
        self.wire = StationWire(self.st, self._to_vehicle_from_station, self._to_controller, latency_probes=False,
                                clock_ns=lambda: int(self.clock.now * 1e9))
        self.to_sim: list[tuple[int, bytes, Hashable]] = []
        self.to_station: deque[tuple[int, bytes]] = deque()
        self.to_station_ctl: deque[tuple[int, bytes]] = deque()
        self._last_timer = -math.inf
        self.end_frame = int(round(mission.time.t_end * self.rate))
        self.ended = False
        self._events_f = open(events_path, "w", encoding="utf-8") if events_path is not None else None
        self.msgs = 0

    # ------------------------------------------------------------------ routing
    def from_vehicle(self, i: int, data: bytes, addr: Any) -> None:
        """A datagram aircraft ``i`` sent to ``addr`` (its controller or the station's network socket)."""
        if addr[0] == "gcs":
            self.to_station.append((i, data))
        else:
            self.ctls[addr[1]].inbox.append(("veh", i, data))

    def _to_vehicle_from_station(self, i: int, msg: Any) -> None:
        g = int(self.st.group[i])
        self.to_sim.append((i, self.enc.encode(msg), ("gcs", g)))

    def _to_controller(self, g: int, msg: Any) -> None:
        self.ctls[g].inbox.append(("gcs", -1, self.enc.encode(msg)))

    def _send_groups(self, msgs: dict[int, list[Any]]) -> None:
        for g, lst in msgs.items():
            for m in lst:
                self._to_controller(g, m)

    # ------------------------------------------------------------------ the station
    def _station_step(self) -> bool:
        """Handle the station's input and close what can be closed; True if anything was done."""
        st = self.st
        busy = bool(self.to_station or self.to_station_ctl)
        while self.to_station:
            self.wire.on_vehicle_data(*self.to_station.popleft())
        while self.to_station_ctl:
            g, data = self.to_station_ctl.popleft()
            self.wire.on_controller_data(data, ("ctl", g), self.clock.now)
        now = self.clock.now
        while True:
            f = st.closable(now)
            if f < 0:
                break
            busy = True
            self._send_groups(st.close_frame(f, now))
            if f >= self.end_frame:
                self.ended = True
        first = st.first_ticks()
        if first:
            busy = True
            self._send_groups(first)
        self._write_events()
        return busy

    def _write_events(self) -> None:
        evs = self.st.drain_events()
        if self._events_f is not None:
            for ev in evs:
                self._events_f.write(json.dumps(ev.as_dict()) + "\n")

    # ------------------------------------------------------------------ controllers
    def _controller_step(self, h: _Controller) -> bool:
        ctl = h.ctl
        now = self.clock.now
        busy = bool(h.inbox)
        while h.inbox:
            kind, i, data = h.inbox.popleft()
            if kind == "gcs":
                for msg in h.gcs_parser.feed(data):
                    for dest, r in ctl.on_gcs_message(msg, h.addr, now):
                        self._controller_send(h, dest, [r])
                continue
            k = h.member_of.get(i)
            if k is None:
                continue
            for dest, r in ctl.on_member_data(k, data, h.veh_parser, now)[1]:
                self._controller_send(h, dest, [r])
        ms = ctl.ready(now)
        if ms >= 0:
            busy = True
            batch: dict[Any, list[Any]] = {}
            for dest, msg in ctl.compute(ms, now):
                batch.setdefault(dest, []).append(msg)
            for dest, msgs in batch.items():
                self._controller_send(h, dest, msgs)
        return busy

    def _controller_send(self, h: _Controller, dest: Any, msgs: list[Any]) -> None:
        """As :meth:`gcs.controller.host.HostedController.send_many`: one datagram per destination."""
        self.msgs += len(msgs)
        if dest == "gcs" or isinstance(dest, tuple):
            self.to_station_ctl.append((h.ctl.group, b"".join(h.gcs_enc.encode(m) for m in msgs)))
        else:
            k = int(dest)
            if 0 <= k < len(h.members):
                self.to_sim.append((h.members[k], b"".join(h.veh_enc.encode(m) for m in msgs), h.addr))

    # ------------------------------------------------------------------ scheduling
    def _timers(self) -> None:
        now = self.clock.now
        if now - self._last_timer < _TIMER_PERIOD:
            return
        self._last_timer = now
        self.wire.greet(now)
        self._send_groups(self.st.poll(now))
        for h in self.ctls:
            for dest, msg in h.ctl.poll(now):
                self._controller_send(h, dest, [msg])

    def _settle(self) -> None:
        """Let the station and the controllers handle everything until nobody sends anything more."""
        self._timers()
        while True:
            busy = self._station_step()
            for h in self.ctls:
                busy = self._controller_step(h) or busy
            if not busy:
                return

    def service(self, timeout: float) -> list[tuple[int, bytes, Hashable]]:
        """The simulator's poll: everything sent to it, after the others had their turn; if there is
        nothing, virtual time moves on by ``timeout`` (at least 1 ms) and the others get another turn."""
        self._settle()
        if not self.to_sim:
            self.clock.now += max(timeout, 1e-3)
            self._settle()
        out, self.to_sim = self.to_sim, []
        return out

    def run(self, progress: Callable[[float, float], None] | None = None) -> LoopbackResult:
        """Fly to the mission's end; returns the result."""
        warm_up()
        wall0 = time.monotonic()
        sim = self.sim
        sim.open()
        period = 1.0 / self.rate
        limit = self.end_frame + int(5 * self.rate)
        outcome = "end"
        try:
            while not self.ended:
                if sim.core.frame > limit:
                    outcome = f"the ground station closed no frame after t = {self.st.sim_time:.2f} s"
                    break
                sim.step_frame()
                self.clock.now += period
                if progress is not None and sim.core.frame % max(1, int(self.rate)) == 0:
                    progress(self.st.sim_time, self.m.time.t_end)
            self._settle()
            self._write_events()
        finally:
            sim.close()
            if self._events_f is not None:
                self._events_f.close()
        return LoopbackResult(self.st, sim.ground_truth(), outcome, time.monotonic() - wall0, sim.core.frame)


def run_loopback(mission: Mission, out: Path, *, figures: bool = True, profile: str = "fwswarm",
                 adapter: str | None = None, progress: Callable[[float, float], None] | None = None
                 ) -> dict[str, Any]:
    """Fly ``mission`` through :class:`LoopbackRun` and write ``fwswarm run``'s outputs into ``out``:
    ``metrics.json`` (``"transport": "loopback"``, ``"observation": "mavlink"``), ``trajectory.npz`` (from
    the ground station's telemetry, as ``fwswarm run``), ``events.jsonl`` and ``sim_truth.json``.

    Returns:
        The metrics document.
    """
    from gcs.station.host import write_outputs
    from gcs.station.wire import vehicle_link_stats
    from vehicle_sim.cli import write_truth

    out.mkdir(parents=True, exist_ok=True)
    lr = LoopbackRun(mission, profile=profile, adapter=adapter, events_path=out / "events.jsonl")
    res = lr.run(progress)
    write_truth(out / "sim_truth.json", res.truth)
    extra = {"transport": "loopback", "observation": "mavlink", "outcome": res.outcome, "clock": "lockstep",
             "rate_hz": lr.rate, "controllers": res.station.controller_summary(), "messages_from_controllers": lr.msgs,
             "vehicle_links": vehicle_link_stats(res.station, lr.wire)}
    return write_outputs(res.station, out, wall_time_s=res.wall_time_s, figures=figures, extra=extra)
