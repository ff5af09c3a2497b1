"""Shared test helpers for tests/protocol: LinkPair (h11 ConnectionPair style) and hypothesis strategies."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from protocol._layout import MessageLayout
from protocol.connection import Event, Link

_INT_RANGES = {
    "B": (0, 2**8 - 1),
    "b": (-(2**7), 2**7 - 1),
    "H": (0, 2**16 - 1),
    "h": (-(2**15), 2**15 - 1),
    "I": (0, 2**32 - 1),
    "i": (-(2**31), 2**31 - 1),
    "Q": (0, 2**64 - 1),
    "q": (-(2**63), 2**63 - 1),
}


def int_values(code: str) -> st.SearchStrategy[int]:
    """Integers of a struct code, biased to 0 and the extremes (exercises trailing-zero truncation)."""
    lo, hi = _INT_RANGES[code]
    return st.one_of(st.just(0), st.sampled_from([lo, hi, 1, hi - 1]), st.integers(lo, hi))


def field_values(code: str, alen: int, allow_nan: bool = True) -> st.SearchStrategy[Any]:
    """Values of one wire field as pymavlink's constructor expects them."""
    if code == "c":
        text = st.binary(max_size=max(alen, 1)).map(lambda b: b.replace(b"\x00", b"A"))
        return st.one_of(st.just(b""), text)
    if code in "fd":
        width = 32 if code == "f" else 64
        scalar: st.SearchStrategy[Any] = st.one_of(
            st.just(0.0), st.floats(width=width, allow_nan=allow_nan, allow_infinity=True))
    else:
        scalar = int_values(code)
    if alen:
        return st.lists(scalar, min_size=alen, max_size=alen)
    return scalar


def message_rows(layout: MessageLayout, max_rows: int = 6, allow_nan: bool = True) -> st.SearchStrategy[Any]:
    """A list of 1..max_rows dicts {wire field: value} for one message type."""
    row = st.fixed_dictionaries({
        name: field_values(code, alen, allow_nan)
        for name, code, alen in zip(layout.wire_fields, layout.wire_codes, layout.array_lengths, strict=True)
    })
    return st.lists(row, min_size=1, max_size=max_rows)


def columns(layout: MessageLayout, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Turn row dicts into the column arrays the batch encoder takes."""
    cols: dict[str, Any] = {}
    for name, code in zip(layout.wire_fields, layout.wire_codes, strict=True):
        vals = [r[name] for r in rows]
        if code == "c":
            cols[name] = vals
        else:
            base = layout.dtype.fields[name][0]
            cols[name] = np.array(vals, dtype=base.base if base.shape else base)
    return cols


def pymavlink_message(layout: MessageLayout, row: dict[str, Any]) -> Any:
    """Build the pymavlink message object for one row."""
    return layout.msgcls(*[row[n] for n in layout.fieldnames])


def pack_with_pymavlink(
    layout: MessageLayout, row: dict[str, Any], sysid: int, compid: int, seq: int
) -> bytes:
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m.seq = seq
    return bytes(pymavlink_message(layout, row).pack(m))


def same_value(a: Any, b: Any) -> bool:
    """Equality that treats NaN == NaN and compares lists element-wise."""
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return bool(a == b)


class LinkPair:
    """Two Links wired together with no network: ``a`` (e.g. GCS) and ``b`` (e.g. vehicle)."""

    def __init__(self, a: Link, b: Link, addr_a: Any = ("a", 1), addr_b: Any = ("b", 2)) -> None:
        self.a = a
        self.b = b
        self.addr_a = addr_a
        self.addr_b = addr_b

    def send_a_to_b(self, msg: Any, now: float) -> list[Event]:
        self.b.receive_bytes(self.a.send(msg), self.addr_a, now)
        return self.b.events()

    def send_b_to_a(self, msg: Any, now: float) -> list[Event]:
        self.a.receive_bytes(self.b.send(msg), self.addr_b, now)
        return self.a.events()


def heartbeat(type_: int = 1, autopilot: int = 3, custom_mode: int = 15) -> Any:
    return mav.MAVLink_heartbeat_message(type_, autopilot, 129, custom_mode, 4, 3)
