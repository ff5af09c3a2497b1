"""Light Transmission Model (eqs 18-21) as resolved in ``algorithm.md`` 2.5.

Per UAV: a field of view of 5 sectors of pi/3; occluders (aircraft as disks of radius
r_uav, obstacles as disks of their radius) within R_LTM block light; the sector with the
strongest transmission is selected (ties: closest to the heading, then the longer run,
then the left one); P' = (1/5) sum of T_k over the run of equal sectors around it; the
UAV is a boundary UAV (set B) iff some sector is fully transparent.

Frames: relative bearing theta = wrap(bearing - heading), counter-clockwise positive
(ENU). "centred" frame: FOV theta in [-5pi/6, 5pi/6] (sector lower edges -5pi/6 + k pi/3);
"literal" frame: FOV [-pi/3, 4pi/3] measured from the heading.

The compiled :func:`ltm_sectors_s` is called by the law kernel; :func:`ltm_eval` is the
Python entry point used by tests and tools.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["ltm_sectors_s", "ltm_rays_s", "ltm_block_mask_s", "ltm_block_binary_s", "ltm_select_s", "ltm_eval",
           "N_SECTORS", "fov_start", "sort_by_key_s"]

N_SECTORS = 5
_SECTOR = math.pi / 3.0


def fov_start(frame: str) -> float:
    """Lower edge (rad, relative to heading) of the first sector for a frame name."""
    if frame == "centred":
        return -5.0 * math.pi / 6.0
    if frame == "literal":
        return -math.pi / 3.0
    raise ValueError(f"unknown LTM frame {frame!r}; expected 'centred' or 'literal'")


@njit(cache=True, inline="always")
def sort_by_key_s(key: np.ndarray, other: np.ndarray, n: int) -> None:
    """Insertion sort of key[:n] ascending, permuting other[:n] alongside (n is small: the
    occluders of one sector, the groups of one row)."""
    for i in range(1, n):
        kv = key[i]
        ov = other[i]
        j = i - 1
        while j >= 0 and key[j] > kv:
            key[j + 1] = key[j]
            other[j + 1] = other[j]
            j -= 1
        key[j + 1] = kv
        other[j + 1] = ov


@njit(cache=True)
def ltm_sectors_s(rel_bearing: np.ndarray, half_width: np.ndarray, n_occ: int, fov0: float,
                  continuous: bool, out_t: np.ndarray) -> None:
    """Transmission T_k of the 5 sectors from occluder intervals.

    Args:
        rel_bearing: [>= n_occ] occluder centre bearings relative to heading (rad, in (-pi, pi]).
        half_width: [>= n_occ] angular half widths alpha = asin(min(1, radius / distance)) (rad).
        n_occ: number of occluders used.
        fov0: lower edge of sector 0 relative to heading (rad).
        continuous: False: T_k in {0, 1}; True: 1 - covered fraction of the sector.
        out_t: [5] output.
    """
    lo_buf = np.empty(3 * n_occ + 1)
    hi_buf = np.empty(3 * n_occ + 1)
    for k in range(N_SECTORS):
        s_lo = fov0 + k * _SECTOR
        s_hi = s_lo + _SECTOR
        m = 0
        blocked = False
        for o in range(n_occ):
            for shift in (-2.0 * math.pi, 0.0, 2.0 * math.pi):
                a = rel_bearing[o] + shift - half_width[o]
                b = rel_bearing[o] + shift + half_width[o]
                if b < s_lo or a >= s_hi:
                    continue
                blocked = True
                lo = a if a > s_lo else s_lo
                hi = b if b < s_hi else s_hi
                if hi > lo:
                    lo_buf[m] = lo
                    hi_buf[m] = hi
                    m += 1
        if not continuous:
            out_t[k] = 0.0 if blocked else 1.0
            continue
        if m == 0:
            out_t[k] = 1.0
            continue
        # union length of [lo, hi) intervals: insertion sort by lo, then merge
        sort_by_key_s(lo_buf, hi_buf, m)
        covered = 0.0
        cur_lo = lo_buf[0]
        cur_hi = hi_buf[0]
        for p in range(1, m):
            if lo_buf[p] <= cur_hi:
                if hi_buf[p] > cur_hi:
                    cur_hi = hi_buf[p]
            else:
                covered += cur_hi - cur_lo
                cur_lo = lo_buf[p]
                cur_hi = hi_buf[p]
        covered += cur_hi - cur_lo
        t = 1.0 - covered / _SECTOR
        out_t[k] = t if t > 0.0 else 0.0


@njit(cache=True, inline="always")
def ltm_rays_s(heading: float, fov0: float, ray_x: np.ndarray, ray_y: np.ndarray) -> None:
    """World-frame unit vectors [6] of the sector edges heading + fov0 + k pi/3, k = 0..5.

    Two trigonometric calls: the first edge is rotated by pi/3 five times.
    """
    c = math.cos(heading + fov0)
    s = math.sin(heading + fov0)
    c60 = 0.5
    s60 = 0.8660254037844386
    for k in range(N_SECTORS + 1):
        ray_x[k] = c
        ray_y[k] = s
        c, s = c * c60 - s * s60, s * c60 + c * s60


@njit(cache=True, inline="always")
def ltm_block_mask_s(fx: float, fy: float, radius: float, ray_x: np.ndarray, ray_y: np.ndarray) -> int:
    """Binary-mode occlusion without trigonometry: bit k set iff a disk blocks sector k.

    A disk (centre at f = occluder - UAV, world frame, m; radius ``radius`` < |f|) blocks
    sector k iff its centre lies inside the wedge between edge rays k and k+1, or it
    touches one of those rays (perpendicular distance <= radius, in front of the UAV).
    This equals the angular-interval test of :func:`ltm_sectors_s` up to measure-zero
    boundary cases and costs a few multiply-adds instead of atan2 + asin. The predicates
    are combined without branches (they are unpredictable in the swarm; the caller ORs
    the masks of its occluders).
    """
    mask = 0
    hit_prev = False
    c_prev = 0.0
    for k in range(N_SECTORS + 1):
        proj = fx * ray_x[k] + fy * ray_y[k]
        cr = ray_x[k] * fy - ray_y[k] * fx  # > 0: f lies counter-clockwise of edge ray k
        hit = (proj > 0.0) & (abs(cr) <= radius)
        if k > 0:
            mask |= int(hit | hit_prev | ((c_prev >= 0.0) & (cr < 0.0))) << (k - 1)
        c_prev = cr
        hit_prev = hit
    return mask


@njit(cache=True, inline="always")
def ltm_block_binary_s(fx: float, fy: float, radius: float, ray_x: np.ndarray, ray_y: np.ndarray,
                       blocked: np.ndarray) -> None:
    """:func:`ltm_block_mask_s` into a bool array: set ``blocked[k]`` for every sector k the disk blocks."""
    mask = ltm_block_mask_s(fx, fy, radius, ray_x, ray_y)
    for k in range(N_SECTORS):
        if (mask >> k) & 1:
            blocked[k] = True


@njit(cache=True)
def ltm_select_s(t: np.ndarray, fov0: float, continuous: bool) -> tuple[int, float, bool]:
    """Selected sector k*, P' and boundary flag from transmissions T [5].

    Returns:
        (k_star, p_prime, in_boundary).
    """
    tol_run = 0.05 if continuous else 0.0
    tmax = t[0]
    for k in range(1, N_SECTORS):
        if t[k] > tmax:
            tmax = t[k]
    best = -1
    best_key0 = 0.0
    best_run = 0
    best_centre = 0.0
    run_sum_best = 0.0
    for k in range(N_SECTORS):
        if t[k] < tmax - 1e-12:
            continue
        # run of equal sectors around k (no wrap between sector 4 and 0)
        lo = k
        while lo - 1 >= 0 and abs(t[lo - 1] - t[k]) <= tol_run:
            lo -= 1
        hi = k
        while hi + 1 < N_SECTORS and abs(t[hi + 1] - t[k]) <= tol_run:
            hi += 1
        run_sum = 0.0
        for r in range(lo, hi + 1):
            run_sum += t[r]
        centre = fov0 + (k + 0.5) * _SECTOR
        c = centre - 2.0 * math.pi * math.ceil((centre - math.pi) / (2.0 * math.pi))
        key0 = math.floor(abs(c) * 1e6 + 0.5)  # |angle to heading| in micro-radians, ties exact
        run_len = hi - lo + 1
        better = False
        if best < 0:
            better = True
        elif key0 < best_key0:
            better = True
        elif key0 == best_key0:
            if run_len > best_run:
                better = True
            elif run_len == best_run and c > best_centre:
                better = True
        if better:
            best = k
            best_key0 = key0
            best_run = run_len
            best_centre = c
            run_sum_best = run_sum
    in_b = tmax >= (0.95 if continuous else 1.0)
    return best, run_sum_best / N_SECTORS, in_b


def ltm_eval(pos: np.ndarray, heading: float, occ_pos: np.ndarray, occ_radius: np.ndarray,
             r_ltm: float = 2.5, frame: str = "centred", mode: str = "binary"
             ) -> tuple[np.ndarray, int, float, bool]:
    """Evaluate the LTM of one UAV.

    Args:
        pos: [2] UAV position (m, ENU).
        heading: UAV heading (rad, ENU, counter-clockwise from east).
        occ_pos: [K, 2] occluder centres (m).
        occ_radius: [K] occluder radii (m); 0 = point occluder.
        r_ltm: detection radius (m): occluders whose surface is farther are ignored.
        frame: "centred" or "literal".
        mode: "binary" or "continuous".

    Returns:
        (T [5], k_star, P', in_B).
    """
    pos = np.asarray(pos, dtype=float)
    occ_pos = np.asarray(occ_pos, dtype=float).reshape(-1, 2)
    occ_radius = np.asarray(occ_radius, dtype=float).reshape(-1)
    rel = occ_pos - pos
    dist = np.hypot(rel[:, 0], rel[:, 1])
    keep = (dist - occ_radius < r_ltm) & (dist > 0)
    rel, dist, rad = rel[keep], dist[keep], occ_radius[keep]
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - heading
    bearing = bearing - 2 * np.pi * np.ceil((bearing - np.pi) / (2 * np.pi))
    half = np.arcsin(np.minimum(1.0, rad / dist))
    t = np.empty(N_SECTORS)
    continuous = mode == "continuous"
    if mode not in ("binary", "continuous"):
        raise ValueError(f"unknown LTM mode {mode!r}")
    f0 = fov_start(frame)
    ltm_sectors_s(np.ascontiguousarray(bearing), np.ascontiguousarray(half), int(bearing.shape[0]), f0,
                  continuous, t)
    k, pp, inb = ltm_select_s(t, f0, continuous)
    return t, int(k), float(pp), bool(inb)
