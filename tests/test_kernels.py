"""Closed forms, identities and numerical gradients of the elementwise kernels."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import kernels as k
from swarm import ufuncs as uf

EPS = 0.1


def test_sigma_norm_table_values():
    # algorithm.md 2.4 [VERIFIED] table
    z = np.array([1.2, 1.5, 2.1213, 3.0, 10.0])
    np.testing.assert_allclose(uf.sigma_norm(z, EPS), [0.6958, 1.0680, 2.0416, 3.784, 23.166], atol=6e-4)
    assert uf.sigma_norm_inverse(1.2, EPS) == pytest.approx(1.595, abs=1e-3)
    assert uf.sigma_norm_inverse(10.0, EPS) == pytest.approx(5.477, abs=1e-3)


@settings(deadline=None, max_examples=200)
@given(st.floats(0.0, 50.0), st.floats(0.01, 2.0))
def test_sigma_norm_inverse_roundtrip(z, eps):
    assert uf.sigma_norm_inverse(uf.sigma_norm(z, eps), eps) == pytest.approx(z, rel=1e-6, abs=1e-6)


@settings(deadline=None, max_examples=100)
@given(st.floats(-20, 20), st.floats(-20, 20))
def test_sigma_grad_is_gradient_of_sigma_norm(x, y):
    z = np.array([x, y])
    h = 1e-6
    num = np.array([(k.sigma_norm_vec(z + h * e, EPS) - k.sigma_norm_vec(z - h * e, EPS)) / (2 * h)
                    for e in np.eye(2)])
    np.testing.assert_allclose(k.sigma_grad(z, EPS), num, atol=1e-6)
    # sigma-norm is below the Euclidean norm and grows like it: ||z||_s <= ||z||^2 / 2
    n = np.hypot(x, y)
    assert k.sigma_norm_vec(z, EPS) <= 0.5 * n * n + 1e-12
    assert np.linalg.norm(k.sigma_grad(z, EPS)) <= min(n, 1 / math.sqrt(EPS)) + 1e-12


def test_bump_piecewise():
    h = 0.2
    assert uf.bump(0.0, h) == 1.0 and uf.bump(0.19, h) == 1.0
    assert uf.bump(0.6, h) == pytest.approx(0.5)
    assert uf.bump(1.0, h) == pytest.approx(0.0, abs=1e-15)
    assert uf.bump(1.01, h) == 0.0 and uf.bump(-0.1, h) == 0.0
    zs = np.linspace(0, 1, 200)
    assert np.all(np.diff(uf.bump(zs, h)) <= 1e-15)  # non-increasing


@pytest.mark.parametrize("mode", [k.W1_HYBRID, k.W1_PLUS, k.W1_LITERAL])
def test_w1_sign_properties(mode):
    d_s = 1.068
    assert uf.w1(d_s, d_s, mode, 0.05) == 0.0
    assert uf.w1(d_s - 0.5, d_s, mode, 0.05) < 0  # repulsive below d
    assert uf.w1(d_s + 0.5, d_s, mode, 0.05) > 0  # attractive above d


def test_w1_modes_closed_forms():
    d_s, kap = 1.068, 0.05
    x = -0.6
    assert uf.w1(d_s + x, d_s, k.W1_HYBRID, kap) == pytest.approx(x / math.sqrt(1 - x * x))
    assert uf.w1(d_s - x, d_s, k.W1_HYBRID, kap) == pytest.approx(-x / math.sqrt(1 + x * x))
    assert uf.w1(d_s + x, d_s, k.W1_PLUS, kap) == pytest.approx(x / math.sqrt(1 + x * x))
    # literal: clamped beyond the band edge
    assert uf.w1(d_s + 2.0, d_s, k.W1_LITERAL, kap) == pytest.approx(2.0 / kap)


def test_psi_o_closed_form_and_gradient():
    r = uf.sigma_norm(1.2, EPS)
    s = np.linspace(0.05, 1.0, 400)
    # closed form (s - r)^2 / (2 r s^2) equals the integral of w2 = (x - r)/x^3 from r to s
    for si in (0.1, 0.3, 0.6):
        xs = np.linspace(si, r, 20001)
        integral = -np.trapezoid((xs - r) / xs**3, xs)
        assert uf.psi_o(si, r) == pytest.approx(integral, rel=1e-6)
    h = 1e-7
    num = (uf.psi_o(s + h, r) - uf.psi_o(s - h, r)) / (2 * h)
    inside = s < r - 1e-3
    np.testing.assert_allclose(uf.psi_o_grad_scale(s, r)[inside], num[inside], rtol=1e-5, atol=1e-6)
    assert uf.psi_o(r, r) == 0.0 and uf.psi_o(r + 0.1, r) == 0.0
    assert uf.psi_o(1e-3, r) > 1e5  # unbounded near contact


def test_psi_r_gradient_numerical_and_cap():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-3, 3, 2)
        h = 1e-6
        num = np.array([(k.psi_r(q + h * e, EPS) - k.psi_r(q - h * e, EPS)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(k.psi_r_grad(q, EPS), num, rtol=1e-5, atol=1e-8)
    big = k.psi_r_grad(np.array([10.0, 0.0]), EPS, u_max=0.5)
    assert np.linalg.norm(big) == pytest.approx(0.5)
    # small errors are untouched by the cap; the force is cubic near the slot
    small = np.array([0.1, 0.0])
    np.testing.assert_allclose(k.psi_r_grad(small, EPS, 0.5), k.psi_r_grad(small, EPS))
    assert k.psi_r_grad(small, EPS)[0] == pytest.approx(0.1**3 / 2, rel=0.02)


def test_psi_alpha_gradient_equals_rho_w1():
    # d/ds of C1 (sqrt(1 + (s - d)^2) - 1) is w1 "plus" in the rho = 1 region
    d_s = 1.068
    s = np.linspace(0.2, 4.0, 500)
    num = np.gradient(uf.psi_alpha_unit(s, d_s), s)
    np.testing.assert_allclose(num[2:-2], uf.w1(s, d_s, k.W1_PLUS, 0.05)[2:-2], atol=1e-4)


def test_olfati_action_functions():
    a = b = 5.0
    assert uf.phi_action(0.0, a, b) == pytest.approx(0.0)
    assert uf.phi_action(0.0, 1.0, 5.0) == pytest.approx(0.0, abs=1e-12)  # c makes phi(0) = 0
    r_a, d_a = uf.sigma_norm(1.8, EPS), uf.sigma_norm(1.5, EPS)
    assert uf.phi_alpha(d_a, r_a, d_a, 0.2, a, b) == pytest.approx(0.0, abs=1e-12)
    assert uf.phi_alpha(r_a * 1.01, r_a, d_a, 0.2, a, b) == 0.0
    d_b = uf.sigma_norm(1.0, EPS)
    assert uf.phi_beta(0.5 * d_b, d_b, 0.9) < 0  # purely repulsive
    assert uf.phi_beta(d_b, d_b, 0.9) == pytest.approx(0.0, abs=1e-12)
