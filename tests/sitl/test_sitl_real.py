"""Proven against real ArduPlane SITL (``sitl`` marker): run when ``FWSWARM_SITL_BINARY`` names the ``arduplane`` SITL
binary (and the tests run as root, for the network namespace everything runs in); skipped with the reason otherwise.

The instances are started with the lines ``fwswarm sitl-lines`` prints (:mod:`sitl_swarm`), the ground side is
``fwswarm gcs`` as a user runs it, both in a namespace with only loopback up (SITL listens on every interface).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from sitl_swarm import ROOT, Netns, SitlSwarm, fly, mission_copy, plane_defaults, sitl_binary, sitl_lines_for

pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(sitl_binary() is None,
                       reason="FWSWARM_SITL_BINARY does not name an ArduPlane SITL binary (real-SITL tests)"),
    pytest.mark.skipif(os.geteuid() != 0, reason="a network namespace for SITL (it listens on every interface) "
                                                 "needs root"),
]

GROUND = ROOT / "tests" / "mavlink" / "sitl-ground.yaml"


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]


def _small(tmp_path: Path, **changes: Any) -> Path:
    """sitl-ground in 2 groups of 4 (8 instances), ground start."""
    data = yaml.safe_load(GROUND.read_text(encoding="utf-8"))
    data["name"] = "sitl-small"
    data["structure"] = {"a": 2, "b": 2, "block_size": [2, 2]}
    src = tmp_path / "src.yaml"
    src.write_text(yaml.safe_dump(data))
    return mission_copy(src, tmp_path, **changes)


def test_sitl_lines_start_arduplane_with_its_sysid_and_parameters(tmp_path: Path) -> None:
    """The printed lines start the real binary: it answers with the system id given and has the parameter file's
    values (read back over MAVLink from inside the namespace)."""
    binary = sitl_binary()
    assert binary is not None
    mission = _small(tmp_path)
    starts, _, parm = sitl_lines_for(mission, tmp_path)
    want = {ln.split()[0]: float(ln.split()[1]) for ln in parm.read_text().splitlines() if ln and ln[0] != "#"}
    probe = textwrap.dedent(f"""
        import json, sys, time
        from pymavlink import mavutil
        out = {{}}
        for i, port in ((0, 5760), (3, 5790)):
            c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{{port}}", source_system=250, autoreconnect=True)
            hb = c.wait_heartbeat(timeout=120)
            vals = {{}}
            for name in {sorted(want)!r}:
                for _ in range(10):
                    c.mav.param_request_read_send(hb.get_srcSystem(), 1, name.encode(), -1)
                    m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                    if m is not None and m.param_id == name:
                        vals[name] = m.param_value
                        break
            out[i] = {{"sysid": hb.get_srcSystem(), "params": vals}}
            c.close()
        print(json.dumps(out))
    """)
    with Netns() as ns:
        assert ns.links() == ["lo"]
        swarm = SitlSwarm(binary, plane_defaults(binary), starts[:4], tmp_path, ns)
        try:
            got = subprocess.run(ns.cmd([sys.executable, "-c", probe]), capture_output=True, text=True, timeout=400)
        finally:
            swarm.stop()
    assert got.returncode == 0, got.stderr[-2000:]
    res = json.loads(got.stdout)
    m = yaml.safe_load(mission.read_text())
    assert m["name"] == "sitl-small"
    for i, sysid in (("0", 1), ("3", 4)):  # aircraft i: its slot in its group + 1
        assert res[i]["sysid"] == sysid
        assert res[i]["params"] == pytest.approx(want), res[i]


def _check_flight(out: Path, n: int, missing: tuple[int, ...] = ()) -> dict[str, Any]:
    events = _events(out)
    kinds = [e["kind"] for e in events]
    lost = [e for e in events if e["kind"] == "vehicle_lost"]
    assert sorted(e["who"] for e in lost) == sorted(missing), lost
    assert "controller_lost" not in kinds and "breakdown" not in kinds, events
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "end" and metrics["collisions"] == []
    links = metrics["vehicle_links"]
    assert links["vehicle_link_packets_lost"] == 0, links  # TCP on loopback loses nothing: neither may we
    assert all(g["member_packets_lost"] == 0 for g in metrics["controllers"]["groups"].values())
    from gcs.report.outputs import load_trajectory

    tr = load_trajectory(out / "trajectory.npz")
    alive = tr.f("alive")[-1] > 0.5
    assert int(alive.sum()) == n - len(missing) and not alive[list(missing)].any()
    assert np.isfinite(tr.pos[-1][alive]).all()
    return metrics


def test_ground_start_on_real_sitl_takes_off_and_flies(tmp_path: Path) -> None:
    mission = _small(tmp_path, t_end=30.0)
    res = fly(mission, tmp_path, settle_s=5.0)
    out = Path(res["out"])
    assert res["returncode"] == 0, res["stderr_tail"]
    assert res["netns_links"] == ["lo"] and len(res["sitl_alive_at_end"]) == 8
    _check_flight(out, 8)
    up = [e for e in _events(out) if e["kind"] == "airborne"]
    assert sorted(e["who"] for e in up) == [0, 1]


def test_one_instance_not_started_is_named_and_the_others_fly(tmp_path: Path) -> None:
    mission = _small(tmp_path, t_end=20.0, bringup_timeout=45.0)
    res = fly(mission, tmp_path, skip=frozenset({5}), settle_s=5.0)
    out = Path(res["out"])
    assert res["returncode"] == 0, res["stderr_tail"]
    named = [e for e in _events(out) if e["kind"] == "vehicle_lost"]
    assert [(e["who"], e["detail"]) for e in named] == [(5, "aircraft 5 (tcp:127.0.0.1:5810): no heartbeat for 45 s")]
    _check_flight(out, 8, missing=(5,))
