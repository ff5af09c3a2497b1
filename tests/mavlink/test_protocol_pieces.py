"""The pieces of the ground station <-> controller protocol, without processes: the dialect, the mission
transfer, connection strings, controller parameters."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from gcs.controller.params import ParamTable, param_names
from gcs.mission.load import load_mission
from protocol.codec import Encoder, Parser
from protocol.connstr import parse_connection
from protocol.dialects import fwswarm as fwd
from protocol.dialects.generate import MODULE_PATH, generate_source
from protocol.mission_xfer import (
    MissionReceiver,
    MissionSender,
    fence_circles_to_items,
    items_to_fence_circles,
    quantise_fence_circles,
)

MISSION = "missions/paper-b-obstacles.yaml"


def test_committed_dialect_is_what_mavgen_generates() -> None:
    assert generate_source() == MODULE_PATH.read_text()


def test_dialect_ids_are_outside_every_public_dialect() -> None:
    import pathlib

    import pymavlink

    own = {fwd.MAVLINK_MSG_ID_FWSWARM_SLOT, fwd.MAVLINK_MSG_ID_FWSWARM_ROUTE, fwd.MAVLINK_MSG_ID_FWSWARM_TICK,
           fwd.MAVLINK_MSG_ID_FWSWARM_NOTICE, fwd.MAVLINK_MSG_ID_FWSWARM_GROUP_STATUS}
    assert all(54800 <= i < 54900 for i in own)
    import re

    for xml in (pathlib.Path(pymavlink.__file__).parent / "dialects" / "v20").glob("*.xml"):
        ids = {int(x) for x in re.findall(r'<message id="(\d+)"', xml.read_text())}
        assert not ids & own, xml.name


def test_dialect_messages_round_trip_through_our_codec() -> None:
    enc = Encoder(255, 190, dialect=fwd)
    par = Parser(dialect=fwd, fast=True)
    msgs = [
        fwd.MAVLink_fwswarm_slot_message(3, 191, 2, 4, 9, 3, 3, 5, 0xF10017, 23, -1.5, 3.0000000001),
        fwd.MAVLink_fwswarm_route_message(3, 191, 0, 25.0, -5.0, 0.24, 0.32, 47.397742, 8.545594, 488.0),
        fwd.MAVLink_fwswarm_tick_message(3, 191, 150250, 2, 7, 0.1234567890123, -2.5, 0.0, 0.01),
        fwd.MAVLink_fwswarm_notice_message(3, 191, 150250, 7, 0xF10020, 32, fwd.FWSWARM_AIRCRAFT_BROKEN),
        fwd.MAVLink_fwswarm_group_status_message(150200, 2, fwd.FWSWARM_CONTROLLER_FLYING, 1, 9, 8, 1, 14, 3005, 0,
                                                 812, 2400, 0),
    ]
    out = par.feed(b"".join(enc.encode(m) for m in msgs))
    assert [m.get_type() for m in out] == [m.get_type() for m in msgs]
    assert out[0].slot_y == 3.0000000001  # doubles survive exactly
    assert out[2].off_x == 0.1234567890123 and out[2].effective_ms == 150250
    assert out[3].state == fwd.FWSWARM_AIRCRAFT_BROKEN
    # a common-only parser counts them as unknown instead of failing
    plain = Parser()
    assert plain.feed(enc.encode(msgs[2])) == [] and plain.stats.unknown_msgid == 1


def _src(msg: object, sysid: int, compid: int) -> object:
    msg._header = mav.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=compid)  # type: ignore[attr-defined]
    return msg


def test_fence_upload_survives_lost_messages() -> None:
    rng = random.Random(3)
    circles = np.array([[10.0, -3.25, 1.5], [12.123456, 40.0, 2.0], [0.0, 0.0, 0.7]])
    tx = MissionSender(fence_circles_to_items(circles), 5, 191, mav.MAV_MISSION_TYPE_FENCE, timeout=0.1)
    rx = MissionReceiver(5, 191, timeout=0.1)
    now = 0.0
    to_rx = [_src(m, 255, 190) for m in tx.start(now)]
    for _ in range(400):
        now += 0.05
        to_tx = []
        for m in to_rx:
            if rng.random() < 0.3:  # 30 % of the messages are lost
                continue
            to_tx += [_src(r, 5, 191) for r in rx.handle(m, now)]
        to_tx += [_src(r, 5, 191) for r in rx.poll(now)]
        to_rx = []
        for m in to_tx:
            if rng.random() < 0.3:
                continue
            to_rx += [_src(r, 255, 190) for r in tx.handle(m, now)]
        to_rx += [_src(r, 255, 190) for r in tx.poll(now)]
        if tx.done:
            break
    assert tx.ok, tx.error
    got = items_to_fence_circles(rx.lists[mav.MAV_MISSION_TYPE_FENCE])
    assert np.allclose(got, circles, atol=1e-4)
    assert np.array_equal(got, quantise_fence_circles(circles))


def test_fence_upload_gives_up_with_a_reason() -> None:
    tx = MissionSender(fence_circles_to_items(np.array([[1.0, 2.0, 3.0]])), 5, 191, mav.MAV_MISSION_TYPE_FENCE,
                       timeout=0.1, retries=3)
    tx.start(0.0)
    now = 0.0
    for _ in range(10):
        now += 0.2
        tx.poll(now)
    assert tx.done and not tx.ok and "3 retries" in tx.error


@pytest.mark.parametrize("text, kind, port", [("udpout:127.0.0.1:14600", "udpout", 14600),
                                              ("udp:0.0.0.0:14550", "udpin", 14550),
                                              ("tcp:localhost:5760", "tcp", 5760)])
def test_connection_strings(text: str, kind: str, port: int) -> None:
    c = parse_connection(text)
    assert (c.kind, c.port) == (kind, port)


@pytest.mark.parametrize("bad", ["serial:/dev/ttyS0", "udpout:127.0.0.1", "tcp:host:notaport", "udpout::14600",
                                 "udpout:h:70000"])
def test_bad_connection_strings_say_what_is_expected(bad: str) -> None:
    with pytest.raises(ValueError, match="connection"):
        parse_connection(bad)


def test_vehicle_port_ranges() -> None:
    from gcs.station.host import expand_vehicle_args

    got = expand_vehicle_args(["udpout:127.0.0.1:14600-14602", "udpout:127.0.0.1:15000"])
    assert [c.port for c in got] == [14600, 14601, 14602, 15000]
    with pytest.raises(ValueError, match="14602-14600"):
        expand_vehicle_args(["udpout:127.0.0.1:14602-14600"])


def test_controller_parameters_are_unique_mavlink_names_and_validated() -> None:
    m = load_mission(MISSION)
    names = param_names(m)
    assert all(1 <= len(n) <= 16 for n in names)
    assert {"L_C4", "L_SLOT_GAIN", "O_C1_ALPHA", "C_SP_TIMEOUT"} <= set(names)
    t = ParamTable(m)
    v0 = t.version
    assert t.set("L_C4", 2.5) and t.law.c4 == 2.5 and t.version == v0 + 1
    assert not t.set("L_C4", math.nan) and t.law.c4 == 2.5
    assert not t.set("NO_SUCH", 1.0)
    req = _src(mav.MAVLink_param_set_message(3, 191, b"L_EPS", -1.0, mav.MAV_PARAM_TYPE_REAL32), 255, 190)
    reply = t.handle(req, 3, 191)  # eps must be positive: rejected, answered with the old value
    assert len(reply) == 1 and abs(reply[0].param_value - m.law.eps) < 1e-6
    listing = t.handle(_src(mav.MAVLink_param_request_list_message(3, 191), 255, 190), 3, 191)
    assert len(listing) == len(names) and listing[-1].param_index == len(names) - 1
