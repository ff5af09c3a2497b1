"""Stream framing, TCP / udpin links and connection strings, with real loopback sockets."""

from __future__ import annotations

import logging
import selectors
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.connstr import Connection, companion_link, expand_connections, parse_connection
from protocol.errors import PortInUseError
from protocol.links import SelectorSync, TcpClientLink, UdpInLink
from protocol.signing import SigningConfig
from protocol.stream import StreamFramer
from protocol.tcp_server import TcpServerPort


def _frames() -> tuple[list[bytes], bytes]:
    """Valid frames of several kinds (v2, v2 signed, v1, an id no dialect here knows) and a stream of them
    with garbage between (including a false start marker with a length that runs into the next frame)."""
    enc = Encoder(7, 1)
    hb = enc.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
    pos = enc.encode(mav.MAVLink_local_position_ned_message(1234, 1.5, -2.25, -100.0, 0.4, 0.3, 0.0))
    txt = enc.encode(mav.MAVLink_statustext_message(6, b"hello over tcp"))
    signed = Encoder(7, 1, signing=SigningConfig.from_passphrase("k", initial_timestamp=1)).encode(
        mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
    v1 = bytes.fromhex("fe09000701") + bytes([0]) + bytes(9)  # HEARTBEAT as MAVLink 1, CRC filled below
    from fastcrc import crc16

    crc = crc16.mcrf4xx(bytes((mav.MAVLink_heartbeat_message.crc_extra,)), crc16.mcrf4xx(v1[1:], 0xFFFF))
    v1 = v1 + bytes((crc & 0xFF, crc >> 8))
    unknown = bytearray(enc.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)))
    unknown[7:10] = (60000).to_bytes(3, "little")  # an id outside every dialect here: trusted by framing
    valid = [hb, pos, txt, signed, v1, bytes(unknown)]  # the unknown one is passed on once hb follows
    stream = (b"\x00\x01junk" + hb + b"\xfd\x30\x00garbage" + pos + txt + b"\xfe\x01" + signed + v1 + b"zz"
              + bytes(unknown) + hb)
    return [*valid, hb], stream


def test_framer_cuts_a_stream_split_at_every_offset() -> None:
    valid, stream = _frames()
    want = b"".join(valid)
    whole = StreamFramer()
    assert whole.feed(stream) == want and whole.pending == 0
    assert whole.stats.garbage_bytes > 0 and whole.stats.unknown_msgid == 1
    for k in range(len(stream) + 1):
        f = StreamFramer()
        got = f.feed(stream[:k]) + f.feed(stream[k:])
        assert got == want, k
        assert f.pending == 0
    f = StreamFramer()
    assert b"".join(f.feed(stream[k:k + 1]) for k in range(len(stream))) == want
    msgs = Parser().feed(want)
    assert [m.get_type() for m in msgs][:3] == ["HEARTBEAT", "LOCAL_POSITION_NED", "STATUSTEXT"]
    assert msgs[1].time_boot_ms == 1234


def test_framer_drops_a_corrupted_frame_and_keeps_the_next() -> None:
    valid, _ = _frames()
    bad = bytearray(valid[1])
    bad[12] ^= 0xFF  # payload byte: CRC no longer matches
    f = StreamFramer()
    assert f.feed(bytes(bad) + valid[0]) == valid[0]
    assert f.stats.bad_crc == 1


def _pump(sel: selectors.BaseSelector, sync: SelectorSync | None, links: list,
          until: object, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for link in links:
            if isinstance(link, TcpClientLink):
                link.poll()
            if sync is not None:
                sync.sync(link, link)
        for key, ev in sel.select(0.02):
            key.data.on_ready(ev)  # type: ignore[attr-defined]
            if sync is not None:
                sync.sync(key.data, key.data)
        if until():  # type: ignore[operator]
            return
    raise AssertionError("condition not reached")


def test_tcp_link_reconnects_when_the_server_closes(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="protocol")
    server = TcpServerPort("127.0.0.1", 0, "test port")
    client = TcpClientLink(Connection("tcp", "127.0.0.1", server.port), "test link", backoff_min=0.01)
    sel = selectors.DefaultSelector()
    sync = SelectorSync(sel)
    got: list[bytes] = []

    class Srv:  # the server port in the same selector
        def selectable(self):  # type: ignore[no-untyped-def]
            return server.selectable()

        def reap(self) -> None:
            server.reap()

        def on_ready(self, ev: int) -> None:
            got.extend(server.on_ready(ev))

    srv = Srv()
    valid, _ = _frames()
    try:
        _pump(sel, sync, [client, srv], lambda: client.up and server.connected)
        assert client.drain_events() == ["up"] and server.drain_events() == ["up"]
        assert client.send(valid[0] + valid[1][:5]) and client.send(valid[1][5:])
        _pump(sel, sync, [client, srv], lambda: len(got) >= 1 and b"".join(got) == valid[0] + valid[1])
        server.disconnect()  # the autopilot closes the port
        _pump(sel, sync, [client, srv], lambda: client.connects == 2 and client.up)
        assert client.drain_events() == ["down", "up"]
        assert server.clients == 2
        assert "connection lost" in caplog.text and "reconnected after" in caplog.text
        assert server.send(valid[2])
        chunks: list[bytes] = []
        deadline = time.monotonic() + 5
        while not chunks and time.monotonic() < deadline:
            for key, ev in sel.select(0.02):
                if key.data is client:
                    chunks += client.on_ready(ev)
                else:
                    key.data.on_ready(ev)
                sync.sync(key.data, key.data)
        assert chunks == [valid[2]]
    finally:
        client.close()
        server.close()
        sel.close()


def test_tcp_link_backs_off_while_nobody_listens(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="protocol")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    link = TcpClientLink(Connection("tcp", "127.0.0.1", port), "nobody", backoff_min=0.01, backoff_max=0.08)
    sel = selectors.DefaultSelector()
    sync = SelectorSync(sel)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.5:
            link.poll()
            sync.sync(link, link)
            for _key, ev in sel.select(0.01):
                link.on_ready(ev)
                sync.sync(link, link)
        assert not link.up and link.connects == 0
        assert 3 <= link._failures <= 60  # backoff: far fewer attempts than polls
        assert not link.send(b"x") and link.dropped == 1
        assert "cannot connect" in caplog.text
    finally:
        link.close()
        sel.close()


def test_tcp_server_port_serves_one_client_at_a_time() -> None:
    server = TcpServerPort("127.0.0.1", 0)
    a = socket.create_connection(("127.0.0.1", server.port))
    b = socket.create_connection(("127.0.0.1", server.port))  # waits in the backlog, as with SITL
    try:
        server.on_ready(selectors.EVENT_READ)
        assert server.connected and server.clients == 1
        assert server.send(b"to the first")
        a.settimeout(2)
        assert a.recv(100) == b"to the first"
        b.settimeout(0.2)
        with pytest.raises(TimeoutError):
            b.recv(100)
        a.close()
        deadline = time.monotonic() + 2
        while server.connected and time.monotonic() < deadline:
            server.on_ready(selectors.EVENT_READ)
        server.reap()
        server.on_ready(selectors.EVENT_READ)  # accepts the one that waited
        assert server.clients == 2
        server.send(b"now you")
        b.settimeout(2)
        assert b.recv(100) == b"now you"
        with pytest.raises(PortInUseError, match=f"TCP 127.0.0.1:{server.port}"):
            TcpServerPort("127.0.0.1", server.port)
    finally:
        a.close()
        b.close()
        server.close()


def test_udpin_link_answers_the_last_sender() -> None:
    link = UdpInLink(Connection("udpin", "127.0.0.1", 0))
    assert link.sock is not None
    port = link.sock.getsockname()[1]
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    a.settimeout(2)
    try:
        assert not link.send(b"nobody yet") and link.dropped == 1
        a.sendto(b"hello", ("127.0.0.1", port))
        deadline = time.monotonic() + 2
        got: list[bytes] = []
        while not got and time.monotonic() < deadline:
            got = link.on_ready(selectors.EVENT_READ)
        assert got == [b"hello"] and link.peer == a.getsockname()
        assert link.send(b"answer")
        assert a.recv(100) == b"answer"
        with pytest.raises(PortInUseError):
            UdpInLink(parse_connection(f"udpin:127.0.0.1:{port}"))
    finally:
        a.close()
        link.close()


def test_connection_strings_and_ranges() -> None:
    got = expand_connections(["tcp:127.0.0.1:5760-5790/10", "udpout:localhost:14600-14601,udpin:0.0.0.0:14550"])
    assert [str(c) for c in got] == ["tcp:127.0.0.1:5760", "tcp:127.0.0.1:5770", "tcp:127.0.0.1:5780",
                                     "tcp:127.0.0.1:5790", "udpout:localhost:14600", "udpout:localhost:14601",
                                     "udpin:0.0.0.0:14550"]
    assert str(companion_link(got[1])) == "tcp:127.0.0.1:5772"  # SITL SERIAL1 of instance 1
    assert companion_link(got[4]) == got[4]
    assert str(companion_link(got[6])) == "udpin:0.0.0.0:14552"
    for bad, why in (("tcp:127.0.0.1", "expected"), ("tcp:h:5760-5700", "bad port range"),
                     ("tcp:h:5760-5790/0", "bad port range"), ("serial:/dev/tty:1", "expected"),
                     ("tcp:h:x-y", "P1-P2"), ("udpout:h:70000", "1..65535")):
        with pytest.raises(ValueError, match=why) as ei:
            expand_connections([bad], "--vehicles")
        assert "--vehicles" in str(ei.value) and "\n" not in str(ei.value)
