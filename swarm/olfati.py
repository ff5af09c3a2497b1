"""Olfati-Saber (2006) Algorithm 3 baseline, on the same view interface as :mod:`swarm.law`.

``docs/algorithm.md`` section 8: every UAV is an alpha-agent; neighbours are all aircraft
within r (Euclidean), regardless of group; circular obstacles are beta-agents (O13); one
shared gamma-agent at the desired formation centre q^r(t) + o_centre moving with p^r::

    u_i = c1a sum phi_alpha(||q_j - q_i||_s) n_ij + c2a sum a_ij(q) (p_j - p_i)
        + c1b sum phi_beta(||qhat_ik - q_i||_s) nhat_ik + c2b sum b_ik(q) (phat_ik - p_i)
        - c1g sigma_1(q_i - q_gamma) - c2g (p_i - p_gamma)

with n_ij = sigma_eps(q_j - q_i), a_ij = rho_h_alpha(||q_j - q_i||_s / r_alpha),
b_ik = rho_h_beta(||qhat_ik - q_i||_s / d_beta).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm.kernels import bump_s, phi_alpha_s, phi_beta_s
from swarm.params import OlfatiParams, sigma_norm_scalar

__all__ = ["pack_olfati_params", "olfati_kernel"]

_EPS, _A, _B, _HA, _HB, _R, _RA, _DA, _RB, _DB = range(10)
_C1A, _C2A, _C1B, _C2B, _C1G, _C2G, _GBND = range(10, 17)
_UL, _S0 = 17, 18  # unit length l (m) and l^2 (m^2, the unit of sigma-norms in sigma_1)
_NPARAM = 19


def pack_olfati_params(p: OlfatiParams) -> np.ndarray:
    """Pack :class:`OlfatiParams` into the float64 vector the kernel reads."""
    v = np.zeros(_NPARAM)
    v[_EPS] = p.eps
    v[_A] = p.a
    v[_B] = p.b
    v[_HA] = p.h_alpha
    v[_HB] = p.h_beta
    v[_R] = p.r
    v[_RA] = sigma_norm_scalar(p.r, p.eps)
    v[_DA] = sigma_norm_scalar(p.d, p.eps)
    v[_RB] = p.r_beta
    v[_DB] = sigma_norm_scalar(p.d_beta, p.eps)
    v[_C1A] = p.c1_alpha
    v[_C2A] = p.gain("c2_alpha")
    v[_C1B] = p.c1_beta
    v[_C2B] = p.gain("c2_beta")
    v[_C1G] = p.c1_gamma
    v[_C2G] = p.gain("c2_gamma")
    v[_GBND] = 1.0 if p.gamma_bounded else 0.0
    v[_UL] = p.unit_length
    v[_S0] = p.unit_length * p.unit_length
    return v


@njit(cache=True, inline="always")
def _sig(z: float, eps: float) -> float:
    return (math.sqrt(1.0 + eps * z * z) - 1.0) / eps


@njit(cache=True, error_model="numpy")
def olfati_kernel(ctrl: np.ndarray, q: np.ndarray, p: np.ndarray, alive: np.ndarray,
                  cand_ptr: np.ndarray, cand_idx: np.ndarray, obs_c: np.ndarray, obs_r: np.ndarray,
                  q_gamma: np.ndarray, p_gamma: np.ndarray, prm: np.ndarray, u_out: np.ndarray) -> None:
    """Evaluate Algorithm 3 for the controlled view entries ``ctrl`` [K] -> ``u_out`` [K, 2] (m/s^2)."""
    eps = prm[_EPS]
    r = prm[_R]
    # sigma-norms (m^2) enter sigma_1 in units of l^2 (docs/scale.md); with l = 1 these are exact copies
    s0 = prm[_S0]
    ra_n = prm[_RA] / s0
    da_n = prm[_DA] / s0
    db_n = prm[_DB] / s0
    ul = prm[_UL]
    for t in range(ctrl.shape[0]):
        i = ctrl[t]
        qx = q[i, 0]
        qy = q[i, 1]
        px = p[i, 0]
        py = p[i, 1]
        ux = 0.0
        uy = 0.0
        for e in range(cand_ptr[i], cand_ptr[i + 1]):
            j = cand_idx[e]
            if j == i or not alive[j]:
                continue
            zx = q[j, 0] - qx
            zy = q[j, 1] - qy
            z = math.sqrt(zx * zx + zy * zy)
            if z >= r:
                continue
            s = _sig(z, eps)
            k = 1.0 / math.sqrt(1.0 + eps * z * z)
            f = prm[_C1A] * phi_alpha_s(s / s0, ra_n, da_n, prm[_HA], prm[_A], prm[_B])
            ux += f * zx * k
            uy += f * zy * k
            a = bump_s(s / prm[_RA], prm[_HA])
            ux += prm[_C2A] * a * (p[j, 0] - px)
            uy += prm[_C2A] * a * (p[j, 1] - py)
        for o in range(obs_c.shape[0]):
            dx = qx - obs_c[o, 0]
            dy = qy - obs_c[o, 1]
            dn = math.sqrt(dx * dx + dy * dy)
            if dn <= 1e-9 or dn - obs_r[o] >= prm[_RB]:
                continue
            mu = obs_r[o] / dn
            ax = dx / dn
            ay = dy / dn
            hx = mu * qx + (1.0 - mu) * obs_c[o, 0]
            hy = mu * qy + (1.0 - mu) * obs_c[o, 1]
            # phat = mu (I - a a^T) p
            dot = ax * px + ay * py
            phx = mu * (px - ax * dot)
            phy = mu * (py - ay * dot)
            zx = hx - qx
            zy = hy - qy
            z = math.sqrt(zx * zx + zy * zy)
            s = _sig(z, eps)
            k = 1.0 / math.sqrt(1.0 + eps * z * z)
            f = prm[_C1B] * phi_beta_s(s / s0, db_n, prm[_HB])
            ux += f * zx * k
            uy += f * zy * k
            b = bump_s(s / prm[_DB], prm[_HB])
            ux += prm[_C2B] * b * (phx - px)
            uy += prm[_C2B] * b * (phy - py)
        gx = qx - q_gamma[0]
        gy = qy - q_gamma[1]
        if prm[_GBND] > 0.5:  # l sigma_1((q - q_gamma) / l)
            gx /= ul
            gy /= ul
            k = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
            gx *= k * ul
            gy *= k * ul
        ux -= prm[_C1G] * gx + prm[_C2G] * (px - p_gamma[0])
        uy -= prm[_C1G] * gy + prm[_C2G] * (py - p_gamma[1])
        u_out[t, 0] = ux
        u_out[t, 1] = uy
