"""``missions/arduplane-field.yaml``: 36 simulated ArduPlanes (the ``arduplane`` profile) at field scale.

The mission file is checked against ArduPlane's parameters (``tests/data/arduplane-guided/params.json``),
and a reduced run (120 s instead of 300, lockstep instead of real time) flies it through ``fwswarm run``
with real processes and real MAVLink over UDP: the controllers pick the ArduPlane adapter themselves,
nothing collides, the fence is passed, and the groups are back in formation at the end.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from run_helpers import fwswarm_run

from gcs.mission.load import load_mission
from gcs.report.outputs import load_trajectory
from protocol.dialects import fwswarm as fwd
from swarm.airframe import G0

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "arduplane-field.yaml"
PARAMS = json.loads((ROOT / "tests" / "data" / "arduplane-guided" / "params.json").read_text())


def test_the_field_mission_is_at_arduplane_scale() -> None:
    m = load_mission(MISSION)
    assert m.scale == (40.0, 55.0) and m.n_uav == 36 and m.structure.n_groups == 4
    assert m.spacing == (60.0, 60.0)
    assert (m.mavlink_adapter, m.mavlink_profile, m.mavlink_clock) == ("auto", "arduplane", "realtime")
    assert m.time.dt == m.time.control_period == 0.1  # GUIDED at 10 Hz, as measured
    a = m.airframe
    assert PARAMS["AIRSPEED_MIN"] <= a.v_min < a.v_max <= PARAMS["AIRSPEED_MAX"]
    cruise = math.hypot(*m.pr)
    assert cruise == pytest.approx(PARAMS["AIRSPEED_CRUISE"])
    # the turn the law may ask for: inside what the bank limit gives at ArduPlane's worst measured 57 %
    assert a.w_max < 0.57 * G0 * math.tan(math.radians(PARAMS["ROLL_LIMIT_DEG"])) / cruise
    assert cruise / a.w_max == pytest.approx(100.0, rel=0.01)  # the ~100 m turn radius
    assert len(m.obstacles.circles) == 1
    from gcs.mission.vehicles import sim_config_from_mission

    cfg = sim_config_from_mission(m)
    assert cfg.adsb_radius >= m.law.search_radius(a.v_max)  # the traffic covers what the law reacts to


def test_the_field_mission_flies_over_mavlink_with_the_arduplane_adapter(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = fwswarm_run(MISSION, out, "--clock", "lockstep", "--t-end", "120", timeout=720)
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["transport"] == "mavlink" and m["clock"] == "lockstep" and m["n_uav"] == 36
    groups = m["controllers"]["groups"]
    assert [g["adapter"] for g in groups.values()] == [fwd.FWSWARM_ADAPTER_ARDUPLANE] * 4
    assert all(g["rejected"] == 0 for g in groups.values())  # ArduPlane accepted every command
    truth = json.loads((out / "sim_truth.json").read_text())
    assert truth["collisions"] == [] and m["gamma"] == 1.0
    mission = load_mission(MISSION)
    tr = load_trajectory(out / "trajectory.npz")
    assert tr.t[-1] > 119.0
    pos = tr.pos
    # separation between every pair over the whole run (the simulator's own collision check above is at
    # d_coll = 16 m; measured: 38 m at the fence)
    d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=3)
    d[:, np.arange(36), np.arange(36)] = np.inf
    assert np.nanmin(d) > 1.5 * mission.metrics.d_coll
    # the fence: approached (within the obstacle set's look-ahead reach) and kept clear of
    (cx, cy, r), = tr.obstacles
    gap = np.hypot(pos[..., 0] - cx, pos[..., 1] - cy) - r
    assert mission.metrics.r_uav < np.nanmin(gap) < 60.0
    # back in formation at the end: every aircraft within a quarter spacing of its slot (measured 7.8 m)
    err = np.linalg.norm(pos[-1] - tr.qr[-1] - tr.slot, axis=1)
    assert err.max() < 15.0 and err.mean() < 5.0, (err.max(), err.mean())
