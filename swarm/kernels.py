"""Elementwise kernels of the paper: sigma-norm, bump, w1, potentials and gradients.

Theory of operation: every formula is written once as a scalar Python function
(``_name``). Two compiled forms are made from it lazily (nothing compiles at import):

* ``name_s`` -- a numba ``njit`` scalar function, called from the fused step kernels
  in :mod:`swarm.law` and :mod:`swarm.olfati`;
* ``name`` -- a numba ``vectorize`` ufunc with numpy broadcasting, for tests, energy
  logs and plotting, in :mod:`swarm.ufuncs` (making the ten ufuncs took 0.1 s of every
  process that imports this module, the controllers among them, which never call them).

So the compiled step and the reference/test path run the same source. Distances are
Euclidean metres unless called ``s`` (a sigma-norm value, also in metres-ish units of
``(sqrt(1 + eps z^2) - 1) / eps``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "W1_HYBRID",
    "W1_PLUS",
    "W1_LITERAL",
    "w1_mode_code",
    "sigma_norm_vec",
    "sigma_grad",
    "psi_r",
    "psi_r_grad",
]

W1_HYBRID = 0
W1_PLUS = 1
W1_LITERAL = 2
_W1_CODES = {"hybrid": W1_HYBRID, "plus": W1_PLUS, "literal": W1_LITERAL}


def w1_mode_code(mode: str) -> int:
    """Integer code of a w1 mode name ("hybrid", "plus", "literal") for the kernels."""
    try:
        return _W1_CODES[mode]
    except KeyError:
        raise ValueError(f"unknown w1 mode {mode!r}; expected one of {sorted(_W1_CODES)}") from None


# --- scalar sources -------------------------------------------------------------------------


def _sigma_norm(z: float, eps: float) -> float:
    """||z||_s for a Euclidean length z >= 0 (O1 / eq 22)."""
    return (math.sqrt(1.0 + eps * z * z) - 1.0) / eps


def _sigma_norm_inverse(s: float, eps: float) -> float:
    """Euclidean length z with ||z||_s = s."""
    t = eps * s + 1.0
    return math.sqrt((t * t - 1.0) / eps)


def _sigma_grad_scale(z: float, eps: float) -> float:
    """Factor g with sigma_eps(z_vec) = g * z_vec, for ||z_vec|| = z: 1/sqrt(1 + eps z^2)."""
    return 1.0 / math.sqrt(1.0 + eps * z * z)


def _bump(z: float, h: float) -> float:
    """Bump rho_h(z) (O4 / eq 28): 1 on [0, h), cosine fall-off on [h, 1], 0 elsewhere."""
    if z < 0.0:
        return 0.0
    if z < h:
        return 1.0
    if z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


def _w1(s: float, d_s: float, mode: int, kappa: float) -> float:
    """Neighbour action w1(s) of eq (27) with the resolutions of 2.6 and Part 6.

    mode 0 "hybrid": literal barrier for s < d_s, sigma_1 above; 1 "plus": sigma_1(s - d_s);
    2 "literal": (s - d_s)/sqrt(max(1 - (s - d_s)^2, kappa^2)).
    """
    x = s - d_s
    if mode == 1 or (mode == 0 and x >= 0.0):
        return x / math.sqrt(1.0 + x * x)
    den = 1.0 - x * x
    k2 = kappa * kappa
    if den < k2:
        den = k2
    return x / math.sqrt(den)


def _psi_o(s: float, r_o_s: float) -> float:
    """Obstacle potential per unit C2 (closed form of (29)-(33)): (s - r)^2 / (2 r s^2) for s <= r."""
    if s >= r_o_s:
        return 0.0
    return (s - r_o_s) * (s - r_o_s) / (2.0 * r_o_s * s * s)


def _psi_o_grad_scale(s: float, r_o_s: float) -> float:
    """d psi_o / d s per unit C2: (s - r_o_s)/s^3 for s < r_o_s, else 0 (negative = repulsive)."""
    if s >= r_o_s:
        return 0.0
    return (s - r_o_s) / (s * s * s)


def _psi_alpha_unit(s: float, d_s: float) -> float:
    """Closed form of psi_alpha / C1 in the rho = 1 region for w1 = sigma_1: sqrt(1 + x^2) - 1."""
    x = s - d_s
    return math.sqrt(1.0 + x * x) - 1.0


def _sigma1(z: float) -> float:
    return z / math.sqrt(1.0 + z * z)


def _phi_action(z: float, a: float, b: float) -> float:
    """Olfati-Saber action function phi (O5): 0.5((a+b) sigma_1(z + c) + (a - b))."""
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma1_s(z + c) + (a - b))


def _phi_alpha(z: float, r_a: float, d_a: float, h: float, a: float, b: float) -> float:
    """Olfati-Saber phi_alpha (O6): rho_h(z / r_a) phi(z - d_a); z, r_a, d_a are sigma-norms."""
    return bump_s(z / r_a, h) * phi_action_s(z - d_a, a, b)


def _phi_beta(z: float, d_b: float, h: float) -> float:
    """Olfati-Saber phi_beta (O12): rho_h(z / d_b) (sigma_1(z - d_b) - 1); purely repulsive."""
    return bump_s(z / d_b, h) * (sigma1_s(z - d_b) - 1.0)


# Composite sources above call the compiled ``*_s`` forms (resolved lazily at compile time).
# --- compiled scalar forms for kernels ---------------------------------------------------

sigma_norm_s = njit(cache=True, inline="always")(_sigma_norm)
sigma_grad_scale_s = njit(cache=True, inline="always")(_sigma_grad_scale)
bump_s = njit(cache=True, inline="always")(_bump)
w1_s = njit(cache=True, inline="always")(_w1)
psi_o_s = njit(cache=True)(_psi_o)
psi_o_grad_scale_s = njit(cache=True, inline="always")(_psi_o_grad_scale)
sigma1_s = njit(cache=True, inline="always")(_sigma1)
phi_action_s = njit(cache=True, inline="always")(_phi_action)
phi_alpha_s = njit(cache=True, inline="always")(_phi_alpha)
phi_beta_s = njit(cache=True, inline="always")(_phi_beta)

def sigma_norm_vec(z: np.ndarray, eps: float) -> np.ndarray:
    """Sigma-norm of vectors.

    Args:
        z: array [..., 2] (or [..., D]) of Euclidean vectors, metres.
        eps: sigma-norm parameter.

    Returns:
        array [...] of ||z||_s.
    """
    z = np.asarray(z, dtype=float)
    return (np.sqrt(1.0 + eps * np.sum(z * z, axis=-1)) - 1.0) / eps


def sigma_grad(z: np.ndarray, eps: float) -> np.ndarray:
    """Gradient of the sigma-norm, sigma_eps(z) = z / sqrt(1 + eps ||z||^2).

    Args:
        z: array [..., D], metres.
        eps: sigma-norm parameter.

    Returns:
        array [..., D].
    """
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + eps * np.sum(z * z, axis=-1, keepdims=True))


def psi_r(qhat: np.ndarray, eps: float) -> np.ndarray:
    """Structure potential psi_r = ||qhat||_s^2 / 2 (34).

    Args:
        qhat: array [..., 2], slot error q - q^r - o (m).
        eps: sigma-norm parameter.

    Returns:
        array [...].
    """
    s = sigma_norm_vec(qhat, eps)
    return 0.5 * s * s


def psi_r_grad(qhat: np.ndarray, eps: float, u_max: float = math.inf) -> np.ndarray:
    """Gradient of psi_r, ||qhat||_s sigma_eps(qhat), with magnitude capped at ``u_max``.

    Args:
        qhat: array [..., 2] slot error (m).
        eps: sigma-norm parameter.
        u_max: cap on the gradient magnitude (m/s^2); inf = literal law.

    Returns:
        array [..., 2].
    """
    qhat = np.asarray(qhat, dtype=float)
    g = sigma_norm_vec(qhat, eps)[..., None] * sigma_grad(qhat, eps)
    if math.isfinite(u_max):
        mag = np.linalg.norm(g, axis=-1, keepdims=True)
        scale = np.where(mag > u_max, u_max / np.maximum(mag, 1e-300), 1.0)
        g = g * scale
    return g
