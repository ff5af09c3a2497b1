"""Per-aircraft log lines, folded: the same event for many aircraft at once is one line.

A simulator of 360 aircraft sees many events happen to many aircraft in the same frame (every aircraft's
controller falls silent when a run ends, a group of 9 launches, 360 aircraft enter the setpoint failsafe).
:class:`FoldedLog` gathers such lines and writes each distinct ``(level, text)`` once when flushed::

    aircraft 7: Failsafe: no setpoint 1s, holding course and speed             (one aircraft)
    360 aircraft (0-359): controller silent for 5.00 s at frame 601; ...  [40 peers: 127.0.0.1:54611, ...]

``detail`` (e.g. the peer) is kept out of the folded text and summarised after it; a ``{frame}`` in the text
becomes the frame or range of frames the line gathered. A line is held for a short window (one second of the
owner's time) so that the same event a frame later joins it. The owner flushes at its own rhythm (the fleet
before each physics step, in simulated time; the lockstep clock at each frame, in wall time; both completely
when the simulator closes); nothing here reads a clock. Sans-I/O apart from the ``logging`` calls.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable

__all__ = ["FoldedLog", "index_ranges"]

_DETAILS_SHOWN = 3


def index_ranges(indices: Iterable[int]) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2,5,7-8"`` (sorted, duplicates dropped)."""
    out: list[str] = []
    run: list[int] = []
    for k in sorted(set(indices)):
        if run and k == run[-1] + 1:
            run.append(k)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [k]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)


class FoldedLog:
    """Gathers per-aircraft lines for one logger and writes them folded by :meth:`flush`.

    Args:
        logger: where the lines go.
        window: a line is held until it is this old (s, in the owner's time: wall or simulated), so that the
            same event a moment later for other aircraft (a controller that fell silent one frame after the
            others) joins it; 0 writes at every flush.
    """

    def __init__(self, logger: logging.Logger, window: float = 0.0) -> None:
        self.logger = logger
        self.window = window
        self._pending: dict[tuple[int, str], _Line] = {}

    def add(self, level: int, i: int, text: str, detail: str | None = None, *, frame: int | None = None,
            now: float = 0.0) -> None:
        """Note ``text`` about aircraft ``i`` at ``level`` and time ``now``.

        Args:
            detail: what differs between aircraft (e.g. the peer address), summarised after the folded text.
            frame: the frame number ``{frame}`` in ``text`` stands for (``frame 7501`` or ``frames 7501-7502``).
        """
        if not self.logger.isEnabledFor(level):
            return
        line = self._pending.get((level, text))
        if line is None:
            line = self._pending[(level, text)] = _Line(now)
        line.who.append(i)
        if detail is not None and detail not in line.details:
            line.details.append(detail)
        if frame is not None:
            line.frames.append(frame)

    def __len__(self) -> int:
        return len(self._pending)

    def flush(self, now: float | None = None) -> None:
        """Write the gathered lines noted at least ``window`` before ``now`` (all of them if ``now`` is None),
        one per distinct (level, text), in the order first noted."""
        if not self._pending:
            return
        due = [k for k, line in self._pending.items() if now is None or now - line.since >= self.window]
        for key in due:
            level, text = key
            line = self._pending.pop(key)
            if line.frames:
                lo, hi = min(line.frames), max(line.frames)
                text = text.replace("{frame}", f"frame {lo}" if lo == hi else f"frames {lo}-{hi}")
            extra = ""
            if line.details:
                shown = ", ".join(line.details[:_DETAILS_SHOWN]) + (", ..." if len(line.details) > _DETAILS_SHOWN
                                                                    else "")
                extra = f" [{shown}]" if len(line.details) == 1 else f" [{len(line.details)} peers: {shown}]"
            who = line.who
            if len(set(who)) == 1:
                self.logger.log(level, "aircraft %d: %s%s", who[0], text, extra)
            else:
                self.logger.log(level, "%d aircraft (%s): %s%s", len(set(who)), index_ranges(who), text, extra)


class _Line:
    __slots__ = ("since", "who", "details", "frames")

    def __init__(self, since: float) -> None:
        self.since = since
        self.who: list[int] = []
        self.details: list[str] = []
        self.frames: list[int] = []
