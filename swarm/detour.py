"""Group-level planner of the ground station: slot offsets that move whole groups out of the way
of broken-down groups (give-way lanes) and around obstacles (detours)
(``docs/reproducing-the-paper.md``, "The group-level planner").

Why: law (41) is a per-UAV potential field. A group pressed by uncontrolled (broken-down)
aircraft, or pulled by its structure force straight at an obstacle or a channel narrower than
the group plus its repulsion range, sits in a local minimum: the repulsion and the capped
structure force balance, and the group circles, splits or is carried along. The planner sees
the whole formation and plans for groups: it shifts every member's slot by the same offset
delta_g, so law (41) itself is unchanged (same kernel, same gains; only the slot targets move).
The offsets move at most ``offset_rate`` m/s toward the plan (and back to zero), so slot
targets never jump. ENU metres and seconds throughout.

Every ``period`` seconds, for each group g (c = centroid of its live, healthy members; T =
q^r(t) + B_g the nominal centre of its block, B_g = mean slot offset of its members):

0. Give way (:func:`_give_way`): block rows that a broken-down group will cross within
   ``give_way_horizon`` seconds open a lane for it -- the groups in its way shift sideways into
   the reserved blocks (their row neighbours further out, as far as needed to keep
   ``give_way_pitch``) until it has passed. Takes precedence over the detour.
1. Detour, only for a *stuck* group: its error |T - c| has not shrunk by ``progress`` metres
   below the largest error since the last progress for ``stuck_s`` seconds (and is above
   ``min_error``). Groups that the local law handles are left alone.
2. No detour if the segment c -> T clears every obstacle circle inflated by ``clearance``
   (obstacles whose surface is within ``plan_range`` of c; with ``avoid_failed`` every
   broken-down aircraft is a circle of radius ``failed_radius`` too).
3. Otherwise rotate the direction c -> T in steps of ``angle_step_deg`` (left, +, and right,
   -) until a ray of length min(|T - c|, ``look``) from c is clear; the smaller rotation wins
   (left on a tie), and the side is kept until the direct segment has been clear for
   ``release_s`` seconds (no flipping at tangency). The planned offset is W - T with
   W = c + min(|T - c|, look) u_rot.
4. A ray starting inside an inflated circle (the group is already close to the obstacle) is
   blocked by it only if it comes closer to the surface than ``inside_gain`` x the current
   distance: moving along the obstacle or away from it stays allowed.
5. Rejoin (``rejoin_error``, m; 0 disables): a group stuck (as in 1) with no detour active, no
   obstacle (or broken-down aircraft) surface within ``plan_range`` and farther than
   ``rejoin_error`` from its block is held by other groups, not by an obstacle; it is let through
   (:func:`_let_through`: the groups on its way step aside) until it is back within ``min_error``.
   Without it such a group stayed behind to the end: its detour was released (the way is clear
   of obstacles) and nothing else re-engaged it.
6. Options, off by default (measured worse): ``detour_velocity`` also offsets the slot
   velocity along the detour (the damping term then steers toward |p^r| u_rot);
   ``let_through_error`` makes the groups on a lagging group's way step aside
   (:func:`_let_through`).
7. Gap rules (issue 18, off by default, measured not to help: ``docs/reproducing-the-paper.md``, "Issue 18:
   planner rules for gaps"): ``pinch_gap`` closes gaps between obstacle circles narrower than it to every
   detour (:func:`gap_circles`), ``gap_single`` leaves a narrower gap open only to the group nearest it,
   ``pinch_lane`` opens give-way lanes around an obstacle pair closer than it, as for a broken-down group.

Everything here is a pure function of its array arguments (numba-compiled); the per-group state
(side, clear time, reference error, stall time, rejoin flag) lives in arrays the caller owns.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.ltm import sort_by_key_s
from swarm.params import PlannerParams

__all__ = ["pack_planner_params", "plan_detours", "group_centres", "N_PLAN_STATE", "PLAN_NPARAM"]

(_EN, _PERIOD, _CLEAR, _MINERR, _LOOK, _RANGE, _DTH, _RELEASE, _INSIDE, _STUCK, _PROGRESS, _VEL, _RATE, _AIR_R,
 _GW_CLEAR, _GW_H, _GW_PITCH, _LAG, _REJOIN, _PINCH, _GAP1, _GAP1_R, _PLANE) = range(23)
PLAN_NPARAM = 23
"""Length of the packed planner parameter vector."""
_S_SIDE, _S_CLEAR, _S_ERR_REF, _S_STALL, _S_REJOIN = range(5)
N_PLAN_STATE = 5
"""Per-group planner state: side (0 none / +1 left / -1 right), seconds the direct path has been
clear, reference error (m), seconds since the error last shrank by ``progress``, and the rejoin
flag (1 while a stalled group is being let through back to its block, ``rejoin_error``)."""


def pack_planner_params(p: PlannerParams) -> np.ndarray:
    """Pack :class:`PlannerParams` into the float64 vector :func:`plan_detours` reads."""
    v = np.zeros(PLAN_NPARAM)
    v[_EN] = 1.0 if p.enabled else 0.0
    v[_PERIOD] = p.period
    v[_CLEAR] = p.clearance
    v[_MINERR] = p.min_error
    v[_LOOK] = p.look
    v[_RANGE] = p.plan_range
    v[_DTH] = math.radians(p.angle_step_deg)
    v[_RELEASE] = p.release_s
    v[_INSIDE] = p.inside_gain
    v[_STUCK] = p.stuck_s
    v[_PROGRESS] = p.progress
    v[_VEL] = 1.0 if p.detour_velocity else 0.0
    v[_RATE] = p.offset_rate
    v[_AIR_R] = p.failed_radius if p.avoid_failed else -1.0
    v[_GW_CLEAR] = p.give_way_clear
    v[_GW_H] = p.give_way_horizon
    v[_GW_PITCH] = p.give_way_pitch
    v[_LAG] = p.let_through_error
    v[_REJOIN] = p.rejoin_error
    v[_PINCH] = p.pinch_gap
    v[_GAP1] = p.gap_single
    v[_GAP1_R] = p.gap_single_range
    v[_PLANE] = p.pinch_lane
    return v


def group_centres(group: np.ndarray, slot: np.ndarray, n_groups: int) -> np.ndarray:
    """[G, 2] block centres B_g (m, ENU): mean slot offset of each group's members."""
    out = np.zeros((n_groups, 2))
    for g in range(n_groups):
        mk = group == g
        if mk.any():
            out[g] = slot[mk].mean(axis=0)
    return out


@njit(cache=True, inline="always")
def _ray_blocked(cx: float, cy: float, ux: float, uy: float, length: float, obs_c: np.ndarray,
                 obs_r: np.ndarray, clearance: float, plan_range: float, inside_gain: float,
                 air: np.ndarray, n_air: int, air_r: float) -> bool:
    """True if the segment c -> c + length u comes within ``clearance`` of an obstacle surface.

    Obstacles whose surface is farther than ``plan_range`` from c are not considered. A segment
    starting inside an inflated circle is blocked by it only if it comes closer to the surface
    than ``inside_gain`` x the current surface distance.
    """
    n_obs = obs_c.shape[0]
    for o in range(n_obs + n_air):
        if o < n_obs:
            ox = obs_c[o, 0]
            oy = obs_c[o, 1]
            rad = obs_r[o]
        else:
            ox = air[o - n_obs, 0]
            oy = air[o - n_obs, 1]
            rad = air_r
        wx = ox - cx
        wy = oy - cy
        w2 = wx * wx + wy * wy
        ri = rad + clearance
        reach = rad + plan_range
        if w2 > reach * reach:
            continue
        proj = wx * ux + wy * uy
        if w2 < ri * ri:
            # inside the inflated circle: only a segment that gets deeper is blocked
            if proj <= 0.0:
                continue
            ri = (math.sqrt(w2) - rad) * inside_gain + rad
        tt = proj
        if tt < 0.0:
            tt = 0.0
        elif tt > length:
            tt = length
        ex = wx - tt * ux
        ey = wy - tt * uy
        if ex * ex + ey * ey < ri * ri:
            return True
    return False


@njit(cache=True, inline="always")
def _near_obstacle(cx: float, cy: float, obs_c: np.ndarray, obs_r: np.ndarray, reach: float, air: np.ndarray,
                   n_air: int, air_r: float) -> bool:
    """True if an obstacle surface (or a broken-down aircraft, the first ``n_air`` of ``air``) is within
    ``reach`` metres of c."""
    for o in range(obs_c.shape[0]):
        if math.hypot(obs_c[o, 0] - cx, obs_c[o, 1] - cy) - obs_r[o] < reach:
            return True
    for j in range(n_air):
        if math.hypot(air[j, 0] - cx, air[j, 1] - cy) - air_r < reach:
            return True
    return False


@njit(cache=True, inline="always")
def _first_free_rotation(sign: float, k_max: int, dth: float, cx: float, cy: float, ux: float, uy: float,
                         length: float, obs_c: np.ndarray, obs_r: np.ndarray, clearance: float, plan_range: float,
                         inside_gain: float, air: np.ndarray, n_air: int, air_r: float) -> int:
    """Smallest k in 1..k_max such that the ray of ``length`` from c, rotated from u by sign k dth
    (rad; + is left), is not blocked (:func:`_ray_blocked`); -1 if there is none."""
    for k in range(1, k_max + 1):
        a = sign * k * dth
        ca = math.cos(a)
        sa = math.sin(a)
        if not _ray_blocked(cx, cy, ca * ux - sa * uy, sa * ux + ca * uy, length, obs_c, obs_r, clearance,
                            plan_range, inside_gain, air, n_air, air_r):
            return k
    return -1


@njit(cache=True)
def _give_way(centre: np.ndarray, healthy: np.ndarray, qr: np.ndarray, pr: np.ndarray, air: np.ndarray,
              air_v: np.ndarray, air_g: np.ndarray, n_air: int, clear: float, horizon: float, pitch: float,
              out: np.ndarray) -> None:
    """Give-way slot shifts (m, ENU) into ``out`` [G, 2] (zero for groups that need none).

    Broken-down aircraft fly on uncontrolled, so in the formation frame each broken-down group
    sweeps through the formation at w = mean(p_failed) - p^r. The sweep runs along the block
    axis closest to w ("longitudinal"); the block rows across it are handled one by one. A
    broken-down group threatens a row when it will cross it within ``horizon`` s (or is crossing
    it now); it then forbids the lateral interval of its members widened by ``clear``. The
    healthy groups of the row that sit in a forbidden interval step out of it to the nearer side
    (right, i.e. toward larger coordinates, on a tie),
    and the groups beyond them on that side move further out only as much as needed to keep
    ``pitch`` metres between block centres -- a row opens a lane for the broken-down group to
    pass and closes it behind.
    """
    n_groups = centre.shape[0]
    for g in range(n_groups):
        out[g, 0] = 0.0
        out[g, 1] = 0.0
    if n_air == 0:
        return
    wx = 0.0
    wy = 0.0
    for j in range(n_air):
        wx += air_v[j, 0]
        wy += air_v[j, 1]
    wx = wx / n_air - pr[0]
    wy = wy / n_air - pr[1]
    ax = 1 if abs(wy) >= abs(wx) else 0  # longitudinal axis index
    la = 1 - ax
    w_ax = wy if ax == 1 else wx
    if abs(w_ax) < 1e-6:
        return
    sgn = 1.0 if w_ax > 0.0 else -1.0
    # extents of each broken-down group (world coordinates)
    f_lo = np.full(n_groups, np.inf)
    f_hi = np.full(n_groups, -np.inf)
    l_lo = np.full(n_groups, np.inf)
    l_hi = np.full(n_groups, -np.inf)
    for j in range(n_air):
        f = air_g[j]
        f_lo[f] = min(f_lo[f], air[j, la])
        f_hi[f] = max(f_hi[f], air[j, la])
        l_lo[f] = min(l_lo[f], air[j, ax])
        l_hi[f] = max(l_hi[f], air[j, ax])
    done = np.zeros(n_groups, dtype=np.bool_)
    members = np.empty(n_groups, dtype=np.int64)
    lat = np.empty(n_groups)
    iv_lo = np.empty(n_groups)
    iv_hi = np.empty(n_groups)
    for g0 in range(n_groups):
        if done[g0] or not healthy[g0]:
            continue
        # the row of g0: healthy groups with the same longitudinal block coordinate
        m = 0
        for g in range(n_groups):
            if healthy[g] and not done[g] and abs(centre[g, ax] - centre[g0, ax]) < 0.5:
                done[g] = True
                members[m] = g
                lat[m] = qr[la] + centre[g, la]
                m += 1
        row_l = qr[ax] + centre[g0, ax]
        # forbidden lateral intervals of the broken-down groups that cross this row
        n_iv = 0
        for f in range(n_groups):
            if f_hi[f] < f_lo[f]:
                continue
            half = 0.5 * (l_hi[f] - l_lo[f])
            d = (row_l - 0.5 * (l_lo[f] + l_hi[f])) * sgn  # > 0: the row is downstream of f
            if d <= -(half + clear) or d >= half + clear + abs(w_ax) * horizon:
                continue
            iv_lo[n_iv] = f_lo[f] - clear
            iv_hi[n_iv] = f_hi[f] + clear
            n_iv += 1
        if n_iv == 0:
            continue
        # merge the intervals (insertion sort by lower end, then sweep)
        sort_by_key_s(iv_lo, iv_hi, n_iv)
        n_m = 0
        for i in range(n_iv):
            if n_m > 0 and iv_lo[i] <= iv_hi[n_m - 1]:
                iv_hi[n_m - 1] = max(iv_hi[n_m - 1], iv_hi[i])
            else:
                iv_lo[n_m] = iv_lo[i]
                iv_hi[n_m] = iv_hi[i]
                n_m += 1
        # sort the row by lateral position
        sort_by_key_s(lat, members, m)
        new = lat[:m].copy()
        for i in range(n_m):
            lo = iv_lo[i]
            hi = iv_hi[i]
            mid = 0.5 * (lo + hi)
            edge = lo  # left side, outward from the interval
            for k in range(m - 1, -1, -1):
                if new[k] < mid:
                    if new[k] > edge:
                        new[k] = edge
                    edge = new[k] - pitch
            edge = hi
            for k in range(m):
                if new[k] >= mid:
                    if new[k] < edge:
                        new[k] = edge
                    edge = new[k] + pitch
        for k in range(m):
            out[members[k], la] = new[k] - lat[k]


@njit(cache=True)
def _let_through(pos: np.ndarray, alive: np.ndarray, failed: np.ndarray, group: np.ndarray, centre: np.ndarray,
                 cnt: np.ndarray, sx: np.ndarray, sy: np.ndarray, qr: np.ndarray, lagging: np.ndarray, clear: float,
                 pitch: float, out: np.ndarray) -> None:
    """Let lagging groups through: slot shifts (m, ENU) added to ``out`` [G, 2] for groups with none yet.

    A healthy group marked in ``lagging`` [G] bool (far from its block, e.g. after a detour:
    ``let_through_error`` or ``rejoin_error``) must cross the formation to get back, and the groups in between block it
    (their repulsion and its own cohesion balance its capped structure force). Every group
    whose nominal block centre lies on the lagging group's way -- between its centre and its
    block, less than its half-width + ``clear`` from the straight track -- steps aside, along
    the block axis most across the track (into the reserved block beside it; at most
    ``pitch`` metres), until the lagging group has passed. A lagging group is not moved aside for
    another one (two lagging groups tangled together would otherwise push each other off).
    """
    n_groups = centre.shape[0]
    shift = np.zeros((n_groups, 2))
    best = np.zeros(n_groups)
    for s in range(n_groups):
        if cnt[s] == 0:
            continue
        cx = sx[s] / cnt[s]
        cy = sy[s] / cnt[s]
        ex = qr[0] + centre[s, 0] - cx
        ey = qr[1] + centre[s, 1] - cy
        ln = math.sqrt(ex * ex + ey * ey)
        if not lagging[s] or ln < 1e-9:
            continue
        ex /= ln
        ey /= ln
        nx = -ey
        ny = ex
        half = 0.0
        for i in range(pos.shape[0]):
            if group[i] == s and alive[i] and not failed[i]:
                half = max(half, abs((pos[i, 0] - cx) * nx + (pos[i, 1] - cy) * ny))
        # shift along the block axis most across the track
        if abs(nx) >= abs(ny):
            axx = 1.0 if nx > 0.0 else -1.0
            axy = 0.0
            across = abs(nx)
        else:
            axx = 0.0
            axy = 1.0 if ny > 0.0 else -1.0
            across = abs(ny)
        for g in range(n_groups):
            if g == s or lagging[g] or cnt[g] == 0 or out[g, 0] != 0.0 or out[g, 1] != 0.0:
                continue
            bx = qr[0] + centre[g, 0] - cx
            by = qr[1] + centre[g, 1] - cy
            a = bx * ex + by * ey
            if a <= 0.0 or a >= ln:
                continue
            b = bx * nx + by * ny
            need = half + clear - abs(b)
            if need <= 0.0:
                continue
            mag = min(need / across, pitch)
            if mag <= best[g]:
                continue
            sgn = 1.0 if b >= 0.0 else -1.0  # away from the track (left side moves left)
            best[g] = mag
            shift[g, 0] = sgn * mag * axx
            shift[g, 1] = sgn * mag * axy
    for g in range(n_groups):
        if best[g] > 0.0:
            out[g, 0] = shift[g, 0]
            out[g, 1] = shift[g, 1]


@njit(cache=True)
def gap_circles(obs_c: np.ndarray, obs_r: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Planner-only circles (centres [M, 2] m, radii [M] m) that close the gaps between obstacle circles whose
    surface gap is below ``width`` (m): one circle per such pair, centred on the gap's midpoint on the line of
    the centres, radius half the gap (it touches both surfaces), so that :func:`_ray_blocked` treats the pair as
    one obstacle. Pairs are taken in index order (a < b)."""
    k = obs_c.shape[0]
    n = 0
    for a in range(k):
        for b in range(a + 1, k):
            if math.hypot(obs_c[b, 0] - obs_c[a, 0], obs_c[b, 1] - obs_c[a, 1]) - obs_r[a] - obs_r[b] < width:
                n += 1
    cc = np.empty((n, 2))
    rr = np.empty(n)
    n = 0
    for a in range(k):
        for b in range(a + 1, k):
            dx = obs_c[b, 0] - obs_c[a, 0]
            dy = obs_c[b, 1] - obs_c[a, 1]
            dd = math.hypot(dx, dy)
            gap = dd - obs_r[a] - obs_r[b]
            if gap < width:
                f = (obs_r[a] + 0.5 * gap) / dd
                cc[n, 0] = obs_c[a, 0] + f * dx
                cc[n, 1] = obs_c[a, 1] + f * dy
                rr[n] = max(0.5 * gap, 0.0)
                n += 1
    return cc, rr


@njit(cache=True)
def plan_detours(pos: np.ndarray, vel: np.ndarray, alive: np.ndarray, failed: np.ndarray, group: np.ndarray,
                 centre: np.ndarray, qr: np.ndarray, pr: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray,
                 prm: np.ndarray, state: np.ndarray, offset: np.ndarray) -> None:
    """One planning step for every group (see the module docstring).

    Args:
        pos: [N, 2] positions (m, ENU); vel: [N, 2] velocities (m/s, ENU); alive, failed: [N] bool;
            group: [N] group ids.
        centre: [G, 2] block centres B_g (m); qr, pr: [2] reference point q^r(t) (m) and velocity (m/s).
        obs_c: [K, 2] obstacle centres (m); obs_r: [K] radii (m).
        prm: packed :class:`PlannerParams`.
        state: [G, N_PLAN_STATE] per-group planner state (updated in place).
        offset: [G, 4] slot offsets delta_g (m, ENU) and slot velocity offsets (m/s), updated in place.
    """
    n_groups = centre.shape[0]
    clearance = prm[_CLEAR]
    plan_range = prm[_RANGE]
    dth = prm[_DTH]
    inside = prm[_INSIDE]
    spd = math.sqrt(pr[0] * pr[0] + pr[1] * pr[1])
    n_rot = int(math.pi / dth + 1e-9)
    # broken-down aircraft fly uncontrolled: the planner treats them as (moving) obstacles
    air_r = prm[_AIR_R]
    air = np.empty((pos.shape[0], 2))
    air_v = np.empty((pos.shape[0], 2))
    air_g = np.empty(pos.shape[0], dtype=np.int64)
    n_air = 0
    for i in range(pos.shape[0]):
        if alive[i] and failed[i]:
            air[n_air, 0] = pos[i, 0]
            air[n_air, 1] = pos[i, 1]
            air_v[n_air, 0] = vel[i, 0]
            air_v[n_air, 1] = vel[i, 1]
            air_g[n_air] = group[i]
            n_air += 1
    n_air_obs = n_air if air_r >= 0.0 else 0
    sx = np.zeros(n_groups)
    sy = np.zeros(n_groups)
    cnt = np.zeros(n_groups, dtype=np.int64)
    for i in range(pos.shape[0]):
        if alive[i] and not failed[i]:
            g = group[i]
            sx[g] += pos[i, 0]
            sy[g] += pos[i, 1]
            cnt[g] += 1
    des = np.zeros((n_groups, 4))
    gw = np.zeros((n_groups, 2))
    if prm[_GW_CLEAR] > 0.0 and n_air > 0:
        _give_way(centre, cnt > 0, qr, pr, air, air_v, air_g, n_air, prm[_GW_CLEAR], prm[_GW_H], prm[_GW_PITCH], gw)
    if prm[_PLANE] > 0.0 and prm[_GW_CLEAR] > 0.0 and obs_c.shape[0] > 1:
        # pinch lanes: a pair of obstacle circles closer than pinch_lane is, in the formation's frame, a fixed
        # blob sweeping through it at -p^r; the rows it will cross open a lane around the pair as for a
        # broken-down group (its points: the four axis extremes of both circles), so that no group's track
        # runs into the pinch. Groups already giving way to broken-down aircraft keep that shift.
        k_obs = obs_c.shape[0]
        n_pp = 0
        for a in range(k_obs):
            for b in range(a + 1, k_obs):
                if math.hypot(obs_c[b, 0] - obs_c[a, 0], obs_c[b, 1] - obs_c[a, 1]) - obs_r[a] - obs_r[b] < prm[_PLANE]:
                    n_pp += 1
        if 0 < n_pp <= n_groups:
            pp = np.empty((8 * n_pp, 2))
            pp_v = np.zeros((8 * n_pp, 2))
            pp_g = np.empty(8 * n_pp, dtype=np.int64)
            q = 0
            for a in range(k_obs):
                for b in range(a + 1, k_obs):
                    if math.hypot(obs_c[b, 0] - obs_c[a, 0], obs_c[b, 1] - obs_c[a, 1]) - obs_r[a] - obs_r[b] >= \
                            prm[_PLANE]:
                        continue
                    m8 = 0
                    for o in (a, b):
                        for ex, ey in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
                            pp[8 * q + m8, 0] = obs_c[o, 0] + ex * obs_r[o]
                            pp[8 * q + m8, 1] = obs_c[o, 1] + ey * obs_r[o]
                            pp_g[8 * q + m8] = q
                            m8 += 1
                    q += 1
            gw2 = np.zeros((n_groups, 2))
            _give_way(centre, cnt > 0, qr, pr, pp, pp_v, pp_g, 8 * n_pp, prm[_GW_CLEAR], prm[_GW_H], prm[_GW_PITCH],
                      gw2)
            for g in range(n_groups):
                if gw[g, 0] == 0.0 and gw[g, 1] == 0.0:
                    gw[g, 0] = gw2[g, 0]
                    gw[g, 1] = gw2[g, 1]
    # lagging groups: farther than let_through_error from their block (any time), or rejoining: stalled
    # for stuck_s with no detour active and farther than rejoin_error, until back within min_error
    lagging = np.zeros(n_groups, dtype=np.bool_)
    n_lag = 0
    for g in range(n_groups):
        if cnt[g] == 0:
            continue
        ex = qr[0] + centre[g, 0] - sx[g] / cnt[g]
        ey = qr[1] + centre[g, 1] - sy[g] / cnt[g]
        err = math.sqrt(ex * ex + ey * ey)
        if prm[_REJOIN] > 0.0:
            if state[g, _S_REJOIN] > 0.0:
                if err < prm[_MINERR]:
                    state[g, _S_REJOIN] = 0.0
            elif (err >= prm[_REJOIN] and state[g, _S_STALL] >= prm[_STUCK] and state[g, _S_SIDE] == 0.0
                  and not _near_obstacle(sx[g] / cnt[g], sy[g] / cnt[g], obs_c, obs_r, plan_range, air, n_air_obs,
                                         air_r)):
                state[g, _S_REJOIN] = 1.0
            lagging[g] = state[g, _S_REJOIN] > 0.0
        if prm[_LAG] > 0.0 and err >= prm[_LAG]:
            lagging[g] = True
        if lagging[g]:
            n_lag += 1
    if n_lag > 0:
        _let_through(pos, alive, failed, group, centre, cnt, sx, sy, qr, lagging, prm[_GW_CLEAR], prm[_GW_PITCH], gw)
    # closed gaps (planner-only circles between obstacle pairs): narrower than pinch_gap for every group; narrower
    # than gap_single for every group but the one whose centre is nearest the gap (within gap_single_range)
    n_obs = obs_c.shape[0]
    gap_c, gap_r = gap_circles(obs_c, obs_r, max(prm[_PINCH], prm[_GAP1], 0.0) if prm[_PINCH] > 0.0 or prm[_GAP1] > 0.0
                               else -math.inf)
    n_gap = gap_r.shape[0]
    gap_owner = np.full(n_gap, -1, dtype=np.int64)
    for q in range(n_gap):
        if 2.0 * gap_r[q] < prm[_PINCH]:
            continue  # a pinch: closed for everyone
        best_d = prm[_GAP1_R] if prm[_GAP1_R] > 0.0 else prm[_LOOK]
        for g in range(n_groups):
            if cnt[g] == 0:
                continue
            dq = math.hypot(sx[g] / cnt[g] - gap_c[q, 0], sy[g] / cnt[g] - gap_c[q, 1])
            if dq < best_d:
                best_d = dq
                gap_owner[q] = g
    plan_c = np.empty((n_obs + n_gap, 2))
    plan_r = np.empty(n_obs + n_gap)
    for o in range(n_obs):
        plan_c[o, 0] = obs_c[o, 0]
        plan_c[o, 1] = obs_c[o, 1]
        plan_r[o] = obs_r[o]
    for g in range(n_groups):
        n_pc = n_obs  # this group's planning circles: the obstacles and the gaps closed to it
        for q in range(n_gap):
            if gap_owner[q] != g:
                plan_c[n_pc, 0] = gap_c[q, 0]
                plan_c[n_pc, 1] = gap_c[q, 1]
                plan_r[n_pc] = gap_r[q]
                n_pc += 1
        pl_c = plan_c[:n_pc]
        pl_r = plan_r[:n_pc]
        if cnt[g] == 0:
            for c in range(N_PLAN_STATE):
                state[g, c] = 0.0
            continue
        cx = sx[g] / cnt[g]
        cy = sy[g] / cnt[g]
        dx = qr[0] + centre[g, 0] - cx
        dy = qr[1] + centre[g, 1] - cy
        dist = math.sqrt(dx * dx + dy * dy)
        if gw[g, 0] != 0.0 or gw[g, 1] != 0.0:
            des[g, 0] = gw[g, 0]
            des[g, 1] = gw[g, 1]
            state[g, _S_SIDE] = 0.0
            state[g, _S_STALL] = 0.0
            state[g, _S_ERR_REF] = 1e300
            state[g, _S_REJOIN] = 0.0
            continue
        # progress watch: seconds since the error last shrank by `progress` metres below the
        # largest error seen since then (or was below min_error)
        if dist < state[g, _S_ERR_REF] - prm[_PROGRESS] or dist < prm[_MINERR]:
            state[g, _S_ERR_REF] = dist
            state[g, _S_STALL] = 0.0
        else:
            state[g, _S_ERR_REF] = max(state[g, _S_ERR_REF], dist)
            state[g, _S_STALL] += prm[_PERIOD]
        active = state[g, _S_SIDE] != 0.0
        if not active and state[g, _S_STALL] < prm[_STUCK]:
            continue
        if dist < prm[_MINERR] or not _ray_blocked(cx, cy, dx / dist, dy / dist, dist, pl_c, pl_r,
                                                    clearance, plan_range, inside, air, n_air_obs, air_r):
            state[g, _S_CLEAR] += prm[_PERIOD]
            if state[g, _S_CLEAR] >= prm[_RELEASE]:
                state[g, _S_SIDE] = 0.0
            continue
        state[g, _S_CLEAR] = 0.0
        ux = dx / dist
        uy = dy / dist
        length = min(dist, prm[_LOOK])
        side = state[g, _S_SIDE]
        if side == 0.0:  # the smaller rotation wins, left on a tie
            best_s = 1.0
            best_k = _first_free_rotation(1.0, n_rot, dth, cx, cy, ux, uy, length, pl_c, pl_r, clearance,
                                          plan_range, inside, air, n_air_obs, air_r)
            k_right = _first_free_rotation(-1.0, best_k - 1 if best_k > 0 else n_rot, dth, cx, cy, ux, uy, length,
                                           pl_c, pl_r, clearance, plan_range, inside, air, n_air_obs, air_r)
            if k_right > 0:
                best_k = k_right
                best_s = -1.0
        else:  # keep the side; only if it is closed, try the other one
            best_s = side
            best_k = _first_free_rotation(side, n_rot, dth, cx, cy, ux, uy, length, pl_c, pl_r, clearance,
                                          plan_range, inside, air, n_air_obs, air_r)
            if best_k < 0:
                best_s = -side
                best_k = _first_free_rotation(-side, n_rot, dth, cx, cy, ux, uy, length, pl_c, pl_r, clearance,
                                              plan_range, inside, air, n_air_obs, air_r)
        if best_k < 0:  # boxed in: no offset, the local law (41) alone
            continue
        state[g, _S_SIDE] = best_s
        a = best_s * best_k * dth
        ca = math.cos(a)
        sa = math.sin(a)
        wx = cx + length * (ca * ux - sa * uy)
        wy = cy + length * (sa * ux + ca * uy)
        des[g, 0] = wx - (qr[0] + centre[g, 0])
        des[g, 1] = wy - (qr[1] + centre[g, 1])
        if prm[_VEL] > 0.5:
            des[g, 2] = spd * (ca * ux - sa * uy) - pr[0]
            des[g, 3] = spd * (sa * ux + ca * uy) - pr[1]
    # the offsets move toward the plan at a bounded rate (no jumps of the slot targets)
    step = prm[_RATE] * prm[_PERIOD]
    for g in range(n_groups):
        ex = des[g, 0] - offset[g, 0]
        ey = des[g, 1] - offset[g, 1]
        en = math.sqrt(ex * ex + ey * ey)
        f = 1.0 if en <= step else step / en
        offset[g, 0] += f * ex
        offset[g, 1] += f * ey
        offset[g, 2] = des[g, 2]
        offset[g, 3] = des[g, 3]
