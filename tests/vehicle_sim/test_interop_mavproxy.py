"""Interop: a real MAVProxy 1.8.x process (subprocess, stdin/stdout pipes) against the simulated autopilots.

MAVProxy connects with ``--master=udpout:`` (it sends first; the sim learns the peer), detects the
vehicle, uses the plane mode map (custom mode 15 = GUIDED only on fixed wings), fetches the
parameters (MAVLink FTP is NAKed, so it falls back to PARAM_REQUEST_LIST), and then executes typed
commands: ``mode FBWA`` (DO_SET_MODE), ``param set`` (PARAM_SET) and ``status`` (last received
message). ``--non-interactive`` makes MAVProxy ignore stdin, so the command part runs it interactively
with piped stdin (``input()`` reads the pipe). Every wait is bounded; the process group is killed at the
end whatever happens.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from protocol import frames

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
# Deadlines (wall s) for what depends on the simulator's clock or on MAVProxy's start, generous so that a loaded
# machine passes: MAVProxy alone takes 10-20 s of wall time to start and fetch the parameters under a load
# average of 15 on 2 cores (measured); at speed-up 8 the steering below needs 8 s of wall time on an idle one.
LONG = 90.0


class MavProxy:
    """MAVProxy subprocess with a reader thread collecting stdout lines."""

    def __init__(self, port: int, state_dir: Path, interactive: bool) -> None:
        if not Path(MAVPROXY).exists():
            raise FileNotFoundError(f"mavproxy.py not found next to {sys.executable}")
        args = [sys.executable, "-u", MAVPROXY, f"--master=udpout:127.0.0.1:{port}", "--nowait",
                f"--state-basedir={state_dir}", "--source-system=255"]
        if not interactive:
            args.append("--non-interactive")
        env = dict(os.environ, PYTHONUNBUFFERED="1", TERM="dumb")
        env.pop("DISPLAY", None)
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=state_dir, env=env, start_new_session=True)
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.rstrip("\n"))
                self._cv.notify_all()

    def text(self) -> str:
        with self._cv:
            return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float, start: int = 0) -> re.Match[str]:
        """First match of ``pattern`` in the output lines from index ``start``; raise on timeout."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                for line in self.lines[start:]:
                    m = rx.search(line)
                    if m:
                        return m
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise AssertionError(f"MAVProxy printed no line matching {pattern!r} within {timeout} s; "
                                         f"output:\n" + "\n".join(self.lines[-60:]))
                self._cv.wait(min(left, 0.2))

    def mark(self) -> int:
        with self._cv:
            return len(self.lines)

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=3)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout=3)
        self._reader.join(timeout=2)


@pytest.fixture
def mavproxy(tmp_path: Path) -> Iterator[list[MavProxy]]:
    started: list[MavProxy] = []
    yield started
    for p in started:
        p.kill()


def _wait(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return cond()


def test_mavproxy_detects_plane_params_and_commands(sim_factory, mavproxy, tmp_path):
    sim = sim_factory(count=3, clock="realtime")
    n_params = len(sim.core.fleet.params.table)
    mp = MavProxy(sim.ports[1], tmp_path, interactive=True)
    mavproxy.append(mp)
    sysid = int(sim.core.fleet.ident.sysid[1])

    mp.wait_for(rf"Detected vehicle {sysid}:1 on link 0", LONG)
    mp.wait_for(rf"online system {sysid}", LONG)
    mp.wait_for(r"\bGUIDED\b", LONG)  # custom_mode 15 read with the plane map (it is AUTOTUNE for copters)
    m = mp.wait_for(r"Received (\d+) parameters", LONG)
    assert int(m.group(1)) == n_params
    assert (tmp_path / "mav.tlog").exists()  # logs went to --state-basedir

    # typed commands through stdin
    mark = mp.mark()
    mp.send("mode FBWA")
    assert _wait(lambda: int(sim.core.fleet.s.mode[1]) == 5, LONG), mp.text()
    mp.wait_for(r"\bFBWA\b", LONG, start=mark)
    assert int(sim.core.fleet.s.mode[0]) == 15 and int(sim.core.fleet.s.mode[2]) == 15  # only aircraft 1

    mp.send("param set ADSB_LIST_MAX 7")
    assert _wait(lambda: sim.core.fleet.params.get(1, "ADSB_LIST_MAX") == 7.0, LONG), mp.text()

    mark = mp.mark()
    mp.send("status GLOBAL_POSITION_INT")
    m = mp.wait_for(r"GLOBAL_POSITION_INT \{.*lat : (-?\d+), lon : (-?\d+)", LONG, start=mark)
    lat, lon = int(m.group(1)), int(m.group(2))
    east, north = frames.latlon_e7_to_enu(lat, lon, sim.config.origin)
    assert abs(east) < 200 and abs(north) < 200  # near the mission origin
    mark = mp.mark()
    mp.send("status HEARTBEAT")
    hb = mp.wait_for(r"HEARTBEAT \{type : (\d+), autopilot : (\d+), base_mode : (\d+), custom_mode : (\d+)", LONG,
                     start=mark)
    assert (int(hb.group(1)), int(hb.group(2)), int(hb.group(4))) == (1, 3, 5)  # FIXED_WING, ARDUPILOTMEGA, FBWA
    assert int(hb.group(3)) & 128  # armed
    assert sim.stats()["bad_crc"] == 0 and sim.stats()["truncated"] == 0
    mp.kill()


def test_mavproxy_non_interactive_sees_vehicle(sim_factory, mavproxy, tmp_path):
    """The documented unattended invocation (``--non-interactive``): detection, mode and parameters."""
    sim = sim_factory(count=1, clock="realtime")
    mp = MavProxy(sim.ports[0], tmp_path, interactive=False)
    mavproxy.append(mp)
    mp.wait_for(r"Detected vehicle 1:1 on link 0", LONG)
    mp.wait_for(r"online system 1", LONG)
    mp.wait_for(r"Mode GUIDED", LONG)
    m = mp.wait_for(r"Received (\d+) parameters", LONG)
    assert int(m.group(1)) == len(sim.core.fleet.params.table)
    out = mp.text()
    assert "fence breach" not in out.lower()  # SYS_STATUS reports the geofence healthy
    mp.kill()


def test_mavproxy_commands_steer_like_arduplane(sim_factory, mavproxy, tmp_path):
    """``guided LAT LON ALT``, ``setspeed``, ``rtl``, ``loiter`` and an AUTO mission from ``wp load``, typed
    into a real MAVProxy, steer the aircraft as ArduPlane would (speed-up 8, paper-scale airframe)."""
    import numpy as np

    sim = sim_factory(count=1, clock="realtime", speedup=8.0, sp_timeout=0.0, initial_pos=np.array([[0.0, 0.0]]),
                      initial_phi=np.array([0.0]), initial_v=np.array([0.6]))
    fl = sim.core.fleet
    mp = MavProxy(sim.ports[0], tmp_path, interactive=True)
    mavproxy.append(mp)
    mp.wait_for(r"Received (\d+) parameters", LONG)
    radius = fl.loiter_radius(0)

    lat, lon = frames.enu_to_latlon_e7(np.array([15.0, 10.0]), sim.config.origin)
    mp.send(f"guided {lat * 1e-7:.7f} {lon * 1e-7:.7f} 100")

    def loitering_at(x: float, y: float) -> bool:
        return abs(float(np.hypot(fl.s.pos[0, 0] - x, fl.s.pos[0, 1] - y)) - radius) < 0.1 * radius

    assert _wait(lambda: loitering_at(15.0, 10.0) and sim.core.fleet.t > 60.0, LONG), mp.text()
    rel = fl.s.pos[0] - np.array([15.0, 10.0])
    vel = fl.ground_velocity()[0]
    assert rel[0] * vel[1] - rel[1] * vel[0] < 0  # clockwise

    mp.send("setspeed 0.9")
    assert _wait(lambda: abs(float(fl.s.v[0]) - 0.9) < 1e-3, LONG), mp.text()

    mp.send("rtl")
    assert _wait(lambda: int(fl.s.mode[0]) == 11, LONG), mp.text()
    assert _wait(lambda: loitering_at(0.0, 0.0), LONG), mp.text()

    mp.send("loiter")
    assert _wait(lambda: int(fl.s.mode[0]) == 12, LONG), mp.text()

    # AUTO: two waypoints, flown in order, then RTL
    wps = [(0.0, 0.0), (-10.0, 0.0), (-10.0, -10.0)]
    lines = ["QGC WPL 110"]
    for k, (x, y) in enumerate(wps):
        la, lo = frames.enu_to_latlon_e7(np.array([x, y]), sim.config.origin)
        lines.append(f"{k}\t{int(k == 0)}\t3\t16\t0\t0\t0\t0\t{la * 1e-7:.7f}\t{lo * 1e-7:.7f}\t100\t1")
    (tmp_path / "two.txt").write_text("\n".join(lines) + "\n")
    mark = mp.mark()
    mp.send(f"wp load {tmp_path / 'two.txt'}")
    mp.wait_for(r"(?i)sent all|loaded \d+ waypoints|Sent waypoint", LONG, start=mark)
    assert _wait(lambda: len(sim.core.store.flown(0)) == 2, LONG), mp.text()
    mp.send("auto")
    assert _wait(lambda: int(sim.core.store.current[0]) >= 2, LONG), mp.text()
    assert _wait(lambda: int(fl.s.mode[0]) == 11, LONG), mp.text()  # mission complete -> RTL
    # MAVProxy prints the STATUSTEXTs some time after the aircraft switched: wait for them (looking at once
    # failed under load)
    mp.wait_for(r"Reached waypoint #1", LONG)
    mp.wait_for(r"Reached waypoint #2", LONG)
    assert mp.text().index("Reached waypoint #1") < mp.text().index("Reached waypoint #2")
    mp.kill()
