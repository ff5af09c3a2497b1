"""Fuzz over real UDP: >= 100 000 random and mutated datagrams to the live endpoints of a running sim.

Every datagram is built so that its effect on the counters is known in advance (no 0xFD/0xFE start
marker anywhere after a frame's own start byte, so a rejected frame never hides a second candidate):

========================  =====================================================================
kind                      expected effect on the receiving endpoint
========================  =====================================================================
garbage                   random bytes without start markers (1..600 B): ``garbage_bytes += len``
oversized garbage         8 KiB .. 60 KiB of such bytes: ``garbage_bytes += len``
bad_crc / bitflip         valid v2 frame, CRC byte replaced or one payload/CRC bit flipped:
                          ``bad_crc += 1``
truncated                 valid v2 frame cut to 1 .. len-1 bytes: ``truncated += 1``
unknown_msgid             well-formed v2 frame with a message id outside the dialect: ``unknown_msgid += 1``
wrong_target              valid COMMAND_LONG / PARAM_REQUEST_READ / SET_POSITION_TARGET_LOCAL_NED for
                          another system or component: ``ok += 1``, ``wrong_target += 1``
bad setpoint crc          SET_POSITION_TARGET_LOCAL_NED (the batched intake path) with a broken CRC:
                          ``bad_crc += 1``
v1 / v1 bad crc           MAVLink 1 HEARTBEAT: ``ok += 1`` / ``bad_crc += 1``
signed                    signed v2 HEARTBEAT, good or garbage signature (signing is off, so accepted
                          unverified as ArduPilot does): ``ok += 1``
oversized frame           HEARTBEAT with a 255-byte payload (unknown extension bytes) and correct CRC:
                          ``ok += 1``
combo                     valid frame + marker-free garbage + bad-CRC frame in one datagram:
                          ``ok += 1``, ``garbage_bytes += len(garbage)``, ``bad_crc += 1``
valid                     HEARTBEAT, PARAM_REQUEST_READ (answered with PARAM_VALUE), accepted setpoints
                          (batched path), interleaved with everything else: ``ok += 1``
========================  =====================================================================

Asserted per endpoint: each parser counter equals its expectation exactly, ``datagrams_in`` and
``bytes_in`` equal what was sent, ``wrong_target`` and ``accepted_setpoints`` exact; every
PARAM_REQUEST_READ sent during the storm was answered; afterwards the sim thread is alive and still
stepping, heartbeats keep coming and a fresh client's PARAM_REQUEST_READ / COMMAND_LONG get replies.
Sending is flow-controlled (a burst is sent only when the sim has read the previous one), so the
kernel never drops a datagram and the expectations can be exact. Seeded.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections import Counter

import numpy as np
from fastcrc import crc16
from pymavlink.dialects.v10 import common as mav1
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.signing import SigningConfig
from vehicle_sim.testing import body_rate_setpoint, connect, wait_msg

N_AIRCRAFT = 4
N_DATAGRAMS = 100_000
BURST = 2_000
MARKERS = (0xFD, 0xFE)


class Corpus:
    """Deterministic datagram generator with the expected counter deltas per endpoint."""

    def __init__(self, seed: int, sysids: list[int]) -> None:
        self.rng = np.random.default_rng(seed)
        self.sysids = sysids
        self.enc = Encoder(200, 190)
        self.signed = Encoder(200, 190, SigningConfig.from_passphrase("fuzz", initial_timestamp=1_000_000))
        self.v1 = mav1.MAVLink(None, srcSystem=200, srcComponent=190)
        self.expect = [Counter() for _ in sysids]
        self.kinds: Counter[str] = Counter()
        self.param_requests = Counter()  # (aircraft, param_index) -> requests sent
        self.setpoints = [0] * len(sysids)

    # ---------------------------------------------------------------- building blocks
    def garbage(self, n: int) -> bytes:
        b = self.rng.integers(0, 256, n, dtype=np.uint8)
        b[(b == 0xFD) | (b == 0xFE)] = 0x55
        return b.tobytes()

    def clean(self, make, tries: int = 50) -> bytes:
        """A frame from ``make()`` with no start marker after byte 0 (re-encoded with the next seq)."""
        for _ in range(tries):
            f = make()
            if not any(x in MARKERS for x in f[1:]):
                return f
        raise RuntimeError("could not build a marker-free frame")

    def heartbeat(self) -> bytes:
        return self.clean(lambda: self.enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))

    def param_read(self, k: int, index: int) -> bytes:
        return self.clean(lambda: self.enc.encode(
            mav.MAVLink_param_request_read_message(self.sysids[k], 1, b"", index)))

    def setpoint(self, k: int, target: int | None = None) -> bytes:
        ts = self.sysids[k] if target is None else target
        return self.clean(lambda: self.enc.encode(body_rate_setpoint(
            int(self.rng.integers(1, 10**6)), 0.5 + 0.1 * float(self.rng.random()), 0.1, target_system=ts)))

    def unknown_msgid(self) -> bytes:
        def make() -> bytes:
            plen = int(self.rng.integers(1, 60))
            hdr = bytes([0xFD, plen, 0, 0, int(self.rng.integers(0, 253)), 200, 190, 0x21, 0x43, 0xAB])
            return hdr + self.garbage(plen + 2)
        f = make()
        assert (0x21 | 0x43 << 8 | 0xAB << 16) not in mav.mavlink_map
        return f

    # ---------------------------------------------------------------- one datagram
    def datagram(self, k: int) -> bytes:
        """One datagram for aircraft ``k``; records its expected effect."""
        e = self.expect[k]
        r = float(self.rng.random())
        other = (k + 1) % len(self.sysids)
        if r < 0.20:
            kind = "garbage"
            d = self.garbage(int(self.rng.integers(1, 601)))
            e["garbage_bytes"] += len(d)
        elif r < 0.201:
            kind = "oversized_garbage"
            d = self.garbage(int(self.rng.integers(8 * 1024, 60 * 1024)))
            e["garbage_bytes"] += len(d)
        elif r < 0.30:
            kind = "bad_crc"
            f = bytearray(self.param_read(k, 0))
            f[-1 - int(self.rng.integers(0, 2))] ^= int(self.rng.integers(1, 256))
            if any(x in MARKERS for x in f[1:]):
                f[-1] = f[-2] = 0x11 if f[-1] != 0x11 else 0x12  # still wrong (checked below)
            d = bytes(f)
            e["bad_crc"] += 1
        elif r < 0.40:
            kind = "bitflip"
            while True:
                f = bytearray(self.setpoint(k) if self.rng.random() < 0.5 else self.param_read(k, 1))
                pos = int(self.rng.integers(10, len(f)))
                f[pos] ^= 1 << int(self.rng.integers(0, 8))
                if f[pos] not in MARKERS:
                    break
            d = bytes(f)
            e["bad_crc"] += 1
        elif r < 0.50:
            kind = "truncated"
            f = self.setpoint(k) if self.rng.random() < 0.5 else self.heartbeat()
            d = f[: int(self.rng.integers(1, len(f)))]
            e["truncated"] += 1
        elif r < 0.55:
            kind = "unknown_msgid"
            d = self.unknown_msgid()
            e["unknown_msgid"] += 1
        elif r < 0.62:
            kind = "wrong_target"
            w = int(self.rng.integers(0, 3))
            if w == 0:
                d = self.clean(lambda: self.enc.encode(mav.MAVLink_command_long_message(
                    77, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)))
            elif w == 1:
                d = self.clean(lambda: self.enc.encode(
                    mav.MAVLink_param_request_read_message(self.sysids[k], 99, b"", 0)))
            else:
                d = self.setpoint(k, target=self.sysids[other])
            e["ok"] += 1
            e["wrong_target"] += 1
        elif r < 0.66:
            kind = "bad_setpoint_crc"
            f = bytearray(self.setpoint(k))
            f[-2] ^= 0x01 if f[-2] ^ 0x01 not in MARKERS else 0x10
            d = bytes(f)
            e["bad_crc"] += 1
        elif r < 0.68:
            kind = "v1"
            d = self.clean(lambda: bytes(mav1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(self.v1)))
            e["ok"] += 1
        elif r < 0.69:
            kind = "v1_bad_crc"
            f = bytearray(self.clean(lambda: bytes(mav1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(self.v1))))
            f[-1] = 0x11 if f[-1] != 0x11 else 0x12
            d = bytes(f)
            e["bad_crc"] += 1
        elif r < 0.71:
            kind = "signed"
            f = bytearray(self.clean(lambda: self.signed.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))))
            if self.rng.random() < 0.5:  # garbage signature: not verified with signing off
                f[-6:] = self.garbage(6)
            d = bytes(f)
            e["ok"] += 1
        elif r < 0.72:
            kind = "oversized_frame"
            def big() -> bytes:
                payload = bytes([0, 0, 0, 0, 6, 8, 0, 0, 3]) + self.garbage(246)
                hdr = bytes([0xFD, 255, 0, 0, int(self.rng.integers(0, 253)), 200, 190, 0, 0, 0])
                crc = crc16.mcrf4xx(bytes([50]), crc16.mcrf4xx(hdr[1:] + payload, 0xFFFF))
                return hdr + payload + bytes([crc & 0xFF, crc >> 8])
            d = self.clean(big)
            e["ok"] += 1
        elif r < 0.75:
            kind = "combo"
            g = self.garbage(int(self.rng.integers(1, 100)))
            bad = bytearray(self.param_read(k, 2))
            bad[-1] = 0x11 if bad[-1] != 0x11 else 0x12
            d = self.heartbeat() + g + bytes(bad)
            e["ok"] += 1
            e["garbage_bytes"] += len(g)
            e["bad_crc"] += 1
        else:
            w = float(self.rng.random())
            if w < 0.4:
                kind = "valid_param_read"
                idx = int(self.rng.integers(0, 17))
                d = self.param_read(k, idx)
                self.param_requests[(k, idx)] += 1
            elif w < 0.8:
                kind = "valid_setpoint"
                d = self.setpoint(k)
                self.setpoints[k] += 1
            else:
                kind = "valid_heartbeat"
                d = self.heartbeat()
            e["ok"] += 1
        self.kinds[kind] += 1
        e["datagrams"] += 1
        e["bytes_in"] += len(d)
        return d


def _drain(sock: socket.socket, parser: Parser, got: Counter, port_index: dict[int, int]) -> None:
    while True:
        try:
            data, addr = sock.recvfrom(65535)
        except BlockingIOError:
            return
        k = port_index.get(addr[1])
        for m in parser.feed(data):
            if m.get_type() == "PARAM_VALUE" and k is not None:
                got[(k, int(m.param_index))] += 1


def test_fuzz_storm_is_counted_and_sim_survives(sim_factory):
    # far apart (no collisions: every valid setpoint must be accepted), no setpoint-timeout failsafe
    sim = sim_factory(count=N_AIRCRAFT, clock="realtime", sp_timeout=0.0,
                      initial_pos=np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [100.0, 100.0]]))
    n_params = len(sim.core.fleet.params.table)
    assert n_params >= 17  # the param_read indices above are drawn from 0..16
    sysids = [int(s) for s in sim.core.fleet.ident.sysid]
    corpus = Corpus(20260101, sysids)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    port_index = {p: k for k, p in enumerate(sim.ports)}
    reply_parser = Parser()
    replies: Counter = Counter()
    before = [sim.endpoint_stats(k) for k in range(N_AIRCRAFT)]
    base_in = sim.datagrams_in
    frame0 = sim.core.frame
    # the fuzz socket first announces itself, so replies and telemetry come back to it
    for k in range(N_AIRCRAFT):
        d = corpus.heartbeat()
        corpus.expect[k]["ok"] += 1
        corpus.expect[k]["datagrams"] += 1
        corpus.expect[k]["bytes_in"] += len(d)
        sock.sendto(d, ("127.0.0.1", sim.ports[k]))
    sent = N_AIRCRAFT
    targets = corpus.rng.integers(0, N_AIRCRAFT, N_DATAGRAMS)
    for start in range(0, N_DATAGRAMS, BURST):
        # flow control: wait until the sim has read everything sent so far (no kernel drops)
        deadline = time.monotonic() + 10
        while sim.datagrams_in - base_in < sent:
            _drain(sock, reply_parser, replies, port_index)
            assert time.monotonic() < deadline, f"sim read {sim.datagrams_in - base_in} of {sent} datagrams"
            time.sleep(0.002)
        for k in targets[start:start + BURST].tolist():
            while True:
                try:
                    sock.sendto(corpus.datagram(k), ("127.0.0.1", sim.ports[k]))
                    break
                except BlockingIOError:  # our send buffer is full: let it drain
                    select.select([], [sock], [], 0.05)
            sent += 1
        _drain(sock, reply_parser, replies, port_index)
    deadline = time.monotonic() + 120  # (generous: a loaded machine; the loop ends when every datagram is in)
    while sim.datagrams_in - base_in < sent and time.monotonic() < deadline:
        _drain(sock, reply_parser, replies, port_index)
        time.sleep(0.005)
    assert sim.datagrams_in - base_in == sent
    # every kind was exercised
    assert sent >= N_DATAGRAMS and len(corpus.kinds) == 16, corpus.kinds

    # exact accounting per endpoint
    for k in range(N_AIRCRAFT):
        now = sim.endpoint_stats(k)
        delta = {key: now[key] - before[k].get(key, 0) for key in now}
        e = corpus.expect[k]
        for key in ("ok", "bad_crc", "truncated", "unknown_msgid", "garbage_bytes", "wrong_target", "bytes_in"):
            assert delta[key] == e[key], (k, key, delta[key], e[key], dict(e))
        assert delta["bad_signature"] == delta["unsigned_rejected"] == delta["decode_failed"] == 0
        assert delta["accepted_setpoints"] == corpus.setpoints[k]
        assert delta["rejected_setpoints"] == 0
    bad = sum(e["bad_crc"] + e["truncated"] + e["unknown_msgid"] for e in corpus.expect)
    bad_datagrams = sum(corpus.kinds[x] for x in corpus.kinds if not x.startswith("valid") and x not in
                        ("v1", "signed", "oversized_frame", "wrong_target"))
    assert bad > 40_000 and bad_datagrams > 50_000

    # valid traffic during the storm was answered: one PARAM_VALUE per PARAM_REQUEST_READ
    deadline = time.monotonic() + 60  # (generous: a loaded machine; the loop ends when every reply is in)
    while replies != corpus.param_requests and time.monotonic() < deadline:
        _drain(sock, reply_parser, replies, port_index)
        time.sleep(0.02)
    assert replies == corpus.param_requests
    sock.close()

    # the sim is alive and stepping; a fresh client is served
    assert any(t.name == "vehicle-sim" and t.is_alive() for t in threading.enumerate())
    f1 = sim.core.frame
    assert f1 > frame0
    gcs = connect(sim.ports[0])
    try:
        wait_msg(gcs, "HEARTBEAT", timeout=30)
        wait_msg(gcs, "HEARTBEAT", timeout=30)
        gcs.mav.param_request_read_send(gcs.target_system, 1, b"AIRSPEED_MAX", -1)
        pv = wait_msg(gcs, "PARAM_VALUE", timeout=30)
        assert pv.param_id == "AIRSPEED_MAX"
        gcs.mav.command_long_send(gcs.target_system, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                  mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ack = wait_msg(gcs, "COMMAND_ACK", timeout=30, cond=lambda a: a.command == mav.MAV_CMD_REQUEST_MESSAGE)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()
    assert sim.core.frame > f1
