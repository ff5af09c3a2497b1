"""MAVProxy-style connection strings: ``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``udp:HOST:PORT``
(same as udpin), ``tcp:HOST:PORT``.

``udpout``: we send first to HOST:PORT (how MAVProxy and fwswarm reach a listening autopilot);
``udpin``: we listen on HOST:PORT and answer whoever sends; ``tcp``: we connect to HOST:PORT (ArduPilot
SITL's SERIAL0 is ``tcp:127.0.0.1:5760``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Connection", "parse_connection"]

_KINDS = ("udpout", "udpin", "tcp")


@dataclass(frozen=True)
class Connection:
    """A parsed connection string."""

    kind: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)``."""
        return (self.host, self.port)


def parse_connection(text: str) -> Connection:
    """Parse ``KIND:HOST:PORT``.

    Raises:
        ValueError: naming the string and the expected form.
    """
    parts = str(text).strip().split(":")
    if len(parts) == 3 and parts[0] == "udp":
        parts[0] = "udpin"
    if len(parts) != 3 or parts[0] not in _KINDS:
        raise ValueError(f"connection {text!r}: expected udpout:HOST:PORT, udpin:HOST:PORT or tcp:HOST:PORT")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"connection {text!r}: port {parts[2]!r} is not a number") from None
    if not 0 < port < 65536 or not parts[1]:
        raise ValueError(f"connection {text!r}: needs a host and a port 1..65535")
    return Connection(parts[0], parts[1], port)
