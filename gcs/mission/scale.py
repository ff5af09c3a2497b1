"""Real scale: every mission parameter multiplied by the factor its units give (mission key ``scale:``).

A mission written at the paper's scale (1.5 m spacing, 0.4 m/s) is flown at another scale by
``scale: {length: L, speed: V}``: every length is multiplied by L, every speed by V, every time by
L / V, and every other quantity by L^a (L / V)^b for its units m^a s^b (an acceleration by V^2 / L,
a rate by V / L, a sigma-norm parameter eps by 1 / L^2, ...). The scaled mission is the exact image
of the unscaled one: x'(t') = L x(t) at t' = (L / V) t (``docs/scale.md`` has the derivation, and
``tests/test_scale.py`` flies both and compares).

Theory of operation: :data:`UNITS` is the one definition: for every field of every mission dataclass
its units (:class:`Unit`, exponents of metres and seconds) and why. :func:`scale_mission` walks a
:class:`gcs.mission.schema.Mission` by that table (a pure function: a new Mission, the old one untouched);
a field that is missing from the table is an error, so a new parameter cannot be added without
declaring its units (a test checks every field of every class). :func:`units_markdown` renders the
table for ``docs/scale.md`` (a test checks the doc holds exactly that table). Applying ``scale:`` at
load time, and the ``scale.pinned`` values that replace scaled ones, is :func:`gcs.mission.load.apply_scale`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission.schema import (
    BreakdownConfig,
    InitialConfig,
    JoinConfig,
    MetricConfig,
    Mission,
    ObstacleConfig,
    TimeConfig,
)
from swarm.limits import AirframeLimits
from swarm.params import LawParams, OlfatiParams, PlannerParams, SafetyParams
from swarm.structure import Structure

__all__ = ["Unit", "UNITS", "SECTIONS", "scale_mission", "factor_of", "units_markdown"]


@dataclass(frozen=True)
class Unit:
    """Units m^length s^time of a parameter (``text`` for the docs).

    A dimensionless quantity (a count, a flag, a ratio, an angle) has both exponents 0.
    """

    text: str
    length: int = 0
    time: int = 0

    def factor(self, length: float, speed: float) -> float:
        """Multiplier of a value in these units at scale (L = ``length``, V = ``speed``): L^a (L / V)^b."""
        return float(length ** self.length * (length / speed) ** self.time)

    @property
    def factor_text(self) -> str:
        """The multiplier in terms of L and V, e.g. ``V^2/L`` (for the docs)."""
        a, b = self.length + self.time, -self.time  # L^a V^b
        if a == 0 and b == 0:
            return "1"
        num = [f"L^{a}" if a > 1 else "L"] * (a > 0) + [f"V^{b}" if b > 1 else "V"] * (b > 0)
        den = [f"L^{-a}" if a < -1 else "L"] * (a < 0) + [f"V^{-b}" if b < -1 else "V"] * (b < 0)
        top = " ".join(num) or "1"
        return top + ("/" + " ".join(den) if den else "")


NONE = Unit("-")
M = Unit("m", 1)
M2 = Unit("m^2", 2)
PER_M = Unit("1/m", -1)
PER_M2 = Unit("1/m^2", -2)
S = Unit("s", 0, 1)
MPS = Unit("m/s", 1, -1)
MPS2 = Unit("m/s^2", 1, -2)
PER_S = Unit("1/s", 0, -1)
RAD_S = Unit("rad/s", 0, -1)
PER_S2 = Unit("1/s^2", 0, -2)
G_ACCEL = Unit("g (an acceleration)", 1, -2)

_ID = "identity, not a quantity"
_CHOICE = "a choice (string or flag)"
_COUNT = "a count"

UNITS: dict[type, dict[str, tuple[Unit, str]]] = {
    Mission: {
        "name": (NONE, _ID), "description": (NONE, _ID), "seed": (NONE, _ID), "method": (NONE, _CHOICE),
        "structure": (NONE, "a Structure: scaled field by field (below)"),
        "block_rows": (NONE, "block heights, in slots"), "block_cols": (NONE, "block widths, in slots"),
        "spacing": (M, "slot spacing dx, dy"),
        "qr0": (M, "q^r(0), ENU"), "pr": (MPS, "p^r, ENU"),
        "area_a": (M, "[x_min, x_max, y_min, y_max]"), "area_b": (M, "[x_min, x_max, y_min, y_max]"),
        "time": (NONE, "a TimeConfig (below)"), "obstacles": (NONE, "an ObstacleConfig (below)"),
        "breakdown": (NONE, "a BreakdownConfig (below)"), "initial": (NONE, "an InitialConfig (below)"),
        "metrics": (NONE, "a MetricConfig (below)"), "airframe": (NONE, "AirframeLimits (below)"),
        "law": (NONE, "LawParams (below)"), "planner": (NONE, "PlannerParams (below)"),
        "baseline": (NONE, "OlfatiParams (below)"), "safety": (NONE, "SafetyParams (below)"),
        "signing_passphrase_env": (NONE, _ID), "mavlink_adapter": (NONE, _CHOICE),
        "mavlink_profile": (NONE, _CHOICE), "mavlink_clock": (NONE, _CHOICE),
        "mavlink_position": (NONE, _CHOICE), "mavlink_traffic": (NONE, _CHOICE), "mavlink_timing": (NONE, _CHOICE),
        "mavlink_start": (NONE, _CHOICE),
        "mavlink_bringup_timeout": (NONE, "wall seconds of the autopilots' own bring-up (real time), not scaled"),
        "mavlink_require_all": (NONE, _CHOICE), "source": (NONE, _ID), "relabel": (NONE, _ID),
        "scale": (NONE, "the record (L, V) of the scaling applied: composed, (L0 L, V0 V)"),
        "observation": (NONE, _CHOICE), "join": (NONE, "JoinConfig entries: scaled field by field (below)"),
    },
    JoinConfig: {
        "group": (NONE, _ID), "t": (S, "launch time"), "at": (M, "launch point"), "velocity": (MPS, "launch velocity"),
        "block": (NONE, "a block index"), "block_size": (NONE, "slots"), "picked": (NONE, _CHOICE),
    },
    Structure: {
        "n_l": (NONE, _COUNT), "m_k": (NONE, _COUNT), "dx": (M, "slot spacing"), "dy": (M, "slot spacing"),
        "slot": (M, "slot offsets o_i from q^r"), "group": (NONE, _ID), "local": (NONE, _ID), "row": (NONE, _ID),
        "col": (NONE, _ID), "block": (NONE, _ID), "block_shape": (NONE, _COUNT),
    },
    TimeConfig: {
        "dt": (S, "integration step (pin it with scale.pinned.time.dt for a fixed-rate autopilot)"),
        "t_end": (S, "end of the run"),
        "control_period": (S, "controller period (pin with dt: ArduPlane's GUIDED takes 10-50 Hz at any scale)"),
        "command": (NONE, _CHOICE), "tau_v": (S, "speed-hold time constant (a vehicle's GUID_SPD_TAU)"),
        "log_every": (NONE, "in integration steps"), "neighbour_margin": (M, "extra neighbour-list reach"),
        "stall_turn": (NONE, _CHOICE),
    },
    ObstacleConfig: {
        "circles": (M, "(x, y, radius)"), "random_count": (NONE, _COUNT), "radius": (M, "radius range"),
        "arc": (M, "arc-length range along the route"), "lateral": (M, "lateral-offset range"),
        "min_gap": (M, "distance between random centres"),
    },
    BreakdownConfig: {
        "t": (S, "breakdown time"), "groups": (NONE, _ID), "middle": (NONE, _COUNT),
        "t_nominal": (S, "centre of the time window"), "t_window": (S, "half-width of the window"),
        "middle_pool": (NONE, _COUNT),
    },
    InitialConfig: {
        "position_jitter": (M, "uniform half-width around the slot"),
        "heading_jitter_deg": (NONE, "an angle"), "speed": (MPS, "uniform range"),
    },
    MetricConfig: {
        "d_coll": (M, "collision distance"), "r_uav": (M, "body radius"), "window": (S, "final-speed window W"),
        "tol_v": (MPS, "N_u tolerance"), "e_tol": (M, "T_o position tolerance"), "v_tol": (MPS, "T_o speed tolerance"),
        "t_hold": (S, "T_o hold window"), "t0_curv": (S, "curvature maxima ignore t < t0"),
        "d_infl": (M, "obstacle influence distance"), "slot_tol": (M, "'in formation' distance from the slot"),
        "sg_window": (S, "smoothing window of the centroid path"), "proximity_d": (M, "proximity-report distances"),
        "tol_v_sweep": (MPS, "N_u sensitivity tolerances"),
    },
    AirframeLimits: {
        "v_min": (MPS, "(12)"), "v_max": (MPS, "(12)"), "r_min": (M, "minimum turn radius"),
        "w_max": (RAD_S, "heading-rate limit"),
        "n_max_g": (G_ACCEL, "an acceleration limit counted in g: scaled like one (g itself is not scaled)"),
        "a_v_max": (MPS2, "tangential acceleration limit"),
    },
    LawParams: {
        "eps": (PER_M2, "sqrt(1 + eps z^2) needs eps z^2 dimensionless; then ||z||_s is m^2 and scales by L^2"),
        "eta": (NONE, "bump parameter: rho_eta(s / r_alpha_s) takes a ratio of sigma-norms"),
        "r_alpha": (M, "neighbour radius"), "r_o": (M, "obstacle-set radius"), "d_mode": (NONE, _CHOICE),
        "d_single": (M, "desired distance"), "w1_mode": (NONE, _CHOICE),
        "kappa": (NONE, "clamp of the literal w1 denominator, in units of unit_length^2"),
        "neighbour_set": (NONE, _CHOICE), "tau1": (NONE, "C1 = 1 + tau1 P, P dimensionless"),
        "tau2": (NONE, "C2 = 1 + tau2 / P"),
        "delta_m": (PER_M, "lambda = exp(delta D), D in m"), "delta_b": (PER_M, "lambda = exp(delta D)"),
        "r_ltm": (M, "LTM radius"), "r_uav": (M, "LTM occluder radius"), "p_min": (NONE, "floor of P"),
        "ltm_mode": (NONE, _CHOICE), "ltm_frame": (NONE, _CHOICE), "lambda_normalised": (NONE, _CHOICE),
        "c4": (PER_S, "damping gain on a velocity error"), "u_r_max": (MPS2, "cap of the structure force"),
        "consensus_sign": (NONE, _CHOICE), "all_aircraft_obstacles": (NONE, _CHOICE),
        "mate_radius": (M, "group-mates' obstacle range"),
        "aircraft_gain": (NONE, "replaces C2 (dimensionless); the potential carries unit_length^4 / unit_time^2"),
        "give_way_gain": (MPS2, "an acceleration"), "give_way_radius": (M, "range"),
        "give_way_speed": (MPS, "threshold speed"), "slide_gain": (NONE, "fraction of a force"),
        "slide_error": (M, "slot error threshold"), "slide_side": (NONE, _CHOICE),
        "slot_gain": (PER_S2, "k_slot: acceleration per metre of slot error"),
        "slot_gain_radius": (M, "fade-out radius"), "lookahead_tau": (S, "look-ahead horizon"),
        "lookahead_mode": (NONE, _CHOICE), "k_app": (PER_S, "gain on a closing speed"),
        "body_margin_uav": (M, "body size"), "body_margin_obstacle": (M, "body size"),
        "s_floor": (M2, "floor of a sigma-norm"),
        "unit_length": (M, "the length the paper writes as 1 (docs/scale.md)"),
        "unit_time": (S, "the time the paper writes as 1 (docs/scale.md)"),
    },
    OlfatiParams: {
        "eps": (PER_M2, "as law.eps"), "a": (NONE, "level of the action function (dimensionless)"),
        "b": (NONE, "level of the action function"), "h_alpha": (NONE, "bump parameter, ratio argument"),
        "h_beta": (NONE, "bump parameter"), "d": (M, "lattice distance"), "r": (M, "interaction range"),
        "d_beta": (M, "obstacle distance"), "r_beta": (M, "obstacle range"),
        "c1_alpha": (PER_S2, "gradient gain: u = c1 phi(.) sigma_eps(z), phi dimensionless, sigma_eps in m"),
        "c2_alpha": (PER_S, "consensus gain on a velocity difference (None: 2 sqrt(c1), which scales alike)"),
        "c1_beta": (PER_S2, "as c1_alpha"), "c2_beta": (PER_S, "as c2_alpha"),
        "c1_gamma": (PER_S2, "navigation gain (bounded: c1 l sigma_1(z / l))"), "c2_gamma": (PER_S, "as c2_alpha"),
        "gamma_bounded": (NONE, _CHOICE), "unit_length": (M, "the length the paper writes as 1"),
    },
    PlannerParams: {
        "enabled": (NONE, _CHOICE), "period": (S, "planning period"), "clearance": (M, "distance"),
        "min_error": (M, "distance"), "look": (M, "leg length"), "plan_range": (M, "distance"),
        "angle_step_deg": (NONE, "an angle"), "release_s": (S, "time"), "inside_gain": (NONE, "fraction"),
        "stuck_s": (S, "time"), "progress": (M, "distance"), "offset_rate": (MPS, "rate of a slot offset"),
        "avoid_failed": (NONE, _CHOICE), "failed_radius": (M, "radius"), "give_way_clear": (M, "distance"),
        "give_way_horizon": (S, "time"), "give_way_pitch": (M, "distance"), "let_through_error": (M, "distance"),
        "rejoin_error": (M, "distance"), "detour_velocity": (NONE, _CHOICE), "pinch_gap": (M, "distance"),
        "gap_single": (M, "distance"), "gap_single_range": (M, "distance"), "pinch_lane": (M, "distance"),
    },
    SafetyParams: {
        "enabled": (NONE, _CHOICE), "horizon": (S, "prediction horizon"), "substep": (S, "prediction step"),
        "d_uav": (M, "required distance"), "d_obstacle": (M, "required gap"), "n_turn": (NONE, _COUNT),
        "speed_tau": (S, "time constant"), "refine": (NONE, _COUNT), "escape_horizon": (S, "prediction horizon"),
        "fine_turn": (NONE, _COUNT), "turn_bias": (NONE, "weight"), "shrink": (NONE, _COUNT),
        "horizon_path": (M, "path length"),
    },
}
"""Units of every field of every mission dataclass: ``UNITS[cls][field] = (Unit, why)``."""

SECTIONS: dict[str, type] = {
    "time": TimeConfig, "initial": InitialConfig, "metrics": MetricConfig, "airframe": AirframeLimits,
    "law": LawParams, "planner": PlannerParams, "baseline": OlfatiParams, "safety": SafetyParams,
}
"""Mission sections whose keys are their dataclass's fields (the ones ``scale.pinned`` may set)."""


def factor_of(cls: type, name: str, length: float, speed: float) -> float:
    """The factor field ``name`` of ``cls`` is multiplied by at scale (L, V).

    Raises:
        KeyError: the field has no declared units.
    """
    return UNITS[cls][name][0].factor(length, speed)


def _times(val: Any, f: float) -> Any:
    if val is None or f == 1.0:
        return val
    if isinstance(val, np.ndarray):
        return val * f
    if isinstance(val, tuple):
        return tuple(_times(x, f) for x in val)
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise TypeError(f"cannot scale {val!r}")
    return float(val) * f


def _scale_dc(obj: Any, length: float, speed: float) -> Any:
    cls = type(obj)
    table = UNITS.get(cls)
    if table is None:
        raise KeyError(f"{cls.__name__}: no units declared in gcs.mission.scale.UNITS")
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if f.name not in table:
            raise KeyError(f"{cls.__name__}.{f.name}: no units declared in gcs.mission.scale.UNITS")
        val = getattr(obj, f.name)
        if type(val) in UNITS:
            out[f.name] = _scale_dc(val, length, speed)
            continue
        if isinstance(val, tuple) and val and all(type(x) in UNITS for x in val):  # e.g. Mission.join
            out[f.name] = tuple(_scale_dc(x, length, speed) for x in val)
            continue
        unit = table[f.name][0]
        if unit.length == 0 and unit.time == 0:
            continue
        out[f.name] = _times(val, unit.factor(length, speed))
    return dataclasses.replace(obj, **out) if out else obj


def scale_mission(m: Mission, length: float, speed: float) -> Mission:
    """Mission ``m`` at scale (L = ``length``, V = ``speed``): every field times its factor (:data:`UNITS`).

    Pure: ``m`` is not changed. ``scale_mission(m, 1, 1)`` equals ``m`` field for field. The returned
    mission records the composed scale in ``Mission.scale``.

    Raises:
        ValueError: L or V not a positive finite number.
        KeyError: a field has no declared units.
    """
    for what, x in (("length", length), ("speed", speed)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (x > 0 and math.isfinite(x)):
            raise ValueError(f"scale.{what}: must be a positive number, got {x!r}")
    out: Mission = _scale_dc(m, float(length), float(speed))
    return dataclasses.replace(out, scale=(m.scale[0] * length, m.scale[1] * speed))


def units_markdown() -> str:
    """The units table of ``docs/scale.md``: one row per field, section by section."""
    names = {Mission: "mission (top level)", Structure: "structure (derived from `structure:`)", JoinConfig: "join[]",
             TimeConfig: "time", ObstacleConfig: "obstacles", BreakdownConfig: "breakdown", InitialConfig: "initial",
             MetricConfig: "metrics", AirframeLimits: "airframe", LawParams: "law", OlfatiParams: "baseline",
             PlannerParams: "planner", SafetyParams: "safety"}
    lines = ["| section | parameter | units | factor | why |", "|---|---|---|---|---|"]
    for cls, table in UNITS.items():
        for f in dataclasses.fields(cls):
            unit, why = table[f.name]
            lines.append(f"| {names[cls]} | `{f.name}` | {unit.text} | {unit.factor_text} | {why} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    """``python -m gcs.mission.scale``: write the units table of ``docs/scale.md`` to stdout."""
    import sys

    sys.stdout.write(units_markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
