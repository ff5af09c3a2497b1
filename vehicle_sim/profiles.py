"""Autopilot profiles: what the simulated autopilot accepts and how its guided targets respond.

Theory of operation: a profile (``SimConfig.profile``) selects

* ``"fwswarm"`` (default) -- the project's own autopilot: SET_POSITION_TARGET_LOCAL_NED forward
  speed + yaw rate (BODY_NED, mask 1479) and velocity vector (LOCAL_NED, mask 3527) setpoints, and
  the GUIDED_CHANGE_* commands, all applied at once (course law ``wrap(chi - phi) / GUID_CRS_TAU``,
  speed hold ``GUID_SPD_TAU``; the heading command's param3 caps the lateral acceleration);
* ``"arduplane"`` -- only what ArduPlane 4.x accepts in GUIDED (``mavlink.md`` §2.1): velocity
  setpoints are ignored without an ACK, COMMAND_INT GUIDED_CHANGE_HEADING / _SPEED / _ALTITUDE are
  accepted, and they respond like the measured SITL ArduPlane (``tests/data/arduplane-guided``):
  :class:`GuidedResponse` holds the fitted constants.

The response model of the arduplane profile (all in :mod:`vehicle_sim.model`):

* heading: bank cap ``min(atan(max(param3, 0.05) / g), ROLL_LIMIT_DEG)``; bank =
  ``cap clip(err / err_sat)`` with ``err_sat = cap / (k0 (cap / 27 deg)^p)`` (a proportional
  heading law whose gain grows slowly with the cap), flown as ``g tan(bank_eff bank) / v`` after a
  first-order roll-in lag ``tau_r``: the achieved turn rate is ~60-75 % of what the bank implies;
* speed: the speed target slews towards the command at ``speed_up`` / ``speed_down`` m/s^2
  (TECS), or slower when CHANGE_SPEED's param3 asks for less (measured: 0.8 x param3 up, 1.2 x
  param3 down), and the airspeed follows with time constant ``speed_tau``;
* altitude: param3 = 0 climbs at TECS_CLMB_MAX / sinks at TECS_SINK_MAX; param3 > 0 creeps at
  ``alt_creep`` x param3 m/s (what the SITL did: 4 m in 60 s for param3 = 2);
* loiter (DO_REPOSITION, LOITER, RTL): clockwise circle of ``loiter_factor`` x WP_LOITER_RAD
  (96.7 m flown for WP_LOITER_RAD 80).

Targets persist until GUIDED is re-entered and never time out (ArduPlane has no setpoint timeout).

``"arduplane-sitl"`` is the arduplane profile plus the ways a set of real ArduPlane SITL instances differs
from one simulator serving many aircraft (:data:`SITL_QUIRKS`, each switchable with
``SimConfig.sitl_quirks``; ``docs/scale.md`` "Flying it against ArduPlane SITL"):

* ``own_origin`` -- LOCAL_POSITION_NED (and HOME_POSITION's x, y) about the aircraft's own home (its start),
  as each SITL instance's EKF origin is its own home (``GCS_MAVLink`` ``send_local_position`` reports
  ``AP_AHRS::get_relative_position_NED_origin``), not the mission's frame; GLOBAL_POSITION_INT is unchanged;
* ``boot_clock`` -- every aircraft's ``time_boot_ms`` (and SYSTEM_TIME's) counts from its own boot: a seeded
  offset of 5-65 s, not a multiple of the frame period, so reports of one frame do not line up across
  aircraft (SYSTEM_TIME's Unix time stays common);
* ``no_adsb`` -- no ADSB_VEHICLE: separate SITL instances do not hear each other (no simulated ADSB
  receiver);
* ``eas2tas`` -- GUIDED_CHANGE_SPEED / DO_CHANGE_SPEED and AIRSPEED_MIN / MAX are airspeed (EAS) while the
  aircraft flies true airspeed = ``SimConfig.eas2tas`` x EAS over the ground (no wind): VFR_HUD reports
  airspeed = EAS and groundspeed = TAS (1.066 at the measured SITL's altitude);
* ``shared_uid`` -- AUTOPILOT_VERSION's ``uid`` is 0 and ``uid2`` the machine's id, the same for every
  aircraft: ArduPilot sends ``uid = 0`` and fills ``uid2`` from ``hal.util->get_system_id_unformatted``,
  which SITL reads from ``/etc/machine-id`` -- one file for every instance on a machine
  (:data:`SITL_MACHINE_ID`, a made-up id, stands for it);
* ``sitl_streams`` -- ArduPlane's default streams on every link (:data:`SITL_STREAMS`): each peer, the ground
  station's port as the controller's, gets every message of ArduPlane's stream groups at the group's default
  rate (1 Hz for every group on ArduPlane: ``AP_MAV_DEFAULT_STREAM_RATE_*`` in ``GCS_MAVLink_Parameters.cpp``),
  ArduPilot's own messages (AHRS, AHRS2, MEMINFO, SIMSTATE, WIND, AOA_SSA, ESC_TELEMETRY_1_TO_4, ...)
  included, until that peer turns them off as ArduPilot lets it: REQUEST_DATA_STREAM for a group (rate 0 =
  off; MAV_DATA_STREAM_ALL for every group) or SET_MESSAGE_INTERVAL per message. The mix and rates are those of
  the recording in ``tests/data/arduplane-sitl-run`` (``tests/vehicle_sim/test_sitl_streams.py`` holds them
  within 10 %); the values are plausible (attitude, position, speeds from the model; sensors at rest values),
  not a sensor model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.airframe import G0

__all__ = ["PROFILES", "SITL_QUIRKS", "SITL_MACHINE_ID", "SITL_STREAMS", "SITL_NAV_ONLY", "GuidedResponse",
           "ARDUPLANE_RESPONSE", "heading_response",
           "speed_slew"]

PROFILES = ("fwswarm", "arduplane", "arduplane-sitl")
SITL_QUIRKS = ("own_origin", "boot_clock", "no_adsb", "eas2tas", "shared_uid", "sitl_streams")
"""What ``arduplane-sitl`` adds to ``arduplane`` (all of them by default; see the module docstring)."""
SITL_MACHINE_ID = b"3f0b6c2e9a5d4e71"
"""The ``/etc/machine-id`` the ``shared_uid`` behaviour reports (first 16 of its 32 hex digits, as ASCII)."""

# MAV_DATA_STREAM ids of ArduPilot's stream groups (MAVn_* / SRn_* parameters of a port)
_RAW_SENSORS, _EXT_STAT, _RC_CHANNELS, _POSITION, _EXTRA1, _EXTRA2, _EXTRA3 = 1, 2, 3, 6, 10, 11, 12
SITL_STREAMS: dict[str, tuple[int, float]] = {
    # MAVn_RAW_SENS
    "RAW_IMU": (_RAW_SENSORS, 1.0), "SCALED_IMU2": (_RAW_SENSORS, 1.0), "SCALED_IMU3": (_RAW_SENSORS, 1.0),
    "SCALED_PRESSURE": (_RAW_SENSORS, 1.0), "SCALED_PRESSURE2": (_RAW_SENSORS, 1.0), "AIRSPEED": (_RAW_SENSORS, 1.0),
    # MAVn_EXT_STAT
    "SYS_STATUS": (_EXT_STAT, 1.0), "POWER_STATUS": (_EXT_STAT, 1.0), "MEMINFO": (_EXT_STAT, 1.0),
    "MISSION_CURRENT": (_EXT_STAT, 1.0), "GPS_RAW_INT": (_EXT_STAT, 1.0), "NAV_CONTROLLER_OUTPUT": (_EXT_STAT, 1.0),
    "POSITION_TARGET_GLOBAL_INT": (_EXT_STAT, 1.0),
    # MAVn_RC_CHAN
    "SERVO_OUTPUT_RAW": (_RC_CHANNELS, 1.0), "RC_CHANNELS": (_RC_CHANNELS, 1.0),
    # MAVn_POSITION
    "GLOBAL_POSITION_INT": (_POSITION, 1.0), "LOCAL_POSITION_NED": (_POSITION, 1.0),
    # MAVn_EXTRA1
    "ATTITUDE": (_EXTRA1, 1.0), "SIMSTATE": (_EXTRA1, 1.0), "AHRS2": (_EXTRA1, 1.0), "AOA_SSA": (_EXTRA1, 1.0),
    "ESC_TELEMETRY_1_TO_4": (_EXTRA1, 1.0),
    # MAVn_EXTRA2
    "VFR_HUD": (_EXTRA2, 1.0),
    # MAVn_EXTRA3 (TERRAIN_REQUEST: SITL asks for terrain blocks nobody serves, about every other second)
    "AHRS": (_EXTRA3, 1.0), "WIND": (_EXTRA3, 1.0), "SYSTEM_TIME": (_EXTRA3, 1.0), "TERRAIN_REPORT": (_EXTRA3, 1.0),
    "TERRAIN_REQUEST": (_EXTRA3, 0.5), "BATTERY_STATUS": (_EXTRA3, 1.0), "EKF_STATUS_REPORT": (_EXTRA3, 1.0),
    "VIBRATION": (_EXTRA3, 1.0),
}
"""ArduPlane's default streams (``sitl_streams``): message -> (its MAV_DATA_STREAM group, default rate in Hz).
HEARTBEAT (1 Hz) is no stream; ADSB_VEHICLE (MAVn_ADSB) is sent only with traffic, which SITL has none of."""
SITL_NAV_ONLY = frozenset({"NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT"})
"""Streams ArduPlane sends only in a navigating mode (not in MANUAL: 30 s of the recording's ground phase)."""


@dataclass(frozen=True)
class GuidedResponse:
    """Fitted response of ArduPlane's GUIDED mode (SITL 4.7.0-dev, 22 m/s; ``profiles`` docstring).

    Attributes:
        accel_floor: smallest heading param3 (m/s^2); ArduPlane raises 0 to this.
        k0: heading law gain (rad bank per rad error) at a 27 deg bank cap.
        k_exp: exponent of the gain's growth with the bank cap.
        bank_eff: turn rate = g tan(bank_eff bank) / v.
        tau_r: roll-in lag of the turn rate (s).
        speed_up: largest speed-target slew up (m/s^2).
        speed_down: largest speed-target slew down (m/s^2).
        up_per_param3: speed-target slew up per m/s^2 of CHANGE_SPEED param3.
        down_per_param3: speed-target slew down per m/s^2 of param3.
        speed_tau: airspeed time constant behind the target (s).
        alt_creep: climb rate per unit of CHANGE_ALTITUDE param3 (m/s per m/s).
        loiter_factor: flown loiter radius / WP_LOITER_RAD.
        loiter_tau: course time constant of the loiter path (s).
    """

    accel_floor: float = 0.05
    k0: float = 0.8
    k_exp: float = 0.25
    bank_eff: float = 0.8
    tau_r: float = 0.3
    speed_up: float = 0.93
    speed_down: float = 0.74
    up_per_param3: float = 0.8
    down_per_param3: float = 1.2
    speed_tau: float = 2.5
    alt_creep: float = 0.0325
    loiter_factor: float = 1.21
    loiter_tau: float = 3.0


ARDUPLANE_RESPONSE = GuidedResponse()


def heading_response(param3: float, roll_limit_deg: float, r: GuidedResponse = ARDUPLANE_RESPONSE
                     ) -> tuple[float, float]:
    """Lateral-acceleration cap (m/s^2, = g tan(bank cap)) and err_sat (rad) of a heading command.

    Args:
        param3: GUIDED_CHANGE_HEADING param3 (m/s^2); NaN or below the floor counts as the floor.
        roll_limit_deg: ROLL_LIMIT_DEG.
        r: the fitted response.
    """
    a = param3 if param3 > r.accel_floor else r.accel_floor  # NaN -> floor, like ArduPlane's MAX()
    cap = min(math.atan(a / G0), math.radians(min(max(roll_limit_deg, 1.0), 89.0)))
    gain = r.k0 * (cap / math.radians(27.0)) ** r.k_exp
    return G0 * math.tan(cap), cap / gain


def speed_slew(param3: float, r: GuidedResponse = ARDUPLANE_RESPONSE) -> tuple[float, float]:
    """Speed-target slew limits (up, down) in m/s^2 for a CHANGE_SPEED with ``param3`` (0/NaN: TECS's)."""
    if not param3 > 0 or not math.isfinite(param3):
        return r.speed_up, r.speed_down
    return min(r.up_per_param3 * param3, r.speed_up), min(r.down_per_param3 * param3, r.speed_down)
