"""Lockstep clock bookkeeping (sans-I/O): which controlling peers hold the simulated clock.

The clock's contract
--------------------
Frame ``k``'s telemetry goes out with ``time_boot_ms = round(k * 1000 / rate)``.

A *controlling peer* (controller) of aircraft ``i`` is an address whose setpoint aircraft ``i``
*accepted*: a SET_POSITION_TARGET_LOCAL_NED or a GUIDED_CHANGE_* command
(:func:`vehicle_sim.core.is_setpoint`) that the autopilot applied (it counts it in
``fleet.counters["accepted_setpoints"]``). A setpoint the autopilot rejects (NaN, a wrong frame or
type mask, not in GUIDED, a DENIED or FAILED command) never makes its sender a controller, and
plain ground stations (HEARTBEAT, parameters, missions, ...) never hold the clock.

Frame ``k`` is *answered* by a controller when, after frame ``k``'s telemetry went out, it sends
aircraft ``i`` either a message whose ``time_boot_ms`` equals frame ``k``'s time_boot_ms (e.g.
SET_POSITION_TARGET_LOCAL_NED echoing it) or a setpoint without a ``time_boot_ms`` field
(COMMAND_INT). A message carrying a *different* time_boot_ms does not answer (it is late). Once a
peer is a controller, its answers count whether or not the autopilot applies them (a broken-down
aircraft ignores setpoints, but its controller is still in step).

The simulator (:class:`vehicle_sim.server.VehicleSim`) then runs as follows:

* **while at least one live controller exists**, it advances to frame ``k + 1`` as soon as every
  live controller has answered frame ``k`` (free-running: as fast as the controllers answer);
* a controller that has not answered within the wall-clock ``timeout`` is marked *silent* and stops
  holding the clock; it becomes live again with its next answer;
* **while no live controller exists** (nobody, or only ground stations), frames are paced to wall
  time: one frame every ``1 / (rate * speedup)`` s, as the ``realtime`` clock does;
* ``wait_controllers = K`` additionally holds frame 0 until ``K`` aircraft have a controller (or
  ``start_timeout`` passes);
* a frame in which aircraft were launched (a group joining later) is held, while controllers hold the
  clock, until each of them has a controller that answered it (or ``launch_timeout`` passes): their
  controllers bring them up while simulated time stands still, so the join takes effect at a defined
  frame.

All times here are passed in (seconds); this module never reads a clock.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

from .core import is_setpoint
from .logfold import FoldedLog

__all__ = ["LockstepClock"]

log = logging.getLogger(__name__)

_LOG_WINDOW = 1.0
"""Wall seconds a controller event waits for the same event of other aircraft before it is logged (folded)."""


@dataclass
class _Controller:
    answered: int = -1
    live: bool = True


class LockstepClock:
    """Tracks controllers and answers per frame.

    Args:
        timeout: wall-clock seconds a live controller may take to answer a frame.
    """

    def __init__(self, timeout: float) -> None:
        if not timeout > 0:
            raise ValueError(f"lockstep timeout must be > 0 s, got {timeout}")
        self.timeout = timeout
        self.frame = 0
        self.frame_ms = 0
        self.started_at = 0.0
        self._ctl: dict[tuple[int, Hashable], _Controller] = {}
        self._order: list[_Controller] = []
        """The controllers in the order they appeared (new ones go last)."""
        self._scan = 0
        """:meth:`ready`: every controller before this index in :attr:`_order` has answered the current frame or
        is silent (answers only accumulate within a frame; a new controller is appended after the index)."""
        self.silenced = 0
        """How many times a controller was marked silent."""
        self._log = FoldedLog(log, window=_LOG_WINDOW)
        """Controller events of the frame, written folded (one line for many aircraft) when the next begins."""

    def begin_frame(self, frame: int, frame_ms: int, now: float) -> None:
        """Frame ``frame`` (time_boot_ms ``frame_ms``) has been sent at wall time ``now``."""
        self._log.flush(now)
        self.frame, self.frame_ms, self.started_at = frame, frame_ms, now
        self._scan = 0

    def flush_log(self) -> None:
        """Write the controller events gathered since the frame began (folded; also done by :meth:`begin_frame`)."""
        self._log.flush()

    def note(self, i: int, peer: Hashable, msg: Any, accepted: bool | None = None) -> bool:
        """Account a valid message from ``peer`` to aircraft ``i``; return True if it answers the frame.

        Args:
            accepted: whether the autopilot applied the setpoint ``msg`` (``None``: treat every
                setpoint as accepted, for callers that do not know).
        """
        setpoint = is_setpoint(msg)
        if not setpoint and (i, peer) not in self._ctl:  # neither a controller nor making one
            return False
        return self.note_fields(i, peer, setpoint, getattr(msg, "time_boot_ms", None),
                                setpoint if accepted is None else accepted)

    def note_fields(self, i: int, peer: Hashable, setpoint: bool, time_boot_ms: int | None,
                    accepted: bool = True) -> bool:
        """:meth:`note` for a message already classified: is it a setpoint, its ``time_boot_ms``
        (``None`` if the message has no such field) and did the autopilot apply it (only an applied
        setpoint makes a new controller)."""
        key = (i, peer)
        c = self._ctl.get(key)
        if c is None:
            if not (setpoint and accepted):
                return False
            c = self._ctl[key] = _Controller()
            self._order.append(c)
            self._log.add(logging.INFO, i, "a controlling peer holds the clock from {frame}", _peer_text(peer),
                          frame=self.frame, now=self.started_at)
        answers = (time_boot_ms == self.frame_ms) if time_boot_ms is not None else setpoint
        if answers:
            self._answered(c, i, peer)
        return answers

    def _answered(self, c: _Controller, i: int, peer: Hashable) -> None:
        """Controller ``c`` (``peer`` of aircraft ``i``) answered the current frame: live again if it was not."""
        c.answered = self.frame
        if not c.live:
            c.live = True
            self._log.add(logging.INFO, i, "controller answered again at {frame}, holding the clock",
                          _peer_text(peer), frame=self.frame, now=self.started_at)

    def answer(self, i: int, peer: Hashable, time_boot_ms: int) -> bool:
        """:meth:`note_fields` of a setpoint carrying ``time_boot_ms`` from ``peer`` to aircraft ``i``, if ``peer``
        is already a controller of ``i`` (then whether the autopilot applies it does not matter); returns
        False, noting nothing, if it is not."""
        c = self._ctl.get((i, peer))
        if c is None:
            return False
        if time_boot_ms == self.frame_ms:
            self._answered(c, i, peer)
        return True

    def answer_many(self, aircraft: list[int], peer: Hashable, time_boot_ms: list[int],
                    eligible: list[bool]) -> list[bool]:
        """:meth:`answer` of the setpoints ``peer`` sent ``aircraft[k]``, for the ``eligible`` ones (the others
        are not noted: False)."""
        out = [False] * len(aircraft)
        ctl = self._ctl
        f, ms = self.frame, self.frame_ms
        for k, (i, tb, ok) in enumerate(zip(aircraft, time_boot_ms, eligible, strict=True)):
            if not ok:
                continue
            c = ctl.get((i, peer))
            if c is None:
                continue
            out[k] = True
            if tb == ms:
                if c.live:
                    c.answered = f
                else:
                    self.answer(i, peer, tb)
        return out

    def note_setpoints(self, keys: list[tuple[int, Hashable]], time_boot_ms: list[int]) -> None:
        """:meth:`note_fields` of applied setpoints carrying a ``time_boot_ms`` (the batched setpoint path), in
        order: ``keys[k]`` = ``(aircraft, peer)`` sent ``time_boot_ms[k]``."""
        ctl = self._ctl
        f, ms = self.frame, self.frame_ms
        for key, tb in zip(keys, time_boot_ms, strict=True):
            c = ctl.get(key)
            if c is not None and c.live:
                if tb == ms:
                    c.answered = f
                continue
            self.note_fields(key[0], key[1], True, tb)

    def ready(self) -> bool:
        """True when every live controller has answered the current frame."""
        f = self.frame
        order = self._order
        k = self._scan
        n = len(order)
        while k < n:
            c = order[k]
            if c.live and c.answered < f:
                self._scan = k
                return False
            k += 1
        self._scan = k
        return True

    def answered(self, i: int) -> bool:
        """True when aircraft ``i`` has a live controller that answered the current frame."""
        f = self.frame
        return any(c.live and c.answered >= f for (j, _), c in self._ctl.items() if j == i)

    def deadline(self) -> float:
        """Wall time at which unanswered controllers are marked silent."""
        return self.started_at + self.timeout

    def expire(self, now: float) -> int:
        """Mark live controllers that missed the deadline silent; return how many."""
        if now < self.deadline():
            return 0
        n = 0
        for (i, peer), c in self._ctl.items():
            if c.live and c.answered < self.frame:
                c.live = False
                n += 1
                self._log.add(logging.WARNING, i, f"controller silent for {self.timeout:.2f} s at {{frame}}; "
                              "not holding the clock", _peer_text(peer), frame=self.frame, now=now)
        self.silenced += n
        return n

    def drop(self, i: int, peer: Hashable) -> None:
        """``peer``'s link to aircraft ``i`` closed: it stops holding the clock at once (a silent
        controller); its next answer makes it live again."""
        c = self._ctl.get((i, peer))
        if c is not None and c.live:
            c.live = False
            self._log.add(logging.WARNING, i, "controller disconnected at {frame}; not holding the clock",
                          _peer_text(peer), frame=self.frame, now=self.started_at)

    def holding(self) -> bool:
        """True while at least one live controller exists (the clock free-runs on their answers;
        otherwise the simulator paces frames to wall time)."""
        return any(c.live for c in self._ctl.values())

    def controlled(self) -> int:
        """Number of aircraft with at least one live controller."""
        return len({i for (i, _), c in self._ctl.items() if c.live})

    def controller_keys(self) -> list[tuple[int, Hashable]]:
        """``(aircraft, peer)`` of every known controller (live or silent)."""
        return list(self._ctl)

    def controller_keys_view(self) -> Any:
        """:meth:`controller_keys` without a copy (a live view: controllers are only ever added)."""
        return self._ctl.keys()


def _peer_text(peer: Hashable) -> str:
    """``('127.0.0.1', 5000)`` -> ``127.0.0.1:5000`` (other peers: their str)."""
    if isinstance(peer, tuple) and len(peer) == 2:
        return f"{peer[0]}:{peer[1]}"
    return str(peer)
