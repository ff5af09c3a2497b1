"""The ground station's batch receive paths (issue 16) against the message-by-message paths they stand in for.

* ``StationHost._read_vehicle`` + ``_flush_vehicles`` (:mod:`gcs.station.rxbatch`: one compiled scan of a read pass's
  datagrams, one compiled pass of counts, link loss, heartbeats and positions) against ``StationHost._on_vehicle``
  datagram by datagram: every counter, link statistic, heartbeat and record the station keeps, on random traffic
  with everything the batch must hand back (bring-up replies, foreign and unknown senders, bad CRCs, garbage,
  repeated and late packets, two frames of one vehicle in one pass, frames older than the last closed one);
* :class:`protocol.linkloss.ArrayLinkLoss` and :func:`gcs.station.rxbatch.count_frames` against :class:`LinkLoss`;
* :class:`gcs.station.ctlrx.ControllerDecoder` against :class:`protocol.codec.Parser`;
* ``GroundStation._group_stats`` (the dashboard's figures of every group at once) against ``_group_stat`` per group.
"""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from gcs.station.ctlrx import ControllerDecoder
from gcs.station.host import StationHost
from gcs.station.rxbatch import count_frames
from protocol.codec import Encoder, Parser
from protocol.connstr import parse_connection
from protocol.dialects import fwswarm as fwd
from protocol.linkloss import ArrayLinkLoss, LinkLoss

MINI = Path(__file__).resolve().parent / "mavlink" / "mini.yaml"
PORT = 41500


def _host(out: Path, *, shared: bool = True) -> StationHost:
    st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
    local = [int((st.group[:i] == st.group[i]).sum()) for i in range(st.n)]
    for i in range(st.n):
        if i != 4:  # vehicle 4 is not heard yet: its datagrams go the message-by-message way
            st.identify(i, local[i] + 1, 0xB00000 + i)
    if shared:
        links = [parse_connection(f"udpout:127.0.0.1:{PORT + int(st.group[i])}#{local[i] + 1}") for i in range(st.n)]
    else:
        links = [parse_connection(f"udpout:127.0.0.1:{PORT + 100 + i}") for i in range(st.n)]
    out.mkdir()
    host = StationHost(st, links, out, "lockstep", tlog="none")
    host.wire.clock_ns = lambda: 5_000_000_000
    return host


def _traffic(host: StationHost, seed: int, shared: bool) -> list[list[tuple[int, bytes, tuple[str, int]]]]:
    """Read passes of datagrams ``(network, data, address)`` for the vehicles of ``host``."""
    rng = random.Random(seed)
    st = host.st
    local = [int((st.group[:i] == st.group[i]).sum()) for i in range(st.n)]
    enc = {i: Encoder(local[i] + 1, 1) for i in range(st.n)}
    other = Encoder(77, 1)
    passes = []
    for f in range(120):
        one = []
        for g in range(st.n_groups):
            members = np.flatnonzero(st.group == g).tolist()
            frames: list[tuple[int, bytes]] = []
            for i in members:
                e = enc[i]
                if f % 7 == 0:
                    frames.append((i, e.encode(mav.MAVLink_heartbeat_message(
                        1, 3, 0, rng.choice((15, 15, 11)), rng.choice((4, 4, 4, 4, 5, 6, 8, 3)), 3))))
                if rng.random() < 0.05:  # a latency answer, a request (tc1 0), a message the station does not use
                    frames.append((i, e.encode(mav.MAVLink_timesync_message(rng.choice((0, 99)),
                                                                             4_990_000_000 - rng.randint(0, 10**7)))))
                if rng.random() < 0.05:
                    frames.append((i, e.encode(mav.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, 50, 0, 0, 0,
                                                                              0, 0, 0))))
                if rng.random() < 0.02:
                    e.seq = (e.seq + rng.choice((1, 5, 200))) % 256  # lost, or late, packets
                if rng.random() < 0.97:
                    ms = st.frame_ms(max(0, f - rng.choice((0, 0, 0, 0, 0, 1, 30))))
                    speed = 0.0 if rng.random() < 0.01 else 1.0  # (zero ground speed: down)
                    frames.append((i, e.encode(mav.MAVLink_local_position_ned_message(
                        ms, rng.uniform(-50, 50), rng.uniform(-50, 50), -100.0, 0.3 * speed, 0.2 * speed, 0.0))))
                if rng.random() < 0.01:  # a bring-up reply: the message-by-message way
                    frames.append((i, e.encode(mav.MAVLink_command_ack_message(511, 0))))
            if rng.random() < 0.03:
                frames.append((-1, other.encode(mav.MAVLink_local_position_ned_message(0, 1, 2, 3, 4, 5, 6))))
            if shared:
                data = b"".join(b for _, b in frames)
                if rng.random() < 0.02:
                    data = data[:-3] + bytes((data[-3] ^ 1,)) + data[-2:]  # a bad CRC
                if rng.random() < 0.01:
                    data += b"\x00junk"
                one.append((g, data, ("127.0.0.1", PORT + g)))
            else:
                for i in members:
                    data = b"".join(b for j, b in frames if j == i)
                    if data:
                        one.append((g, data, ("127.0.0.1", PORT + 100 + i)))
        rng.shuffle(one)  # the networks' datagrams come in any order; each network's own stay in order
        passes.append(sorted(one, key=lambda d: rng.random()) if f % 3 else one)
        if f % 10 == 9:  # two frames of the same networks in one read pass
            passes[-2:] = [passes[-2] + passes[-1]]
    return passes


def _close(host: StationHost, f: int) -> None:
    st = host.st
    st._started_ticks = True
    while st.closed < f:
        st.close_frame(st.closed + 1, 1000.0)


def _state(host: StationHost) -> dict[str, Any]:
    st, wire = host.st, host.wire
    recv, lost = st.vlink.take()
    return {
        "rx_counts": wire.rx_counts, "sift": [(s.frames, s.kept, s.dropped, s.garbage_bytes) for s in wire.sift],
        "msgs_in": wire.msgs_in, "foreign": host.foreign_frames, "recv": recv.tolist(), "lost": lost.tolist(),
        "received": st.vlink.received.tolist(), "lost_total": st.vlink.lost.tolist(),
        "last_fix": st.last_fix.tolist(), "last_frame": st.last_frame.tolist(), "ring": st._ring_frame.tolist(),
        "have": st._have.tolist(), "pos": np.where(st._have[..., None], st._pos, 0.0).tolist(),
        "status_at": np.where(st._have, st._status_at, 0).tolist(), "hb": (st._hb_status.tolist(),
                                                                          st._hb_mode.tolist()),
        "silent": st.silent.tolist(), "rtt": np.nan_to_num(st.rtt_ms, nan=-1.0).tolist(), "sysid": st.sysid.tolist(),
        "state": st.state.tolist(), "events": [(e.t, e.kind, e.who, e.detail) for e in st.events],
        "record": (np.asarray(st.pos).tolist(), np.asarray(st.vel).tolist(), st.path.tolist(), st.k_traj_max,
                   st.reports_missing, st.reports_expected)}


@pytest.mark.parametrize("shared", [True, False])
def test_batch_equals_message_by_message(tmp_path: Path, shared: bool) -> None:
    batch, ref = _host(tmp_path / "a", shared=shared), _host(tmp_path / "b", shared=shared)
    slow = []
    vehicle_datagram = batch._vehicle_datagram

    def counted(data: bytes, key: tuple[str, int]) -> None:
        slow.append(key)
        vehicle_datagram(data, key)

    batch._vehicle_datagram = counted  # type: ignore[method-assign]
    try:
        n_datagrams = 0
        for k, one in enumerate(_traffic(ref, 5 if shared else 6, shared)):
            for g, data, addr in one:
                batch._read_vehicle(g, data, addr, 100.0 + k)
                ref.st.arrival_time = 100.0 + k
                ref._on_vehicle(g, data, addr)
            batch._flush_vehicles()
            n_datagrams += len(one)
            if k % 4 == 3:  # frames closed between the passes: later reports of a closed frame are dropped
                for h in (batch, ref):
                    _close(h, h.st.last_frame.max() - 2)
            if k == 40:
                for h in (batch, ref):  # the station learns vehicle 4's system id from a HEARTBEAT of its own
                    h.st.identify(4, int(ref.st.sysid[4]) or 5, 0xB00004)
        assert 0 < len(slow) < n_datagrams / 4  # both ways were taken
        a, b = _state(batch), _state(ref)
        for key in a:
            assert a[key] == b[key], key
        assert sum(a["recv"]) + sum(a["received"]) > 0 and sum(a["lost_total"]) > 0
        assert any(e[1] == "vehicle_lost" for e in a["events"])
    finally:
        batch.close()
        ref.close()


def test_array_link_loss_equals_link_loss() -> None:
    rng = random.Random(3)
    a, b, c = LinkLoss(5), ArrayLinkLoss(5), ArrayLinkLoss(5)
    for step in range(3000):
        link = rng.randrange(5)
        if rng.random() < 0.01:
            for x in (a, b, c):
                x.reset(link)
            continue
        seq = rng.randrange(256)
        a.note(link, seq)
        b.note(link, seq)
        # the compiled noting (gcs.station.rxbatch.count_frames) of the same packet
        z = np.zeros(5, dtype=np.int64)
        count_frames(np.array([link]), np.array([0], dtype=np.int8), np.array([seq]), z.copy(), z.copy(),
                     np.zeros((5, 4), dtype=np.int64), c.seq_last, c.recv_pending, c.lost_pending)
        if step % 100 == 0:
            assert a.totals() == b.totals() == c.totals()
            ra, rb, rc = a.take(), b.take(), c.take()
            assert ra[0].tolist() == rb[0].tolist() == rc[0].tolist()
            assert ra[1].tolist() == rb[1].tolist() == rc[1].tolist()
    assert a.judge() == b.judge() == c.judge()
    assert a.fraction == b.fraction == c.fraction > 0


def test_controller_decoder_equals_parser() -> None:
    rng = random.Random(8)
    enc = Encoder(3, 191, dialect=fwd)
    dec, parser = ControllerDecoder(), Parser(fast=True, dialect=fwd)
    taken = 0
    for _ in range(300):
        frames = []
        for _ in range(rng.randint(1, 3)):
            r = rng.random()
            if r < 0.6:
                vals = [rng.randint(0, 2**32 - 1), rng.randint(0, 2**16 - 1), *(rng.randint(0, 255) for _ in range(5)),
                        rng.randint(0, 2**16 - 1), *(rng.randint(0, 2**32 - 1) for _ in range(4)),
                        rng.randint(0, 2**16 - 1), *(rng.randint(0, 2**32 - 1) for _ in range(4))]
                if rng.random() < 0.3:
                    vals = [v if rng.random() < 0.5 else 0 for v in vals]  # trailing zeros: a shorter payload
                frames.append(enc.encode(fwd.MAVLink_fwswarm_group_status_message(*vals)))
            elif r < 0.75:
                frames.append(enc.encode(fwd.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)))
            elif r < 0.9:
                frames.append(enc.encode(fwd.MAVLink_timesync_message(rng.randint(0, 10**12), rng.randint(0, 10**12))))
            else:
                frames.append(enc.encode(fwd.MAVLink_statustext_message(6, b"aircraft 3: up")))
        data = b"".join(frames)
        if rng.random() < 0.05:
            data = data[:-1] + bytes((data[-1] ^ 0x40,))
        got, want = dec.decode(data), parser.feed(data)
        if got is None:
            assert any(m.get_type() == "STATUSTEXT" for m in want) or parser.stats.bad_crc
            continue
        taken += 1
        assert [type(m) for m in got] == [type(m) for m in want]
        for x, y in zip(got, want, strict=True):
            assert x.to_dict() == y.to_dict()
            assert (x.get_srcSystem(), x.get_srcComponent(), x.get_seq()) == (y.get_srcSystem(), y.get_srcComponent(),
                                                                               y.get_seq())
            if hasattr(y, "_payload"):
                assert (x._payload, x._msgbuf, x._crc, vars(x._header)) == (y._payload, y._msgbuf, y._crc,
                                                                            vars(y._header))
    assert taken > 200


def test_group_stats_equal_one_group_at_a_time() -> None:
    st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
    assert st._members is not None
    rng = np.random.default_rng(4)
    for trial in range(200):
        st.pos = st.slot + rng.normal(0.0, 1.0, st.slot.shape) * 10 ** rng.uniform(-3, 2)
        st.vel = rng.normal(0.3, 0.05, st.vel.shape)
        st.rtt_ms = np.where(rng.random(st.n) < 0.3, np.nan, rng.uniform(1.0, 40.0, st.n))
        st.state = (rng.choice([0, 0, 0, 0, 1, 2], st.n) if trial % 2 else np.zeros(st.n)).astype(np.int8)
        if trial % 3 == 0:
            st.pos[rng.integers(0, st.n, 3)] = np.nan
        err = rng.uniform(0.0, 5.0, st.n) * 10 ** rng.uniform(-3, 3)
        speed = np.hypot(st.vel[:, 0], st.vel[:, 1])
        sep = rng.uniform(0.5, 3.0, st.n)
        alive = (st.state == 0) & np.isfinite(st.pos[:, 0])
        got = st._group_stats(alive, err, speed, sep)
        want = [st._group_stat(st.group == g, alive, err, speed, sep) for g in range(st.n_groups)]
        for x, y in zip(got, want, strict=True):
            assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(x, y, strict=True)), (x, y)
    statuses = st.group_statuses()
    assert len(statuses) == st.n_groups and statuses[0].size == int((st.group == 0).sum())
