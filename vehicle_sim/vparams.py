"""Autopilot parameters: a fixed table of named parameters with ranges, one value per aircraft.

Theory of operation: the table (:func:`make_param_table`) is built once per simulator from the
airframe limits and the config, and never changes afterwards (the MAVLink parameter protocol
requires a stable table). Values live in one float64 matrix ``values[N, P]`` so the physics loop
reads whole columns (e.g. every aircraft's AIRSPEED_MAX) without Python loops. On the wire the
values are sent as float32 with ArduPilot's C-cast convention (integers as their float value).
A PARAM_SET outside ``[min, max]``, non-finite, non-integral for an integer parameter, or that
would make AIRSPEED_MIN >= AIRSPEED_MAX is refused: the value is left unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .airframe import AirframeLimits

__all__ = ["ParamSpec", "ParamTable", "ParamStore", "make_param_table", "REAL32", "INT32", "UINT8"]

REAL32 = 9
"""MAV_PARAM_TYPE_REAL32."""
INT32 = 6
"""MAV_PARAM_TYPE_INT32."""
UINT8 = 1
"""MAV_PARAM_TYPE_UINT8."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter.

    Attributes:
        name: MAVLink param_id (<= 16 characters).
        default: default value.
        lo: smallest accepted value.
        hi: largest accepted value.
        ptype: MAV_PARAM_TYPE (REAL32, INT32 or UINT8).
        units: unit text for the docs.
        doc: what it does.
    """

    name: str
    default: float
    lo: float
    hi: float
    ptype: int
    units: str
    doc: str

    def __post_init__(self) -> None:
        if not 1 <= len(self.name) <= 16:
            raise ValueError(f"param name {self.name!r} must be 1..16 characters")
        if not self.lo <= self.default <= self.hi:
            raise ValueError(f"param {self.name}: default {self.default} outside [{self.lo}, {self.hi}]")


class ParamTable:
    """An ordered, immutable set of :class:`ParamSpec` with name -> index lookup."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        self.specs: tuple[ParamSpec, ...] = tuple(specs)
        self.index: dict[str, int] = {s.name: k for k, s in enumerate(self.specs)}
        if len(self.index) != len(self.specs):
            raise ValueError("duplicate parameter names")

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self.index


def make_param_table(limits: AirframeLimits, *, adsb_radius: float = 5.0, adsb_max: int = 25,
                     sp_timeout: float = 1.0, tau_v: float = 0.05, rate: float = 10.0,
                     tkoff_alt: float = 100.0) -> ParamTable:
    """Build the parameter table.

    Args:
        limits: airframe limits; the speed and turn-radius parameters may only tighten them.
        adsb_radius: default ADSB_LIST_RADIUS (m).
        adsb_max: default ADSB_LIST_MAX.
        sp_timeout: default GUID_SP_TIMEOUT (s).
        tau_v: default GUID_SPD_TAU (s).
        rate: telemetry frame rate (Hz); default rate of the fast streams and upper bound of all.
        tkoff_alt: default TKOFF_ALT (m; ArduPlane's default is 50, the measured SITL had 100).

    Returns:
        The table (see the module docstring for the refusal rules).
    """
    v0, v1, r0 = limits.v_min, limits.v_max, limits.r_min
    fast = min(rate, 50.0)
    specs = [
        ParamSpec("AIRSPEED_MIN", v0, v0, v1, REAL32, "m/s", "lowest forward speed the autopilot commands"),
        ParamSpec("AIRSPEED_MAX", v1, v0, v1, REAL32, "m/s", "highest forward speed the autopilot commands"),
        ParamSpec("TURN_RADIUS_MIN", r0, r0, 1000.0 * r0, REAL32, "m", "minimum turn radius (turn rate <= v/R)"),
        ParamSpec("GUID_SP_TIMEOUT", sp_timeout, 0.0, 3600.0, REAL32, "s",
                  "GUIDED setpoint timeout before failsafe (0 disables)"),
        ParamSpec("GUID_FS_ACTION", 0, 0, 1, UINT8, "",
                  "setpoint-timeout action: 0 hold course and speed, 1 loiter at minimum radius"),
        ParamSpec("GUID_SPD_TAU", tau_v, 1e-3, 100.0, REAL32, "s", "speed-hold time constant tau_v"),
        ParamSpec("GUID_CRS_TAU", 0.5, 1e-3, 100.0, REAL32, "s",
                  "course-hold time constant: turn rate = wrap(course_sp - phi) / tau"),
        ParamSpec("GUID_SPD_TOL", 0.05, 0.0, 10.0, REAL32, "m/s",
                  "speed setpoints up to this far outside [AIRSPEED_MIN, AIRSPEED_MAX] are clamped, "
                  "beyond it rejected"),
        ParamSpec("GUID_RATE_MAX", 10.0, 0.0, 100.0, REAL32, "rad/s",
                  "yaw-rate setpoints beyond this are rejected (smaller ones are saturated)"),
        ParamSpec("ADSB_LIST_RADIUS", adsb_radius, 0.0, 1e6, REAL32, "m", "traffic report radius"),
        ParamSpec("ADSB_LIST_MAX", adsb_max, 0, 100, INT32, "", "traffic reports per receiver per frame"),
        ParamSpec("AIRSPEED_CRUISE", 0.5 * (v0 + v1), v0, v1, REAL32, "m/s",
                  "speed flown in LOITER, RTL, AUTO and CIRCLE (GUIDED keeps its speed target)"),
        ParamSpec("ROLL_LIMIT_DEG", 65.0, 1.0, 89.0, REAL32, "deg", "bank limit (arduplane profile turn cap)"),
        ParamSpec("WP_LOITER_RAD", 4.0 * r0, r0, 1000.0 * r0, REAL32, "m",
                  "loiter radius (LOITER, DO_REPOSITION, end of AUTO); flown at about 1.2x, like ArduPlane"),
        ParamSpec("RTL_RADIUS", 0.0, 0.0, 1000.0 * r0, REAL32, "m", "RTL loiter radius (0: WP_LOITER_RAD)"),
        ParamSpec("WP_RADIUS", 2.0 * r0, 0.1 * r0, 1000.0 * r0, REAL32, "m", "AUTO waypoint acceptance radius"),
        ParamSpec("TECS_CLMB_MAX", 5.0, 0.1, 100.0, REAL32, "m/s", "climb rate of an altitude change at param3 = 0"),
        ParamSpec("TECS_SINK_MAX", 5.0, 0.1, 100.0, REAL32, "m/s", "sink rate of an altitude change at param3 = 0"),
        ParamSpec("TKOFF_ALT", tkoff_alt, 0.0, 200.0, REAL32, "m", "TAKEOFF mode: altitude above home it climbs to"),
        ParamSpec("TKOFF_DIST", 200.0, 0.0, 500.0, REAL32, "m",
                  "TAKEOFF mode: loiter centre this far ahead of the take-off point (ArduPlane's default)"),
        ParamSpec("FENCE_ENABLE", 1, 0, 1, UINT8, "", "check the exclusion fences (the mission's obstacles)"),
        ParamSpec("FENCE_ACTION", 0, 0, 1, UINT8, "", "on a fence breach: 0 report only, 1 RTL"),
        ParamSpec("SR0_EXT_STAT", 1.0, 0.0, fast, REAL32, "Hz", "default rate of SYS_STATUS"),
        ParamSpec("SR0_POSITION", fast, 0.0, fast, REAL32, "Hz",
                  "default rate of GLOBAL_POSITION_INT, LOCAL_POSITION_NED"),
        ParamSpec("SR0_EXTRA1", fast, 0.0, fast, REAL32, "Hz", "default rate of ATTITUDE"),
        ParamSpec("SR0_EXTRA2", fast, 0.0, fast, REAL32, "Hz", "default rate of VFR_HUD"),
        ParamSpec("SR0_EXTRA3", 1.0, 0.0, fast, REAL32, "Hz", "default rate of SYSTEM_TIME"),
        ParamSpec("SR0_ADSB", fast, 0.0, fast, REAL32, "Hz", "default rate of ADSB_VEHICLE traffic"),
    ]
    return ParamTable(specs)


class ParamStore:
    """Parameter values of N aircraft: ``values[N, P]`` float64.

    Args:
        table: the parameter table.
        n: number of aircraft.
    """

    def __init__(self, table: ParamTable, n: int) -> None:
        self.table = table
        self.values = np.tile(np.array([s.default for s in table.specs], dtype=np.float64), (n, 1))
        self.version = 0
        """Incremented on every successful set (lets caches of derived arrays refresh)."""

    def col(self, name: str) -> np.ndarray:
        """Column view [N] of one parameter (do not write to it; use :meth:`set`)."""
        return self.values[:, self.table.index[name]]

    def get(self, i: int, name: str) -> float:
        """Value of parameter ``name`` of aircraft ``i``."""
        return float(self.values[i, self.table.index[name]])

    def check(self, i: int, name: str, value: float) -> str | None:
        """Return why ``value`` cannot be set on aircraft ``i`` (``None`` if it can)."""
        if name not in self.table.index:
            return f"unknown parameter {name!r}"
        spec = self.table.specs[self.table.index[name]]
        if not math.isfinite(value):
            return f"{name}: {value} is not finite"
        tol = 1e-6 * max(1.0, abs(spec.lo), abs(spec.hi))  # float32 wire rounding
        if not spec.lo - tol <= value <= spec.hi + tol:
            return f"{name}: {value:g} outside [{spec.lo:g}, {spec.hi:g}] {spec.units}".rstrip()
        if spec.ptype != REAL32 and value != round(value):
            return f"{name}: {value:g} is not an integer"
        if name == "AIRSPEED_MIN" and value >= self.get(i, "AIRSPEED_MAX"):
            return f"AIRSPEED_MIN {value:g} must be below AIRSPEED_MAX {self.get(i, 'AIRSPEED_MAX'):g}"
        if name == "AIRSPEED_MAX" and value <= self.get(i, "AIRSPEED_MIN"):
            return f"AIRSPEED_MAX {value:g} must be above AIRSPEED_MIN {self.get(i, 'AIRSPEED_MIN'):g}"
        return None

    def set(self, i: int, name: str, value: float) -> str | None:
        """Set a parameter if allowed.

        Args:
            i: aircraft index.
            name: parameter name.
            value: new value (float32 on the wire: compared after rounding to float32 precision).

        Returns:
            ``None`` on success, else the reason for refusing (the value is unchanged).
        """
        why = self.check(i, name, value)
        if why is not None:
            return why
        spec = self.table.specs[self.table.index[name]]
        value = min(max(value, spec.lo), spec.hi)
        self.values[i, self.table.index[name]] = round(value) if spec.ptype != REAL32 else value
        self.version += 1
        return None
