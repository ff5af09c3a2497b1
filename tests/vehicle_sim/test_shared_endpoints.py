"""``SimConfig(endpoints="network")``: the aircraft of one MAVLink network behind one UDP endpoint.

A client on a network's port hears all its aircraft, one datagram per frame holding every one's report; a
message with a target system reaches that aircraft only, one without reaches all of them; a datagram of
setpoints for several aircraft is taken by each; traffic is reported once per frame and network.
"""

from __future__ import annotations

import socket
import time
from collections import Counter

import pytest
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.rxfilter import split_by_source
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim
from vehicle_sim.testing import body_rate_setpoint


class _Client:
    """A raw UDP MAVLink client (system 255) on one shared endpoint: every datagram kept."""

    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.enc = Encoder(255, 190)
        self.datagrams: list[bytes] = []

    def send(self, *msgs: object) -> None:
        self.sock.sendto(b"".join(self.enc.encode(m) for m in msgs), self.addr)

    def collect(self, until: float, stop: object = None) -> list[bytes]:
        """Datagrams received until wall time ``until`` (or until ``stop(datagrams)`` is true)."""
        got: list[bytes] = []
        while time.monotonic() < until:
            try:
                got.append(self.sock.recvfrom(65535)[0])
            except TimeoutError:
                continue
            if stop is not None and stop(got):  # type: ignore[operator]
                break
        self.datagrams += got
        return got

    def close(self) -> None:
        self.sock.close()


def _messages(datagrams: list[bytes]) -> list[object]:
    p = Parser()
    return [m for d in datagrams for m in p.feed(d)]


def _greeted(port: int) -> _Client:
    """A client of the endpoint on ``port`` that has said hello and heard its first datagram back."""
    c = _Client(port)
    try:
        c.send(_hello())
        c.collect(time.monotonic() + 10.0, lambda got: len(got) > 0)
    except BaseException:
        c.close()
        raise
    return c


def _hello() -> object:
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def test_one_port_per_network_and_joined_telemetry(sim_factory) -> None:
    sim = sim_factory(count=18, networks="9", endpoints="network", rate=10.0)
    assert len(sim.ports) == 18 and len(set(sim.ports)) == 2
    assert sim.ports[:9] == [sim.ports[0]] * 9 and sim.ports[9:] == [sim.ports[9]] * 9
    c = _Client(sim.ports[9])
    try:
        c.send(_hello())

        def all_nine(got: list[bytes]) -> bool:
            return {m.get_srcSystem() for m in _messages(got) if m.get_type() == "HEARTBEAT"} >= set(range(1, 10))

        got = c.collect(time.monotonic() + 30.0, all_nine)
        assert all_nine(got), "every aircraft of network 1 streams to a peer of its shared endpoint"
        # once streaming, a frame's reports of the 9 aircraft come in one datagram
        later = c.collect(time.monotonic() + 2.0)
        runs = [[s for s, _ in split_by_source(d)] for d in later]
        assert max(len(set(r)) for r in runs) == 9, runs[:5]
        assert {s for r in runs for s in r} == set(range(1, 10))  # nobody of the other network
    finally:
        c.close()


def test_targeted_command_reaches_its_aircraft_only(sim_factory) -> None:
    sim = sim_factory(count=9, networks="9", endpoints="network", rate=10.0)
    c = _greeted(sim.ports[0])
    try:
        c.send(mav.MAVLink_command_long_message(4, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        c.collect(time.monotonic() + 30.0, lambda got: any(
            m.get_type() == "AUTOPILOT_VERSION" for m in _messages(got)))
        c.collect(time.monotonic() + 1.0)  # anything another aircraft would have answered
        msgs = _messages(c.datagrams)
        assert [m.get_srcSystem() for m in msgs if m.get_type() == "AUTOPILOT_VERSION"] == [4]
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        assert [m.get_srcSystem() for m in acks] == [4]
        # no target (0): every aircraft of the network answers
        c.send(mav.MAVLink_command_long_message(0, 0, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))

        def nine(got: list[bytes]) -> bool:
            return len({m.get_srcSystem() for m in _messages(got) if m.get_type() == "AUTOPILOT_VERSION"}) == 9

        assert nine(c.collect(time.monotonic() + 30.0, nine))
        # a system id that is not on this endpoint is dropped and counted, nobody answers it
        before = sum(sim.endpoint_stats(i)["wrong_target"] for i in range(9))
        c.send(mav.MAVLink_command_long_message(42, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and sum(sim.endpoint_stats(i)["wrong_target"] for i in range(9)) == before:
            time.sleep(0.05)
        assert sum(sim.endpoint_stats(i)["wrong_target"] for i in range(9)) == before + 1
    finally:
        c.close()


def test_setpoint_datagram_for_several_aircraft_is_taken_by_each(sim_factory) -> None:
    sim = sim_factory(count=9, networks="9", endpoints="network", rate=10.0)
    c = _greeted(sim.ports[0])
    try:
        targets = [2, 5, 9]
        c.send(*[body_rate_setpoint(0, 0.5, 0.0, target_system=t) for t in targets])

        def accepted() -> list[int]:
            return [sim.endpoint_stats(i)["accepted_setpoints"] for i in range(9)]

        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and sum(accepted()) < len(targets):
            time.sleep(0.05)
        assert accepted() == [1 if i + 1 in targets else 0 for i in range(9)]
    finally:
        c.close()


def test_traffic_is_reported_once_per_frame_and_network(sim_factory) -> None:
    """Two networks of 4 packed close together (everyone hears everyone); the listener on network 0 gets each
    aircraft of network 1 once per frame, from whichever of network 0 heard it first."""
    import numpy as np

    pos = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5], [1.5, 0.0], [2.0, 0.0], [1.5, 0.5], [2.0, 0.5]])
    sim = sim_factory(count=8, networks="4", endpoints="network", rate=10.0, initial_pos=pos,
                      initial_phi=np.zeros(8), adsb_radius=10.0, d_coll=0.1)
    c = _Client(sim.ports[0])
    try:
        c.send(_hello())
        # ask every aircraft of network 0 for ADSB_VEHICLE every frame
        c.send(*[mav.MAVLink_command_long_message(s, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                  mav.MAVLINK_MSG_ID_ADSB_VEHICLE, 100_000, 0, 0, 0, 0, 0)
                 for s in range(1, 5)])
        got = c.collect(time.monotonic() + 30.0, lambda got: sum(
            1 for m in _messages(got) if m.get_type() == "ADSB_VEHICLE") >= 40)
        per_datagram = [Counter(int(m.ICAO_address) for m in _messages([d]) if m.get_type() == "ADSB_VEHICLE")
                        for d in got]
        per_datagram = [k for k in per_datagram if k]
        assert per_datagram, "no traffic reports"
        icaos = {sim.core.fleet.ident.icao[i] for i in range(4, 8)}
        for k in per_datagram:
            assert set(k) <= icaos and max(k.values()) == 1, k
        assert any(set(k) == icaos for k in per_datagram)  # all four heard, each reported once
    finally:
        c.close()


def test_config_refuses_unknown_endpoints_and_serial_ports() -> None:
    with pytest.raises(ValueError, match="endpoints must be one of aircraft, network"):
        SimConfig(count=2, endpoints="group")
    with pytest.raises(ValueError, match="does not combine with tcp_base"):
        SimConfig(count=2, endpoints="network", tcp_base=0)
    sim = VehicleSim(SimConfig(count=3, networks="2", endpoints="network", base_port=0))
    sim.open()
    try:
        assert len(set(sim.ports)) == 2  # networks of 2 and 1
    finally:
        sim.close()
