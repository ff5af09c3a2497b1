"""The dashboard's swarm map: a north-up raster of the mission plane drawn with half-block characters.

Each terminal cell holds two square pixels (cells are about twice as high as wide): the upper one is
the character's colour (``▀``), the lower one its background. Pixels carry a code: 0 empty,
``1 + group % 12`` an aircraft of that group (:data:`GROUP_PALETTE`), or :data:`PX_OBSTACLE`,
:data:`PX_AREA_A`, :data:`PX_AREA_B`. Cell marks drawn over both pixels, each its own glyph
(:data:`MARK_CHAR`): a broken-down aircraft (:data:`MARK_BROKEN`, a red ``x``), a lost aircraft
(:data:`MARK_LOST`, a dim red ``+`` at its last known position, in a cell where no flying aircraft is) and the
area labels ``A`` and ``B``. Obstacles are drawn only with block glyphs, so no obstacle looks like an aircraft
mark. Painting order: area outlines, obstacles (filled circles, at least one pixel), flying aircraft, lost
marks, then broken and area marks. Units: metres, ENU (x east, y north).
"""

from __future__ import annotations

import math

import numpy as np
from rich.segment import Segment
from rich.style import Style

from gcs.dashboard.status import AIRCRAFT_BROKEN, AIRCRAFT_LOST, SwarmSnapshot

__all__ = ["GROUP_PALETTE", "PX_OBSTACLE", "PX_AREA_A", "PX_AREA_B", "PX_COLOUR", "MARK_BROKEN", "MARK_LOST", "MARK_A",
           "MARK_B", "MARK_CHAR", "Line", "fit_view", "rasterize", "map_lines"]

GROUP_PALETTE: tuple[str, ...] = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#17becf", "#e377c2",
                                  "#bcbd22", "#8c564b", "#aec7e8", "#ffbb78", "#98df8a", "#c5b0d5")
"""Map colours of the groups (group id modulo 12; no red, grey or gold, which mark states and areas). In the
paper's structure (groups numbered row-major over the occupied blocks) neighbouring groups differ by 1, 4, 5,
6 or 10 ids, none a multiple of 12, so they never share a colour."""

PX_OBSTACLE, PX_AREA_A, PX_AREA_B = 13, 14, 15
"""Pixel codes after the 12 group colours (1..12); 0 is empty."""
_N_PX = 16
PX_COLOUR: tuple[str | None, ...] = (None, *GROUP_PALETTE, "#c6c6c6", "#8a8a8a", "#ffd700")
"""Colour of each pixel code."""
MARK_BROKEN, MARK_A, MARK_B, MARK_LOST = 1, 2, 3, 4
"""Cell marks drawn over the pixels (0: none)."""
MARK_CHAR: dict[int, tuple[str, Style]] = {
    MARK_BROKEN: ("x", Style(color="red", bold=True)), MARK_LOST: ("+", Style(color="#d75f5f")),
    MARK_A: ("A", Style(color=PX_COLOUR[PX_AREA_A], bold=True)), MARK_B: ("B", Style(color=PX_COLOUR[PX_AREA_B], bold=True))}
"""Glyph and style of each cell mark."""

Line = list[Segment]
"""One screen line: rich segments."""


def fit_view(snap: SwarmSnapshot, w_px: int, h_px: int) -> tuple[float, float, float]:
    """The north-up view: the bounding box of the known aircraft, the obstacles and area B (and area A while
    no aircraft has been heard), centred in ``w_px`` x ``h_px`` square pixels with one pixel of margin, at
    a round scale (1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^k m per pixel) with the centre on the pixel grid.

    Returns:
        (x0, y_top, s): west edge x (m), north edge y (m), metres per pixel.
    """
    pos = np.asarray(snap.pos, dtype=float).reshape(-1, 2)
    known = pos[np.isfinite(pos).all(axis=1)]
    xs: list[float] = [snap.area_b[0], snap.area_b[1]]
    ys: list[float] = [snap.area_b[2], snap.area_b[3]]
    if len(known):
        xs += [float(known[:, 0].min()), float(known[:, 0].max())]
        ys += [float(known[:, 1].min()), float(known[:, 1].max())]
    else:
        xs += [snap.area_a[0], snap.area_a[1]]
        ys += [snap.area_a[2], snap.area_a[3]]
    obs = np.asarray(snap.obstacles, dtype=float).reshape(-1, 3)
    obs = obs[np.isfinite(obs).all(axis=1)]
    if len(obs):
        xs += [float((obs[:, 0] - obs[:, 2]).min()), float((obs[:, 0] + obs[:, 2]).max())]
        ys += [float((obs[:, 1] - obs[:, 2]).min()), float((obs[:, 1] + obs[:, 2]).max())]
    x_lo, x_hi, y_lo, y_hi = min(xs), max(xs), min(ys), max(ys)
    span_x, span_y = max(x_hi - x_lo, 1.0), max(y_hi - y_lo, 1.0)
    s = _nice_ceil(max(span_x / max(w_px - 2, 1), span_y / max(h_px - 2, 1)))  # >= 1 pixel of margin each side
    # a round scale and a centre on the pixel grid: the picture only changes when the swarm really moves
    cx, cy = round(0.5 * (x_lo + x_hi) / s) * s, round(0.5 * (y_lo + y_hi) / s) * s
    return cx - 0.5 * w_px * s, cy + 0.5 * h_px * s, s


_NICE = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def _nice_ceil(x: float) -> float:
    """The smallest 1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 times a power of ten that is >= ``x`` (> 0)."""
    e = math.floor(math.log10(x))
    m = x / 10.0 ** e
    return next(v for v in _NICE if v >= m * (1 - 1e-12)) * 10.0 ** e


def rasterize(snap: SwarmSnapshot, w: int, h: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Paint the map of ``w`` x ``h`` cells.

    Returns:
        (pixels, marks, s): int16 pixel codes [2h, w] (row 0 north), int8 cell marks [h, w], metres per pixel.
    """
    h_px = 2 * h
    x0, y_top, s = fit_view(snap, w, h_px)
    px = np.zeros((h_px, w), dtype=np.int16)
    mark = np.zeros((h, w), dtype=np.int8)

    def col(x: float) -> int:
        return int(math.floor((x - x0) / s))

    def row(y: float) -> int:
        return int(math.floor((y_top - y) / s))

    for area, code, label in ((snap.area_a, PX_AREA_A, MARK_A), (snap.area_b, PX_AREA_B, MARK_B)):
        c0, c1, r0, r1 = col(area[0]), col(area[1]), row(area[3]), row(area[2])
        cc0, cc1, rr0, rr1 = max(c0, 0), min(c1, w - 1), max(r0, 0), min(r1, h_px - 1)
        if cc0 > cc1 or rr0 > rr1:
            continue
        for r in (r0, r1):
            if 0 <= r < h_px:
                px[r, cc0:cc1 + 1] = code
        for c in (c0, c1):
            if 0 <= c < w:
                px[rr0:rr1 + 1, c] = code
        lr, lc = (rr0 + 1) // 2, cc0 + 1
        if 0 <= lr < h and 0 <= lc < w:
            mark[lr, lc] = label
    obs = np.asarray(snap.obstacles, dtype=float).reshape(-1, 3)
    for ox, oy, rad in obs[np.isfinite(obs).all(axis=1)]:
        c0, c1 = max(col(ox - rad), 0), min(col(ox + rad), w - 1)
        r0, r1 = max(row(oy + rad), 0), min(row(oy - rad), h_px - 1)
        if c0 <= c1 and r0 <= r1:
            cx = x0 + (np.arange(c0, c1 + 1) + 0.5) * s
            cy = y_top - (np.arange(r0, r1 + 1) + 0.5) * s
            inside = (cx[None, :] - ox) ** 2 + (cy[:, None] - oy) ** 2 <= rad * rad
            px[r0:r1 + 1, c0:c1 + 1][inside] = PX_OBSTACLE
        c, r = col(ox), row(oy)
        if 0 <= c < w and 0 <= r < h_px:
            px[r, c] = PX_OBSTACLE
    pos = np.asarray(snap.pos, dtype=float).reshape(-1, 2)
    if len(pos):
        with np.errstate(invalid="ignore"):
            cc = np.floor((pos[:, 0] - x0) / s)
            rr = np.floor((y_top - pos[:, 1]) / s)
        ok = np.isfinite(cc) & np.isfinite(rr) & (cc >= 0) & (cc < w) & (rr >= 0) & (rr < h_px)
        cc, rr = cc[ok].astype(np.int64), rr[ok].astype(np.int64)
        state = np.asarray(snap.state)[ok]
        grp = np.asarray(snap.group)[ok].astype(np.int64)
        flying = (state != AIRCRAFT_BROKEN) & (state != AIRCRAFT_LOST)
        px[rr[flying], cc[flying]] = (1 + grp[flying] % len(GROUP_PALETTE)).astype(np.int16)
        gone = state == AIRCRAFT_LOST  # a lost aircraft's mark only where no flying aircraft shares its cell
        lr, lc = rr[gone] // 2, cc[gone]
        aircraft_px = (px >= 1) & (px <= len(GROUP_PALETTE))
        free = ~(aircraft_px[2 * lr, lc] | aircraft_px[2 * lr + 1, lc])
        mark[lr[free], lc[free]] = MARK_LOST
        mark[rr[state == AIRCRAFT_BROKEN] // 2, cc[state == AIRCRAFT_BROKEN]] = MARK_BROKEN
    return px, mark, s


def map_lines(snap: SwarmSnapshot, w: int, h: int) -> list[Line]:
    """The map as ``h`` lines of ``w`` half-block cells (runs of equal cells share one segment)."""
    px, mark, _ = rasterize(snap, w, h)
    code = px[0::2].astype(np.int32) * _N_PX + px[1::2]
    code = np.where(mark > 0, _N_PX * _N_PX + mark.astype(np.int32), code)
    styles: dict[int, tuple[str, Style | None]] = {}

    def look(c: int) -> tuple[str, Style | None]:
        got = styles.get(c)
        if got is None:
            if c >= _N_PX * _N_PX:
                got = MARK_CHAR[c - _N_PX * _N_PX]
            else:
                top, bot = PX_COLOUR[c // _N_PX], PX_COLOUR[c % _N_PX]
                if top is None and bot is None:
                    got = (" ", None)
                elif top == bot or bot is None:
                    got = ("█" if top == bot else "▀", Style(color=top))
                elif top is None:
                    got = ("▄", Style(color=bot))
                else:
                    got = ("▀", Style(color=top, bgcolor=bot))
            styles[c] = got
        return got

    lines: list[Line] = []
    for r in range(h):
        row = code[r]
        cuts = np.flatnonzero(np.diff(row)) + 1
        starts = np.concatenate(([0], cuts)).tolist()
        ends = np.concatenate((cuts, [w])).tolist()
        vals = row[starts].tolist() if w else []
        line: Line = []
        for a, b, v in zip(starts, ends, vals, strict=True):
            ch, st = look(v)
            line.append(Segment(ch * (b - a), st))
        lines.append(line)
    return lines
