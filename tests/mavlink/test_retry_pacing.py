"""Bring-up requests paced by the answers, against an autopilot that answers late (real processes, real sockets).

Found at 1 980 aircraft: the ground station sent every vehicle's identity request and its six stream requests
every 0.5 s, and every group controller each member's bring-up step every 0.5 s, whatever came back. The
simulator, behind by seconds, had up to 200 MB in its sockets' receive queues -- most of them copies of
requests it had not reached yet -- and answered every copy; the answers came later than the controllers' optional
AUTOPILOT_VERSION step waited (1 391 members went on without theirs), and a start at low priority never got past
the bring-up. A request must be sent again only when its answer is overdue by the measure of the answers
themselves (:mod:`gcs.station.wire`, :mod:`gcs.controller.group`, "Retries").

Here ``fwswarm vehicles`` (one endpoint per network) and ``fwswarm gcs`` (with its forked controllers) talk through
a relay in this process that holds every datagram holding a bring-up request (COMMAND_LONG, REQUEST_DATA_STREAM,
PARAM_SET, PARAM_REQUEST_READ) :data:`DELAY_S` seconds before it hands it on, and everything else at once: an
autopilot that answers its commands that much later. The relay counts the requests per aircraft and sender. Every
aircraft must come up with its AUTOPILOT_VERSION, and each sender may send about one copy of each request more
than the protocol needs (the first round trip is not known yet), not one copy every 0.5 s until the answer comes.
"""

from __future__ import annotations

import heapq
import json
import re
import selectors
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

from pymavlink.dialects.v20 import common as mav
from run_helpers import assert_nothing_left, background_priority, stop

from gcs.cli.run import vehicle_links

HERE = Path(__file__).parent
MINI = HERE / "mini.yaml"
N = 18
DELAY_S = 1.2
"""How much later than at once the relay hands a request on (s): 2.4 sends of a 0.5 s pace."""
REQUESTS = frozenset({mav.MAVLINK_MSG_ID_COMMAND_LONG, mav.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
                      mav.MAVLINK_MSG_ID_PARAM_SET, mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ})
STATION_NEEDS = 7
"""Requests the station needs per aircraft: AUTOPILOT_VERSION, the default streams off, five message intervals."""
CONTROLLER_NEEDS = 11
"""And a controller per member: AUTOPILOT_VERSION, streams off + position interval, ADSB interval, three intervals
off, GUIDED, arm, GUID_SP_TIMEOUT, GUID_CRS_TAU."""
LIMIT = 1.5
"""Sent / needed per aircraft and sender, on average (measured: station 8 / 7, controllers 12 / 11 paced by the
answers; 21 / 7 and 25.4 / 11 at the 0.5 s pace before)."""
START_LIMIT = 300.0  # wall s for the simulator's ports and for the whole run (a loaded machine, a cold kernel cache)


class _SlowCommands:
    """A UDP relay in front of every network port of the simulator: each client (the station's and each
    controller's socket) gets its own socket towards the simulator (so the simulator sees it as its own peer); its
    datagrams that hold a bring-up request are handed on ``delay`` s later, the others and every reply at once.
    ``counts[(sender system id, network, target system)]``: requests handed on."""

    def __init__(self, sim_ports: list[int], delay: float) -> None:
        self.sim = [("127.0.0.1", p) for p in sim_ports]
        self.delay = delay
        self.front = []
        for _ in sim_ports:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            self.front.append(s)
        self.ports = [s.getsockname()[1] for s in self.front]
        self.up: dict[tuple[int, tuple[str, int]], socket.socket] = {}  # (network, client) -> its socket to the sim
        self.counts: Counter[tuple[int, int, int]] = Counter()
        self.errors: list[str] = []
        self._held: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._seq = 0
        self._stop = threading.Event()
        self._sel = selectors.DefaultSelector()
        for k, s in enumerate(self.front):
            self._sel.register(s, selectors.EVENT_READ, ("front", k, None))
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _requests(self, k: int, data: bytes) -> int:
        """Count the bring-up requests in ``data`` (to network ``k``); returns how many."""
        p = mav.MAVLink(None)
        p.robust_parsing = True
        n = 0
        for msg in p.parse_buffer(data) or []:
            if msg.get_msgId() in REQUESTS:
                self.counts[(msg.get_srcSystem(), k, int(msg.target_system))] += 1
                n += 1
        return n

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                while self._held and self._held[0][0] <= now:
                    _, _, up, data, dest = heapq.heappop(self._held)
                    up.sendto(data, dest)
                wait = min(0.05, self._held[0][0] - now) if self._held else 0.05
                for key, _ in self._sel.select(max(wait, 0.0)):
                    role, k, client = key.data
                    sock = key.fileobj
                    assert isinstance(sock, socket.socket)
                    while True:
                        try:
                            data, addr = sock.recvfrom(65536)
                        except BlockingIOError:
                            break
                        if role == "back":  # the simulator -> the client, at once
                            self.front[k].sendto(data, client)
                            continue
                        up = self.up.get((k, addr))
                        if up is None:
                            up = self.up[(k, addr)] = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                            up.bind(("127.0.0.1", 0))
                            up.setblocking(False)
                            self._sel.register(up, selectors.EVENT_READ, ("back", k, addr))
                        if self._requests(k, data):
                            self._seq += 1
                            heapq.heappush(self._held, (time.monotonic() + self.delay, self._seq, up, data, self.sim[k]))
                        else:
                            up.sendto(data, self.sim[k])
        except Exception as exc:  # the test reads it
            self.errors.append(repr(exc))

    def close(self) -> None:
        self._stop.set()
        self._th.join(5)
        self._sel.close()
        for s in [*self.front, *self.up.values()]:
            s.close()


def test_bring_up_requests_are_paced_by_the_answers_of_a_slow_autopilot(tmp_path: Path) -> None:
    out = tmp_path
    mission = out / "mini.yaml"
    mission.write_text(MINI.read_text(encoding="utf-8").replace("t_end: 50.0", "t_end: 1.0"), encoding="utf-8")
    ports_file = out / "vehicle-ports.json"
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "vehicles", "--mission", str(mission), "--rate", "20", "--clock",
         "lockstep", "--base-port", "0", "--endpoints", "network", "--wait-controllers", str(N), "--start-timeout",
         str(START_LIMIT), "--lockstep-timeout", "5", "--duration", "1.1", "--ports-file", str(ports_file)],
        stdout=subprocess.DEVNULL, stderr=open(out / "vehicles.log", "wb"), stdin=subprocess.DEVNULL,
        start_new_session=True, preexec_fn=background_priority)
    relay = None
    try:
        deadline = time.monotonic() + START_LIMIT
        layout = None
        while layout is None:
            assert sim.poll() is None and time.monotonic() < deadline, (out / "vehicles.log").read_text()[-2000:]
            time.sleep(0.05)
            try:
                layout = json.loads(ports_file.read_text())
            except (OSError, ValueError):
                layout = None
        ports, sysids = [int(p) for p in layout["ports"]], [int(s) for s in layout["sysid"]]
        nets = sorted(set(ports), key=ports.index)
        relay = _SlowCommands(nets, DELAY_S)
        links = vehicle_links([relay.ports[nets.index(p)] for p in ports], sysids)
        assert len(links) == 2, links  # one address per network of 9
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli.main", "gcs", str(mission), "--clock", "lockstep", "--rate", "20",
             "--no-dashboard", "--no-figures", "--out", str(out / "run"), "--vehicles", *links],
            capture_output=True, text=True, timeout=START_LIMIT, start_new_session=True,
            preexec_fn=background_priority)
    finally:
        if relay is not None:
            relay.close()
        stop(sim)
        assert_nothing_left(out)
    (out / "requests.json").write_text(json.dumps({f"{a} {k} {s}": n for (a, k, s), n in sorted(relay.counts.items())}))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not relay.errors, relay.errors
    metrics = json.loads((out / "run" / "metrics.json").read_text())
    assert metrics["outcome"] == "end" and metrics["n_survived"] == N, metrics.get("outcome")
    logs = "".join(p.read_text() for p in (out / "run" / "logs").glob("controller-*.log"))
    ups = [int(m.group(1)) for m in re.finditer(r"group \d+: (\d+) of \d+ members up", logs)]
    assert sum(ups) == N, logs[-3000:]  # one line per group (its members' own lines are at DEBUG)
    assert "did not answer" not in logs and "no AUTOPILOT_VERSION" not in logs, logs[-3000:]
    # what each sender sent per aircraft: every aircraft was asked, and at most about once more than needed
    for sender, needs in ((255, STATION_NEEDS), (250, CONTROLLER_NEEDS)):
        per = [relay.counts[(sender, k, s)] for k in range(2) for s in range(1, 10)]
        assert min(per) >= needs, (sender, per)
        assert sum(per) / len(per) <= LIMIT * needs, (sender, per)
