"""The pydantic mission loader is a drop-in for the hand-written validator it replaced (issue 14).

``tests/data/mission_baseline.json`` was written by the hand-written validator (commit b050253) with
``python tests/test_mission_baseline.py --write tests/data/mission_baseline.json`` (run with that commit's
environment). It holds, for every mission file of the repository, a canonical dump of the loaded ``Mission``
(every field with its Python type; numpy arrays by dtype, shape and a hash of their bytes), and, for every
invalid input of :data:`INVALID`, the one-line error. The tests here load the same files and inputs with
today's loader and compare: the same Mission value for value and type for type, and the same message, except
for the inputs listed in :data:`CHANGED` (where the new validator is stricter or words it differently, on
purpose).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
BASELINE = ROOT / "tests" / "data" / "mission_baseline.json"
MISSION_FILES = sorted([*(ROOT / "missions").glob("*.yaml"), *(ROOT / "tests").glob("**/*.yaml")])
BASELINE_FILES = [p for p in MISSION_FILES if "data" not in p.relative_to(ROOT).parts]
"""The mission files that existed when the baseline was written (tests/data holds recorded missions added later)."""

_J = {"t": 30.0, "at": [0.0, -60.0]}
INVALID: dict[str, Any] = {
    "top-list": [1, 2],
    "top-unknown": {"bogus": 1},
    "name-empty": {"name": ""},
    "name-int": {"name": 5},
    "seed-neg": {"seed": -1},
    "seed-bool": {"seed": True},
    "seed-float": {"seed": 1.5},
    "method": {"method": "pso"},
    "description": {"description": 3},
    "observation": {"observation": "perfect"},
    "section-not-mapping": {"time": [1, 2]},
    "structure-unknown": {"structure": {"c": 1}},
    "structure-a-odd": {"structure": {"a": 3}},
    "structure-b-str": {"structure": {"b": "x"}},
    "structure-a-bool": {"structure": {"a": True}},
    "structure-block-size": {"structure": {"block_size": [3]}},
    "structure-block-size-0": {"structure": {"block_size": [3, 0]}},
    "structure-rows-only": {"structure": {"block_rows": [3, 3]}},
    "structure-rows-bad": {"structure": {"block_rows": [3, -1], "block_cols": [3, 3]}},
    "structure-rows-odd": {"structure": {"block_rows": [3, 3, 3], "block_cols": [3, 3]}},
    "structure-spacing-len": {"structure": {"spacing": [1.5]}},
    "structure-spacing-str": {"structure": {"spacing": [1.5, "x"]}},
    "structure-spacing-neg": {"structure": {"spacing": [1.5, -1]}},
    "reference-unknown": {"reference": {"centre": [0, 0]}},
    "reference-both": {"reference": {"start": [0, 0], "start_centre": [0, 0]}},
    "reference-velocity": {"reference": {"velocity": [0.2]}},
    "reference-start": {"reference": {"start": "x"}},
    "reference-start-nan": {"reference": {"start": [0, float("nan")]}},
    "reference-start-inf": {"reference": {"start": [0, "inf"]}},
    "areas-unknown": {"areas": {"C": [0, 1, 0, 1]}},
    "areas-len": {"areas": {"A": [0, 1, 0]}},
    "areas-order": {"areas": {"B": [1, 0, 0, 1]}},
    "areas-str": {"areas": {"A": [0, 1, "y", 2]}},
    "time-unknown": {"time": {"t_edn": 3}},
    "time-t_end-str": {"time": {"t_end": "soon"}},
    "time-dt-0": {"time": {"dt": 0}},
    "time-dt-neg": {"time": {"dt": -1}},
    "time-dt-inf": {"time": {"dt": "inf"}},
    "time-cp": {"time": {"control_period": 0.07}},
    "time-command": {"time": {"command": "thrust"}},
    "time-log-every-float": {"time": {"log_every": 2.0}},
    "time-log-every-0": {"time": {"log_every": 0}},
    "time-stall-turn": {"time": {"stall_turn": 1}},
    "time-margin": {"time": {"neighbour_margin": -1}},
    "time-t_end-small": {"time": {"t_end": 0.01}},
    "obstacles-unknown": {"obstacles": {"squares": []}},
    "obstacles-circle-not-mapping": {"obstacles": {"circles": [5]}},
    "obstacles-circle-missing": {"obstacles": {"circles": [{"centre": [0, 0]}]}},
    "obstacles-circle-unknown": {"obstacles": {"circles": [{"centre": [0, 0], "radius": 1, "h": 2}]}},
    "obstacles-circle-radius": {"obstacles": {"circles": [{"centre": [0, 0], "radius": 0}]}},
    "obstacles-circle-centre": {"obstacles": {"circles": [{"centre": [0], "radius": 1}]}},
    "obstacles-random-not-mapping": {"obstacles": {"random": 3}},
    "obstacles-random-unknown": {"obstacles": {"random": {"number": 3}}},
    "obstacles-random-count": {"obstacles": {"random": {"count": -1}}},
    "obstacles-random-radius-order": {"obstacles": {"random": {"radius": [3, 1]}}},
    "obstacles-random-radius-0": {"obstacles": {"random": {"radius": [0, 1]}}},
    "obstacles-random-arc": {"obstacles": {"random": {"arc": [1]}}},
    "obstacles-random-gap": {"obstacles": {"random": {"min_gap": -1}}},
    "airframe-unknown": {"airframe": {"v_mid": 1}},
    "airframe-vmin": {"airframe": {"v_min": 2.0}},
    "airframe-neg": {"airframe": {"r_min": -1}},
    "airframe-str": {"airframe": {"w_max": "fast"}},
    "airframe-inf-v": {"airframe": {"v_max": "inf"}},
    "breakdown-unknown": {"breakdown": {"when": 3}},
    "breakdown-groups": {"breakdown": {"groups": [99]}},
    "breakdown-groups-str": {"breakdown": {"groups": "all"}},
    "breakdown-middle": {"breakdown": {"middle": 41}},
    "breakdown-middle-str": {"breakdown": {"middle": "x"}},
    "breakdown-pool": {"breakdown": {"t": 5.0, "middle": 4, "middle_pool": 2}},
    "breakdown-pool-big": {"breakdown": {"middle_pool": 50}},
    "breakdown-window": {"breakdown": {"t": 5.0, "t_window": 6.0}},
    "breakdown-t-neg": {"breakdown": {"t": -5.0}},
    "initial-unknown": {"initial": {"jitter": 1}},
    "initial-speed-order": {"initial": {"speed": [0.6, 0.2]}},
    "initial-speed-len": {"initial": {"speed": [0.6]}},
    "initial-jitter-str": {"initial": {"position_jitter": "x"}},
    "metrics-unknown": {"metrics": {"d_col": 1}},
    "metrics-d_coll-0": {"metrics": {"d_coll": 0}},
    "metrics-prox-empty": {"metrics": {"proximity_d": []}},
    "metrics-prox-neg": {"metrics": {"proximity_d": [0.2, -1]}},
    "metrics-window-str": {"metrics": {"window": "x"}},
    "law-unknown": {"law": {"nope": 1}},
    "law-w1": {"law": {"w1_mode": "x"}},
    "law-eps": {"law": {"eps": -1}},
    "law-eta": {"law": {"eta": 1.5}},
    "law-margins": {"law": {"body_margin_uav": 2.0}},
    "law-sign": {"law": {"consensus_sign": 2}},
    "law-not-mapping": {"law": 3},
    "planner-unknown": {"planner": {"nope": 1}},
    "planner-period": {"planner": {"period": 0}},
    "planner-enabled": {"planner": {"enabled": "yes"}},
    "planner-inside": {"planner": {"inside_gain": 2}},
    "planner-angle": {"planner": {"angle_step_deg": 100}},
    "baseline-unknown": {"baseline": {"c3": 1}},
    "baseline-ab": {"baseline": {"a": 6, "b": 5}},
    "baseline-h": {"baseline": {"h_alpha": 1.5}},
    "safety-unknown": {"safety": {"nope": 1}},
    "safety-n-turn": {"safety": {"n_turn": 1}},
    "safety-enabled": {"safety": {"enabled": "on"}},
    "safety-substep": {"safety": {"substep": 2.0}},
    "mavlink-unknown": {"mavlink": {"speed": 1}},
    "mavlink-adapter": {"mavlink": {"adapter": "x"}},
    "mavlink-profile": {"mavlink": {"profile": "px4"}},
    "mavlink-clock": {"mavlink": {"clock": "fast"}},
    "mavlink-position": {"mavlink": {"position": "ned"}},
    "mavlink-traffic": {"mavlink": {"traffic": "all"}},
    "mavlink-timing": {"mavlink": {"timing": "gps"}},
    "mavlink-start": {"mavlink": {"start": "runway"}},
    "mavlink-start-ground-clock": {"mavlink": {"start": "ground", "timing": "arrival"}},
    "mavlink-start-ground-timing": {"mavlink": {"start": "ground", "clock": "realtime"}},
    "mavlink-start-ground-join": {"mavlink": {"start": "ground", "clock": "realtime", "timing": "arrival"},
                                  "join": [_J]},
    "mavlink-signing": {"mavlink": {"signing_passphrase_env": ""}},
    "mavlink-signing-int": {"mavlink": {"signing_passphrase_env": 5}},
    "join-not-list": {"join": {"t": 1}},
    "join-not-mapping": {"join": [5]},
    "join-unknown": {"join": [{**_J, "colour": "red"}]},
    "join-missing-t": {"join": [{"at": [0.0, -60.0]}]},
    "join-missing-at": {"join": [{"t": 30.0}]},
    "join-t-str": {"join": [{**_J, "t": "later"}]},
    "join-t-late": {"join": [{**_J, "t": 400.0}]},
    "join-t-grid": {"join": [{**_J, "t": 30.01}]},
    "join-at": {"join": [{**_J, "at": [1]}]},
    "join-speed": {"join": [{**_J, "velocity": [5.0, 0.0]}]},
    "join-block-outside": {"join": [{**_J, "block": [9, 1]}]},
    "join-block-short": {"join": [{**_J, "block": [1]}]},
    "join-block-occupied": {"join": [{**_J, "block": [1, 2]}]},
    "join-block-size": {"join": [{**_J, "block": [1, 1], "block_size": [3, 2]}]},
    "join-block-size-free": {"join": [{**_J, "block_size": [2, 2]}]},
    "join-block-twice": {"join": [{**_J, "block": [1, 1]}, {"t": 60.0, "at": [-30.0, -20.0], "block": [1, 1]}]},
    "join-overlap": {"join": [_J, {"t": 32.0, "at": [0.5, -60.0]}]},
    "join-near-formation": {"join": [{"t": 30.0, "at": [32.2, 4.6]}]},
    "join-near-circle": {"join": [_J], "obstacles": {"circles": [{"centre": [1.0, -61.0], "radius": 1.0}]}},
    "scale-not-mapping": {"scale": -1},
    "scale-length-0": {"scale": {"length": 0, "speed": 1}},
    "scale-speed-neg": {"scale": {"length": 2, "speed": -3}},
    "scale-length-str": {"scale": {"length": "big", "speed": 1}},
    "scale-missing-speed": {"scale": {"length": 2}},
    "scale-unknown": {"scale": {"length": 2, "speed": 1, "time": 3}},
    "scale-pinned-not-mapping": {"scale": {"length": 2, "speed": 1, "pinned": [1]}},
    "scale-pinned-section": {"scale": {"length": 2, "speed": 1, "pinned": {"structure": {}}}},
    "scale-pinned-time-not-mapping": {"scale": {"length": 2, "speed": 1, "pinned": {"time": 3}}},
    "scale-pinned-unknown": {"scale": {"length": 2, "speed": 1, "pinned": {"time": {"dtt": 1}}}},
    "scale-pinned-law-unknown": {"scale": {"length": 2, "speed": 1, "pinned": {"law": {"nope": 1}}}},
    "scale-pinned-dt": {"scale": {"length": 2, "speed": 1, "pinned": {"time": {"dt": -1}}}},
    "scale-pinned-cp": {"scale": {"length": 2, "speed": 1, "pinned": {"time": {"control_period": 0.07}}}},
    "scale-pinned-c4": {"scale": {"length": 2, "speed": 1, "pinned": {"law": {"c4": -1}}}},
    "scale-pinned-vmin": {"scale": {"length": 2, "speed": 1, "pinned": {"airframe": {"v_min": 5}}}},
    "scale-pinned-d_coll": {"scale": {"length": 2, "speed": 1, "pinned": {"metrics": {"d_coll": "x"}}}},
    "scale-pinned-d_coll-0": {"scale": {"length": 2, "speed": 1, "pinned": {"metrics": {"d_coll": 0}}}},
    "scale-pinned-speed": {"scale": {"length": 2, "speed": 1, "pinned": {"initial": {"speed": [3, 1]}}}},
    "scale-and-bad-time": {"scale": {"length": 2, "speed": 1}, "time": {"dt": 0}},
}
"""Invalid inputs (mission mappings), each with one thing wrong, by label."""

CHANGED: dict[str, str] = {
    # the hand-written validator named the file twice here
    "law-not-mapping": "m.yaml: law: must be a mapping, got int",
    # the field's type is checked before the dataclass's __post_init__: the message names the key as a path
    "safety-enabled": "m.yaml: safety.enabled: must be true or false, got 'on'",
    # issue 18 added the safety layer's refine, escape_horizon, fine_turn, turn_bias, horizon_path and shrink keys
    "safety-unknown": "m.yaml: safety.nope: unknown parameter (known: d_obstacle, d_uav, enabled, escape_horizon, "
                      "fine_turn, horizon, horizon_path, n_turn, refine, shrink, speed_tau, substep, turn_bias)",
    # issue 18 added the planner's gap keys (pinch_gap, gap_single, gap_single_range, pinch_lane; all off)
    "planner-unknown": "m.yaml: planner.nope: unknown parameter (known: angle_step_deg, avoid_failed, clearance, "
                       "detour_velocity, enabled, failed_radius, gap_single, gap_single_range, give_way_clear, "
                       "give_way_horizon, give_way_pitch, inside_gain, let_through_error, look, min_error, "
                       "offset_rate, period, pinch_gap, pinch_lane, plan_range, progress, rejoin_error, release_s, "
                       "stuck_s)",
    # issue 15 added the bring-up keys to the mavlink section: the list of allowed keys names them
    "mavlink-unknown": "m.yaml: mavlink.speed: unknown key (allowed: adapter, bringup_timeout, clock, position, profile, "
                       "require_all, signing_passphrase_env, start, timing, traffic)",
}
"""Labels of :data:`INVALID` whose message is not the hand-written validator's, with today's message (why: in
the test's comment)."""


ADDED_SINCE: dict[str, Any] = {"mavlink_bringup_timeout": 60.0, "mavlink_require_all": False, "pinch_gap": 0.0,
                               "gap_single": 0.0, "gap_single_range": 0.0, "pinch_lane": 0.0}
"""Fields added after the baseline was written (issue 15's bring-up keys; issue 18's planner gap keys), with their
defaults: left out of the comparison when they hold the default, so every file that does not set them still
compares."""


CHANGED_SINCE = {"safety"}
"""Mission sections whose defaults changed on purpose after the baseline was written (issue 18: the safety layer
on by default, d_uav 0.45 m, 0.05 s samples, and its ``refine`` key): left out of the comparison; how they load
is tested in ``tests/test_safety.py`` and ``tests/test_mission_schema.py``."""


EDITED_SINCE: dict[str, dict[str, float]] = {
    "missions/arduplane-field.yaml": {"mate_radius": 30.0},
    "tests/mavlink/sitl-ground.yaml": {"mate_radius": 30.0},
}
"""Mission files edited on purpose after the baseline was written: the law fields each one now pins (issue 15: a
group-mate joins the obstacle set within 30 m against real ArduPlane, ``docs/scale.md``), left out of the
comparison and checked for their new values instead."""


def _without_law_fields(dump: str, names: Any) -> str:
    for name in names:
        dump = re.sub(rf"{name}=[a-z]+:[^,)]*, ", "", dump)
    return dump


def canonical(x: Any) -> str:
    """A text that changes when any field of ``x`` changes value or Python type (arrays: dtype, shape, bytes)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        inner = ", ".join(f"{f.name}={canonical(getattr(x, f.name))}" for f in dataclasses.fields(x)
                          if not (f.name in ADDED_SINCE and getattr(x, f.name) == ADDED_SINCE[f.name])
                          and not (f.name in CHANGED_SINCE and type(x).__name__ == "Mission"))
        return f"{type(x).__name__}({inner})"
    if isinstance(x, np.ndarray):
        return f"ndarray({x.dtype}, {x.shape}, {hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()[:16]})"
    if isinstance(x, (tuple, list)):
        return f"{type(x).__name__}[{', '.join(canonical(v) for v in x)}]"
    return f"{type(x).__name__}:{x!r}"


def _loader() -> tuple[Any, Any, type]:
    try:  # today's layout
        from gcs.mission.load import load_mission, mission_from_mapping
        from gcs.mission.schema import MissionError
    except ImportError:  # the flat gcs/ of commit b050253
        from gcs.mission import MissionError, load_mission, mission_from_mapping  # type: ignore[no-redef]
    return load_mission, mission_from_mapping, MissionError


def _paper_a(extra: dict[str, Any]) -> dict[str, Any]:
    import yaml

    data = yaml.safe_load((ROOT / "missions" / "paper-a-free.yaml").read_text())
    data.update(extra)
    return data


def _error(label: str) -> str:
    _, from_mapping, error = _loader()
    doc = INVALID[label]
    data = _paper_a(doc) if label.startswith(("join", "mavlink-start-ground-join")) else doc
    try:
        from_mapping(data, "m.yaml")
    except error as exc:
        return str(exc)
    return "<no error>"


def _relative(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def _loaded(p: Path) -> str:
    """The canonical dump of mission file ``p`` loaded (its ``source`` relative to the checkout)."""
    load, _, _ = _loader()
    return canonical(dataclasses.replace(load(p), source=_relative(p)))


def write_baseline(out: Path) -> None:
    """Write the baseline file with the loader importable here (run with the pre-change environment)."""
    doc = {"missions": {_relative(p): _loaded(p) for p in MISSION_FILES},
           "errors": {label: _error(label) for label in INVALID}}
    out.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")


@pytest.fixture(scope="module")
def baseline() -> dict[str, Any]:
    return json.loads(BASELINE.read_text())


@pytest.mark.parametrize("path", BASELINE_FILES, ids=_relative)
def test_every_mission_loads_to_the_same_mission(path: Path, baseline: dict[str, Any]) -> None:
    assert _relative(path) in baseline["missions"], "a new mission file: add it to the baseline"
    stored = re.sub(r"safety=SafetyParams\([^()]*\), ", "", baseline["missions"][_relative(path)])  # CHANGED_SINCE
    edited = EDITED_SINCE.get(_relative(path), {})
    assert _without_law_fields(_loaded(path), edited) == _without_law_fields(stored, edited)
    if edited:
        load, _, _ = _loader()
        law = load(path).law
        assert {k: getattr(law, k) for k in edited} == edited


@pytest.mark.parametrize("label", sorted(INVALID))
def test_every_error_message_is_the_same(label: str, baseline: dict[str, Any]) -> None:
    got = _error(label)
    assert "\n" not in got and got.startswith("m.yaml: ") or label == "top-list"
    want = CHANGED.get(label, baseline["errors"][label])
    assert got == want


if __name__ == "__main__":
    if sys.argv[1:2] != ["--write"] or len(sys.argv) != 3:
        sys.exit("usage: python tests/test_mission_baseline.py --write OUT.json")
    write_baseline(Path(sys.argv[2]))
