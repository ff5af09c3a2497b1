"""Packet loss per vehicle link, from MAVLink sequence gaps, measured by the ground station of real processes.

``fwswarm vehicles --udp-client-base U`` sends every aircraft's telemetry first to U + 10 i (SITL's udpclient
SERIAL0); ``fwswarm gcs --vehicles udpin:...`` listens there. For one victim aircraft a user-space relay sits
in between and drops a seeded share of the datagrams from the aircraft to the station (``tc netem`` is not
available here); it counts every MAVLink frame it forwards and drops. The station must report the loss on
that link -- and only there -- from the sequence numbers it sees, raise ``link_degraded`` for that aircraft
and put the link's packet counts into ``metrics.json``.

A second relay drops the same share on another aircraft's link to its group controller (SERIAL1): the
controller counts the gaps there and reports them in FWSWARM_GROUP_STATUS (``member_packets_lost``), which
the station puts into ``metrics.json``.

The run is in real time (x1): lockstep would wait for every lost position report. Real time is what makes the
test depend on the machine: a controller starved of CPU answers late and the formation (1.5 m apart) can
collide. So it flies at x1, not faster (at x2 the relays in this process, starved for 0.5 s of wall time, made
the victim silent; the flight, :data:`FLIGHT_S`, takes 30 s of wall time), the simulator waits up to 600 s for
the controllers to come up (their start-up took over 120 s under a load average of 20, with a cold numba cache),
and the run's wall limit is 900 s; the numbers the test checks are counts in simulated time, which do not depend
on the speed-up.
"""

from __future__ import annotations

import json
import random
import selectors
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from run_helpers import assert_nothing_left, events, free_base, stop

from gcs.report.outputs import load_trajectory
from protocol.tlog import iter_tlog_records

HERE = Path(__file__).parent
MINI = HERE / "mini.yaml"
N = 18
VICTIM = 7  # its link to the station loses packets
CTL_VICTIM = 12  # its link to its group controller (group 1) loses packets
DROP = 0.3
FLIGHT_S = 30.0
"""Seconds of formation flight (simulated = wall: x1): mini.yaml's t_end, 50 s, shortened (the suite's wall time;
measured at 30 s: 716-723 frames relayed from the victim, 216-221 of them dropped, 199 dropped on the controller
link, 70 position reports in the victim's last 5 s)."""
START_LIMIT = 600  # wall s: the simulator's wait for the controllers (--start-timeout), and for its port file
RUN_LIMIT = 900.0  # wall s for the ground station's run (FLIGHT_S at x1 after the bring-up; at x2 the relays
# in this process, starved for 0.5 s wall on a loaded machine, made the victim silent for the station's 1 s)


def _frames(data: bytes) -> int:
    """MAVLink 2 frames in a datagram (unsigned or signed)."""
    i = n = 0
    while i + 12 <= len(data) and data[i] == 0xFD:
        i += 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        n += 1
    return n


class _LossyRelay:
    """Relays UDP between an aircraft (which sends to ``port``) and the station's udpin port ``station``; drops
    ``drop`` of the aircraft's datagrams (seeded), never the station's."""

    def __init__(self, port: int, station: int, drop: float, seed: int) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", port))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.station = ("127.0.0.1", station)
        self.rng = random.Random(seed)
        self.drop = drop
        self.vehicle: Any = None
        self.sysid = -1  # the aircraft's system id (from its first frame)
        self.log: list[tuple[float, bool, int]] = []  # aircraft -> station datagrams: (unix s, dropped, frames)
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ)
        sel.register(self.back, selectors.EVENT_READ)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(0.05):
                    s = key.fileobj
                    assert isinstance(s, socket.socket)
                    data, addr = s.recvfrom(65536)
                    if s is self.back:  # station -> aircraft: untouched
                        if self.vehicle is not None:
                            self.front.sendto(data, self.vehicle)
                        continue
                    self.vehicle = addr
                    if self.sysid < 0 and len(data) > 5:
                        self.sysid = data[5]
                    drop = self.rng.random() < self.drop
                    self.log.append((time.time(), drop, _frames(data)))
                    if not drop:
                        self.back.sendto(data, self.station)
        finally:
            sel.close()

    def close(self) -> None:
        self._stop.set()
        self._th.join(5)
        self.front.close()
        self.back.close()


def test_the_station_measures_the_loss_of_one_lossy_vehicle_link(tmp_path: Path) -> None:
    out = tmp_path
    mission = out / "mini.yaml"  # the reduced mission, FLIGHT_S long
    mission.write_text(MINI.read_text(encoding="utf-8").replace("t_end: 50.0", f"t_end: {FLIGHT_S}"), encoding="utf-8")
    base = free_base(socket.SOCK_DGRAM, (0, 2), N)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # the station's port for the victim
        s.bind(("127.0.0.1", 0))
        station_port = s.getsockname()[1]
    ports = out / "vehicle-ports.json"
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "vehicles", "--mission", str(mission), "--rate", "20",
         "--base-port", "0", "--clock", "realtime", "--speedup", "1", "--duration", str(FLIGHT_S + 10),
         "--udp-client-base", str(base), "--wait-controllers", str(N), "--start-timeout", str(START_LIMIT),
         "--ports-file", str(ports), "--truth", str(out / "sim_truth.json")],
        stdout=subprocess.DEVNULL, stderr=open(out / "vehicles.log", "wb"), stdin=subprocess.DEVNULL,
        start_new_session=True)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # the controller's port for CTL_VICTIM
        s.bind(("127.0.0.1", 0))
        ctl_port = s.getsockname()[1]
    relay = _LossyRelay(base + 10 * VICTIM, station_port, DROP, seed=11)
    ctl_relay = _LossyRelay(base + 10 * CTL_VICTIM + 2, ctl_port, DROP, seed=12)
    try:
        deadline = time.monotonic() + START_LIMIT
        while not ports.exists():
            assert sim.poll() is None and time.monotonic() < deadline, (out / "vehicles.log").read_text()[-2000:]
            time.sleep(0.05)
        links = [f"udpin:127.0.0.1:{base + 10 * i if i != VICTIM else station_port}" for i in range(N)]
        ctl = [f"udpin:127.0.0.1:{base + 10 * i + 2 if i != CTL_VICTIM else ctl_port}" for i in range(N)]
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli.main", "gcs", str(mission), "--clock", "realtime", "--no-dashboard",
             "--no-figures", "--tlog", "all", "--out", str(out / "run"), "--vehicles", *links, "--controller-links",
             *ctl],
            capture_output=True, text=True, timeout=RUN_LIMIT, start_new_session=True)
    finally:
        relay.close()
        ctl_relay.close()
        stop(sim)
        assert_nothing_left(out)
    (out / "gcs.stderr").write_text(proc.stderr)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = out / "run"
    m = json.loads((run / "metrics.json").read_text())
    vl = m["vehicle_links"]
    # the relay dropped 30 % of the victim's datagrams. The station can see the drops between the first
    # HEARTBEAT it got from the victim (it counts from its identification) and the last frame it got; its
    # count must be those (give or take a datagram at either end, and what loopback itself lost)
    assert vl["vehicle_link_loss_worst_vehicle"] == VICTIM, vl
    got = [(t / 1e6, frame[9] | frame[8] << 8 | frame[7] << 16) for t, frame in
           iter_tlog_records(run / "tlog" / f"net-{VICTIM // 9:02d}.tlog")
           if frame[0] == 0xFD and frame[5] == relay.sysid and frame[6] == 1]
    t0 = next(t for t, msgid in got if msgid == 0)
    t1 = got[-1][0]
    seen = [(t, drop, k) for t, drop, k in relay.log if t0 < t < t1]
    dropped = sum(k for _, drop, k in seen if drop)
    sent = sum(k for _, _, k in seen)
    assert sent > 480 and dropped > 150, (sent, dropped)  # (> 16 frames a second, as > 800 in 50 s)
    lost = vl["vehicle_link_packets_lost"]
    assert abs(lost - dropped) <= 20 + 0.01 * vl["vehicle_link_packets_received"], (lost, dropped)
    assert abs(vl["vehicle_link_loss_worst"] - dropped / sent) < 0.02, (vl, dropped, sent)
    # one link, one aircraft: the event names it, and no other aircraft's link is said to be degraded
    ev = events(run)
    degraded = {e["who"] for e in ev if e["kind"] == "link_degraded"}
    assert degraded == {VICTIM}, [e for e in ev if e["kind"].startswith("link")]
    first = next(e for e in ev if e["kind"] == "link_degraded")
    tr = load_trajectory(run / "trajectory.npz")
    t_first = float(tr.t[0])  # the first frame the station recorded
    # (within two windows; links are not judged while their aircraft is lost, which a relay in this process
    # starved for a second of wall time on a loaded machine can make it for a while)
    silent = [(e["t"], e["kind"]) for e in ev if e["who"] == VICTIM and e["kind"] in ("vehicle_lost", "vehicle_back")]
    assert "packets lost in the last 2 s" in first["detail"], first
    assert first["t"] - t_first < 4.5 or (silent and silent[0][0] < first["t"]), (first, t_first, silent)
    n = int(first["detail"].split(" of ")[1].split()[0])
    # one aircraft's 2 s of simulated time: 40 position reports, 2 heartbeats, 2 TIMESYNC answers; in the first
    # window also the acknowledgements of the stream requests (repeated while the relay drops their answers)
    # and the copies of the held frame 0 (every 0.5 s wall until the controllers take over) -- not the run's
    # (the copies of frame 0 pile up in that window for as long as the bring-up takes, longer on a loaded machine:
    # the bound takes in every frame the relay saw before the victim's first report of a later frame)
    t_flying = min(t / 1e6 for t, frame in iter_tlog_records(run / "tlog" / f"net-{VICTIM // 9:02d}.tlog")
                   if frame[0] == 0xFD and frame[5] == relay.sysid and frame[6] == 1
                   and frame[7] | frame[8] << 8 | frame[9] << 16 in (30, 32, 33)  # ATTITUDE, LOCAL_/GLOBAL_POSITION
                   and int.from_bytes(frame[10:14], "little") > 0)  # time_boot_ms, their first field
    held = sum(k for t, _, k in relay.log if t < t_flying)
    assert 30 <= n <= 200 + held, (first, held)
    # the aircraft flew on: its position reports keep arriving (70 % of them) to the end, and it is back after
    # every silence of its relay (a loss for silence alone is not a loss of the run)
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == [] and m["outcome"] == "end", (m["outcome"], truth["collisions"])
    pos_t = [t / 1e6 for t, frame in iter_tlog_records(run / "tlog" / f"net-{VICTIM // 9:02d}.tlog")
             if frame[0] == 0xFD and frame[5] == relay.sysid and frame[6] == 1
             and frame[7] | frame[8] << 8 | frame[9] << 16 == 32]  # its LOCAL_POSITION_NED, as the station got them
    assert len([t for t in pos_t if t > pos_t[-1] - 5.0]) >= 40, len(pos_t)  # 100 sent in its last 5 s, 30 % lost
    others_lost = [e for e in ev if e["kind"] == "vehicle_lost" and e["who"] != VICTIM]
    assert not others_lost and all(e["kind"] == "vehicle_lost" and e["detail"] == "no telemetry for 1 s"
                                   for e in ev if e["kind"] == "vehicle_lost"), others_lost
    assert m["gamma"] == 1.0 or (bool(silent) and silent[-1][1] == "vehicle_lost"), (m["gamma"], silent)
    # the controller of group 1 counted the gaps on CTL_VICTIM's link (and nothing on its 8 other members'),
    # and the station has it in the controllers' summary
    g1 = m["controllers"]["groups"]["1"]
    status = [t / 1e6 for t, frame in iter_tlog_records(run / "tlog" / "controllers.tlog")
              if frame[0] == 0xFD and frame[5] == 2 and frame[6] == 191
              and frame[7] | frame[8] << 8 | frame[9] << 16 == 54804]  # FWSWARM_GROUP_STATUS of group 1
    dropped = sum(k for t, drop, k in ctl_relay.log if drop and status[0] < t < status[-1])
    assert dropped > 90, dropped  # (> 3 a second, as > 150 in 50 s)
    assert 0.8 * dropped <= g1["member_packets_lost"] <= dropped + 20, (g1, dropped)
    g0 = m["controllers"]["groups"]["0"]
    assert g0["member_packets_lost"] <= 0.01 * g0["member_packets"], g0
