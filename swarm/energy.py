"""Energy function (51) for logs and plots, C-free (``algorithm.md`` 2.8).

Definitions (sigma-norm distances ``s``, see :mod:`swarm.kernels`)::

    Phi_alpha(s; d) = integral_{d_s}^{s} rho_eta(x / r_alpha_s) w1(x; d_s) dx
    Phi_o(s)        = (s - r_o_s)^2 / (2 r_o_s s^2)  for s <= r_o_s, else 0
    J_alpha(t) = sum_i sum_{j in N^alpha_i} 0.5 Phi_alpha(s_ij; d_ij)     (ordered pairs)
    J_o(t)     = sum_i sum_{nu in N^o_i(t)} Phi_o(s_inu)
    J_r(t)     = sum_i 0.5 ||qhat_i||_s^2,     qhat_i = q_i - q^r - o_i
    K(t)       = sum_i 0.5 ||p_i - p^r||^2
    L(t)       = J_alpha + J_o + J_r + K

Sums run over alive UAVs that are not broken down at that record. N^o_i holds the UAVs of
other groups (broken-down ones included) and the closest surface points of the obstacle
circles within r_o (Euclidean). The C-weighted variants ``sum 0.5 C1_i Phi_alpha`` and
``sum C2_i Phi_o`` are returned too when C1/C2 are given (NaN for the baseline, which has
no C).

Theory of operation: Phi_alpha has no closed form outside the rho = 1 region (and none at
all for the literal/hybrid w1), so :func:`phi_alpha_table` integrates rho * w1 once per
distinct desired distance on a fine grid (cumulative trapezoid) and every evaluation is an
interpolation. L is not guaranteed to decrease (C1, C2 vary, obstacles move, the velocity
saturates): it is a diagnostic, never a test assertion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.kernels import sigma_norm_vec, w1_mode_code
from swarm.params import LawParams, sigma_norm_scalar
from swarm.structure import MemberLists
from swarm.ufuncs import bump, w1

__all__ = [
    "PhiAlphaTable",
    "EnergySeries",
    "phi_alpha_table",
    "phi_o",
    "w2",
    "pair_list",
    "energy_terms",
    "energy_series",
]


@dataclass(frozen=True)
class PhiAlphaTable:
    """Cumulative integrals of rho_eta(x / r_alpha_s) w1(x; d_s) on a grid.

    Attributes:
        d_s: [D] distinct desired sigma-distances.
        grid: [M] sigma-distance grid from 0 to r_alpha_s.
        cum: [D, M] integral from 0 to grid[m] for each d_s.
        at_d: [D] the integral from 0 to d_s (so Phi(s) = F(s) - F(d_s)).
    """

    d_s: np.ndarray
    grid: np.ndarray
    cum: np.ndarray
    at_d: np.ndarray

    def index_of(self, d_s: np.ndarray) -> np.ndarray:
        """Row of each value of ``d_s`` [E] in the table (nearest distinct value)."""
        d = np.asarray(d_s, dtype=float)
        pos = np.clip(np.searchsorted(self.d_s, d), 0, self.d_s.size - 1)
        lower = np.clip(pos - 1, 0, self.d_s.size - 1)
        use_lower = np.abs(self.d_s[lower] - d) < np.abs(self.d_s[pos] - d)
        return np.where(use_lower, lower, pos)

    def evaluate(self, s: np.ndarray, row: np.ndarray) -> np.ndarray:
        """Phi_alpha(s; d_s[row]) for matching arrays ``s`` and ``row`` (any shape)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.grid[-1])
        row = np.broadcast_to(np.asarray(row), s.shape)
        out = np.empty(s.shape)
        for r in np.unique(row):
            sel = row == r
            out[sel] = np.interp(s[sel], self.grid, self.cum[r]) - self.at_d[r]
        return out


@dataclass(frozen=True)
class EnergySeries:
    """Energy terms at the sampled records; every array has shape [M] (dimensionless units
    of the potentials: m^2/s^2-like for K, sigma-norm units for the rest)."""

    t: np.ndarray
    j_alpha: np.ndarray
    j_o: np.ndarray
    j_r: np.ndarray
    k: np.ndarray
    j_alpha_c: np.ndarray
    j_o_c: np.ndarray

    @property
    def l(self) -> np.ndarray:  # noqa: E743
        """L = J_alpha + J_o + J_r + K."""
        return self.j_alpha + self.j_o + self.j_r + self.k


def phi_alpha_table(d_s: np.ndarray, r_alpha_s: float, eta: float, w1_mode: str, kappa: float,
                    n_grid: int = 20001) -> PhiAlphaTable:
    """Build the cumulative Phi_alpha table.

    Args:
        d_s: desired sigma-distances (any shape; duplicates are merged).
        r_alpha_s: sigma-norm of r_alpha (rho vanishes beyond it).
        eta: bump parameter of rho_eta.
        w1_mode: "hybrid", "plus" or "literal".
        kappa: clamp of the literal w1 denominator.
        n_grid: grid points on [0, r_alpha_s].

    Returns:
        :class:`PhiAlphaTable`.

    Raises:
        ValueError: for a non-positive r_alpha_s, d_s outside [0, r_alpha_s] or an unknown mode.
    """
    if not r_alpha_s > 0:
        raise ValueError(f"r_alpha_s must be positive, got {r_alpha_s}")
    ds = np.unique(np.asarray(d_s, dtype=float).ravel())
    if ds.size == 0:
        ds = np.zeros(1)
    if ds.min() < 0 or ds.max() > r_alpha_s:
        raise ValueError(f"desired distances must lie in [0, r_alpha_s={r_alpha_s}], got {ds.min()}..{ds.max()}")
    mode = w1_mode_code(w1_mode)
    grid = np.linspace(0.0, r_alpha_s, int(n_grid))
    rho = bump(grid / r_alpha_s, eta)
    cum = np.empty((ds.size, grid.size))
    at_d = np.empty(ds.size)
    for r, d in enumerate(ds):
        f = rho * w1(grid, d, mode, kappa)
        cum[r, 0] = 0.0  # the trapezoid rule's running integral (as scipy's cumulative_trapezoid, initial 0;
        cum[r, 1:] = np.cumsum(np.diff(grid) * (f[1:] + f[:-1]) / 2.0)  # its 0.9 s import is not worth it)
        at_d[r] = np.interp(d, grid, cum[r])
    return PhiAlphaTable(d_s=ds, grid=grid, cum=cum, at_d=at_d)


def phi_o(s: np.ndarray, r_o_s: float) -> np.ndarray:
    """Closed-form obstacle potential per unit C2: (s - r)^2 / (2 r s^2) for 0 < s <= r, else 0."""
    s = np.asarray(s, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = (s - r_o_s) ** 2 / (2.0 * r_o_s * s * s)
    return np.where(s <= r_o_s, v, 0.0)


def w2(x: np.ndarray, r_o_s: float) -> np.ndarray:
    """Obstacle action w2(x) = (x - r_o_s) / x^3 of (30) (its integral from r_o_s is Phi_o)."""
    x = np.asarray(x, dtype=float)
    return (x - r_o_s) / x**3


def pair_list(members: MemberLists, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ordered in-group potential pairs (i [E], j [E], d_s [E]) from CSR member lists
    (only entries with ``pot`` = 1); d_s is the sigma-norm of the pair's desired distance."""
    n = members.ptr.shape[0] - 1
    owner = np.repeat(np.arange(n), np.diff(members.ptr))
    sel = members.pot > 0.5
    d_s = np.array([sigma_norm_scalar(float(x), eps) for x in members.d[sel]])
    return owner[sel], members.idx[sel].astype(np.int64), d_s


def energy_terms(pos: np.ndarray, vel: np.ndarray, qr: np.ndarray, pr: np.ndarray, counted: np.ndarray,
                 alive: np.ndarray, group: np.ndarray, slot: np.ndarray,
                 pairs: tuple[np.ndarray, np.ndarray, np.ndarray], table: PhiAlphaTable,
                 obstacles: np.ndarray, law: LawParams, c1: np.ndarray | None = None,
                 c2: np.ndarray | None = None) -> tuple[float, float, float, float, float, float]:
    """Energy terms of one record.

    Args:
        pos, vel: [N, 2] positions (m) and velocities (m/s).
        qr, pr: [2] reference point (m) and velocity (m/s).
        counted: [N] bool, the UAVs summed over (alive, not broken down).
        alive: [N] bool, every aircraft that exists as an obstacle (broken-down ones included).
        group: [N] group ids; slot: [N, 2] slot offsets (m).
        pairs: from :func:`pair_list`; table: from :func:`phi_alpha_table`.
        obstacles: [K, 3] circles (x, y, radius), m.
        law: eps, r_o and s_floor are used.
        c1, c2: optional [N] gains for the weighted variants.

    Returns:
        (J_alpha, J_o, J_r, K, J_alpha_c, J_o_c); the weighted ones NaN without c1/c2.
    """
    from swarm.neighbors import neighbor_lists_py

    eps = law.eps
    r_o_s = law.r_o_s
    counted = np.asarray(counted, dtype=bool)
    pi, pj, pds = pairs
    sel = counted[pi] & counted[pj]
    s_ij = sigma_norm_vec(pos[pi[sel]] - pos[pj[sel]], eps)
    phi_a = 0.5 * table.evaluate(s_ij, table.index_of(pds[sel]))
    j_alpha = float(phi_a.sum())
    j_alpha_c = float(np.sum(c1[pi[sel]] * phi_a)) if c1 is not None else math.nan

    po = np.zeros(pos.shape[0])
    ptr, idx = neighbor_lists_py(pos, law.r_o, np.asarray(alive, dtype=bool))
    if idx.size:
        own = np.repeat(np.arange(pos.shape[0]), np.diff(ptr))
        keep = counted[own] & (group[own] != group[idx])
        own, oth = own[keep], idx[keep]
        s = np.maximum(sigma_norm_vec(pos[own] - pos[oth], eps), law.s_floor)
        np.add.at(po, own, phi_o(s, r_o_s))
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    for cx, cy, rad in obs:
        gap = np.hypot(pos[:, 0] - cx, pos[:, 1] - cy) - rad
        near = counted & (gap < law.r_o)
        if near.any():
            g = np.maximum(gap[near], 0.0)
            s = np.maximum((np.sqrt(1.0 + eps * g * g) - 1.0) / eps, law.s_floor)
            po[near] += phi_o(s, r_o_s)
    j_o = float(po[counted].sum())
    j_o_c = float(np.sum(c2[counted] * po[counted])) if c2 is not None else math.nan

    qhat = pos[counted] - qr[None, :] - slot[counted]
    s_r = sigma_norm_vec(qhat, eps)
    j_r = float(0.5 * np.sum(s_r * s_r))
    k = float(0.5 * np.sum((vel[counted] - pr[None, :]) ** 2))
    return j_alpha, j_o, j_r, k, j_alpha_c, j_o_c


def energy_series(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, qr: np.ndarray, pr: np.ndarray,
                  alive: np.ndarray, failed: np.ndarray, group: np.ndarray, slot: np.ndarray,
                  members: MemberLists, obstacles: np.ndarray, law: LawParams, every_s: float = 1.0,
                  c1: np.ndarray | None = None, c2: np.ndarray | None = None) -> EnergySeries:
    """Energy (51) over a log, evaluated every ``every_s`` seconds (and at the last record).

    Args:
        t: [R] log times (s).
        pos, vel: [R, N, 2] positions (m), velocities (m/s).
        qr: [R, 2] reference point (m); pr: [2] reference velocity (m/s).
        alive, failed: [R, N] bool.
        group: [N]; slot: [N, 2] (m); members: in-group lists of the law.
        obstacles: [K, 3] circles (m).
        law: law parameters (eps, eta, r_alpha, r_o, w1_mode, kappa, s_floor).
        every_s: sampling period (s).
        c1, c2: optional [R, N] logged gains (NaN entries propagate).

    Returns:
        :class:`EnergySeries` with M sampled records.
    """
    r = len(t)
    if r == 0:
        z = np.zeros(0)
        return EnergySeries(t=z, j_alpha=z, j_o=z, j_r=z, k=z, j_alpha_c=z, j_o_c=z)
    dt = float(np.median(np.diff(t))) if r > 1 else every_s
    step = max(1, int(round(every_s / dt)))
    rows = np.unique(np.append(np.arange(0, r, step), r - 1))
    pairs = pair_list(members, law.eps)
    table = phi_alpha_table(pairs[2], law.r_alpha_s, law.eta, law.w1_mode, law.kappa)
    out = np.empty((rows.size, 6))
    pr_a = np.asarray(pr, dtype=float)
    for m, k in enumerate(rows):
        al = np.asarray(alive[k], dtype=bool)
        counted = al & ~np.asarray(failed[k], dtype=bool)
        out[m] = energy_terms(np.asarray(pos[k], dtype=np.float64), np.asarray(vel[k], dtype=np.float64),
                              np.asarray(qr[k], dtype=float), pr_a, counted, al, group, slot, pairs, table,
                              obstacles, law, None if c1 is None else np.asarray(c1[k], dtype=float),
                              None if c2 is None else np.asarray(c2[k], dtype=float))
    return EnergySeries(t=np.asarray(t)[rows], j_alpha=out[:, 0], j_o=out[:, 1], j_r=out[:, 2], k=out[:, 3],
                        j_alpha_c=out[:, 4], j_o_c=out[:, 5])
