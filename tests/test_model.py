"""The one vehicle model (vehicle_sim.model): bundles, collisions (removal), breakdown, tracking kinds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.airframe import AirframeLimits, limits_array
from vehicle_sim.autopilot import Fleet
from vehicle_sim.config import SimConfig
from vehicle_sim.layout import allocate, fields_of
from vehicle_sim.model import (
    SP_ACCEL,
    SP_LOITER,
    SP_RATE,
    FleetParams,
    VehicleState,
    apply_breakdowns,
    drain_collisions,
    fleet_step,
    new_collision_log,
    new_pair_work,
    new_state,
    new_stats,
)
from vehicle_sim.telemetry import traffic_lists

LIM = AirframeLimits()


def _params(n: int, obstacles: np.ndarray | None = None, **kw) -> FleetParams:
    ob = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, dtype=float)
    return allocate(FleetParams, {"N": n, "K": ob.shape[0]}, dt=0.05, d_coll=0.4, r_coll=0.2, lim_uniform=True,
                    lim=np.tile(limits_array(LIM), (n, 1)), obs_c=ob[:, :2], obs_r=ob[:, 2], **kw)


def _run(s: VehicleState, p: FleetParams, steps: int):
    w, ev, st = new_pair_work(s.pos.shape[0]), new_collision_log(64), new_stats()
    events = []
    for k in range(steps):
        assert fleet_step(k * p.dt, s, p, w, ev, st) == 0
        events += drain_collisions(ev)
    return events, st


def test_bundle_layout_from_one_definition() -> None:
    lay = fields_of(VehicleState)
    s = new_state(3, v=np.full(3, 0.5))
    for name, f in lay.items():
        a = getattr(s, name)
        assert a.dtype == np.dtype(f.dtype) and a.shape[0] == (3 if f.shape[0] == "N" else f.shape[0])
    # given arrays are copied, fields never alias each other (v, v_sp, v_tgt start equal)
    s.v[0] = 0.9
    assert s.v_sp[0] == 0.5 and s.v_tgt[0] == 0.5
    with pytest.raises(ValueError, match="shape"):
        new_state(3, pos=np.zeros((2, 2)))


def test_collision_removes_both_and_a_third_flies_through() -> None:
    # 0 and 1 head-on; 2 crosses their meeting point later and must not collide with the wreck
    pos = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, -6.0]])
    phi = np.array([0.0, math.pi, math.pi / 2])
    s = new_state(3, pos=pos, phi=phi, v=np.full(3, 1.0), sp_kind=np.full(3, SP_ACCEL))
    events, st = _run(s, _params(3), 200)
    assert [(e.kind, e.i, e.j) for e in events] == [("aircraft", 0, 1)]
    e = events[0]
    assert e.distance < 0.4 and set(e.as_dict()) == {"t", "i", "j", "kind", "distance"}
    assert not s.alive[0] and not s.alive[1] and s.alive[2]
    assert st.min_sep[0] == pytest.approx(e.distance)
    # the wreck does not move
    p0 = s.pos[:2].copy()
    _run(s, _params(3), 10)
    assert np.array_equal(p0, s.pos[:2])


def test_removed_aircraft_are_not_traffic() -> None:
    cfg = SimConfig(count=3, base_port=0, initial_pos=np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]),
                    initial_phi=np.array([0.0, math.pi, 0.0]), initial_v=np.full(3, 1.0), sp_timeout=0.0,
                    adsb_include_own_network=True)
    fleet = Fleet(cfg)
    ptr, heard = traffic_lists(fleet, np.array([2]))
    assert sorted(heard.tolist()) == [0, 1]
    for _ in range(40):
        fleet.step(cfg.dt)
    assert not fleet.s.alive[0] and not fleet.s.alive[1]
    ptr, heard = traffic_lists(fleet, np.array([2]))
    assert heard.size == 0
    assert fleet.mav_state()[0] == 8 and (fleet.ground_velocity()[:2] == 0).all()  # FLIGHT_TERMINATION


def test_obstacle_collision_and_breakdown() -> None:
    s = new_state(2, pos=np.array([[0.0, 0.0], [0.0, 10.0]]), phi=np.array([0.0, 2.0]), v=np.full(2, 1.0),
                  sp_kind=np.full(2, SP_RATE), breakdown_t=np.array([math.inf, 1.0]))
    s.v_sp[:] = 1.0
    events, _ = _run(s, _params(2, obstacles=[[3.0, 0.0, 1.0]]), 300)  # turning east at v_min takes ~5 s
    assert [(e.kind, e.i, e.j) for e in events] == [("obstacle", 0, 0)]
    assert events[0].distance < 0.2
    assert s.failed[1] and s.phi[1] == pytest.approx(0.0, abs=1e-9) and s.v[1] == pytest.approx(LIM.v_min)
    assert apply_breakdowns(s, 100.0) == 0


def test_loiter_and_speed_slew() -> None:
    s = new_state(1, pos=np.array([[0.0, 0.0]]), phi=np.zeros(1), v=np.full(1, 0.5), sp_kind=np.full(1, SP_LOITER))
    s.tgt[0] = (5.0, 5.0)
    s.tgt_r[0] = 2.0
    s.v_sp[0] = 0.8
    s.v_up[0] = 0.1  # m/s^2: 0.5 -> 0.8 takes 3 s
    p = _params(1)
    _run(s, p, 20)
    assert s.v_tgt[0] == pytest.approx(0.6, abs=1e-9)
    _run(s, p, 2000)
    d = float(np.hypot(*(s.pos[0] - s.tgt[0])))
    assert d == pytest.approx(2.0, rel=0.03)
    rel = s.pos[0] - s.tgt[0]
    assert rel[0] * s.sph[0] - rel[1] * s.cph[0] < 0  # clockwise about the centre
