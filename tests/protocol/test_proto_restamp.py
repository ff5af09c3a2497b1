"""New sequence numbers in already encoded frames (one encoding, several links): byte-identical to what
pymavlink encodes with that number, signed frames signed again, bad input refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from protocol._layout import x25_table
from protocol.batch import restamp_frame, restamp_frames, seq_crc_table
from protocol.codec import Encoder, Parser
from protocol.errors import InvalidArgumentError
from protocol.signing import SigningConfig, resign_frame

KEY = bytes(range(32))


def _msgs(k: int) -> list:
    out = []
    for j in range(k):
        if j % 3 == 0:
            out.append(mav.MAVLink_heartbeat_message(1, 3, 0x81, 15, 4, 3))
        elif j % 3 == 1:
            out.append(mav.MAVLink_local_position_ned_message(1000 + j, 1.5 * j, -2.0, 0.0, 0.4, 0.3, 0.0))
        else:
            out.append(mav.MAVLink_statustext_message(6, f"frame {j}".encode()))
    return out


def _encode(msg, seq: int, signing: SigningConfig | None = None) -> bytes:
    enc = Encoder(7, 1, signing)
    enc.seq = seq
    return enc.encode(msg)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(0, 255), min_size=1, max_size=12))
def test_restamped_frames_equal_frames_encoded_with_that_seq(seqs: list[int]) -> None:
    msgs = _msgs(len(seqs))
    frames = [_encode(m, 0) for m in msgs]
    buf = np.frombuffer(b"".join(frames), dtype=np.uint8).copy()
    start = np.cumsum([0] + [len(f) for f in frames[:-1]])
    d = seq_crc_table(x25_table())
    restamp_frames(buf, start, np.array(seqs), d)
    assert buf.tobytes() == b"".join(_encode(m, s) for m, s in zip(msgs, seqs, strict=True))
    for m, f, s in zip(msgs, frames, seqs, strict=True):
        assert bytes(restamp_frame(f, s, d)) == _encode(m, s)
        assert bytes(restamp_frame(_encode(m, 77), s, d)) == _encode(m, s)  # from any number, not only 0


def test_a_resigned_frame_is_accepted_and_carries_its_new_number() -> None:
    cfg = SigningConfig(secret_key=KEY, initial_timestamp=1000)
    msg = mav.MAVLink_local_position_ned_message(50, 1.0, 2.0, 0.0, 0.4, 0.3, 0.0)
    f = _encode(msg, 0, cfg)
    g = restamp_frame(f, 201, seq_crc_table(x25_table()))
    p = Parser(cfg)
    assert p.feed(bytes(g)) == [] and p.stats.bad_signature == 1  # the old signature no longer fits
    resign_frame(g, KEY)
    p = Parser(cfg)
    (m,) = p.feed(bytes(g))
    assert m.get_seq() == 201 and m.get_signed() and p.signing_counters()["goodsig_count"] == 1
    with pytest.raises(InvalidArgumentError, match="signed"):
        resign_frame(bytearray(_encode(msg, 0)), KEY)


def test_bad_frames_are_refused_and_nothing_changes() -> None:
    f = _encode(_msgs(1)[0], 5)
    buf = np.frombuffer(f + f, dtype=np.uint8).copy()
    before = buf.copy()
    d = seq_crc_table(x25_table())
    with pytest.raises(InvalidArgumentError, match="byte 3 .frame 1."):
        restamp_frames(buf, np.array([0, 3]), np.array([1, 2]), d)
    with pytest.raises(InvalidArgumentError, match="byte 30"):
        restamp_frames(buf, np.array([30]), np.array([1]), d)  # runs past the end
    assert np.array_equal(buf, before)
    with pytest.raises(InvalidArgumentError, match="one whole"):
        restamp_frame(f[:-1], 1, d)
