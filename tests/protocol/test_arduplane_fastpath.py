"""The batch paths for the ArduPlane adapter's traffic against the message-by-message paths they stand for.

* :func:`protocol.fastpath.scan_command_int` / :func:`protocol.fastpath.scan_records`: the same values as pymavlink's
  decode, and None for anything they do not take whole (other ids, bad CRCs, MAVLink 1, signed frames, garbage);
* the simulator (``VehicleSim._take_shared`` / ``_take_commands``, shared endpoints and one per aircraft) against
  ``VehicleSim._feed_endpoint`` / ``feed``: the same reply bytes in the same order, counters, peer tables, clock notes
  and aircraft states, on the adapter's real datagrams and on random ones (refusals, other commands and targets,
  other messages, bad CRCs, new peers);
* the group controller (``GroupController.on_network_frames`` and ``on_member_data``) against the split, sift and
  parse path (``parser.feed`` + ``on_vehicle_message``): the same member states, counters, link statistics and
  replies, on random datagrams of ArduPlane's telemetry, HEARTBEATs and COMMAND_ACKs, members up, in bring-up and
  failed.
"""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from gcs.controller.adapters import ArduPlaneGuided
from gcs.controller.group import GroupController
from gcs.mission.load import load_mission
from protocol import frames
from protocol.codec import Encoder, Parser
from protocol.dialects import fwswarm as fwd
from protocol.fastpath import scan_command_int, scan_records, scan_traffic_datagram
from protocol.rxfilter import sift_frames, split_by_source
from vehicle_sim.autopilot import PlaneMode
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim

ROOT = Path(__file__).resolve().parents[2]
FIELD = ROOT / "missions" / "arduplane-field.yaml"
HEADING, SPEED = mav.MAV_CMD_GUIDED_CHANGE_HEADING, mav.MAV_CMD_GUIDED_CHANGE_SPEED


# ---------------------------------------------------------------- scanners

def _wire(msg: Any) -> tuple[Any, ...]:
    cls = type(msg)
    return tuple(getattr(msg, cls.fieldnames[k]) for k in sorted(range(len(cls.orders)), key=lambda j: cls.orders[j]))


def _random_command(rng: random.Random) -> Any:
    return mav.MAVLink_command_int_message(
        rng.randint(0, 255), rng.randint(0, 255), rng.choice((0, 3, 6)), rng.choice((HEADING, SPEED, 43001, 176, 400)),
        rng.randint(0, 1), rng.randint(0, 1), rng.uniform(-5, 5), rng.uniform(-400, 400), rng.choice((0.0, 1.5)),
        rng.choice((0.0, math.nan)), rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
        rng.uniform(-100, 100))


def test_scan_command_int_decodes_as_pymavlink() -> None:
    rng = random.Random(3)
    enc = Encoder(250, 191)
    parser = Parser()
    for _ in range(300):
        msgs = [_random_command(rng) for _ in range(rng.randint(1, 8))]
        data = b"".join(enc.encode(m) for m in msgs)
        got = scan_command_int(data)
        assert got is not None and len(got) == len(msgs)
        for (sysid, compid, seq, start, plen, values), ref in zip(got, parser.feed(data), strict=True):
            assert (sysid, compid, seq) == (250, 191, ref.get_seq())
            assert data[start] == 0xFD and data[start + 1] == plen
            want = _wire(ref)
            assert len(values) == len(want)
            assert all(a == b or (a != a and b != b) for a, b in zip(values, want, strict=True))
    one = enc.encode(mav.MAVLink_command_int_message(1, 1, 0, HEADING, 0, 0, 0, 90, 1, 0, 0, 0, 0))
    hb = enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    bad = one[:-1] + bytes([one[-1] ^ 1])
    v1 = mav.MAVLink(None, 250, 191)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    assert scan_command_int(one) is not None
    for data in (one + hb, hb, bad, one[:-1], one + b"\x00", b"", one + one[:5]):
        assert scan_command_int(data) is None


def _telemetry(rng: random.Random, ms: int) -> Any:
    r = rng.random()
    if r < 0.35:
        return mav.MAVLink_global_position_int_message(max(0, ms + rng.choice((0, 0, -100))), rng.randint(-10**8, 10**8),
                                                       rng.randint(-10**8, 10**8), rng.randint(0, 10**5),
                                                       rng.randint(-10**4, 10**5), *(rng.randint(-3000, 3000)
                                                                                     for _ in range(3)),
                                                       rng.randint(0, 35999))
    if r < 0.5:
        return mav.MAVLink_adsb_vehicle_message(rng.randint(1, 0xFFFFFF), rng.randint(-9 * 10**8, 9 * 10**8),
                                                rng.randint(-18 * 10**8, 18 * 10**8), 0, 100000, rng.randint(0, 35999),
                                                rng.randint(0, 4000), 0, b"FW", 0, 1, 0, 0)
    if r < 0.6:
        return mav.MAVLink_vfr_hud_message(rng.uniform(0, 30), rng.uniform(0, 30), rng.randint(0, 359),
                                           rng.randint(0, 100), rng.uniform(0, 200), rng.uniform(-5, 5))
    if r < 0.8:
        return mav.MAVLink_command_ack_message(rng.choice((HEADING, SPEED, mav.MAV_CMD_DO_SET_MODE,
                                                           mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                           mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                                           mav.MAV_CMD_REQUEST_MESSAGE)),
                                               rng.choice((0, 0, 0, 1, 2, 3, 4, 5)), 0, 0, 250, 191)
    if r < 0.9:
        return mav.MAVLink_heartbeat_message(1, 3, rng.choice((0, mav.MAV_MODE_FLAG_SAFETY_ARMED | 1)),
                                             rng.choice((15, 13, 0)), 4, 3)
    if r < 0.95:
        return mav.MAVLink_local_position_ned_message(ms, *(rng.uniform(-500, 500) for _ in range(6)))
    return mav.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)


def test_scan_records_decodes_as_pymavlink() -> None:
    rng = random.Random(4)
    encs = {s: Encoder(s, rng.choice((1, 1, 2))) for s in (1, 2, 3)}
    parser = Parser()
    taken = 0
    for f in range(300):
        data = b"".join(encs[rng.choice((1, 2, 3))].encode(_telemetry(rng, 100 * f)) for _ in range(rng.randint(1, 9)))
        runs = scan_records(data)
        refs = parser.feed(data)
        if any(m.get_type() == "SYS_STATUS" for m in refs):
            assert runs is None
            continue
        assert runs is not None
        taken += 1
        flat = [(sysid, r) for sysid, recs, _, _ in runs for r in recs]
        assert [s for s, _ in split_by_source(data)] == [sysid for sysid, _, _, _ in runs]
        for (sysid, (msgid, compid, seq, start, plen, values)), ref in zip(flat, refs, strict=True):
            assert (msgid, sysid, compid, seq) == (ref.get_msgId(), ref.get_srcSystem(), ref.get_srcComponent(),
                                                   ref.get_seq())
            want = _wire(ref)
            if msgid == mav.MAVLINK_MSG_ID_ADSB_VEHICLE:
                want = (ref.ICAO_address, ref.lat, ref.lon, ref.heading, ref.hor_velocity)
            assert values == want
            assert data[start + 1] == plen
        for _, recs, seqs, counts in runs:
            assert len(seqs) == len(recs) == sum(counts.values())
    assert taken > 100
    one = encs[1].encode(mav.MAVLink_command_ack_message(HEADING, 0, 0, 0, 250, 191))
    for data in (one[:-1] + bytes([one[-1] ^ 1]), one[:-1], one + b"\x01", one + encs[1].encode(
            mav.MAVLink_statustext_message(4, b"PreArm: x"))):
        assert scan_records(data) is None


# ---------------------------------------------------------------- the simulator

class _Wire(list):  # type: ignore[type-arg]
    """What a VehicleSim without sockets sends: ``(aircraft, bytes, address)`` in order."""


_WALL = [100.0]
"""The simulators' wall clock (s): the test moves it on before each datagram."""


def _sim(shared: bool) -> tuple[VehicleSim, _Wire]:
    cfg = SimConfig(count=18, networks="9", endpoints="network" if shared else "aircraft", profile="arduplane",
                    rate=10.0, base_port=0, seed=2)
    sim = VehicleSim(cfg, wall_clock=lambda: _WALL[0])
    sim._parsers = [Parser(None, fast=True) for _ in range(len(sim._ep_members))]
    wire = _Wire()

    def send(i: int, data: bytes, addr: Any) -> None:
        sim.datagrams_out += 1
        wire.append((i, data, addr))

    sim._send = send  # type: ignore[method-assign]
    fl = sim.core.fleet
    for i in range(cfg.count):  # most in GUIDED and armed; a few not, to be refused
        fl.set_mode(i, int(PlaneMode.GUIDED if i % 7 else PlaneMode.LOITER))
        if i % 5 == 4:
            fl.s.armed[i] = False
    fl.s.failed[11] = True
    return sim, wire


def _sim_state(sim: VehicleSim) -> tuple[Any, ...]:
    s = sim.core.fleet.s
    arrays = [np.asarray(getattr(s, k)).tobytes() for k in ("v_sp", "v_up", "v_down", "sp_kind", "chi_sp", "a_lat",
                                                            "err_sat", "last_sp_t", "faults", "mode", "alt_target",
                                                            "alt_rate", "armed")]
    p = sim.core.peers
    n = len(p.peer)
    clock = sorted((k[0], repr(k[1]), c.answered, c.live) for k, c in sim.clock._ctl.items())
    return (arrays, {k: v.tobytes() for k, v in sim.core.fleet.counters.items()}, sim.stats(),
            list(p.peer), dict(p.rows), p.active[:n].tobytes(), p.last_heard[:n].tobytes(), p.seq[:n].tobytes(),
            p.next_due[:n].tobytes(), clock, sim.core.unhandled.tobytes(), [st.stats.as_dict() for st in sim._parsers],
            sim.input_errors)


def _adapter_datagram(enc: Encoder, rng: random.Random, sysids: list[int]) -> bytes:
    ad = ArduPlaneGuided()
    out = []
    for sysid in sysids:
        for m in ad.commands(0, sysid, rng.uniform(-3, 3), rng.uniform(12, 28), rng.uniform(-0.3, 0.3), 0.5):
            out.append(enc.encode(m))
    return b"".join(out)


def _random_sim_datagram(enc: Encoder, rng: random.Random, sysids: list[int]) -> bytes:
    out = []
    for _ in range(rng.randint(1, 10)):
        t = rng.choice((*sysids, *sysids, 0, 200))
        r = rng.random()
        if r < 0.5:
            cmd = rng.choice((HEADING, SPEED))
            p = (rng.choice((0, 0, 0, 1, 2, 4, 7, math.nan, 0.5)), rng.choice((rng.uniform(0, 359.9), rng.uniform(5, 35),
                                                                               400.0, -1.0, math.inf, math.nan)),
                 rng.choice((0.0, 0.2, rng.uniform(0, 12), math.nan)), 0.0)
            msg = mav.MAVLink_command_int_message(t, rng.choice((1, 1, 1, 0, 7)), 0, cmd, 0, 0, *p, 0, 0, 0.0)
        elif r < 0.7:
            msg = mav.MAVLink_command_int_message(t, 1, rng.choice((0, 3)), rng.choice((
                mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_DO_CHANGE_SPEED, 31337)),
                0, 0, rng.choice((1.0, 0.0)), rng.choice((15.0, 20.0, 11.0)), 0.0, 0.0, 0, 0, rng.uniform(-10, 200))
        elif r < 0.8:
            msg = mav.MAVLink_command_long_message(t, 1, rng.choice((HEADING, SPEED)), 0, 0, rng.uniform(5, 30), 0, 0,
                                                   0, 0, 0)
        elif r < 0.9:
            msg = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        else:
            msg = mav.MAVLink_set_position_target_local_ned_message(0, t, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0,
                                                                    20.0, 0, 0, 0, 0, 0, 0, 0.1)
        out.append(enc.encode(msg))
    data = b"".join(out)
    if rng.random() < 0.05:  # a bad CRC somewhere
        k = rng.randrange(len(data))
        data = data[:k] + bytes([data[k] ^ 0x10]) + data[k + 1:]
    return data


def _fly_both(shared: bool, seed: int, random_share: float) -> VehicleSim:
    rng = random.Random(seed)
    fast, fwire = _sim(shared)
    slow, swire = _sim(shared)
    encs = [Encoder(250, 191), Encoder(255, 190)]
    addrs = [("127.0.0.1", 40001), ("127.0.0.1", 40002), ("127.0.0.1", 40003)]
    sysid = fast.core.fleet.ident.sysid.tolist()
    n_ep = len(fast._ep_members)
    for f in range(400):
        e = rng.randrange(n_ep)
        members = fast._ep_members[e]
        a = rng.randrange(len(addrs)) if rng.random() < 0.1 else 0
        enc = encs[a % 2]
        ids = [sysid[i] for i in members]
        data = (_random_sim_datagram(enc, rng, ids) if rng.random() < random_share
                else _adapter_datagram(enc, rng, ids))
        _WALL[0] = 100.0 + 0.01 * f
        if shared:
            fast._take_shared(e, data, addrs[a], True)
            if fast._pending:  # a datagram of setpoints only: collected, flushed at the end of _pump
                fast._flush_setpoints()
        else:
            fast_pump(fast, e, data, addrs[a])
        if shared:
            slow._feed_endpoint(e, data, addrs[a])
        else:
            slow.feed(e, data, addrs[a])
        assert fwire == swire, f
        assert _sim_state(fast) == _sim_state(slow), f
        if f % 9 == 8:
            for s in (fast, slow):
                s.core.step_frame()
                s._flush_outbox()
            assert fwire == swire
    assert len(fwire) > 1000
    return fast


def fast_pump(sim: VehicleSim, i: int, data: bytes, addr: Any) -> None:
    """What ``VehicleSim._pump`` does with a datagram for aircraft ``i``'s own endpoint (no setpoint batch)."""
    if data[:1] == b"\xfd" and sim.core.fleet.powered(i):
        cmds = scan_command_int(data)
        if cmds is not None:
            sim._take_commands(i, data, addr, cmds)
            return
    sim.feed(i, data, addr)


def test_sim_commands_batch_equals_message_by_message_shared() -> None:
    fast = _fly_both(True, 1, 0.5)
    assert len(fast._ack_frames) > 20  # the batch path answered
    assert fast.core.fleet.counters["rejected_setpoints"].sum() > 0
    assert fast.core.fleet.counters["accepted_setpoints"].sum() > 1000


def test_sim_commands_batch_equals_message_by_message_per_aircraft() -> None:
    fast = _fly_both(False, 2, 0.5)
    assert len(fast._ack_frames) > 20


def test_sim_adapter_datagrams_take_the_batch_path() -> None:
    fast = _fly_both(True, 3, 0.0)
    assert fast.core.fleet.counters["accepted_setpoints"].sum() > 2000


# ---------------------------------------------------------------- the controller

def _controller(n: int = 6) -> GroupController:
    ctl = GroupController(0, load_mission(FIELD), rate=10.0)
    for k in range(n):
        ctl._on_slot(fwd.MAVLink_fwswarm_slot_message(ctl.sysid, 191, 0, k, n, 2, 3, k + 1, 0xA00000 + k, k,
                                                      60.0 * k, 0.0))
    ctl.origin = frames.MissionOrigin(-35.36, 149.16, 584.0)
    for k, m in enumerate(ctl._members()):  # up, up, in bring-up, failed, up without a start time, up
        if k % 6 in (0, 1, 5):
            m.up, m.bring_t0 = True, 0.0
        elif k % 6 == 3:
            m.failed, m.bring_t0 = "no heartbeat for 60 s", 0.0
        elif k % 6 == 4:
            m.up = True
    return ctl


def _ctl_state(ctl: GroupController) -> tuple[Any, ...]:
    members = tuple(repr(m) for m in ctl._members())
    return (members, dict(ctl.member_counts), (ctl.sift.frames, ctl.sift.kept, ctl.sift.dropped, ctl.sift.garbage_bytes),
            repr(ctl.member_link.totals()), ctl.rejected)


def _reference_member_data(ctl: GroupController, k: int, data: bytes, parser: Parser, now: float
                           ) -> tuple[int, list[Any]]:
    """``GroupController.on_member_data`` before the records path: sift, scan the traffic, else parse."""
    seqs: list[int] = []
    data = sift_frames(data, ctl.wanted, seqs, ctl.member_counts, ctl.sift, ctl._crc_extra)
    m = ctl.members[k] if 0 <= k < len(ctl.members) else None
    if m is not None:
        ctl.member_link.note_frames(k, seqs, m.sysid)
    if not data:
        return len(seqs), []
    traffic, positions, rest = scan_traffic_datagram(data)
    if not rest:
        ctl.on_member_traffic(k, traffic, positions)
        return len(seqs), []
    out: list[Any] = []
    for msg in parser.feed(data):
        out += ctl.on_vehicle_message(k, msg, now)
    return len(seqs), out


def _replies(out: list[Any]) -> list[Any]:
    return [(d, m.get_type(), m.to_dict()) for d, m in out]


def test_controller_records_equal_split_sift_and_parse() -> None:
    rng = random.Random(7)
    n = 6
    encs = {s: Encoder(s, 1) for s in (*range(1, n + 1), 9)}
    odd = Encoder(2, 5)  # a frame from another component of a member's system
    fast, slow = _controller(n), _controller(n)
    by_sys = {k + 1: k for k in range(n)}
    fparser, sparser = Parser(fast=True), Parser(fast=True)
    took = fell = 0
    for f in range(600):
        now = 0.1 * f
        frames_: list[bytes] = []
        for _ in range(rng.randint(1, 5)):
            s = rng.choice((*by_sys, 9))
            for _ in range(rng.randint(1, 4)):
                enc = odd if rng.random() < 0.03 else encs[s]
                frames_.append(enc.encode(_telemetry(rng, 100 * f)))
        data = b"".join(frames_)
        fin, fout = 0, []
        taken = fast.on_network_data(by_sys, data)  # what HostedController.read does
        if taken is not None:
            fin = taken
        else:
            got = fast.on_network_frames(by_sys, data, now)
            if got is not None:
                took += 1
                fin, fout = got
            else:
                fell += 1
                for sysid, chunk in split_by_source(data):
                    k = by_sys.get(sysid)
                    if k is not None:
                        c, r = fast.on_member_data(k, chunk, fparser, now)
                        fin += c
                        fout += r
        sin, sout = 0, []
        for sysid, chunk in split_by_source(data):
            k = by_sys.get(sysid)
            if k is not None:
                c, r = _reference_member_data(slow, k, chunk, sparser, now)
                sin += c
                sout += r
        assert fin == sin, f
        assert _replies(fout) == _replies(sout), f
        assert _ctl_state(fast) == _ctl_state(slow), f
        if f % 10 == 0:
            assert _replies(fast.poll(now)) == _replies(slow.poll(now))
    assert took > 200 and fell > 10
    assert fast.rejected > 0 and any(math.isfinite(m.x) for m in fast._members())


def test_controller_member_data_records_equal_parse() -> None:
    """One member's own link (``on_member_data``: TCP, ``--endpoints aircraft``)."""
    rng = random.Random(8)
    fast, slow = _controller(6), _controller(6)
    enc = Encoder(2, 1)
    fparser, sparser = Parser(fast=True), Parser(fast=True)
    for f in range(300):
        data = b"".join(enc.encode(_telemetry(rng, 100 * f)) for _ in range(rng.randint(1, 6)))
        a = fast.on_member_data(1, data, fparser, 0.1 * f)
        b = _reference_member_data(slow, 1, data, sparser, 0.1 * f)
        assert a[0] == b[0] and _replies(a[1]) == _replies(b[1]), f
        assert _ctl_state(fast) == _ctl_state(slow), f
