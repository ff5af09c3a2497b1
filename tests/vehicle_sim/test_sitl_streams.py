"""The ``arduplane-sitl`` profile streams what a real ArduPlane SITL streams by default (the recording in
``tests/data/arduplane-sitl-run``), on every link, until that link's peer turns it off as ArduPlane lets it.

Over real UDP sockets: a client that does what the ground station of the recording did (GLOBAL_POSITION_INT at
10 Hz; ATTITUDE, VFR_HUD, LOCAL_POSITION_NED and ADSB_VEHICLE off with SET_MESSAGE_INTERVAL) must receive
every message type of the recording's flight phase at its rate within 10 %, and no other streamed type.
"""

from __future__ import annotations

import collections
import gzip
import select
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from protocol.tlog import iter_tlog_records
from vehicle_sim.server import VehicleSim

DATA = Path(__file__).parent.parent / "data" / "arduplane-sitl-run"
# replies and events, not streams: they depend on what the peer asks and on what happens
NOT_STREAMED = {"TIMESYNC", "STATUSTEXT", "PARAM_VALUE", "COMMAND_ACK", "MISSION_ITEM_REACHED", "HOME_POSITION",
                "GPS_GLOBAL_ORIGIN", "AUTOPILOT_VERSION"}


def _recorded_rates(tmp_path: Path) -> dict[str, float]:
    """Messages per second of aircraft 1 of network 0 in its flight phase (from its first NAV_CONTROLLER_OUTPUT,
    which ArduPlane sends once it navigates, to its last frame), by name, from the frame headers."""
    path = tmp_path / "net-00.tlog"
    path.write_bytes(gzip.decompress((DATA / "net-00.tlog.gz").read_bytes()))
    rows = []
    for t_us, f in iter_tlog_records(path):
        if f[0] == 0xFD and (f[5], f[6]) == (1, 1):
            rows.append((t_us / 1e6, fwd.mavlink_map[f[7] | f[8] << 8 | f[9] << 16].msgname))
    t0 = next(t for t, n in rows if n == "NAV_CONTROLLER_OUTPUT")
    t1 = rows[-1][0]
    c = collections.Counter(n for t, n in rows if t >= t0)
    return {n: k / (t1 - t0) for n, k in c.items()}


class _Peer:
    """One MAVLink peer of an aircraft on a UDP socket of its own (as a ground station or a controller is)."""

    def __init__(self, port: int, sysid: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.addr = ("127.0.0.1", port)
        self.enc = Encoder(sysid, 190)
        self.parser = Parser(dialect=fwd)

    def send(self, msg: Any) -> None:
        self.sock.sendto(self.enc.encode(msg), self.addr)

    def heartbeat(self) -> None:
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def interval(self, msgid: int, us: float) -> None:
        self.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, us, 0, 0, 0, 0, 0))

    def recv(self) -> list[Any]:
        """Every message already received (no wait)."""
        out: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, TimeoutError):
                return out
            out += self.parser.feed(data)

    def close(self) -> None:
        self.sock.close()


def _count(peers: list[_Peer], sim_seconds: float, keepalive: Callable[[], None]) -> list[dict[str, float]]:
    """Messages per simulated second each peer receives over the next ``sim_seconds``, by name. The clock is
    the first peer's GLOBAL_POSITION_INT, which it must have asked for at 10 Hz: one per telemetry frame, so the
    rates are per frame of the simulator, whether or not a loaded machine keeps it at its wall-clock pace."""
    counts: list[collections.Counter[str]] = [collections.Counter() for _ in peers]
    frames = -1  # GLOBAL_POSITION_INT seen by the first peer; counting starts after the first
    want = int(round(10 * sim_seconds))
    deadline = time.monotonic() + 30 * sim_seconds + 30
    next_hb = 0.0
    while frames < want:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{frames} of {want} telemetry frames within the deadline")
        if time.monotonic() >= next_hb:
            keepalive()
            next_hb = time.monotonic() + 0.5
        select.select([p.sock for p in peers], [], [], 0.2)
        for k, p in enumerate(peers):  # every peer drained each time: no link runs ahead of the clock's
            for m in p.recv():
                if k == 0 and m.get_type() == "GLOBAL_POSITION_INT":
                    frames += 1
                    if frames == 0:
                        continue
                if frames >= 0:
                    counts[k][m.get_type()] += 1
    return [{n: c / sim_seconds for n, c in counts[k].items()} for k in range(len(peers))]


@pytest.fixture
def sitl(sim_factory: Callable[..., VehicleSim]) -> VehicleSim:
    return sim_factory(profile="arduplane-sitl", rate=10.0, speedup=4.0)


def _settle(peers: list[_Peer], acks: int) -> list[Any]:
    """Wait (generous deadline: the simulator may still be compiling) until the first peer has the COMMAND_ACKs
    of its ``acks`` requests, then drain what was sent before they took effect; returns the ACKs."""
    got: list[Any] = []
    deadline = time.monotonic() + 120.0
    while len(got) < acks:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{len(got)} of {acks} COMMAND_ACKs")
        for p in peers:
            p.heartbeat()
        select.select([p.sock for p in peers], [], [], 0.2)
        got += [m for m in peers[0].recv() if m.get_type() == "COMMAND_ACK"]
        for p in peers[1:]:
            p.recv()
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        select.select([p.sock for p in peers], [], [], 0.1)
        for p in peers:
            p.recv()
    return got


def test_the_sitl_profile_streams_the_recorded_mix_on_every_link(sitl: VehicleSim, tmp_path: Path) -> None:
    want = {n: r for n, r in _recorded_rates(tmp_path).items() if n not in NOT_STREAMED}
    station, controller = _Peer(sitl.ports[0], 255), _Peer(sitl.ports[0], 250)
    try:
        for p in (station, controller):
            p.heartbeat()
        # what the recorded ground station asked on its link; the controller's link keeps the defaults
        station.interval(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5)
        for msgid in (mav.MAVLINK_MSG_ID_ADSB_VEHICLE, mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_VFR_HUD,
                      mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            station.interval(msgid, -1)
        _settle([station, controller], 5)
        got, ctl = _count([station, controller], 40.0, lambda: [p.heartbeat() for p in (station, controller)])
    finally:
        station.close()
        controller.close()
    got = {n: r for n, r in got.items() if n not in NOT_STREAMED}
    assert set(got) == set(want), (sorted(set(got) ^ set(want)))
    off = {n: (got[n], want[n]) for n in want if abs(got[n] / want[n] - 1.0) > 0.10}
    assert not off, off
    assert abs(sum(got.values()) / sum(want.values()) - 1.0) < 0.10
    ardupilot_only = {n for n in got if not hasattr(mav, f"MAVLINK_MSG_ID_{n}")}  # not in common.xml
    assert {"AHRS", "AHRS2", "MEMINFO", "SIMSTATE", "WIND", "AOA_SSA", "ESC_TELEMETRY_1_TO_4"} <= ardupilot_only
    # the controller's port has ArduPlane's defaults: every group at 1 Hz, the position and attitude too
    ctl = {n: r for n, r in ctl.items() if n not in NOT_STREAMED}
    for n in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "VFR_HUD", "AHRS", "RAW_IMU"):
        assert abs(ctl[n] - 1.0) < 0.1, (n, ctl[n])


def test_a_peer_turns_the_default_streams_off_as_on_arduplane(sitl: VehicleSim) -> None:
    """REQUEST_DATA_STREAM ALL at rate 0 and one SET_MESSAGE_INTERVAL (what the station and the controllers do):
    only HEARTBEAT and the position report stay, on that link; the other peer still gets the defaults."""
    station, other = _Peer(sitl.ports[0], 255), _Peer(sitl.ports[0], 250)
    try:
        for p in (station, other):
            p.heartbeat()
        station.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 0, 0))
        station.interval(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5)
        _settle([station, other], 1)
        got, rest = _count([station, other], 10.0, lambda: [p.heartbeat() for p in (station, other)])
    finally:
        station.close()
        other.close()
    assert set(got) == {"HEARTBEAT", "GLOBAL_POSITION_INT"}, got
    assert abs(got["GLOBAL_POSITION_INT"] - 10.0) < 0.5 and abs(got["HEARTBEAT"] - 1.0) < 0.2
    assert sum(rest.values()) > 25  # ~30 types at 1 Hz on the other link


def test_the_sitl_only_streams_are_never_sent_by_the_other_profiles(sim_factory: Callable[..., VehicleSim]) -> None:
    sim = sim_factory(profile="arduplane", rate=10.0, speedup=4.0)
    p = _Peer(sim.ports[0], 255)
    try:
        p.heartbeat()
        p.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 4, 1))  # as MAVProxy does
        p.interval(fwd.MAVLINK_MSG_ID_AHRS, 1e5)
        p.interval(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5)
        ack, _ = _settle([p], 2)
        (got,) = _count([p], 5.0, p.heartbeat)
    finally:
        p.close()
    assert (ack.command, ack.result) == (mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_UNSUPPORTED)
    assert set(got) <= {"HEARTBEAT", "SYS_STATUS", "VFR_HUD", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
                        "ATTITUDE", "SYSTEM_TIME"}, got
