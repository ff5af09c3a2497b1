"""The simulator's cheaper per-frame paths (issue 16) give what the paths they replace gave.

* :meth:`AutopilotCore.telemetry_joined` = :meth:`AutopilotCore.telemetry_due` joined per key as the server joined it
  (:func:`vehicle_sim.server._join_datagrams`), byte for byte, traffic reported once per network and peer;
* :meth:`AutopilotCore.accept_setpoints` (one compiled pass) accepts, rejects and applies as the message path does;
* :func:`protocol.batch.scan_datagram` / :func:`protocol.batch.unpack_payloads` check CRCs and pad payloads;
* :meth:`LockstepClock.answer_many` notes only known controllers;
* a shared endpoint's setpoint datagram answers the clock when it arrives and is applied before the frame steps.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol._layout import x25_table
from protocol.batch import BatchEncoder, scan_datagram, unpack_payloads
from protocol.codec import Encoder, Parser
from vehicle_sim.clock import LockstepClock
from vehicle_sim.config import SimConfig
from vehicle_sim.core import MAX_DATAGRAM, AutopilotCore
from vehicle_sim.server import NETWORK_DATAGRAM, VehicleSim, _join_datagrams
from vehicle_sim.testing import body_rate_setpoint

STATION = ("127.0.0.1", 40000)
CTL = ("127.0.0.1", 40001)


def _core(n: int = 18) -> AutopilotCore:
    side = 6
    pos = np.stack(np.divmod(np.arange(n), side), axis=1).astype(float) * 1.5
    nets = ",".join(f"{a}-{min(a + 8, n - 1)}" for a in range(0, n, 9))
    return AutopilotCore(SimConfig(count=n, base_port=0, initial_pos=pos, initial_phi=np.zeros(n),
                                   initial_v=np.full(n, 0.4), networks=nets, endpoints="network"))


def _peers(core: AutopilotCore) -> None:
    for i in range(core.fleet.n):  # interleaved registration: rows of one link are not contiguous
        core.peers.touch(i, STATION, 0.0, 0)
        core.peers.touch(i, (CTL[0], CTL[1] + i // 9), 0.0, 0)
    core.peers.set_rate(1, ("SYS_STATUS",), 0.0, 0)  # one row differs


@pytest.mark.parametrize("limit", [NETWORK_DATAGRAM, 700, 100])
def test_joined_telemetry_is_the_due_telemetry_joined_per_link(limit: int) -> None:
    a, b = _core(), _core()
    _peers(a)
    _peers(b)
    ep = [i // 9 for i in range(a.fleet.n)]
    keys: dict[tuple[int, object], int] = {}
    row_key = np.array([keys.setdefault((ep[int(a.peers.veh[r])], a.peers.peer[r]), len(keys))
                        for r in range(len(a.peers.peer))], dtype=np.int64)
    for frame in range(25):
        need = {a.peers.rows[(i, (CTL[0], CTL[1] + i // 9))] for i in range(0, a.fleet.n, 2)}
        joined: dict[int, list[bytes]] = {}
        for i, peer, data in a.telemetry_due(need_time=need):
            assert len(data) <= MAX_DATAGRAM
            joined.setdefault(keys[(ep[i], peer)], []).append(data)
        want = [(k, d) for k, chunks in joined.items() for d in _join_datagrams(chunks, limit)]
        mask = np.zeros(len(b.peers.peer), dtype=np.bool_)
        mask[list(need)] = True
        assert b.telemetry_joined(row_key, limit, need_time=mask) == want, frame
        assert a.frames_out == b.frames_out
        for c in (a, b):
            c.step_frame()


def test_compiled_setpoint_acceptance_matches_the_message_path() -> None:
    n = 6
    fast, slow = _core(n), _core(n)
    for c in (fast, slow):
        c.fleet.s.mode[3] = 5  # not GUIDED
        c.fleet.s.failed[4] = True
    sp = [body_rate_setpoint(0, 0.45, 0.01 * i, i + 1) for i in range(n)]
    sp[1] = body_rate_setpoint(0, 99.0, 0.0, 2)  # too fast: rejected
    sp[2] = body_rate_setpoint(0, 0.45, float("nan"), 3)  # rejected
    sp[5].target_component = 7  # another component: dropped
    enc = Encoder(255, 190)
    data = [enc.encode(m) for m in sp]
    lay = BatchEncoder("SET_POSITION_TARGET_LOCAL_NED").layout
    scans = [scan_datagram(d, lay.msgid, lay.payload_len, lay.crc_extra, x25_table()) for d in data]
    assert all(s is not None and s[1].all() for s in scans)
    rec = np.concatenate([s[2] for s in scans if s is not None]).view(lay.dtype).reshape(n)
    ok = fast.accept_setpoints(np.arange(n), {k: rec[k] for k in lay.wire_fields}, np.ones(n, dtype=np.bool_))
    assert ok.tolist() == [True, False, False, False, False, False]
    for i, d in enumerate(data):  # the message path, as decoded from the same bytes
        (m,) = Parser().feed(d)
        slow.handle_message(i, m, CTL, 0.0)
    s, t = fast.fleet.s, slow.fleet.s
    for name in ("sp_kind", "v_sp", "r_sp", "last_sp_t"):
        assert np.array_equal(getattr(s, name)[:1], getattr(t, name)[:1], equal_nan=True), name
    assert int(fast.fleet.counters["accepted_setpoints"][0]) == int(slow.fleet.counters["accepted_setpoints"][0]) == 1


def test_scan_datagram_checks_crc_and_pads_payloads() -> None:
    lay = BatchEncoder("SET_POSITION_TARGET_LOCAL_NED").layout
    table = x25_table()
    enc = Encoder(1, 1)
    short = mav.MAVLink_set_position_target_local_ned_message(7, 0, 0, 0, 0, 0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
    frames = [enc.encode(body_rate_setpoint(1234, 0.5, 0.0, 2)), enc.encode(short)]
    data = b"".join(frames)
    scan = scan_datagram(data, lay.msgid, lay.payload_len, lay.crc_extra, table)
    assert scan is not None
    bounds, valid, payload = scan
    assert bounds.tolist() == [[0, len(frames[0])], [len(frames[0]), len(data)]]
    assert valid.tolist() == [True, True]
    rec = payload.view(lay.dtype).reshape(2)
    assert rec["time_boot_ms"].tolist() == [1234, 7] and rec["target_system"].tolist() == [2, 0]
    assert len(frames[1]) - 12 < lay.payload_len and rec["vx"][1] == 0.5  # trailing zeros cut, padded back
    assert not payload[1, len(frames[1]) - 12:].any()
    bad = bytearray(data)
    bad[-1] ^= 0xFF
    s2 = scan_datagram(bytes(bad), lay.msgid, lay.payload_len, lay.crc_extra, table)
    assert s2 is not None and s2[1].tolist() == [True, False]
    v, p = unpack_payloads(np.frombuffer(bytes(bad), dtype=np.uint8), bounds[:, 0], lay.payload_len, lay.crc_extra,
                           table)
    assert v.tolist() == [True, False] and np.array_equal(p[0], payload[0])
    assert scan_datagram(data[:-1], lay.msgid, lay.payload_len, lay.crc_extra, table) is None  # cut short
    assert scan_datagram(b"", lay.msgid, lay.payload_len, lay.crc_extra, table) is None
    assert scan_datagram(data, 33, lay.payload_len, lay.crc_extra, table) is None  # another message


def test_answer_many_notes_only_controllers() -> None:
    clock = LockstepClock(1.0)
    clock.begin_frame(3, 150, 0.0)
    assert clock.note_fields(0, CTL, True, 150)  # a controller of aircraft 0 from now on
    clock.begin_frame(4, 200, 1.0)
    assert not clock.ready()
    assert clock.answer_many([0, 1, 0], CTL, [200, 200, 200], [True, True, False]) == [True, False, False]
    assert clock.ready() and clock.controller_keys() == [(0, CTL)]
    clock.begin_frame(5, 250, 2.0)
    assert clock.answer_many([0], CTL, [200], [True]) == [True]  # known, but late: no answer
    assert not clock.ready()


def test_encoder_scalar_cache_keeps_each_row_count() -> None:
    be = BatchEncoder("HEARTBEAT")
    fields = {"type": 1, "autopilot": 3, "base_mode": 0, "custom_mode": 15, "system_status": 4}
    assert len(be.encode(fields, sysid=np.zeros(0, dtype=np.int64), compid=1, seq=0, n=0)) == 0
    three = be.encode(fields, sysid=np.array([1, 2, 3]), compid=1, seq=0, n=3)
    one = [Encoder(s, 1) for s in (1, 2, 3)]
    want = [e.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 15, 4, 3)) for e in one]
    assert three.packets() == want


def test_shared_setpoints_answer_on_arrival_and_apply_before_the_step() -> None:
    sim = VehicleSim(SimConfig(count=9, base_port=0, networks="0-8", endpoints="network", clock="lockstep",
                               lockstep_timeout=5.0))
    sim.open()
    try:
        _answer_then_apply(sim)
    finally:
        sim.close()


def _answer_then_apply(sim: VehicleSim) -> None:
    core = sim.core
    for i in range(9):
        core.peers.touch(i, CTL, 0.0, 0)
    sim.clock.begin_frame(0, 0, 0.0)
    enc = Encoder(255, 190)
    sp = b"".join(enc.encode(body_rate_setpoint(0, 0.45, 0.0, i + 1)) for i in range(9))
    sim._take_shared(0, sp, CTL, True)  # nobody controls yet: handled at the end of the poll
    assert sim._must_flush
    sim._flush_setpoints()
    assert sim.clock.controlled() == 9 and sim.clock.ready()
    sim.clock.begin_frame(1, 50, 0.1)
    before = core.fleet.counters["accepted_setpoints"].copy()
    sp = b"".join(enc.encode(body_rate_setpoint(50, 0.5, 0.0, i + 1)) for i in range(9))
    sim._take_shared(0, sp, CTL, True)
    assert sim.clock.ready() and not sim._must_flush  # answered on arrival, not applied yet
    assert np.array_equal(core.fleet.counters["accepted_setpoints"], before)
    sim._flush_pending()
    assert np.array_equal(core.fleet.counters["accepted_setpoints"], before + 1)
    assert np.allclose(core.fleet.s.v_sp, 0.5)
