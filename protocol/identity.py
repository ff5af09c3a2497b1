"""How a controller tells autopilot profiles apart from HEARTBEAT and AUTOPILOT_VERSION alone.

Importable without the simulator (no numpy, no pymavlink). The fwswarm profile of the simulated
autopilot reports ``vendor_id = FWSWARM_VENDOR_ID`` and ``product_id = FWSWARM_PRODUCT_ID`` in
AUTOPILOT_VERSION; the arduplane profile reports what a SITL ArduPlane reports (vendor and product
0: SITL boards define no USB ids; flight_sw_version 4.7.0 dev). Both send HEARTBEAT with
``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA`` and ``type = MAV_TYPE_FIXED_WING``, so a controller that
has not (yet) seen AUTOPILOT_VERSION must assume real ArduPlane -- the safe choice, since the
fwswarm profile accepts everything the arduplane profile does.
"""

from __future__ import annotations

__all__ = ["FWSWARM_VENDOR_ID", "FWSWARM_PRODUCT_ID", "ARDUPLANE_SITL_SW_VERSION", "autopilot_profile"]

FWSWARM_VENDOR_ID = 0xF5A1
"""AUTOPILOT_VERSION.vendor_id of the fwswarm profile (not a registered USB vendor id)."""
FWSWARM_PRODUCT_ID = 0x0001
"""AUTOPILOT_VERSION.product_id of the fwswarm profile."""
ARDUPLANE_SITL_SW_VERSION = (4 << 24) | (7 << 16) | (0 << 8) | 0
"""AUTOPILOT_VERSION.flight_sw_version of the arduplane profile: 4.7.0, FIRMWARE_VERSION_TYPE_DEV."""

_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_MAV_AUTOPILOT_PX4 = 12
_PLANE_TYPES = frozenset((1, 19, 20, 21, 22, 23, 24, 25))
"""MAV_TYPE_FIXED_WING and the VTOL types (ArduPlane's QuadPlanes report those)."""


def autopilot_profile(heartbeat_autopilot: int, heartbeat_type: int, vendor_id: int | None,
                      product_id: int | None) -> str:
    """Which command set a vehicle takes.

    Args:
        heartbeat_autopilot: HEARTBEAT.autopilot (MAV_AUTOPILOT).
        heartbeat_type: HEARTBEAT.type (MAV_TYPE).
        vendor_id: AUTOPILOT_VERSION.vendor_id, or None if not received.
        product_id: AUTOPILOT_VERSION.product_id, or None if not received.

    Returns:
        ``"fwswarm"`` (the simulator's own profile: BODY_NED / LOCAL_NED setpoints and GUIDED_CHANGE_*),
        ``"arduplane"`` (GUIDED_CHANGE_* only; also any ArduPilot plane not identified as fwswarm),
        ``"px4"`` or ``"unknown"``.
    """
    if heartbeat_autopilot == _MAV_AUTOPILOT_PX4:
        return "px4"
    if heartbeat_autopilot != _MAV_AUTOPILOT_ARDUPILOTMEGA or heartbeat_type not in _PLANE_TYPES:
        return "unknown"
    if vendor_id == FWSWARM_VENDOR_ID and product_id == FWSWARM_PRODUCT_ID:
        return "fwswarm"
    return "arduplane"
