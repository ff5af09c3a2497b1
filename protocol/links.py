"""Thin non-blocking links to one MAVLink peer each, for event loops that wait on them with
:mod:`selectors`: ``udpin`` (listen, answer the last sender) and ``tcp`` (a client that reconnects).

Every link hands back *whole frames*: a UDP datagram as it came, a TCP stream cut by
:class:`protocol.stream.StreamFramer` (one read -> the frames it completed), so the code above a link
never sees a partial frame, whatever the transport.

* :class:`UdpInLink` (``udpin:HOST:PORT``): binds HOST:PORT; the peer sends first (an autopilot
  configured to send there, as ArduPilot SITL's ``--serial1 udpclient:HOST:PORT``); we answer to the
  address we last heard from, as MAVProxy does. Before the first datagram, sends are dropped.
* :class:`TcpClientLink` (``tcp:HOST:PORT``): connects to a TCP server (ArduPilot SITL's serial ports,
  5760 + 10 i, 5762 + 10 i, ...) without blocking. When the server closes the connection, refuses it or an
  error occurs, the link logs it and reconnects: at once after the loss of an established connection, then
  with exponential backoff (``backoff_min`` doubling to ``backoff_max`` s) while attempts fail; each
  reconnection is logged with how long the link was down. Outgoing bytes that the kernel does not take at
  once wait in a bounded buffer (``max_pending`` bytes; beyond it new data is dropped and counted, as a
  UART with no room).

:class:`SelectorSync` keeps a selector's registration in step with links whose socket and interest change
(a TCP link has no socket while it waits to reconnect, wants EVENT_WRITE while connecting).

``time.monotonic`` is read for the backoff schedule only (or pass ``now``).
"""

from __future__ import annotations

import errno
import logging
import selectors
import socket
import time
from typing import Any

from .connstr import Connection
from .errors import PortInUseError
from .stream import StreamFramer
from .udp import nonblocking_udp_socket

__all__ = ["UdpInLink", "TcpClientLink", "SelectorSync", "open_link", "Link", "send_buffered", "flush_buffered"]

log = logging.getLogger(__name__)

_RECV = 65536



def send_buffered(sock: socket.socket, pending: bytearray, data: bytes, max_pending: int) -> bool | None:
    """Send ``data`` on the non-blocking stream socket ``sock`` behind the bytes still ``pending``.

    Returns:
        True: handed to the kernel now (what it did not take is appended to ``pending``); False: queued behind
        ``pending``; None: not sent, ``pending`` would exceed ``max_pending`` bytes.

    Raises:
        OSError: the send failed (the connection is gone).
    """
    if pending:
        if len(pending) + len(data) > max_pending:
            return None
        pending += data
        return False
    try:
        n = sock.send(data)
    except (BlockingIOError, InterruptedError):
        n = 0
    if n < len(data):
        pending += data[n:]
    return True


def flush_buffered(sock: socket.socket, pending: bytearray) -> None:
    """Send what the kernel takes of ``pending`` now and drop it from ``pending``.

    Raises:
        OSError: the send failed (the connection is gone).
    """
    try:
        n = sock.send(pending)
    except (BlockingIOError, InterruptedError):
        return
    del pending[:n]

class UdpInLink:
    """``udpin:HOST:PORT``: a bound UDP socket; the peer is whoever sent last.

    Raises:
        PortInUseError: HOST:PORT is taken.
        OSError: HOST is not a local address.
    """

    kind = "udpin"

    def __init__(self, conn: Connection, name: str = "") -> None:
        self.conn = conn
        self.name = name or str(conn)
        try:
            self.sock: socket.socket | None = nonblocking_udp_socket(conn.host, conn.port)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(conn.host, conn.port) from exc
            raise
        self.peer: tuple[str, int] | None = None
        self.sent = 0
        self.dropped = 0
        self.events: list[str] = []

    @property
    def up(self) -> bool:
        """A peer has been heard."""
        return self.peer is not None

    def selectable(self) -> tuple[socket.socket, int] | None:
        """The socket and the selector events it needs (None: nothing to wait on)."""
        return (self.sock, selectors.EVENT_READ) if self.sock is not None else None

    def on_ready(self, events: int, now: float | None = None) -> list[bytes]:
        """Read what is there: a list of datagrams (whole frames)."""
        out: list[bytes] = []
        if self.sock is None:
            return out
        for _ in range(4096):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP unreachable from an earlier send, ...
                log.debug("%s: receive error %s", self.name, exc)
                break
            peer = (addr[0], addr[1])
            if peer != self.peer:
                if self.peer is None:
                    log.info("%s: first datagram from %s:%d", self.name, *peer)
                else:
                    log.info("%s: peer moved from %s:%d to %s:%d", self.name, *self.peer, *peer)
                self.peer = peer
            out.append(data)
        return out

    def send(self, data: bytes) -> bool:
        """Send to the last peer; False (counted) before any peer was heard or on a send error."""
        if self.sock is None or self.peer is None:
            self.dropped += 1
            return False
        try:
            self.sock.sendto(data, self.peer)
        except OSError as exc:
            self.dropped += 1
            log.debug("%s: send failed: %s", self.name, exc)
            return False
        self.sent += 1
        return True

    def poll(self, now: float | None = None) -> None:
        """Nothing to do on a timer (for symmetry with :class:`TcpClientLink`)."""

    def drain_events(self) -> list[str]:
        """State changes since the last call (``"up"``, ``"down"``); a UDP link has none."""
        out, self.events = self.events, []
        return out

    def reap(self) -> None:
        """Nothing to reap (for symmetry with :class:`TcpClientLink`)."""

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpClientLink:
    """``tcp:HOST:PORT``: a non-blocking TCP client that reconnects with backoff.

    Args:
        conn: the connection (kind ``tcp``).
        name: for log lines (default: the connection string).
        backoff_min, backoff_max: first and largest wait (s) between two connection attempts.
        max_pending: bytes of outgoing data held while the kernel's buffer is full.

    Attributes:
        events: state changes not yet drained (``"up"`` on every (re)connection, ``"down"`` on every loss).
        connects: successful connections so far; reconnects = connects - 1.
    """

    kind = "tcp"

    def __init__(self, conn: Connection, name: str = "", *, backoff_min: float = 0.05, backoff_max: float = 2.0,
                 max_pending: int = 1 << 20) -> None:
        self.conn = conn
        self.name = name or str(conn)
        self.addr = (socket.gethostbyname(conn.host), conn.port)
        self.backoff_min = backoff_min
        self.backoff_max = backoff_max
        self.max_pending = max_pending
        self.sock: socket.socket | None = None
        self.connecting = False
        self.up = False
        self.framer = StreamFramer()
        self._out = bytearray()
        self._delay = backoff_min
        self._next_try = -float("inf")
        self._down_since: float | None = None
        self._failures = 0
        self._dead: list[socket.socket] = []
        self.connects = 0
        self.dropped = 0
        self.sent = 0
        self.events: list[str] = []

    # ------------------------------------------------------------------ connection
    def poll(self, now: float | None = None) -> None:
        """Start a connection attempt when one is due (call on a timer)."""
        if self.sock is not None:
            return
        now = time.monotonic() if now is None else now
        if now < self._next_try:
            return
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        err = s.connect_ex(self.addr)
        if err in (0, errno.EINPROGRESS, errno.EALREADY, errno.EWOULDBLOCK):
            self.sock = s
            self.connecting = err != 0
            if err == 0:
                self._connected(now)
            return
        s.close()
        self._failed(f"connect: {errno.errorcode.get(err, err)}", now)

    def _connected(self, now: float) -> None:
        self.connecting = False
        self.up = True
        self.connects += 1
        self.framer.reset()
        self._out.clear()
        if self.connects == 1:
            log.info("%s: connected", self.name)
        else:
            down = now - self._down_since if self._down_since is not None else 0.0
            log.warning("%s: reconnected after %.2f s (%d failed attempts)", self.name, down, self._failures)
        self._delay = self.backoff_min
        self._failures = 0
        self._down_since = None
        self.events.append("up")

    def _failed(self, why: str, now: float) -> None:
        """A connection attempt failed or an established connection ended."""
        was_up = self.up
        if self.sock is not None:
            # closed by reap(), after the selector let go of it (a closed fd number can be reused at once)
            self._dead.append(self.sock)
        self.sock = None
        self.connecting = False
        self.up = False
        if self._down_since is None:
            self._down_since = now
        if was_up:
            log.warning("%s: connection lost (%s); reconnecting", self.name, why)
            self.events.append("down")
            self._delay = self.backoff_min
        else:
            self._failures += 1
            if self._failures == 1 or self._failures % 50 == 0:
                log.warning("%s: cannot connect (%s); retrying every <= %.1f s (attempt %d)", self.name, why,
                            self.backoff_max, self._failures)
            self._delay = min(self.backoff_max, max(self.backoff_min, self._delay * 2.0))
        self._next_try = now if was_up else now + self._delay  # the first retry after a loss at once

    # ------------------------------------------------------------------ I/O
    def selectable(self) -> tuple[socket.socket, int] | None:
        """The socket and the selector events it needs (None while waiting to reconnect)."""
        if self.sock is None:
            return None
        ev = selectors.EVENT_READ
        if self.connecting or self._out:
            ev |= selectors.EVENT_WRITE
        return self.sock, ev

    def on_ready(self, events: int, now: float | None = None) -> list[bytes]:
        """Handle readiness: finish a connection, flush pending output, read. Returns whole-frame chunks."""
        if self.sock is None:
            return []
        now = time.monotonic() if now is None else now
        if self.connecting:
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err:
                self._failed(f"connect: {errno.errorcode.get(err, err)}", now)
                return []
            if not events & selectors.EVENT_WRITE:
                return []
            self._connected(now)
        if self._out:
            self._flush(now)
        out: list[bytes] = []
        if not events & selectors.EVENT_READ or self.sock is None:
            return out
        for _ in range(64):
            try:
                data = self.sock.recv(_RECV)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self._failed(str(exc), now)
                break
            if not data:
                self._failed("closed by the server", now)
                break
            chunk = self.framer.feed(data)
            if chunk:
                out.append(chunk)
            if len(data) < _RECV:
                break
        return out

    def send(self, data: bytes) -> bool:
        """Queue ``data`` and send what the kernel takes now; False (counted) while down or when the
        pending buffer is full."""
        if self.sock is None or not self.up:
            self.dropped += 1
            return False
        try:
            now_sent = send_buffered(self.sock, self._out, data, self.max_pending)
        except OSError as exc:
            self._failed(str(exc), time.monotonic())
            self.dropped += 1
            return False
        if now_sent is None:
            self.dropped += 1
            return False
        if now_sent:
            self.sent += 1
        return True

    def _flush(self, now: float) -> None:
        assert self.sock is not None
        try:
            flush_buffered(self.sock, self._out)
        except OSError as exc:
            self._failed(str(exc), now)

    def drain_events(self) -> list[str]:
        """State changes since the last call (``"up"``, ``"down"``)."""
        out, self.events = self.events, []
        return out

    def reap(self) -> None:
        """Close sockets of ended connections (after they were unregistered from any selector)."""
        for s in self._dead:
            s.close()
        self._dead.clear()

    def close(self) -> None:
        """Close the socket (idempotent); no reconnection afterwards."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.reap()
        self._next_try = float("inf")
        self.up = False


Link = UdpInLink | TcpClientLink


def open_link(conn: Connection, name: str = "") -> Link:
    """A link for a ``udpin`` or ``tcp`` connection (``udpout`` peers share a socket; see the hosts).

    Raises:
        ValueError: for ``udpout`` or an unknown kind.
        PortInUseError: a udpin port is taken.
        OSError: the host does not resolve or is not local (udpin).
    """
    if conn.kind == "udpin":
        return UdpInLink(conn, name)
    if conn.kind == "tcp":
        return TcpClientLink(conn, name)
    raise ValueError(f"{conn}: no per-peer link for {conn.kind!r}")


class SelectorSync:
    """Keep ``selector`` registrations in step with links whose socket or interest changes.

    Call :meth:`sync` after anything that may change a link's socket (a poll, a read, a send).
    """

    def __init__(self, selector: selectors.BaseSelector) -> None:
        self.sel = selector
        self._reg: dict[int, tuple[socket.socket, int]] = {}

    def sync(self, link: Any, data: Any) -> None:
        """Register, modify or unregister ``link`` (key data ``data``) as its :meth:`selectable` says."""
        key = id(link)
        want = link.selectable()
        have = self._reg.get(key)
        if have is not None and (want is None or want[0] is not have[0]):
            try:
                self.sel.unregister(have[0])
            except (KeyError, ValueError, OSError):
                pass
            del self._reg[key]
            have = None
        link.reap()
        if want is None:
            return
        if have is None:
            self.sel.register(want[0], want[1], data)
        elif have[1] != want[1]:
            self.sel.modify(want[0], want[1], data)
        self._reg[key] = want
