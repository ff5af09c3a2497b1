"""``fwswarm gcs`` over the links real autopilots offer, with real processes on loopback:

* ``fwswarm vehicles --tcp-base B`` serves every aircraft as ArduPilot SITL instance i does (TCP SERIAL0 on
  B + 10 i, SERIAL1 on + 2, SERIAL2 on + 3, one client each); ``fwswarm gcs --vehicles tcp:...`` connects the
  station to SERIAL0 and its controllers to SERIAL1, while a MAVProxy sits on SERIAL2;
* ``fwswarm vehicles --udp-client-base U`` sends first, as SITL's udpclient ports; the station and the
  controllers listen (``udpin:``);
* a TCP link that the server side closes in the middle of the run reconnects (logged), and the run goes on.

The reduced mission flies to its end in formation on every path, and the trajectories do not depend on the
transport: TCP and udpin runs are identical bit for bit (and follow ``fwswarm sim`` like ``fwswarm run``).
The route reaches the controllers as mission items, which MAVProxy lists from a controller.

Every run is bounded in wall time, and every process started here is stopped here.
"""

from __future__ import annotations

import importlib.util
import json
import re
import selectors
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from run_helpers import assert_nothing_left, background_priority, events, flight_events, free_base, stop

from gcs.report.outputs import load_trajectory

HERE = Path(__file__).parent
MINI = HERE / "mini.yaml"
N = 18
RUN_LIMIT = 600.0  # wall s for one run (generous: a loaded machine; pytest-timeout stops a hang at 900 s)
_spec = importlib.util.spec_from_file_location(
    "mavproxy_driver_links", Path(__file__).parents[1] / "vehicle_sim" / "test_interop_mavproxy.py")
assert _spec is not None and _spec.loader is not None
_driver = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_driver)


def _free_base(kind: int, offsets: tuple[int, ...], count: int = N) -> int:
    return free_base(kind, offsets, count)


def _vehicles(out: Path, *extra: str) -> tuple[subprocess.Popen[bytes], Path]:
    """``fwswarm vehicles`` for the mini mission; it outlives the 50 s mission (as SITL instances would: a MAVProxy
    still talks to them afterwards) and is stopped by the caller."""
    out.mkdir(parents=True, exist_ok=True)
    ports = out / "vehicle-ports.json"
    cmd = [sys.executable, "-m", "gcs.cli.main", "vehicles", "--mission", str(MINI), "--rate", "20", "--base-port", "0",
           "--wait-controllers", str(N), "--start-timeout", "120", "--lockstep-timeout", "5", "--duration", "80",
           "--ports-file", str(ports), "--truth", str(out / "sim_truth.json"), *extra]
    log = open(out / "vehicles.log", "wb")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log, stdin=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=background_priority)  # (lockstep: CPU only)
    log.close()
    deadline = time.monotonic() + 300  # (generous: its imports alone, beside a loaded suite)
    while not ports.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            raise AssertionError("fwswarm vehicles did not start: " + (out / "vehicles.log").read_text()[-2000:])
        time.sleep(0.05)
    return proc, ports


def _gcs(out: Path, *vehicle_args: str, timeout: float = RUN_LIMIT) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "gcs.cli.main", "gcs", str(MINI), "--no-dashboard", "--no-figures", "--out",
           str(out / "run"), *vehicle_args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, start_new_session=True,
                          preexec_fn=background_priority)  # (lockstep: CPU only)


def _mavproxy(monkeypatch: pytest.MonkeyPatch, master: str, state: Path, *extra: str) -> Any:
    """The MAVProxy driver of the simulator's interoperability test, on another ``--master``."""
    original = _driver.subprocess.Popen

    def popen(args, **kw):  # type: ignore[no-untyped-def]
        args = [f"--master={master}" if a.startswith("--master=") else a for a in args]
        return original([*args, *extra], **kw)

    state.mkdir(parents=True, exist_ok=True)
    with monkeypatch.context() as mp:
        mp.setattr(_driver.subprocess, "Popen", popen)
        return _driver.MavProxy(0, state, interactive=True)


def _check_flew_in_formation(run: Path, proc: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    assert proc.returncode == 0, proc.stderr[-3000:]
    m = json.loads((run / "metrics.json").read_text())
    assert m["outcome"] == "end" and abs(m["sim_time_s"] - 50.0) < 1e-6
    assert m["gamma"] == 1.0 and m["n_uav"] == N and m["reached_b"] == 1.0
    assert m["T_o"] is not None and m["T_o"] < 20.0
    assert m["e_pos_final_max"] < 0.1
    return m


@pytest.fixture(scope="module")
def tcp_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, subprocess.CompletedProcess[str], str]]:
    """The mini mission through ``fwswarm gcs --vehicles tcp:...`` with a MAVProxy on aircraft 0's SERIAL2."""
    out = tmp_path_factory.mktemp("tcp")
    base = _free_base(socket.SOCK_STREAM, (0, 2, 3))
    sim, ports = _vehicles(out, "--tcp-base", str(base))
    mp_holder: list[Any] = []
    mpatch = pytest.MonkeyPatch()
    try:
        tcp = json.loads(ports.read_text())["tcp"]
        assert tcp[0] == [base, base + 2, base + 3] and tcp[17][0] == base + 170
        mp = _mavproxy(mpatch, f"tcp:127.0.0.1:{base + 3}", out / "mavproxy")
        mp_holder.append(mp)
        mp.wait_for(r"Detected vehicle 1:1", 30)
        proc = _gcs(out, "--vehicles", f"tcp:127.0.0.1:{base}-{base + 170}/10")
        mark = mp.mark()
        mp.send("status")  # MAVProxy still talks to the aircraft after the mission
        mp.wait_for(r"LOCAL_POSITION_NED|HEARTBEAT", 10, start=mark)
        yield out / "run", proc, mp.text()
    finally:
        for mp in mp_holder:
            mp.kill()
        mpatch.undo()
        stop(sim)
        assert_nothing_left(out)


@pytest.fixture(scope="module")
def udpin_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, subprocess.CompletedProcess[str]]]:
    out = tmp_path_factory.mktemp("udpin")
    base = _free_base(socket.SOCK_DGRAM, (0, 2))
    sim, _ = _vehicles(out, "--udp-client-base", str(base))
    try:
        yield out / "run", _gcs(out, "--vehicles", f"udpin:127.0.0.1:{base}-{base + 170}/10")
    finally:
        stop(sim)
        assert_nothing_left(out)


def test_gcs_over_tcp_flies_the_mission_in_formation(tcp_run: tuple[Path, subprocess.CompletedProcess[str], str]) -> None:
    run, proc, mavproxy_text = tcp_run
    _check_flew_in_formation(run, proc)
    assign = json.loads((run / "assignment.json").read_text())
    links = [c for g in sorted(assign["groups"], key=int) for c in assign["groups"][g]]
    base = int(links[0].rsplit(":", 1)[1]) - 2
    assert links == [f"tcp:127.0.0.1:{base + 10 * i + 2}" for i in range(N)]  # controllers on SERIAL1
    # the MAVProxy on SERIAL2 saw the aircraft all along and was not in anybody's way
    assert "Detected vehicle 1:1" in mavproxy_text
    assert not [e for e in events(run) if e["kind"] in ("vehicle_lost", "controller_lost")]


def test_gcs_over_udpin_flies_the_mission_in_formation(udpin_run: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    run, proc = udpin_run
    _check_flew_in_formation(run, proc)


def test_trajectories_do_not_depend_on_the_transport(tcp_run: tuple[Path, subprocess.CompletedProcess[str], str],
                                                     udpin_run: tuple[Path, subprocess.CompletedProcess[str]],
                                                     tmp_path: Path) -> None:
    """Lockstep makes the result a function of the mission and its messages, not of how they travel: the TCP
    and udpin runs are identical bit for bit, and both follow ``fwswarm sim`` as ``fwswarm run`` does."""
    a = load_trajectory(tcp_run[0] / "trajectory.npz")
    b = load_trajectory(udpin_run[0] / "trajectory.npz")
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.log, b.log, equal_nan=True)
    assert flight_events(tcp_run[0]) == flight_events(udpin_run[0])
    sim = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(MINI), "--no-figures", "--out",
                          str(tmp_path / "sim")], capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    s = load_trajectory(tmp_path / "sim" / "trajectory.npz")
    d = np.hypot(*(s.pos - a.pos).transpose(2, 0, 1))
    assert float(np.max(d)) < 0.25 and float(np.max(d[-1])) < 0.05


def test_controllers_got_the_route_as_mission_items(tcp_run: tuple[Path, subprocess.CompletedProcess[str], str]) -> None:
    """The station uploads q^r to each controller as a mission (the tlog of the controller network has it)."""
    from pymavlink.dialects.v20 import common as mav

    from gcs.mission.load import load_mission
    from protocol.codec import Parser
    from protocol.dialects import fwswarm as fwd
    from protocol.frames import MissionOrigin
    from protocol.mission_xfer import MissionItem, items_to_route
    from protocol.tlog import read_tlog

    run = tcp_run[0]
    items: dict[int, dict[int, MissionItem]] = {}
    for _, msg in read_tlog(run / "tlog" / "controllers.tlog", Parser(dialect=fwd)):
        if msg.get_type() == "MISSION_ITEM_INT" and int(msg.mission_type) == mav.MAV_MISSION_TYPE_MISSION:
            items.setdefault(int(msg.target_system), {})[int(msg.seq)] = MissionItem.from_message(msg)
    assert sorted(items) == [1, 2]
    m = load_mission(MINI)
    for got in items.values():
        cmds = [got[k].command for k in sorted(got)]
        assert cmds == [mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_CMD_NAV_WAYPOINT]
        r = items_to_route([got[k] for k in sorted(got)], MissionOrigin(47.397742, 8.545594, 488.0))
        assert r is not None
        assert np.hypot(*np.subtract(r.start, m.qr0)) < 0.02
        assert np.hypot(*np.subtract(r.end, np.add(m.qr0, np.multiply(m.pr, m.time.t_end)))) < 0.02
        assert abs(r.speed - float(np.hypot(*m.pr))) < 1e-6


class _CuttingProxy:
    """A TCP proxy in front of one aircraft's SERIAL0 that closes the connection once, after ``cut_after`` bytes
    from the aircraft (about 10 s of simulated telemetry), then serves the reconnection.

    Its thread owns every socket and closes them as it ends (:meth:`close` only asks it to); a socket it closed
    while handling one ``select`` batch is skipped in the rest of that batch (it used to raise ``ValueError:
    Invalid file descriptor`` there and end the thread); an exception that ends the thread is raised again by
    :meth:`close`. ``gate``: held by a caller, the thread waits before its next ``select`` (a test lines up a
    batch)."""

    def __init__(self, upstream: int, cut_after: int) -> None:
        self.listener = socket.socket()
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(4)
        self.port = self.listener.getsockname()[1]
        self.upstream = upstream
        self.cut_after = cut_after
        self.cuts = 0
        self.accepted = 0
        self.gate = threading.Lock()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="cutting-proxy", daemon=True)
        self._th.start()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.listener, selectors.EVENT_READ, None)
        pair: dict[socket.socket, socket.socket] = {}
        down = 0
        try:
            while not self._stop.is_set():
                with self.gate:
                    ready = sel.select(0.05)
                for key, _ in ready:
                    s = key.fileobj
                    if s is self.listener:
                        c, _ = self.listener.accept()
                        u = socket.create_connection(("127.0.0.1", self.upstream))
                        pair[c], pair[u] = u, c
                        sel.register(c, selectors.EVENT_READ, "client")
                        sel.register(u, selectors.EVENT_READ, "up")
                        self.accepted += 1
                        continue
                    assert isinstance(s, socket.socket)
                    other = pair.get(s)
                    if other is None:  # closed earlier in this batch, with its partner
                        continue
                    try:
                        data = s.recv(65536)
                    except OSError:  # reset by the peer (a process that exited): as closed
                        data = b""
                    cut = key.data == "up" and self.cuts == 0 and down + len(data) > self.cut_after
                    if not data or cut:
                        for x in (s, other):
                            sel.unregister(x)
                            pair.pop(x, None)
                            x.close()
                        if cut:
                            self.cuts += 1
                        continue
                    if key.data == "up":
                        down += len(data)
                    try:
                        other.sendall(data)
                    except OSError:  # the other side is gone; its own read ends the pair
                        pass
        except BaseException as exc:  # raised again by close(): the test fails, not just a warning
            self.error = exc
        finally:
            for x in list(pair):
                x.close()
            self.listener.close()
            sel.close()

    def close(self) -> None:
        """Stop the thread (it closes every socket) and wait for it; raise what ended it, if anything did."""
        self._stop.set()
        self._th.join(30)
        assert not self._th.is_alive(), "the proxy thread did not stop"
        if self.error is not None:
            raise self.error


def test_the_cutting_proxy_survives_a_cut_with_both_sides_readable() -> None:
    """The batch that used to end the proxy's thread: the aircraft's side and the station's both readable in one
    ``select``, the aircraft's first; its bytes pass ``cut_after``, so both sockets are closed while the station's
    event is still to be handled."""
    server = socket.create_server(("127.0.0.1", 0))
    proxy = _CuttingProxy(server.getsockname()[1], cut_after=100)
    client = None
    try:
        client = socket.create_connection(("127.0.0.1", proxy.port))
        server.settimeout(30)
        up, _ = server.accept()
        with up:
            with proxy.gate:  # both sides readable before the proxy's next select: one batch
                up.sendall(b"a" * 200)  # (loopback: readable when sendall returns, so in this order)
                client.sendall(b"b" * 10)
            deadline = time.monotonic() + 30
            while proxy.cuts == 0 and proxy.error is None and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        if client is not None:
            client.close()
        server.close()
        proxy.close()  # raises what ended the thread
    assert proxy.cuts == 1 and proxy.accepted == 1


def test_a_tcp_link_that_closes_mid_run_reconnects_and_the_run_goes_on(
        tmp_path: Path, tcp_run: tuple[Path, subprocess.CompletedProcess[str], str]) -> None:
    out = tmp_path
    base = _free_base(socket.SOCK_STREAM, (0, 2, 3))
    sim, _ = _vehicles(out, "--tcp-base", str(base))
    victim = 4
    proxy = _CuttingProxy(base + 10 * victim, cut_after=8000)
    try:
        vehicles = [f"tcp:127.0.0.1:{base + 10 * i}" if i != victim else f"tcp:127.0.0.1:{proxy.port}"
                    for i in range(N)]
        ctl = [f"tcp:127.0.0.1:{base + 10 * i + 2}" for i in range(N)]
        proc = _gcs(out, "--vehicles", *vehicles, "--controller-links", *ctl)
    finally:
        try:
            proxy.close()  # (raises what ended its thread)
        finally:
            stop(sim)
            assert_nothing_left(out)
    run = out / "run"
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proxy.cuts == 1 and proxy.accepted == 2
    assert re.search(rf"vehicle {victim} link tcp:127\.0\.0\.1:{proxy.port}: connection lost", proc.stderr)
    assert re.search(rf"vehicle {victim} link tcp:127\.0\.0\.1:{proxy.port}: reconnected after", proc.stderr)
    m = json.loads((run / "metrics.json").read_text())
    assert m["outcome"] == "end" and abs(m["sim_time_s"] - 50.0) < 1e-6
    # the link came back (or, had it stayed down for a simulated second, the vehicle would be reported lost):
    # nobody else is affected either way, and the victim's telemetry is recorded again at the end
    lost = [e["who"] for e in events(run) if e["kind"] == "vehicle_lost"]
    assert set(lost) <= {victim}
    assert m["gamma"] >= (N - len(lost)) / N
    # the flight itself hardly changed: only the station's record of the victim is stale while its link was down,
    # and the others' flight equals the undisturbed TCP run's bit for bit up to the first frame the station missed;
    # after it, only as closely as the planner's dead-reckoned estimate of the victim over the gap matched where it
    # was (the planner works from the station's records: GroundStation.estimated_positions)
    tr = load_trajectory(run / "trajectory.npz")
    ref = load_trajectory(tcp_run[0] / "trajectory.npz")
    others = [i for i in range(N) if i != victim]
    if not lost:  # (a vehicle reported lost is an obstacle for the others from then on: they fly otherwise)
        # the victim's record stood still while its link was down: a gap of well under 4 s of records (none at
        # all when the reconnection beat the next frame), and it is fresh again at the end
        stale = np.all(tr.pos[1:, victim] == tr.pos[:-1, victim], axis=1)
        assert stale.sum() < 40 and not stale[-1], stale.sum()
        changed = np.any(tr.pos[:, victim] != ref.pos[:, victim], axis=1)  # (from the first frame the station missed)
        gap = int(np.argmax(changed)) if changed.any() else len(tr.pos)
        assert np.array_equal(tr.pos[:gap], ref.pos[:gap])
        drift = float(np.abs(tr.pos[:, others] - ref.pos[:, others]).max())
        assert float(np.abs(tr.pos[-1, victim] - ref.pos[-1, victim]).max()) < 0.01
        assert drift < 0.01, drift  # (metres; the aircraft are 1.5 m apart in their blocks)
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == []


def test_bad_connection_strings_and_ports_in_use_start_nothing(tmp_path: Path) -> None:
    for args, why in ((["--vehicles", "tcp:127.0.0.1:57x0"], "--vehicles"),
                      (["--vehicles", "serial:/dev/ttyS0:57600"], "--vehicles"),
                      (["--vehicles", "tcp:127.0.0.1:5760-5940/10"], "19 connections for the mission's 18"),
                      (["--vehicles", "tcp:127.0.0.1:5760-5930/10", "--controller-links", "tcp:h:1"],
                       "--controller-links: 1 connections")):
        out = tmp_path / f"bad{len(list(tmp_path.iterdir()))}"
        p = subprocess.run([sys.executable, "-m", "gcs.cli.main", "gcs", str(MINI), "--no-dashboard", "--out", str(out),
                            *args], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and why in lines[0] and "Traceback" not in p.stderr, p.stderr
        assert not out.exists()
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    tcp_busy = socket.socket()
    tcp_busy.bind(("127.0.0.1", 0))
    tcp_busy.listen(1)
    tport = tcp_busy.getsockname()[1]
    try:
        links = [f"udpin:127.0.0.1:{port + i}" for i in range(N)]  # the first one is taken
        p = subprocess.run([sys.executable, "-m", "gcs.cli.main", "gcs", str(MINI), "--no-dashboard", "--out",
                            str(tmp_path / "busy"), "--vehicles", *links], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2
        assert p.stderr.strip().splitlines() == [
            f"fwswarm gcs: vehicle 0 (udpin:127.0.0.1:{port}): cannot bind UDP 127.0.0.1:{port}: address already in use"]
        assert not (tmp_path / "busy" / "logs").exists()  # no controller was started
        p = subprocess.run([sys.executable, "-m", "gcs.cli.main", "vehicles", "--count", "2", "--base-port", "0",
                            "--tcp-base", str(tport - 2), "--duration", "1"], capture_output=True, text=True,
                           timeout=60)
        assert p.returncode == 2
        assert p.stderr.strip().splitlines()[-1] == f"fwswarm vehicles: TCP port 127.0.0.1:{tport} is already in use"
    finally:
        busy.close()
        tcp_busy.close()


def test_mavproxy_lists_the_route_from_a_controller(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A real ``fwswarm controller`` gets its assignment from a ground station (the sans-I/O station of
    ``fwswarm gcs`` on a socket here), then MAVProxy takes the station's place and ``wp list`` shows the route."""
    from pymavlink.dialects.v20 import common as mav

    from gcs.mission.load import load_mission
    from gcs.station.core import GroundStation, StationConfig
    from protocol.codec import Encoder, Parser
    from protocol.dialects import fwswarm as fwd
    from protocol.mission_xfer import route_to_items

    m = load_mission(MINI)
    st = GroundStation(m, StationConfig())
    for i in range(N):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    port = sock.getsockname()[1]
    assign = {"gcs": f"udpout:127.0.0.1:{port}", "rate": 20, "tick_every": 5,
              "groups": {"0": [f"udpout:127.0.0.1:{9}"] * 9}}
    (tmp_path / "assignment.json").write_text(json.dumps(assign))
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "controller", str(MINI), "--assign",
                             str(tmp_path / "assignment.json"), "--groups", "0"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    enc = Encoder(255, mav.MAV_COMP_ID_MISSIONPLANNER, dialect=fwd)
    parser = Parser(dialect=fwd)
    mp = None
    try:
        deadline = time.monotonic() + 300  # (generous: the controller's start and kernels, beside a loaded suite)
        while not st.ctl_assigned[0]:
            assert time.monotonic() < deadline and proc.poll() is None, "the controller was never assigned"
            now = time.monotonic()
            try:
                data, addr = sock.recvfrom(65535)
                for msg in parser.feed(data):
                    for r in st.on_controller_message(0, msg, addr, now):
                        sock.sendto(enc.encode(r), addr)
            except TimeoutError:
                pass
            for r in st.poll(now).get(0, []):
                sock.sendto(enc.encode(r), st.ctl_addr[0])
        sock.close()  # the station leaves; MAVProxy listens where the controller sends its heartbeats
        mp = _mavproxy(monkeypatch, f"udpin:127.0.0.1:{port}", tmp_path / "mavproxy", "--target-system=1",
                       "--target-component=191")
        mp.wait_for(r"Detected vehicle 1:191", 30)
        mark = mp.mark()
        mp.send("wp list")
        mp.wait_for(r"^16 3 ", 20, start=mark)
        mp.wait_for(r"Saved 3 waypoints|Saved waypoints", 20, start=mark)
        lines = [ln for ln in mp.lines[mark:] if re.match(r"^(16|178) 3 ", ln)]
    finally:
        if mp is not None:
            mp.kill()
        stop(proc)
    want = route_to_items(m.qr0, m.pr, m.time.t_end, StationConfig().origin)
    assert [int(ln.split()[0]) for ln in lines] == [it.command for it in want]
    for ln, it in zip(lines, want, strict=True):
        f = ln.split()
        if it.command == mav.MAV_CMD_NAV_WAYPOINT:
            assert abs(float(f[2]) - it.x * 1e-7) < 1e-9 and abs(float(f[3]) - it.y * 1e-7) < 1e-9
        else:
            assert re.search(r"p1=1\.0 p2=0\.4 p3=-1\.0", ln), ln
