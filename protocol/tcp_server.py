"""A TCP server port that serves one client at a time, as an ArduPilot SITL serial port does.

ArduPilot SITL (``libraries/AP_HAL_SITL/UARTDriver.cpp``) binds each TCP serial port (SERIAL0 on
5760 + 10 i, SERIAL1 on 5762 + 10 i, SERIAL2 on 5763 + 10 i), listens with a backlog, and accepts a new
client only while none is connected ("we only want 1 connection at a time"): a second client's connect
succeeds in the kernel's backlog but receives nothing until the first one disconnects. When the client
closes, the port accepts the next one. :class:`TcpServerPort` does the same, non-blocking: the event loop
waits on :meth:`TcpServerPort.selectable` (the listening socket while free, the client's socket while
connected) and calls :meth:`TcpServerPort.on_ready`.

Incoming bytes are cut into whole MAVLink frames (:class:`protocol.stream.StreamFramer`); outgoing bytes
the kernel does not take at once wait in a bounded buffer (beyond ``max_pending`` new data is dropped and
counted, as a UART without room).
"""

from __future__ import annotations

import errno
import logging
import selectors
import socket

from .errors import PortInUseError
from .links import flush_buffered, send_buffered
from .stream import StreamFramer

__all__ = ["TcpServerPort"]

log = logging.getLogger(__name__)


class TcpServerPort:
    """One listening TCP port with at most one client.

    Args:
        host: address to bind.
        port: port to bind (0: the system picks one; see :attr:`port`).
        name: for log lines.
        max_pending: outgoing bytes held while the kernel's send buffer is full.

    Raises:
        PortInUseError: ``host:port`` is taken (``kind`` "TCP").
    """

    def __init__(self, host: str, port: int, name: str = "", *, max_pending: int = 1 << 20) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise PortInUseError(host, port, proto="TCP") from exc
                raise
            s.listen(5)
            s.setblocking(False)
        except BaseException:
            s.close()
            raise
        self.listener: socket.socket | None = s
        self.host = host
        self.port = int(s.getsockname()[1])
        self.name = name or f"tcp:{host}:{self.port}"
        self.client: socket.socket | None = None
        self.framer = StreamFramer()
        self.max_pending = max_pending
        self._out = bytearray()
        self._dead: list[socket.socket] = []
        self.clients = 0
        self.dropped = 0
        self.events: list[str] = []

    @property
    def connected(self) -> bool:
        """A client is connected."""
        return self.client is not None

    def selectable(self) -> tuple[socket.socket, int] | None:
        """What to wait on: the listening socket while free, else the client (with EVENT_WRITE while
        output is pending)."""
        if self.client is not None:
            ev = selectors.EVENT_READ | (selectors.EVENT_WRITE if self._out else 0)
            return self.client, ev
        if self.listener is not None:
            return self.listener, selectors.EVENT_READ
        return None

    def on_ready(self, events: int) -> list[bytes]:
        """Accept a waiting client, or flush and read the connected one. Returns whole-frame chunks."""
        if self.client is None:
            self._accept()
            return []
        if events & selectors.EVENT_WRITE and self._out:
            self._flush()
        out: list[bytes] = []
        for _ in range(64):
            if self.client is None:
                break
            try:
                data = self.client.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self._drop(str(exc))
                break
            if not data:
                self._drop("closed by the client")
                break
            chunk = self.framer.feed(data)
            if chunk:
                out.append(chunk)
            if len(data) < 65536:
                break
        return out

    def _accept(self) -> None:
        if self.listener is None:
            return
        try:
            c, addr = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            log.debug("%s: accept failed: %s", self.name, exc)
            return
        c.setblocking(False)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = c
        self.clients += 1
        self.framer.reset()
        self._out.clear()
        log.info("%s: client %s:%d connected", self.name, addr[0], addr[1])
        self.events.append("up")

    def _drop(self, why: str) -> None:
        if self.client is None:
            return
        self._dead.append(self.client)
        self.client = None
        self._out.clear()
        log.info("%s: client gone (%s); accepting the next one", self.name, why)
        self.events.append("down")

    def disconnect(self) -> None:
        """Close the current client's connection (the next client may connect)."""
        self._drop("closed by the server")

    def send(self, data: bytes) -> bool:
        """Send to the client; False (counted) without a client or when the pending buffer is full."""
        c = self.client
        if c is None:
            self.dropped += 1
            return False
        try:
            if send_buffered(c, self._out, data, self.max_pending) is None:
                self.dropped += 1
                return False
        except OSError as exc:
            self._drop(str(exc))
            self.dropped += 1
            return False
        return True

    def _flush(self) -> None:
        assert self.client is not None
        try:
            flush_buffered(self.client, self._out)
        except OSError as exc:
            self._drop(str(exc))

    def drain_events(self) -> list[str]:
        """``"up"`` / ``"down"`` since the last call."""
        out, self.events = self.events, []
        return out

    def reap(self) -> None:
        """Close sockets of ended connections (after the event loop unregistered them)."""
        for s in self._dead:
            s.close()
        self._dead.clear()

    def close(self) -> None:
        """Close the client and the listening socket (idempotent)."""
        if self.client is not None:
            self.client.close()
            self.client = None
        self.reap()
        if self.listener is not None:
            self.listener.close()
            self.listener = None
