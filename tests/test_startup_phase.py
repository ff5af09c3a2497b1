"""The ground station says what a run waits for before t = 0 (sans-I/O): vehicles identified, controllers heard
and assigned, aircraft in GUIDED, then frame 0; nothing once the first frame has closed."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from gcs.mission.load import load_mission
from gcs.station.core import GroundStation, StationConfig
from protocol.dialects import fwswarm as fwd

MINI = Path(__file__).resolve().parent / "mavlink" / "mini.yaml"


def _status(g: int, assigned: int) -> fwd.MAVLink_fwswarm_group_status_message:
    return fwd.MAVLink_fwswarm_group_status_message(0, g, fwd.FWSWARM_CONTROLLER_BRINGUP, assigned, 9, 0, 0, 0, 0,
                                                    0, 0, 0, 0)


def test_phase_counts_each_step_of_the_bring_up() -> None:
    st = GroundStation(load_mission(MINI), StationConfig(rate=20.0, lockstep=True))
    n, g = st.n, st.n_groups
    assert st.startup_phase() == f"identifying vehicles: 0 / {n}; controllers heard 0 / {g}"
    for i in range(n - 1):
        st.identify(i, int(st.local[i]) + 1, 0xF10000 + i)
    assert st.startup_phase().startswith(f"identifying vehicles: {n - 1} / {n}")
    st.identify(n - 1, int(st.local[n - 1]) + 1, 0xF10000 + n - 1)
    assert st.startup_phase().startswith(f"starting controllers: 0 / {g} heard (each loads its compiled kernels")
    st.on_controller_message(0, _status(0, 1), "ctl0", 1.0)
    st.on_controller_message(1, _status(1, 0), "ctl1", 1.0)
    assert st.startup_phase() == f"assigning blocks: 1 / {g} controllers assigned; 0 / {n} aircraft in GUIDED"
    st.on_controller_message(1, _status(1, 1), "ctl1", 1.5)
    st.poll(2.0)
    assert st.first_ticks()
    assert st.startup_phase().startswith(f"bringing up: 0 / {n} aircraft in GUIDED; waiting for frame 0")
    for i in range(5):
        st.on_vehicle_message(i, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                               mav.MAV_MODE_FLAG_SAFETY_ARMED, 15,
                                                               mav.MAV_STATE_ACTIVE, 3))
    st.on_vehicle_message(5, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                           0, 11, mav.MAV_STATE_ACTIVE, 3))  # RTL: not counted
    assert st.startup_phase().startswith(f"bringing up: 5 / {n} aircraft in GUIDED")
    snap = st.snapshot(wall_time=3.0, realtime_factor=0.0, msgs_in_per_s=0.0, msgs_out_per_s=0.0, loss=0.0)
    assert snap.phase == st.startup_phase()
    st.closed = 0  # the first frame closed: flying, nothing to wait for
    assert st.startup_phase() == ""


def test_cold_kernel_cache_is_detected_and_said(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import hashlib
    import os

    import vehicle_sim
    from gcs.cli.run import _starting_lines, jit_cache_cold

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert jit_cache_cold()
    assert _starting_lines(360)(12.4) == ("fwswarm run: starting the vehicle simulator (360 aircraft): compiling "
                                          "kernels (first run after an install or a code change; a minute or more, "
                                          "once); 12 s")
    src = os.path.dirname(os.path.abspath(vehicle_sim.__file__))
    sub = tmp_path / f"vehicle_sim_{hashlib.sha1(src.encode()).hexdigest()}"
    sub.mkdir()
    (sub / "model.fleet_step-1.py311.nbi").write_bytes(b"x")
    assert not jit_cache_cold()
    assert "loading compiled kernels; 3 s" in _starting_lines(360)(3.0)


def test_kernel_cache_is_keyed_by_the_compiled_sources() -> None:
    """The cache directory's hash covers the compiled sources (it was the hash of nothing after the re-layout)."""
    import hashlib

    from gcs.engine.jitcache import jit_source_hash

    assert jit_source_hash() != hashlib.sha256(b"").hexdigest()[:16]


def test_each_process_builds_only_its_own_command_parser() -> None:
    """``fwswarm run``'s parser loads neither numba nor the station; the word that names the command is found
    after the options; an unknown or missing command still gets every command (argparse's own message)."""
    import subprocess
    import sys

    from gcs.cli.main import _command_of

    assert _command_of(["-vv", "run", "m.yaml"]) == "run"
    assert _command_of(["--", "run"]) is None and _command_of(["-v"]) is None
    code = ("import sys; from gcs.cli.main import build_parser; p = build_parser('run'); "
            "a = p.parse_args(['run', 'm.yaml', '--tlog', 'none']); "
            "assert a.tlog == 'none' and a.command == 'run', a; "
            "heavy = [m for m in ('numba', 'scipy', 'gcs.station.host', 'gcs.station.core') if m in sys.modules]; "
            "assert not heavy, heavy; "
            "assert len(build_parser('nonsense')._subparsers._group_actions[0].choices) > 5")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
