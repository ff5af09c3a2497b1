"""The mission JSON Schema (``fwswarm schema``, ``missions/mission.schema.json``) and the pydantic models behind it.

* the committed schema file is what the models generate today, and ``fwswarm schema`` prints it;
* every mission file names the schema on its first line (the ``yaml-language-server`` comment, its relative
  path resolving to the committed file) and validates against it with ``jsonschema`` (an independent
  validator), ``scale:`` and ``join:`` sections included; unknown keys and wrong types are refused;
* every field in the schema has a description, with the units of :data:`gcs.mission.scale.UNITS`;
* the choices the schema lists for a string field are the ones its dataclass accepts.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from gcs.cli.schema import schema_text
from gcs.mission.load import mission_from_mapping
from gcs.mission.model import CHOICES, mission_json_schema
from gcs.mission.scale import UNITS
from gcs.mission.schema import MissionError

ROOT = Path(__file__).resolve().parent.parent
SCHEMA_FILE = ROOT / "missions" / "mission.schema.json"
MISSION_FILES = sorted([*(ROOT / "missions").glob("*.yaml"), *(ROOT / "tests").glob("**/*.yaml")])
COMMENT = re.compile(r"^# yaml-language-server: \$schema=(\S+)$")


@pytest.fixture(scope="module")
def validator() -> jsonschema.protocols.Validator:
    schema = json.loads(SCHEMA_FILE.read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def test_committed_schema_is_what_the_models_generate() -> None:
    assert SCHEMA_FILE.read_text() == schema_text(), "regenerate: fwswarm schema --out missions/mission.schema.json"


def test_fwswarm_schema_prints_it(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "gcs.cli", "schema"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == SCHEMA_FILE.read_text()
    bad = subprocess.run([sys.executable, "-m", "gcs.cli", "schema", "--out", str(tmp_path / "no" / "x.json")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "cannot write" in bad.stderr, bad.stderr


def test_fwswarm_schema_check_loads_missions(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("time: {t_end: soon}\n")
    good = ROOT / "tests" / "mavlink" / "mini.yaml"
    out = subprocess.run([sys.executable, "-m", "gcs.cli", "schema", "--check", str(good), str(bad)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert out.stdout.splitlines() == [f"{good}: ok", f"{bad}: time.t_end: must be a number, got 'soon'"]


@pytest.mark.parametrize("path", MISSION_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_mission_file_names_the_schema_and_validates(path: Path, validator: Any) -> None:
    first = path.read_text().splitlines()[0]
    m = COMMENT.match(first)
    assert m, f"{path}: first line must be '# yaml-language-server: $schema=...', got {first!r}"
    assert (path.parent / m.group(1)).resolve() == SCHEMA_FILE
    data = yaml.safe_load(path.read_text())
    errors = [f"{'.'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(data)]
    assert not errors, errors


def test_the_schema_covers_scale_and_join(validator: Any) -> None:
    used = set()
    for path in MISSION_FILES:
        used |= set(yaml.safe_load(path.read_text()))
    assert {"scale", "join", "mavlink", "baseline", "obstacles", "breakdown", "structure", "time"} <= used
    pinned = {"time": {"dt": 0.1, "control_period": 0.1}, "law": {"u_r_max": ".inf"}}
    data = {"scale": {"length": 40, "speed": 55, "pinned": pinned},
            "join": [{"t": 5.0, "at": [1.0, 2.0], "velocity": [0.24, 0.32], "block": [1, 1], "block_size": [3, 3]}],
            "breakdown": {"t": ".inf"}, "airframe": {"a_v_max": float("inf")}, "baseline": {"c2_alpha": None}}
    assert not list(validator.iter_errors(data))
    mission_from_mapping(data, "m.yaml")  # and the loader takes it too


@pytest.mark.parametrize("doc, where", [
    ({"bogus": 1}, ""),
    ({"time": {"t_edn": 3}}, "time"),
    ({"scale": {"length": 2, "speed": 1, "pinned": {"time": {"dtt": 1}}}}, "scale.pinned.time"),
    ({"join": [{"t": 5.0, "at": [0, 0], "colour": "red"}]}, "join.0"),
    ({"law": {"nope": 1}}, "law"),
])
def test_the_schema_refuses_an_unknown_key(doc: dict[str, Any], where: str, validator: Any) -> None:
    errors = list(validator.iter_errors(doc))
    assert errors and all("Additional properties" in e.message for e in errors)
    assert {".".join(map(str, e.absolute_path)) for e in errors} == {where}
    with pytest.raises(MissionError, match="unknown"):
        mission_from_mapping(doc, "m.yaml")


@pytest.mark.parametrize("doc", [
    {"time": {"t_end": "soon"}}, {"seed": -1}, {"method": "pso"}, {"structure": {"a": 3}}, {"law": {"w1_mode": "x"}},
    {"planner": {"enabled": "yes"}}, {"mavlink": {"clock": "fast"}}, {"join": [{"t": 5.0}]},
    {"scale": {"length": 2}}, {"areas": {"A": [0, 1, 0]}}, {"obstacles": {"circles": [{"centre": [0, 0]}]}},
])
def test_the_schema_refuses_what_the_loader_refuses(doc: dict[str, Any], validator: Any) -> None:
    assert list(validator.iter_errors(doc))
    with pytest.raises(MissionError):
        mission_from_mapping(doc, "m.yaml")


def _properties(schema: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    out = []
    for model, sub in [("MissionFile", schema), *schema["$defs"].items()]:
        for key, prop in sub.get("properties", {}).items():
            out.append((model, key, prop))
    return out


def test_every_field_is_described_with_its_units() -> None:
    schema = mission_json_schema()
    props = _properties(schema)
    assert len(props) > 150
    for model, key, prop in props:
        ref = prop.get("$ref", "#/$defs/-").split("/")[-1]
        desc = prop.get("description") or schema["$defs"].get(ref, {}).get("description", "")
        assert desc.strip(), f"{model}.{key} has no description"
    by_name = {m: {k: p for mm, k, p in props if mm == m} for m, _, _ in props}
    for section, cls in (("Time", "TimeConfig"), ("Law", "LawParams"), ("Airframe", "AirframeLimits"),
                         ("Metrics", "MetricConfig"), ("Planner", "PlannerParams"), ("Baseline", "OlfatiParams")):
        table = next(t for c, t in UNITS.items() if c.__name__ == cls)
        for key, (unit, _) in table.items():
            desc = by_name[f"{section}Section"][key]["description"]
            if unit.text != "-":
                assert f"({unit.text})" in desc or f"Units: {unit.text}." in desc, (section, key, desc)


@pytest.mark.parametrize("cls, key", sorted(CHOICES, key=lambda ck: (ck[0].__name__, ck[1])),
                         ids=lambda x: getattr(x, "__name__", x))
def test_listed_choices_are_the_dataclass_ones(cls: type, key: str) -> None:
    for value in CHOICES[(cls, key)]:
        assert getattr(cls(**{key: value}), key) == value
    with pytest.raises(ValueError):
        cls(**{key: "no-such-choice" if isinstance(CHOICES[(cls, key)][0], str) else 7})
