"""The mission file format as pydantic v2 models: what a mission YAML file may say, field by field.

:class:`MissionFile` is one mission file: every section is a frozen model that forbids unknown keys, every
field has its type, its default and a description with its units, and :func:`mission_json_schema` is the
JSON Schema of the whole (``fwswarm schema``, ``missions/mission.schema.json``; editors complete and check
mission files with it). :mod:`gcs.mission.load` validates a parsed YAML mapping into a ``MissionFile`` and
builds the runtime :class:`gcs.mission.schema.Mission` from it (the checks that need the built structure:
breakdown group ids, the join groups' blocks and launch layouts).

Theory of operation: a value is checked by the function of its field's type (``PlainValidator``), which
raises :func:`fail` with the reason the hand-written validator gave, word for word, e.g. ``must be a
number, got 'soon'``; every section's ``mode="before"`` validator rejects a value that is not a mapping and
an unknown key (``unknown key (allowed: ...)``) before its fields are looked at. :func:`first_error` turns
the first error of a ``ValidationError`` into the one line ``SOURCE: dotted.path: reason``. The sections
that are dataclasses at run time (``time``, ``initial``, ``metrics``, ``airframe`` and the parameter sets
``law``, ``planner``, ``baseline``, ``safety``) are generated from those dataclasses' fields, types, defaults
and attribute docstrings (:func:`section_models`), with the units of :data:`gcs.mission.scale.UNITS`, so the
file format cannot drift from them; their range checks stay in the dataclasses (``__post_init__``), which
the section's ``mode="after"`` validator runs (:func:`build_section`).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import textwrap
from collections.abc import Callable
from functools import partial
from typing import Annotated, Any, ClassVar, NoReturn

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    WithJsonSchema,
    create_model,
)
from pydantic import model_validator as _model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.scale import UNITS
from gcs.mission.schema import OBSERVATIONS, InitialConfig, MetricConfig, TimeConfig
from swarm.limits import AirframeLimits
from swarm.params import (
    D_MODES,
    LTM_FRAMES,
    LTM_MODES,
    NEIGHBOUR_SETS,
    W1_MODES,
    LawParams,
    OlfatiParams,
    PlannerParams,
    SafetyParams,
    params_from_mapping,
)

__all__ = ["MissionFile", "SectionError", "fail", "first_error", "build_section", "mission_json_schema",
           "section_models", "CHOICES", "PINNED"]

_ERROR = "mission"
"""Type of the pydantic errors this module raises (:func:`fail`)."""


def fail(reason: str, at: str = "", whole: bool = False) -> NoReturn:
    """Raise the validation error ``reason`` (one line) for the value being validated.

    Args:
        reason: what is wrong, e.g. ``must be a number, got 'soon'``.
        at: a suffix of the value's path, e.g. ``[1]`` (a list element) or ``.block_cols`` (a key of a mapping).
        whole: ``reason`` already starts with the path (a dataclass's own message, e.g. ``time.dt: ...``).
    """
    raise PydanticCustomError(_ERROR, "{reason}", {"reason": reason, "at": at, "whole": whole})


def _path(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out.lstrip(".")


def first_error(exc: ValidationError, source: str) -> str:
    """The first error of ``exc`` as one line: ``SOURCE: dotted.path: reason`` (``SOURCE: reason`` at the top)."""
    err = exc.errors(include_url=False)[0]
    ctx = err.get("ctx") or {}
    if err["type"] != _ERROR:  # not raised by this module's validators (defence in depth)
        reason, at, whole = " ".join(str(err["msg"]).split()), "", False
    else:
        reason, at, whole = str(ctx["reason"]), str(ctx["at"]), bool(ctx["whole"])
    path = (_path(tuple(err["loc"])) + at).lstrip(".")
    if whole or not path:
        return f"{source}: {reason}"
    return f"{source}: {path}: {reason}"


# ---- value checks (the messages of the hand-written validator, word for word) ----------------------------------

_INF = ("inf", "infinity", ".inf")


def _number(val: Any, *, positive: bool = False, nonneg: bool = False, allow_inf: bool = False,
            at: str = "") -> float:
    if isinstance(val, str) and val.strip().lower() in _INF:
        val = math.inf
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        fail(f"must be a number, got {val!r}", at)
    f = float(val)
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        fail(f"must be finite, got {val!r}", at)
    if positive and not f > 0:
        fail(f"must be a positive number, got {val!r}", at)
    if nonneg and not f >= 0:
        fail(f"must be >= 0, got {val!r}", at)
    return f


def _positive_after(val: Any) -> float:
    """A number, then positive (the message shows the converted float, as the metrics check did)."""
    f = _number(val)
    if not f > 0:
        fail(f"must be a positive number, got {f!r}")
    return f


def _param_number(val: Any) -> Any:
    """A parameter-set number: int or float as written (``inf`` strings: math.inf); ranges: the dataclass's."""
    if isinstance(val, str) and val.strip().lower() in _INF:
        return math.inf
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        fail(f"must be a number, got {val!r}")
    return val


def _param_optional(val: Any) -> Any:
    return None if val is None else _param_number(val)


def _pair(val: Any, *, ordered: bool = False, positive: bool = False) -> tuple[float, float]:
    if not isinstance(val, (list, tuple)) or len(val) != 2:
        fail(f"must be a list of 2 numbers, got {val!r}")
    a, b = (_number(x, at=f"[{i}]") for i, x in enumerate(val))
    if ordered and a > b:
        fail(f"lower bound {a} exceeds upper bound {b}")
    if positive and (a <= 0 or b <= 0):
        fail(f"must be positive, got {[a, b]}")
    return a, b


def _optional_pair(val: Any) -> tuple[float, float] | None:
    return None if val is None else _pair(val)


def _area(val: Any) -> tuple[float, float, float, float]:
    if not isinstance(val, list) or len(val) != 4:
        fail(f"must be [x_min, x_max, y_min, y_max], got {val!r}")
    x0, x1, y0, y1 = (_number(x, at=f"[{i}]") for i, x in enumerate(val))
    if x0 >= x1 or y0 >= y1:
        fail(f"min must be below max, got {[x0, x1, y0, y1]}")
    return x0, x1, y0, y1


def _numbers(val: Any) -> tuple[float, ...]:
    if not isinstance(val, (list, tuple)) or not val:
        fail(f"must be a non-empty list of numbers, got {val!r}")
    return tuple(_number(x, nonneg=True, at=f"[{i}]") for i, x in enumerate(val))


def _is_int(val: Any) -> bool:
    return isinstance(val, int) and not isinstance(val, bool)


def _boolean(val: Any) -> bool:
    if not isinstance(val, bool):
        fail(f"must be true or false, got {val!r}")
    return val


def _integer(val: Any) -> int:
    if not _is_int(val):
        fail(f"must be an integer, got {val!r}")
    return int(val)


def _nonneg_int(val: Any) -> int:
    if not _is_int(val) or val < 0:
        fail(f"must be a non-negative integer, got {val!r}")
    return int(val)


def _even_int(val: Any) -> int:
    if not _is_int(val) or val < 2 or val % 2:
        fail(f"must be an even integer >= 2 (eq 4), got {val!r}")
    return int(val)


def _block_size(val: Any) -> tuple[int, int]:
    if not isinstance(val, list) or len(val) != 2 or not all(_is_int(x) and x > 0 for x in val):
        fail(f"must be [n_l, m_k] positive integers, got {val!r}")
    return int(val[0]), int(val[1])


def _block_list(val: Any) -> tuple[int, ...]:
    if not isinstance(val, list) or not val or not all(isinstance(x, int) and x > 0 for x in val):
        fail(f"must be a non-empty list of positive integers, got {val!r}")
    return tuple(val)


def _ints2(val: Any, what: str) -> tuple[int, int] | None:
    if val is None:
        return None
    if not isinstance(val, (list, tuple)) or len(val) != 2 or not all(_is_int(x) and x > 0 for x in val):
        fail(f"must be {what} (two positive integers), got {val!r}")
    return int(val[0]), int(val[1])


def _group_ids(val: Any) -> tuple[int, ...]:
    val = val or []
    if not isinstance(val, list) or not all(_is_int(g) for g in val):
        fail(f"must be a list of group ids, got {val!r}")
    return tuple(val)


def _as_given(val: Any) -> Any:
    return val


def _name(val: Any) -> str | None:
    if val is None:
        return None
    if not isinstance(val, str) or not val:
        fail(f"must be a non-empty string, got {val!r}")
    return val


def _text(val: Any) -> str:
    if not isinstance(val, str):
        fail("must be a string")
    return val


def _one_of(val: Any, options: tuple[str, ...], words: str) -> str:
    if val not in options:
        fail(f"must be {words}, got {val!r}")
    return str(val)


def _mavlink_choice(options: tuple[str, ...]) -> Callable[[Any], str]:
    """``must be a, b or c, got 'x'`` (the mavlink section's wording)."""
    words = ", ".join(options[:-1]) + " or " + options[-1]
    return partial(_one_of, options=options, words=words)


def _env_name(val: Any) -> str | None:
    if val is not None and (not isinstance(val, str) or not val.strip()):
        fail(f"must be an environment variable name, got {val!r}")
    return val


def _list_of(val: Any, what: str) -> Any:
    if val is None:
        return ()
    if not isinstance(val, list):
        fail(f"must be a list of {what}, got {type(val).__name__}")
    return val


# ---- JSON Schema pieces ------------------------------------------------------------------------------------------

_NUM: dict[str, Any] = {"type": "number"}
_INF_TEXT: dict[str, Any] = {"type": "string", "pattern": r"^\s*\.?[iI][nN][fF]([iI][nN][iI][tT][yY])?\s*$"}
_NUM_INF: dict[str, Any] = {"anyOf": [_NUM, _INF_TEXT]}
_POS: dict[str, Any] = {"type": "number", "exclusiveMinimum": 0}
_NONNEG: dict[str, Any] = {"type": "number", "minimum": 0}
_NONNEG_INF: dict[str, Any] = {"anyOf": [_NONNEG, _INF_TEXT]}
_INT: dict[str, Any] = {"type": "integer"}
_NONNEG_INT: dict[str, Any] = {"type": "integer", "minimum": 0}
_BOOL: dict[str, Any] = {"type": "boolean"}
_STR: dict[str, Any] = {"type": "string"}


def _array(items: dict[str, Any], n: int | None = None, *, min_items: int = 1) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": items, "minItems": n if n is not None else min_items}
    if n is not None:
        out["maxItems"] = n
    return out


def _nullable(s: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [s, {"type": "null"}]}


def _choices(options: tuple[Any, ...]) -> dict[str, Any]:
    return {"enum": list(options)}


Number = Annotated[float, PlainValidator(_number), WithJsonSchema(_NUM)]
PositiveNumber = Annotated[float, PlainValidator(partial(_number, positive=True)), WithJsonSchema(_POS)]
NonNegNumber = Annotated[float, PlainValidator(partial(_number, nonneg=True)), WithJsonSchema(_NONNEG)]
NonNegNumberOrInf = Annotated[float, PlainValidator(partial(_number, nonneg=True, allow_inf=True)),
                              WithJsonSchema(_NONNEG_INF)]
Pair = Annotated[tuple[float, float], PlainValidator(_pair), WithJsonSchema(_array(_NUM, 2))]
OptionalPair = Annotated[tuple[float, float] | None, PlainValidator(_optional_pair),
                         WithJsonSchema(_nullable(_array(_NUM, 2)))]
OrderedPair = Annotated[tuple[float, float], PlainValidator(partial(_pair, ordered=True)),
                        WithJsonSchema(_array(_NUM, 2))]
PositivePair = Annotated[tuple[float, float], PlainValidator(partial(_pair, positive=True)),
                         WithJsonSchema(_array(_POS, 2))]
Area = Annotated[tuple[float, float, float, float], PlainValidator(_area), WithJsonSchema(_array(_NUM, 4))]
NonNegInt = Annotated[int, PlainValidator(_nonneg_int), WithJsonSchema(_NONNEG_INT)]
EvenInt = Annotated[int, PlainValidator(_even_int), WithJsonSchema({"type": "integer", "minimum": 2, "multipleOf": 2})]
BlockSize = Annotated[tuple[int, int], PlainValidator(_block_size),
                      WithJsonSchema(_array({"type": "integer", "minimum": 1}, 2))]
BlockList = Annotated[tuple[int, ...] | None, PlainValidator(_block_list),
                      WithJsonSchema(_array({"type": "integer", "minimum": 1}))]
_IDX2 = _nullable(_array({"type": "integer", "minimum": 1}, 2))
BlockIndex = Annotated[tuple[int, int] | None, PlainValidator(partial(_ints2, what="[l, k]")), WithJsonSchema(_IDX2)]
JoinBlockSize = Annotated[tuple[int, int] | None, PlainValidator(partial(_ints2, what="[n_l, m_k]")),
                          WithJsonSchema(_IDX2)]
GroupIds = Annotated[tuple[int, ...], PlainValidator(_group_ids),
                     WithJsonSchema(_nullable(_array({"type": "integer", "minimum": 0}, min_items=0)))]
GroupCount = Annotated[int, PlainValidator(_as_given), WithJsonSchema(_NONNEG_INT)]
"""Checked against the structure's group count once it is built (:mod:`gcs.mission.load`)."""


def _choice_type(options: tuple[str, ...], check: Callable[[Any], str]) -> Any:
    return Annotated[str, PlainValidator(check), WithJsonSchema(_choices(options))]


ADAPTERS = ("auto", "speed_yawrate", "velocity", "arduplane")
PROFILES = ("fwswarm", "arduplane", "arduplane-sitl")
METHODS = ("ltm", "olfati-saber")


# ---- sections written by hand ------------------------------------------------------------------------------------


class _Section(BaseModel):
    """A mapping in a mission file: ``None`` is an empty one, any other non-mapping and any unknown key is refused."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    not_mapping: ClassVar[str] = "must be a mapping, got {type}"
    unknown: ClassVar[str] = "unknown key (allowed: {names})"
    none_is_empty: ClassVar[bool] = True
    required: ClassVar[tuple[str, ...]] = ()
    missing: ClassVar[str] = ""
    missing_at_key: ClassVar[bool] = True

    @_model_validator(mode="before")
    @classmethod
    def _mapping(cls, data: Any) -> Any:
        if data is None and cls.none_is_empty:
            return {}
        if not isinstance(data, dict):
            fail(cls.not_mapping.format(type=type(data).__name__))
        names = cls.model_fields
        for key in data:
            if key not in names:
                fail(cls.unknown.format(names=", ".join(sorted(names))), at=f".{key}")
        for key in cls.required:
            if key not in data:
                fail(cls.missing, at=f".{key}" if cls.missing_at_key else "")
        return data


def _part(cls: type[BaseModel]) -> Any:
    """A section field: the section's defaults when the file leaves it out, described by the section's docstring."""
    return Field(default_factory=lambda: cls.model_validate({}), description=" ".join((cls.__doc__ or "").split()))


class StructureSection(_Section):
    """The structure matrix (eq. 4): ``a`` x ``b`` blocks of ``block_size`` UAVs in a checkerboard (the blocks with
    l + k odd hold a group, the others are reserved for groups that join later), or explicit block sizes."""

    block_rows: BlockList = Field(None, description="Explicit heights (UAVs) of the block rows, an even number of "
                                                    "them; with block_cols instead of a, b and block_size.")
    block_cols: BlockList = Field(None, description="Explicit widths (UAVs) of the block columns (with block_rows).")
    a: EvenInt = Field(8, description="Number of block rows (even, eq. 4).")
    b: EvenInt = Field(10, description="Number of block columns (even, eq. 4).")
    block_size: BlockSize = Field((3, 3), description="[n_l, m_k]: UAVs per block row and column (a group).")
    spacing: PositivePair = Field((1.5, 1.5), description="Slot spacing [dx, dy] (m).")

    @_model_validator(mode="after")
    def _both_lists(self) -> StructureSection:
        if ("block_rows" in self.model_fields_set) != ("block_cols" in self.model_fields_set):
            key = "block_cols" if "block_rows" in self.model_fields_set else "block_rows"
            fail("must be a non-empty list of positive integers, got []", at=f".{key}")
        return self


class ReferenceSection(_Section):
    """The virtual leader q^r: where it starts and its constant velocity p^r (ENU)."""

    velocity: Pair = Field((0.24, 0.32), description="p^r = [vx, vy] (m/s, ENU).")
    start: OptionalPair = Field(None, description="q^r(0) = [x, y] (m, ENU); or start_centre.")
    start_centre: OptionalPair = Field(None, description="Centre of the formation at t = 0 = [x, y] (m, ENU); "
                                                         "default [25, -5]; or start.")

    @_model_validator(mode="after")
    def _one_start(self) -> ReferenceSection:
        if self.start is not None and self.start_centre is not None:
            fail("give either start (q^r(0)) or start_centre (formation centre), not both")
        return self


class AreasSection(_Section):
    """The start area A and the goal area B, each [x_min, x_max, y_min, y_max] (m, ENU)."""

    A: Area = Field((0.0, 50.0, -30.0, 20.0), description="Area A: [x_min, x_max, y_min, y_max] (m, ENU).")
    B: Area = Field((90.0, 140.0, 90.0, 140.0), description="Area B: [x_min, x_max, y_min, y_max] (m, ENU).")


class CircleSection(_Section):
    """An explicit circular obstacle."""

    not_mapping: ClassVar[str] = "must be a mapping with centre and radius"
    none_is_empty: ClassVar[bool] = False
    required: ClassVar[tuple[str, ...]] = ("centre", "radius")
    missing: ClassVar[str] = "needs both centre and radius"
    missing_at_key: ClassVar[bool] = False

    centre: Pair = Field(description="Centre [x, y] (m, ENU).")
    radius: PositiveNumber = Field(description="Radius (m).")


class RandomObstaclesSection(_Section):
    """A seeded random field of circles along the route (``docs/algorithm.md``, section 6)."""

    not_mapping: ClassVar[str] = "must be a mapping"

    count: NonNegInt = Field(0, description="Number of random circles.")
    radius: OrderedPair = Field((1.0, 3.0), description="Uniform radius range [min, max] (m).")
    arc: OrderedPair = Field((45.0, 105.0), description="Uniform range of the centre's arc length along the route "
                                                        "from the formation centre at t = 0 (m).")
    lateral: OrderedPair = Field((-15.0, 15.0), description="Uniform range of the centre's lateral offset from the "
                                                            "route (m).")
    min_gap: NonNegNumber = Field(8.0, description="Minimum distance between random centres (m).")

    @_model_validator(mode="after")
    def _radii(self) -> RandomObstaclesSection:
        if self.radius[0] <= 0:
            fail(f"radii must be positive, got {list(self.radius)}", at=".radius")
        return self


class ObstaclesSection(_Section):
    """Circular obstacles: an explicit list and/or a seeded random layout."""

    circles: Annotated[tuple[CircleSection, ...], BeforeValidator(partial(_list_of, what="{centre, radius} mappings"))] = (
        Field((), description="Explicit circles, each {centre: [x, y], radius} (m)."))
    random: RandomObstaclesSection = _part(RandomObstaclesSection)


class BreakdownSection(_Section):
    """Scenario c: groups that stop obeying at ``t`` and fly east at v_min."""

    t: NonNegNumberOrInf = Field(math.inf, description="Breakdown time (s); inf (the default): no breakdown. The "
                                                       "centre of the window when t_window > 0.")
    groups: GroupIds = Field((), description="Explicit ids of the groups that fail.")
    middle: GroupCount = Field(0, description="Number of groups near the formation centre that fail (added to "
                                              "groups).")
    t_window: NonNegNumber = Field(0.0, description="Half-width (s) of the seeded uniform draw of the breakdown time "
                                                    "around t; 0: exactly t.")
    middle_pool: GroupCount = Field(0, description="If larger than middle: the middle failing groups are a seeded "
                                                   "draw among the middle_pool groups closest to the centre.")

    @_model_validator(mode="after")
    def _window(self) -> BreakdownSection:
        if math.isfinite(self.t) and self.t_window > self.t:
            fail(f"must not exceed t={self.t} (no breakdown before t = 0), got {self.t_window}", at=".t_window")
        return self


class MavlinkSection(_Section):
    """How ``fwswarm run`` / ``fwswarm gcs`` talk MAVLink to the aircraft (``docs/protocol.md``, ``docs/scale.md``)."""

    signing_passphrase_env: Annotated[str | None, PlainValidator(_env_name), WithJsonSchema(_nullable(_STR))] = Field(
        None, description="Name of the environment variable that holds the MAVLink 2 signing passphrase (never the "
                          "secret itself); none: unsigned links.")
    adapter: _choice_type(ADAPTERS, _mavlink_choice(ADAPTERS)) = Field(  # type: ignore[valid-type]
        "auto", description="How the controllers command the aircraft: auto (from HEARTBEAT / AUTOPILOT_VERSION), "
                            "speed_yawrate, velocity or arduplane (GUIDED).")
    profile: _choice_type(PROFILES, _mavlink_choice(PROFILES)) = Field(  # type: ignore[valid-type]
        "fwswarm", description="The autopilot fwswarm run simulates: fwswarm, arduplane, or arduplane-sitl (ArduPlane "
                               "behaving like separate SITL instances).")
    clock: _choice_type(("lockstep", "realtime"), _mavlink_choice(("lockstep", "realtime"))) = Field(  # type: ignore
        "lockstep", description="Clock of fwswarm run / gcs unless --clock says otherwise.")
    position: _choice_type(("local", "global"), _mavlink_choice(("local", "global"))) = Field(  # type: ignore
        "local", description="Where positions come from: local (LOCAL_POSITION_NED, m) or global "
                             "(GLOBAL_POSITION_INT on the mission's geodetic origin).")
    traffic: _choice_type(("members", "relay"), _mavlink_choice(("members", "relay"))) = Field(  # type: ignore
        "members", description="How a controller hears other groups: members (their ADSB_VEHICLE) or relay (also "
                               "relayed by the ground station).")
    timing: _choice_type(("frames", "arrival"), _mavlink_choice(("frames", "arrival"))) = Field(  # type: ignore
        "frames", description="frames (time_boot_ms is the simulator's frame clock) or arrival (real time: reports "
                              "placed on the station's own frame clock by arrival).")
    start: _choice_type(("air", "ground"), _mavlink_choice(("air", "ground"))) = Field(  # type: ignore
        "air", description="air (flying at t = 0) or ground (disarmed on the ground: armed, taken off and switched "
                           "to GUIDED before t = 0; needs clock realtime and timing arrival, no join groups).")
    bringup_timeout: PositiveNumber = Field(
        60.0, description="How long (wall s) an aircraft may take to be brought up: heard, then armed, in TAKEOFF at "
                          "90 % of TKOFF_ALT and in GUIDED. One that is not is named and lost; the others fly.")
    require_all: Annotated[bool, PlainValidator(_boolean), WithJsonSchema(_BOOL)] = Field(
        False, description="An aircraft not brought up within bringup_timeout stops the run (exit 1) instead of "
                           "being left behind.")

    @_model_validator(mode="after")
    def _ground(self) -> MavlinkSection:
        if self.start == "ground" and (self.timing != "arrival" or self.clock != "realtime"):
            fail("ground needs mavlink.clock: realtime and mavlink.timing: arrival (the take-off runs on the "
                 "autopilots' own clocks before the formation's t = 0)", at=".start")
        return self


class JoinEntry(_Section):
    """A group that takes off later and joins the formation in flight, into a free reserved block."""

    not_mapping: ClassVar[str] = "must be a mapping with t and at"
    none_is_empty: ClassVar[bool] = False
    required: ClassVar[tuple[str, ...]] = ("t", "at")
    missing: ClassVar[str] = "is required"

    t: Number = Field(description="Launch time (s): inside the run (0 < t < time.t_end) and a multiple of time.dt.")
    at: Pair = Field(description="Centre [x, y] of the launch layout (the block's slot pattern) (m, ENU).")
    velocity: OptionalPair = Field(None, description="Launch velocity [vx, vy] of every member (m/s, ENU); default "
                                                     "reference.velocity; its norm within the airframe's limits.")
    block: BlockIndex = Field(None, description="1-based [l, k] of a free reserved block (l + k even); default: "
                                                "the ground station picks the nearest free edge block.")
    block_size: JoinBlockSize = Field(None, description="[n_l, m_k]: the size of the block it needs.")


# ---- sections generated from the runtime dataclasses -------------------------------------------------------------

CHOICES: dict[tuple[type, str], tuple[Any, ...]] = {
    (TimeConfig, "command"): ("accel", "setpoint"),
    (LawParams, "d_mode"): D_MODES, (LawParams, "w1_mode"): W1_MODES, (LawParams, "neighbour_set"): NEIGHBOUR_SETS,
    (LawParams, "ltm_mode"): LTM_MODES, (LawParams, "ltm_frame"): LTM_FRAMES,
    (LawParams, "slide_side"): ("push", "ltm"), (LawParams, "lookahead_mode"): ("cpa", "endpoint"),
    (LawParams, "consensus_sign"): (1, -1),
}
"""The values a string field (or a signed flag) of a runtime dataclass takes (the dataclass checks them; the
JSON Schema lists them). A test checks every one is accepted by its dataclass."""

_TUPLE_KEYS: dict[type, tuple[str, ...]] = {InitialConfig: ("speed",)}
"""Pairs [min, max] of the coerced sections (the others' tuples are lists of non-negative numbers)."""

_POSITIVE: dict[type, tuple[str, ...]] = {MetricConfig: ("d_coll", "window", "t_hold", "d_infl")}
"""Fields checked positive after the dataclass is built (the messages show the converted float)."""

_SECTIONS: tuple[tuple[str, type, bool], ...] = (
    ("time", TimeConfig, True), ("initial", InitialConfig, True), ("metrics", MetricConfig, True),
    ("airframe", AirframeLimits, True), ("law", LawParams, False), ("planner", PlannerParams, False),
    ("baseline", OlfatiParams, False), ("safety", SafetyParams, False),
)
"""(section key, runtime dataclass, coerced): coerced sections hold floats (ints written in the file are
converted), the parameter sets keep a number as written (an int stays an int) as ``params_from_mapping`` did."""


class SectionError(ValueError):
    """A section's dataclass refused its values; the message starts with the dotted path (``time.dt: ...``)."""


def build_section(cls: type, values: dict[str, Any], where: str) -> Any:
    """The runtime dataclass ``cls`` of mission section ``where`` from its checked ``values``.

    Raises:
        SectionError: the dataclass's own check failed, the message prefixed by ``where`` as the hand-written
            validator did (``time.dt: ...``; ``scale.pinned.time: time.dt: ...``; ``law.eps: ...``).
    """
    coerced = next(c for _, k, c in _SECTIONS if k is cls)
    if not coerced:
        try:
            return params_from_mapping(cls, values, where)
        except ValueError as exc:
            raise SectionError(str(exc)) from exc
    try:
        out = cls(**values)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        raise SectionError(msg if msg.startswith(f"{where}.") else f"{where}: {msg}") from exc
    for key in _POSITIVE.get(cls, ()):
        val = getattr(out, key)
        if not val > 0:
            raise SectionError(f"{where}.{key}: must be a positive number, got {val!r}")
    return out


def _docstrings(cls: type) -> dict[str, str]:
    """The attribute docstrings of dataclass ``cls`` (the string under each field), whitespace folded."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    out: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            out[node.target.id] = " ".join(nxt.value.value.split())
    return out


def _field_type(cls: type, f: dataclasses.Field[Any], coerced: bool) -> Any:
    """The annotated type of a generated field: its check and its JSON Schema."""
    ann = str(f.type)
    choice = CHOICES.get((cls, f.name))
    if ann == "str":
        if choice is None:
            raise TypeError(f"{cls.__name__}.{f.name}: a string field needs its values in gcs.mission.model.CHOICES")
        return Annotated[str, PlainValidator(_as_given), WithJsonSchema(_choices(choice))]
    if ann == "bool":
        return Annotated[bool, PlainValidator(_boolean), WithJsonSchema(_BOOL)]
    if ann == "int":
        return Annotated[int, PlainValidator(_integer), WithJsonSchema(_choices(choice) if choice else _INT)]
    if ann == "float" and coerced:
        inf = math.isinf(f.default)  # type: ignore[arg-type]
        if cls in _POSITIVE and f.name in _POSITIVE[cls]:
            return Annotated[float, PlainValidator(_positive_after), WithJsonSchema(_POS)]
        return Annotated[float, PlainValidator(partial(_number, allow_inf=inf)), WithJsonSchema(_NUM_INF if inf else _NUM)]
    if ann == "float":
        return Annotated[float, PlainValidator(_param_number), WithJsonSchema(_NUM_INF)]
    if ann == "float | None":
        return Annotated[float | None, PlainValidator(_param_optional), WithJsonSchema(_nullable(_NUM_INF))]
    if ann == "tuple[float, float]" and f.name in _TUPLE_KEYS.get(cls, ()):
        return Annotated[tuple[float, float], PlainValidator(partial(_pair, ordered=True)),
                         WithJsonSchema(_array(_NUM, 2))]
    if ann == "tuple[float, ...]":
        return Annotated[tuple[float, ...], PlainValidator(_numbers), WithJsonSchema(_array(_NONNEG))]
    raise TypeError(f"{cls.__name__}.{f.name}: no mission-file type for {ann!r}")


def _description(cls: type, name: str, doc: str) -> str:
    unit = UNITS[cls][name][0].text
    return doc if unit == "-" or f"({unit})" in doc else f"{doc} Units: {unit}."


def _describer(cls: type) -> Callable[[dict[str, Any]], None]:
    """The ``json_schema_extra`` of the models generated from dataclass ``cls``: it gives every field of the schema
    its description (the field's attribute docstring, with its units). The docstrings are read from the source only
    when a schema is made (``fwswarm schema``), not when the models are built: that took ~0.1 s of every process's
    start (``inspect.getsource`` parses the whole module of each dataclass)."""

    def describe(schema: dict[str, Any]) -> None:
        docs = _docstrings(cls)
        for name, prop in schema.get("properties", {}).items():
            prop["description"] = _description(cls, name, docs.get(name, ""))

    return describe


def section_models(key: str, cls: type, coerced: bool) -> tuple[type[_Section], type[_Section]]:
    """The models of mission section ``key`` generated from its runtime dataclass ``cls``.

    Returns:
        ``(fields, section)``: ``fields`` checks every value's type (what ``scale.pinned.<key>`` holds);
        ``section`` also builds ``cls`` from the values given (``mode="after"``), so the dataclass's own range
        checks run, and names an unknown key as the section's loader did (``unknown parameter (known: ...)``
        for the parameter sets).
    """
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        fields[f.name] = (_field_type(cls, f, coerced), Field(default))
    title = key.capitalize()
    doc = " ".join((cls.__doc__ or "").split())
    plain: type[_Section] = create_model(f"{title}Fields", __base__=_Section, __doc__=doc,
                                         __config__=ConfigDict(json_schema_extra=_describer(cls)), **fields)

    def _build(self: _Section) -> _Section:
        try:
            build_section(cls, {k: getattr(self, k) for k in self.model_fields_set}, key)
        except SectionError as exc:
            fail(str(exc), whole=True)
        return self

    namespace: dict[str, Any] = {
        "__doc__": doc, "__module__": __name__, "_build": _model_validator(mode="after")(_build),
        "__annotations__": {"runtime": ClassVar[type]}, "runtime": cls,
    }
    if not coerced:
        namespace["__annotations__"]["unknown"] = ClassVar[str]
        namespace["unknown"] = "unknown parameter (known: {names})"
    meta: Any = type(plain)
    section = meta(f"{title}Section", (plain,), namespace)
    return plain, section


_MODELS = {key: section_models(key, cls, coerced) for key, cls, coerced in _SECTIONS}
TimeFields, TimeSection = _MODELS["time"]
InitialFields, InitialSection = _MODELS["initial"]
MetricsFields, MetricsSection = _MODELS["metrics"]
AirframeFields, AirframeSection = _MODELS["airframe"]
LawFields, LawSection = _MODELS["law"]
PlannerFields, PlannerSection = _MODELS["planner"]
BaselineFields, BaselineSection = _MODELS["baseline"]
SafetyFields, SafetySection = _MODELS["safety"]

PINNED: dict[str, type] = {key: cls for key, cls, _ in _SECTIONS}
"""The sections ``scale.pinned`` may set, and their runtime dataclasses."""


class PinnedSection(_Section):
    """SI values that replace the scaled ones, section by section, unscaled (e.g. a 10 Hz ``time.dt``)."""

    not_mapping: ClassVar[str] = "must be a mapping of sections, got {type}"

    time: TimeFields | None = Field(None, description="Keys of the time section.")  # type: ignore[valid-type]
    initial: InitialFields | None = Field(None, description="Keys of the initial section.")  # type: ignore[valid-type]
    metrics: MetricsFields | None = Field(None, description="Keys of the metrics section.")  # type: ignore[valid-type]
    airframe: AirframeFields | None = Field(None, description="Keys of the airframe section.")  # type: ignore
    law: LawFields | None = Field(None, description="Keys of the law section.")  # type: ignore[valid-type]
    planner: PlannerFields | None = Field(None, description="Keys of the planner section.")  # type: ignore
    baseline: BaselineFields | None = Field(None, description="Keys of the baseline section.")  # type: ignore
    safety: SafetyFields | None = Field(None, description="Keys of the safety section.")  # type: ignore[valid-type]


class ScaleSection(_Section):
    """The mission is written at the paper's scale and flown at another: every parameter is multiplied by its
    units' factor (lengths x L, speeds x V, times x L / V, ...; ``docs/scale.md``), then ``pinned`` applies."""

    not_mapping: ClassVar[str] = "must be a mapping {{length: L, speed: V}}, got {type}"
    none_is_empty: ClassVar[bool] = False
    required: ClassVar[tuple[str, ...]] = ("length", "speed")
    missing: ClassVar[str] = "missing (scale needs both length and speed)"

    length: PositiveNumber = Field(description="L: the factor of every length (m per paper metre).")
    speed: PositiveNumber = Field(description="V: the factor of every speed (m/s per paper m/s).")
    pinned: PinnedSection = _part(PinnedSection)


class MissionFile(_Section):
    """A fwswarm mission file: the formation, the reference motion, obstacles, breakdowns, timing, airframe limits,
    the law's and the baseline's parameters, the metrics' settings and how to fly it over MAVLink. Every key is
    optional; everything not given takes its default."""

    not_mapping: ClassVar[str] = "top level must be a mapping, got {type}"
    none_is_empty: ClassVar[bool] = False

    name: Annotated[str | None, PlainValidator(_name), WithJsonSchema({"type": "string", "minLength": 1})] = Field(
        None, description="Name of the mission (default: the file name without .yaml).")
    seed: NonNegInt = Field(1, description="Seed of every random choice (initial jitter, obstacles, breakdown draw).")
    method: _choice_type(METHODS, partial(_one_of, options=METHODS, words="'ltm' or 'olfati-saber'")) = Field(  # type: ignore
        "ltm", description="ltm (the paper's law (41) with the light transmission model) or olfati-saber (the "
                           "flocking baseline).")
    structure: StructureSection = _part(StructureSection)
    reference: ReferenceSection = _part(ReferenceSection)
    areas: AreasSection = _part(AreasSection)
    time: TimeSection = _part(TimeSection)  # type: ignore[valid-type]
    obstacles: ObstaclesSection = _part(ObstaclesSection)
    airframe: AirframeSection = _part(AirframeSection)  # type: ignore[valid-type]
    join: Annotated[tuple[JoinEntry, ...], BeforeValidator(partial(_list_of, what="groups to launch later"))] = Field(
        (), description="Groups that take off later and join the formation in flight, in free reserved blocks.")
    breakdown: BreakdownSection = _part(BreakdownSection)
    initial: InitialSection = _part(InitialSection)  # type: ignore[valid-type]
    metrics: MetricsSection = _part(MetricsSection)  # type: ignore[valid-type]
    law: LawSection = _part(LawSection)  # type: ignore[valid-type]
    planner: PlannerSection = _part(PlannerSection)  # type: ignore[valid-type]
    baseline: BaselineSection = _part(BaselineSection)  # type: ignore[valid-type]
    safety: SafetySection = _part(SafetySection)  # type: ignore[valid-type]
    mavlink: MavlinkSection = _part(MavlinkSection)
    observation: _choice_type(OBSERVATIONS, partial(_one_of, options=OBSERVATIONS,  # type: ignore[valid-type]
                                                    words=f"one of {', '.join(OBSERVATIONS)}")) = Field(
        "ideal", description="What fwswarm sim's controllers observe: ideal (the exact state) or mavlink (the "
                             "MAVLink fields, through fwswarm run's processes in one process).")
    description: Annotated[str, PlainValidator(_text), WithJsonSchema(_STR)] = Field("", description="Free text.")
    scale: ScaleSection | None = Field(None, description=ScaleSection.__doc__)


def _finite_defaults(node: Any) -> Any:
    """The schema with infinite defaults written ``inf`` (JSON has no infinity; the files accept the string)."""
    if isinstance(node, dict):
        return {k: ("inf" if k == "default" and isinstance(v, float) and math.isinf(v) else _finite_defaults(v))
                for k, v in node.items()}
    if isinstance(node, list):
        return [_finite_defaults(v) for v in node]
    return node


def _no_null_sections(node: Any) -> Any:
    """The schema with an optional section (``scale``, ``scale.pinned.<section>``) a mapping, not "mapping or null".

    The loader takes an empty (null) section as not given; the schema asks for a mapping, so that an editor
    reports a wrong key inside the section rather than "matches none of mapping, null"."""
    if isinstance(node, dict):
        alts = node.get("anyOf")
        if (isinstance(alts, list) and len(alts) == 2 and alts[1] == {"type": "null"} and "$ref" in alts[0]
                and node.get("default", None) is None):
            node = {**{k: v for k, v in node.items() if k not in ("anyOf", "default")}, **alts[0]}
        return {k: _no_null_sections(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_no_null_sections(v) for v in node]
    return node


def mission_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a mission file: every section, key, type, default and description."""
    schema = _no_null_sections(_finite_defaults(MissionFile.model_json_schema()))
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "fwswarm mission", **{
        k: v for k, v in schema.items() if k != "title"}}
