"""The one place for coordinate-frame and unit conversions between the paper's plane and MAVLink.

Conventions
-----------
* **Paper / simulator plane: ENU.**  ``x`` east, ``y`` north, ``z`` up, metres.  Heading ``phi`` is measured
  counter-clockwise from east, radians (``phi = 0`` flies east, ``phi = pi/2`` flies north).
* **MAVLink: NED.**  ``x`` north, ``y`` east, ``z`` down, metres.  Yaw is measured clockwise from north,
  radians (``yaw = 0`` north, ``yaw = pi/2`` east).  ``yaw = pi/2 - phi``; rates flip sign.
* **Geodetic:** WGS-84 latitude/longitude in degrees (float) or degE7 (int32, MAVLink ``*_INT``), altitude
  in metres AMSL (float) or millimetres (int32).

Local tangent plane
-------------------
ENU metres <-> lat/lon about a mission origin ``(lat0, lon0, alt0)`` uses an equirectangular projection
with WGS-84 radii of curvature at ``lat0``: north = ``M(lat0) * dlat``, east = ``N(lat0) cos(lat) * dlon``
with ``cos`` taken at the point's own latitude (which halves the error of a constant ``cos(lat0)``).
Latitude depends on north only, so the map is exactly invertible (float round trip error ~1e-9 m).
Against an exact geodetic -> ECEF -> ENU transform the horizontal error is dominated by meridian
convergence, ~``east**2 * tan(lat0) / (2 R)``: measured max 2.0 m at lat 45 deg and 3.4 m at lat 60 deg
over the ±5 km square (corners 7.1 km out), 1 mm at the equator (checked in
``tests/protocol/test_frames.py``).  Fine for formation geometry at swarm scales, not for survey work;
every fwswarm component uses these same functions, so sim and GCS agree exactly.
Altitude is ``alt0 + up`` (the ~2 m curvature drop at 5 km is ignored).
degE7 quantisation is 1e-7 deg (~11 mm north).

All functions accept scalars or numpy arrays and are vectorised; vectors are ``[..., 2]`` or ``[..., 3]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from .errors import InvalidArgumentError

__all__ = [
    "WGS84_A",
    "WGS84_F",
    "HDG_UNKNOWN",
    "enu_to_ned",
    "ned_to_enu",
    "wrap_pi",
    "heading_to_yaw",
    "yaw_to_heading",
    "heading_rate_to_yaw_rate",
    "yaw_rate_to_heading_rate",
    "MissionOrigin",
    "enu_to_latlon",
    "latlon_to_enu",
    "enu_to_latlon_e7",
    "latlon_e7_to_enu",
    "yaw_to_cdeg",
    "cdeg_to_yaw",
    "velocity_to_cms",
    "cms_to_velocity",
    "adsb_rows_to_enu",
    "metres_to_mm",
]

#: WGS-84 semi-major axis (m).
WGS84_A = 6378137.0
#: WGS-84 flattening.
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)
#: GLOBAL_POSITION_INT ``hdg`` value meaning "unknown" (UINT16_MAX).
HDG_UNKNOWN = 65535


def _vec(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] not in (2, 3):
        raise InvalidArgumentError(f"expected a vector array of shape [..., 2] or [..., 3], got {a.shape}")
    return a


def enu_to_ned(v_enu: Any) -> np.ndarray:
    """Convert ENU vectors (east, north[, up]) to NED (north, east[, down]).

    Args:
        v_enu: array [..., 2] or [..., 3] in ENU (any unit: m, m/s, m/s^2).

    Returns:
        Array of the same shape in NED.

    Raises:
        InvalidArgumentError: if the last axis is not 2 or 3.
    """
    a = _vec(v_enu)
    out = a[..., [1, 0, 2][: a.shape[-1]]].copy()
    if a.shape[-1] == 3:
        out[..., 2] = -out[..., 2]
    return out


def ned_to_enu(v_ned: Any) -> np.ndarray:
    """Convert NED vectors (north, east[, down]) to ENU (east, north[, up]).

    Args:
        v_ned: array [..., 2] or [..., 3] in NED.

    Returns:
        Array of the same shape in ENU.

    Raises:
        InvalidArgumentError: if the last axis is not 2 or 3.
    """
    return enu_to_ned(v_ned)  # the swap is an involution


def wrap_pi(angle: Any) -> Any:
    """Wrap angles to ``(-pi, pi]`` (radians); scalars stay scalars."""
    a = np.asarray(angle, dtype=np.float64)
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return float(w) if w.ndim == 0 else w


def heading_to_yaw(phi: Any) -> Any:
    """Paper heading (CCW from east, rad) -> MAVLink yaw (CW from north, rad), wrapped to (-pi, pi]."""
    return wrap_pi(np.pi / 2.0 - np.asarray(phi, dtype=np.float64))


def yaw_to_heading(yaw: Any) -> Any:
    """MAVLink yaw (CW from north, rad) -> paper heading (CCW from east, rad), wrapped to (-pi, pi]."""
    return wrap_pi(np.pi / 2.0 - np.asarray(yaw, dtype=np.float64))


def heading_rate_to_yaw_rate(dphi: Any) -> Any:
    """Heading rate (CCW positive, rad/s) -> yaw rate (CW positive, rad/s): the sign flips."""
    r = -np.asarray(dphi, dtype=np.float64)
    return float(r) if r.ndim == 0 else r


def yaw_rate_to_heading_rate(yaw_rate: Any) -> Any:
    """Yaw rate (CW positive, rad/s) -> heading rate (CCW positive, rad/s): the sign flips."""
    return heading_rate_to_yaw_rate(yaw_rate)


@dataclass(frozen=True)
class MissionOrigin:
    """Geodetic origin of the mission's local ENU plane.

    Attributes:
        lat0: origin latitude (deg, WGS-84), in [-89, 89].
        lon0: origin longitude (deg), in [-180, 180].
        alt0: origin altitude (m AMSL).
    """

    lat0: float
    lon0: float
    alt0: float = 0.0

    def __post_init__(self) -> None:
        if not -89.0 <= self.lat0 <= 89.0:
            raise InvalidArgumentError(f"lat0 must be within [-89, 89] deg, got {self.lat0}")
        if not -180.0 <= self.lon0 <= 180.0:
            raise InvalidArgumentError(f"lon0 must be within [-180, 180] deg, got {self.lon0}")

    @property
    def metres_per_deg(self) -> tuple[float, float]:
        """(metres per degree north, metres per degree of longitude at the equator of the ``N`` sphere).

        East metres per degree of longitude at latitude ``lat`` are ``metres_per_deg[1] * cos(lat)``.
        """
        phi = math.radians(self.lat0)
        s2 = 1.0 - _E2 * math.sin(phi) ** 2
        m_rad = WGS84_A * (1.0 - _E2) / s2**1.5
        n_rad = WGS84_A / math.sqrt(s2)
        return math.radians(m_rad), math.radians(n_rad)


def enu_to_latlon(xyz_enu: Any, origin: MissionOrigin) -> np.ndarray:
    """Local ENU metres -> (lat deg, lon deg[, alt m AMSL]).

    Args:
        xyz_enu: array [..., 2] (east, north) or [..., 3] (east, north, up), metres.
        origin: the mission origin.

    Returns:
        Array of the same shape: ``[..., 0]`` latitude deg, ``[..., 1]`` longitude deg (wrapped to
        [-180, 180)), ``[..., 2]`` altitude m AMSL if given.
    """
    a = _vec(xyz_enu)
    m_n, m_e = origin.metres_per_deg
    out = np.empty_like(a)
    lat = origin.lat0 + a[..., 1] / m_n
    out[..., 0] = lat
    out[..., 1] = np.mod(origin.lon0 + a[..., 0] / (m_e * np.cos(np.radians(lat))) + 180.0, 360.0) - 180.0
    if a.shape[-1] == 3:
        out[..., 2] = origin.alt0 + a[..., 2]
    return out


def latlon_to_enu(latlon: Any, origin: MissionOrigin) -> np.ndarray:
    """(lat deg, lon deg[, alt m AMSL]) -> local ENU metres (inverse of :func:`enu_to_latlon`).

    Args:
        latlon: array [..., 2] or [..., 3].
        origin: the mission origin.

    Returns:
        Array of the same shape: east m, north m[, up m].
    """
    a = _vec(latlon)
    m_n, m_e = origin.metres_per_deg
    out = np.empty_like(a)
    dlon = np.mod(a[..., 1] - origin.lon0 + 180.0, 360.0) - 180.0
    out[..., 0] = dlon * m_e * np.cos(np.radians(a[..., 0]))
    out[..., 1] = (a[..., 0] - origin.lat0) * m_n
    if a.shape[-1] == 3:
        out[..., 2] = a[..., 2] - origin.alt0
    return out


def enu_to_latlon_e7(xy_enu: Any, origin: MissionOrigin) -> tuple[np.ndarray, np.ndarray]:
    """Local ENU metres -> (lat degE7, lon degE7) as int32 arrays (rounded to nearest).

    Args:
        xy_enu: array [..., 2] or [..., 3] (the up component is ignored), metres.
        origin: the mission origin.

    Returns:
        ``(lat_e7, lon_e7)`` int32 arrays of shape ``[...]``.
    """
    ll = enu_to_latlon(_vec(xy_enu)[..., :2], origin)
    return (np.rint(ll[..., 0] * 1e7).astype(np.int32), np.rint(ll[..., 1] * 1e7).astype(np.int32))


def latlon_e7_to_enu(lat_e7: Any, lon_e7: Any, origin: MissionOrigin) -> np.ndarray:
    """(lat degE7, lon degE7) -> local ENU (east, north) metres, array [..., 2].

    Args:
        lat_e7: latitude in 1e-7 deg (int).
        lon_e7: longitude in 1e-7 deg (int).
        origin: the mission origin.

    Returns:
        Array [..., 2] of (east m, north m).
    """
    lat = np.asarray(lat_e7, dtype=np.float64) * 1e-7
    lon = np.asarray(lon_e7, dtype=np.float64) * 1e-7
    return latlon_to_enu(np.stack([lat, lon], axis=-1), origin)


def yaw_to_cdeg(yaw: Any) -> Any:
    """MAVLink yaw (rad, CW from north) -> ``hdg`` in centidegrees 0..35999 (uint16).

    Args:
        yaw: yaw angle(s), radians (any range).

    Returns:
        uint16 array (or int for scalars), rounded to the nearest centidegree.
    """
    c = np.mod(np.rint(np.degrees(np.asarray(yaw, dtype=np.float64)) * 100.0), 36000.0).astype(np.uint16)
    return int(c) if c.ndim == 0 else c


def cdeg_to_yaw(cdeg: Any) -> Any:
    """``hdg`` centidegrees -> yaw (rad) wrapped to (-pi, pi]; :data:`HDG_UNKNOWN` becomes NaN."""
    c = np.asarray(cdeg, dtype=np.float64)
    y = np.where(c == HDG_UNKNOWN, np.nan, wrap_pi(np.radians(c / 100.0)))
    return float(y) if y.ndim == 0 else y


def velocity_to_cms(v: Any) -> np.ndarray:
    """Velocity (m/s) -> int16 cm/s (GLOBAL_POSITION_INT ``vx/vy/vz``), rounded.

    Args:
        v: velocities in m/s (any shape, e.g. NED [..., 3]).

    Returns:
        int16 array of the same shape.

    Raises:
        InvalidArgumentError: if a value is NaN or beyond +-327.67 m/s.
    """
    c = np.rint(np.asarray(v, dtype=np.float64) * 100.0)
    flat = c.ravel()
    bad = ~np.isfinite(flat) | (np.abs(np.nan_to_num(flat)) > 32767)
    if bad.any():
        value = np.asarray(v, dtype=np.float64).ravel()[int(np.argmax(bad))]
        raise InvalidArgumentError(f"velocity {value!r} m/s does not fit int16 cm/s (|v| <= 327.67 m/s)")
    return c.astype(np.int16)


def cms_to_velocity(cms: Any) -> np.ndarray:
    """int16 cm/s -> float m/s."""
    return np.asarray(cms, dtype=np.float64) / 100.0


def metres_to_mm(alt_m: Any) -> np.ndarray:
    """Altitude/distance (m) -> int32 millimetres (GLOBAL_POSITION_INT ``alt``/``relative_alt``), rounded.

    Raises:
        InvalidArgumentError: if a value is NaN or outside the int32 range.
    """
    c = np.rint(np.asarray(alt_m, dtype=np.float64) * 1000.0)
    if c.size and (not np.all(np.isfinite(c)) or np.abs(c).max() > 2**31 - 1):
        raise InvalidArgumentError("altitude does not fit int32 mm (NaN or |alt| > 2147 km)")
    return c.astype(np.int32)


@njit(cache=True)
def _traffic_enu(rows: np.ndarray, lat0: float, lon0: float, m_n: float, m_e: float, q: np.ndarray,
                 p: np.ndarray, heading: np.ndarray) -> None:
    for k in range(rows.shape[0]):
        lat = rows[k, 1] * 1e-7
        lon = rows[k, 2] * 1e-7
        dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
        q[k, 0] = dlon * m_e * math.cos(math.radians(lat))
        q[k, 1] = (lat - lat0) * m_n
        yaw = math.radians(rows[k, 3] / 100.0)
        yaw = math.pi - (math.pi - yaw) % (2.0 * math.pi)
        h = math.pi / 2.0 - yaw
        h = math.pi - (math.pi - h) % (2.0 * math.pi)
        heading[k] = h
        v = rows[k, 4] / 100.0
        p[k, 0] = v * math.cos(h)
        p[k, 1] = v * math.sin(h)


def adsb_rows_to_enu(rows: np.ndarray, origin: MissionOrigin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ADSB_VEHICLE rows -> what a controller's view needs, compiled (the per-frame hot path).

    Args:
        rows: int64 [T, 5]: ICAO address, lat degE7, lon degE7, heading cdeg, horizontal speed cm/s.
        origin: the mission origin.

    Returns:
        ``(q [T, 2] ENU m, p [T, 2] ENU m/s, heading [T] rad CCW from east)``: the same formulas as
        :func:`latlon_e7_to_enu`, :func:`cdeg_to_yaw` and :func:`yaw_to_heading` (HDG_UNKNOWN is not
        special-cased: fwswarm's autopilots always report a heading).
    """
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    t = rows.shape[0]
    q = np.empty((t, 2))
    p = np.empty((t, 2))
    heading = np.empty(t)
    m_n, m_e = origin.metres_per_deg
    _traffic_enu(rows, origin.lat0, origin.lon0, m_n, m_e, q, p, heading)
    return q, p, heading
