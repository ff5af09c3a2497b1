"""The ground station's dashboard (gcs/dashboard/render.py): layout at 80x24 and 200x60, map, reporters."""

from __future__ import annotations

import dataclasses
import io
import logging
import math
import re
import sys

import numpy as np
import pytest
from rich.cells import cell_len
from rich.console import Console
from rich.segment import Segment

from gcs.dashboard import mapview as dmap
from gcs.dashboard import render as dash
from gcs.dashboard.demo import demo_snapshot
from gcs.dashboard.mapview import GROUP_PALETTE, PX_COLOUR
from gcs.dashboard.render import (
    STATE_LETTER,
    Dashboard,
    PlainReporter,
    event_line,
    event_lines,
    make_reporter,
    progress_line,
    render,
)
from gcs.dashboard.status import AIRCRAFT_BROKEN, AIRCRAFT_LOST, AIRCRAFT_OK, EventRecord, GroupStatus, SwarmSnapshot

SIZES = [(80, 24), (200, 60)]
STATES = ("ok", "degraded", "broken", "lost", "waiting")
OBST_COLOUR = PX_COLOUR[dmap.PX_OBSTACLE]
LOST_GLYPH, LOST_STYLE = dmap.MARK_CHAR[dmap.MARK_LOST]


def _group(g: int, state: str) -> GroupStatus:
    if state == "waiting":
        return GroupStatus(g, state, 9, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, math.inf, 0.0)
    broken = {"broken": 9, "degraded": 1}.get(state, 0)
    lost = 9 if state == "lost" else 0
    return GroupStatus(g, state, 9, 9 - broken - lost, broken, lost, 0.1 + 0.01 * g, 0.3 + 0.02 * g, 0.05 * (g % 7),
                       1.2 + 0.01 * g, 12.5 if state == "lost" else 0.1, 0.07 if state == "degraded" else 0.001)


def _snapshot(**over: object) -> SwarmSnapshot:
    """The demo's 360 aircraft at t = 150 s with distinctive header values and every group state."""
    base = demo_snapshot(150.0, seed=1)
    groups = tuple(_group(g, STATES[g % 5] if g % 2 else "ok") for g in range(40))
    state = np.zeros(360, dtype=np.int8)
    state[base.group == 3] = AIRCRAFT_LOST
    state[[157, 200]] = AIRCRAFT_BROKEN
    fields: dict[str, object] = dict(mission="paper-b-test", method="olfati-saber", clock="realtime", sim_time=151.25,
                                     t_end=375.0, wall_time=61.5, realtime_factor=0.87, msgs_in_per_s=12345.0,
                                     msgs_out_per_s=678.0, loss=0.0321, groups=groups, state=state,
                                     events=(EventRecord(40.0, "breakdown", 157, "motor failure over the lake"),
                                             EventRecord(60.0, "controller_lost", 3, "no heartbeat for 3.0 s"),
                                             EventRecord(150.5, "planner", 22, "shifted 2.5 m east")))
    fields.update(over)
    return dataclasses.replace(base, **fields)  # type: ignore[arg-type]


def _empty(**over: object) -> SwarmSnapshot:
    fields: dict[str, object] = dict(
        mission="empty", method="ltm", clock="lockstep", sim_time=0.0, t_end=100.0, wall_time=0.0,
        realtime_factor=math.nan, msgs_in_per_s=0.0, msgs_out_per_s=0.0, loss=math.nan, groups=(),
        pos=np.zeros((0, 2)), group=np.zeros(0, dtype=np.int64), state=np.zeros(0, dtype=np.int8),
        obstacles=np.zeros((0, 3)), area_a=(0.0, 50.0, -30.0, 20.0), area_b=(90.0, 140.0, 90.0, 140.0))
    fields.update(over)
    return SwarmSnapshot(**fields)  # type: ignore[arg-type]


def _print(snap: SwarmSnapshot, width: int, height: int) -> tuple[list[str], list[Segment]]:
    """Lines of the exported text and the segments rich printed, on a recording console of that size."""
    con = Console(record=True, width=width, height=height, file=io.StringIO(), color_system="truecolor")
    scr = render(snap, width, height)
    segs = list(con.render(scr, con.options))
    con.print(scr)
    text = con.export_text()
    assert text.endswith("\n")
    return text[:-1].split("\n"), segs


def _fits(lines: list[str], width: int, height: int) -> None:
    assert 0 < len(lines) <= height
    for ln in lines:
        assert cell_len(ln) <= width, repr(ln)


# ------------------------------------------------------------------------------------------ layout
@pytest.mark.parametrize(("width", "height"), SIZES)
def test_header_fields_and_fit(width: int, height: int) -> None:
    lines, _ = _print(_snapshot(), width, height)
    _fits(lines, width, height)
    assert len(lines) == height  # the whole screen is used
    header = "\n".join(lines[:2])
    for part in ("paper-b-test", "olfati-saber", "realtime", "sim 151.2/375.0 s", " 40%", "rtf 0.87x", "wall 61.5 s",
                 "loss 3.2%", "aircraft 349/360 ok · 2 broken · 9 lost"):
        assert part in header, part
    # the message rates are the first to go when the line is full (80 columns), never the aircraft counts
    assert ("msg/s in 12.3k out 678" in header) == (width >= 100)


def test_header_aircraft_counts_read_as_words_at_80x24() -> None:
    """ "360/360 ok · 0 broken · 0 lost", not "360/360 ok 0 brk 0 lost" (which reads as "ok 0")."""
    snap = demo_snapshot(20.0)  # every aircraft flying, none broken or lost yet
    lines, _ = _print(snap, 80, 24)
    assert lines[1].startswith("aircraft 360/360 ok · 0 broken · 0 lost  rtf "), lines[1]
    assert "brk" not in lines[1]
    waiting = demo_snapshot(2.0)  # the late groups not heard yet
    lines, _ = _print(waiting, 80, 24)
    assert lines[1].startswith("aircraft 315/360 ok · 0 broken · 0 lost · 45 waiting"), lines[1]


@pytest.mark.parametrize("height", [24, 19])
def test_events_pane_shows_at_least_three_events_at_80_columns(height: int) -> None:
    """At 80x24 (and in the final frame, which leaves room for the summary line) the events pane has its title and
    at least three events, the newest at the bottom."""
    evs = tuple(EventRecord(10.0 * k, "planner", k, f"event number {k}") for k in range(12))
    lines, _ = _print(_snapshot(events=evs), 80, height)
    _fits(lines, 80, height)
    top = next(i for i, ln in enumerate(lines) if ln.startswith("events ("))
    shown = [ln for ln in lines[top + 1:] if "event number" in ln]
    assert len(shown) >= 3, lines[top:]
    assert shown[-1].rstrip().endswith("event number 11") and "event number 10" in shown[-2]


def test_compact_grid_has_every_group_with_its_state_and_colour() -> None:
    snap = _snapshot()
    lines, segs = _print(snap, 80, 24)
    cells = {s.text: s.style for s in segs if s.style is not None and s.style.bgcolor is not None}
    colour = {"ok": "green", "degraded": "yellow", "broken": "red", "lost": "red", "waiting": "grey50"}
    for g in snap.groups:
        key = f"{g.group:>2d}{STATE_LETTER[g.state]}"
        assert key in cells, key
        style = cells[key]
        assert style is not None and style.bgcolor is not None
        assert style.bgcolor.name == colour[g.state], (key, style)
    text = "\n".join(lines)
    assert "groups (40)" in text
    # the worst groups' details come first: the lost ones, with their heartbeat age
    detail = [ln for ln in lines if ln[:3].strip().isdigit() and len(ln) > 10 and ln[4] in "LBDOW" and ln[5] == " "]
    assert detail and all(ln[4] == "L" for ln in detail[:4]), detail[:5]
    assert "12.5" in detail[0] and "0/0/9" in detail[0]


def test_full_table_lists_every_group_with_fields_and_state_colours() -> None:
    snap = _snapshot()
    lines, segs = _print(snap, 200, 60)
    rows = {int(ln[:3]): ln for ln in lines if ln[:3].strip().isdigit() and ln[4:12].strip() in STATES}
    assert sorted(rows) == list(range(40))
    g5 = rows[5]
    st5 = snap.groups[5]
    assert g5[4:12].strip() == st5.state
    assert f"{st5.alive}/{st5.size}" in g5 and f"{st5.formation_error_max:.2f}" in g5 and f"{st5.min_separation:.2f}" in g5
    assert "never" in rows[9] and "waiting" in rows[9]  # 9 -> STATES[4]: waiting, never heard
    colour = {"ok": "green", "degraded": "yellow", "broken": "red", "lost": "red"}
    by_text = {s.text.strip(): s.style for s in segs if s.text.strip() in colour and s.style is not None}
    for state, name in colour.items():
        style = by_text[state]
        assert style is not None and style.color is not None and style.color.name == name, state


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_events_and_map_marks(width: int, height: int) -> None:
    lines, segs = _print(_snapshot(), width, height)
    text = "\n".join(lines)
    assert "aircraft 157: motor failure over the lake" in text
    assert "group 3: no heartbeat" in text and "planner" in text
    styles = [(s.text, s.style) for s in segs if s.style is not None]
    assert any("x" in t and st.color is not None and st.color.name == "red" for t, st in styles), "broken mark"
    obst = [t for t, st in styles if OBST_COLOUR in (st.color and st.color.name, st.bgcolor and st.bgcolor.name)]
    assert obst and all(set(t) <= set("▀▄█") for t in obst)
    assert any(LOST_GLYPH in t and st == LOST_STYLE for t, st in styles), "lost mark"
    group_colours = {c for _, st in styles for c in (st.color and st.color.name, st.bgcolor and st.bgcolor.name)}
    assert len(group_colours & set(GROUP_PALETTE)) == len(GROUP_PALETTE)  # 40 groups in flight use every colour
    assert any(t == "A" for t, _ in styles) and any(t == "B" for t, _ in styles)


def test_more_groups_than_fit_are_summarised() -> None:
    base = demo_snapshot(150.0, factor=2)  # 1440 aircraft, 160 groups
    groups = tuple(_group(g.group, "lost") if g.group == 150 else g for g in base.groups)
    snap = dataclasses.replace(base, groups=groups)
    for width, height in [(80, 24), (120, 40), (200, 60)]:
        lines, _ = _print(snap, width, height)
        _fits(lines, width, height)
    lines, _ = _print(snap, 120, 40)
    text = "\n".join(lines)
    more = re.search(r"… (\d+) more groups \((\d+) ok\)", text)
    listed = [ln for ln in lines if re.match(r" *\d+ (ok|degraded|broken|lost|waiting) ", ln)]
    assert more and int(more.group(1)) == int(more.group(2)) == 160 - len(listed)
    # the worst first: lost (larger formation error first), degraded (fewer alive first), then the rest by id
    assert [ln[:12].split() for ln in listed[:4]] == [["150", "lost"], ["7", "lost"], ["17", "degraded"], ["12", "degraded"]]
    assert [int(ln[:3]) for ln in listed[4:8]] == [0, 1, 2, 3]
    lines, _ = _print(snap, 80, 24)
    grid = "\n".join(ln[:41] for ln in lines[3:20])
    cells = re.findall(r"\b(\d+)[WODBL]\b", grid)
    plus = re.search(r"\+(\d+)", grid)
    assert cells[:3] == ["0", "1", "2"] and plus and len(cells) + int(plus.group(1)) == 160


@pytest.mark.parametrize(("width", "height"), [(1, 1), (20, 5), (40, 10), (49, 30), (60, 12), (80, 24), (100, 30),
                                               (50, 12), (111, 33), (112, 34), (130, 45), (200, 60), (300, 90)])
def test_any_size_fits(width: int, height: int) -> None:
    for snap in (_snapshot(), _empty(), demo_snapshot(0.0), demo_snapshot(200.0, factor=2)):
        lines, _ = _print(snap, width, height)
        _fits(lines, width, height)


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_edge_cases_render(width: int, height: int) -> None:
    # zero groups, nothing heard, no events, t = 0, NaN rtf and loss
    lines, _ = _print(_empty(), width, height)
    _fits(lines, width, height)
    text = "\n".join(lines)
    assert "no groups yet" in text and "none yet" in text and "rtf -" in text and "loss -" in text
    # never heard: NaN positions; all groups waiting
    n = 360
    base = demo_snapshot(0.0)
    waiting = tuple(_group(g, "waiting") for g in range(40))
    snap = dataclasses.replace(base, pos=np.full((n, 2), np.nan), groups=waiting, events=(), sim_time=0.0,
                               realtime_factor=math.nan)
    lines, segs = _print(snap, width, height)
    _fits(lines, width, height)
    assert "40 waiting" in "\n".join(lines)
    assert not any(s.style is not None and s.style.color is not None and s.style.color.name in GROUP_PALETTE
                   for s in segs)  # no aircraft drawn
    assert any(s.text == "A" for s in segs)  # with nothing heard the view still shows area A


@pytest.mark.parametrize(("width", "height"), [(40, 10), *SIZES])
def test_odd_strings_and_states_stay_on_their_lines(width: int, height: int) -> None:
    groups = (*_snapshot().groups[:-1], dataclasses.replace(_group(39, "ok"), state="exploded"))
    snap = _snapshot(mission="two\nlines\tand\x1b[2Jescape", groups=groups,
                     events=(EventRecord(1.0, "mystery", 5, "line one\nline two\r"),))
    lines, _ = _print(snap, width, height)
    _fits(lines, width, height)
    assert lines[0].startswith("two lines and [2Jescape")
    assert "line one line two" in "\n".join(lines) or width < 50
    assert "\x1b" not in progress_line(snap) + event_line(snap.events[0])


def test_render_rejects_bad_size() -> None:
    with pytest.raises(ValueError, match="0x24"):
        render(_empty(), 0, 24)


# ------------------------------------------------------------------------------------------ map geometry
def test_map_view_is_north_up_square_and_places_aircraft() -> None:
    pos = np.array([[115.0, 115.0], [115.0, 135.0], [95.0, 115.0]])  # B's centre, north of it, west of it
    snap = _empty(pos=pos, group=np.array([0, 1, 2]), state=np.array([AIRCRAFT_OK] * 3, dtype=np.int8),
                  obstacles=np.array([[60.0, 60.0, 2.0]]))
    w, h = 60, 20
    px, mark, s = dmap.rasterize(snap, w, h)
    assert px.shape == (2 * h, w) and mark.shape == (h, w)
    rows_b, cols_b = np.nonzero(px == dmap.PX_AREA_B)
    # area B is 50 m x 50 m: as many pixels wide as high (square pixels)
    assert abs((cols_b.max() - cols_b.min()) - (rows_b.max() - rows_b.min())) <= 1
    r0, c0 = np.argwhere(px == 1)[0]
    r1, c1 = np.argwhere(px == 2)[0]
    r2, c2 = np.argwhere(px == 3)[0]
    assert rows_b.min() < r0 < rows_b.max() and cols_b.min() < c0 < cols_b.max()
    assert r1 < r0 and c1 == c0  # north is up
    assert c2 < c0 and r2 == r0  # west is left
    assert abs((c0 - c2) * s - 20.0) <= s  # 20 m apart
    assert np.count_nonzero(px == dmap.PX_OBSTACLE) >= 1
    orr, occ = np.argwhere(px == dmap.PX_OBSTACLE).mean(axis=0)
    assert abs((occ - c0) * s - (60.0 - 115.0)) <= 2 * s and abs((orr - r0) * s - (115.0 - 60.0)) <= 2 * s


def test_map_view_is_round_and_steady() -> None:
    snap = _snapshot()
    x0, y_top, s = dmap.fit_view(snap, 100, 80)
    assert s in (1.25, 1.5, 2.0, 2.5, 3.0)  # a round scale: 200 m over ~100 pixels
    assert abs(x0 / s - round(x0 / s)) < 1e-9 and abs(y_top / s - round(y_top / s)) < 1e-9  # on the pixel grid
    jitter = np.random.default_rng(0).normal(0.0, 0.05, snap.pos.shape)
    assert dmap.fit_view(dataclasses.replace(snap, pos=snap.pos + jitter), 100, 80) == (x0, y_top, s)
    assert [dmap._nice_ceil(v) for v in (0.7, 1.0, 1.3, 7.1, 123.0)] == [0.8, 1.0, 1.5, 8.0, 125.0]


def test_map_marks_broken_and_lost() -> None:
    pos = np.array([[10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])
    snap = _empty(pos=pos, group=np.array([0, 0, 0]),
                  state=np.array([AIRCRAFT_OK, AIRCRAFT_BROKEN, AIRCRAFT_LOST], dtype=np.int8))
    px, mark, _ = dmap.rasterize(snap, 60, 20)
    assert np.count_nonzero(mark == dmap.MARK_BROKEN) == 1
    assert np.count_nonzero(mark == dmap.MARK_LOST) == 1 and np.count_nonzero(px == 1) == 1


def test_obstacles_and_lost_aircraft_have_different_glyphs_at_80x24() -> None:
    """A lost aircraft is a '+' (its own glyph), an obstacle a block: not the same glyph in two greys."""
    pos = np.array([[10.0, 0.0], [40.0, 30.0], [100.0, 100.0]])
    snap = _empty(pos=pos, group=np.array([0, 0, 1]),
                  state=np.array([AIRCRAFT_OK, AIRCRAFT_LOST, AIRCRAFT_OK], dtype=np.int8),
                  obstacles=np.array([[70.0, 60.0, 3.0], [40.0, 30.0 + 40.0, 1.0]]))
    lines, segs = _print(snap, 80, 24)
    styles = [(s.text, s.style) for s in segs if s.style is not None and s.text.strip()]
    obst = {ch for t, st in styles if OBST_COLOUR in (st.color and st.color.name, st.bgcolor and st.bgcolor.name)
            for ch in t}
    lost = {ch for t, st in styles if st == LOST_STYLE for ch in t}
    assert obst and obst <= set("▀▄█") and lost == {"+"}
    assert not obst & lost
    legend = next(ln for ln in lines if "map " in ln)
    assert "+ lost" in legend and "█ obst" in legend and "x brk" in legend, legend
    # a lost aircraft under a flying one: the flying one is drawn
    snap2 = dataclasses.replace(snap, pos=np.array([[10.0, 0.0], [10.0, 0.0], [100.0, 100.0]]))
    _, mark, _ = dmap.rasterize(snap2, 60, 20)
    assert np.count_nonzero(mark == dmap.MARK_LOST) == 0


# ------------------------------------------------------------------------------------------ plain reporter
class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_plain_reporter_events_once_and_progress_every_few_seconds() -> None:
    out = io.StringIO()
    clock = _Clock()
    rep = PlainReporter(out, progress_every_s=5.0, clock=clock)
    evs = [EventRecord(float(k), "breakdown" if k % 2 else "planner", k, f"detail {k}") for k in range(30)]
    for step in range(13):  # one update per wall second; the snapshot keeps the 8 most recent events
        clock.now = float(step)
        shown = tuple(evs[max(0, 2 * step - 8):2 * step + 1])
        rep.update(_snapshot(events=shown, sim_time=10.0 * step))
    rep.close()
    lines = out.getvalue().splitlines()
    event_lines = [ln for ln in lines if ln.startswith("t=") and ": detail" in ln]
    assert event_lines == [event_line(e) for e in evs[:25]]
    assert event_lines[1] == "t=1.00 s breakdown aircraft 1: detail 1"
    assert event_lines[2] == "t=2.00 s planner group 2: detail 2"
    progress = [ln for ln in lines if ln.startswith("[")]
    assert [p.split(" t=")[1].split("/")[0] for p in progress] == ["0.0", "50.0", "100.0", "120.0"]  # 0, 5, 10 s, close
    assert "rtf 0.87" in progress[0] and "msg/s in 12.3k out 678" in progress[0] and "loss 3.2%" in progress[0]
    assert "groups 24 ok 4 degraded 4 broken 4 lost 4 waiting" in progress[0]
    assert lines[-1].startswith("paper-b-test (olfati-saber, realtime) finished at t=120.0/375.0 s")


def test_plain_reporter_window_overflow_and_interrupt() -> None:
    out = io.StringIO()
    rep = PlainReporter(out, clock=_Clock())
    evs = [EventRecord(float(k), "collision", k, f"c{k}") for k in range(10)]
    rep.update(_snapshot(events=tuple(evs[:3])))
    rep.update(_snapshot(events=tuple(evs[6:])))  # more new events than the window held: the missed ones are gone
    rep.update(_snapshot(events=tuple(evs[6:])))  # nothing new
    with pytest.raises(KeyboardInterrupt), rep:
        raise KeyboardInterrupt
    lines = out.getvalue().splitlines()
    assert [ln.split(": ")[1] for ln in lines if ln.startswith("t=")] == ["c0", "c1", "c2", "c6", "c7", "c8", "c9"]
    assert "interrupted at t=151.2/375.0 s" in lines[-1]


def test_progress_line_edge_values() -> None:
    line = progress_line(_empty(t_end=0.0))
    assert "rtf -" in line and "loss -" in line and "[--------------------] -" in line


# ------------------------------------------------------------------------------------------ live dashboard
def test_dashboard_on_a_non_terminal_console_throttles_and_summarises() -> None:
    out = io.StringIO()
    con = Console(file=out, width=80, height=24)
    assert not con.is_terminal
    clock = _Clock()
    with Dashboard(con, clock=clock) as d:
        for k in range(41):  # 2 s of wall time, 20 updates per second
            clock.now = 0.05 * k
            d.update(_snapshot(sim_time=float(k)))
        assert d.frames == 9  # t = 0, 0.25, ..., 2.0
    assert d.frames == 9  # the last snapshot had been drawn already
    text = out.getvalue()
    assert "finished at t=40.0/375.0 s" in text.splitlines()[-1]
    assert "paper-b-test" in text  # the final frame is written once the live display stops


def test_dashboard_on_a_terminal_restores_the_cursor_even_when_interrupted() -> None:
    out = io.StringIO()
    con = Console(file=out, width=100, height=30, force_terminal=True, color_system="truecolor")
    clock = _Clock()
    with pytest.raises(KeyboardInterrupt), Dashboard(con, clock=clock) as d:
        d.update(_snapshot())
        clock.now = 0.1
        d.update(_snapshot(sim_time=170.0))  # throttled: drawn on close
        raise KeyboardInterrupt
    text = out.getvalue()
    assert "\x1b[?25l" in text and text.rfind("\x1b[?25h") > text.rfind("\x1b[?25l")
    assert "sim 170.0/375.0 s" in re.sub("\x1b\\[[0-9;?]*[a-zA-Z]", "", text)
    assert "interrupted at t=170.0/375.0 s" in text.splitlines()[-1]
    d.update(_snapshot())  # after close: ignored
    d.close()


def test_dashboard_prints_root_log_lines_above_the_display(monkeypatch: pytest.MonkeyPatch) -> None:
    out, err = io.StringIO(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    handler = logging.StreamHandler(err)  # as logging.basicConfig(stream=sys.stderr) leaves it
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        con = Console(file=out, width=100, height=30, force_terminal=True)
        with Dashboard(con, clock=_Clock()) as d:
            d.update(_snapshot())
            logging.getLogger("gcs.test").warning("controller 3 silent [red]")
            assert handler.stream is not err
    finally:
        root.removeHandler(handler)
    assert handler.stream is err and sys.stderr is err  # restored
    assert "controller 3 silent [red]" in out.getvalue() and err.getvalue() == ""


def test_make_reporter_picks_by_terminal() -> None:
    term = Console(file=io.StringIO(), force_terminal=True)
    pipe = Console(file=io.StringIO())
    assert isinstance(make_reporter(False, term), PlainReporter)
    assert isinstance(make_reporter(True, pipe), PlainReporter)
    rep = make_reporter(True, term)
    assert isinstance(rep, Dashboard)
    rep.close()
    err = io.StringIO()
    plain = make_reporter(False, stream=err)
    assert isinstance(plain, PlainReporter) and plain.stream is err


def test_demo_runs_plain(capsys: pytest.CaptureFixture[str]) -> None:
    assert dash.main(["--demo", "--seconds", "0.2", "--speed", "300", "--plain"]) == 0
    err = capsys.readouterr().err
    assert "t=40.00 s breakdown aircraft 157" in err and "finished at t=" in err


@pytest.mark.parametrize("factor", [1, 2])
def test_palette_tells_neighbouring_groups_apart(factor: int) -> None:
    from swarm.structure import scaled_structure

    st = scaled_structure(factor)
    centre = np.array([st.slot[st.group == g].mean(axis=0) for g in range(st.n_groups)])
    dist = np.linalg.norm(centre[:, None] - centre[None, :], axis=-1)
    colour = np.arange(st.n_groups) % len(GROUP_PALETTE)  # what the map draws (group id modulo the palette)
    near = (dist < 2.5 * 3 * 1.5) & ~np.eye(st.n_groups, dtype=bool)  # diagonal and same-row/column neighbours
    assert near.sum() > 2 * st.n_groups
    assert not np.any(near & (colour[:, None] == colour[None, :]))


def test_map_view_follows_far_aircraft() -> None:
    pos = np.array([[-400.0, 600.0], [115.0, 115.0]])
    snap = _empty(pos=pos, group=np.array([4, 5]), state=np.array([AIRCRAFT_OK] * 2, dtype=np.int8))
    px, _, s = dmap.rasterize(snap, 40, 15)
    assert np.count_nonzero(px == 5) == 1 and np.count_nonzero(px == 6) == 1  # both drawn (palette index + 1)
    assert s >= (600.0 - 90.0) / 30  # north-south extent over 2 x 15 pixel rows


def test_event_subjects() -> None:
    assert event_line(EventRecord(1.0, "controller_lost", 7, "silent")) == "t=1.00 s controller_lost group 7: silent"
    assert event_line(EventRecord(2.5, "collision", 12, "with 13")) == "t=2.50 s collision aircraft 12: with 13"
    assert event_line(EventRecord(0.0, "info", -1, "start")) == "t=0.00 s info swarm: start"


def test_a_burst_of_one_event_about_many_aircraft_is_one_line() -> None:
    """A group's controller lost: one event per member (events.jsonl keeps them), one line in the log."""
    why = "uncontrolled (its controller is lost)"
    evs = [EventRecord(31.7, "controller_lost", 0, "no status for 1.90 s")]
    evs += [EventRecord(31.7, "info", i, why) for i in [*range(9), 12, 14, 15]]
    evs += [EventRecord(31.7, "info", 20, "something else"), EventRecord(31.8, "info", 21, why),
            EventRecord(32.0, "info", -1, "start"), EventRecord(32.0, "info", -1, "start")]
    assert event_lines(evs) == [
        "t=31.70 s controller_lost group 0: no status for 1.90 s",
        f"t=31.70 s info aircraft 0-8,12,14-15 (12): {why}",
        "t=31.70 s info aircraft 20: something else",
        f"t=31.80 s info aircraft 21: {why}",  # another time: not folded
        "t=32.00 s info swarm: start", "t=32.00 s info swarm: start"]  # about the swarm: never folded
    assert event_lines([]) == [] and event_lines(evs[:1]) == [event_line(evs[0])]


def test_aircraft_not_heard_yet_count_as_waiting_not_ok() -> None:
    """A late group before its launch (no position yet) is 'waiting' in the plain lines, not 'ok'."""
    base = _snapshot()
    pos = np.array(base.pos, dtype=float)
    late = np.flatnonzero(base.group == 39)  # 9 aircraft, state ok, never heard
    pos[late] = np.nan
    snap = dataclasses.replace(base, pos=pos)
    line = progress_line(snap)
    assert line.endswith("| aircraft 340 ok 2 broken 9 lost 9 waiting"), line
    assert "aircraft 340 ok, 2 broken, 9 lost, 9 waiting; " in dash.summary_line(snap)
    assert progress_line(base).endswith("| aircraft 349 ok 2 broken 9 lost 0 waiting")
    assert "9 lost; loss" in dash.summary_line(base)  # nothing waiting: not mentioned


def test_before_t0_the_lines_say_what_the_run_waits_for() -> None:
    """Until t = 0 the progress line and the header carry the station's phase (and no time-left estimate);
    flying, both show the time left from the real-time factor."""
    phase = "bringing up: 212 / 360 aircraft in GUIDED; waiting for frame 0 (every controller answering it)"
    snap = dataclasses.replace(_snapshot(), sim_time=0.0, realtime_factor=0.0, wall_time=12.3, phase=phase)
    line = progress_line(snap)
    assert f"wall 12.3 s | {phase} |" in line and "left ~" not in line
    lines, _ = _print(snap, 200, 30)
    assert "bringing up: 212 / 360 aircraft in GUIDED" in lines[0]
    assert dash.time_left(snap) != dash.time_left(snap)  # NaN: not flying yet
    flying = dataclasses.replace(_snapshot(), sim_time=75.0, t_end=375.0, realtime_factor=2.5, phase="")
    assert dash.time_left(flying) == pytest.approx(120.0)
    assert " left ~2 min 00 s " in progress_line(flying)
    lines, _ = _print(flying, 120, 30)
    assert "left ~2 min 00 s" in lines[1]


def test_duration_formats() -> None:
    assert [dash.duration(x) for x in (0.4, 59.4, 60.0, 201.0, 3725.0, math.nan)] == [
        "0 s", "59 s", "1 min 00 s", "3 min 21 s", "1 h 02 min", "?"]
