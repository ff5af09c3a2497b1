"""UDP transport with real loopback sockets."""

from __future__ import annotations

import socket

import pytest
from protocol_helpers import heartbeat

from protocol.codec import Encoder, Parser
from protocol.errors import LocalProtocolError, PortInUseError
from protocol.udp import UdpEndpoint, UdpMux


def test_loopback_send_recv() -> None:
    with UdpEndpoint.bind("127.0.0.1", 0) as a, UdpEndpoint.bind("127.0.0.1", 0) as b:
        assert a.recv_all() == []
        frames = Encoder(1, 1).encode_many([heartbeat()] * 3)
        assert a.send_to(frames, b.address)
        assert a.send_to(b"second", b.address)
        got = []
        mux = UdpMux()
        idx = mux.add(b)
        for _ in range(50):
            got += mux.poll(0.1)
            if len(got) >= 2:
                break
        assert [g[0] for g in got] == [idx, idx]
        assert got[0][2] == a.address and got[0][1] == frames and got[1][1] == b"second"
        assert len(Parser().feed(got[0][1])) == 3
        assert isinstance(b.fileno(), int)
        mux.endpoints = []  # b is closed by its own context manager
        mux.close()


def test_port_in_use() -> None:
    with UdpEndpoint.bind("127.0.0.1", 0) as a:
        host, port = a.address
        with pytest.raises(PortInUseError, match=f"127.0.0.1:{port}") as ei:
            UdpEndpoint.bind(host, port)
        assert isinstance(ei.value, LocalProtocolError) and ei.value.port == port


def test_mux_many_endpoints_and_timeout() -> None:
    with UdpMux() as mux:
        idxs = mux.bind_many("127.0.0.1", [0] * 64)
        assert len(mux) == 64
        assert mux.poll(0.01) == []  # times out empty
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for i in idxs[::8]:
                tx.sendto(bytes([i]), mux[i].address)
            got: list = []
            for _ in range(50):
                got += mux.poll(0.1)
                if len(got) == 8:
                    break
        finally:
            tx.close()
        assert sorted(g[0] for g in got) == idxs[::8]
        assert all(g[1] == bytes([g[0]]) for g in got)
        mux.remove(idxs[0])
        assert len(mux) == 63
