"""Command adapters: a speed + turn-rate setpoint -> what a given autopilot accepts (sans-I/O).

The group controller turns u of (41) into a forward-speed setpoint ``v_sp`` (m/s) and a turn-rate setpoint
``r_sp`` (rad/s, ENU, counter-clockwise positive) exactly as the in-process engine does (conversion (50),
then ``v_sp = clip(v + n_v tau_v)``, ``r_sp = clip(n_psi, +-w_max)``). An adapter sends that pair:

* ``speed_yawrate`` (:data:`FWSWARM_ADAPTER_SPEED_YAWRATE`): SET_POSITION_TARGET_LOCAL_NED in
  MAV_FRAME_BODY_NED with type_mask 1479: ``vx = v_sp``, ``yaw_rate = -r_sp`` (NED), echoing the frame's
  time_boot_ms. What fwswarm's simulated autopilot flies best (its inner loop tracks both directly).
* ``velocity``: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED with type_mask 3527: the velocity
  vector ``v_sp (cos chi, sin chi)`` (ENU) sent as NED, with the course ``chi = phi + r_sp tau_chi``, so
  that an autopilot whose course loop is ``r = wrap(chi - phi) / tau_chi`` (GUID_CRS_TAU, read from the
  vehicle at bring-up) turns at ``r_sp``.
* ``arduplane``: the only guided inputs real ArduPlane takes (``mavlink.md`` 2.1), COMMAND_INT
  MAV_CMD_GUIDED_CHANGE_HEADING (param1 0 = course over ground, param2 the course in degrees [0, 360),
  param3 the lateral-acceleration limit, m/s^2) and MAV_CMD_GUIDED_CHANGE_SPEED (param1 0 = airspeed,
  param2 m/s, param3 the acceleration limit, m/s^2). The heading target leads the current course by
  ``r_sp T_lead`` and the lateral limit is ``max(a_min, gain v |r_sp|)``: ArduPlane banks toward the target
  in proportion to the heading error, up to a bank cap atan(param3 / g). Its heading loop is slow (bank
  ~0.3-0.8 rad per rad of error, so the course closes an error with a time constant of about
  v / (0.8 g k) ~ 0.32 s per m/s of speed, 7 s at 22 m/s), so the lead is that time constant,
  ``T_lead = lead_per_speed v_sp``: small turns come out at ``r_sp`` from the proportional part, larger ones
  from the cap, which then binds. Measured against ArduPlane SITL's responses (see docs/protocol.md).

:func:`adapter_from_identity` picks one from the autopilot's HEARTBEAT and AUTOPILOT_VERSION.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mav

from protocol.dialects import fwswarm as fwd
from protocol.fastpath import FastMessage, outgoing_type

__all__ = ["Adapter", "SpeedYawRate", "VelocityVector", "ArduPlaneGuided", "ADAPTER_NAMES", "make_adapter",
           "adapter_from_identity", "MASK_SPEED_YAWRATE", "MASK_VELOCITY"]

MASK_SPEED_YAWRATE = 1479
"""POSITION_TARGET_TYPEMASK: use vx and yaw_rate only."""
MASK_VELOCITY = 3527
"""POSITION_TARGET_TYPEMASK: use vx, vy, vz only."""


class Adapter:
    """Base: ``commands(ms, sysid, phi, v_sp, r_sp, tau_chi) -> [messages]`` for one aircraft and frame."""

    name = ""
    code = 0

    def commands(self, ms: int, sysid: int, phi: float, v_sp: float, r_sp: float, tau_chi: float) -> list[Any]:
        """Messages that command forward speed ``v_sp`` (m/s) and turn rate ``r_sp`` (rad/s ENU) at frame ``ms``."""
        raise NotImplementedError


_SETPOINT_WIRE = ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate",
                  "type_mask", "target_system", "target_component", "coordinate_frame")
"""SET_POSITION_TARGET_LOCAL_NED's fields in wire order (checked against pymavlink's when an adapter first sends)."""


class _Setpoints(Adapter):
    """An adapter that sends one SET_POSITION_TARGET_LOCAL_NED per frame, as a :class:`protocol.fastpath.FastMessage`
    (what :class:`protocol.codec.Encoder` packs without a pymavlink object; the same bytes)."""

    def __init__(self) -> None:
        self._type: Any = None

    def _setpoint(self, ms: int, sysid: int, frame: int, mask: int, vx: float, vy: float, yaw_rate: float) -> Any:
        t = self._type
        if t is None:
            t = self._type = outgoing_type("SET_POSITION_TARGET_LOCAL_NED", _SETPOINT_WIRE)
        return FastMessage(t, (ms, 0.0, 0.0, 0.0, vx, vy, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate, mask, sysid, 1, frame),
                           0, 0, 0)


class SpeedYawRate(_Setpoints):
    """SET_POSITION_TARGET_LOCAL_NED, BODY_NED, mask 1479."""

    name = "speed_yawrate"
    code = fwd.FWSWARM_ADAPTER_SPEED_YAWRATE

    def commands(self, ms: int, sysid: int, phi: float, v_sp: float, r_sp: float, tau_chi: float) -> list[Any]:
        return [self._setpoint(ms, sysid, mav.MAV_FRAME_BODY_NED, MASK_SPEED_YAWRATE, v_sp, 0.0, -r_sp)]


class VelocityVector(_Setpoints):
    """SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, mask 3527."""

    name = "velocity"
    code = fwd.FWSWARM_ADAPTER_VELOCITY

    def commands(self, ms: int, sysid: int, phi: float, v_sp: float, r_sp: float, tau_chi: float) -> list[Any]:
        chi = phi + r_sp * tau_chi
        ve, vn = v_sp * math.cos(chi), v_sp * math.sin(chi)
        return [self._setpoint(ms, sysid, mav.MAV_FRAME_LOCAL_NED, MASK_VELOCITY, vn, ve, 0.0)]


@dataclass
class ArduPlaneGuided(Adapter):
    """COMMAND_INT GUIDED_CHANGE_HEADING + GUIDED_CHANGE_SPEED.

    Attributes:
        lead_per_speed: the heading target leads the course by ``r_sp lead_per_speed v_sp`` (s per m/s:
            ArduPlane's heading-loop time constant per unit of speed, from the fitted GUIDED response).
        gain: lateral-acceleration limit per unit of v |r_sp| (ArduPlane reaches 57-74 % of the turn rate
            its bank cap implies, so the limit asks for more).
        a_min: smallest lateral limit sent (m/s^2); ArduPlane raises 0 to 0.05.
        accel: speed-change acceleration limit sent with GUIDED_CHANGE_SPEED (m/s^2; 0 = autopilot default).
    """

    lead_per_speed: float = 0.32
    gain: float = 1.6
    a_min: float = 0.2
    accel: float = 0.0
    name = "arduplane"
    code = fwd.FWSWARM_ADAPTER_ARDUPLANE

    def commands(self, ms: int, sysid: int, phi: float, v_sp: float, r_sp: float, tau_chi: float) -> list[Any]:
        chi = phi + r_sp * self.lead_per_speed * v_sp
        yaw_deg = math.degrees(math.pi / 2.0 - chi) % 360.0
        if yaw_deg >= 360.0:
            yaw_deg = 0.0
        lat = max(self.a_min, self.gain * v_sp * abs(r_sp))
        return [
            mav.MAVLink_command_int_message(sysid, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0,
                                            0.0, yaw_deg, lat, 0.0, 0, 0, 0.0),
            mav.MAVLink_command_int_message(sysid, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0,
                                            0.0, v_sp, self.accel, 0.0, 0, 0, 0.0),
        ]


ADAPTER_NAMES = {"speed_yawrate": SpeedYawRate, "velocity": VelocityVector, "arduplane": ArduPlaneGuided}
"""Adapter name -> class."""


def make_adapter(name: str) -> Adapter:
    """A new adapter by name (see :data:`ADAPTER_NAMES`).

    Raises:
        ValueError: for an unknown name.
    """
    try:
        return ADAPTER_NAMES[name]()
    except KeyError:
        raise ValueError(f"unknown adapter {name!r}; one of {sorted(ADAPTER_NAMES)}") from None


def adapter_from_identity(autopilot: int, mav_type: int, vendor_id: int | None, product_id: int | None) -> str:
    """Adapter name for an autopilot, from its HEARTBEAT (``autopilot``, ``type``) and AUTOPILOT_VERSION.

    fwswarm's simulated autopilot (fwswarm profile) -> ``speed_yawrate``; ArduPilot (ArduPlane, or
    fwswarm's ``arduplane`` profile) -> ``arduplane``; anything else -> ``velocity`` (the most widely
    accepted setpoint; PX4 fixed wing needs a position setpoint and is not supported yet).
    """
    from protocol.identity import autopilot_profile

    profile = autopilot_profile(autopilot, mav_type, vendor_id, product_id)
    if profile == "fwswarm":
        return "speed_yawrate"
    if profile == "arduplane":
        return "arduplane"
    return "velocity"
