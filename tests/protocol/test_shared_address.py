"""Several vehicles behind one address: connection strings with a system id, and datagrams cut by sender."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder
from protocol.connstr import Connection, companion_link, expand_connections, parse_connection
from protocol.rxfilter import split_by_source


def test_sysid_suffix_parses_prints_and_expands() -> None:
    c = parse_connection("udpout:127.0.0.1:14600#3")
    assert c == Connection("udpout", "127.0.0.1", 14600, 3)
    assert str(c) == "udpout:127.0.0.1:14600#3"
    assert parse_connection(str(c)) == c
    assert companion_link(c) == c  # the controller writes to the same shared address, to the same system
    got = expand_connections(["udpout:127.0.0.1:14600#1-3,udpout:127.0.0.1:14601#7", "udpout:h:5-6"])
    assert [(x.port, x.sysid) for x in got] == [(14600, 1), (14600, 2), (14600, 3), (14601, 7), (5, 0), (6, 0)]
    assert str(parse_connection("udpout:h:5")) == "udpout:h:5"  # no suffix without a system id


@pytest.mark.parametrize("text, what", [
    ("udpout:h:5#0", "1..255"), ("udpout:h:5#x", "1..255"), ("udpout:h:5#300", "1..255"),
    ("tcp:h:5#2", "udpout"), ("udpin:h:5#2", "udpout")])
def test_bad_sysid_suffix_is_refused_with_its_reason(text: str, what: str) -> None:
    with pytest.raises(ValueError, match=what):
        parse_connection(text)


def test_bad_sysid_range_names_the_option() -> None:
    with pytest.raises(ValueError, match="--vehicles 'udpout:h:5#3-1'"):
        expand_connections(["udpout:h:5#3-1"])


def _frames(sysid: int, n: int) -> bytes:
    enc = Encoder(sysid, 1)
    return b"".join(enc.encode(mav.MAVLink_local_position_ned_message(k, 1.0, 2.0, 3.0, 0, 0, 0)) for k in range(n))


def test_split_by_source_keeps_order_and_runs() -> None:
    a, b, c = _frames(1, 2), _frames(2, 3), _frames(1, 1)
    assert split_by_source(a + b + c) == [(1, a), (2, b), (1, c)]
    assert split_by_source(a) == [(1, a)]
    assert split_by_source(b"") == []


def test_split_by_source_puts_garbage_with_the_run_it_follows() -> None:
    a, b = _frames(4, 1), _frames(5, 1)
    junk = b"\x00\x01\x02"
    assert split_by_source(junk + a) == [(-1, junk), (4, a)]
    assert split_by_source(a + junk + b) == [(4, a + junk), (5, b)]
    cut = b[:-3]  # a truncated last frame: bytes of the run before it
    assert split_by_source(a + cut) == [(4, a + cut)]


def test_split_by_source_reads_mavlink1_headers() -> None:
    from pymavlink.dialects.v10 import common as mav1

    link = mav1.MAVLink(None, srcSystem=6, srcComponent=1)
    a = b"".join(bytes(mav1.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(link)) for _ in range(2))
    assert a[0] == 0xFE
    b = _frames(7, 1)
    assert split_by_source(a + b) == [(6, a), (7, b)]
