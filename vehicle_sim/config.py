"""Simulator configuration and swarm identity (networks, system ids, ICAO addresses).

Theory of operation: MAVLink has 254 usable system ids, the paper flies 360+ aircraft. A *network*
is one system-id namespace (e.g. one group of 9); inside network k the aircraft get system ids
1..n_k in index order. Every aircraft additionally has a swarm-unique 24-bit ICAO-style address
(``icao_base + index``), which is what ADSB_VEHICLE traffic reports carry. Aircraft index ``i`` is
the row of every state array and listens on UDP ``host:base_port + i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from protocol.frames import MissionOrigin

from .airframe import AirframeLimits

__all__ = ["Obstacle", "SimConfig", "Identity", "parse_networks", "make_identity", "ENDPOINT_CHOICES"]

_MAX_SYSID = 254
ENDPOINT_CHOICES = ("aircraft", "network")
"""``SimConfig.endpoints``: one UDP endpoint per aircraft, or one per MAVLink network."""


@dataclass(frozen=True)
class Obstacle:
    """A circular mission obstacle in the ENU plane.

    Attributes:
        x: centre east (m).
        y: centre north (m).
        r: radius (m), > 0.
    """

    x: float
    y: float
    r: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.r) and self.r > 0):
            raise ValueError(f"obstacle needs finite centre and radius > 0, got {self}")


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Configuration of one simulator process hosting ``count`` autopilots.

    Attributes:
        count: number of aircraft N (>= 1).
        host: IP address every endpoint binds.
        base_port: aircraft i listens on ``base_port + i`` (0 = let the OS choose every port); with
            ``endpoints="network"`` network k listens on ``base_port + k``.
        endpoints: ``"aircraft"`` (default): every aircraft is its own UDP endpoint, as separate SITL
            instances are; ``"network"``: the aircraft of one MAVLink network share one UDP endpoint (as
            vehicles behind one telemetry radio or router): a datagram to it may hold frames for several of them,
            each handled by the aircraft its target system names (every aircraft of the network for a message
            without a target or with target 0), and the telemetry of all its aircraft to one peer leaves in as
            few datagrams as fit (one per frame for a group of 9). Not with ``tcp_base`` / ``udp_client_base``.
        networks: network spec, see :func:`parse_networks` (``None``: one network if N <= 254,
            else consecutive networks of 254).
        dt: physics step (s).
        rate: telemetry frame rate (Hz); the frame period 1/rate must be a multiple of dt.
        clock: ``"lockstep"`` or ``"realtime"``.
        speedup: real-time factor (realtime clock only).
        lockstep_timeout: wall-clock seconds a controller may take to answer a frame before it is
            marked silent (it stops holding the clock until it answers again).
        wait_controllers: hold frame 0 (either clock) until this many aircraft have a controlling
            peer (0 = start at once). Makes runs deterministic from the first frame.
        start_timeout: wall-clock seconds to wait for ``wait_controllers`` before starting anyway, counted from the
            start and again from each aircraft that gets its controller (a slow start that progresses is waited for).
        peer_timeout: wall-clock seconds after which a silent peer stops receiving telemetry.
        seed: seed of the initial-condition generator.
        limits: airframe limits (12)-(13); parameters may only tighten them.
        origin: geodetic origin of the ENU plane.
        altitude: flight altitude above the origin (m), the same for every aircraft unless
            ``initial_alt`` is given.
        initial_pos: [N, 2] ENU start positions (m) or ``None``: the default layout, collision-free with nobody
            commanding it (:meth:`vehicle_sim.autopilot.Fleet._default_layout`: every aircraft loiters in GUIDED
            on its own circle, in a grid of cells of side ``spawn_spacing``, at a seeded point of the circle).
        initial_phi: [N] start headings (rad, CCW from east) or ``None`` (random, seeded; with the default
            layout: along the aircraft's loiter circle).
        initial_v: [N] start speeds (m/s) or ``None`` (mid-range).
        initial_alt: [N] altitudes (m above origin) or ``None``.
        spawn_spacing: cell side of the default layout (m); ``None``: 4 loiter radii + 2 ``d_coll``
            (:func:`vehicle_sim.autopilot.default_spawn_spacing`).
        initial_mode: ArduPlane custom mode every aircraft starts in (15 = GUIDED).
        initial_armed: whether aircraft start armed (they start airborne).
        ground_start: every aircraft starts on the ground at its initial position (the mission's
            ``mavlink.start: ground``, as an ArduPlane SITL instance starts): disarmed, in MANUAL, speed 0,
            altitude 0, not moving until it is armed in TAKEOFF mode (:mod:`vehicle_sim.autopilot`, "Ground
            start"); ``initial_v``, ``initial_alt``, ``initial_mode`` and ``initial_armed`` are not used.
        tkoff_alt: default TKOFF_ALT (m above home), the altitude TAKEOFF mode climbs to.
        d_coll: aircraft-aircraft collision distance (m).
        r_uav: aircraft radius for obstacle collisions (m): collision when surface distance < r_uav.
        obstacles: mission obstacles.
        breakdown: ``(aircraft index, sim time s)`` pairs: from that time the aircraft ignores
            commands and flies east at v_min.
        launch: ``(aircraft index, sim time s)`` pairs: aircraft that are launched later (a group joining the
            formation). Before that time the aircraft is not flying and its autopilot is powered off: no
            telemetry, no traffic, no answer to anything; it is launched where ``initial_pos`` puts it, with
            ``initial_phi`` and ``initial_v``, in ``initial_mode``.
        launch_timeout: lockstep: wall seconds a frame in which aircraft were launched is held until each of
            them has a controller that answered it (only while controllers hold the clock).
        adsb_include_own_network: also report aircraft of the receiver's own network as traffic.
        adsb_radius: default ADSB_LIST_RADIUS (m); 5 m covers the ~4.5 m the group controllers need
            (their law reacts to other aircraft within ~4.2 m); ArduPilot bounds traffic the same way.
        adsb_max: default ADSB_LIST_MAX.
        sp_timeout: default GUID_SP_TIMEOUT (s).
        tau_v: default GUID_SPD_TAU (s).
        icao_base: ICAO address of aircraft 0; aircraft i has ``icao_base + i`` (24 bit).
        signing_passphrase: enable MAVLink 2 signing with key SHA-256(passphrase), or ``None``.
        unix_time0: Unix time (s) reported at sim time 0 (SYSTEM_TIME); fixed for determinism.
        profile: autopilot profile, ``"fwswarm"`` (default), ``"arduplane"`` (accepts only what
            ArduPlane accepts and responds like it; :mod:`vehicle_sim.profiles`) or ``"arduplane-sitl"``
            (arduplane with the behaviours of separate SITL instances, :data:`vehicle_sim.profiles.SITL_QUIRKS`).
        sitl_quirks: which SITL behaviours to emulate; ``None``: all of them for ``arduplane-sitl``, none
            otherwise (any profile may name some).
        eas2tas: true / equivalent airspeed ratio of the ``eas2tas`` quirk.
        params: ``(name, value)`` parameter values every aircraft starts with (ArduPlane names of the
            parameter table, e.g. ``("WP_LOITER_RAD", 80.0)``); an unknown name or a refused value
            is a ValueError.
        tcp_base: also serve every aircraft on TCP as ArduPilot SITL does (``None``: off): aircraft i
            listens on ``tcp_base + 10 i`` (SERIAL0), ``+ 2`` (SERIAL1) and ``+ 3`` (SERIAL2), one client
            each at a time; 0 lets the system pick every port (:mod:`vehicle_sim.serial_links`).
        udp_client_base: also send to UDP ports first, as SITL's ``udpclient`` serial ports (``None``:
            off): aircraft i streams to ``udp_client_host:udp_client_base + 10 i`` and ``+ 2``.
        udp_client_host: where the UDP client ports send.
    """

    count: int
    host: str = "127.0.0.1"
    base_port: int = 14600
    networks: str | None = None
    endpoints: str = "aircraft"
    dt: float = 0.05
    rate: float = 10.0
    clock: str = "lockstep"
    speedup: float = 1.0
    lockstep_timeout: float = 1.0
    wait_controllers: int = 0
    start_timeout: float = 10.0
    peer_timeout: float = 5.0
    seed: int = 0
    limits: AirframeLimits = field(default_factory=AirframeLimits)
    origin: MissionOrigin = field(default_factory=lambda: MissionOrigin(47.397742, 8.545594, 488.0))
    altitude: float = 100.0
    initial_pos: np.ndarray | None = None
    initial_phi: np.ndarray | None = None
    initial_v: np.ndarray | None = None
    initial_alt: np.ndarray | None = None
    spawn_spacing: float | None = None
    initial_mode: int = 15
    initial_armed: bool = True
    ground_start: bool = False
    tkoff_alt: float = 100.0
    d_coll: float = 0.4
    r_uav: float = 0.2
    obstacles: tuple[Obstacle, ...] = ()
    breakdown: tuple[tuple[int, float], ...] = ()
    launch: tuple[tuple[int, float], ...] = ()
    launch_timeout: float = 30.0
    adsb_include_own_network: bool = False
    adsb_radius: float = 5.0
    adsb_max: int = 25
    sp_timeout: float = 1.0
    tau_v: float = 0.05
    icao_base: int = 0xF10000
    signing_passphrase: str | None = None
    unix_time0: float = 1_767_225_600.0
    profile: str = "fwswarm"
    sitl_quirks: tuple[str, ...] | None = None
    eas2tas: float = 1.066
    params: tuple[tuple[str, float], ...] = ()
    tcp_base: int | None = None
    udp_client_base: int | None = None
    udp_client_host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"count must be >= 1, got {self.count}")
        if not (self.dt > 0 and self.rate > 0 and math.isfinite(self.dt) and math.isfinite(self.rate)):
            raise ValueError(f"dt and rate must be positive, got dt={self.dt} rate={self.rate}")
        if abs(self.substeps * self.dt - self.frame_period) > 1e-9 * max(1.0, self.frame_period):
            raise ValueError(f"frame period 1/rate = {self.frame_period} s is not a multiple of dt = {self.dt} s")
        if self.clock not in ("lockstep", "realtime"):
            raise ValueError(f"clock must be 'lockstep' or 'realtime', got {self.clock!r}")
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if self.endpoints not in ENDPOINT_CHOICES:
            raise ValueError(f"endpoints must be one of {', '.join(ENDPOINT_CHOICES)}, got {self.endpoints!r}")
        n_ep = self.count if self.endpoints == "aircraft" else len(parse_networks(self.networks, self.count))
        if not 0 <= self.base_port <= 65535 or (self.base_port and self.base_port + n_ep - 1 > 65535):
            raise ValueError(f"ports {self.base_port}..{self.base_port + n_ep - 1} do not fit 1..65535")
        if self.endpoints == "network" and (self.tcp_base is not None or self.udp_client_base is not None):
            raise ValueError("endpoints='network' shares one UDP endpoint per network; it does not combine with "
                             "tcp_base / udp_client_base (the serial ports are per aircraft)")
        if self.d_coll < 0 or self.r_uav < 0:
            raise ValueError(f"d_coll and r_uav must be >= 0, got {self.d_coll}, {self.r_uav}")
        if not (0 <= self.icao_base and self.icao_base + self.count - 1 <= 0xFFFFFF):
            raise ValueError(f"icao_base {self.icao_base:#x} + count exceeds 24 bits")
        for i, t in self.breakdown:
            if not 0 <= i < self.count or not math.isfinite(t):
                raise ValueError(f"breakdown entry ({i}, {t}) names no aircraft or a non-finite time")
        for i, t in self.launch:
            if not 0 <= i < self.count or not (math.isfinite(t) and t >= 0):
                raise ValueError(f"launch entry ({i}, {t}) names no aircraft or a negative or non-finite time")
        if not self.launch_timeout > 0:
            raise ValueError(f"launch_timeout must be > 0 s, got {self.launch_timeout}")
        for name, base, top in (("tcp_base", self.tcp_base, 3), ("udp_client_base", self.udp_client_base, 2)):
            if base is not None and (base < 0 or (base and base + 10 * (self.count - 1) + top > 65535)
                                     or (name == "udp_client_base" and base == 0)):
                raise ValueError(f"{name} {base}: ports {base}..{base + 10 * (self.count - 1) + top} "
                                 f"do not fit 1..65535")
        from .profiles import PROFILES, SITL_QUIRKS

        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {', '.join(PROFILES)}, got {self.profile!r}")
        bad = [q for q in (self.sitl_quirks or ()) if q not in SITL_QUIRKS]
        if bad:
            raise ValueError(f"sitl_quirks: unknown {', '.join(bad)} (known: {', '.join(SITL_QUIRKS)})")
        if not (math.isfinite(self.eas2tas) and 0.5 <= self.eas2tas <= 2.0):
            raise ValueError(f"eas2tas must be in [0.5, 2], got {self.eas2tas}")
        parse_networks(self.networks, self.count)  # validates

    @property
    def quirks(self) -> frozenset[str]:
        """The SITL behaviours emulated (:attr:`sitl_quirks`, or every one for ``arduplane-sitl``)."""
        from .profiles import SITL_QUIRKS

        if self.sitl_quirks is None:
            return frozenset(SITL_QUIRKS) if self.profile == "arduplane-sitl" else frozenset()
        return frozenset(self.sitl_quirks)

    @property
    def frame_period(self) -> float:
        """Telemetry frame period 1/rate (s)."""
        return 1.0 / self.rate

    @property
    def substeps(self) -> int:
        """Physics steps per frame."""
        return max(1, int(round(self.frame_period / self.dt)))


def parse_networks(spec: str | None, count: int) -> list[range]:
    """Split aircraft indices 0..count-1 into MAVLink networks.

    Args:
        spec: ``None`` (one network, or chunks of 254 when count > 254), ``"K"`` (consecutive groups of
            K aircraft, the last may be shorter) or explicit inclusive index ranges ``"0-8,9-17,18-40"``
            that must cover 0..count-1 in order without gaps.
        count: number of aircraft.

    Returns:
        The networks as ranges of aircraft indices.

    Raises:
        ValueError: malformed spec, gaps/overlaps, or a network larger than 254 aircraft.
    """
    if spec is None or str(spec).strip() == "":
        size = min(count, _MAX_SYSID)
        return [range(s, min(s + size, count)) for s in range(0, count, size)]
    text = str(spec).strip()
    if text.isdigit():
        size = int(text)
        if not 1 <= size <= _MAX_SYSID:
            raise ValueError(f"network size must be 1..{_MAX_SYSID}, got {size}")
        return [range(s, min(s + size, count)) for s in range(0, count, size)]
    nets: list[range] = []
    nxt = 0
    for part in text.split(","):
        lo_s, sep, hi_s = part.strip().partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if sep else lo
        except ValueError:
            raise ValueError(f"bad network range {part!r} in {spec!r} (want e.g. '0-8,9-17')") from None
        if lo != nxt or hi < lo:
            raise ValueError(f"network ranges must be contiguous from 0: got {part!r}, expected start {nxt}")
        if hi - lo + 1 > _MAX_SYSID:
            raise ValueError(f"network {part!r} has more than {_MAX_SYSID} aircraft")
        nets.append(range(lo, hi + 1))
        nxt = hi + 1
    if nxt != count:
        raise ValueError(f"networks {spec!r} cover {nxt} aircraft, but count is {count}")
    return nets


@dataclass(frozen=True)
class Identity:
    """Per-aircraft identity arrays.

    Attributes:
        network: [N] int network index.
        sysid: [N] int MAVLink system id inside the network (1..254); component id is always 1.
        icao: [N] int 24-bit ICAO-style address, unique in the swarm.
        callsign: [N] 8-character callsigns ``"Fnnnsss"`` (network, system id).
    """

    network: np.ndarray
    sysid: np.ndarray
    icao: np.ndarray
    callsign: list[bytes]


def make_identity(config: SimConfig) -> Identity:
    """Build the identity arrays for ``config`` (see :class:`Identity`)."""
    nets = parse_networks(config.networks, config.count)
    network = np.empty(config.count, dtype=np.int64)
    sysid = np.empty(config.count, dtype=np.int64)
    for k, r in enumerate(nets):
        network[r.start : r.stop] = k
        sysid[r.start : r.stop] = np.arange(1, len(r) + 1)
    icao = config.icao_base + np.arange(config.count, dtype=np.int64)
    callsign = [f"F{n % 1000:03d}{s:03d}".encode() for n, s in zip(network.tolist(), sysid.tolist(), strict=True)]
    return Identity(network=network, sysid=sysid, icao=icao, callsign=callsign)
