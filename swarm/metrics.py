"""Table I indicators of Li et al. from plain trajectory arrays (``algorithm.md`` Part 4).

Theory of operation: everything here is a pure function of numpy arrays, so ``swarm/``
stays independent of the GCS; :mod:`gcs.report.outputs` maps a ``SimResult`` onto a
:class:`MetricInput` and calls :func:`table1_indicators`. Units: metres, seconds, m/s,
curvature in m^-1 (km^-1 = 1000 m^-1 only for display); positions ENU.

Array conventions (R log records, N UAVs, K obstacles):

* ``t`` [R] log times (s), uniform spacing;
* ``pos`` [R, N, 2] positions (m); ``speed`` [R, N] |p_i| (m/s);
* ``alive`` [R, N] bool (never collided up to that record); ``failed`` [R, N] bool
  (broken down at that record);
* ``qr`` [R, 2] reference point q^r(t) (m); ``slot`` [N, 2] slot offsets o_i (m).

"Healthy" means a UAV that never broke down during the run (``failed`` false at every
record); failed UAVs are excluded from every formation indicator for the whole run, so
the set does not change at the breakdown time.

Choices where the spec leaves room (documented again at each function):

* gamma at other collision distances is **not** recomputable from a log: a UAV removed at
  d_coll = 0.4 m stops moving and stops being an obstacle, so a run with another d_coll
  is a different trajectory. Only :func:`proximity_fractions` (how many UAVs ever came
  within d of another live UAV at a log record) is reported, and it is not gamma.
* t_exit also counts broken-down aircraft as (moving) obstacles: the last instant a
  healthy UAV is within D_infl of a broken-down one (:func:`failed_contact_window`).
* e_pos statistics "during avoidance" are over every (healthy, alive UAV, record) pair
  with t in [t_enter, t_exit] (first/last instant any UAV is within D_infl of an
  obstacle), i.e. per-UAV errors, which is what the paper's "min 0 m" implies.
* k_u_swarm uses the centroid of a fixed set (healthy UAVs alive at T_end) so that the
  centroid does not jump when a UAV is lost.
* Every k_u is a curvature of a path (m^-1), like the paper's: k_u_traj of each aircraft's flown
  path, from its logged headings and positions (:func:`path_curvature`: heading change over distance
  flown between records; no division by a speed or a time step, so a lost or held report cannot make
  it large); k_u_cmd of the turn each command asks for *as the airframe can fly it* (the command
  clipped to the turn-rate limit w_lim(v), :func:`commanded_curvature`), with the share of samples
  where the law asked for more (``turn_cmd_saturated``); k_u_swarm of the smoothed centroid path.
  The maximum and the 99th percentile of each come from the same samples.
* Late groups (``launch_t``, a mission's ``join:``): before its launch an aircraft is not ``alive``
  in the log, so it counts nowhere; after it, every indicator counts it like the others, except the
  formation errors and T_o, which count a joining aircraft only from the first record at which it is
  within ``slot_tol`` of its slot ("in formation", :func:`in_formation`; its approach is not a formation
  error). ``e_pos_final_max`` counts every launched healthy aircraft; k_u_swarm's fixed set holds only
  aircraft flying from the start. :func:`joined_groups` reports each
  late group: when it reached its slots and how well it holds them at the end.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = [
    "Tolerances",
    "MetricInput",
    "Indicators",
    "survival_rate",
    "proximity_fractions",
    "final_speeds",
    "count_same_speed",
    "obstacle_contact_window",
    "failed_contact_window",
    "formation_errors",
    "convergence_time",
    "curvature_stats",
    "path_curvature",
    "commanded_curvature",
    "turn_rate_limit",
    "centroid_curvature",
    "planar_curvature",
    "mean_path_length",
    "reached_area_in_formation",
    "in_formation",
    "joined_groups",
    "improvement",
    "format_improvement",
    "table1_indicators",
    "HIGHER_IS_BETTER",
    "MIXED_BASES_NOTE",
]

HIGHER_IS_BETTER = {"N_u": True, "gamma": True, "T_o": False, "T_p": False, "P_u": False,
                    "k_u_traj": False, "k_u_traj_p99": False, "k_u_cmd": False, "k_u_cmd_p99": False,
                    "turn_cmd_saturated": False, "k_u_swarm": False}
"""Direction of each Table I indicator (True: larger is better)."""

MIXED_BASES_NOTE = (
    "The paper's Table I improvements use mixed bases (algorithm.md Part 3 item 27): N_u 6.8% = (360-337)/337 "
    "is relative to the baseline, gamma 3.0% = 3/100, T_p 53.6% = 8.2/15.3 and P_u 7.9% = 12/152 are relative "
    "to the proposed method, k_u 88.9% is not derivable from 12 and 34, and T_o 95% against NaN is undefined. "
    "The improvements here are always relative to the baseline."
)


@dataclass(frozen=True, kw_only=True)
class Tolerances:
    """Settings of the indicators (mirrors ``gcs.mission.schema.MetricConfig`` plus scenario c)."""

    window: float = 5.0
    """Final-speed averaging window W (s)."""
    tol_v: float = 0.01
    """Speed tolerance of N_u (m/s)."""
    tol_v_sweep: tuple[float, ...] = (0.005, 0.01, 0.02)
    """Tolerances of the N_u sensitivity report (m/s)."""
    e_tol: float = 0.15
    """Position-error tolerance of T_o (m)."""
    v_tol: float = 0.01
    """Speed-error tolerance of T_o (m/s)."""
    t_hold: float = 5.0
    """Hold window of T_o (s)."""
    t0_curv: float = 10.0
    """Curvature indicators ignore t < t0 (s)."""
    d_infl: float = 2.5
    """Obstacle influence distance for t_exit (m)."""
    sg_window: float = 2.0
    """Savitzky-Golay window of the centroid path for k_u_swarm (s)."""
    slot_tol: float = 0.75
    """"In formation" for reached-B: within this distance of the own slot (m); 0.75 m is half the
    1.5 m spacing, so the UAV is nearer its own slot than any other."""
    proximity_d: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5)
    """Distances (m) of the proximity report (not gamma, see :func:`proximity_fractions`)."""
    r_min: float = 0.5
    """The airframe's minimum turn radius (m): k_u_cmd clips a command to w_lim(v) = min(w_max, v / r_min,
    n_max / v) (the saturation of ``swarm.airframe.saturate_s``)."""
    w_max: float = 2.0
    """The airframe's maximum heading rate (rad/s), for the same limit."""
    n_max: float = 98.0665
    """The airframe's maximum lateral acceleration (m/s^2), for the same limit."""


@dataclass(frozen=True, kw_only=True)
class MetricInput:
    """Arrays of one run (shapes in the module docstring)."""

    t: np.ndarray
    pos: np.ndarray
    speed: np.ndarray
    n_psi: np.ndarray
    """[R, N] applied heading rate (rad/s)."""
    n_psi_cmd: np.ndarray
    """[R, N] commanded heading rate before saturation (rad/s)."""
    alive: np.ndarray
    failed: np.ndarray
    qr: np.ndarray
    pr: np.ndarray
    """[2] reference velocity p^r (m/s)."""
    slot: np.ndarray
    path: np.ndarray
    """[N] full-rate path length over [0, T_end] (m)."""
    alive_end: np.ndarray
    """[N] bool, never collided up to T_end."""
    obstacles: np.ndarray
    """[K, 3] circles (x, y, radius), m."""
    area_b: tuple[float, float, float, float]
    """Target area (x_min, x_max, y_min, y_max), m."""
    wall_time_s: float = math.nan
    """T_p: wall time of the main loop (s)."""
    k_traj_max_full: float = math.nan
    """Full-rate max of |n_psi|/v for t >= t0 (m^-1), if the engine measured it (not used by the indicators: the
    k_u come from the log records, max and percentiles from the same samples)."""
    k_cmd_max_full: float = math.nan
    """Full-rate max of |n_psi_cmd|/v for t >= t0 (m^-1), if measured (not used, as above)."""
    heading: np.ndarray | None = None
    """[R, N] heading phi (rad, from east); None: the vector N_u uses the window's net displacement."""
    launch_t: np.ndarray | None = None
    """[N] launch times (s; -inf: flying from the start) of a mission with late groups, else None."""


@dataclass(frozen=True, kw_only=True)
class Indicators:
    """Table I indicators and their variants (units in the field docstrings)."""

    n_uav: int
    gamma: float
    """Survival rate N_s / N_t."""
    n_survived: int
    N_u: int
    """UAVs with |v_fin - median| <= tol_v."""
    v_star: float
    """Median final speed (m/s)."""
    N_u_ref: int
    """Variant with v* = |p^r|."""
    N_u_vector: int
    """Variant ||p_fin - mean p_fin|| <= tol_v."""
    N_u_sweep: dict[str, int]
    """N_u for each tolerance of the sweep (keys are m/s as text)."""
    N_u_ref_sweep: dict[str, int]
    T_o: float
    """Convergence time after obstacle exit (s); NaN when not converged."""
    t_enter: float
    t_exit: float
    t_conv: float
    e_pos_avoid_max: float
    e_pos_avoid_min: float
    e_pos_avoid_mean: float
    e_pos_final_max: float
    """max_i ||q_i - q^r - o_i|| at the last record (m)."""
    e_vel_final_max: float
    T_p: float
    P_u: float
    """Mean path length of UAVs alive at T_end (m)."""
    P_u_healthy: float
    k_u_traj: float
    """Max curvature of the flown paths (m^-1), :func:`path_curvature` over the log records (NaN without headings)."""
    k_u_traj_p99: float
    """Its 99th percentile over the same (aircraft, record) samples."""
    k_u_cmd: float
    """Max curvature of the commanded turns as the airframe can fly them (m^-1), :func:`commanded_curvature`."""
    k_u_cmd_p99: float
    """Its 99th percentile over the same samples."""
    turn_cmd_saturated: float
    """Share of those samples whose turn command exceeded the airframe's limit (how often the law asks for
    more overload than the aircraft has)."""
    k_u_swarm: float
    """Max curvature of the smoothed centroid path (m^-1)."""
    healthy_survival: float
    """Fraction of never-failed UAVs that never collided."""
    reached_b: float
    """Fraction of healthy alive UAVs inside area B at T_end and within slot_tol of their slot."""
    reached_b_count: int
    healthy_goal_met: bool
    """Every healthy UAV survived and reached B in formation."""
    proximity: dict[str, float] = field(default_factory=dict)
    """Fraction of UAVs that came within d (m, keys as text) of another live UAV (log rate)."""

    def as_dict(self) -> dict[str, object]:
        """Plain-dict form (floats may be NaN; JSON writers must map them to null)."""
        return asdict(self)


# --- individual indicators ------------------------------------------------------------------


def survival_rate(alive_end: np.ndarray) -> float:
    """gamma = N_s / N_t (4.1) from the [N] never-collided mask; NaN for N = 0."""
    a = np.asarray(alive_end, dtype=bool)
    return float(a.mean()) if a.size else math.nan


def proximity_fractions(pos: np.ndarray, alive: np.ndarray, distances: tuple[float, ...]) -> dict[str, float]:
    """Fraction of UAVs that were ever closer than d to another live UAV at a log record.

    This is **not** gamma at another d_coll (see the module docstring): for d above the
    d_coll of the run it ignores that the close pairs would have been removed, below it
    the pairs already removed at d_coll cannot be followed further, and between records
    the closest approach is missed.

    Args:
        pos: [R, N, 2] positions (m).
        alive: [R, N] bool.
        distances: the distances d (m).

    Returns:
        {f"{d:g}": fraction}.
    """
    from swarm.neighbors import neighbor_lists_py

    if not distances:
        return {}
    r, n = alive.shape
    dmax = float(max(distances))
    dmin = np.full(n, np.inf)
    for k in range(r):
        act = np.asarray(alive[k], dtype=bool)
        if act.sum() < 2:
            continue
        p = np.asarray(pos[k], dtype=np.float64)
        ptr, idx = neighbor_lists_py(p, dmax, act)
        if idx.size == 0:
            continue
        owner = np.repeat(np.arange(n), np.diff(ptr))
        dist = np.linalg.norm(p[owner] - p[idx], axis=1)
        np.minimum.at(dmin, owner, dist)
    return {f"{d:g}": float(np.mean(dmin < d)) if n else math.nan for d in distances}


def final_speeds(t: np.ndarray, speed: np.ndarray, window: float) -> np.ndarray:
    """v_i_fin: mean of ``speed`` [R, N] over the records with t >= t[-1] - window; shape [N]."""
    sel = np.asarray(t) >= t[-1] - window - 1e-9
    return np.asarray(speed, dtype=float)[sel].mean(axis=0)


def count_same_speed(v_fin: np.ndarray, eligible: np.ndarray, tol: float, v_star: float | None = None
                     ) -> tuple[int, float]:
    """N_u (4.2): number of eligible UAVs with |v_fin - v*| <= tol.

    Args:
        v_fin: [N] final speeds (m/s).
        eligible: [N] bool (alive at T_end and healthy).
        tol: tolerance (m/s).
        v_star: reference speed; None = median of the eligible final speeds.

    Returns:
        (N_u, v*) -- (0, NaN) when nobody is eligible.
    """
    vf = np.asarray(v_fin, dtype=float)[np.asarray(eligible, dtype=bool)]
    if vf.size == 0:
        return 0, math.nan
    vs = float(np.median(vf)) if v_star is None else float(v_star)
    return int(np.sum(np.abs(vf - vs) <= tol + 1e-12)), vs


def obstacle_contact_window(t: np.ndarray, pos: np.ndarray, alive: np.ndarray, obstacles: np.ndarray,
                            d_infl: float) -> tuple[float, float]:
    """(t_enter, t_exit) of 4.3: first and last record time at which any alive UAV is within
    ``d_infl`` (m) of an obstacle surface. Returns (t[0], t[0]) when no UAV ever is (no
    obstacle phase: convergence is then measured from the start of the log).

    Args:
        t: [R] s; pos: [R, N, 2] m; alive: [R, N] bool; obstacles: [K, 3] (x, y, radius) m.
    """
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if obs.shape[0] == 0 or len(t) == 0:
        t0 = float(t[0]) if len(t) else math.nan
        return t0, t0
    near = np.zeros(len(t), dtype=bool)
    for cx, cy, rad in obs:
        gap = np.hypot(pos[..., 0] - cx, pos[..., 1] - cy) - rad
        near |= np.any((gap < d_infl) & alive, axis=1)
    if not near.any():
        return float(t[0]), float(t[0])
    hit = np.flatnonzero(near)
    return float(t[hit[0]]), float(t[hit[-1]])


def failed_contact_window(t: np.ndarray, pos: np.ndarray, alive: np.ndarray, failed: np.ndarray,
                          d_infl: float) -> tuple[float, float]:
    """(t_enter, t_exit) for broken-down aircraft as moving obstacles (scenario c): first and
    last record at which an alive healthy UAV is closer than ``d_infl`` (m, centre distance)
    to an alive broken-down one. (NaN, NaN) when that never happens.

    Args:
        t: [R] s; pos: [R, N, 2] m; alive, failed: [R, N] bool.
    """
    fl = np.asarray(failed, dtype=bool)
    al = np.asarray(alive, dtype=bool)
    healthy = ~fl.any(axis=0)
    cols_f = np.flatnonzero(fl.any(axis=0))
    cols_h = np.flatnonzero(healthy)
    if cols_f.size == 0 or cols_h.size == 0:
        return math.nan, math.nan
    near = np.zeros(len(t), dtype=bool)
    for k in np.flatnonzero((fl[:, cols_f] & al[:, cols_f]).any(axis=1)):
        pf = np.asarray(pos[k, cols_f[al[k, cols_f] & fl[k, cols_f]]], dtype=float)
        ph = np.asarray(pos[k, cols_h[al[k, cols_h]]], dtype=float)
        if pf.size and ph.size:
            d2 = ((ph[:, None, :] - pf[None, :, :]) ** 2).sum(axis=-1)
            near[k] = bool((d2 < d_infl * d_infl).any())
    if not near.any():
        return math.nan, math.nan
    hit = np.flatnonzero(near)
    return float(t[hit[0]]), float(t[hit[-1]])


def formation_errors(pos: np.ndarray, qr: np.ndarray, slot: np.ndarray, speed: np.ndarray, pr_norm: float,
                     mask: np.ndarray) -> dict[str, np.ndarray]:
    """Formation errors over time (4.3, Fig. 7b).

    Args:
        pos: [R, N, 2] m; qr: [R, 2] m; slot: [N, 2] m; speed: [R, N] m/s.
        pr_norm: |p^r| (m/s).
        mask: [R, N] bool, UAVs that count at each record (alive and healthy).

    Returns:
        dict of [R] arrays: "e_pos_max", "e_pos_mean", "e_pos_median" (m, of
        ||q_i - q^r - o_i||), "e_vel_max" (m/s, of ||p_i| - |p^r||), NaN where the mask is
        empty, and "e_pos" the [R, N] per-UAV error (NaN outside the mask).
    """
    m = np.asarray(mask, dtype=bool)
    err = np.linalg.norm(np.asarray(pos, dtype=float) - qr[:, None, :] - slot[None, :, :], axis=2)
    ev = np.abs(np.asarray(speed, dtype=float) - pr_norm)
    any_m = np.asarray(m.any(axis=1), dtype=bool)
    cnt = np.maximum(m.sum(axis=1), 1)
    e_max = np.where(any_m, np.where(m, err, -np.inf).max(axis=1), np.nan)
    v_max = np.where(any_m, np.where(m, ev, -np.inf).max(axis=1), np.nan)
    e_mean = np.where(any_m, np.where(m, err, 0.0).sum(axis=1) / cnt, np.nan)
    err = np.where(m, err, np.nan)
    med = np.full(any_m.shape[0], np.nan)
    if any_m.any():
        med[any_m] = np.nanmedian(err[any_m], axis=1)
    return {"e_pos": err, "e_pos_max": e_max, "e_pos_mean": e_mean, "e_pos_median": med, "e_vel_max": v_max}


def convergence_time(t: np.ndarray, e_pos: np.ndarray, e_vel: np.ndarray, t_exit: float, e_tol: float,
                     v_tol: float, t_hold: float) -> float:
    """t_conv of 4.3: the first record t >= t_exit such that e_pos <= e_tol and e_vel <= v_tol
    at every record in [t, t + t_hold]; the whole window must fit before t[-1].

    Args:
        t: [R] s; e_pos, e_vel: [R] max errors (m, m/s; NaN counts as not converged).

    Returns:
        t_conv (s), or NaN when no full hold window fits (the paper's "NaN").
    """
    t = np.asarray(t, dtype=float)
    ok = (np.asarray(e_pos) <= e_tol) & (np.asarray(e_vel) <= v_tol)
    bad = np.concatenate([[0], np.cumsum(~ok)])
    tol_t = 1e-6 * max(1.0, float(np.max(np.abs(t)))) if t.size else 0.0
    for k in np.flatnonzero((t >= t_exit - tol_t) & ok):
        end_t = t[k] + t_hold
        if end_t > t[-1] + tol_t:
            return math.nan
        e = int(np.searchsorted(t, end_t + tol_t, side="right"))
        if bad[e] - bad[k] == 0:
            return float(t[k])
    return math.nan


def curvature_stats(t: np.ndarray, rate: np.ndarray, speed: np.ndarray, mask: np.ndarray, t0: float,
                    q: float = 99.0) -> tuple[float, float]:
    """(max, q-th percentile) of |rate| / speed (m^-1) over masked UAVs and records with t >= t0.

    Args:
        t: [R] s; rate: [R, N] heading rate (rad/s); speed: [R, N] (m/s, > 0); mask: [R, N].

    Returns:
        (NaN, NaN) when nothing is selected.
    """
    sel = np.asarray(mask, dtype=bool) & (np.asarray(t)[:, None] >= t0)
    if not sel.any():
        return math.nan, math.nan
    k = np.abs(np.asarray(rate, dtype=float)[sel]) / np.maximum(np.asarray(speed, dtype=float)[sel], 1e-12)
    k = k[np.isfinite(k)]
    if k.size == 0:
        return math.nan, math.nan
    return float(k.max()), float(np.percentile(k, q))


def planar_curvature(d1: np.ndarray, d2: np.ndarray, v_floor: float = 1e-9) -> np.ndarray:
    """|c' x c''| / |c'|^3 for [M, 2] first and second derivatives (m^-1); NaN where |c'| < v_floor."""
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    sp = np.hypot(d1[:, 0], d1[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sp >= v_floor, cross / sp**3, np.nan)


def path_curvature(t: np.ndarray, pos: np.ndarray, heading: np.ndarray, mask: np.ndarray, t0: float,
                   q: float = 99.0, min_step: float = 1e-6) -> tuple[float, float]:
    """k_u_traj (4.6): (max, q-th percentile) of the curvature of every aircraft's flown path (m^-1).

    Between consecutive log records k-1 and k the curvature is the heading change over the distance flown,
    |wrap(phi_k - phi_(k-1))| / |q_k - q_(k-1)|: no speed and no time step in it, so a report that was lost
    (a double step: twice the turn over twice the distance) or repeated (a zero step, dropped when shorter
    than ``min_step`` m) cannot inflate it. In-process it is the distance-weighted mean of the flown
    |n_psi| / v over the record's integration steps (the chord instead of the arc adds under 0.2 % at
    the airframe's tightest turn), so it never exceeds 1 / R_min by more than that.

    Args:
        t: [R] s; pos: [R, N, 2] m; heading: [R, N] rad (the flown course: the model's phi in-process, the
            reported velocity's direction over MAVLink); mask: [R, N] bool (samples that count: healthy, alive;
            both records of a sample must be masked); t0: samples ending before t0 are ignored (s).

    Returns:
        (NaN, NaN) when no sample is selected.
    """
    p = np.asarray(pos, dtype=float)
    phi = np.asarray(heading, dtype=float)
    m = np.asarray(mask, dtype=bool)
    if p.shape[0] < 2:
        return math.nan, math.nan
    step = np.hypot(p[1:, :, 0] - p[:-1, :, 0], p[1:, :, 1] - p[:-1, :, 1])
    turn = np.abs(np.angle(np.exp(1j * (phi[1:] - phi[:-1]))))
    sel = m[1:] & m[:-1] & (np.asarray(t)[1:, None] >= t0) & (step >= min_step) & np.isfinite(turn)
    k = turn[sel] / step[sel]
    k = k[np.isfinite(k)]
    if k.size == 0:
        return math.nan, math.nan
    return float(k.max()), float(np.percentile(k, q))


def turn_rate_limit(v: np.ndarray, tol: Tolerances) -> np.ndarray:
    """w_lim(v) = min(w_max, v / r_min, n_max / v) (rad/s) for speeds ``v`` (m/s > 0)."""
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.minimum(np.minimum(tol.w_max, v / tol.r_min), tol.n_max / v)


def commanded_curvature(t: np.ndarray, rate_cmd: np.ndarray, speed: np.ndarray, mask: np.ndarray, t0: float,
                        tol: Tolerances, q: float = 99.0) -> tuple[float, float, float]:
    """k_u_cmd (4.6): (max, q-th percentile, saturated share) of the curvature of the commanded turns as the
    airframe can fly them: min(|n_psi_cmd|, w_lim(v)) / v (m^-1, at most 1 / r_min), over masked samples with
    t >= t0; the share is of the samples with |n_psi_cmd| > w_lim(v).

    The command before the limit is not a path's curvature: the law's barrier terms ask for 1e8 rad/s at
    single steps, which no aircraft flies, and its maximum measured those spikes, not the flight.

    Returns:
        (NaN, NaN, NaN) when nothing is selected (e.g. a MAVLink run: the commands are not observed).
    """
    sel = np.asarray(mask, dtype=bool) & (np.asarray(t)[:, None] >= t0)
    r = np.abs(np.asarray(rate_cmd, dtype=float)[sel])
    v = np.asarray(speed, dtype=float)[sel]
    ok = np.isfinite(r) & np.isfinite(v) & (v > 0)
    r, v = r[ok], v[ok]
    if r.size == 0:
        return math.nan, math.nan, math.nan
    lim = turn_rate_limit(v, tol)
    k = np.minimum(r, lim) / v
    return float(k.max()), float(np.percentile(k, q)), float(np.count_nonzero(r > lim * (1 + 1e-9)) / r.size)


def centroid_curvature(t: np.ndarray, pos: np.ndarray, members: np.ndarray, t0: float, window_s: float = 2.0,
                       polyorder: int = 3) -> float:
    """k_u_swarm (4.6): max curvature (m^-1) of the Savitzky-Golay smoothed centroid path.

    Args:
        t: [R] uniformly spaced times (s).
        pos: [R, N, 2] positions (m).
        members: [N] bool, the fixed set whose centroid is taken (healthy UAVs alive at T_end).
        t0: ignore t < t0 (s).
        window_s: smoothing window (s), rounded to an odd number of records.
        polyorder: polynomial order of the filter.

    Returns:
        The maximum over t >= t0, excluding the half-window at either end of the log (where
        the filter extrapolates), or NaN (empty set, too few records for the window, or a record without
        the position of a member: a MAVLink run whose frames were never closed).
    """
    m = np.asarray(members, dtype=bool)
    if not m.any() or len(t) < 3:
        return math.nan
    dt = float(np.median(np.diff(t)))
    c = np.asarray(pos, dtype=float)[:, m, :].mean(axis=1)
    wl = max(polyorder + 2, int(round(window_s / dt)))
    if wl % 2 == 0:
        wl += 1
    if wl > len(t) or not np.isfinite(c).all():
        return math.nan
    d1 = _savgol_interior(c, wl, polyorder, 1, dt)
    d2 = _savgol_interior(c, wl, polyorder, 2, dt)
    half = wl // 2
    keep = (np.asarray(t) >= t0)[half:len(t) - half]  # the filter's edge values would be extrapolations: left out
    kap = planar_curvature(d1, d2)[keep]
    kap = kap[np.isfinite(kap)]
    return float(kap.max()) if kap.size else math.nan


def _savgol_interior(x: np.ndarray, window: int, polyorder: int, deriv: int, delta: float) -> np.ndarray:
    """The Savitzky-Golay filter's ``deriv``-th derivative of ``x`` [R, D] along axis 0 (records ``delta`` s apart),
    on the [R - window + 1, D] records whose whole window lies inside (records ``window // 2`` ..
    ``R - 1 - window // 2``): at each, the derivative at its centre of the least-squares polynomial of degree
    ``polyorder`` through the ``window`` (odd) records around it. The same coefficients as
    ``scipy.signal.savgol_coeffs`` (without importing scipy.signal, which cost each ground station 0.7 s)."""
    half = window // 2
    offsets = np.arange(-half, half + 1, dtype=float)
    vander = offsets ** np.arange(polyorder + 1).reshape(-1, 1)  # [P + 1, W]
    rhs = np.zeros(polyorder + 1)
    rhs[deriv] = math.factorial(deriv) / delta ** deriv
    coeffs = np.linalg.lstsq(vander, rhs, rcond=None)[0]  # [W]: weight of the record at each offset
    x = np.asarray(x, dtype=float)
    windows = np.lib.stride_tricks.sliding_window_view(x, window, axis=0)  # [R - W + 1, D, W]
    return windows @ coeffs


def mean_path_length(path: np.ndarray, members: np.ndarray) -> float:
    """P_u (4.5): mean of the [N] path lengths (m) over ``members``; NaN when empty."""
    m = np.asarray(members, dtype=bool)
    return float(np.asarray(path, dtype=float)[m].mean()) if m.any() else math.nan


def reached_area_in_formation(pos_end: np.ndarray, qr_end: np.ndarray, slot: np.ndarray, members: np.ndarray,
                              area: tuple[float, float, float, float], slot_tol: float) -> tuple[int, float]:
    """UAVs of ``members`` inside ``area`` at the end and within ``slot_tol`` of their slot.

    Args:
        pos_end: [N, 2] final positions (m); qr_end: [2] final q^r (m); slot: [N, 2] (m).
        members: [N] bool (healthy and alive).
        area: (x_min, x_max, y_min, y_max) m.
        slot_tol: m.

    Returns:
        (count, count / |members|) -- fraction NaN when members is empty.
    """
    m = np.asarray(members, dtype=bool)
    p = np.asarray(pos_end, dtype=float)
    x0, x1, y0, y1 = area
    inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
    near = np.linalg.norm(p - np.asarray(qr_end)[None, :] - slot, axis=1) <= slot_tol
    cnt = int(np.sum(m & inside & near))
    return cnt, (cnt / int(m.sum()) if m.any() else math.nan)


def _slot_errors(pos: np.ndarray, qr: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """[R, N] ||q_i - q^r - o_i|| (m)."""
    return np.linalg.norm(np.asarray(pos, dtype=float) - qr[:, None, :] - slot[None, :, :], axis=2)


def in_formation(t: np.ndarray, pos: np.ndarray, qr: np.ndarray, slot: np.ndarray, launch_t: np.ndarray,
                 slot_tol: float) -> np.ndarray:
    """[R, N] bool: aircraft that count in the formation indicators at each record.

    An aircraft flying from the start (``launch_t`` -inf) always counts; a late one from the first record at
    or after its launch at which it is within ``slot_tol`` (m) of its slot o_i (it has flown in), to the end.

    Args:
        t: [R] s; pos: [R, N, 2] m; qr: [R, 2] m; slot: [N, 2] m; launch_t: [N] s.
    """
    lt = np.asarray(launch_t, dtype=float)
    out = np.ones((len(t), lt.shape[0]), dtype=bool)
    late = np.flatnonzero(np.isfinite(lt))
    if late.size == 0:
        return out
    err = _slot_errors(np.asarray(pos)[:, late], qr, np.asarray(slot)[late])
    near = (err <= slot_tol) & (np.asarray(t)[:, None] >= lt[late][None, :] - 1e-9)
    out[:, late] = np.cumsum(near, axis=0) > 0
    return out


def joined_groups(t: np.ndarray, pos: np.ndarray, qr: np.ndarray, slot: np.ndarray, alive: np.ndarray,
                  group: np.ndarray, launch_t: np.ndarray, slot_tol: float) -> list[dict[str, float | int]]:
    """Per late group (a mission's ``join:``): how it flew into the formation.

    Args:
        t: [R] s; pos: [R, N, 2] m; qr: [R, 2] m; slot: [N, 2] m; alive: [R, N] bool; group: [N];
            launch_t: [N] s (-inf for aircraft flying from the start); slot_tol: m.

    Returns:
        One dict per late group, by group id: ``group``, ``size``, ``t_launch`` (s), ``time_to_slots`` (s from
        the launch to the first record at which every alive member is within ``slot_tol`` of its slot; NaN:
        never), ``alive_end`` (members alive at the last record), ``e_pos_final_mean`` / ``e_pos_final_max``
        (m, over those) and ``in_formation_end`` (of those, within ``slot_tol``).
    """
    lt = np.asarray(launch_t, dtype=float)
    grp = np.asarray(group)
    out: list[dict[str, float | int]] = []
    tt = np.asarray(t, dtype=float)
    for g in sorted({int(x) for x in grp[np.isfinite(lt)]}):
        idx = np.flatnonzero(grp == g)
        tl = float(lt[idx].min())
        err = _slot_errors(np.asarray(pos)[:, idx], qr, np.asarray(slot)[idx])
        live = np.asarray(alive, dtype=bool)[:, idx]
        ok = (tt >= tl - 1e-9) & live.any(axis=1) & np.all(~live | (err <= slot_tol), axis=1)
        hit = np.flatnonzero(ok)
        e_end = err[-1][live[-1]] if len(tt) else np.zeros(0)
        out.append({"group": g, "size": int(idx.size), "t_launch": tl,
                    "time_to_slots": float(tt[hit[0]] - tl) if hit.size else math.nan,
                    "alive_end": int(live[-1].sum()) if len(tt) else 0,
                    "e_pos_final_mean": float(e_end.mean()) if e_end.size else math.nan,
                    "e_pos_final_max": float(e_end.max()) if e_end.size else math.nan,
                    "in_formation_end": int(np.sum(e_end <= slot_tol))})
    return out


def improvement(proposed: float, baseline: float, higher_is_better: bool) -> float:
    """Improvement of 4.7, always relative to the baseline.

    Lower-is-better: (b - p) / b; higher-is-better: (p - b) / b. NaN when either value is
    NaN or the baseline is 0.
    """
    p, b = float(proposed), float(baseline)
    if not (math.isfinite(p) and math.isfinite(b)) or b == 0.0:
        return math.nan
    return (p - b) / b if higher_is_better else (b - p) / b


def format_improvement(value: float, digits: int = 1) -> str:
    """Percent text of an :func:`improvement` value, "n/a" for NaN."""
    return "n/a" if not math.isfinite(value) else f"{100.0 * value:.{digits}f}%"


# --- all together ---------------------------------------------------------------------------


def table1_indicators(d: MetricInput, tol: Tolerances) -> Indicators:
    """Every indicator of Part 4 for one run.

    Args:
        d: the run's arrays.
        tol: settings.

    Returns:
        :class:`Indicators`.

    Raises:
        ValueError: on inconsistent shapes or an empty log.
    """
    r, n = d.speed.shape
    if r == 0:
        raise ValueError("empty log: no records")
    if d.pos.shape != (r, n, 2) or d.alive.shape != (r, n) or d.failed.shape != (r, n) or d.qr.shape != (r, 2):
        raise ValueError(f"inconsistent log shapes: pos {d.pos.shape}, speed {d.speed.shape}, alive {d.alive.shape}, "
                         f"failed {d.failed.shape}, qr {d.qr.shape}")
    if d.slot.shape != (n, 2) or d.path.shape != (n,) or d.alive_end.shape != (n,):
        raise ValueError(f"per-UAV arrays must have N={n} rows: slot {d.slot.shape}, path {d.path.shape}, "
                         f"alive_end {d.alive_end.shape}")
    alive = np.asarray(d.alive, dtype=bool)
    healthy = np.asarray(~np.asarray(d.failed, dtype=bool).any(axis=0), dtype=bool)
    alive_end = np.asarray(d.alive_end, dtype=bool)
    elig = alive_end & healthy
    pr_norm = float(np.hypot(*d.pr))

    # N_u
    v_fin = final_speeds(d.t, d.speed, tol.window)
    n_u, v_star = count_same_speed(v_fin, elig, tol.tol_v)
    n_u_ref, _ = count_same_speed(v_fin, elig, tol.tol_v, pr_norm)
    sweep = {f"{x:g}": count_same_speed(v_fin, elig, x)[0] for x in tol.tol_v_sweep}
    sweep_ref = {f"{x:g}": count_same_speed(v_fin, elig, x, pr_norm)[0] for x in tol.tol_v_sweep}
    sel = np.asarray(d.t >= d.t[-1] - tol.window - 1e-9, dtype=bool)
    if d.heading is not None:
        sp = np.asarray(d.speed, dtype=float)[sel]
        ph = np.asarray(d.heading, dtype=float)[sel]
        p_fin_all = np.stack([(sp * np.cos(ph)).mean(axis=0), (sp * np.sin(ph)).mean(axis=0)], axis=-1)
    else:
        k0, k1 = int(np.flatnonzero(sel)[0]), r - 1
        span = float(d.t[k1] - d.t[k0]) or math.nan
        p_fin_all = (np.asarray(d.pos[k1], dtype=float) - np.asarray(d.pos[k0], dtype=float)) / span
    if elig.any():
        p_fin = p_fin_all[elig]
        n_u_vec = int(np.sum(np.linalg.norm(p_fin - p_fin.mean(axis=0), axis=1) <= tol.tol_v + 1e-12))
    else:
        n_u_vec = 0

    # T_o and formation errors (late aircraft from when they are in formation)
    mask = alive & healthy[None, :]
    fmask = mask
    if d.launch_t is not None:
        fmask = mask & in_formation(d.t, d.pos, d.qr, d.slot, d.launch_t, tol.slot_tol)
    fe = formation_errors(d.pos, d.qr, d.slot, d.speed, pr_norm, fmask)
    e_final_max = float(fe["e_pos_max"][-1])
    if d.launch_t is not None:  # every launched healthy aircraft at the end, in formation or not
        e_final_max = float(formation_errors(d.pos[-1:], d.qr[-1:], d.slot, d.speed[-1:], pr_norm,
                                             mask[-1:])["e_pos_max"][0])
    t_enter, t_exit = obstacle_contact_window(d.t, d.pos, alive, d.obstacles, tol.d_infl)
    has_obs = np.asarray(d.obstacles).reshape(-1, 3).shape[0] > 0 and t_exit > t_enter
    f_enter, f_exit = failed_contact_window(d.t, d.pos, alive, d.failed, tol.d_infl)
    if math.isfinite(f_exit):
        t_enter = min(t_enter, f_enter) if has_obs else f_enter
        t_exit = max(t_exit, f_exit)
        has_obs = True
    t_conv = convergence_time(d.t, fe["e_pos_max"], fe["e_vel_max"], t_exit, tol.e_tol, tol.v_tol, tol.t_hold)
    t_o = t_conv - t_exit if math.isfinite(t_conv) else math.nan
    if has_obs:
        win = (d.t >= t_enter) & (d.t <= t_exit)
        e_win = fe["e_pos"][win]
        e_win = e_win[np.isfinite(e_win)]
    else:
        e_win = np.zeros(0)
    e_stats = (float(e_win.max()), float(e_win.min()), float(e_win.mean())) if e_win.size else (math.nan,) * 3

    # curvature
    heading = d.heading if d.heading is not None else np.full(np.shape(d.speed), np.nan)
    kt_max, kt_p99 = path_curvature(d.t, d.pos, heading, mask, tol.t0_curv)
    kc_max, kc_p99, kc_sat = commanded_curvature(d.t, d.n_psi_cmd, d.speed, mask, tol.t0_curv, tol)
    # the centroid of a fixed set: aircraft flying the whole run (not late groups, which appear later)
    cset = elig if d.launch_t is None else elig & ~np.isfinite(np.asarray(d.launch_t, dtype=float))
    k_swarm = centroid_curvature(d.t, d.pos, cset, tol.t0_curv, tol.sg_window)

    # scenario c
    n_healthy = int(healthy.sum())
    healthy_surv = float(np.sum(healthy & alive_end) / n_healthy) if n_healthy else math.nan
    reach_cnt, reach_frac = reached_area_in_formation(d.pos[-1], d.qr[-1], d.slot, elig, d.area_b, tol.slot_tol)

    return Indicators(
        n_uav=int(n), gamma=survival_rate(alive_end), n_survived=int(alive_end.sum()),
        N_u=n_u, v_star=v_star, N_u_ref=n_u_ref, N_u_vector=n_u_vec, N_u_sweep=sweep, N_u_ref_sweep=sweep_ref,
        T_o=t_o, t_enter=t_enter, t_exit=t_exit, t_conv=t_conv,
        e_pos_avoid_max=e_stats[0], e_pos_avoid_min=e_stats[1], e_pos_avoid_mean=e_stats[2],
        e_pos_final_max=e_final_max, e_vel_final_max=float(fe["e_vel_max"][-1]),
        T_p=float(d.wall_time_s),
        P_u=mean_path_length(d.path, alive_end), P_u_healthy=mean_path_length(d.path, elig),
        k_u_traj=kt_max, k_u_traj_p99=kt_p99, k_u_cmd=kc_max, k_u_cmd_p99=kc_p99, turn_cmd_saturated=kc_sat,
        k_u_swarm=k_swarm,
        healthy_survival=healthy_surv, reached_b=reach_frac, reached_b_count=reach_cnt,
        healthy_goal_met=bool(n_healthy > 0 and healthy_surv == 1.0 and reach_cnt == n_healthy),
        proximity=proximity_fractions(d.pos, alive, tol.proximity_d),
    )
