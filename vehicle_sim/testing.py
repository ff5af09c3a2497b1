"""Test helpers: a trivial lockstep controller and a background simulator.

:class:`EchoController` answers every telemetry frame of the aircraft it controls with a
SET_POSITION_TARGET_LOCAL_NED that echoes the frame's ``time_boot_ms`` -- exactly what a lockstep
controller must do to advance the clock (see :mod:`vehicle_sim.clock`). It runs in a daemon
thread on one UDP socket, and can record every datagram it receives (determinism tests).

Example::

    sim = VehicleSim(SimConfig(count=4, base_port=0, wait_controllers=4))
    sim.open()
    with EchoController(sim.ports) as ctl:
        sim.run_for(frames=50)
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mav

from protocol.codec import Encoder, Parser
from protocol.signing import SigningConfig

__all__ = ["EchoController", "body_rate_setpoint", "velocity_setpoint", "connect", "wait_msg"]

Policy = Callable[[int, int], Any]


def body_rate_setpoint(time_boot_ms: int, speed: float, yaw_rate: float, target_system: int = 0) -> Any:
    """SET_POSITION_TARGET_LOCAL_NED: forward speed (m/s) + yaw rate (rad/s, NED, clockwise positive),
    MAV_FRAME_BODY_NED, type_mask 1479."""
    return mav.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, target_system, 1, mav.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, speed, 0, 0, 0, 0, 0, 0, yaw_rate)


def velocity_setpoint(time_boot_ms: int, vn: float, ve: float, target_system: int = 0) -> Any:
    """SET_POSITION_TARGET_LOCAL_NED: NED horizontal velocity (m/s), MAV_FRAME_LOCAL_NED, type_mask 3527."""
    return mav.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, target_system, 1, mav.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0)


class EchoController:
    """Answers every frame of every aircraft in ``ports`` (background thread).

    Args:
        ports: UDP ports of the aircraft to control (index in this list = aircraft key in callbacks).
        host: their host.
        policy: ``policy(k, time_boot_ms) -> message`` (must carry ``time_boot_ms`` or be a setpoint);
            default: forward speed 0.6 m/s, zero yaw rate.
        system_id: our MAVLink system id.
        signing: sign our messages with this config.
        record: keep every datagram received, per aircraft, in :attr:`received`.
        until_ms: answer only frames up to this simulated time (ms; None: every frame), then fall silent while
            still sending HEARTBEATs -- a silence at a fixed frame however fast the simulator runs.
    """

    def __init__(self, ports: Sequence[int], host: str = "127.0.0.1", policy: Policy | None = None,
                 system_id: int = 250, signing: SigningConfig | None = None, record: bool = False,
                 until_ms: int | None = None) -> None:
        self.addrs = [(host, int(p)) for p in ports]
        self._index = {a: k for k, a in enumerate(self.addrs)}
        self.policy: Policy = policy or (lambda k, ms: body_rate_setpoint(ms, 0.6, 0.0))
        self._enc = Encoder(system_id, 191, signing)
        self._parsers = [Parser(signing) for _ in ports]
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, 0))
        self._sock.setblocking(False)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.last_ms = [-1] * len(ports)
        self.received: list[list[bytes]] = [[] for _ in ports]
        self.messages: list[list[Any]] = [[] for _ in ports]
        self.record = record
        self.until_ms = until_ms
        self.answers = 0

    def start(self) -> EchoController:
        """Send a HEARTBEAT to every aircraft and start answering in a daemon thread."""
        self._heartbeat()
        self._thread = threading.Thread(target=self._loop, name="echo-controller", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._sock.close()

    def __enter__(self) -> EchoController:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _heartbeat(self) -> None:
        hb = self._enc.encode(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER,
                                                            mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        for a in self.addrs:
            self._sock.sendto(hb, a)

    def _loop(self) -> None:
        last_hb = time.monotonic()
        while not self._stop.is_set():
            if time.monotonic() - last_hb > 1.0:
                self._heartbeat()
                last_hb = time.monotonic()
            r, _, _ = select.select([self._sock], [], [], 0.05)
            if not r:
                continue
            while True:
                try:
                    data, addr = self._sock.recvfrom(65535)
                except (BlockingIOError, OSError):
                    break
                k = self._index.get(addr[:2])
                if k is None:
                    continue
                if self.record:
                    self.received[k].append(data)
                for m in self._parsers[k].feed(data):
                    if self.record:
                        self.messages[k].append(m)
                    tb = getattr(m, "time_boot_ms", None)
                    if tb is not None and tb > self.last_ms[k] and (self.until_ms is None or tb <= self.until_ms):
                        self.last_ms[k] = tb
                        self._sock.sendto(self._enc.encode(self.policy(k, tb)), self.addrs[k])
                        self.answers += 1


def connect(port: int, timeout: float = 30.0, **kw: Any) -> Any:
    """pymavlink ``udpout`` client (sysid 255) that has announced itself and seen a vehicle HEARTBEAT.

    Args:
        port: the aircraft's UDP port on 127.0.0.1.
        timeout: wall seconds to wait for the HEARTBEAT (generous: a loaded machine; it takes milliseconds).
        **kw: passed to ``mavutil.mavlink_connection``.

    Raises:
        TimeoutError: no HEARTBEAT within ``timeout`` s.
    """
    from pymavlink import mavutil  # imported lazily: mavutil has import-time side effects

    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, **kw)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None:
            m.target_system = hb.get_srcSystem()
            m.target_component = hb.get_srcComponent()
            return m
    raise TimeoutError(f"no HEARTBEAT from 127.0.0.1:{port}")


def wait_msg(m: Any, mtype: str, timeout: float = 30.0, cond: Callable[[Any], bool] | None = None) -> Any:
    """Wait for a message of ``mtype`` satisfying ``cond`` on a pymavlink connection (``timeout``: wall s, generous
    for a loaded machine; the wait ends with the message).

    Raises:
        TimeoutError: nothing matching within ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.2)
        if msg is not None and (cond is None or cond(msg)):
            return msg
    raise TimeoutError(f"no {mtype} within {timeout} s")
