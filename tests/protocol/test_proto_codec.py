"""Encoder/Parser against pymavlink: round trips, coalesced datagrams, and never raising on bad input."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_helpers import heartbeat, message_rows, pack_with_pymavlink, pymavlink_message, same_value
from pymavlink.dialects.v20 import common as mav

from protocol._layout import build_layout
from protocol.codec import Encoder, Parser
from protocol.errors import (
    BadCRCError,
    EncodeError,
    GarbageError,
    InvalidArgumentError,
    TruncatedFrameError,
    UnknownMessageError,
)
from protocol.fastpath import FastMessage


def _att(t: int = 1) -> mav.MAVLink_attitude_message:
    return mav.MAVLink_attitude_message(t, 0.1, -0.2, 1.5, 0.01, 0.0, -0.03)


def _gpi(t: int = 5) -> mav.MAVLink_global_position_int_message:
    return mav.MAVLink_global_position_int_message(t, 473977418, 85455939, 500000, 100000, 1500, -20, 0, 9000)


def test_encoder_matches_pymavlink_and_counts_seq() -> None:
    enc = Encoder(3, 1)
    ref = mav.MAVLink(None, srcSystem=3, srcComponent=1)
    for i in range(300):
        msg = _att(i)
        ours = enc.encode(msg)
        ref.seq = i % 256
        assert ours == _att(i).pack(ref)
    assert enc.seq == 300 % 256


def test_encoder_validates() -> None:
    with pytest.raises(InvalidArgumentError):
        Encoder(0, 1)
    with pytest.raises(InvalidArgumentError):
        Encoder(1, 256)
    enc = Encoder(1, 1)
    bad = mav.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 40000, 0, 0, 0)
    with pytest.raises(EncodeError, match="GLOBAL_POSITION_INT.*40000"):
        enc.encode(bad)
    assert enc.seq == 0  # failed encode does not consume a sequence number


@pytest.mark.parametrize("fast", [False, True])
def test_parser_roundtrip_and_coalesced_datagram(fast: bool) -> None:
    enc = Encoder(9, 1)
    msgs = [heartbeat(), _att(), _gpi(), mav.MAVLink_param_value_message(b"X", 1.0, 9, 1, 0)] * 3
    data = enc.encode_many(msgs)
    p = Parser(fast=fast)
    out = p.feed(data)
    assert [m.get_type() for m in out] == [m.get_type() for m in msgs]
    assert [m.get_seq() for m in out] == list(range(12))
    assert p.stats.ok == 12 and p.stats.errors == 0 and p.stats.garbage_bytes == 0
    kinds = {type(m) is FastMessage for m in out}
    assert kinds == ({True, False} if fast else {False})
    assert out[2].lat == 473977418 and out[2].get_srcSystem() == 9


@settings(max_examples=30, deadline=None, derandomize=True)
@given(rows=message_rows(build_layout("SET_POSITION_TARGET_LOCAL_NED"), max_rows=4))
def test_parser_equals_pymavlink_decode(rows: list[dict]) -> None:
    layout = build_layout("SET_POSITION_TARGET_LOCAL_NED")
    frames = [pack_with_pymavlink(layout, r, 255, 190, i) for i, r in enumerate(rows)]
    ref = mav.MAVLink(None)
    for fast in (False, True):
        got = Parser(fast=fast).feed(b"".join(frames))
        assert len(got) == len(rows)
        for g, f in zip(got, frames, strict=True):
            w = ref.decode(bytearray(f))
            for k in layout.fieldnames:
                assert same_value(getattr(g, k), getattr(w, k))


def test_garbage_bad_crc_truncated_then_valid() -> None:
    enc = Encoder(2, 1)
    good = enc.encode(_att())
    good2 = enc.encode(_gpi())
    corrupt = bytearray(enc.encode(_att(7)))
    corrupt[12] ^= 0x55
    garbage = b"\x00\x11hello\xfd"  # ends with a lone start marker -> truncated candidate
    p = Parser()
    out, errs = p.feed_with_errors(b"junk!" + good + bytes(corrupt) + good2)
    assert [m.get_type() for m in out] == ["ATTITUDE", "GLOBAL_POSITION_INT"]
    assert p.stats.garbage_bytes >= 5 and p.stats.bad_crc == 1
    assert any(isinstance(e, GarbageError) and e.offset == 0 for e in errs)
    crc_err = next(e for e in errs if isinstance(e, BadCRCError))
    assert crc_err.msgid == 30 and crc_err.sysid == 2
    assert "bad CRC 0x" in str(crc_err) and "from 2:1" in str(crc_err)

    # A datagram cut short, then a valid datagram: the valid one parses.
    out = p.feed(good[:-4])
    assert out == [] and p.stats.truncated == 1
    assert any(isinstance(e, TruncatedFrameError) for e in p.last_errors)
    out = p.feed(good2)
    assert [m.get_type() for m in out] == ["GLOBAL_POSITION_INT"]
    # Truncated frame followed by a valid frame inside one datagram.
    out = p.feed(good[:15] + good2)
    assert [m.get_type() for m in out] == ["GLOBAL_POSITION_INT"]
    out = p.feed(garbage)
    assert out == []
    assert p.stats.ok == 4


def test_stream_mode_reassembles_across_feeds() -> None:
    data = Encoder(4, 1).encode_many([_att(i) for i in range(5)])
    p = Parser()
    out = []
    for i in range(0, len(data), 7):
        out += p.feed(data[i : i + 7], datagram=False)
    assert [m.time_boot_ms for m in out] == list(range(5))
    assert p.stats.truncated == 0 and p.stats.garbage_bytes == 0


def test_unknown_msgid_is_counted_and_skipped() -> None:
    # Frame with msgid 0xABCDE and a plausible length, followed by a good frame.
    unknown = bytes([0xFD, 3, 0, 0, 0, 5, 1, 0xDE, 0xBC, 0x0A, 1, 2, 3, 0x12, 0x34])
    good = Encoder(5, 1).encode(heartbeat())
    p = Parser()
    out = p.feed(unknown + good)
    assert [m.get_type() for m in out] == ["HEARTBEAT"]
    assert p.stats.unknown_msgid == 1
    err = next(e for e in p.last_errors if isinstance(e, UnknownMessageError))
    assert err.msgid == 0xABCDE and err.sysid == 5


def test_mavlink1_frames_are_accepted() -> None:
    ref = mav.MAVLink(None, srcSystem=8, srcComponent=1)
    v1 = heartbeat().pack(ref, force_mavlink1=True)
    out = Parser().feed(v1)
    assert len(out) == 1 and out[0].get_type() == "HEARTBEAT" and out[0].get_srcSystem() == 8


@settings(max_examples=60, deadline=None, derandomize=True)
@given(noise=st.binary(max_size=80), cut=st.integers(0, 60))
def test_parser_never_raises_and_recovers(noise: bytes, cut: int) -> None:
    enc = Encoder(1, 1)
    good = enc.encode(_gpi())
    p = Parser()
    p.feed(noise)  # must not raise
    p.feed(noise[:cut] + good[: cut % len(good)])
    out = p.feed(good)
    assert [m.get_type() for m in out] == ["GLOBAL_POSITION_INT"]
    # garbage without start markers followed by a valid frame in the same datagram
    clean = noise.replace(b"\xfd", b"").replace(b"\xfe", b"")
    out = p.feed(clean + good)
    assert [m.get_type() for m in out] == ["GLOBAL_POSITION_INT"]


def test_pymavlink_message_helper_consistency() -> None:
    layout = build_layout("HEARTBEAT")
    row = {"type": 1, "autopilot": 3, "base_mode": 0, "custom_mode": 0, "system_status": 4,
           "mavlink_version": 3}
    assert pymavlink_message(layout, row).get_type() == "HEARTBEAT"


def test_encode_defaults_as_inspect_signature_lists_them() -> None:
    """The layouts' encode defaults (read off the code objects) equal what inspect.signature gives, for every
    message of the common dialect; and the default CRC_EXTRA table is fwswarm's, which holds ardupilotmega's."""
    import inspect

    from pymavlink.dialects.v20 import ardupilotmega
    from pymavlink.dialects.v20 import common as mav

    from protocol._layout import _encode_defaults
    from protocol.dialects import fwswarm
    from protocol.stream import crc_extra_table

    for cls in mav.mavlink_map.values():
        fn = getattr(mav.MAVLink, str(cls.msgname).lower() + "_encode")
        want = {p.name: p.default for p in inspect.signature(fn).parameters.values()
                if p.name != "self" and p.default is not inspect.Parameter.empty}
        got = _encode_defaults(str(cls.msgname))
        assert got == want and list(got) == list(want), cls.msgname
    old = {int(k): int(c.crc_extra) for d in (ardupilotmega, fwswarm) for k, c in d.mavlink_map.items()}
    assert crc_extra_table() == old
