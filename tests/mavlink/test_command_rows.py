"""``gcs.controller.commands.command_rows`` (the group controller's conversion (50), safety layer and setpoint clips,
compiled) against the Python loop over members it replaced, bit for bit, on random views: members with and without
the law's command, at rest, broken down, not commanded, crowded (so that the safety layer bends commands), with and
without the stall-turn rule and the layer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.controller.commands import HOLD, command_rows
from gcs.controller.group import _all_candidates
from swarm.airframe import AirframeLimits, limits_array
from swarm.params import SafetyParams
from swarm.safety import SAFETY_MODIFIED, SAFETY_SCREENED, pack_safety_params, safety_resolve_s, safety_screen_many


def _reference(commanded: list[bool], row_of: list[int], u: np.ndarray, heading: np.ndarray, v: list[float],
               q: np.ndarray, p: np.ndarray, alive: np.ndarray, cp: np.ndarray, ci: np.ndarray, obs_c: np.ndarray,
               obs_r: np.ndarray, lim: np.ndarray, sp: np.ndarray, safety: bool, stall: bool,
               lims: AirframeLimits, tau_v: float, dt: float) -> dict[int, tuple[float, float, int]]:
    """The loop of GroupController.compute before command_rows (6fd2ed5), for the same inputs."""
    uk = {int(k): u[t] for t, k in enumerate(r for r in range(len(row_of)) if row_of[r] >= 0)}
    nominal: dict[int, tuple[float, float]] = {}
    for k in range(len(commanded)):
        if not commanded[k] or k not in uk:
            continue
        vk = v[k]
        if vk > 0.0:
            ux, uy = float(uk[k][0]), float(uk[k][1])
            c, s = math.cos(heading[k]), math.sin(heading[k])
            nvc = c * ux + s * uy
            npc = (-s * ux + c * uy) / vk
            if stall:
                unmet = -nvc - (vk - lims.v_min) / dt
                if unmet > 0.0:
                    npc = npc - unmet / vk if npc < 0.0 else npc + unmet / vk
            nominal[k] = (nvc, npc)
    near_rows: set[int] = set()
    speed = np.hypot(p[:, 0], p[:, 1])
    if safety and nominal:
        rows = np.fromiter(nominal, dtype=np.int64, count=len(nominal))
        nv_all = np.zeros(q.shape[0])
        npsi_all = np.zeros(q.shape[0])
        nv_all[rows] = [nominal[k][0] for k in rows.tolist()]
        npsi_all[rows] = [nominal[k][1] for k in rows.tolist()]
        near = np.zeros(rows.size, dtype=np.bool_)
        safety_screen_many(rows, nv_all, npsi_all, q, heading, speed, p, alive, cp, ci, obs_c, obs_r,
                           lim.reshape(1, -1), sp, near)
        near_rows = set(rows[near].tolist())
    out = {}
    for k in range(len(commanded)):
        if not commanded[k]:
            continue
        if k in nominal:
            nvc, npc = nominal[k]
            outcome = SAFETY_SCREENED
            if k in near_rows:
                nvc, npc, outcome = safety_resolve_s(k, q, heading, speed, p, alive, cp, ci, obs_c, obs_r, nvc, npc,
                                                     lim, sp)
            out[k] = (min(max(v[k] + nvc * tau_v, lims.v_min), lims.v_max), min(max(npc, -lims.w_max), lims.w_max),
                      outcome)
        else:
            out[k] = (min(max(v[k], lims.v_min), lims.v_max), 0.0, HOLD)
    return out


@pytest.mark.parametrize("safety,stall", [(True, True), (True, False), (False, True)])
def test_command_rows_equals_the_loop(safety: bool, stall: bool) -> None:
    rng = np.random.default_rng(3 + 2 * safety + stall)
    lims = AirframeLimits()
    lim = limits_array(lims)
    sp = pack_safety_params(SafetyParams(enabled=True), 0.2)
    tau_v, dt = 0.5, 0.05
    modified = 0
    for trial in range(300):
        n = int(rng.integers(1, 10))
        mv = n + int(rng.integers(0, 12))
        spread = rng.choice([0.6, 1.5, 6.0])  # crowded views make the layer act
        q = rng.uniform(-spread, spread, (mv, 2)) * math.sqrt(mv)
        p = rng.normal(0.0, 0.5, (mv, 2))
        p[rng.random(mv) < 0.1] = 0.0  # at rest: no command of the law
        heading = np.arctan2(p[:, 1], p[:, 0])
        alive = rng.random(mv) > 0.05
        commanded = (rng.random(n) > 0.1).tolist()
        row_of = [-1] * n
        c = 0
        for k in range(n):
            if rng.random() > 0.15:  # in ctrl
                row_of[k] = c
                c += 1
        u = rng.normal(0.0, 0.8, (max(1, c), 2))
        v = [math.hypot(p[k, 0], p[k, 1]) for k in range(n)]
        cp, ci = _all_candidates(n, mv)
        obs_c = np.array([[rng.uniform(-5, 5), rng.uniform(-5, 5)]])
        obs_r = np.array([rng.uniform(0.3, 1.5)])
        ref = _reference(commanded, row_of, u, heading, v, q, p, alive, cp, ci, obs_c, obs_r, lim, sp,
                         safety and c > 0, stall, lims, tau_v, dt)
        v_sp = np.zeros(n)
        r_sp = np.zeros(n)
        outcome = np.zeros(n, dtype=np.int64)
        command_rows(np.array(commanded, dtype=np.bool_), np.array(row_of, dtype=np.int64), u, heading,
                     np.array(v), q, np.hypot(p[:, 0], p[:, 1]), p, alive, cp, ci, obs_c, obs_r, lim,
                     lim.reshape(1, -1), sp, safety and c > 0, stall, lims.v_min, lims.v_max, lims.w_max, tau_v, dt,
                     v_sp, r_sp, outcome)
        got = {k: (float(v_sp[k]), float(r_sp[k]), int(outcome[k])) for k in range(n) if commanded[k]}
        assert got == ref, trial  # bit for bit: == on floats
        modified += sum(1 for x in got.values() if x[2] >= SAFETY_MODIFIED)
    if safety:
        assert modified > 0  # the layer bent some commands: its path was exercised
