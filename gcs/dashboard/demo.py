"""Synthetic ground-station snapshots of the paper mission, for the dashboard's demo, tests and benchmark."""

from __future__ import annotations

import math

import numpy as np

from gcs.dashboard.status import AIRCRAFT_BROKEN, AIRCRAFT_LOST, EventRecord, GroupStatus, SwarmSnapshot
from swarm.structure import scaled_structure

__all__ = ["demo_snapshot"]


def demo_snapshot(sim_time: float, seed: int = 0, factor: int = 1, wall_time: float | None = None) -> SwarmSnapshot:
    """A synthetic snapshot of the paper mission at ``sim_time`` (for the demo, tests and benchmarks).

    The swarm (``swarm.structure.scaled_structure(factor)``, 360 factor^2 aircraft) flies from area A to
    B at 0.4 m/s with some seeded jitter; group 7 loses its controller at 60 s, aircraft 157 breaks down
    at 40 s, group 12 has a lossy link, and the groups in the last block row wait until 5 s.

    Args:
        sim_time: simulated time (s), 0..375.
        seed: jitter seed.
        factor: structure scale (1: 360 aircraft in 40 groups).
        wall_time: wall seconds to report (default: sim_time / 1.05).
    """
    st = scaled_structure(factor)
    rng = np.random.default_rng(seed)
    n = st.n_uav
    t = float(sim_time)
    start = np.array([25.0, -5.0]) - st.centre
    vel = np.array([0.24, 0.32])
    pos = st.slot + start + vel * t + rng.normal(0.0, 0.15, (n, 2))
    state = np.zeros(n, dtype=np.int8)
    n_groups = st.n_groups
    late = set(range(n_groups - n_groups // 8, n_groups)) if t < 5.0 else set()
    for g in late:
        pos[st.group == g] = np.nan
    if t >= 40.0 and n > 157:
        state[157] = AIRCRAFT_BROKEN
        pos[157] = st.slot[157] + start + vel * 40.0
    if t >= 60.0 and n_groups > 7:
        state[st.group == 7] = AIRCRAFT_LOST
    obstacles = np.array([[62.0, 40.0, 2.5], [75.0, 62.0, 1.5], [55.0, 70.0, 3.0], [88.0, 55.0, 2.0],
                          [70.0, 85.0, 1.2], [100.0, 75.0, 2.8]])
    groups = []
    for g in range(n_groups):
        m = st.group == g
        size = int(m.sum())
        broken = int((state[m] == AIRCRAFT_BROKEN).sum())
        lost = int((state[m] == AIRCRAFT_LOST).sum())
        alive = size - broken - lost
        loss = 0.12 if g == 12 else 0.002 * (g % 3)
        if g in late:
            gs = GroupStatus(g, "waiting", size, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"),
                             math.inf, 0.0)
        else:
            state_name = "lost" if lost == size else ("broken" if broken == size else
                                                      ("degraded" if (broken or lost or loss > 0.05) else "ok"))
            err = float(np.abs(rng.normal(0.2, 0.1)))
            gs = GroupStatus(g, state_name, size, alive, broken, lost, err, err * 2.2, float(rng.uniform(0.0, 0.3)),
                             float(rng.uniform(1.2, 1.6)), (t - 60.0) if state_name == "lost" else float(rng.uniform(0, 0.2)),
                             loss)
        groups.append(gs)
    events: list[EventRecord] = [EventRecord(0.0, "info", -1, f"mission started, {n} aircraft in {n_groups} groups")]
    if t >= 5.0:
        events.append(EventRecord(5.0, "join", n_groups - 1, "late groups joined"))
    events += [EventRecord(k, "link_degraded", 12, "sequence gaps: 12% lost") for k in (20.0,) if t >= k]
    events += [EventRecord(40.0, "breakdown", 157, "motor failure, gliding down")] if t >= 40.0 else []
    events += [EventRecord(60.0, "controller_lost", 7, "no heartbeat for 3.0 s")] if t >= 60.0 else []
    events += [EventRecord(k, "planner", 20 + int(k) % 10, f"group shifted {1.5 + k % 3:.1f} m around obstacle")
               for k in np.arange(90.0, min(t, 300.0), 15.0)]
    return SwarmSnapshot(
        mission="paper-b-obstacles", method="ltm", clock="lockstep", sim_time=t, t_end=375.0,
        wall_time=t / 1.05 if wall_time is None else wall_time, realtime_factor=1.05 if t > 0 else float("nan"),
        msgs_in_per_s=20134.0 * factor * factor, msgs_out_per_s=7210.0 * factor * factor, loss=0.003,
        groups=tuple(groups), pos=pos, group=st.group.copy(), state=state, obstacles=obstacles,
        area_a=(0.0, 50.0, -30.0, 20.0), area_b=(90.0, 140.0, 90.0, 140.0), events=tuple(events[-40:]))
