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

__all__ = ["neighbor_lists", "neighbor_lists_py"]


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
