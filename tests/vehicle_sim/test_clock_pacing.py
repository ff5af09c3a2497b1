"""The simulator's clock as a user meets it (issue 8): paced to real time while nobody holds the
lockstep clock, rejected setpoints never make a controller, a flood delays no ground station, and
an idle ``fwswarm vehicles`` process uses a few percent of a core. Real UDP on loopback."""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from protocol.codec import Encoder
from vehicle_sim.server import _PACE_MAX_LAG
from vehicle_sim.testing import EchoController, connect, wait_msg

mav = mavutil.mavlink


def _running(sim, frames: int = 3) -> None:
    """Wait until the simulator has stepped ``frames`` frames (the first one loads the compiled kernels)."""
    deadline = time.monotonic() + 30
    while sim.core.frame < frames and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sim.core.frame >= frames


def _advance(sim, wall_s: float) -> tuple[float, float]:
    """Sim seconds and wall seconds elapsed over about ``wall_s`` of wall time."""
    t0, w0 = sim.core.fleet.t, time.monotonic()
    time.sleep(wall_s)
    return sim.core.fleet.t - t0, time.monotonic() - w0


def test_lockstep_with_only_a_gcs_paces_to_real_time(sim_factory):
    sim = sim_factory(clock="lockstep", count=3)
    gcs = connect(sim.ports[0])
    _running(sim)
    ran, wall = _advance(sim, 1.5)
    # not the 44x of a free-running clock; never ahead of the wall clock by more than one frame plus
    # the lag a paced clock may catch up (server._PACE_MAX_LAG)
    assert 0.5 * wall < ran <= wall + _PACE_MAX_LAG + 0.1 + 1e-9
    assert sim.clock.controller_keys() == []
    gcs.close()


def test_lockstep_speedup_paces_to_real_time_times_speedup(sim_factory):
    sim = sim_factory(clock="lockstep", speedup=8.0)
    _running(sim)
    ran, wall = _advance(sim, 1.0)
    assert 0.5 * 8 * wall < ran <= 8 * (wall + _PACE_MAX_LAG) + 0.1 + 1e-9


def _rejected_setpoints(gcs, sim) -> None:
    """Send aircraft 0 every kind of setpoint the autopilot must reject, echoing the current frame."""
    ms = sim.core.time_boot_ms
    nan = float("nan")
    gcs.mav.set_position_target_local_ned_send(ms, 1, 1, mav.MAV_FRAME_BODY_NED, 1479,
                                               0, 0, 0, nan, 0, 0, 0, 0, 0, 0, 0)  # NaN speed
    gcs.mav.set_position_target_local_ned_send(ms, 1, 1, mav.MAV_FRAME_LOCAL_OFFSET_NED, 1479,
                                               0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)  # wrong frame
    gcs.mav.set_position_target_local_ned_send(ms, 1, 1, mav.MAV_FRAME_BODY_NED, 0,
                                               0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)  # wrong mask
    gcs.mav.set_position_target_local_ned_send(ms, 1, 1, mav.MAV_FRAME_BODY_NED, 1479,
                                               0, 0, 0, 50.0, 0, 0, 0, 0, 0, 0, 0)  # speed out of range
    gcs.mav.command_int_send(1, 1, 0, mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 99, 0.5, 0, 0, 0, 0, 0)  # bad type


def test_rejected_setpoints_do_not_hold_the_clock(sim_factory):
    sim = sim_factory(clock="lockstep", lockstep_timeout=1.0)
    gcs = connect(sim.ports[0])
    _running(sim)
    rejected0 = int(sim.core.fleet.counters["rejected_setpoints"][0])
    t0, w0 = sim.core.fleet.t, time.monotonic()
    for _ in range(6):  # one burst of bad setpoints every 0.25 s for 1.5 s
        _rejected_setpoints(gcs, sim)
        ack = wait_msg(gcs, "COMMAND_ACK", cond=lambda a: a.command == mav.MAV_CMD_GUIDED_CHANGE_SPEED)
        assert ack.result == mav.MAV_RESULT_DENIED
        time.sleep(0.25)
    ran, wall = sim.core.fleet.t - t0, time.monotonic() - w0
    assert int(sim.core.fleet.counters["rejected_setpoints"][0]) > rejected0  # they reached the autopilot
    assert sim.clock.controller_keys() == [] and sim.clock.silenced == 0
    assert ran > 0.5 * wall  # no 1 s stall per bad setpoint (0.24x real time before the fix)

    # not in GUIDED: a setpoint that would be valid there is ignored, and does not hold either
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12,
                              0, 0, 0, 0, 0)
    assert wait_msg(gcs, "COMMAND_ACK", cond=lambda a: a.command == mav.MAV_CMD_DO_SET_MODE).result == 0
    gcs.mav.set_position_target_local_ned_send(sim.core.time_boot_ms, 1, 1, mav.MAV_FRAME_BODY_NED, 1479,
                                                0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 30  # until the autopilot has handled (and ignored) it
    while int(sim.core.fleet.counters["setpoints_not_guided"][0]) < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert int(sim.core.fleet.counters["setpoints_not_guided"][0]) >= 1
    assert sim.clock.controller_keys() == []

    # control: back in GUIDED the same setpoint is accepted and its sender becomes a controller
    gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15,
                              0, 0, 0, 0, 0)
    wait_msg(gcs, "COMMAND_ACK", cond=lambda a: a.command == mav.MAV_CMD_DO_SET_MODE)
    gcs.mav.set_position_target_local_ned_send(sim.core.time_boot_ms, 1, 1, mav.MAV_FRAME_BODY_NED, 1479,
                                               0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 30
    while not sim.clock.controller_keys() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(sim.clock.controller_keys()) == 1
    gcs.close()


def _flood(port: int, n: int = 20000) -> None:
    """``n`` malformed datagrams (MAVLink 2 magic, garbage after it) to 127.0.0.1:port."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk = bytes([0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + os.urandom(40)
    for _ in range(n):
        try:
            s.sendto(junk, ("127.0.0.1", port))
        except BlockingIOError:  # pragma: no cover - the local send buffer is full
            time.sleep(0.001)
    s.close()


def _burst_from_new_peers(port: int, n: int = 20000, peers: int = 24, seed: int = 17) -> None:
    """``n`` datagrams to 127.0.0.1:``port`` from ``peers`` new peers at once, after issue 17 item 0 (the burst that
    killed the simulator): first 300 malformed ones (the endpoint is drained in bursts from then on), then from each
    peer a HEARTBEAT and right after it a setpoint with a NaN speed (a new peer's row and its setpoint in one batch;
    more peers than the peer table's first 16 rows, so that it grows meanwhile: the IndexError), then 40 % random
    bytes and 60 % a HEARTBEAT, a NaN / 1e9 setpoint or a COMMAND_LONG, half of them with 1-4 bytes changed, a fifth
    truncated."""
    import random

    from pymavlink.dialects.v20 import common as v20

    from vehicle_sim.testing import body_rate_setpoint

    rng = random.Random(seed)
    encs = [Encoder(230 - k, 190) for k in range(peers)]
    junk = bytes([0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + os.urandom(40)
    nan = float("nan")
    items: list[tuple[int, bytes]] = [(0, junk)] * 300
    for k, enc in enumerate(encs):
        items.append((k, bytes(enc.encode(v20.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))))
        items.append((k, bytes(enc.encode(body_rate_setpoint(0, nan, 0.0, target_system=1)))))
    while len(items) < n:
        k = rng.randrange(peers)
        if rng.random() < 0.4:
            items.append((k, rng.randbytes(rng.randint(1, 80))))
            continue
        kind = rng.randrange(3)
        if kind == 0:
            msg = v20.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        elif kind == 1:
            msg = body_rate_setpoint(rng.randrange(2**32), nan, 1e9, target_system=rng.choice([0, 1, 2]))
        else:
            msg = v20.MAVLink_command_long_message(1, 1, rng.choice([176, 400, 11, 246]), 0,
                                                   *[rng.uniform(-1e9, 1e9) for _ in range(7)])
        b = bytearray(encs[k].encode(msg))
        if rng.random() < 0.5:
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        if rng.random() < 0.2:
            b = b[: rng.randint(1, len(b) - 1)]
        items.append((k, bytes(b)))
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(peers)]
    for k, data in items:
        try:
            socks[k].sendto(data, ("127.0.0.1", port))
        except BlockingIOError:  # pragma: no cover - the local send buffer is full
            time.sleep(0.001)
    for sock in socks:
        sock.close()


def _answer_time(port: int, timeout: float = 30.0, every: float = 0.1,
                 sock: socket.socket | None = None) -> float:
    """Wall seconds from a new ground station's first HEARTBEAT to the first datagram back (``sock``: the station's
    bound socket, else a new one).

    The station repeats its HEARTBEAT every ``every`` s: right after a burst the kernel's receive
    buffer of the port may still be full and drop it, which no simulator can prevent."""
    s = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if sock is None:
        s.bind(("127.0.0.1", 0))
    hb = Encoder(254, 190).encode(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID,
                                                                0, 0, 0, 4))
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < timeout:
            s.sendto(hb, ("127.0.0.1", port))
            r, _, _ = select.select([s], [], [], every)
            if r:
                return time.monotonic() - t0
        raise TimeoutError(f"no answer from 127.0.0.1:{port} within {timeout} s")
    finally:
        s.close()


def _sched(tid: int) -> tuple[float, float]:
    """(seconds on a CPU, seconds runnable but waiting for one) of thread ``tid`` of this process so far."""
    run, wait = Path(f"/proc/self/task/{tid}/schedstat").read_text().split()[:2]
    return int(run) / 1e9, int(wait) / 1e9


ANSWER_DEADLINE = 30.0
"""Wall s within which a new station must be answered after the flood (0.1-0.6 s measured, idle or beside other
work): only a dead or stalled simulator misses it."""
ANSWER_CPU = 1.5
"""The simulator's own CPU seconds from the flood's start to its answer: reading and rejecting what the flood put
in its socket (0.26-0.47 s measured beside other work); a simulator that spins instead of reading exceeds it on any
machine."""
ANSWER_IDLE = 1.0
"""Seconds in that time when the simulator neither ran nor waited for a CPU (measured: 0.00-0.04 s, the station's
HEARTBEAT dropped by the full socket buffer and sent again): the time it stalled (slept, waited) while the flood's
datagrams and the station's HEARTBEAT waited for it. A loaded machine only adds time waiting for a CPU, which the
kernel counts apart (``/proc/self/task/TID/schedstat``)."""


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("clock, held, flood", [("lockstep", False, "junk"), ("lockstep", True, "junk"),
                                                ("realtime", False, "junk"), ("lockstep", False, "new-peers")],
                         ids=["lockstep-paced", "lockstep-held-by-controller", "realtime", "new-peers-burst"])
def test_gcs_is_answered_quickly_after_a_flood(sim_factory, clock, held, flood):
    """After 20 000 malformed datagrams (:func:`_flood`; or issue 17's burst from 24 new peers,
    :func:`_burst_from_new_peers`) the endpoint answers a new ground station, no datagram's handling raised, and its
    clock runs on.

    "Quickly" is measured in what the simulator did, not in wall time alone (a wall-time bound failed beside other
    work: 3.36 s against 2.68 s; there the simulator waited for a CPU): between the flood's start (the burst's end:
    its valid frames cost the simulator as they come) and its answer the simulator spent at most :data:`ANSWER_CPU`
    of CPU and at most :data:`ANSWER_IDLE` neither running nor waiting for a CPU, and answered within the generous
    :data:`ANSWER_DEADLINE` (held by a controller: only the deadline). A 2 s sleep in its receive loop or 2 s of
    spinning in it fail the paced and real-time cases, a receive loop that dies every case, issue 17's bug (the peer
    table's array taken before the loop) the burst (checked by mutation)."""
    sim = sim_factory(clock=clock, count=2, lockstep_timeout=1.0)
    _running(sim)  # a burst into a running simulator (not into one still loading its kernels)
    (th,) = [t for t in threading.enumerate() if t.name == "vehicle-sim"]
    assert th.native_id is not None
    ctl = EchoController(sim.ports).start() if held else None
    try:
        if held:
            deadline = time.monotonic() + 30
            while sim.clock.controlled() < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
            assert sim.clock.controlled() == 2
        _answer_time(sim.ports[0], timeout=ANSWER_DEADLINE)  # a first station: whatever its answer loads, before
        station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        station.bind(("127.0.0.1", 0))
        addr = station.getsockname()
        ep = sim._eps[0]
        send_to = ep.send_to
        answered: list[tuple[float, float, float]] = []  # (wall, CPU s, CPU-wait s) at the simulator's answer

        def spy(data: bytes, to: tuple[str, int]) -> bool:
            if not answered and tuple(to) == addr:
                answered.append((time.monotonic(), *_sched(th.native_id)))
            return send_to(data, to)

        ep.send_to = spy  # type: ignore[method-assign]
        try:
            t0 = time.monotonic()
            run0, wait0 = _sched(th.native_id)
            (_flood if flood == "junk" else _burst_from_new_peers)(sim.ports[0])
            sending = time.monotonic() - t0
            assert th.is_alive(), "the simulator's thread ended (its log says why)"
            if flood != "junk":
                t0 = time.monotonic()
                run0, wait0 = _sched(th.native_id)
            dt = _answer_time(sim.ports[0], timeout=ANSWER_DEADLINE, sock=station)
        finally:
            del ep.send_to
        assert answered, "the station got a datagram the simulator did not send it"
        wall, run1, wait1 = answered[0]
        cpu, waited = run1 - run0, wait1 - wait0
        idle = (wall - t0) - cpu - waited
        what = (f"answered {dt:.2f} s after the flood ({sending:.2f} s to send); the simulator ran {cpu:.3f} s, "
                f"waited for a CPU {waited:.3f} s, neither {idle:.3f} s")
        if not held:  # (held: the simulator free-runs on the answers of a controller, a thread of this process: its
            # CPU is then its speed, and its waits for that thread are the machine's scheduling)
            assert cpu < ANSWER_CPU and idle < ANSWER_IDLE, what
        assert sim.datagrams_in > 1000  # the flood reached the simulator (the kernel may drop some)
        assert sim.input_errors == 0
        frame = sim.core.frame  # and its clock runs on
        deadline = time.monotonic() + ANSWER_DEADLINE
        while sim.core.frame < frame + 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sim.core.frame >= frame + 3, what
    finally:
        if ctl is not None:
            ctl.stop()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_idle_simulator_uses_a_few_percent_of_a_core():
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "vehicles", "--count", "9", "--base-port", "0"],
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline() if proc.stderr else ""
        assert "9 aircraft" in line and "lockstep" in line and "udpout:127.0.0.1:" in line
        port = int(line.rsplit(":", 1)[1])
        gcs = connect(port)  # one ground station attached, nobody controlling
        c0, w0 = _cpu_seconds(proc.pid), time.monotonic()
        t_end = w0 + 3.0
        while time.monotonic() < t_end:
            gcs.recv_match(blocking=True, timeout=0.2)
        share = (_cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
        gcs.close()
        assert share < 0.15, f"idle simulator used {100 * share:.0f} % of a core"
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


def test_clock_rule_only_an_accepted_setpoint_makes_a_controller() -> None:
    from vehicle_sim.clock import LockstepClock

    clk = LockstepClock(1.0)
    clk.begin_frame(0, 0, 10.0)
    assert not clk.note_fields(0, "gcs", True, 0, accepted=False)  # rejected: no controller
    assert clk.controller_keys() == [] and not clk.holding()
    assert clk.note_fields(0, "ctl", True, 0, accepted=True)
    clk.begin_frame(1, 100, 10.1)
    assert not clk.ready() and clk.holding()
    # once a controller, its echo answers even when the autopilot ignores it (e.g. a broken-down aircraft)
    assert clk.note_fields(0, "ctl", True, 100, accepted=False) and clk.ready()


def test_a_held_frame_0_is_sent_again_so_one_lost_datagram_does_not_hold_the_start(sim_factory):
    """Real time, waiting for a controller: frame 0 is held, and sent to every peer again every 0.5 s wall (a
    controller whose copy was lost gets another one); once the controller answers it, the clock runs."""
    sim = sim_factory(clock="realtime", wait_controllers=1, start_timeout=30.0)
    gcs = connect(sim.ports[0])
    seen = []  # wall times of the frame-0 LOCAL_POSITION_NED copies
    deadline = time.monotonic() + 10
    while len(seen) < 3 and time.monotonic() < deadline:  # the first copies go unanswered: "lost"
        msg = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
        if msg is not None and msg.time_boot_ms == 0:
            seen.append(time.monotonic())
    assert len(seen) == 3 and sim.core.frame == 0, seen
    # a copy every 0.5 s, not a flood (the mean gap: one copy read late on a loaded machine shortens one gap)
    assert 0.2 < (seen[-1] - seen[0]) / (len(seen) - 1) < 2.0, seen
    ctl = EchoController([sim.ports[0]]).start()  # a controller answers frame 0: the start is no longer held
    try:
        _running(sim, 3)
    finally:
        ctl.stop()
        gcs.close()
