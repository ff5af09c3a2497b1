"""Neighbour search in O(N) per step: a spatial-hash cell list (compiled).

Theory of operation: points are binned into square cells of side ``radius``; a cell
(cx, cy) is hashed into a table of size T (a power of two >= 2N) and the points are
counting-sorted by bucket. A query visits the 3 x 3 cells around a point, checks the
stored cell coordinates (so hash collisions cost time, never correctness) and keeps the
points closer than ``radius``. Cost is linear in N for bounded density, independent of
how far the swarm spreads (no dense grid over the bounding box).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["neighbor_lists", "neighbor_lists_py", "nearest_distances"]


@njit(cache=True, inline="always")
def _hash(cx: int, cy: int, mask: int) -> int:
    h = (cx * 73856093) ^ (cy * 19349663)
    return h & mask


@njit(cache=True)
def neighbor_lists(pos: np.ndarray, active: np.ndarray, radius: float, out_ptr: np.ndarray,
                   out_idx: np.ndarray) -> int:
    """Fill CSR lists of all active j != i with ||pos_i - pos_j|| < radius.

    Args:
        pos: [N, 2] positions (m).
        active: [N] bool; inactive points are neither queried nor found.
        radius: search radius (m), > 0.
        out_ptr: [N + 1] int64, filled; neighbours of i are out_idx[out_ptr[i]:out_ptr[i+1]].
        out_idx: [C] int64 capacity buffer.

    Returns:
        The number of entries written, or -(needed) if ``out_idx`` is too small
        (the caller grows the buffer and calls again).
    """
    n = pos.shape[0]
    size = 1
    while size < 2 * n:
        size *= 2
    mask = size - 1
    inv = 1.0 / radius
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    bucket = np.empty(n, dtype=np.int64)
    count = np.zeros(size + 1, dtype=np.int64)
    for i in range(n):
        if active[i]:
            cx[i] = int(math.floor(pos[i, 0] * inv))
            cy[i] = int(math.floor(pos[i, 1] * inv))
            b = _hash(cx[i], cy[i], mask)
            bucket[i] = b
            count[b + 1] += 1
        else:
            bucket[i] = -1
    for b in range(size):
        count[b + 1] += count[b]
    fill = count[:size].copy()
    order = np.empty(count[size], dtype=np.int64)
    for i in range(n):
        b = bucket[i]
        if b >= 0:
            order[fill[b]] = i
            fill[b] += 1
    r2 = radius * radius
    cap = out_idx.shape[0]
    k = 0
    for i in range(n):
        out_ptr[i] = k
        if not active[i]:
            continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                qx = cx[i] + ox
                qy = cy[i] + oy
                b = _hash(qx, qy, mask)
                for t in range(count[b], count[b + 1]):
                    j = order[t]
                    if j == i or cx[j] != qx or cy[j] != qy:
                        continue
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    # branch-free append (about half the tests fail, unpredictably): write
                    # j at the end of the list, advance the end only if j is a neighbour
                    if k < cap:
                        out_idx[k] = j
                    k += int(dx * dx + dy * dy < r2)
    out_ptr[n] = k
    if k > cap:
        return -k
    return k


def neighbor_lists_py(pos: np.ndarray, radius: float, active: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Convenience wrapper returning (ptr [N + 1], idx [E]) with an auto-sized buffer."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    n = pos.shape[0]
    act = np.ones(n, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_)
    ptr = np.zeros(n + 1, dtype=np.int64)
    idx = np.empty(max(16, 32 * n), dtype=np.int64)
    k = neighbor_lists(pos, act, float(radius), ptr, idx)
    if k < 0:
        idx = np.empty(-k, dtype=np.int64)
        k = neighbor_lists(pos, act, float(radius), ptr, idx)
    return ptr, idx[:k].copy()


@njit(cache=True)
def _nearest_kernel(pos: np.ndarray, idx: np.ndarray, out: np.ndarray) -> None:
    """For each point ``idx[a]`` of ``pos`` [N, 2] (m), ``out[idx[a]]`` = the distance (m) to the nearest other point
    of ``idx``. A dense grid over the points' bounding box, about one point per cell, points counting-sorted by cell;
    each query scans rings of cells outward and stops once no cell further out can hold a closer point."""
    m = idx.size
    x0 = pos[idx[0], 0]
    x1 = x0
    y0 = pos[idx[0], 1]
    y1 = y0
    for a in range(1, m):
        x = pos[idx[a], 0]
        y = pos[idx[a], 1]
        x0 = min(x0, x)
        x1 = max(x1, x)
        y0 = min(y0, y)
        y1 = max(y1, y)
    side = max(x1 - x0, y1 - y0)
    g = max(1, int(math.sqrt(m)))
    h = side / g if side > 0.0 else 1.0
    cell = np.empty(m, dtype=np.int64)
    start = np.zeros(g * g + 1, dtype=np.int64)
    for a in range(m):
        cx = min(g - 1, int((pos[idx[a], 0] - x0) / h))
        cy = min(g - 1, int((pos[idx[a], 1] - y0) / h))
        cell[a] = cy * g + cx
        start[cell[a] + 1] += 1
    for c in range(g * g):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for a in range(m):
        order[fill[cell[a]]] = a
        fill[cell[a]] += 1
    for a in range(m):
        px = pos[idx[a], 0]
        py = pos[idx[a], 1]
        cx = cell[a] % g
        cy = cell[a] // g
        best = math.inf
        r = 0
        while r < g:
            for yy in range(max(0, cy - r), min(g - 1, cy + r) + 1):
                ring_row = yy == cy - r or yy == cy + r
                xx = max(0, cx - r)
                while xx <= min(g - 1, cx + r):
                    c = yy * g + xx
                    for s in range(start[c], start[c + 1]):
                        b = order[s]
                        if b != a:
                            d = math.hypot(pos[idx[b], 0] - px, pos[idx[b], 1] - py)
                            if d < best:
                                best = d
                    # inside the ring only its two end cells of a middle row are new
                    if ring_row or xx == cx + r:
                        xx += 1
                    else:
                        xx = cx + r
            if best <= r * h:  # every cell further out is at least r h away
                break
            r += 1
        out[idx[a]] = best


def nearest_distances(pos: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
    """[N] distance (m) from each active point of ``pos`` [N, 2] (m, finite where active) to the nearest other
    active one; inf where a point is inactive or has no other active point. Exact, O(N) for a bounded density
    (compiled; it replaces a k-d tree, whose library took half a second of each ground station's start)."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    out = np.full(pos.shape[0], math.inf)
    idx = np.flatnonzero(np.ones(pos.shape[0], dtype=np.bool_) if active is None else active).astype(np.int64)
    if idx.size > 1:
        _nearest_kernel(pos, idx, out)
    return out
