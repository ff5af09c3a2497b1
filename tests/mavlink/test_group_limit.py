"""A mission with more groups than MAVLink's system ids allow is refused before anything starts, by every command
that would fly it over MAVLink (each group's controller has its own system id on the station's network); the
in-process path takes it. (Found at 5 184 aircraft in 576 groups: the station ended with a traceback after 6 s.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gcs.mission.load import load_mission
from gcs.mission.schema import MAVLINK_MAX_GROUPS, mavlink_group_problem

ROOT = Path(__file__).resolve().parents[2]


def _mission(tmp_path: Path, a: int, b: int) -> Path:
    data = yaml.safe_load((ROOT / "missions" / "paper-a-free.yaml").read_text(encoding="utf-8"))
    data["structure"]["a"], data["structure"]["b"] = a, b
    path = tmp_path / f"groups-{a * b}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_limit_is_the_controllers_system_ids() -> None:
    assert MAVLINK_MAX_GROUPS == 254
    assert mavlink_group_problem(254, "m.yaml") is None
    why = mavlink_group_problem(255, "m.yaml")
    assert why is not None and why.startswith("m.yaml: structure: 255 groups") and "at most 254 groups" in why


@pytest.mark.parametrize("argv", [
    ["run", "--no-dashboard", "--no-figures"],
    ["sim", "--observation", "mavlink", "--no-figures"],
    ["gcs", "--no-dashboard", "--no-figures", "--vehicles", "udpout:127.0.0.1:9"],
])
def test_too_many_groups_for_mavlink_are_refused_up_front(tmp_path: Path, argv: list[str]) -> None:
    mission = _mission(tmp_path, 16, 32)  # 256 groups of 9
    assert load_mission(str(mission)).structure.n_groups == 256
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "gcs.cli.main", argv[0], str(mission), *argv[1:], "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "256 groups" in lines[0] and "at most 254 groups" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()  # nothing started, nothing written


def test_the_largest_mission_mavlink_takes_passes_the_check(tmp_path: Path) -> None:
    mission = _mission(tmp_path, 2, 254)  # 254 groups
    m = load_mission(str(mission))
    assert m.structure.n_groups == 254 and mavlink_group_problem(m.structure.n_groups, str(mission)) is None
