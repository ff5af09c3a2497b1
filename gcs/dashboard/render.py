"""The ground station's live terminal dashboard and its plain-text fallback.

Everything here only *renders* :class:`gcs.dashboard.status.SwarmSnapshot` objects; nothing opens a socket or
reads a clock except the two reporters' rate limits (their clock is an argument).

Theory of operation
-------------------
:func:`render` is a pure function ``(snapshot, width, height) -> renderable``. It lays the screen
out itself, line by line, as lists of rich :class:`~rich.segment.Segment` (every line padded or
cropped to exactly ``width`` cells, at most ``height`` lines), instead of composing rich ``Layout``
/ ``Table`` objects: the result never wraps, its size is known in advance, and a 360-aircraft frame
at 200x60 costs a few milliseconds (``benchmarks/bench_dashboard.py``), which matters in a process
that also handles ~20 000 MAVLink messages per second.

Screen layout (top to bottom)::

    header   2 lines: mission, method, clock, sim time / t_end and a progress bar;
             aircraft "360/360 ok · 0 broken · 0 lost", then as many as fit of real-time factor, wall
             time, MAVLink messages per second in and out and overall loss
    middle   groups (left) | map (right)
    events   the most recent events, newest at the bottom

* **Compact** (narrower than 112 columns or lower than 34 lines, e.g. 80x24): the groups fold into a
  grid of one coloured cell per group (``12O``: group id and a one-letter state, black on green = ok,
  black on yellow = degraded, white on red = broken / lost, grey = waiting), a legend, then the
  details of the worst few groups (state, alive/broken/lost, max formation error, speed spread, min
  separation, controller heartbeat age, link loss). The map takes the rest of the width.
* **Full** (e.g. 200x60): a table of every group, one row each (state, alive/size, broken, lost,
  formation error mean/max, speed spread, min separation, controller heartbeat age, link loss); when
  the groups do not all fit, the worst groups are listed first (then the rest by id) and a last line
  counts the ones left out. The map is bigger and the event list longer.
* Below 50x12 only the header, a one-line group summary and the events are shown.

The map (:mod:`gcs.dashboard.mapview`) is drawn with half-block characters (two square "pixels" per
terminal cell, cells being about twice as high as wide): aircraft coloured by group (a 12-colour
palette indexed by group id, so neighbouring groups of the checkerboard structure differ), lost
aircraft as a dim red ``+`` at their last known position, broken-down aircraft as a red ``x``,
obstacles as filled light-grey circles of block glyphs (at least one pixel), areas A (grey) and B
(gold) outlined and labelled.
The view is the bounding box of the known aircraft, the obstacles and area B (and area A while no
aircraft has been heard), widened to the map's aspect ratio with north up.

:class:`Dashboard` wraps :class:`rich.live.Live` (``auto_refresh=False``, no alternate screen by
default; :meth:`Dashboard.update` renders at most ``refresh_per_second`` times per second of wall time,
in the caller's thread, at the console's current size); log lines and prints during the live display
appear above it; on close (also on ``KeyboardInterrupt``) the last frame stays, the cursor is restored
and a summary line follows. :class:`PlainReporter` writes one line per new event and a progress line
every few seconds to a stream, for ``--no-dashboard`` and non-terminals; :func:`make_reporter` picks
one. ``python -m gcs.dashboard.render --demo`` animates synthetic snapshots (:mod:`gcs.dashboard.demo`).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from types import TracebackType
from typing import TextIO

import numpy as np
from rich.cells import cell_len
from rich.console import Console, ConsoleOptions, RenderResult
from rich.live import Live
from rich.measure import Measurement
from rich.segment import Segment
from rich.style import Style

from gcs.dashboard.demo import demo_snapshot
from gcs.dashboard.mapview import (
    MARK_BROKEN,
    MARK_CHAR,
    MARK_LOST,
    PX_AREA_A,
    PX_AREA_B,
    PX_COLOUR,
    PX_OBSTACLE,
    Line,
    fit_view,
    map_lines,
)
from gcs.dashboard.status import (
    AIRCRAFT_BROKEN,
    AIRCRAFT_LOST,
    AIRCRAFT_OK,
    GROUP_EVENT_KINDS,
    EventRecord,
    GroupStatus,
    SwarmSnapshot,
)
from vehicle_sim.logfold import index_ranges

__all__ = ["render", "Screen", "Dashboard", "PlainReporter", "make_reporter", "summary_line", "progress_line", "event_line",
           "event_lines", "time_left", "duration", "demo_snapshot", "STATE_LETTER"]

STATE_LETTER: dict[str, str] = {"waiting": "W", "ok": "O", "degraded": "D", "broken": "B", "lost": "L"}
"""One-letter group states of the compact grid."""

_STATE_STYLE = {"waiting": "grey62", "ok": "green", "degraded": "yellow", "broken": "red", "lost": "bold red"}
_CELL_STYLE = {"waiting": Style(color="black", bgcolor="grey50"), "ok": Style(color="black", bgcolor="green"),
               "degraded": Style(color="black", bgcolor="yellow"), "broken": Style(color="white", bgcolor="red"),
               "lost": Style(color="white", bgcolor="red", bold=True)}
_SEVERITY = {"lost": 4, "broken": 3, "degraded": 2, "ok": 1, "waiting": 0}
_EVENT_STYLE = {"breakdown": "red", "vehicle_lost": "red", "vehicle_back": "green", "controller_lost": "bold red",
                "controller_back": "green", "collision": "bold red", "planner": "cyan", "link_degraded": "yellow",
                "link_ok": "green", "join": "blue", "info": "grey62",
                "airborne": "blue"}

_COMPACT_MIN = (112, 34)  # below this width or height: the compact layout
_TINY = (50, 12)  # below this: no map, no grid
_EVENTS_MIN = 4  # event lines of the compact layout (an 80x24 terminal shows 4, and 3 in the final frame)
_DIM = Style(color="grey62")
_BOLD = Style(bold=True)
_TITLE = Style(bold=True, color="bright_white")

# ------------------------------------------------------------------------------------------ formatting
def _num(x: float, width: int, digits: int = 2) -> str:
    """``x`` right-aligned in ``width`` cells, dropping decimals before overflowing; '-' for NaN."""
    if math.isnan(x):
        return "-".rjust(width)
    if math.isinf(x):
        return ("inf" if x > 0 else "-inf").rjust(width)
    for d in range(digits, -1, -1):
        s = f"{x:.{d}f}"
        if len(s) <= width:
            return s.rjust(width)
    return (">" + "9" * (width - 1)).rjust(width) if x > 0 else ("<-" + "9" * (width - 2)).rjust(width)


def _pct(x: float, width: int) -> str:
    """A fraction 0..1 as a percentage in ``width`` cells."""
    if math.isnan(x):
        return "-".rjust(width)
    return (_num(100.0 * x, width - 1, 1) + "%") if width > 1 else "%"


def _plain(x: float, digits: int = 2, pct: bool = False) -> str:
    """``x`` with ``digits`` decimals (a percentage of a fraction if ``pct``), '-' for NaN."""
    if math.isnan(x):
        return "-"
    return f"{100 * x:.{digits}f}%" if pct else f"{x:.{digits}f}"


def _rate(x: float) -> str:
    """Messages per second, short (``850``, ``20.1k``, ``1.2M``)."""
    if math.isnan(x):
        return "-"
    if x < 1000:
        return f"{x:.0f}"
    if x < 1e6:
        return f"{x / 1e3:.1f}k"
    return f"{x / 1e6:.1f}M"


def _age(x: float, width: int) -> str:
    """Controller heartbeat age (s); 'never' when never heard."""
    if math.isinf(x):
        return "never".rjust(width) if width >= 5 else "-".rjust(width)
    return _num(x, width, 1)


def _counts(snap: SwarmSnapshot) -> tuple[int, int, int, int]:
    """Aircraft (ok, broken, lost, waiting): waiting = not heard yet (no position: a late group not launched,
    or before the first report); ok = the others in state ok."""
    st = np.asarray(snap.state)
    pos = np.asarray(snap.pos, dtype=float).reshape(-1, 2)
    waiting = (st == AIRCRAFT_OK) & np.isnan(pos[:, 0]) if pos.shape[0] == st.shape[0] else np.zeros(st.shape, bool)
    return (int(np.count_nonzero((st == AIRCRAFT_OK) & ~waiting)), int(np.count_nonzero(st == AIRCRAFT_BROKEN)),
            int(np.count_nonzero(st == AIRCRAFT_LOST)), int(np.count_nonzero(waiting)))


def _group_counts(groups: Iterable[GroupStatus]) -> dict[str, int]:
    out = dict.fromkeys(STATE_LETTER, 0)
    for g in groups:
        out[g.state] = out.get(g.state, 0) + 1
    return out


_CONTROL = {c: " " for c in (*range(32), 127)}


def _clean(text: str) -> str:
    """``text`` with control characters (newlines, tabs, escapes) as spaces: one line, no terminal codes."""
    return text.translate(_CONTROL)


def _subject(ev: EventRecord) -> str:
    if ev.who < 0:
        return "swarm"
    return f"group {ev.who}" if ev.kind in GROUP_EVENT_KINDS else f"aircraft {ev.who}"


def event_line(ev: EventRecord) -> str:
    """One event as a log line: ``t=12.35 s breakdown aircraft 157: motor failure``."""
    return f"t={ev.t:.2f} s {_clean(ev.kind)} {_subject(ev)}: {_clean(ev.detail)}"


def event_lines(events: Sequence[EventRecord]) -> list[str]:
    """The events as log lines (:func:`event_line`), a run of consecutive events of one time, kind and detail about
    several aircraft (or groups) folded into one: ``t=31.70 s info aircraft 0-8,12 (10): uncontrolled (its
    controller is lost)``, the indices as :func:`vehicle_sim.logfold.index_ranges` writes them. (A group's controller
    lost gave one line per member; events.jsonl keeps every event.)"""
    out: list[str] = []
    k = 0
    while k < len(events):
        ev = events[k]
        m = k + 1
        while (m < len(events) and events[m].t == ev.t and events[m].kind == ev.kind
               and events[m].detail == ev.detail and ev.who >= 0 and events[m].who >= 0):
            m += 1
        if m - k == 1:
            out.append(event_line(ev))
        else:
            subject = _subject(ev).split(" ")[0]
            whos = index_ranges(e.who for e in events[k:m])
            out.append(f"t={ev.t:.2f} s {_clean(ev.kind)} {subject} {whos} ({m - k}): {_clean(ev.detail)}")
        k = m
    return out


def _bar(frac: float, width: int) -> str:
    frac = 0.0 if math.isnan(frac) else min(max(frac, 0.0), 1.0)
    n = int(round(frac * width))
    return "#" * n + "-" * (width - n)


def time_left(snap: SwarmSnapshot) -> float:
    """Estimated wall seconds to the end of the flight: simulated seconds left over the recent real-time factor
    (NaN before t = 0 or while the factor is unknown)."""
    rtf = snap.realtime_factor
    if snap.phase or not (math.isfinite(rtf) and rtf > 0.0) or snap.sim_time <= 0.0:
        return float("nan")
    return max(snap.t_end - snap.sim_time, 0.0) / rtf


def duration(seconds: float) -> str:
    """Wall seconds as ``45 s``, ``3 min 20 s`` or ``1 h 05 min`` (``?`` when unknown)."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


def progress_line(snap: SwarmSnapshot) -> str:
    """Plain progress: sim time / t_end with a text bar, rtf, wall time, then before t = 0 what the run waits
    for (:attr:`SwarmSnapshot.phase`) or, flying, the estimated time left; rates, loss, groups and aircraft by
    state."""
    frac = snap.sim_time / snap.t_end if snap.t_end > 0 else float("nan")
    gc = _group_counts(snap.groups)
    ok, broken, lost, waiting = _counts(snap)
    pct = "-" if math.isnan(frac) else f"{100 * frac:.0f}%"
    left = time_left(snap)
    what = (f" | {_clean(snap.phase)} |" if snap.phase
            else f" left ~{duration(left)}" if math.isfinite(left) else "")
    return (f"[{_bar(frac, 20)}] {pct} t={snap.sim_time:.1f}/{snap.t_end:.1f} s rtf {_plain(snap.realtime_factor)} "
            f"wall {snap.wall_time:.1f} s{what} msg/s in {_rate(snap.msgs_in_per_s)} out {_rate(snap.msgs_out_per_s)} "
            f"loss {_plain(snap.loss, 1, pct=True)} | groups {gc['ok']} ok {gc['degraded']} degraded {gc['broken']} broken "
            f"{gc['lost']} lost {gc['waiting']} waiting | aircraft {ok} ok {broken} broken {lost} lost {waiting} waiting"
            + "".join(f" | {_clean(n)}" for n in snap.notes))


def summary_line(snap: SwarmSnapshot | None, interrupted: bool = False, out_dir: str | None = None) -> str:
    """The one-line summary printed when a reporter closes (naming the run's output folder ``out_dir``, if given)."""
    where = f"; outputs in {_clean(str(out_dir))}" if out_dir else ""
    if snap is None:
        return ("fwswarm: interrupted before any status" if interrupted else "fwswarm: no status received") + where
    gc = _group_counts(snap.groups)
    ok, broken, lost, waiting = _counts(snap)
    head = "interrupted" if interrupted else "finished"
    return (f"{_clean(snap.mission)} ({_clean(snap.method)}, {_clean(snap.clock)}) {head} at "
            f"t={snap.sim_time:.1f}/{snap.t_end:.1f} s after "
            f"{snap.wall_time:.1f} s wall (rtf {_plain(snap.realtime_factor)}); groups {gc['ok']} ok, {gc['degraded']} "
            f"degraded, {gc['broken']} broken, {gc['lost']} lost; aircraft {ok} ok, {broken} broken, {lost} lost"
            f"{f', {waiting} waiting' if waiting else ''}; "
            f"loss {_plain(snap.loss, 1, pct=True)}{where}")


# ------------------------------------------------------------------------------------------ lines
class _LineBuilder:
    """Segments of one screen line and their width in cells."""

    __slots__ = ("segs", "width")

    def __init__(self) -> None:
        self.segs: Line = []
        self.width = 0

    def add(self, text: str, style: Style | str | None = None) -> _LineBuilder:
        if text:
            st = Style.parse(style) if isinstance(style, str) else style
            self.segs.append(Segment(text, st))
            self.width += cell_len(text)
        return self

    def fit(self, width: int) -> Line:
        return _fit(self.segs, width)


def _fit(segs: Line, width: int) -> Line:
    """``segs`` padded with spaces or cropped to exactly ``width`` cells (an ellipsis marks a crop)."""
    total = sum(s.cell_length for s in segs)
    if total == width:
        return segs
    if total < width:
        return [*segs, Segment(" " * (width - total))]
    out = Segment.adjust_line_length(segs, max(width - 1, 0), pad=True)
    return [*out, Segment("…", _DIM)] if width > 0 else []


def _text(text: str, width: int, style: Style | str | None = None) -> Line:
    return _LineBuilder().add(text, style).fit(width)


def _block(lines: list[Line], width: int, height: int) -> list[Line]:
    """Exactly ``height`` lines of exactly ``width`` cells."""
    out = [_fit(ln, width) for ln in lines[:height]]
    blank = [Segment(" " * width)] if width > 0 else []
    return out + [blank] * (height - len(out))


def _hjoin(left: list[Line], right: list[Line], gap: int = 1) -> list[Line]:
    sep = Segment(" " * gap)
    return [[*a, sep, *b] for a, b in zip(left, right, strict=True)]


class Screen:
    """The rendered screen: lines of segments, each exactly ``width`` cells."""

    def __init__(self, lines: list[Line], width: int) -> None:
        self.lines = lines
        self.width = width

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        crop = options.max_width < self.width  # the terminal shrank since this frame was laid out
        for line in self.lines:
            yield from (Segment.adjust_line_length(line, options.max_width, pad=False) if crop else line)
            yield Segment.line()

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        return Measurement(self.width, self.width)

    @property
    def text(self) -> str:
        """Plain text of the screen (for logs and tests)."""
        return "\n".join("".join(s.text for s in ln) for ln in self.lines)


# ------------------------------------------------------------------------------------------ header
def _header(snap: SwarmSnapshot, width: int) -> list[Line]:
    frac = snap.sim_time / snap.t_end if snap.t_end > 0 else float("nan")
    a = _LineBuilder()
    a.add(_clean(snap.mission), _TITLE).add(" · ", _DIM).add(_clean(snap.method), "bold cyan").add(" · ", _DIM)
    a.add(_clean(snap.clock), "cyan")
    a.add(" · ", _DIM).add("sim ", _DIM).add(f"{snap.sim_time:.1f}", _BOLD).add(f"/{snap.t_end:.1f} s", None)
    pct = "  -" if math.isnan(frac) else f"{100 * min(max(frac, 0.0), 1.0):3.0f}%"
    room = width - a.width - len(pct) - 2
    if snap.phase:  # before t = 0: what the run waits for, in place of the bar
        a.add("  " + _clean(snap.phase), "yellow")
    elif room >= 8:
        f = 0.0 if math.isnan(frac) else min(max(frac, 0.0), 1.0)
        n = int(round(f * room))
        a.add(" ").add("━" * n, "green").add("━" * (room - n), "grey30").add(" " + pct)
    # line 2: the aircraft first ("360/360 ok · 0 broken · 0 lost"), then as many of rtf, wall time, message
    # rates and loss as fit the width (in that order on the line, chosen by importance: loss, rtf, wall, rates)
    ok, broken, lost, waiting = _counts(snap)
    n = len(snap.state)
    b = _LineBuilder().add("aircraft ", _DIM).add(f"{ok}/{n}", "green" if ok + waiting == n else "yellow")
    b.add(" ok", _DIM).add(" · ", _DIM).add(str(broken), "red" if broken else _BOLD).add(" broken", _DIM)
    b.add(" · ", _DIM).add(str(lost), "red" if lost else _BOLD).add(" lost", _DIM)
    if waiting:
        b.add(" · ", _DIM).add(str(waiting), "grey62").add(" waiting", _DIM)
    rtf = snap.realtime_factor
    left = time_left(snap)
    loss_style = "green" if snap.loss < 0.01 else ("yellow" if snap.loss < 0.05 else "bold red")
    parts = {
        "rtf": _LineBuilder().add("  rtf ", _DIM).add(_plain(rtf) + ("x" if math.isfinite(rtf) else ""), _BOLD),
        "wall": _LineBuilder().add("  wall ", _DIM).add(f"{snap.wall_time:.1f} s", _BOLD),
        "msgs": _LineBuilder().add("  msg/s in ", _DIM).add(_rate(snap.msgs_in_per_s), _BOLD).add(" out ", _DIM)
        .add(_rate(snap.msgs_out_per_s), _BOLD),
        "left": _LineBuilder().add("  left ~", _DIM).add(duration(left), _BOLD) if math.isfinite(left) else _LineBuilder(),
        "loss": _LineBuilder().add("  loss ", _DIM).add(_plain(snap.loss, 1, pct=True),
                                                         "grey62" if math.isnan(snap.loss) else loss_style),
    }
    room = width - b.width
    shown: set[str] = set()
    for key in ("loss", "rtf", "wall", "left", "msgs"):
        if parts[key].width <= room:
            shown.add(key)
            room -= parts[key].width
    for key in ("rtf", "wall", "left", "msgs", "loss"):
        if key in shown:
            b.segs += parts[key].segs
            b.width += parts[key].width
    notes = [_text(_clean(note), width, "bold white on red" if note.startswith("OVERLOADED") else "bold red")
             for note in snap.notes]
    return [a.fit(width), b.fit(width), *notes]


# ------------------------------------------------------------------------------------------ groups
def _worst_first(groups: tuple[GroupStatus, ...]) -> list[GroupStatus]:
    def key(g: GroupStatus) -> tuple[float, float, float, int]:
        frac = g.alive / g.size if g.size > 0 else 1.0
        err = g.formation_error_max if not math.isnan(g.formation_error_max) else -1.0
        return (-_SEVERITY.get(g.state, 0), frac, -err, g.group)

    return sorted(groups, key=key)


def _groups_title(groups: tuple[GroupStatus, ...], width: int) -> Line:
    gc = _group_counts(groups)
    b = _LineBuilder().add(f"groups ({len(groups)}) ", _TITLE)
    for st in ("ok", "degraded", "broken", "lost", "waiting"):
        if gc[st] or st == "ok":
            b.add(f" {gc[st]} ", _BOLD).add(st, _STATE_STYLE[st])
    return b.fit(width)


def _group_grid(groups: tuple[GroupStatus, ...], width: int, rows: int) -> list[Line]:
    """One coloured cell per group (``12O``), as many per line as fit; ``+N`` if they do not all fit."""
    if not groups:
        return [_text("no groups yet", width, _DIM)]
    idw = len(str(max(g.group for g in groups)))
    cw = idw + 2  # id, letter, a space
    per = max(1, (width + 1) // cw)
    cap = per * rows
    shown = groups if len(groups) <= cap else groups[:max(cap - 1, 0)]
    lines: list[Line] = []
    for i in range(0, len(shown), per):
        b = _LineBuilder()
        for g in shown[i:i + per]:
            b.add(f"{g.group:>{idw}d}{STATE_LETTER.get(g.state, '?')}", _CELL_STYLE.get(g.state)).add(" ")
        lines.append(b.segs)
    if len(shown) < len(groups):
        lines = lines or [[]]
        lines[-1].append(Segment(f"+{len(groups) - len(shown)}", _BOLD))
    return lines


_COMPACT_HEAD = f"{'grp':>3s} s {'a/b/l':<8s} {'err':>5s} {'dv':>4s} {'sep':>5s} {'hb':>4s} {'loss':>4s}"
_COMPACT_W = len(_COMPACT_HEAD)


def _compact_row(g: GroupStatus) -> Line:
    """One group in :data:`_COMPACT_HEAD` columns (alive/broken/lost, max formation error...)."""
    b = _LineBuilder()
    b.add(f"{g.group:>3d} ").add(STATE_LETTER.get(g.state, "?"), _STATE_STYLE.get(g.state))
    b.add(f" {f'{g.alive}/{g.broken}/{g.lost}':<8s}", "red" if (g.broken or g.lost) else None)
    b.add(" " + _num(g.formation_error_max, 5)).add(" " + _num(g.speed_spread, 4)).add(" " + _num(g.min_separation, 5))
    b.add(" " + _age(g.controller_age, 4), "red" if g.controller_age > 5 else None)
    b.add(" " + _pct(g.link_loss, 4), "yellow" if g.link_loss >= 0.05 else None)
    return b.segs


_FULL_HEAD = (f"{'grp':>3s} {'state':<8s} {'alive':>5s} {'brk':>3s} {'lost':>4s} {'err m mean/max':>14s} {'dv m/s':>6s} "
              f"{'sep m':>6s} {'hb s':>6s} {'loss':>6s} {'rtt ms':>6s}")
_FULL_W = len(_FULL_HEAD)


def _full_row(g: GroupStatus) -> Line:
    """One group in :data:`_FULL_HEAD` columns."""
    b = _LineBuilder()
    b.add(f"{g.group:>3d} ").add(f"{g.state:<8s}", _STATE_STYLE.get(g.state))
    b.add(f" {f'{g.alive}/{g.size}':>5s}", None if g.alive == g.size else "yellow")
    b.add(f" {g.broken:>3d}", "red" if g.broken else None).add(f" {g.lost:>4d}", "red" if g.lost else None)
    b.add(" " + _num(g.formation_error_mean, 6) + "/" + _num(g.formation_error_max, 7).strip().ljust(7))
    b.add(" " + _num(g.speed_spread, 6)).add(" " + _num(g.min_separation, 6))
    b.add(" " + _age(g.controller_age, 6), "red" if g.controller_age > 5 else None)
    b.add(" " + _pct(g.link_loss, 6), "yellow" if g.link_loss >= 0.05 else None)
    b.add(" " + _num(g.latency_ms, 6, 1))
    return b.segs


def _groups_compact(snap: SwarmSnapshot, width: int, height: int) -> list[Line]:
    groups = tuple(sorted(snap.groups, key=lambda g: g.group))
    lines: list[Line] = [_groups_title(groups, width)]
    if height <= 1:
        return _block(lines, width, height)
    per_row = max(1, (width + 1) // (len(str(max((g.group for g in groups), default=0))) + 2))
    grid_rows = max(1, min(height - 7, math.ceil(len(groups) / per_row)))  # keep room for the worst few groups
    lines += _group_grid(groups, width, grid_rows)
    lines.append(_LineBuilder().add("O", "green").add(" ok ", _DIM).add("D", "yellow").add(" degraded ", _DIM)
                 .add("B", "red").add(" broken ", _DIM).add("L", "bold red").add(" lost ", _DIM)
                 .add("W", "grey62").add(" wait", _DIM).segs)
    left = height - len(lines)
    if left >= 2 and groups:
        lines.append(_text(_COMPACT_HEAD, width, _DIM))
        lines += [_compact_row(g) for g in _worst_first(groups)[:left - 1]]
    return _block(lines, width, height)


def _groups_full(snap: SwarmSnapshot, width: int, height: int) -> list[Line]:
    groups = tuple(sorted(snap.groups, key=lambda g: g.group))
    lines: list[Line] = [_groups_title(groups, width), _text(_FULL_HEAD, width, _DIM)]
    room = height - len(lines)
    if not groups:
        lines.append(_text("no groups yet", width, _DIM))
    elif len(groups) <= room:
        lines += [_full_row(g) for g in groups]
    else:
        shown = max(room - 1, 0)
        worst = [g for g in _worst_first(groups) if g.state != "ok"][:shown]
        picked = {g.group for g in worst}
        rest = [g for g in groups if g.group not in picked][:shown - len(worst)]
        lines += [_full_row(g) for g in worst] + [_full_row(g) for g in rest]
        picked |= {g.group for g in rest}
        hidden = [g for g in groups if g.group not in picked]
        gc = _group_counts(hidden)
        more = ", ".join(f"{v} {k}" for k, v in gc.items() if v)
        lines.append(_text(f"… {len(hidden)} more groups ({more})", width, _DIM))
    return _block(lines, width, height)


# ------------------------------------------------------------------------------------------ map
def _map(snap: SwarmSnapshot, width: int, height: int) -> list[Line]:
    if width < 4 or height < 2:
        return _block([], width, height)
    h = height - 1
    body = map_lines(snap, width, h)
    _, _, s = fit_view(snap, width, 2 * h)
    legend = [("█", PX_COLOUR[PX_OBSTACLE], " obstacle ", " obst "), (MARK_CHAR[MARK_BROKEN][0], MARK_CHAR[MARK_BROKEN][1],
                                                                        " broken ", " brk "),
              (MARK_CHAR[MARK_LOST][0], MARK_CHAR[MARK_LOST][1], " lost ", " lost "),
              ("A", PX_COLOUR[PX_AREA_A], " start ", " "), ("B", PX_COLOUR[PX_AREA_B], " target", "")]
    title = _LineBuilder().add("map ", _TITLE)
    short = width - title.width < sum(1 + len(lg) for _, _, lg, _ in legend)
    for ch, c, lg, sh in legend:
        title.add(ch, c).add(sh if short else lg, _DIM)
    if width - title.width >= 14:
        title.add(f"  {s:.2f} m/px", _DIM)
    return _block([title.segs, *body], width, height)


# ------------------------------------------------------------------------------------------ events
def _events(snap: SwarmSnapshot, width: int, height: int) -> list[Line]:
    if height <= 0:
        return []
    evs = snap.events[-(height - 1):] if height > 1 else ()
    lines: list[Line] = [_LineBuilder().add(f"events ({len(snap.events)} recent)", _TITLE).segs]
    if not snap.events and height > 1:
        lines.append(_text("none yet", width, _DIM))
    for ev in evs:
        b = _LineBuilder().add(f"{ev.t:9.2f} s ", _DIM).add(f"{_clean(ev.kind):<15s}", _EVENT_STYLE.get(ev.kind))
        b.add(f" {_subject(ev)}", _BOLD).add(f": {_clean(ev.detail)}")
        lines.append(b.segs)
    return _block(lines, width, height)


# ------------------------------------------------------------------------------------------ screen
def render(snapshot: SwarmSnapshot, width: int, height: int) -> Screen:
    """Lay out the whole dashboard for a ``width`` x ``height`` terminal.

    Args:
        snapshot: what to show.
        width: terminal columns (cells); every line is exactly this wide.
        height: terminal lines; the result has at most this many lines.

    Returns:
        A rich renderable (print it, or give it to :class:`rich.live.Live`).

    Raises:
        ValueError: for a non-positive size.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"dashboard size must be positive, got {width}x{height}")
    lines = _header(snapshot, width)[:height]
    rest = height - len(lines)
    if rest <= 0:
        return Screen(lines, width)
    if width < _TINY[0] or height < _TINY[1]:
        gc = _group_counts(snapshot.groups)
        counts = " ".join(f"{STATE_LETTER.get(k, '?')}{v}" for k, v in gc.items())
        lines.append(_text(f"{counts} of {len(snapshot.groups)} groups", width))
        lines += _events(snapshot, width, height - len(lines))
        return Screen(lines[:height], width)
    compact = width < _COMPACT_MIN[0] or height < _COMPACT_MIN[1]
    if compact:
        ev_h = max(_EVENTS_MIN + 1, min(10, rest // 4))  # its title and at least _EVENTS_MIN events
        mid_h = rest - ev_h
        left_w = min(_COMPACT_W, width - 26)
        left = _groups_compact(snapshot, left_w, mid_h)
    else:
        ev_h = max(5, min(20, rest // 4))
        mid_h = rest - ev_h
        left_w = _FULL_W
        left = _groups_full(snapshot, left_w, mid_h)
    right = _map(snapshot, width - left_w - 2, mid_h)
    lines += _hjoin(left, right, 2)
    lines += _events(snapshot, width, ev_h)
    return Screen(lines, width)


# ------------------------------------------------------------------------------------------ reporters
class Dashboard:
    """Live terminal dashboard (rich ``Live``), rendering at most ``refresh_per_second`` frames per second.

    Use as a context manager, or call :meth:`update` (starts the display) and :meth:`close`. While it is
    live on a terminal, ``sys.stdout``/``sys.stderr`` and the root logger's stream handlers on them
    (e.g. from ``logging.basicConfig``) print above the display instead of through it; all are restored
    on close. The last frame stays on the terminal, shortened so that it and the summary line fit.

    Args:
        console: where to draw (default: a new stdout console).
        refresh_per_second: frame-rate cap (wall clock).
        screen: use the terminal's alternate screen (the last frame then disappears on close).
        clock: wall clock in seconds (injectable for tests).
    """

    def __init__(self, console: Console | None = None, refresh_per_second: float = 4.0, screen: bool = False,
                 clock: Callable[[], float] = time.monotonic, out_dir: str | None = None) -> None:
        if not refresh_per_second > 0:
            raise ValueError(f"refresh_per_second must be > 0, got {refresh_per_second}")
        self.console = console if console is not None else Console()
        self._period = 1.0 / refresh_per_second
        self._clock = clock
        self._live = Live(console=self.console, screen=screen, auto_refresh=False, transient=False,
                          redirect_stdout=True, redirect_stderr=True, vertical_overflow="crop")
        self._started = False
        self._closed = False
        self._last_draw = -math.inf
        self._latest: SwarmSnapshot | None = None
        self._drawn: SwarmSnapshot | None = None
        self._handlers: list[tuple[logging.StreamHandler[TextIO], TextIO]] = []
        self.frames = 0
        """Frames rendered so far."""
        self.out_dir = out_dir
        """The run's output folder, named in the summary line."""

    def __enter__(self) -> Dashboard:
        self._start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(interrupted=exc_type is not None and issubclass(exc_type, KeyboardInterrupt))

    def _start(self) -> None:
        if self._started or self._closed:
            return
        before = {id(sys.stdout): "stdout", id(sys.stderr): "stderr"}
        self._live.start(refresh=False)
        self._started = True
        proxies = {"stdout": sys.stdout, "stderr": sys.stderr}
        for h in logging.getLogger().handlers:  # point them at Live's proxies, which print above the display
            if type(h) is logging.StreamHandler and id(h.stream) in before:
                proxy = proxies[before[id(h.stream)]]
                if id(proxy) not in before:
                    self._handlers.append((h, h.stream))
                    h.setStream(proxy)

    def _draw(self, snap: SwarmSnapshot, reserve: int = 0) -> None:
        width, height = self.console.size
        self._live.update(render(snap, width, max(1, height - reserve)), refresh=True)
        self._drawn = snap
        self.frames += 1

    def update(self, snapshot: SwarmSnapshot) -> None:
        """Show ``snapshot`` (cheap when called more often than the frame rate: then it is only kept)."""
        if self._closed:
            return
        self._latest = snapshot
        self._start()
        now = self._clock()
        if now - self._last_draw >= self._period:
            self._last_draw = now
            self._draw(snapshot)

    def close(self, interrupted: bool = False) -> None:
        """Draw the latest snapshot, stop the live display (cursor restored) and print a summary line."""
        if self._closed:
            return
        self._closed = True
        summary = summary_line(self._latest, interrupted, self.out_dir)
        try:
            if self._started and self._latest is not None and (self.console.is_terminal or self._latest is not self._drawn):
                # the final frame leaves room for the summary and the shell prompt below it
                self._draw(self._latest, reserve=1 + math.ceil(cell_len(summary) / max(self.console.width, 1)))
        finally:
            for h, stream in self._handlers:
                h.setStream(stream)
            self._handlers.clear()
            if self._started:
                self._live.stop()
            self.console.print(summary, markup=False, highlight=False, soft_wrap=True)


class PlainReporter:
    """Log lines for non-terminals and ``--no-dashboard``: one line per new event, a progress line every few seconds.

    Args:
        stream: where to write (default ``sys.stderr``).
        progress_every_s: wall seconds between progress lines (the first update always writes one).
        clock: wall clock in seconds (injectable for tests).
    """

    def __init__(self, stream: TextIO | None = None, progress_every_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic, out_dir: str | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.out_dir = out_dir
        """The run's output folder, named in the summary line."""
        self._every = float(progress_every_s)
        self._clock = clock
        self._last_progress = -math.inf
        self._last_event: EventRecord | None = None
        self._latest: SwarmSnapshot | None = None
        self._progressed: SwarmSnapshot | None = None
        self._closed = False

    def __enter__(self) -> PlainReporter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(interrupted=exc_type is not None and issubclass(exc_type, KeyboardInterrupt))

    def _write(self, line: str) -> None:
        self.stream.write(line + "\n")

    def _new_events(self, events: tuple[EventRecord, ...]) -> Iterator[EventRecord]:
        """Events of this snapshot not yet written (the snapshot holds a sliding window of recent events)."""
        last = self._last_event
        if last is None:
            yield from events
            return
        for k in range(len(events) - 1, -1, -1):
            if events[k] == last:
                yield from events[k + 1:]
                return
        yield from (e for e in events if e.t >= last.t)  # the window moved past the last one written

    def update(self, snapshot: SwarmSnapshot) -> None:
        """Write the snapshot's new events, and a progress line if the last one is old enough."""
        if self._closed:
            return
        self._latest = snapshot
        new = list(self._new_events(snapshot.events))
        for line in event_lines(new):
            self._write(line)
        if new:
            self._last_event = new[-1]
        now = self._clock()
        if now - self._last_progress >= self._every:
            self._last_progress = now
            self._write(progress_line(snapshot))
            self._progressed = snapshot
        self.stream.flush()

    def close(self, interrupted: bool = False) -> None:
        """Write the last progress line (if not written yet) and the summary line."""
        if self._closed:
            return
        self._closed = True
        if self._latest is not None and self._latest is not self._progressed:
            self._write(progress_line(self._latest))
        self._write(summary_line(self._latest, interrupted, self.out_dir))
        self.stream.flush()


def make_reporter(enabled: bool, console: Console | None = None, stream: TextIO | None = None,
                  out_dir: str | os.PathLike[str] | None = None) -> Dashboard | PlainReporter:
    """The :class:`Dashboard` when ``enabled`` and the console is a terminal, else a :class:`PlainReporter` on ``stream``;
    either names ``out_dir`` (the run's output folder) in its summary line."""
    con = console if console is not None else (Console() if enabled else None)
    where = None if out_dir is None else str(out_dir)
    if enabled and con is not None and con.is_terminal:
        return Dashboard(con, out_dir=where)
    return PlainReporter(stream, out_dir=where)


# ------------------------------------------------------------------------------------------ demo
def _demo(seconds: float, speed: float, plain: bool) -> int:
    """Feed the reporter synthetic snapshots at ~50 updates per wall second (it draws 4 of them)."""
    if not (seconds > 0 and speed > 0):
        raise ValueError(f"--seconds and --speed must be positive, got {seconds} and {speed}")
    reporter = make_reporter(not plain, Console())
    t0 = time.monotonic()
    try:
        with reporter:
            while True:
                wall = time.monotonic() - t0
                t = min(wall * speed, 375.0)
                snap = demo_snapshot(t, wall_time=wall)
                reporter.update(dataclasses.replace(snap, realtime_factor=speed if t > 0 else math.nan))
                if wall >= seconds or t >= 375.0:
                    return 0
                time.sleep(0.02)
    except KeyboardInterrupt:
        return 130


def main(argv: list[str] | None = None) -> int:
    """``python -m gcs.dashboard.render --demo``: animate synthetic snapshots."""
    ap = argparse.ArgumentParser(prog="python -m gcs.dashboard.render", description=main.__doc__)
    ap.add_argument("--demo", action="store_true", help="animate synthetic snapshots of the paper mission")
    ap.add_argument("--seconds", type=float, default=8.0, help="wall seconds to run (default 8)")
    ap.add_argument("--speed", type=float, default=45.0, help="simulated seconds per wall second (default 45)")
    ap.add_argument("--plain", action="store_true", help="plain log lines instead of the dashboard")
    args = ap.parse_args(argv)
    if not args.demo:
        ap.error("nothing to do: pass --demo")
    try:
        return _demo(args.seconds, args.speed, args.plain)
    except ValueError as exc:
        ap.error(str(exc))
    return 2


if __name__ == "__main__":
    sys.exit(main())
