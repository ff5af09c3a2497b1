"""Batch encoder/decoder and fast decoder: byte-identical to pymavlink over hypothesis-generated values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from protocol_helpers import columns, message_rows, pack_with_pymavlink, same_value
from pymavlink.dialects.v20 import common as mav

from protocol._layout import build_layout, x25_table
from protocol.batch import BatchDecoder, BatchEncoder, x25_crc_rows
from protocol.errors import EncodeError, InvalidArgumentError
from protocol.fastpath import HOT_MESSAGES, FastDecoder, FastMessage

BATCH_TYPES = [
    "HEARTBEAT",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "ATTITUDE",
    "VFR_HUD",
    "ADSB_VEHICLE",
    "SYS_STATUS",
    "TIMESYNC",
    "SET_POSITION_TARGET_LOCAL_NED",
    "COMMAND_INT",
    "AUTOPILOT_VERSION",  # uint8[8] / uint8[18] arrays, uint64
    "STATUSTEXT",  # char[50] + extensions
]

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def test_x25_table_matches_fastcrc() -> None:
    from fastcrc import crc16

    rng = np.random.default_rng(0)
    rows = rng.integers(0, 256, size=(20, 30), dtype=np.uint8)
    lens = rng.integers(0, 30, size=20)
    crc = x25_crc_rows(x25_table(), rows, lens, extra=0x42)
    for r in range(20):
        want = crc16.mcrf4xx(bytes(rows[r, : lens[r]]) + b"\x42", 0xFFFF)
        assert int(crc[r]) == want


@pytest.mark.parametrize("name", BATCH_TYPES)
def test_batch_encoder_matches_pymavlink(name: str) -> None:
    layout = build_layout(name)
    enc = BatchEncoder(name)
    ids = st.lists(st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)), min_size=6,
                   max_size=6)

    @SETTINGS
    @given(rows=message_rows(layout), hdr=ids)
    def check(rows: list[dict], hdr: list[tuple[int, int, int]]) -> None:
        n = len(rows)
        sysid = np.array([h[0] for h in hdr[:n]])
        compid = np.array([h[1] for h in hdr[:n]])
        seq = np.array([h[2] for h in hdr[:n]])
        out = enc.encode(columns(layout, rows), sysid=sysid, compid=compid, seq=seq)
        assert len(out) == n
        want = [pack_with_pymavlink(layout, r, int(sysid[i]), int(compid[i]), int(seq[i]))
                for i, r in enumerate(rows)]
        assert out.packets() == want
        assert out.buffer == b"".join(want)
        dec = BatchDecoder(name).decode_buffer(out.buffer, out.offsets)
        assert dec.valid.all()
        assert (dec.seq == seq).all() and (dec.sysid == sysid).all()

    check()


@pytest.mark.parametrize("name", BATCH_TYPES)
def test_fast_decoder_matches_pymavlink(name: str) -> None:
    layout = build_layout(name)
    fast = FastDecoder(BATCH_TYPES)
    ref = mav.MAVLink(None)

    @SETTINGS
    @given(rows=message_rows(layout, max_rows=3))
    def check(rows: list[dict]) -> None:
        for i, row in enumerate(rows):
            frame = pack_with_pymavlink(layout, row, 7, 1, i)
            got = fast.decode(frame)
            want = ref.decode(bytearray(frame))
            assert isinstance(got, FastMessage)
            assert got.get_type() == want.get_type() and got.get_msgId() == want.get_msgId()
            assert (got.get_srcSystem(), got.get_srcComponent(), got.get_seq()) == (7, 1, i)
            gd, wd = got.to_dict(), want.to_dict()
            assert gd.keys() == wd.keys()
            for k in wd:
                assert same_value(gd[k], wd[k]), (k, gd[k], wd[k])
            for k in layout.fieldnames:
                assert same_value(getattr(got, k), getattr(want, k))

    check()


def test_fast_decoder_falls_back_for_other_ids() -> None:
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = mav.MAVLink_param_value_message(b"ROLL_P", 1.5, 9, 10, 2).pack(m)
    got = FastDecoder().decode(frame)
    assert not isinstance(got, FastMessage)
    assert got.get_type() == "PARAM_VALUE" and got.param_id == "ROLL_P"


def test_hot_set_covers_required_messages() -> None:
    need = {"SET_POSITION_TARGET_LOCAL_NED", "COMMAND_INT", "COMMAND_LONG", "HEARTBEAT",
            "GLOBAL_POSITION_INT", "ADSB_VEHICLE", "ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD"}
    assert need <= set(HOT_MESSAGES)


def test_batch_decoder_flags_bad_frames() -> None:
    enc = BatchEncoder("ATTITUDE")
    n = 4
    out = enc.encode({"time_boot_ms": np.arange(n), "roll": 0.5, "pitch": -0.25, "yaw": np.linspace(0, 3, n),
                      "rollspeed": 0, "pitchspeed": 0, "yawspeed": 0.0}, sysid=1, compid=1, seq=np.arange(n))
    frames = out.packets()
    frames[1] = frames[1][:-1] + bytes([frames[1][-1] ^ 0xFF])  # bad CRC
    frames[2] = frames[2][:-3]  # truncated
    dec = BatchDecoder("ATTITUDE").decode(frames)
    assert dec.valid.tolist() == [True, False, False, True]
    np.testing.assert_allclose(dec.fields["yaw"][[0, 3]], np.float32(np.linspace(0, 3, n)[[0, 3]]))
    assert dec.fields["time_boot_ms"][3] == 3


def test_batch_encoder_validation() -> None:
    enc = BatchEncoder("GLOBAL_POSITION_INT")
    base = dict(time_boot_ms=0, lat=0, lon=0, alt=0, relative_alt=0, vx=0, vy=0, vz=0, hdg=0)
    with pytest.raises(EncodeError, match=r"GLOBAL_POSITION_INT\.vx.*40000"):
        enc.encode({**base, "vx": np.array([1, 40000])}, sysid=1, compid=1, seq=0)
    with pytest.raises(EncodeError, match="missing"):
        enc.encode({k: v for k, v in base.items() if k != "lat"}, sysid=1, compid=1, seq=0)
    with pytest.raises(EncodeError, match="unknown"):
        enc.encode({**base, "speed": 1}, sysid=1, compid=1, seq=0)
    with pytest.raises(EncodeError, match="non-integral"):
        enc.encode({**base, "lat": 0.5}, sysid=1, compid=1, seq=0)
    with pytest.raises(InvalidArgumentError, match="sysid"):
        enc.encode(base, sysid=300, compid=1, seq=0)
    with pytest.raises(EncodeError, match="overflows"):
        BatchEncoder("ATTITUDE").encode({"time_boot_ms": 0, "roll": 1e39, "pitch": 0, "yaw": 0,
                                         "rollspeed": 0, "pitchspeed": 0, "yawspeed": 0},
                                        sysid=1, compid=1, seq=0)
    with pytest.raises(EncodeError, match="longer than"):
        BatchEncoder("ADSB_VEHICLE").encode(
            {"ICAO_address": 1, "lat": 0, "lon": 0, "altitude_type": 0, "altitude": 0, "heading": 0,
             "hor_velocity": 0, "ver_velocity": 0, "callsign": ["TOOLONGCALL"], "emitter_type": 0,
             "tslc": 0, "flags": 0, "squawk": 0}, sysid=1, compid=1, seq=0)


def test_heartbeat_default_mavlink_version() -> None:
    out = BatchEncoder("HEARTBEAT").encode(
        {"type": 1, "autopilot": 3, "base_mode": 0, "custom_mode": 0, "system_status": 4},
        sysid=np.array([1, 2]), compid=1, seq=0)
    m = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    assert out[1] == mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(m)
