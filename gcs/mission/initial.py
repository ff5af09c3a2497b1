"""The seeded initial state a mission defines, and the reach of the engine's neighbour list.

Shared by the in-process runner (:mod:`gcs.engine.runner`) and the simulated autopilots of a MAVLink run
(:mod:`gcs.mission.vehicles`), so both start from the same aircraft states.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.mission.schema import Mission

__all__ = ["initial_state", "neighbour_reach", "turning_corridor", "obstacle_pinches"]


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
    range within which the minimum separation is tracked (2 m = 5 d_coll at the paper's scale) and, with
    the safety layer on, its reach (d_uav + 2 v_max horizon), plus ``time.neighbour_margin``."""
    own = m.law.search_radius(m.airframe.v_max) if m.method == "ltm" else m.baseline.search_radius()
    if m.safety.enabled:
        own = max(own, m.safety.d_uav + 2.0 * m.airframe.v_max * m.safety.horizon)
    return max(own, 2.0, 5.0 * m.metrics.d_coll) + m.time.neighbour_margin


def turning_corridor(m: Mission) -> float:
    """Width (m) of the narrowest gap between two obstacles through which a group of the mission's formation
    can fly with room for each aircraft to turn away at the minimum radius: the widest block's width across its
    wider side, plus a turning circle (2 R_min), plus the safety layer's body clearance on both sides
    (2 (r_uav + d_obstacle)); ``docs/algorithm.md`` section 5.1."""
    st = m.structure
    width = max(max((int(c) - 1) * st.dx, (int(r) - 1) * st.dy) for r, c in st.block_shape)
    return width + 2.0 * m.airframe.r_min + 2.0 * (m.metrics.r_uav + m.safety.d_obstacle)


def obstacle_pinches(m: Mission, obstacles: np.ndarray) -> list[tuple[int, int, float]]:
    """Obstacle pairs (i, j, surface gap m) whose gap is narrower than :func:`turning_corridor`: places where
    the safety layer's argument (no two aircraft closer than the collision distance) is not shown to hold for a
    group pushed through. ``obstacles`` [K, 3] circles (x, y, radius; m, ENU) as flown."""
    corridor = turning_corridor(m)
    out: list[tuple[int, int, float]] = []
    for i in range(obstacles.shape[0]):
        for j in range(i + 1, obstacles.shape[0]):
            gap = float(math.hypot(*(obstacles[i, :2] - obstacles[j, :2])) - obstacles[i, 2] - obstacles[j, 2])
            if gap < corridor:
                out.append((i, j, gap))
    return out
