"""MAVProxy pointed at a group controller lists its gains as parameters and sets one.

The controller process runs for real (``fwswarm controller`` on an assignment file); MAVProxy takes the
ground station's place on the controller's link (``--master=udpin:``: the controller sends its HEARTBEAT
there), fetches the parameters, sets one, and reads it back. The MAVProxy driver is the one of the
simulator's interoperability test.
"""

from __future__ import annotations

import importlib.util
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.controller.params import param_names
from gcs.mission.load import load_mission

MISSION = Path("missions/paper-b-obstacles.yaml")
# wall s, generous for a loaded machine: the controller process and MAVProxy start together (measured: the
# controller was not up after 20 s under a load average of 18 on 2 cores); every other step is a reply
START_LIMIT = 180.0
LIMIT = 60.0
_spec = importlib.util.spec_from_file_location(
    "mavproxy_driver", Path(__file__).parents[1] / "vehicle_sim" / "test_interop_mavproxy.py")
assert _spec is not None and _spec.loader is not None
_driver = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_driver)


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


class _MavProxyOnController(_driver.MavProxy):  # type: ignore[misc,name-defined]
    """The driver with MAVProxy listening (udpin) and targeting the controller's component."""

    def __init__(self, port: int, state_dir: Path) -> None:
        self.port = port
        super().__init__(port, state_dir, interactive=True)


@pytest.fixture
def controller(tmp_path: Path):  # type: ignore[no-untyped-def]
    port = _free_udp_port()
    assign = {"gcs": f"udpout:127.0.0.1:{port}", "rate": 20, "groups": {"3": ["udpout:127.0.0.1:9"]}}
    path = tmp_path / "assignment.json"
    path.write_text(json.dumps(assign))
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "controller", str(MISSION), "--assign", str(path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    yield port, proc
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_mavproxy_lists_and_sets_a_controller_parameter(controller, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    port, proc = controller
    n = len(param_names(load_mission(MISSION)))
    # the driver connects with udpout; point it at a listening MAVProxy targeting system 4 (group 3), component 191
    original = _driver.subprocess.Popen

    def popen(args, **kw):  # type: ignore[no-untyped-def]
        args = [a.replace(f"--master=udpout:127.0.0.1:{port}", f"--master=udpin:127.0.0.1:{port}") for a in args]
        return original([*args, "--target-system=4", "--target-component=191"], **kw)

    monkeypatch.setattr(_driver.subprocess, "Popen", popen)
    mp = _driver.MavProxy(port, tmp_path, interactive=True)
    monkeypatch.setattr(_driver.subprocess, "Popen", original)
    try:
        mp.wait_for(r"Detected vehicle 4:191", START_LIMIT)
        mp.send("param fetch")
        m = mp.wait_for(r"Received (\d+) parameters", LIMIT)
        assert int(m.group(1)) == n
        mp.wait_for(r"Saved \d+ parameters", LIMIT)
        mark = mp.mark()
        mp.send("param show L_C4")
        mp.wait_for(r"L_C4\s+1\.0", LIMIT, start=mark)  # the mission's c4
        mp.send("param set L_C4 2.5")
        deadline = time.monotonic() + LIMIT
        while True:  # read it back from the controller until the new value shows (MAVProxy sets asynchronously)
            mark = mp.mark()
            mp.send("param fetch L_C4")
            try:
                mp.wait_for(r"L_C4 = 2\.5", 2, start=mark)
                break
            except AssertionError:
                if time.monotonic() > deadline:
                    raise
    finally:
        mp.kill()
    assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
