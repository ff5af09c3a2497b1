"""Thin non-blocking UDP transport: it only moves bytes (no MAVLink logic, no hidden clock).

:class:`UdpEndpoint` is one bound socket (loopback by default).  :class:`UdpMux` owns many endpoints --
one per simulated aircraft, thousands of them -- and waits on all of them at once with :mod:`selectors`
(epoll on Linux).  ``time.monotonic`` is used only to bound the select timeout.

Socket buffers: a swarm tick bursts thousands of datagrams, so we ask for 4 MiB SO_RCVBUF/SO_SNDBUF and
quietly accept what the OS grants (Linux caps at ``net.core.rmem_max``); the granted size is logged once
per endpoint at DEBUG.  With thousands of endpoints, raise ``ulimit -n`` (one fd each).
"""

from __future__ import annotations

import errno
import logging
import selectors
import socket
import time
from collections.abc import Iterable
from types import TracebackType

from .errors import InvalidArgumentError, PortInUseError

__all__ = ["UdpEndpoint", "UdpMux", "Address", "PortInUseError", "DEFAULT_BUFFER_BYTES", "nonblocking_udp_socket"]

log = logging.getLogger(__name__)

#: ``(host, port)`` as used by :mod:`socket` for IPv4.
Address = tuple[str, int]
#: Requested SO_RCVBUF / SO_SNDBUF size (bytes).
DEFAULT_BUFFER_BYTES = 4 * 1024 * 1024
_MAX_DATAGRAM = 65535


class UdpEndpoint:
    """One non-blocking IPv4 UDP socket.  Use :meth:`bind` to create it.

    Args:
        sock: an already bound, non-blocking ``SOCK_DGRAM`` socket (ownership is taken).
    """

    def __init__(self, sock: socket.socket) -> None:
        self._sock: socket.socket | None = sock
        self.address: Address = sock.getsockname()[:2]
        self.recv_errors = 0
        self.send_errors = 0

    @classmethod
    def bind(
        cls, host: str = "127.0.0.1", port: int = 0, *, buffer_bytes: int = DEFAULT_BUFFER_BYTES,
        reuse_address: bool = False,
    ) -> UdpEndpoint:
        """Create a socket bound to ``host:port`` (``port=0`` picks a free port).

        Args:
            host: local address, loopback by default ("0.0.0.0" for all interfaces).
            port: local port 0..65535.
            buffer_bytes: requested SO_RCVBUF/SO_SNDBUF (bytes); the OS may grant less.
            reuse_address: set SO_REUSEADDR (does not allow two live binds of a UDP port on Linux).

        Returns:
            The endpoint.

        Raises:
            PortInUseError: if ``host:port`` is already bound.
            InvalidArgumentError: if the port is out of range.
            OSError: for other socket errors (e.g. the host is not a local address).
        """
        if not 0 <= port <= 65535:
            raise InvalidArgumentError(f"port must be 0..65535, got {port}")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if reuse_address:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            _grow_buffers(sock, buffer_bytes)
            try:
                sock.bind((host, port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise PortInUseError(host, port) from exc
                raise
            sock.setblocking(False)
        except BaseException:
            sock.close()
            raise
        return cls(sock)

    def _s(self) -> socket.socket:
        if self._sock is None:
            raise InvalidArgumentError(f"UDP endpoint {self.address[0]}:{self.address[1]} is closed")
        return self._sock

    def fileno(self) -> int:
        """The socket's file descriptor (for selectors / event loops)."""
        return self._s().fileno()

    def send_to(self, data: bytes, addr: Address) -> bool:
        """Send one datagram without blocking.

        Args:
            data: the datagram (<= 65507 bytes; keep MAVLink datagrams <= ~1400 B for the MTU).
            addr: destination ``(host, port)``.

        Returns:
            True if the OS accepted it; False if it was dropped because the send buffer is full or the
            peer's port is closed (ICMP unreachable) -- counted in :attr:`send_errors` and logged at DEBUG.

        Raises:
            InvalidArgumentError: if the endpoint is closed.
            OSError: for errors other than "would block" / "connection refused".
        """
        try:
            self._s().sendto(data, addr)
            return True
        except (BlockingIOError, ConnectionRefusedError, InterruptedError) as exc:
            self.send_errors += 1
            log.debug("UDP %s:%d -> %s: datagram dropped (%s)", *self.address, addr, exc)
            return False

    def recv_all(self, max_datagrams: int = 100_000) -> list[tuple[bytes, Address]]:
        """Drain every datagram queued on the socket, never blocking.

        Args:
            max_datagrams: stop after this many (bounds the latency of one call).

        Returns:
            ``[(data, (host, port)), ...]`` in arrival order (possibly empty).

        Raises:
            InvalidArgumentError: if the endpoint is closed.
        """
        sock = self._s()
        out: list[tuple[bytes, Address]] = []
        recv = sock.recvfrom
        while len(out) < max_datagrams:
            try:
                data, addr = recv(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                # ICMP port-unreachable from an earlier send on Linux; not a receive error.
                self.recv_errors += 1
                continue
            out.append((data, addr[:2]))
        return out

    def close(self) -> None:
        """Close the socket; idempotent."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._sock is None

    def __enter__(self) -> UdpEndpoint:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _grow_buffers(sock: socket.socket, want: int) -> None:
    for opt, name in ((socket.SO_RCVBUF, "SO_RCVBUF"), (socket.SO_SNDBUF, "SO_SNDBUF")):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, want)
        except OSError as exc:
            log.debug("%s=%d refused (%s)", name, want, exc)
        got = sock.getsockopt(socket.SOL_SOCKET, opt)
        # Linux reports twice the usable size; below the request means the OS capped it.
        if got < want:
            log.debug("%s: asked %d bytes, OS granted %d", name, want, got)


def nonblocking_udp_socket(host: str = "127.0.0.1", port: int = 0,
                           buffer_bytes: int = DEFAULT_BUFFER_BYTES) -> socket.socket:
    """A bound, non-blocking IPv4 UDP socket with large buffers (for event loops that select on raw
    sockets: the group controllers and the ground station).

    Raises:
        OSError: if the address cannot be bound.
    """
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        _grow_buffers(s, buffer_bytes)
        s.bind((host, port))
        s.setblocking(False)
    except BaseException:
        s.close()
        raise
    return s


class UdpMux:
    """Many :class:`UdpEndpoint` s waited on together (epoll on Linux).

    Endpoints are addressed by the index returned from :meth:`add` (e.g. aircraft index).
    """

    def __init__(self) -> None:
        self._sel = selectors.DefaultSelector()
        self.endpoints: list[UdpEndpoint | None] = []

    def add(self, endpoint: UdpEndpoint) -> int:
        """Register an endpoint (the mux takes ownership); return its index."""
        idx = len(self.endpoints)
        self._sel.register(endpoint.fileno(), selectors.EVENT_READ, idx)
        self.endpoints.append(endpoint)
        return idx

    def bind_many(self, host: str, ports: Iterable[int], **kwargs: object) -> list[int]:
        """Bind one endpoint per port and register them.

        Args:
            host: local address.
            ports: ports to bind (0 = any free port).
            **kwargs: passed to :meth:`UdpEndpoint.bind`.

        Returns:
            The endpoint indices, in port order.

        Raises:
            PortInUseError: if a port is taken (endpoints bound so far stay registered).
        """
        return [self.add(UdpEndpoint.bind(host, p, **kwargs)) for p in ports]  # type: ignore[arg-type]

    def __getitem__(self, idx: int) -> UdpEndpoint:
        ep = self.endpoints[idx]
        if ep is None:
            raise InvalidArgumentError(f"endpoint {idx} was removed")
        return ep

    def __len__(self) -> int:
        return sum(ep is not None for ep in self.endpoints)

    def remove(self, idx: int) -> None:
        """Unregister and close endpoint ``idx``."""
        ep = self[idx]
        self._sel.unregister(ep.fileno())
        ep.close()
        self.endpoints[idx] = None

    def poll(self, timeout: float | None = 0.0) -> list[tuple[int, bytes, Address]]:
        """Wait up to ``timeout`` seconds for data, then drain every readable endpoint.

        Args:
            timeout: seconds to wait (0 = just check, ``None`` = wait forever).

        Returns:
            ``[(endpoint_index, data, (host, port)), ...]``; empty on timeout.
        """
        deadline = None if timeout is None else time.monotonic() + max(timeout, 0.0)
        while True:
            remaining = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            ready = self._sel.select(remaining)
            if ready or (deadline is not None and time.monotonic() >= deadline):
                break
        out: list[tuple[int, bytes, Address]] = []
        for key, _ in ready:
            idx = key.data
            ep = self.endpoints[idx]
            if ep is None:
                continue
            for data, addr in ep.recv_all():
                out.append((idx, data, addr))
        return out

    def close(self) -> None:
        """Close every endpoint and the selector; idempotent."""
        for ep in self.endpoints:
            if ep is not None:
                ep.close()
        self.endpoints = []
        self._sel.close()

    def __enter__(self) -> UdpMux:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
