"""The simulated autopilots' serial-port links, as ArduPilot SITL offers them (thin I/O).

Besides its UDP endpoint (``base_port + i``), aircraft ``i`` can serve

* **TCP serial ports** (``SimConfig.tcp_base = B``): SERIAL0 on ``B + 10 i``, SERIAL1 on ``B + 10 i + 2`` and
  SERIAL2 on ``B + 10 i + 3`` -- the layout of ArduPilot SITL instance ``i`` with ``B = 5760``. Each port
  serves one client at a time (:class:`protocol.tcp_server.TcpServerPort`, as SITL's UARTDriver); while a
  client is connected it is a peer of the aircraft that gets telemetry whether it speaks or not (ArduPilot
  streams on every MAVLink serial port), and when it goes the port accepts the next one.
* **UDP client ports** (``SimConfig.udp_client_base = U``): the aircraft sends from its UDP endpoint to
  ``udp_client_host:U + 10 i`` (SERIAL0) and ``U + 10 i + 2`` (SERIAL1) without waiting to be heard, as SITL's
  ``--serialN udpclient:HOST:PORT``; a ground station or controller listens there (``udpin:``) and answers.

A TCP port's peer key in the autopilot core (:class:`SerialPeer`) is the port itself, not the client's
address: a client that reconnects is the same peer (its stream rates and, for a controller, its place in
the lockstep clock carry over), as an ArduPilot serial channel keeps its state across connections.
Everything is waited on in the simulator's epoll; nothing here spawns a thread.
"""

from __future__ import annotations

import logging
import select
import selectors
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

from protocol.tcp_server import TcpServerPort

__all__ = ["SerialPeer", "SerialLinks", "TCP_SERIAL_OFFSETS", "UDP_CLIENT_OFFSETS", "INSTANCE_STRIDE"]

log = logging.getLogger(__name__)

INSTANCE_STRIDE = 10
"""Ports between two SITL instances (ArduPilot: ``-I N`` adds 10 N)."""
TCP_SERIAL_OFFSETS = (0, 2, 3)
"""SERIAL0, SERIAL1, SERIAL2 of one instance, from its base port (SITL: tcp:0, tcp:2, tcp:3)."""
UDP_CLIENT_OFFSETS = (0, 2)
"""The UDP destinations of one aircraft (SERIAL0: the ground station, SERIAL1: its controller)."""


@dataclass(frozen=True)
class SerialPeer:
    """Peer key of a TCP serial port: aircraft ``aircraft``'s SERIAL ``serial`` on TCP port ``port``."""

    aircraft: int
    serial: int
    port: int

    def __str__(self) -> str:
        return f"SERIAL{self.serial}(tcp:{self.port})"


class SerialLinks:
    """Every TCP serial port and UDP client destination of one simulator.

    Args:
        config: the simulator configuration (``tcp_base``, ``udp_client_base``, ``udp_client_host``, host).
        epoll: the simulator's epoll object; the ports register themselves in it.

    Raises:
        PortInUseError: a TCP port is taken (nothing stays bound).
    """

    def __init__(self, config: Any, epoll: Any) -> None:
        self._ep = epoll
        self.ports: list[TcpServerPort] = []
        self.peer_of: dict[int, SerialPeer] = {}  # id(port) -> key
        self.port_of: dict[SerialPeer, TcpServerPort] = {}
        self._fd: dict[int, TcpServerPort] = {}
        self._reg: dict[int, tuple[int, int]] = {}  # id(port) -> (fd, epoll mask)
        self.tcp_ports: list[list[int]] = []
        self.udp_peers: list[tuple[int, tuple[str, int]]] = []
        n = config.count
        try:
            if config.tcp_base is not None:
                for i in range(n):
                    row = []
                    for k, off in enumerate(TCP_SERIAL_OFFSETS):
                        want = config.tcp_base + INSTANCE_STRIDE * i + off if config.tcp_base else 0
                        p = TcpServerPort(config.host, want, f"aircraft {i} SERIAL{k}")
                        key = SerialPeer(i, k, p.port)
                        self.ports.append(p)
                        self.peer_of[id(p)] = key
                        self.port_of[key] = p
                        row.append(p.port)
                        self._sync(p)
                    self.tcp_ports.append(row)
        except BaseException:
            self.close()
            raise
        if config.udp_client_base is not None:
            host = config.udp_client_host
            for i in range(n):
                for off in UDP_CLIENT_OFFSETS:
                    self.udp_peers.append((i, (host, config.udp_client_base + INSTANCE_STRIDE * i + off)))

    def __contains__(self, fd: int) -> bool:
        return fd in self._fd

    def _sync(self, p: TcpServerPort) -> None:
        want = p.selectable()
        have = self._reg.get(id(p))
        mask = 0
        if want is not None:
            mask = select.EPOLLIN | (select.EPOLLOUT if want[1] & selectors.EVENT_WRITE else 0)
        if have is not None and (want is None or have[0] != want[0].fileno()):
            try:
                self._ep.unregister(have[0])
            except (OSError, ValueError):
                pass
            self._fd.pop(have[0], None)
            del self._reg[id(p)]
            have = None
        p.reap()
        if want is None:
            return
        fd = want[0].fileno()
        if have is None:
            self._ep.register(fd, mask)
        elif have[1] != mask:
            self._ep.modify(fd, mask)
        self._reg[id(p)] = (fd, mask)
        self._fd[fd] = p

    def on_event(self, fd: int, mask: int) -> tuple[int, SerialPeer, list[bytes], list[str]]:
        """Handle epoll readiness of ``fd``: ``(aircraft, peer, whole-frame chunks, events)`` where events are
        ``"up"`` (a client connected) / ``"down"`` (it left)."""
        p = self._fd[fd]
        key = self.peer_of[id(p)]
        ev = (selectors.EVENT_READ if mask & (select.EPOLLIN | select.EPOLLHUP | select.EPOLLERR) else 0) | (
            selectors.EVENT_WRITE if mask & select.EPOLLOUT else 0)
        chunks = p.on_ready(ev)
        events = p.drain_events()
        self._sync(p)
        return key.aircraft, key, chunks, events

    def send(self, peer: SerialPeer, data: bytes) -> bool:
        """Send ``data`` to the client of ``peer``'s port (dropped without a client)."""
        p = self.port_of[peer]
        ok = p.send(data)
        self._sync(p)  # interest in EVENT_WRITE may have changed, or the client may be gone
        return ok

    def connected_peers(self) -> list[tuple[int, Hashable]]:
        """``(aircraft, peer)`` of every link that gets telemetry without being heard: connected TCP clients
        and the UDP client destinations."""
        out: list[tuple[int, Hashable]] = [(self.peer_of[id(p)].aircraft, self.peer_of[id(p)]) for p in self.ports
                                           if p.connected]
        out += self.udp_peers
        return out

    def drain_events(self) -> list[tuple[int, SerialPeer, str]]:
        """Connection changes noticed outside :meth:`on_event` (a send that found the client gone)."""
        out = []
        for p in self.ports:
            for e in p.drain_events():
                k = self.peer_of[id(p)]
                out.append((k.aircraft, k, e))
        return out

    def close(self) -> None:
        """Close every port (idempotent)."""
        for fd, _ in list(self._reg.values()):
            try:
                self._ep.unregister(fd)
            except (OSError, ValueError):
                pass
        self._reg.clear()
        self._fd.clear()
        for p in self.ports:
            p.close()
        self.ports = []
