"""How fwswarm's simulated autopilots identify themselves, and how a controller tells autopilots apart.

Importable without the simulator (a group controller needs it to choose its command adapter).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

__all__ = ["FWSWARM_VENDOR_ID", "FWSWARM_PRODUCT_ID", "autopilot_profile"]

FWSWARM_VENDOR_ID = 0xF5A4
"""AUTOPILOT_VERSION.vendor_id of fwswarm's simulated autopilot (fwswarm profile)."""
FWSWARM_PRODUCT_ID = 0x0001
"""AUTOPILOT_VERSION.product_id of fwswarm's simulated autopilot (fwswarm profile)."""


def autopilot_profile(heartbeat_autopilot: int, heartbeat_type: int, vendor_id: int | None,
                      product_id: int | None) -> str:
    """``"fwswarm"`` | ``"arduplane"`` | ``"px4"`` | ``"unknown"`` from HEARTBEAT and AUTOPILOT_VERSION fields.

    ``vendor_id`` / ``product_id`` are None when AUTOPILOT_VERSION was not received. An ArduPilot
    fixed wing without fwswarm's vendor id is ArduPlane (fwswarm's ``arduplane`` profile reports as
    ArduPlane does, on purpose).
    """
    if vendor_id == FWSWARM_VENDOR_ID and product_id == FWSWARM_PRODUCT_ID:
        return "fwswarm"
    if heartbeat_autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and heartbeat_type == mav.MAV_TYPE_FIXED_WING:
        # fwswarm's simulator before it reported a vendor id: vendor 0, product 0
        if vendor_id == 0 and product_id == 0:
            return "fwswarm"
        return "arduplane"
    if heartbeat_autopilot == mav.MAV_AUTOPILOT_PX4:
        return "px4"
    return "unknown"
