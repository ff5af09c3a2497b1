"""The elementwise kernels of :mod:`swarm.kernels` as numpy ufuncs (numba ``vectorize``; lazy DUFuncs: compiled on the
first call per dtype), for tests, energy logs and plotting. Same scalar sources as the ``name_s`` functions the step
kernels call; a module of their own because making them costs ~10 ms each at import.
"""

from __future__ import annotations

from numba import vectorize

from swarm.kernels import (
    _bump,
    _phi_action,
    _phi_alpha,
    _phi_beta,
    _psi_alpha_unit,
    _psi_o,
    _psi_o_grad_scale,
    _sigma_norm,
    _sigma_norm_inverse,
    _w1,
)

__all__ = ["sigma_norm", "sigma_norm_inverse", "bump", "w1", "psi_o", "psi_o_grad_scale", "psi_alpha_unit", "phi_action",
           "phi_alpha", "phi_beta"]

sigma_norm = vectorize(cache=True)(_sigma_norm)
sigma_norm_inverse = vectorize(cache=True)(_sigma_norm_inverse)
bump = vectorize(cache=True)(_bump)
w1 = vectorize(cache=True)(_w1)
psi_o = vectorize(cache=True)(_psi_o)
psi_o_grad_scale = vectorize(cache=True)(_psi_o_grad_scale)
psi_alpha_unit = vectorize(cache=True)(_psi_alpha_unit)
phi_action = vectorize(cache=True)(_phi_action)
phi_alpha = vectorize(cache=True)(_phi_alpha)
phi_beta = vectorize(cache=True)(_phi_beta)
