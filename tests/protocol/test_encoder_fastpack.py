"""``Encoder.encode`` packs messages of scalar fields itself: byte for byte what pymavlink's ``pack`` gives."""

from __future__ import annotations

import random
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, _scalar_packer
from protocol.dialects import fwswarm as fwd
from protocol.errors import EncodeError

_RANGES = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1),
           "i": (-2**31, 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-2**63, 2**63 - 1)}


def _classes(mod: Any) -> list[type]:
    return [c for n in sorted(dir(mod)) if n.startswith("MAVLink_") and n.endswith("_message")
            and isinstance(c := getattr(mod, n), type) and c is not mod.MAVLink_message and hasattr(c, "unpacker")]


def _value(code: str, rng: random.Random) -> Any:
    if rng.random() < 0.35:  # zeros, most of all at the end: the payload is cut after its last non-zero byte
        return 0.0 if code in "fd" else 0
    if code in "fd":
        return rng.choice([rng.uniform(-1e6, 1e6), rng.uniform(-1, 1), float("nan"), 1e-42])
    lo, hi = _RANGES[code]
    return rng.randint(lo, hi)


@pytest.mark.parametrize("mod", [mav, fwd], ids=["common", "fwswarm"])
def test_every_scalar_message_packs_as_pymavlink_does(mod: Any) -> None:
    rng = random.Random(7)
    classes = [c for c in _classes(mod) if _scalar_packer(c) is not None]
    assert len(classes) > (100 if mod is mav else 10)
    ours = Encoder(42, 191, dialect=mod)
    ref = mod.MAVLink(None, srcSystem=42, srcComponent=191)
    for cls in classes:
        fmt = bytes(cls.native_format).decode().lstrip("<")
        for trial in range(6):
            values = {name: _value(code, rng) for name, code in zip(cls.ordered_fieldnames, fmt, strict=True)}
            if trial == 0:
                values = dict.fromkeys(values, 0)  # all zeros: one payload byte is kept
            msg = cls(**{n: values[n] for n in cls.fieldnames})
            want = bytes(cls(**{n: values[n] for n in cls.fieldnames}).pack(ref))
            ref.seq = (ref.seq + 1) & 0xFF
            got = ours.encode(msg)
            assert got == want, (cls.__name__, values)
    assert ours.seq == ref.seq


def test_messages_with_arrays_or_strings_still_go_through_pymavlink() -> None:
    assert _scalar_packer(mav.MAVLink_statustext_message) is None
    assert _scalar_packer(mav.MAVLink_param_set_message) is None
    enc = Encoder(1, 1)
    ref = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    m = mav.MAVLink_statustext_message(6, b"hello")
    assert enc.encode(m) == bytes(mav.MAVLink_statustext_message(6, b"hello").pack(ref))


def test_a_value_out_of_range_is_still_an_encode_error_naming_the_values() -> None:
    enc = Encoder(1, 1)
    seq = enc.seq
    with pytest.raises(EncodeError, match="HEARTBEAT"):
        enc.encode(mav.MAVLink_heartbeat_message(300, 3, 0, 0, 4, 3))
    assert enc.seq == seq  # nothing was sent: the sequence did not move
    assert enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))[4] == seq


def test_signed_encoders_sign_every_frame() -> None:
    from protocol.signing import SigningConfig

    enc = Encoder(1, 1, SigningConfig.from_passphrase("x"))
    frame = enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert frame[2] & 1 and len(frame) == frame[1] + 12 + 13
