"""The ground station <-> controller assignment without processes: the sans-I/O ground station assigns a
sans-I/O group controller over encoded MAVLink, with messages lost on the way; the controller ends up with
the route's exact doubles from FWSWARM_ROUTE and the same route as a mission it can serve to any ground
station. And a frame that a link repeats does not change what the controller sees next."""

from __future__ import annotations

import random
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.controller.group import GroupController
from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from protocol.mission_xfer import MissionSender, items_to_route, route_to_items

MINI = "tests/mavlink/mini.yaml"


def _assign(st: GroundStation, ctl: GroupController, loss: float, seed: int = 2) -> float:
    """Run the assignment between ``st`` and ``ctl`` (group ``ctl.group``) until the station knows the
    controller is assigned; returns the simulated wall time it took."""
    rng = random.Random(seed)
    g = ctl.group
    to_ctl = Encoder(255, mav.MAV_COMP_ID_MISSIONPLANNER, dialect=fwd)
    to_st = Encoder(ctl.sysid, 191, dialect=fwd)
    p_ctl, p_st = Parser(dialect=fwd), Parser(dialect=fwd)
    now = 0.0
    while not st.ctl_assigned[g]:
        assert now < 120.0, "never assigned"
        now += 0.05
        up: list[Any] = [m for _, m in ctl.poll(now)]
        down: list[Any] = []
        for msg in p_st.feed(b"".join(to_st.encode(m) for m in up if rng.random() >= loss)):
            down += st.on_controller_message(g, msg, "ctl", now)
        down += st.poll(now).get(g, [])
        for msg in p_ctl.feed(b"".join(to_ctl.encode(m) for m in down if rng.random() >= loss)):
            for _, r in ctl.on_gcs_message(msg, "gcs", now):
                if rng.random() >= loss:
                    for back in p_st.feed(to_st.encode(r)):
                        for r2 in st.on_controller_message(g, back, "ctl", now):
                            for m2 in p_ctl.feed(to_ctl.encode(r2)):
                                ctl.on_gcs_message(m2, "gcs", now)
    return now


def test_controller_gets_the_exact_route_and_its_mission_through_loss() -> None:
    m = load_mission(MINI)
    st = GroundStation(m, StationConfig())
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(1, m, rate=20.0, tick_every=5)
    _assign(st, ctl, loss=0.2)
    assert ctl.assigned
    # the doubles the controller flies by are the mission's, to the last bit
    assert ctl.route == (0, m.qr0[0], m.qr0[1], m.pr[0], m.pr[1])
    assert all(type(v) is float for v in ctl.route[1:])
    # and the route as a mission: waypoints at q^r(0), q^r(t_end), the speed |p^r|; consistent with the doubles
    items = ctl.fence.lists[mav.MAV_MISSION_TYPE_MISSION]
    assert [it.command for it in items] == [mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_DO_CHANGE_SPEED,
                                            mav.MAV_CMD_NAV_WAYPOINT]
    assert items == route_to_items(m.qr0, m.pr, m.time.t_end, StationConfig().origin)
    r = items_to_route(items, StationConfig().origin)
    assert r is not None and np.hypot(*np.subtract(r.start, m.qr0)) < 0.02
    assert ctl.route_mismatch == ""
    # a ground station downloading it (MAVProxy's wp list) gets the same items, MISSION_REQUEST or _INT
    lst = ctl.on_gcs_message(_from(mav.MAVLink_mission_request_list_message(ctl.sysid, 191, 0)), "mp", 1.0)
    assert [r.count for _, r in lst] == [3]
    for k, kind in enumerate((mav.MAVLink_mission_request_int_message, mav.MAVLink_mission_request_message,
                              mav.MAVLink_mission_request_int_message)):
        (dest, item), = ctl.on_gcs_message(_from(kind(ctl.sysid, 191, k, 0)), "mp", 1.0)
        assert dest == "mp" and item.get_type() == "MISSION_ITEM_INT" and int(item.command) == items[k].command


def test_a_route_mission_that_disagrees_is_reported() -> None:
    m = load_mission(MINI)
    st = GroundStation(m, StationConfig())
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(0, m, rate=20.0, tick_every=5)
    _assign(st, ctl, loss=0.0)
    assert ctl.route_mismatch == ""
    # another ground station uploads a route 1 m off: the controller says so and keeps FWSWARM_ROUTE's
    wrong = route_to_items(np.add(m.qr0, (1.0, 0.0)), m.pr, m.time.t_end, StationConfig().origin)
    tx = MissionSender(wrong, ctl.sysid, 191, mav.MAV_MISSION_TYPE_MISSION)
    enc, par = Encoder(200, 190, dialect=fwd), Parser(dialect=fwd)
    back = Encoder(ctl.sysid, 191, dialect=fwd)
    pending = tx.start(0.0)
    for _ in range(20):
        nxt = []
        for msg in par.feed(b"".join(enc.encode(x) for x in pending)):
            for _, r in ctl.on_gcs_message(msg, "other", 0.0):
                nxt += tx.handle(Parser(dialect=fwd).feed(back.encode(r))[0], 0.0)
        pending = nxt
        if tx.done:
            break
    assert tx.ok
    assert "waypoints" in ctl.route_mismatch
    assert ctl.route == (0, m.qr0[0], m.qr0[1], m.pr[0], m.pr[1])


def _from(msg: Any) -> Any:
    """``msg`` as received from a ground station (system 255, component 190)."""
    return Parser(dialect=fwd).feed(Encoder(255, 190, dialect=fwd).encode(msg))[0]


def test_a_repeated_frame_does_not_leak_its_traffic_into_the_next() -> None:
    """A link may deliver a frame twice (a udpclient autopilot repeating its frame until it is heard, a
    reconnection): the ADSB reports before the repeated position belong to that old frame, not to the next."""
    m = load_mission(MINI)
    st = GroundStation(m, StationConfig())
    for i in range(st.n):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    ctl = GroupController(0, m, rate=20.0, tick_every=5)
    _assign(st, ctl, loss=0.0)
    mem = ctl.members[0]
    assert mem is not None
    pos = [(mem.sysid, 1, (0.0, 1.0, 2.0, -100.0, 0.3, 0.2, 0.0))]
    old, new = (0xF10040, 1, 2, 3, 4), (0xF10040, 5, 6, 7, 8)
    ctl.on_member_traffic(0, [old], pos)
    assert mem.traffic == [old] and mem.frame_ms == 0
    ctl.on_member_traffic(0, [old], pos)  # frame 0 again, with its traffic
    assert mem.traffic == [old] and mem.traffic_rx == []
    ctl.on_member_traffic(0, [new], [(mem.sysid, 1, (50.0, 1.0, 2.0, -100.0, 0.3, 0.2, 0.0))])
    assert mem.traffic == [new] and mem.frame_ms == 50
