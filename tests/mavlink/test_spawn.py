"""Controller processes forked from the ground station (gcs.station.spawn): a separate process that holds none of
the station's files or sockets, shows the exec'd command line in ``ps``, logs to its own file and reports its exit
status and signal death as a :class:`subprocess.Popen` would."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.station.spawn import fork_controller

ROOT = Path(__file__).resolve().parents[2]
MINI = ROOT / "tests" / "mavlink" / "mini.yaml"


def _assignment(tmp: Path) -> Path:
    """Group 0 of mini.yaml with a station and members nobody serves (UDP: the controller waits for them)."""
    path = tmp / "assignment.json"
    path.write_text(json.dumps({"gcs": "udpout:127.0.0.1:9", "rate": 20, "lockstep": True, "tick_every": 1,
                                "groups": {"0": ["udpout:127.0.0.1:9"] * 9}}))
    return path


def _wait_log(path: Path, text: str, timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body = path.read_text() if path.exists() else ""
        if text in body:
            return body
        time.sleep(0.05)
    raise AssertionError(f"{path} never said {text!r}:\n{path.read_text() if path.exists() else ''}")


def _fd_targets(pid: int) -> set[str]:
    fd_dir = Path(f"/proc/{pid}/fd")
    out = set()
    for fd in fd_dir.iterdir():
        try:
            out.add(os.readlink(fd))
        except OSError:  # closed meanwhile
            pass
    return out


def test_a_forked_controller_holds_nothing_of_the_station_and_stops_on_sigterm(tmp_path: Path) -> None:
    held = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the station's: the child must not hold it
    held.bind(("127.0.0.1", 0))
    held_file = open(tmp_path / "station.log", "w")  # noqa: SIM115
    assign = _assignment(tmp_path)
    log = tmp_path / "controller.log"
    words = ["-v", "controller", str(MINI), "--assign", str(assign), "--groups", "0", "--parent-pid", str(os.getpid())]
    title = [sys.executable, "-m", "gcs.cli.main", *words]
    p = fork_controller(words, log, title)
    try:
        _wait_log(log, "hosting 1 group controllers")
        assert p.poll() is None
        targets = _fd_targets(p.pid)
        mine = _fd_targets(os.getpid())
        sock_inode = f"socket:[{os.fstat(held.fileno()).st_ino}]"
        assert sock_inode in mine and sock_inode not in targets
        assert str(tmp_path / "station.log") not in targets
        assert str(log) in targets  # its stderr
        assert Path(f"/proc/{p.pid}/cmdline").read_bytes().replace(b"\0", b" ").strip() == " ".join(title).encode()
        p.terminate()
        assert p.wait(30) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        held.close()
        held_file.close()
    body = log.read_text()
    assert "controllers [0] stopped (SIGTERM)" in body
    assert "INFO gcs.controller.host: mission mini loaded" in body  # its own logging, one line each


def test_a_forked_controller_reports_bad_arguments_and_signal_deaths(tmp_path: Path) -> None:
    log = tmp_path / "bad.log"
    p = fork_controller(["controller", str(MINI), "--assign", str(tmp_path / "missing.json")], log, ["bad"])
    assert p.wait(60) == 2
    assert "fwswarm controller:" in log.read_text() and "missing.json" in log.read_text()
    assert p.poll() == 2  # reaped once, remembered
    log2 = tmp_path / "killed.log"
    q = fork_controller(["controller", str(MINI), "--assign", str(_assignment(tmp_path)), "--groups", "0"], log2,
                        ["killed"])
    _wait_log(log2, "hosting 1 group controllers")
    q.kill()
    assert q.wait(30) == -signal.SIGKILL
    with pytest.raises(subprocess.TimeoutExpired):
        r = fork_controller(["controller", str(MINI), "--assign", str(_assignment(tmp_path)), "--groups", "0"],
                            tmp_path / "slow.log", ["slow"])
        try:
            r.wait(0.05)
        finally:
            r.kill()
            r.wait()
