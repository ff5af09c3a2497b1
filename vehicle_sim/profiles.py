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
  (:data:`SITL_MACHINE_ID`, a made-up id, stands for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.airframe import G0

__all__ = ["PROFILES", "SITL_QUIRKS", "SITL_MACHINE_ID", "GuidedResponse", "ARDUPLANE_RESPONSE", "heading_response",
           "speed_slew"]

PROFILES = ("fwswarm", "arduplane", "arduplane-sitl")
SITL_QUIRKS = ("own_origin", "boot_clock", "no_adsb", "eas2tas", "shared_uid")
"""What ``arduplane-sitl`` adds to ``arduplane`` (all of them by default; see the module docstring)."""
SITL_MACHINE_ID = b"3f0b6c2e9a5d4e71"
"""The ``/etc/machine-id`` the ``shared_uid`` behaviour reports (first 16 of its 32 hex digits, as ASCII)."""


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
