"""tlog: our files are readable by our reader, by mavutil, and by mavlogdump.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from protocol_helpers import heartbeat
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder
from protocol.errors import InvalidArgumentError
from protocol.tlog import TlogWriter, iter_tlog_records, read_tlog

T0_US = 1_780_000_000_000_000


def _write(path: Path) -> list[bytes]:
    enc = Encoder(3, 1)
    frames = [
        enc.encode(heartbeat()),
        enc.encode(mav.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0, 0, 0)),
        enc.encode(mav.MAVLink_global_position_int_message(20, 473977418, 85455939, 500000, 1000, 1, 2, 3,
                                                           9000)),
    ]
    with TlogWriter(path, append=False) as w:
        for i, f in enumerate(frames):
            w.write(f, T0_US + i * 100_000)
    return frames


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    frames = _write(path)
    recs = list(iter_tlog_records(path))
    assert [r[1] for r in recs] == frames
    msgs = list(read_tlog(path))
    assert [t for t, _ in msgs] == [T0_US, T0_US + 100_000, T0_US + 200_000]
    assert [m.get_type() for _, m in msgs] == ["HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"]
    assert path.stat().st_size == sum(len(f) + 8 for f in frames)


def test_data_survives_exception_and_torn_tail(tmp_path: Path) -> None:
    path = tmp_path / "crash.tlog"
    enc = Encoder(1, 1)
    with pytest.raises(RuntimeError), TlogWriter(path, append=False) as w:
        w.write(enc.encode(heartbeat()), T0_US)
        raise RuntimeError("boom")
    with open(path, "ab") as f:  # simulate a crash mid-record
        f.write(b"\x00\x01\x02\xfd\x09")
    assert [m.get_type() for _, m in read_tlog(path)] == ["HEARTBEAT"]
    with TlogWriter(path) as w2:  # append mode keeps what is there
        with pytest.raises(InvalidArgumentError):
            w2.write(b"\x00abc", T0_US)
    with pytest.raises(InvalidArgumentError, match="closed"):
        w2.write(enc.encode(heartbeat()), T0_US)


def test_mavutil_reads_our_file(tmp_path: Path) -> None:
    from pymavlink import mavutil

    path = tmp_path / "m.tlog"
    _write(path)
    conn = mavutil.mavlink_connection(str(path))
    types, stamps = [], []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        types.append(m.get_type())
        stamps.append(getattr(m, "_timestamp", None))
    conn.close()
    assert types == ["HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"]
    assert stamps[0] == pytest.approx(T0_US / 1e6)


def test_mavlogdump_lists_messages(tmp_path: Path) -> None:
    path = tmp_path / "d.tlog"
    _write(path)
    tool = Path(sys.executable).parent / "mavlogdump.py"
    if not tool.exists():
        pytest.skip("mavlogdump.py not installed in this venv")
    res = subprocess.run([sys.executable, str(tool), str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    for name in ("HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"):
        assert name in res.stdout
    assert "473977418" in res.stdout
