"""The fixed-wing airframe's constraints (12)-(13) as data: :class:`AirframeLimits` and its packed form for
compiled code (:func:`limits_array`). Units: m, s, rad. No compiled code here (numpy only), so what only reads
a mission (its schema, the command line) does not load numba; :mod:`swarm.airframe` re-exports all of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["G0", "AirframeLimits", "LIM_V_MIN", "LIM_V_MAX", "LIM_R_MIN", "LIM_W_MAX", "LIM_N_MAX", "LIM_A_V_MAX",
           "limits_array"]

G0 = 9.80665
"""Standard gravity (m/s^2)."""

LIM_V_MIN, LIM_V_MAX, LIM_R_MIN, LIM_W_MAX, LIM_N_MAX, LIM_A_V_MAX = range(6)
"""Columns of a :func:`limits_array` row."""



@dataclass(frozen=True, kw_only=True)
class AirframeLimits:
    """Constraints (12)-(13) with the resolutions of ``algorithm.md`` 2.3."""

    v_min: float = 0.2
    """Minimum airspeed (m/s); a fixed wing cannot stop."""
    v_max: float = 1.0
    """Maximum airspeed (m/s)."""
    r_min: float = 0.5
    """Minimum turn radius (m) -- the binding turn constraint."""
    w_max: float = 2.0
    """Maximum heading rate (rad/s) (GUESS v_max / R_min)."""
    n_max_g: float = 10.0
    """Maximum total overload in g (never binding at these speeds)."""
    a_v_max: float = math.inf
    """Maximum tangential acceleration (m/s^2); the paper gives none."""

    def __post_init__(self) -> None:
        for name in ("v_min", "v_max", "r_min", "w_max", "n_max_g", "a_v_max"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and val > 0 and not math.isnan(val)):
                raise ValueError(f"airframe.{name} must be a positive number, got {val!r}")
        if self.v_min >= self.v_max:
            raise ValueError(f"airframe.v_min ({self.v_min}) must be below v_max ({self.v_max})")

    def turn_rate_limit(self, v: float) -> float:
        """w_lim(v) = min(w_max, v / R_min, n_max g / v) in rad/s."""
        return min(self.w_max, v / self.r_min, self.n_max_g * G0 / v)


def limits_array(lim: AirframeLimits) -> np.ndarray:
    """Pack limits for the compiled functions: [v_min, v_max, r_min, w_max, n_max (m/s^2), a_v_max]."""
    return np.array([lim.v_min, lim.v_max, lim.r_min, lim.w_max, lim.n_max_g * G0, lim.a_v_max], dtype=np.float64)
