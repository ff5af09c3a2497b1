"""protocol.rxfilter.sift_frames: every frame noted from its header, only the wanted ones kept, garbage skipped."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from protocol.rxfilter import SiftStats, sift_frames
from protocol.signing import SigningConfig
from protocol.stream import crc_extra_table

CRC = crc_extra_table()
WANTED = frozenset({mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED})


def _frames(enc: Encoder) -> list[bytes]:
    """A mix: wanted common messages, an unwanted common one, ArduPilot-only ones (AHRS, MEMINFO)."""
    return [enc.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)),
            enc.encode(fwd.MAVLink_ahrs_message(0, 0, 0, 0, 0, 0.1, 0.2)),
            enc.encode(mav.MAVLink_local_position_ned_message(100, 1, 2, 3, 4, 5, 6)),
            enc.encode(mav.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)),
            enc.encode(fwd.MAVLink_meminfo_message(0, 65535, 131072)),
            enc.encode(mav.MAVLink_local_position_ned_message(200, 1, 2, 3, 4, 5, 6))]


def test_every_frame_is_noted_and_only_the_wanted_are_kept() -> None:
    enc = Encoder(7, 1)
    enc.seq = 250  # numbers wrap inside the datagram
    fr = _frames(enc)
    seqs: list[int] = []
    counts: dict[tuple[int, int, int], int] = {}
    st = SiftStats()
    kept = sift_frames(b"".join(fr), WANTED, seqs, counts, st, CRC)
    assert [v & 0xFF for v in seqs] == [250, 251, 252, 253, 254, 255]
    assert all(v >> 8 == 7 | 1 << 8 for v in seqs)
    assert counts == {(7, 1, 0): 1, (7, 1, 163): 1, (7, 1, 32): 2, (7, 1, 1): 1, (7, 1, 152): 1}
    assert kept == fr[0] + fr[2] + fr[5]
    assert (st.frames, st.kept, st.dropped, st.garbage_bytes) == (6, 3, 3, 0)
    assert [m.get_type() for m in Parser().feed(kept)] == ["HEARTBEAT", "LOCAL_POSITION_NED", "LOCAL_POSITION_NED"]
    # everything wanted: the datagram itself, no copy
    every = b"".join(fr[i] for i in (0, 2, 5))
    assert sift_frames(every, WANTED, [], {}, SiftStats(), CRC) is every
    assert sift_frames(fr[1] + fr[4], WANTED, [], {}, SiftStats(), CRC) == b""


def test_mavlink1_and_signed_frames_are_noted_too() -> None:
    signed = Encoder(3, 1, SigningConfig(secret_key=bytes(range(32)), link_id=1, initial_timestamp=1))
    s1, s2 = signed.encode(fwd.MAVLink_ahrs_message(0, 0, 0, 0, 0, 0, 0)), signed.encode(
        mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
    v1 = fwd.MAVLink(None, srcSystem=4, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    m1 = mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(v1, force_mavlink1=True)
    seqs: list[int] = []
    counts: dict[tuple[int, int, int], int] = {}
    st = SiftStats()
    kept = sift_frames(s1 + bytes(m1) + s2, WANTED, seqs, counts, st, CRC)
    assert counts == {(3, 1, 163): 1, (4, 1, 0): 1, (3, 1, 0): 1}
    assert [v & 0xFF for v in seqs] == [0, 0, 1]
    assert kept == bytes(m1) + s2 and st.dropped == 1


def test_garbage_is_skipped_and_cannot_invent_a_sequence_number() -> None:
    """Random garbage between the frames, half of it starting with a start marker: the frames are noted exactly
    once each, in order, and they are the frames kept."""
    rng = random.Random(5)
    enc = Encoder(9, 1)
    fr = _frames(enc) + _frames(enc)
    for trial in range(200):
        parts = []
        for f in fr:
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 30)))
            if junk and rng.random() < 0.5:
                junk = bytes((rng.choice((0xFD, 0xFE)),)) + junk
            parts += [junk, f]
        seqs: list[int] = []
        counts: dict[tuple[int, int, int], int] = {}
        st = SiftStats()
        kept = sift_frames(b"".join(parts), WANTED, seqs, counts, st, CRC)
        real = [v for v in seqs if v >> 8 == 9 | 1 << 8]
        assert [v & 0xFF for v in real] == list(range(len(fr))), trial
        got = [m.get_type() for m in Parser().feed(kept)]
        assert got == ["HEARTBEAT", "LOCAL_POSITION_NED", "LOCAL_POSITION_NED"] * 2, trial
