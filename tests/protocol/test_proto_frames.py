"""Frame conversions: known values, round trips both ways, lat/lon accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import frames as fr
from protocol.errors import InvalidArgumentError


def test_known_axes() -> None:
    np.testing.assert_array_equal(fr.enu_to_ned([1.0, 0.0]), [0.0, 1.0])  # east is NED y
    np.testing.assert_array_equal(fr.enu_to_ned([0.0, 1.0]), [1.0, 0.0])  # north is NED x
    np.testing.assert_array_equal(fr.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(fr.ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


def test_vector_round_trips() -> None:
    rng = np.random.default_rng(0)
    for dim in (2, 3):
        v = rng.normal(size=(50, dim))
        np.testing.assert_array_equal(fr.ned_to_enu(fr.enu_to_ned(v)), v)
        np.testing.assert_array_equal(fr.enu_to_ned(fr.ned_to_enu(v)), v)
    with pytest.raises(InvalidArgumentError):
        fr.enu_to_ned(np.zeros((3, 4)))


def test_heading_yaw_known_values() -> None:
    assert fr.heading_to_yaw(0.0) == pytest.approx(math.pi / 2)  # east
    assert fr.heading_to_yaw(math.pi / 2) == pytest.approx(0.0)  # north
    assert fr.heading_to_yaw(math.pi) == pytest.approx(-math.pi / 2)  # west
    assert fr.heading_to_yaw(-math.pi / 2) == pytest.approx(math.pi)  # south -> +pi (interval (-pi, pi])
    assert fr.yaw_to_heading(0.0) == pytest.approx(math.pi / 2)
    assert fr.yaw_to_heading(math.pi / 2) == pytest.approx(0.0)
    assert fr.wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert fr.wrap_pi(3 * math.pi) == pytest.approx(math.pi)


def test_heading_round_trip_and_rates() -> None:
    phi = np.linspace(-10, 10, 1001)
    back = fr.yaw_to_heading(fr.heading_to_yaw(phi))
    np.testing.assert_allclose(np.cos(back), np.cos(phi), atol=1e-12)
    np.testing.assert_allclose(np.sin(back), np.sin(phi), atol=1e-12)
    assert np.all(back > -math.pi) and np.all(back <= math.pi)
    assert fr.heading_rate_to_yaw_rate(0.2) == -0.2  # CCW turn = negative yaw rate
    assert fr.yaw_rate_to_heading_rate(-0.2) == 0.2


def test_latlon_round_trip_within_1mm() -> None:
    rng = np.random.default_rng(1)
    for lat0 in (-60.0, 0.0, 31.2, 47.4):
        o = fr.MissionOrigin(lat0, 8.5, 400.0)
        xyz = rng.uniform(-5000, 5000, size=(2000, 3))
        back = fr.latlon_to_enu(fr.enu_to_latlon(xyz, o), o)
        assert np.abs(back - xyz).max() < 1e-3
        lat_e7, lon_e7 = fr.enu_to_latlon_e7(xyz, o)
        assert lat_e7.dtype == np.int32
        back2 = fr.latlon_e7_to_enu(lat_e7, lon_e7, o)
        assert np.abs(back2 - xyz[:, :2]).max() < 0.012  # degE7 quantisation (~1.1 cm)


def test_latlon_known_values_and_error_bound() -> None:
    o = fr.MissionOrigin(45.0, 7.0, 100.0)
    ll = fr.enu_to_latlon([0.0, 0.0, 10.0], o)
    np.testing.assert_allclose(ll, [45.0, 7.0, 110.0])
    # One degree of latitude at 45 deg is ~111.13 km (WGS-84).
    north = fr.latlon_to_enu([46.0, 7.0], o)[1]
    assert north == pytest.approx(111_132, rel=2e-3)

    # Compare to an exact geodetic -> ECEF -> ENU transform over +-5 km: documented bound 2.0 m at 45 deg.
    def ecef(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        e2 = fr.WGS84_F * (2 - fr.WGS84_F)
        la, lo = np.radians(lat), np.radians(lon)
        n = fr.WGS84_A / np.sqrt(1 - e2 * np.sin(la) ** 2)
        x, y = n * np.cos(la) * np.cos(lo), n * np.cos(la) * np.sin(lo)
        return np.stack([x, y, n * (1 - e2) * np.sin(la)], -1)

    g = np.stack(np.meshgrid(np.linspace(-5000, 5000, 21), np.linspace(-5000, 5000, 21)), -1).reshape(-1, 2)
    ll = fr.enu_to_latlon(g, o)
    d = ecef(ll[:, 0], ll[:, 1]) - ecef(np.array(45.0), np.array(7.0))
    la, lo = math.radians(45.0), math.radians(7.0)
    east = np.array([-math.sin(lo), math.cos(lo), 0.0])
    north_v = np.array([-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)])
    exact = np.stack([d @ east, d @ north_v], -1)
    assert np.linalg.norm(exact - g, axis=1).max() < 2.1


def test_cdeg_and_velocity_helpers() -> None:
    assert fr.yaw_to_cdeg(0.0) == 0
    assert fr.yaw_to_cdeg(math.pi / 2) == 9000
    assert fr.yaw_to_cdeg(-math.pi / 2) == 27000
    assert fr.yaw_to_cdeg(math.radians(359.999)) == 0  # rounds to 36000 -> wraps
    arr = fr.yaw_to_cdeg(np.array([0.0, math.pi]))
    assert arr.dtype == np.uint16 and arr.tolist() == [0, 18000]
    assert fr.cdeg_to_yaw(9000) == pytest.approx(math.pi / 2)
    assert fr.cdeg_to_yaw(27000) == pytest.approx(-math.pi / 2)
    assert math.isnan(fr.cdeg_to_yaw(fr.HDG_UNKNOWN))
    v = fr.velocity_to_cms(np.array([[15.004, -0.016, 1.0]]))
    assert v.dtype == np.int16 and v.tolist() == [[1500, -2, 100]]
    np.testing.assert_allclose(fr.cms_to_velocity(v), [[15.0, -0.02, 1.0]])
    with pytest.raises(InvalidArgumentError, match="400"):
        fr.velocity_to_cms([1.0, 400.0])
    assert fr.metres_to_mm(123.4567).tolist() == 123457
    with pytest.raises(InvalidArgumentError):
        fr.MissionOrigin(95.0, 0.0)
