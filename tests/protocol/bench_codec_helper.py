"""Micro-benchmark of the protocol codecs vs plain pymavlink (for the team lead to wire into benchmarks/).

``measure_codec(n)`` returns microseconds per message (best of ``repeats`` runs) for a batch of ``n``
GLOBAL_POSITION_INT (telemetry out) and SET_POSITION_TARGET_LOCAL_NED (setpoints in) frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from protocol.batch import BatchDecoder, BatchEncoder
from protocol.codec import Encoder, Parser
from protocol.fastpath import FastDecoder


def _best_us_per_msg(fn: Callable[[], Any], n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def measure_codec(n: int = 360, repeats: int = 5) -> dict[str, float]:
    """Measure encode/decode cost per message.

    Args:
        n: messages per batch (e.g. 360 aircraft).
        repeats: runs per measurement; the fastest is reported.

    Returns:
        Dict of µs per message: ``encode_pymavlink``, ``encode_ours`` (Encoder), ``encode_batch``
        (BatchEncoder incl. packet list), ``decode_pymavlink`` (parse_char per frame), ``decode_parser``
        (Parser per datagram), ``decode_parser_fast``, ``decode_fast`` (FastDecoder.decode),
        ``decode_batch`` (BatchDecoder), each for GLOBAL_POSITION_INT, plus ``*_sp`` variants for the
        inbound SET_POSITION_TARGET_LOCAL_NED where relevant.
    """
    rng = np.random.default_rng(0)
    lat = rng.integers(470000000, 480000000, n)
    lon = rng.integers(80000000, 90000000, n)
    alt = rng.integers(100000, 600000, n)
    vx = rng.integers(-3000, 3000, n)
    hdg = rng.integers(0, 36000, n)
    cols = {"time_boot_ms": 123456, "lat": lat, "lon": lon, "alt": alt, "relative_alt": alt - 100000,
            "vx": vx, "vy": -vx, "vz": 0, "hdg": hdg}
    sysids = np.arange(n) % 255 + 1
    rows = [(123456, int(lat[i]), int(lon[i]), int(alt[i]), int(alt[i] - 100000), int(vx[i]), int(-vx[i]), 0,
             int(hdg[i])) for i in range(n)]
    ref = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    out: dict[str, float] = {}

    def enc_pymavlink() -> None:
        for r in rows:
            mav.MAVLink_global_position_int_message(*r).pack(ref)

    ours = Encoder(1, 1)

    def enc_ours() -> None:
        for r in rows:
            ours.encode(mav.MAVLink_global_position_int_message(*r))

    benc = BatchEncoder("GLOBAL_POSITION_INT")
    seq = np.zeros(n, dtype=np.uint8)

    def enc_batch() -> None:
        benc.encode(cols, sysid=sysids, compid=1, seq=seq).packets()

    out["encode_pymavlink"] = _best_us_per_msg(enc_pymavlink, n, repeats)
    out["encode_ours"] = _best_us_per_msg(enc_ours, n, repeats)
    out["encode_batch"] = _best_us_per_msg(enc_batch, n, repeats)

    frames = benc.encode(cols, sysid=sysids, compid=1, seq=seq).packets()
    sp = mav.MAVLink_set_position_target_local_ned_message(1000, 1, 1, 1, 3527, 0, 0, 0, 20.0, 1.5, -0.5,
                                                           0, 0, 0, 0, 0)
    sp_frames = [Encoder(255, 190).encode(sp) for _ in range(n)]

    def make_dec_pymavlink(fr: list[bytes]) -> Callable[[], None]:
        def run() -> None:
            m = mav.MAVLink(None)
            for f in fr:
                m.parse_char(f)
        return run

    def make_dec_parser(fr: list[bytes], fast: bool) -> Callable[[], None]:
        def run() -> None:
            p = Parser(fast=fast)
            for f in fr:
                p.feed(f)
        return run

    fdec = FastDecoder()

    def make_dec_fast(fr: list[bytes]) -> Callable[[], None]:
        def run() -> None:
            for f in fr:
                fdec.decode(f)
        return run

    bdec = BatchDecoder("GLOBAL_POSITION_INT")
    out["decode_pymavlink"] = _best_us_per_msg(make_dec_pymavlink(frames), n, repeats)
    out["decode_parser"] = _best_us_per_msg(make_dec_parser(frames, False), n, repeats)
    out["decode_parser_fast"] = _best_us_per_msg(make_dec_parser(frames, True), n, repeats)
    out["decode_fast"] = _best_us_per_msg(make_dec_fast(frames), n, repeats)
    out["decode_batch"] = _best_us_per_msg(lambda: bdec.decode(frames), n, repeats)
    out["decode_pymavlink_sp"] = _best_us_per_msg(make_dec_pymavlink(sp_frames), n, repeats)
    out["decode_parser_fast_sp"] = _best_us_per_msg(make_dec_parser(sp_frames, True), n, repeats)
    out["decode_fast_sp"] = _best_us_per_msg(make_dec_fast(sp_frames), n, repeats)
    return out


if __name__ == "__main__":
    import json
    import sys

    json.dump(measure_codec(int(sys.argv[1]) if len(sys.argv) > 1 else 360), sys.stdout, indent=1)
