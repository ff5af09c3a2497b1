"""Airframe: conversion (50), saturation (12)-(13), integration, setpoint tracking."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicle_sim.airframe import (
    AirframeLimits,
    accel_to_unicycle,
    breakdown_command_s,
    limits_array,
    make_fleet,
    saturate,
    track_setpoint_s,
    wrap_angle_s,
)

LIM = AirframeLimits()


@settings(deadline=None, max_examples=200)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi), st.floats(0.2, 1.0))
def test_conversion_50_inverts_H(ux, uy, phi, v):
    nv, npsi = accel_to_unicycle(np.array([[ux, uy]]), np.array([phi]), np.array([v]))
    h = np.array([[math.cos(phi), -v * math.sin(phi)], [math.sin(phi), v * math.cos(phi)]])
    np.testing.assert_allclose(h @ np.array([nv[0], npsi[0]]), [ux, uy], atol=1e-9)


def test_turn_radius_and_speed_limits_enforced():
    init, step = make_fleet(LIM, 0.05)
    n = 64
    rng = np.random.default_rng(0)
    s = init(np.zeros((n, 2)), rng.uniform(-3, 3, n), rng.uniform(0.2, 1.0, n))
    for _ in range(200):
        s, nv, npsi = step(s, rng.normal(0, 50, n), rng.normal(0, 50, n))
        assert np.all(s.v >= LIM.v_min - 1e-12) and np.all(s.v <= LIM.v_max + 1e-12)
        # turn radius v / |w| >= R_min (w evaluated at the pre-step speed is <= v / R_min)
        assert np.all(np.abs(npsi) <= LIM.w_max + 1e-12)
    # a full-rate turn at constant speed traces a circle of radius R_min
    s = init(np.zeros((1, 2)), np.zeros(1), np.array([0.5]))
    pts = []
    for _ in range(2000):
        s, _, _ = step(s, np.zeros(1), np.array([100.0]))
        pts.append(s.pos[0].copy())
    pts = np.array(pts)
    centre = pts.mean(axis=0)
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), LIM.r_min, rtol=0.02)


def test_saturate_vectorized_matches_w_lim():
    v = np.array([0.2, 0.4, 1.0])
    nv, npsi = saturate(np.array([0.0, 0.0, 0.0]), np.array([10.0, -10.0, 10.0]), v, 0.05, LIM)
    np.testing.assert_allclose(npsi, [0.4, -0.8, 2.0])
    assert LIM.turn_rate_limit(0.4) == pytest.approx(0.8)
    # the turn-rate limit uses the speed the step is flown at: braking 1.0 -> 0.2 m/s in one step
    nv, npsi = saturate(np.array([-100.0]), np.array([10.0]), np.array([1.0]), 0.05, LIM)
    assert nv[0] == pytest.approx((0.2 - 1.0) / 0.05) and npsi[0] == pytest.approx(0.4)


def test_flown_curvature_never_exceeds_one_over_rmin():
    init, step = make_fleet(LIM, 0.05)
    rng = np.random.default_rng(5)
    n = 200
    s = init(np.zeros((n, 2)), np.zeros(n), rng.uniform(0.2, 1.0, n))
    for _ in range(100):
        s, nv, npsi = step(s, rng.choice([-100.0, 100.0], n), rng.choice([-100.0, 100.0], n))
        assert np.all(np.abs(npsi) / s.v <= 1.0 / LIM.r_min + 1e-9)


def test_nan_commands_apply_as_zero():
    init, step = make_fleet(LIM, 0.05)
    s = init(np.zeros((1, 2)), np.zeros(1), np.array([0.5]))
    s2, nv, npsi = step(s, np.array([np.nan]), np.array([np.nan]))
    assert nv[0] == 0 and npsi[0] == 0 and s2.v[0] == 0.5


def test_setpoint_tracking_equals_direct_overload_at_tau_dt():
    dt = 0.05
    nv_cmd, npsi = track_setpoint_s(0.5 + 0.3 * dt, 0.2, 0.5, dt)
    assert nv_cmd == pytest.approx(0.3) and npsi == 0.2


def test_breakdown_flies_east_at_vmin():
    lim = limits_array(LIM)
    init, step = make_fleet(LIM, 0.05)
    s = init(np.zeros((1, 2)), np.array([2.0]), np.array([0.8]))
    for _ in range(400):
        nv, npsi = breakdown_command_s(s.phi[0], s.v[0], 0.05, lim)
        s, _, _ = step(s, np.array([nv]), np.array([npsi]))
    assert s.phi[0] == pytest.approx(0.0, abs=1e-9) and s.v[0] == pytest.approx(LIM.v_min)


def test_wrap_angle():
    for a in (0.0, math.pi, -math.pi, 7.0, -7.0, 100.0):
        w = wrap_angle_s(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_limits_validation():
    with pytest.raises(ValueError, match="v_min"):
        AirframeLimits(v_min=1.0, v_max=0.5)
    with pytest.raises(ValueError, match="r_min"):
        AirframeLimits(r_min=-1)


def test_stall_turn_turns_instead_of_braking_below_v_min():
    from vehicle_sim.airframe import stall_turn_s

    v_min, dt = 0.2, 0.05
    # speed margin allows the deceleration: unchanged
    assert stall_turn_s(-1.0, 0.3, 0.5, dt, v_min) == 0.3
    # at v_min, a pure backward command (no lateral part) becomes a left turn of unmet / v
    assert stall_turn_s(-0.3, 0.0, v_min, dt, v_min) == pytest.approx(0.3 / v_min)
    # the turn goes to the side of the lateral part
    assert stall_turn_s(-0.3, -0.1, v_min, dt, v_min) == pytest.approx(-0.1 - 0.3 / v_min)
    # partly flyable: only the part beyond the margin (v - v_min) / dt = 1 m/s^2 turns
    assert stall_turn_s(-1.5, 0.2, 0.25, dt, v_min) == pytest.approx(0.2 + 0.5 / 0.25)
