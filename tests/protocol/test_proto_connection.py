"""Link: events, sequence-gap loss accounting (incl. uint8 wrap), liveness with explicit now, no sleeps."""

from __future__ import annotations

import pytest
from protocol_helpers import LinkPair, heartbeat
from pymavlink.dialects.v20 import common as mav

from protocol.connection import (
    CommandAcked,
    DecodeError,
    HeartbeatReceived,
    Link,
    MessageReceived,
    PeerLost,
    PeerRecovered,
)
from protocol.errors import BadCRCError, InvalidArgumentError, WrongTargetError


def make_pair(**kw: object) -> LinkPair:
    gcs = Link(255, 190, heartbeat_timeout=5.0, **kw)  # type: ignore[arg-type]
    vehicle = Link(1, 1, remote_sysid=255, remote_compid=190, **kw)  # type: ignore[arg-type]
    return LinkPair(gcs, vehicle)


@pytest.mark.parametrize("fast", [False, True])
def test_heartbeat_events_and_latching(fast: bool) -> None:
    pair = make_pair(fast=fast)
    events = pair.send_b_to_a(heartbeat(custom_mode=15), now=10.0)
    assert isinstance(events[0], MessageReceived) and events[0].time == 10.0 and events[0].addr == ("b", 2)
    assert events[1] == HeartbeatReceived(sysid=1, compid=1, type=1, autopilot=3, base_mode=129,
                                          custom_mode=15, system_status=4)
    assert pair.a.remote_sysid == 1 and pair.a.remote_compid == 1 and pair.a.alive
    assert pair.a.peer_addr == ("b", 2)
    assert pair.a.next_event() is None


def test_command_ack_event() -> None:
    pair = make_pair()
    pair.send_b_to_a(heartbeat(), 0.0)
    ack = mav.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190)
    events = pair.send_b_to_a(ack, 0.1)
    assert [type(e) for e in events] == [MessageReceived, CommandAcked]
    assert events[1] == CommandAcked(command=400, result=0)


def test_wrong_target_and_foreign_source() -> None:
    pair = make_pair()
    pair.send_b_to_a(heartbeat(), 0.0)
    other = mav.MAVLink_command_ack_message(400, 0, 0, 0, 42, 190)  # addressed to sysid 42
    events = pair.send_b_to_a(other, 0.1)
    assert len(events) == 1 and isinstance(events[0], DecodeError)
    assert isinstance(events[0].error, WrongTargetError) and "42:190" in str(events[0].error)
    assert pair.a.stats.wrong_target == 1
    # A message from another vehicle on the same endpoint is dropped.
    stranger = Link(7, 1)
    pair.a.receive_bytes(stranger.send(heartbeat()), ("c", 3), 0.2)
    assert pair.a.events() == [] and pair.a.stats.foreign == 1


def test_sequence_gap_loss_with_wrap() -> None:
    pair = make_pair()
    enc = pair.b.encoder
    enc.seq = 250
    a = pair.a
    t = 0.0
    sent = 0
    for i in range(20):  # seq 250..255, 0..13 with some dropped
        frame = pair.b.send(heartbeat())
        if i in (3, 7, 8, 15):
            continue  # "lost on the network"
        a.receive_bytes(frame, ("b", 2), t)
        sent += 1
        t += 0.1
    assert a.stats.packets_received == 16
    assert a.stats.packets_lost == 4
    assert a.stats.loss_rate == pytest.approx(4 / 20)
    # duplicate
    frame = pair.b.send(heartbeat())
    a.receive_bytes(frame, ("b", 2), t)
    a.receive_bytes(frame, ("b", 2), t)
    assert a.stats.duplicates == 1 and a.stats.packets_lost == 4


def test_loss_across_wrap_exactly() -> None:
    pair = make_pair()
    pair.b.encoder.seq = 254
    pair.a.receive_bytes(pair.b.send(heartbeat()), None, 0.0)  # seq 254
    pair.b.send(heartbeat())  # 255 lost
    pair.b.send(heartbeat())  # 0 lost
    pair.a.receive_bytes(pair.b.send(heartbeat()), None, 0.1)  # seq 1
    assert pair.a.stats.packets_lost == 2


def test_liveness_timer_lost_and_recovered() -> None:
    pair = make_pair()
    a = pair.a
    assert a.get_timer() is None
    pair.send_b_to_a(heartbeat(), 100.0)
    assert a.get_timer() == pytest.approx(105.0)
    a.handle_timer(104.9)
    assert a.events() == [] and a.alive
    pair.send_b_to_a(heartbeat(), 104.0)
    a.handle_timer(108.5)
    assert a.events() == [] and a.get_timer() == pytest.approx(109.0)
    a.handle_timer(a.get_timer())  # type: ignore[arg-type]
    events = a.events()
    assert events == [PeerLost(sysid=1, compid=1, last_heartbeat=104.0, time=109.0)]
    assert not a.alive and a.get_timer() is None
    a.handle_timer(200.0)  # no repeated PeerLost
    assert a.events() == []
    events = pair.send_b_to_a(heartbeat(), 120.0)
    assert isinstance(events[-1], PeerRecovered) and events[-1].outage == pytest.approx(16.0)
    assert a.alive and a.get_timer() == pytest.approx(125.0)


def test_custom_timeout_mavsdk_style() -> None:
    a = Link(255, 190, heartbeat_timeout=3.0)
    b = Link(1, 1)
    a.receive_bytes(b.send(heartbeat()), None, 0.0)
    assert a.get_timer() == pytest.approx(3.0)
    with pytest.raises(InvalidArgumentError):
        Link(255, 190, heartbeat_timeout=0)


def test_decode_errors_become_events() -> None:
    pair = make_pair()
    frame = bytearray(pair.b.send(heartbeat()))
    frame[-1] ^= 0xFF
    pair.a.receive_bytes(bytes(frame), None, 0.0)
    events = pair.a.events()
    assert len(events) == 1 and isinstance(events[0].error, BadCRCError)  # type: ignore[union-attr]
    assert pair.a.stats.decode_errors == 1
