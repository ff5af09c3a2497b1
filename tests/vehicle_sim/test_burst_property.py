"""Property: no datagram sequence ends the simulator or stalls its clock (issue 17, item 0).

A real :class:`VehicleSim` (two aircraft, the lockstep clock of ``fwswarm vehicles --count 2``) on loopback
UDP. Each hypothesis example opens several *new* peer sockets at once and sends a random sequence of
datagrams from them to both endpoints as fast as the kernel takes them (so they arrive in the same poll):
random bytes, valid frames (HEARTBEAT, SET_POSITION_TARGET_LOCAL_NED with NaN / 1e9 / ordinary values,
COMMAND_LONG of random commands and parameters, SET_MODE, PARAM_SET) as they are, with 1-4 bytes changed,
or truncated. Afterwards every endpoint answers a fresh peer's HEARTBEAT (in milliseconds; the test allows 10 s for
a loaded machine), the simulated clock has advanced, the sim thread is alive and no datagram's handling raised
(``input_errors`` 0).

The failure this holds: a new peer's HEARTBEAT grew the peer table while :meth:`VehicleSim._pump` still
indexed the array it took before the loop; the setpoint that followed in the same burst raised
``IndexError`` and the simulator died.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from vehicle_sim.config import SimConfig
from vehicle_sim.server import VehicleSim
from vehicle_sim.testing import body_rate_setpoint

ANSWER_WITHIN = 10.0
"""Wall seconds an endpoint may take to answer a new peer's HEARTBEAT after a burst (it takes milliseconds on an
idle machine; the failure this catches is a dead or stalled simulator, which never answers: generous, as for the
clock; it was 1 s, then 3 s)."""
CLOCK_DEADLINE = 10.0
"""Generous wall-clock deadline (s) for the simulated clock to advance after a burst (loaded machine)."""

_ODD = [math.nan, math.inf, -math.inf, 1e9, -1e9, 0.0, 0.6, -3.0]


@pytest.fixture(scope="module")
def sim() -> Iterator[tuple[VehicleSim, threading.Thread]]:
    """``fwswarm vehicles --count 2`` in-process: lockstep clock, free ports, a quick controller timeout."""
    s = VehicleSim(SimConfig(count=2, base_port=0, lockstep_timeout=0.1))
    s.open()
    th = s.start_background()
    yield s, th
    s.stop()
    th.join(timeout=10)
    s.close()
    assert not th.is_alive()


def _frame(draw: st.DrawFn, enc: Encoder) -> bytes:
    kind = draw(st.sampled_from(["heartbeat", "setpoint", "command", "set_mode", "param_set"]))
    target = draw(st.sampled_from([0, 1, 2, 7]))
    if kind == "heartbeat":
        msg = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    elif kind == "setpoint":
        tb = draw(st.integers(0, 2**32 - 1))
        v, r = draw(st.sampled_from(_ODD)), draw(st.sampled_from(_ODD))
        msg = body_rate_setpoint(tb, v, r, target_system=target)
    elif kind == "command":
        cmd = draw(st.sampled_from([176, 178, 400, 192, 11, 512, 511, 246, 20, 21, 300, 42, 0, 65535]))
        ps = [draw(st.sampled_from(_ODD + [1.0, 12.0, 15.0, 2.0, 21196.0])) for _ in range(7)]
        msg = mav.MAVLink_command_long_message(target, 1, cmd, draw(st.integers(0, 255)), *ps)
    elif kind == "set_mode":
        msg = mav.MAVLink_set_mode_message(target, draw(st.integers(0, 255)), draw(st.integers(0, 2**32 - 1)))
    else:
        name = draw(st.sampled_from([b"AIRSPEED_MIN", b"AIRSPEED_MAX", b"WP_LOITER_RAD", b"NOPE", b""]))
        msg = mav.MAVLink_param_set_message(target, 1, name, draw(st.sampled_from(_ODD)), 9)
    return bytes(enc.encode(msg))


@st.composite
def datagram(draw: st.DrawFn, enc: Encoder) -> bytes:
    how = draw(st.sampled_from(["random", "valid", "changed", "truncated", "two"]))
    if how == "random":
        return draw(st.binary(min_size=1, max_size=300))
    f = _frame(draw, enc)
    if how == "valid":
        return f
    if how == "two":
        return f + _frame(draw, enc)
    if how == "truncated":
        return f[: draw(st.integers(1, len(f) - 1))]
    b = bytearray(f)
    for _ in range(draw(st.integers(1, 4))):
        b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
    return bytes(b)


@st.composite
def burst(draw: st.DrawFn) -> list[tuple[int, int, bytes]]:
    """``(peer, aircraft, datagram)`` triples from 2-6 new peers, each peer with its own MAVLink source."""
    peers = draw(st.integers(2, 6))
    encs = [Encoder(250 - k, 190) for k in range(peers)]
    out = []
    for _ in range(draw(st.integers(1, 120))):
        k = draw(st.integers(0, peers - 1))
        out.append((k, draw(st.integers(0, 1)), draw(datagram(encs[k]))))
    # the sequence of the reported failure: a new peer's HEARTBEAT, then its valid setpoint, same burst
    if draw(st.booleans()):
        k = draw(st.integers(0, peers - 1))
        out.insert(0, (k, 0, bytes(encs[k].encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))))
        out.insert(1, (k, 0, bytes(encs[k].encode(body_rate_setpoint(0, 0.6, 0.0, target_system=1)))))
    return out


def _heartbeat_answered(port: int, within: float) -> bool:
    """A new peer sends one HEARTBEAT; True if a HEARTBEAT comes back within ``within`` s."""
    enc = Encoder(201, 190)
    parser = Parser()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(enc.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), ("127.0.0.1", port))
        end = time.monotonic() + within
        while (left := end - time.monotonic()) > 0:
            s.settimeout(left)
            try:
                data, _ = s.recvfrom(65535)
            except TimeoutError:
                return False
            if any(m.get_type() == "HEARTBEAT" for m in parser.feed(data)):
                return True
    return False


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow, HealthCheck.data_too_large])
@given(seq=burst())
def test_no_datagram_sequence_ends_the_sim_or_stalls_its_clock(sim: tuple[VehicleSim, threading.Thread],
                                                                seq: list[tuple[int, int, bytes]]):
    sim, th = sim
    assert th.is_alive(), "the simulator thread is not running"
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(1 + max(k for k, _, _ in seq))]
    try:
        frame0 = sim.core.frame
        for k, i, data in seq:
            socks[k].sendto(data, ("127.0.0.1", sim.ports[i]))
        for port in sim.ports:
            assert _heartbeat_answered(port, ANSWER_WITHIN), f"port {port} did not answer a HEARTBEAT"
        end = time.monotonic() + CLOCK_DEADLINE
        while sim.core.frame == frame0 and time.monotonic() < end:
            time.sleep(0.01)
        assert sim.core.frame > frame0, "the simulated clock stood still"
        assert sim.input_errors == 0, "handling a datagram raised (see the log)"
        assert th.is_alive(), "the simulator thread ended"
    finally:
        for s in socks:
            s.close()
