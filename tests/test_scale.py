"""Real scale (``scale: {length: L, speed: V}``, :mod:`gcs.mission.scale`, ``docs/scale.md``).

Three kinds of test:

* the table: every field of every mission dataclass has declared units, :func:`scale_mission` multiplies
  each field by exactly the factor its units give, and ``docs/scale.md`` holds the table the code uses;
* the analysis: a scaled mission flown in-process is the image of the unscaled one, x'(t') = L x(t) at
  t' = (L / V) t. At L and L / V powers of two the image is *bit-exact*: multiplying by a power of two
  is exact in binary floating point and commutes with +, -, *, / (and sqrt, for powers of four), and every
  transcendental function gets the same dimensionless argument, so any parameter scaled by a wrong
  factor -- or any constant of the law that hides a unit -- shows up as a difference. At other factors
  (L = V = 55; L = 10, V = 2) every operation rounds differently, and the swarm is chaotic at that level
  (near misses amplify a 1e-16 difference), so the comparison holds over a short horizon only, before
  the round-off has grown: 10 s of the paper mission, where it is still below 1e-9 of the path length;
* loading: bad ``scale`` values and pins are one-line :class:`MissionError` s naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.engine.runner import run_mission
from gcs.mission.load import load_mission, mission_from_mapping
from gcs.mission.scale import MPS2, PER_M2, PER_S, UNITS, S, scale_mission, units_markdown
from gcs.mission.schema import Mission, MissionError

ROOT = Path(__file__).resolve().parent.parent
PAPER_B = ROOT / "missions" / "paper-b-obstacles.yaml"
PAPER_C = ROOT / "missions" / "paper-c-breakdown.yaml"


def _short(m: Mission, t_end: float, **sections: dict[str, Any]) -> Mission:
    """``m`` flown for ``t_end`` s with some fields of its sections replaced."""
    out = dataclasses.replace(m, time=dataclasses.replace(m.time, t_end=t_end))
    for name, values in sections.items():
        out = dataclasses.replace(out, **{name: dataclasses.replace(getattr(out, name), **values)})
    return out


# ---------------------------------------------------------------- the table ---------------------------


def _dataclass_types(obj: Any, seen: set[type]) -> set[type]:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        seen.add(type(obj))
        for f in dataclasses.fields(obj):
            _dataclass_types(getattr(obj, f.name), seen)
    return seen


def test_every_field_of_every_mission_class_has_declared_units() -> None:
    """A parameter added to any mission dataclass without a declared unit fails here (and scale_mission
    refuses to scale a mission that has one)."""
    m = load_mission(PAPER_C)
    reachable = _dataclass_types(m, set())
    assert reachable <= set(UNITS), f"classes without a units table: {reachable - set(UNITS)}"
    for cls, table in UNITS.items():
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in table]
        stale = [n for n in table if n not in names]
        assert not missing, f"{cls.__name__}: no units declared for {missing} (gcs/mission/scale.py UNITS)"
        assert not stale, f"{cls.__name__}: units declared for fields that do not exist: {stale}"


def test_factors_of_the_units() -> None:
    L, V = 3.0, 7.0
    assert MPS2.factor(L, V) == pytest.approx(V * V / L) and MPS2.factor_text == "V^2/L"
    assert PER_S.factor(L, V) == pytest.approx(V / L) and PER_S.factor_text == "V/L"
    assert S.factor(L, V) == pytest.approx(L / V) and S.factor_text == "L/V"
    assert PER_M2.factor(L, V) == pytest.approx(1 / L**2) and PER_M2.factor_text == "1/L^2"
    assert UNITS[type(load_mission(PAPER_B).law)]["slot_gain"][0].factor(L, V) == pytest.approx((V / L) ** 2)


def _check_scaled(a: Any, b: Any, L: float, V: float, where: str) -> int:
    """Assert ``b`` is ``a`` with every field times its declared factor; returns the number of fields checked."""
    n = 0
    table = UNITS[type(a)]
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        path = f"{where}.{f.name}"
        if type(x) in UNITS:
            n += _check_scaled(x, y, L, V, path)
            continue
        n += 1
        if path == "mission.scale":
            assert y == (x[0] * L, x[1] * V), path
            continue
        k = table[f.name][0].factor(L, V)
        if x is None or isinstance(x, (str, bool)):
            assert y == x, path
        elif isinstance(x, np.ndarray) or isinstance(x, tuple):
            xa = np.asarray(x, dtype=float) if not isinstance(x, np.ndarray) or x.dtype.kind == "f" else x
            if xa.dtype.kind == "f":
                np.testing.assert_allclose(np.asarray(y, dtype=float), xa * k, rtol=1e-12, err_msg=path)
            else:
                np.testing.assert_array_equal(np.asarray(y), xa, err_msg=path)
        elif isinstance(x, int) and k == 1.0:
            assert y == x and type(y) is type(x), path
        else:
            assert math.isclose(y, x * k, rel_tol=1e-12) or (math.isinf(x) and y == x), (path, x, y, k)
    return n


@pytest.mark.parametrize("path", [PAPER_B, PAPER_C])
def test_scale_mission_multiplies_every_field_by_its_declared_factor(path: Path) -> None:
    m = load_mission(path)
    m = dataclasses.replace(m, baseline=dataclasses.replace(m.baseline, c2_alpha=3.0))  # a number, not None
    L, V = 3.0, 7.0  # every factor L^a (L/V)^b differs for the units used
    s = scale_mission(m, L, V)
    n = _check_scaled(m, s, L, V, "mission")
    assert n > 150
    assert m.law.eps == 0.1 and m.scale == (1.0, 1.0)  # pure: the input is untouched


def test_scale_one_is_the_identity_and_scales_compose() -> None:
    m = load_mission(PAPER_B)
    one = scale_mission(m, 1, 1)
    for f in dataclasses.fields(Mission):
        if f.name not in ("structure", "scale"):
            assert getattr(one, f.name) == getattr(m, f.name), f.name
    np.testing.assert_array_equal(one.structure.slot, m.structure.slot)
    assert one.scale == (1.0, 1.0)
    twice = scale_mission(scale_mission(m, 2.0, 4.0), 8.0, 0.5)
    once = scale_mission(m, 16.0, 2.0)
    assert twice.scale == once.scale == (16.0, 2.0)
    assert twice.law == once.law and twice.time == once.time and twice.airframe == once.airframe


def test_docs_hold_the_table_the_code_uses() -> None:
    doc = (ROOT / "docs" / "scale.md").read_text(encoding="utf-8")
    assert units_markdown() in doc, "docs/scale.md: regenerate the table with python -m gcs.mission.scale"


# ---------------------------------------------------------------- the analysis ------------------------


_VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "defaults": {},
    # every optional term of law (41), the setpoint path, the stall turn, the safety filter and a breakdown
    # with the planner's give-way lanes: each has constants whose units must be right
    "options": {
        "law": {"give_way_gain": 0.3, "slide_gain": 0.5, "slide_side": "ltm", "lookahead_mode": "cpa",
                "ltm_mode": "continuous", "lambda_normalised": True, "w1_mode": "hybrid", "aircraft_gain": 0.0},
        "time": {"command": "setpoint", "stall_turn": True},
        "safety": {"enabled": True},
        "airframe": {"a_v_max": 2.0},
        "breakdown": {"t": 3.0, "t_nominal": 3.0, "groups": (12, 17)},
        "baseline": {"gamma_bounded": False},
    },
}


def _fly_pair(method: str, variant: str, L: float, V: float, t_end: float) -> tuple[Any, Any]:
    m0 = _short(load_mission(PAPER_B).with_method(method), t_end, **_VARIANTS[variant])
    m1 = scale_mission(m0, L, V)
    # the same progress chunks in steps: a chunk boundary rebuilds the neighbour lists, which changes the
    # order of sums (round-off) -- gcs.engine.runner.run_mission's chunk_s is simulated seconds
    return run_mission(m0), run_mission(m1, chunk_s=5.0 * L / V)


@pytest.mark.parametrize("method", ["ltm", "olfati-saber"])
@pytest.mark.parametrize("variant", sorted(_VARIANTS))
@pytest.mark.parametrize("L,V", [(64.0, 8.0), (4.0, 8.0)])
def test_scaled_flight_is_the_bit_exact_image_at_power_of_two_factors(method: str, variant: str, L: float,
                                                                       V: float) -> None:
    r0, r1 = _fly_pair(method, variant, L, V, 20.0)
    T = L / V
    np.testing.assert_array_equal(r1.t, r0.t * T)
    np.testing.assert_array_equal(r1.qr, r0.qr * L)
    np.testing.assert_array_equal(r1.log[:, :, :2], r0.log[:, :, :2] * np.float32(L))  # x, y (float32 log)
    np.testing.assert_array_equal(r1.path, r0.path * L)
    np.testing.assert_array_equal(r1.detour, r0.detour * np.float32(L))
    assert r1.min_separation == r0.min_separation * L
    assert [(e.t, e.i, e.j, e.kind) for e in r1.collisions] == [(e.t * T, e.i, e.j, e.kind) for e in r0.collisions]
    assert r0.path.max() > 5.0  # the aircraft did fly


@pytest.mark.parametrize("method", ["ltm", "olfati-saber"])
@pytest.mark.parametrize("L,V", [(55.0, 55.0), (10.0, 2.0)])
def test_scaled_flight_is_the_image_within_round_off(method: str, L: float, V: float) -> None:
    """10 s of scenario b: the float64 path lengths agree to 1e-9 relative, the logged (float32) positions
    to float32 resolution; neither holds for a mis-scaled parameter (eps not scaled: checked)."""
    r0, r1 = _fly_pair(method, "defaults", L, V, 10.0)
    np.testing.assert_allclose(r1.t, r0.t * (L / V), rtol=1e-12)
    assert np.abs(r1.path / L - r0.path).max() < 1e-9 * r0.path.max()
    pos0 = r0.log[:, :, :2].astype(float)
    pos1 = r1.log[:, :, :2].astype(float) / L
    assert np.abs(pos1 - pos0).max() < 4e-7 * np.abs(pos0).max()
    # the same comparison fails for a mission whose sigma-norm parameter was not scaled
    m0 = _short(load_mission(PAPER_B).with_method(method), 10.0)
    bad = scale_mission(m0, L, V)
    bad = dataclasses.replace(bad, law=dataclasses.replace(bad.law, eps=m0.law.eps),
                              baseline=dataclasses.replace(bad.baseline, eps=m0.baseline.eps))
    rb = run_mission(bad, chunk_s=5.0 * L / V)
    assert np.abs(rb.path / L - r0.path).max() > 1e-6 * r0.path.max()


# ---------------------------------------------------------------- loading -----------------------------


def _mapping(**extra: Any) -> dict[str, Any]:
    return {"name": "s", "structure": {"a": 2, "b": 2}, **extra}


def test_scale_section_is_applied_at_load_time() -> None:
    m = mission_from_mapping(_mapping(scale={"length": 40, "speed": 55}), "x.yaml")
    plain = mission_from_mapping(_mapping(), "x.yaml")
    assert m.scale == (40.0, 55.0)
    assert m.spacing == (60.0, 60.0) and m.structure.dx == 60.0
    assert m.time.dt == pytest.approx(0.05 * 40 / 55) and m.airframe.v_max == pytest.approx(55.0)
    assert m.law.eps == pytest.approx(0.1 / 1600) and m.law.unit_time == pytest.approx(40 / 55)
    np.testing.assert_allclose(m.structure.slot, plain.structure.slot * 40)


def test_pinned_values_replace_the_scaled_ones_exactly() -> None:
    m = mission_from_mapping(_mapping(scale={"length": 40, "speed": 55, "pinned": {
        "time": {"dt": 0.1, "control_period": 0.1, "t_end": 300},
        "airframe": {"v_min": 10, "v_max": 30}, "law": {"c4": 0.2}, "initial": {"speed": [20, 24]}}}), "x.yaml")
    assert (m.time.dt, m.time.control_period, m.time.t_end) == (0.1, 0.1, 300.0)
    assert (m.airframe.v_min, m.airframe.v_max, m.law.c4, m.initial.speed) == (10.0, 30.0, 0.2, (20.0, 24.0))
    assert m.airframe.r_min == pytest.approx(0.5 * 40)  # not pinned: scaled
    assert m.time.tau_v == pytest.approx(0.05 * 40 / 55)


@pytest.mark.parametrize("scale,message", [
    (-1, "x.yaml: scale: must be a mapping {length: L, speed: V}, got int"),
    ({"length": 0, "speed": 1}, "x.yaml: scale.length: must be a positive number, got 0"),
    ({"length": 2, "speed": -3}, "x.yaml: scale.speed: must be a positive number, got -3"),
    ({"length": "big", "speed": 1}, "x.yaml: scale.length: must be a number, got 'big'"),
    ({"length": float("nan"), "speed": 1}, "x.yaml: scale.length: must be finite, got nan"),
    ({"length": 2}, "x.yaml: scale.speed: missing (scale needs both length and speed)"),
    ({"length": 2, "speed": 1, "time": 3}, "x.yaml: scale.time: unknown key (allowed: length, pinned, speed)"),
    ({"length": 2, "speed": 1, "pinned": {"structure": {}}}, "x.yaml: scale.pinned.structure: unknown key"),
    ({"length": 2, "speed": 1, "pinned": {"time": {"dtt": 1}}}, "x.yaml: scale.pinned.time.dtt: unknown key"),
    ({"length": 2, "speed": 1, "pinned": {"time": {"dt": -1}}}, "x.yaml: scale.pinned.time: time.dt: must be a "
                                                                "positive number"),
    ({"length": 2, "speed": 1, "pinned": {"time": {"control_period": 0.07}}}, "x.yaml: scale.pinned.time: "
                                                                              "time.control_period: must be a "
                                                                              "positive multiple"),
    ({"length": 2, "speed": 1, "pinned": {"law": {"c4": -1}}}, "x.yaml: scale.pinned.law.c4: must be >= 0"),
    ({"length": 2, "speed": 1, "pinned": {"airframe": {"v_min": 5}}}, "x.yaml: scale.pinned.airframe: "
                                                                      "airframe.v_min (5.0) must be below v_max"),
    ({"length": 2, "speed": 1, "pinned": {"metrics": {"d_coll": "x"}}}, "x.yaml: scale.pinned.metrics.d_coll: "
                                                                        "must be a number"),
])
def test_bad_scale_values_are_one_line_mission_errors(scale: Any, message: str) -> None:
    with pytest.raises(MissionError) as exc:
        mission_from_mapping(_mapping(scale=scale), "x.yaml")
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(message), text


@pytest.mark.parametrize("mv,message", [
    ({"profile": "px4"}, "x.yaml: mavlink.profile: must be fwswarm, arduplane or arduplane-sitl, got 'px4'"),
    ({"clock": "fast"}, "x.yaml: mavlink.clock: must be lockstep or realtime, got 'fast'"),
    ({"position": "ned"}, "x.yaml: mavlink.position: must be local or global, got 'ned'"),
    ({"traffic": "all"}, "x.yaml: mavlink.traffic: must be members or relay, got 'all'"),
    ({"timing": "gps"}, "x.yaml: mavlink.timing: must be frames or arrival, got 'gps'"),
])
def test_bad_mavlink_profile_or_clock(mv: dict[str, str], message: str) -> None:
    with pytest.raises(MissionError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        mission_from_mapping(_mapping(mavlink=mv), "x.yaml")


def test_scaled_join_flight_is_the_bit_exact_image() -> None:
    """A late-joining group (``join:``: launch time, point and velocity scale as a time, a length and a speed)."""
    m0 = load_mission(Path(__file__).parent / "mavlink" / "mini-join.yaml")
    m0 = dataclasses.replace(m0, time=dataclasses.replace(m0.time, t_end=15.0))
    L, V = 4.0, 8.0
    m1 = scale_mission(m0, L, V)
    assert m1.join[0].t == m0.join[0].t * L / V and m1.join[0].at == tuple(x * L for x in m0.join[0].at)
    r0, r1 = run_mission(m0), run_mission(m1, chunk_s=5.0 * L / V)
    np.testing.assert_array_equal(r1.log[:, :, :2], r0.log[:, :, :2] * np.float32(L))
    assert np.isfinite(r0.log[-1, -9:, 0]).all() and r0.path[-9:].min() > 1.0  # the joiners flew
