"""Mission validation: one-line errors naming the field, and the paper missions load."""

from pathlib import Path

import pytest

from gcs.mission.load import load_mission, mission_from_mapping
from gcs.mission.schema import MissionError

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.mark.parametrize("name", ["paper-a-free", "paper-b-obstacles", "paper-c-breakdown"])
def test_paper_missions_load(name):
    m = load_mission(MISSIONS / f"{name}.yaml")
    assert m.n_uav == 360 and m.structure.n_groups == 40
    assert m.time.dt == 0.05 and m.time.t_end == 375.0


@pytest.mark.parametrize("doc, field", [
    ({"seed": -1}, "seed"),
    ({"bogus": 1}, "bogus"),
    ({"structure": {"a": 3}}, "structure.a"),
    ({"time": {"dt": 0}}, "time.dt"),
    ({"time": {"control_period": 0.07}}, "time.control_period"),
    ({"law": {"w1_mode": "x"}}, "law.w1_mode"),
    ({"law": {"eps": -1}}, "law.eps"),
    ({"law": {"nope": 1}}, "law.nope"),
    ({"planner": {"nope": 1}}, "planner.nope"),
    ({"planner": {"period": 0}}, "planner.period"),
    ({"planner": {"enabled": "yes"}}, "planner.enabled"),
    ({"planner": {"inside_gain": 2}}, "planner.inside_gain"),
    ({"time": {"stall_turn": 1}}, "time.stall_turn"),
    ({"airframe": {"v_min": 2.0}}, "airframe.v_min"),
    ({"obstacles": {"circles": [{"centre": [0, 0]}]}}, "obstacles.circles[0]"),
    ({"obstacles": {"random": {"radius": [3, 1]}}}, "obstacles.random.radius"),
    ({"breakdown": {"groups": [99]}}, "breakdown.groups"),
    ({"breakdown": {"t": 5.0, "t_window": 6.0}}, "breakdown.t_window"),
    ({"breakdown": {"t": 5.0, "middle": 4, "middle_pool": 2}}, "breakdown.middle_pool"),
    ({"time": {"neighbour_margin": -1}}, "time.neighbour_margin"),
    ({"mavlink": {"signing_passphrase_env": ""}}, "mavlink.signing_passphrase_env"),
    ({"observation": "perfect"}, "observation"),
])
def test_invalid_fields_are_named(doc, field):
    with pytest.raises(MissionError) as info:
        mission_from_mapping(doc, "m.yaml")
    msg = str(info.value)
    assert msg.startswith(f"m.yaml: {field}"), msg
    assert "\n" not in msg


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("time: [1,\n")
    with pytest.raises(MissionError, match="line 2"):
        load_mission(p)


def test_observation_defaults_to_ideal_and_takes_mavlink():
    assert mission_from_mapping({}, "m.yaml").observation == "ideal"
    assert mission_from_mapping({"observation": "mavlink"}, "m.yaml").observation == "mavlink"
