"""The group controller's one-walk path for a network's datagram (``scan_network_datagram`` and
``GroupController.on_network_data``) against the split-and-sift path it replaces: the same member states, frame
counts, sieve counters and link statistics, on random datagrams from several senders."""

from __future__ import annotations

import random
from pathlib import Path

from pymavlink.dialects.v20 import common as mav

from gcs.controller.group import GroupController
from gcs.mission.load import load_mission
from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import scan_network_datagram
from protocol.rxfilter import split_by_source

MINI = Path(__file__).resolve().parents[1] / "mavlink" / "mini.yaml"
SYSIDS = (1, 2, 3)


def _controller() -> GroupController:
    ctl = GroupController(0, load_mission(MINI), rate=20.0)
    for k, sysid in enumerate(SYSIDS):
        ctl._on_slot(fwd.MAVLink_fwswarm_slot_message(ctl.sysid, 191, 0, k, len(SYSIDS), 1, len(SYSIDS), sysid,
                                                      0xA00000 + k, k, 1.5 * k, 0.0))
    return ctl


def _datagram(rng: random.Random, encoders: dict[int, Encoder], seq: dict[int, int], ms: int) -> bytes:
    frames = []
    for _ in range(rng.randint(1, 6)):  # runs of one sender; a sender may come back, 9 is nobody's
        sysid = rng.choice((*SYSIDS, 9))
        for _ in range(rng.randint(1, 4)):
            if rng.random() < 0.6:
                msg = mav.MAVLink_adsb_vehicle_message(rng.randint(1, 0xFFFFFF), rng.randint(-900000000, 900000000),
                                                       rng.randint(-1800000000, 1800000000), 0, 100000,
                                                       rng.randint(0, 35999), rng.randint(0, 4000), 0, b"FW", 0, 1,
                                                       0, 0)
            else:
                msg = mav.MAVLink_local_position_ned_message(max(0, ms + rng.choice((0, 0, -50))), *(rng.uniform(-500, 500)
                                                                                        for _ in range(6)))
            frames.append(encoders[sysid].encode(msg))
            seq[sysid] += 1
    return b"".join(frames)


def _state(ctl: GroupController) -> tuple[object, ...]:
    members = tuple((m.x, m.y, m.vx, m.vy, m.alt, m.frame_ms, tuple(m.traffic), tuple(m.traffic_rx), m.silent)
                    for m in ctl._members())
    return (members, dict(ctl.member_counts), (ctl.sift.frames, ctl.sift.kept, ctl.sift.dropped),
            repr(ctl.member_link.totals()))


def test_one_walk_equals_split_and_sift() -> None:
    rng = random.Random(5)
    encoders = {s: Encoder(s, 1) for s in (*SYSIDS, 9)}
    seq = dict.fromkeys(encoders, 0)
    fast, slow = _controller(), _controller()
    by_sys = {s: k for k, s in enumerate(SYSIDS)}
    parser = Parser(fast=True)
    fast_in = slow_in = 0
    for f in range(300):
        data = _datagram(rng, encoders, seq, 50 * f)
        taken = fast.on_network_data(by_sys, data)
        assert taken is not None
        fast_in += taken
        for sysid, chunk in split_by_source(data):
            k = by_sys.get(sysid)
            if k is not None:
                n, replies = slow.on_member_data(k, chunk, parser, 0.0)
                assert replies == []
                slow_in += n
        assert _state(fast) == _state(slow), f
    assert fast_in == slow_in > 0
    assert any(m.traffic for m in fast._members()) and all(m.frame_ms > 0 for m in fast._members())


def test_anything_else_in_the_datagram_takes_the_normal_path() -> None:
    enc = Encoder(1, 1)
    lpn = enc.encode(mav.MAVLink_local_position_ned_message(50, 1, 2, 3, 4, 5, 6))
    hb = enc.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
    assert scan_network_datagram(lpn) is not None
    for data in (lpn + hb, lpn[:-1], lpn + b"\x00", bytes([lpn[0]]) + bytes([lpn[1]]) + lpn[2:-1] + bytes([lpn[-1] ^ 1])):
        assert scan_network_datagram(data) is None
        ctl = _controller()
        assert ctl.on_network_data({1: 0}, data) is None
        assert ctl.sift.frames == 0 and not ctl.member_counts  # nothing counted: the normal path counts it


def test_station_one_walk_equals_split_and_sift(tmp_path: Path) -> None:
    """The ground station's side: a network's datagram through ``StationHost._on_vehicle`` (one walk) leaves the
    same positions, frame counts, sieve counters and link statistics as the split-and-sift path."""
    from gcs.station.core import GroundStation, StationConfig
    from gcs.station.host import StationHost
    from protocol.connstr import parse_connection

    def host(out: Path) -> StationHost:
        st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
        local = [int((st.group[:i] == st.group[i]).sum()) for i in range(st.n)]
        for i in range(st.n):
            st.identify(i, local[i] + 1, 0xB00000 + i)
        links = [parse_connection(f"udpout:127.0.0.1:{41000 + int(st.group[i])}#{local[i] + 1}") for i in range(st.n)]
        out.mkdir()
        return StationHost(st, links, out, "lockstep", tlog="none")

    fast, slow = host(tmp_path / "a"), host(tmp_path / "b")
    try:
        g = 0
        addr = ("127.0.0.1", 41000 + g)
        by_sys = slow.addr_shared[addr]
        rng = random.Random(11)
        ids = sorted(by_sys)
        encoders = {s: Encoder(s, 1) for s in (*ids, 77)}
        for f in range(200):
            frames = []
            for _ in range(rng.randint(1, 5)):
                s = rng.choice((*ids, 77))
                for _ in range(rng.randint(1, 3)):
                    msg = (mav.MAVLink_adsb_vehicle_message(rng.randint(1, 0xFFFFFF), 1, 2, 0, 100000, 0, 0, 0, b"X",
                                                            0, 1, 0, 0) if rng.random() < 0.5 else
                           mav.MAVLink_local_position_ned_message(50 * f, *(rng.uniform(-50, 50) for _ in range(6))))
                    frames.append(encoders[s].encode(msg))
            data = b"".join(frames)
            assert scan_network_datagram(data) is not None
            fast._on_vehicle(g, data, addr)
            for s, chunk in split_by_source(data):
                j = by_sys.get(s)
                if j is not None:
                    slow.wire.on_vehicle_data(j, chunk)
                else:
                    slow.foreign_frames += 1
        for h in (fast, slow):
            h.st.vlink.take()
        a, b = fast.wire, slow.wire
        assert a.rx_counts == b.rx_counts and a.msgs_in == b.msgs_in > 0
        assert [(x.frames, x.kept, x.dropped) for x in a.sift] == [(x.frames, x.kept, x.dropped) for x in b.sift]
        assert fast.foreign_frames == slow.foreign_frames > 0
        assert (fast.st.vlink.received == slow.st.vlink.received).all()
        assert (fast.st.vlink.lost == slow.st.vlink.lost).all() and fast.st.vlink.received.sum() > 0
        import numpy as np

        assert np.array_equal(fast.st.last_fix, slow.st.last_fix, equal_nan=True)
        assert np.isfinite(np.asarray(fast.st.last_fix, dtype=float)).any()
    finally:
        fast.close()
        slow.close()
