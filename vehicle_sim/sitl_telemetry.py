"""Field arrays of the ArduPlane default-stream messages that only the ``sitl_streams`` behaviour sends.

:data:`vehicle_sim.profiles.SITL_STREAMS` lists what ArduPlane SITL streams on every port by default; the
messages that fwswarm's autopilot does not send otherwise are built here, as MAVLink units, for the aircraft
``idx`` of a frame. They are there to put a real SITL's load and dialect on the link (the ground side must
count them and drop them unread), so their values are plausible rather than modelled: attitude, position,
altitude, speeds and the servo/RC channels from the simulated aircraft; sensors at their at-rest values (1 g
on the z accelerometer, the standard atmosphere's pressure at the altitude, 25 degC); power, memory and battery
constant; no wind; terrain flat at the mission's origin altitude.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from protocol import frames

from .autopilot import Fleet, PlaneMode

__all__ = ["SITL_ONLY", "sitl_fields"]

SITL_ONLY: tuple[str, ...] = (
    "RAW_IMU", "SCALED_IMU2", "SCALED_IMU3", "SCALED_PRESSURE", "SCALED_PRESSURE2", "AIRSPEED", "POWER_STATUS",
    "MEMINFO", "MISSION_CURRENT", "GPS_RAW_INT", "NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT",
    "SERVO_OUTPUT_RAW", "RC_CHANNELS", "SIMSTATE", "AHRS2", "AOA_SSA", "ESC_TELEMETRY_1_TO_4", "AHRS", "WIND",
    "TERRAIN_REPORT", "TERRAIN_REQUEST", "BATTERY_STATUS", "EKF_STATUS_REPORT", "VIBRATION")
"""The :data:`vehicle_sim.profiles.SITL_STREAMS` messages built here (the others are fwswarm's own streams)."""

_TEMP_CDEG = 2500  # cdegC
_EKF_FLAGS = 0x3FF  # attitude, velocity horiz/vert, pos horiz rel/abs, pos vert abs/agl, const pos mode, pred pos


def _pressure_hpa(alt_msl_m: np.ndarray) -> np.ndarray:
    """Standard-atmosphere static pressure (hPa) at ``alt_msl_m`` metres above mean sea level."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_msl_m) ** 5.25588


def sitl_fields(fleet: Fleet, name: str, idx: np.ndarray, time_boot_ms: int) -> dict[str, Any]:
    """Field arrays of ``name`` (one of :data:`SITL_ONLY`) for the aircraft ``idx`` at ``time_boot_ms`` (the
    frame's sim time; each aircraft's own boot offset is added with the ``boot_clock`` behaviour).

    Raises:
        ValueError: ``name`` is not one of :data:`SITL_ONLY`.
    """
    s = fleet.s
    o = fleet.config.origin
    k = len(idx)
    ms = time_boot_ms + (fleet.boot_ms[idx] if "boot_clock" in fleet.quirks else 0)
    us = ms * 1000
    alt = s.alt[idx]
    lat, lon = frames.enu_to_latlon_e7(s.pos[idx], o)
    yaw = frames.heading_to_yaw(s.phi[idx])
    roll = fleet.roll()[idx]
    vel = fleet.ground_velocity()[idx]
    gs = np.hypot(vel[:, 0], vel[:, 1])
    airspeed = s.v[idx] / fleet.tas_ratio
    zacc_mg = -1000
    if name == "RAW_IMU":
        return {"time_usec": us, "xacc": 0, "yacc": 0, "zacc": zacc_mg, "xgyro": 0, "ygyro": 0, "zgyro": 0,
                "xmag": 200, "ymag": 0, "zmag": -400, "id": 0, "temperature": _TEMP_CDEG}
    if name in ("SCALED_IMU2", "SCALED_IMU3"):
        return {"time_boot_ms": ms, "xacc": 0, "yacc": 0, "zacc": zacc_mg, "xgyro": 0, "ygyro": 0, "zgyro": 0,
                "xmag": 200, "ymag": 0, "zmag": -400, "temperature": _TEMP_CDEG}
    if name in ("SCALED_PRESSURE", "SCALED_PRESSURE2"):
        q_hpa = 0.5 * 1.225 * airspeed ** 2 / 100.0 if name == "SCALED_PRESSURE" else np.zeros(k)
        return {"time_boot_ms": ms, "press_abs": _pressure_hpa(o.alt0 + alt), "press_diff": q_hpa,
                "temperature": _TEMP_CDEG, "temperature_press_diff": 0}
    if name == "AIRSPEED":
        return {"id": 0, "airspeed": airspeed, "temperature": _TEMP_CDEG,
                "raw_press": 0.5 * 1.225 * airspeed ** 2, "flags": 0}
    if name == "POWER_STATUS":
        return {"Vcc": 5000, "Vservo": 0, "flags": 0}
    if name == "MEMINFO":
        return {"brkval": 0, "freemem": 65535, "freemem32": 131072}
    if name == "MISSION_CURRENT":
        return {"seq": 0, "total": 0, "mission_state": 1, "mission_mode": 0}
    if name == "GPS_RAW_INT":
        return {"time_usec": us, "fix_type": 6, "lat": lat, "lon": lon, "alt": frames.metres_to_mm(o.alt0 + alt),
                "eph": 121, "epv": 200, "vel": np.rint(gs * 100.0).astype(np.int64),
                "cog": frames.yaw_to_cdeg(yaw), "satellites_visible": 10}
    if name == "NAV_CONTROLLER_OUTPUT":
        cdeg = (frames.yaw_to_cdeg(yaw) // 100).astype(np.int64)
        cdeg = np.where(cdeg > 180, cdeg - 360, cdeg)
        return {"nav_roll": np.degrees(roll), "nav_pitch": 0.0, "nav_bearing": cdeg, "target_bearing": cdeg,
                "wp_dist": 0, "alt_error": s.alt_target[idx] - alt, "aspd_error": 0.0, "xtrack_error": 0.0}
    if name == "POSITION_TARGET_GLOBAL_INT":
        return {"time_boot_ms": ms, "coordinate_frame": 6, "type_mask": 0xFF8, "lat_int": lat, "lon_int": lon,
                "alt": s.alt_target[idx], "vx": 0.0, "vy": 0.0, "vz": 0.0, "afx": 0.0, "afy": 0.0, "afz": 0.0,
                "yaw": 0.0, "yaw_rate": 0.0}
    if name == "SERVO_OUTPUT_RAW":
        thr = np.where(s.armed[idx] & (s.mode[idx] != PlaneMode.MANUAL), 1500, 1000)
        ail = np.clip(1500 + np.rint(500.0 * roll / np.radians(45.0)), 1000, 2000).astype(np.int64)
        return {"time_usec": us & 0xFFFFFFFF, "port": 0, "servo1_raw": ail, "servo2_raw": 1500, "servo3_raw": thr,
                "servo4_raw": 1500, "servo5_raw": 0, "servo6_raw": 0, "servo7_raw": 0, "servo8_raw": 0}
    if name == "RC_CHANNELS":
        out: dict[str, Any] = {"time_boot_ms": ms, "chancount": 16, "rssi": 255}
        for c in range(1, 19):
            out[f"chan{c}_raw"] = (1000 if c == 3 else 1500) if c <= 16 else 0
        return out
    if name == "SIMSTATE":
        return {"roll": roll, "pitch": 0.0, "yaw": yaw, "xacc": 0.0, "yacc": 0.0, "zacc": -9.80665, "xgyro": 0.0,
                "ygyro": 0.0, "zgyro": 0.0, "lat": lat, "lng": lon}
    if name == "AHRS2":
        return {"roll": roll, "pitch": 0.0, "yaw": yaw, "altitude": o.alt0 + alt, "lat": lat, "lng": lon}
    if name == "AOA_SSA":
        return {"time_usec": us, "AOA": 0.0, "SSA": 0.0}
    if name == "ESC_TELEMETRY_1_TO_4":
        return {"temperature": np.zeros((k, 4), dtype=np.int64), "voltage": np.zeros((k, 4), dtype=np.int64),
                "current": np.zeros((k, 4), dtype=np.int64), "totalcurrent": np.zeros((k, 4), dtype=np.int64),
                "rpm": np.zeros((k, 4), dtype=np.int64), "count": np.zeros((k, 4), dtype=np.int64)}
    if name == "AHRS":
        return {"omegaIx": 0.0, "omegaIy": 0.0, "omegaIz": 0.0, "accel_weight": 0.0, "renorm_val": 0.0,
                "error_rp": 0.002, "error_yaw": 0.002}
    if name == "WIND":
        return {"direction": 0.0, "speed": 0.0, "speed_z": 0.0}
    if name == "TERRAIN_REPORT":
        return {"lat": lat, "lon": lon, "spacing": 100, "terrain_height": 0.0, "current_height": alt, "pending": 0,
                "loaded": 0}
    if name == "TERRAIN_REQUEST":
        return {"lat": lat, "lon": lon, "grid_spacing": 100, "mask": 0xFFFFFFFFFFFFFF}
    if name == "BATTERY_STATUS":
        volts = np.full((k, 10), 65535, dtype=np.int64)
        volts[:, 0] = 12600
        return {"id": 0, "battery_function": 0, "type": 0, "temperature": 32767, "voltages": volts,
                "current_battery": -1, "current_consumed": -1, "energy_consumed": -1, "battery_remaining": -1}
    if name == "EKF_STATUS_REPORT":
        return {"flags": _EKF_FLAGS, "velocity_variance": 0.01, "pos_horiz_variance": 0.01,
                "pos_vert_variance": 0.01, "compass_variance": 0.01, "terrain_alt_variance": 0.0,
                "airspeed_variance": 0.0}
    if name == "VIBRATION":
        return {"time_usec": us, "vibration_x": 0.01, "vibration_y": 0.01, "vibration_z": 0.01, "clipping_0": 0,
                "clipping_1": 0, "clipping_2": 0}
    raise ValueError(f"no SITL builder for message {name!r}")
