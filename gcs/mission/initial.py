"""The seeded initial state a mission defines, and the reach of the engine's neighbour list.

Shared by the in-process runner (:mod:`gcs.engine.runner`) and the simulated autopilots of a MAVLink run
(:mod:`gcs.mission.vehicles`), so both start from the same aircraft states.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.mission.schema import Mission

__all__ = ["initial_state", "neighbour_reach"]


def initial_state(m: Mission) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded initial (pos [N, 2] m, phi [N] rad, v [N] m/s) around q^r(0) + slots.

    The aircraft of a join (the last rows) get their launch state instead (:meth:`Mission.join_launch_state`);
    the draws of the others are those of the same mission without the joins."""
    rng = np.random.default_rng(np.random.SeedSequence([m.seed, 2]))
    n = m.n_base
    ic = m.initial
    order = m.uav_order()[:n]  # draws in structure order, stored in the mission's (relabelled) order
    slot = m.structure.slot if not m.join else m.structure.slot[:n]
    pos = np.asarray(m.qr0) + slot + rng.uniform(-ic.position_jitter, ic.position_jitter, (n, 2))[order]
    h0 = math.atan2(m.pr[1], m.pr[0])
    jit = math.radians(ic.heading_jitter_deg)
    phi = h0 + rng.uniform(-jit, jit, n)[order]
    v = np.clip(rng.uniform(ic.speed[0], ic.speed[1], n)[order], m.airframe.v_min, m.airframe.v_max)
    if m.join:
        jp, jphi, jv = m.join_launch_state()
        pos, phi, v = np.concatenate([pos, jp]), np.concatenate([phi, jphi]), np.concatenate([v, jv])
    return pos, phi, v


def neighbour_reach(m: Mission) -> float:
    """Reach (m) of the engine's neighbour list: the flying method's own reach, at least the
    range within which the minimum separation is tracked (2 m = 5 d_coll at the paper's scale), plus
    ``time.neighbour_margin``."""
    own = m.law.search_radius(m.airframe.v_max) if m.method == "ltm" else m.baseline.search_radius()
    return max(own, 2.0, 5.0 * m.metrics.d_coll) + m.time.neighbour_margin
