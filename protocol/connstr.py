"""MAVProxy-style connection strings: ``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``udp:HOST:PORT``
(same as udpin), ``tcp:HOST:PORT``.

``udpout``: we send first to HOST:PORT (how MAVProxy and fwswarm reach a listening autopilot);
``udpin``: we listen on HOST:PORT and answer whoever sent last (the autopilot sends first, as ArduPilot
SITL's ``--serialN udpclient:HOST:PORT``); ``tcp``: we connect to HOST:PORT (ArduPilot SITL's serial
ports are TCP servers: SERIAL0 on 5760 + 10 i for instance i, SERIAL1 on 5762 + 10 i, SERIAL2 on
5763 + 10 i, each taking one client at a time).

:func:`expand_connections` also takes ranges, one connection per port: ``KIND:HOST:P1-P2`` (every port)
and ``KIND:HOST:P1-P2/STEP`` (every STEP-th, e.g. ``tcp:127.0.0.1:5760-5790/10`` for four SITL
instances); :func:`companion_link` is the link a group controller uses beside the ground station's.

Several vehicles behind one address (``fwswarm vehicles --endpoints network``: one UDP endpoint per MAVLink
network, as vehicles behind one radio or router) are told apart by system id: ``udpout:HOST:PORT#S`` is the vehicle
with system id S at that address, and ``udpout:HOST:PORT#S1-S2`` one connection per system id S1..S2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Connection", "parse_connection", "expand_connections", "companion_link", "COMPANION_PORT_OFFSET"]

_KINDS = ("udpout", "udpin", "tcp")


@dataclass(frozen=True)
class Connection:
    """A parsed connection string."""

    kind: str
    host: str
    port: int
    sysid: int = 0
    """The vehicle's system id where several vehicles share the address (``#S``); 0: the only one there."""

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}" + (f"#{self.sysid}" if self.sysid else "")

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)``."""
        return (self.host, self.port)


def parse_connection(text: str) -> Connection:
    """Parse ``KIND:HOST:PORT`` or ``KIND:HOST:PORT#SYSID``.

    Raises:
        ValueError: naming the string and the expected form.
    """
    body, hash_, sys_s = str(text).strip().partition("#")
    sysid = 0
    if hash_:
        if not sys_s.isdigit() or not 1 <= int(sys_s) <= 255:
            raise ValueError(f"connection {text!r}: the system id after '#' must be a number 1..255")
        sysid = int(sys_s)
    parts = body.split(":")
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
    if sysid and parts[0] != "udpout":
        raise ValueError(f"connection {text!r}: '#SYSID' names one of several vehicles behind a udpout address")
    return Connection(parts[0], parts[1], port, sysid)


def expand_connections(items: Sequence[str], what: str = "--vehicles") -> list[Connection]:
    """Connection strings (items may also be comma-separated), with ``KIND:HOST:P1-P2[/STEP]`` expanded
    to one connection per port.

    Raises:
        ValueError: a malformed item, named with ``what`` (the option it came from).
    """
    out: list[Connection] = []
    for item in items:
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                continue
            body, hash_, sys_s = part.partition("#")
            if hash_ and "-" in sys_s:
                lo_s, _, hi_s = sys_s.partition("-")
                if not (lo_s.isdigit() and hi_s.isdigit() and 1 <= int(lo_s) <= int(hi_s) <= 255):
                    raise ValueError(f"{what} {part!r}: a system id range is #S1-S2 with 1 <= S1 <= S2 <= 255")
                try:
                    out += [parse_connection(f"{body}#{s}") for s in range(int(lo_s), int(hi_s) + 1)]
                except ValueError as exc:
                    raise ValueError(f"{what} {part!r}: {exc}") from None
                continue
            head, _, ports = part.rpartition(":")
            if not hash_ and ("-" in ports or "/" in ports):
                span, _, step_s = ports.partition("/")
                lo_s, _, hi_s = span.partition("-")
                try:
                    lo, hi, step = int(lo_s), int(hi_s or lo_s), int(step_s or "1")
                except ValueError:
                    raise ValueError(f"{what} {part!r}: a port range is P1-P2 or P1-P2/STEP") from None
                if not 0 < lo <= hi < 65536 or step < 1:
                    raise ValueError(f"{what} {part!r}: bad port range (want 1 <= P1 <= P2 <= 65535, STEP >= 1)")
                try:
                    out += [parse_connection(f"{head}:{p}") for p in range(lo, hi + 1, step)]
                except ValueError as exc:
                    raise ValueError(f"{what} {part!r}: {exc}") from None
            else:
                try:
                    out.append(parse_connection(part))
                except ValueError as exc:
                    raise ValueError(f"{what}: {exc}") from None
    return out


COMPANION_PORT_OFFSET = 2
"""Port offset of a vehicle's second link (ArduPilot SITL: SERIAL1 = SERIAL0 + 2)."""


def companion_link(vehicle: Connection, offset: int = COMPANION_PORT_OFFSET) -> Connection:
    """The link a group controller (a companion computer) uses to the vehicle the ground station reaches
    through ``vehicle``.

    ``udpout``: the same address (the autopilot answers every peer that writes to it, as fwswarm's
    simulated autopilots do). ``tcp`` and ``udpin``: the port ``offset`` higher, because an ArduPilot
    serial port serves one peer: the station on SERIAL0 (``tcp:H:5760 + 10 i``), the controller on SERIAL1
    (``tcp:H:5762 + 10 i``), which leaves SERIAL2 (5763 + 10 i) for a person's MAVProxy.

    Raises:
        ValueError: the port would leave 1..65535.
    """
    if vehicle.kind == "udpout":
        return vehicle
    port = vehicle.port + offset
    if not 0 < port < 65536:
        raise ValueError(f"{vehicle}: companion port {port} outside 1..65535")
    return Connection(vehicle.kind, vehicle.host, port)
