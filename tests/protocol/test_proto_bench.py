"""Smoke test of the benchmark helper (tiny n; numbers are not asserted beyond being positive)."""

from __future__ import annotations

from bench_codec_helper import measure_codec


def test_measure_codec_runs() -> None:
    res = measure_codec(16, repeats=1)
    assert set(res) >= {"encode_pymavlink", "encode_batch", "decode_pymavlink", "decode_fast", "decode_batch"}
    assert all(v > 0 for v in res.values())
