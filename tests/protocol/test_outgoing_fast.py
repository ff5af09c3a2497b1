"""Outgoing :class:`protocol.fastpath.FastMessage` (the group controllers' setpoints): the encoder packs them to the
same bytes as the pymavlink message with the same values, unsigned and signed, and says what is wrong with a value
that does not pack, as for a pymavlink message."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import common as mav

from gcs.controller.adapters import SpeedYawRate, VelocityVector
from protocol.codec import Encoder
from protocol.errors import EncodeError
from protocol.fastpath import FastMessage, outgoing_type
from protocol.signing import SigningConfig


def _pairs(seed: int) -> list[tuple[FastMessage, object]]:
    rng = random.Random(seed)
    out = []
    for _ in range(300):
        ms = rng.randint(0, 2**32 - 1)
        sysid = rng.randint(1, 255)
        phi, v, r, tau = rng.uniform(-4, 4), rng.uniform(0, 40), rng.uniform(-1, 1), rng.uniform(0.1, 2)
        v = rng.choice([v, 0.0, -0.0, math.nan, 1e-40])
        fast = SpeedYawRate().commands(ms, sysid, phi, v, r, tau)[0]
        slow = mav.MAVLink_set_position_target_local_ned_message(ms, sysid, 1, mav.MAV_FRAME_BODY_NED, 1479, 0.0, 0.0,
                                                                 0.0, v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -r)
        out.append((fast, slow))
        fast = VelocityVector().commands(ms, sysid, phi, v, r, tau)[0]
        chi = phi + r * tau
        slow = mav.MAVLink_set_position_target_local_ned_message(ms, sysid, 1, mav.MAV_FRAME_LOCAL_NED, 3527, 0.0, 0.0,
                                                                 0.0, v * math.sin(chi), v * math.cos(chi), 0.0, 0.0,
                                                                 0.0, 0.0, 0.0, 0.0)
        out.append((fast, slow))
    return out


def test_setpoints_encode_as_pymavlink_does() -> None:
    a, b = Encoder(200, 190), Encoder(200, 190)
    a.seq = b.seq = 250  # the counter wraps inside the run
    for fast, slow in _pairs(1):
        assert isinstance(fast, FastMessage) and fast.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        assert a.encode(fast) == b.encode(slow)
        assert fast.to_mavlink().to_dict() == slow.to_dict() or math.isnan(slow.vx)  # type: ignore[attr-defined]
    assert a.seq == b.seq


def test_setpoints_encode_signed_as_pymavlink_does() -> None:
    key = bytes(range(32))
    a = Encoder(200, 190, SigningConfig(key, link_id=3, initial_timestamp=1000))
    b = Encoder(200, 190, SigningConfig(key, link_id=3, initial_timestamp=1000))
    plain = Encoder(200, 190)
    for fast, slow in _pairs(2)[:50]:
        fa, fb = a.encode(fast), b.encode(slow)
        assert fa == fb
        assert fa[2] & 0x01 and len(fa) == len(plain.encode(slow)) + 13  # signed: the flag and the 13-byte signature


def test_a_value_that_does_not_pack_is_refused_with_its_values() -> None:
    t = outgoing_type("SET_POSITION_TARGET_LOCAL_NED", tuple(mav.MAVLink_set_position_target_local_ned_message
                                                              .ordered_fieldnames))
    bad = FastMessage(t, (-1, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1479, 1, 1, 8), 0, 0, 0)
    enc = Encoder(1, 1)
    with pytest.raises(EncodeError, match="SET_POSITION_TARGET_LOCAL_NED"):
        enc.encode(bad)
    assert enc.seq == 0  # nothing was sent: the counter did not move


def test_outgoing_type_checks_the_wire_order() -> None:
    with pytest.raises(ValueError, match="wire order"):
        outgoing_type("SET_POSITION_TARGET_LOCAL_NED", ("time_boot_ms",))
    with pytest.raises(ValueError, match="array or char"):
        outgoing_type("STATUSTEXT", ())
