"""Loading missions: YAML text and mappings validated into :class:`gcs.mission.schema.Mission`.

Invalid input raises :class:`gcs.mission.schema.MissionError` whose message names the field and the
reason in one line, e.g. ``missions/x.yaml: time.dt: must be a positive number, got -1``.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gcs.mission.schema import (
    OBSERVATIONS,
    BreakdownConfig,
    InitialConfig,
    JoinConfig,
    MetricConfig,
    Mission,
    MissionError,
    ObstacleConfig,
    TimeConfig,
    realise_breakdown,
)
from swarm.params import LawParams, OlfatiParams, PlannerParams, SafetyParams, params_from_mapping
from swarm.structure import Structure, block_is_occupied, build_structure, reserved_blocks
from vehicle_sim.airframe import AirframeLimits

__all__ = ["load_mission", "mission_from_mapping", "resolve_join_blocks", "apply_scale"]


def _err(src: str, path: str, reason: str) -> MissionError:
    return MissionError(f"{src}: {path}: {reason}")


def _num(src: str, path: str, val: Any, *, positive: bool = False, nonneg: bool = False,
         allow_inf: bool = False) -> float:
    if isinstance(val, str) and val.strip().lower() in ("inf", "infinity", ".inf"):
        val = math.inf
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise _err(src, path, f"must be a number, got {val!r}")
    f = float(val)
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise _err(src, path, f"must be finite, got {val!r}")
    if positive and not f > 0:
        raise _err(src, path, f"must be a positive number, got {val!r}")
    if nonneg and not f >= 0:
        raise _err(src, path, f"must be >= 0, got {val!r}")
    return f


def _pair(src: str, path: str, val: Any, *, ordered: bool = False) -> tuple[float, float]:
    if not isinstance(val, (list, tuple)) or len(val) != 2:
        raise _err(src, path, f"must be a list of 2 numbers, got {val!r}")
    a, b = (_num(src, f"{path}[{i}]", x) for i, x in enumerate(val))
    if ordered and a > b:
        raise _err(src, path, f"lower bound {a} exceeds upper bound {b}")
    return a, b


def _section(src: str, data: dict[str, Any], key: str) -> dict[str, Any]:
    sec = data.get(key, {})
    if sec is None:
        return {}
    if not isinstance(sec, dict):
        raise _err(src, key, f"must be a mapping, got {type(sec).__name__}")
    return sec


def _check_keys(src: str, where: str, sec: dict[str, Any], allowed: set[str]) -> None:
    for k in sec:
        if k not in allowed:
            raise _err(src, f"{where}.{k}" if where else str(k), f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _simple_dc(src: str, where: str, cls: type[Any], sec: dict[str, Any], tuple_keys: tuple[str, ...] = ()) -> Any:
    names = {f.name: f for f in fields(cls)}
    _check_keys(src, where, sec, set(names))
    values: dict[str, Any] = {}
    for k, val in sec.items():
        default = names[k].default
        if k in tuple_keys:
            values[k] = _pair(src, f"{where}.{k}", val, ordered=True)
        elif isinstance(default, tuple):
            if not isinstance(val, (list, tuple)) or not val:
                raise _err(src, f"{where}.{k}", f"must be a non-empty list of numbers, got {val!r}")
            values[k] = tuple(_num(src, f"{where}.{k}[{i}]", x, nonneg=True) for i, x in enumerate(val))
        elif isinstance(default, bool):
            if not isinstance(val, bool):
                raise _err(src, f"{where}.{k}", f"must be true or false, got {val!r}")
            values[k] = val
        elif isinstance(default, int) and not isinstance(default, bool):
            if isinstance(val, bool) or not isinstance(val, int):
                raise _err(src, f"{where}.{k}", f"must be an integer, got {val!r}")
            values[k] = val
        elif isinstance(default, float):
            values[k] = _num(src, f"{where}.{k}", val, allow_inf=math.isinf(default))
        else:
            values[k] = val
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        if msg.startswith(f"{where}."):
            raise MissionError(f"{src}: {msg}") from exc
        raise _err(src, where, msg) from exc


def mission_from_mapping(data: Any, source: str = "<mapping>") -> Mission:
    """Validate a parsed YAML mapping and build a :class:`Mission`.

    Raises:
        MissionError: naming the first invalid field and the reason.
    """
    src = source
    if not isinstance(data, dict):
        raise MissionError(f"{src}: top level must be a mapping, got {type(data).__name__}")
    allowed = {"name", "description", "seed", "method", "structure", "reference", "areas", "time", "obstacles",
               "breakdown", "initial", "metrics", "airframe", "law", "planner", "baseline", "safety", "mavlink",
               "observation", "join", "scale"}
    _check_keys(src, "", data, allowed)
    if "scale" in data:
        return apply_scale(mission_from_mapping({k: v for k, v in data.items() if k != "scale"}, src),
                           data["scale"], src)
    name = data.get("name", Path(src).stem)
    if not isinstance(name, str) or not name:
        raise _err(src, "name", f"must be a non-empty string, got {name!r}")
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(src, "seed", f"must be a non-negative integer, got {seed!r}")
    method = data.get("method", "ltm")
    if method not in ("ltm", "olfati-saber"):
        raise _err(src, "method", f"must be 'ltm' or 'olfati-saber', got {method!r}")

    st = _section(src, data, "structure")
    _check_keys(src, "structure", st, {"block_rows", "block_cols", "spacing", "a", "b", "block_size"})
    if "block_rows" in st or "block_cols" in st:
        rows: list[int] = st.get("block_rows", [])
        cols: list[int] = st.get("block_cols", [])
        for key, val in (("block_rows", rows), ("block_cols", cols)):
            if not isinstance(val, list) or not val or not all(isinstance(x, int) and x > 0 for x in val):
                raise _err(src, f"structure.{key}", f"must be a non-empty list of positive integers, got {val!r}")
    else:
        a, b = st.get("a", 8), st.get("b", 10)
        size = st.get("block_size", [3, 3])
        for key, val in (("a", a), ("b", b)):
            if isinstance(val, bool) or not isinstance(val, int) or val < 2 or val % 2:
                raise _err(src, f"structure.{key}", f"must be an even integer >= 2 (eq 4), got {val!r}")
        if (not isinstance(size, list) or len(size) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)):
            raise _err(src, "structure.block_size", f"must be [n_l, m_k] positive integers, got {size!r}")
        rows, cols = [size[0]] * a, [size[1]] * b
    spacing = _pair(src, "structure.spacing", st.get("spacing", [1.5, 1.5]))
    if spacing[0] <= 0 or spacing[1] <= 0:
        raise _err(src, "structure.spacing", f"must be positive, got {list(spacing)}")
    try:
        structure = build_structure(rows, cols, spacing[0], spacing[1])
    except ValueError as exc:
        raise _err(src, "structure", str(exc)) from exc

    ref = _section(src, data, "reference")
    _check_keys(src, "reference", ref, {"start", "velocity", "start_centre"})
    pr = _pair(src, "reference.velocity", ref.get("velocity", [0.24, 0.32]))
    if "start" in ref and "start_centre" in ref:
        raise _err(src, "reference", "give either start (q^r(0)) or start_centre (formation centre), not both")
    if "start" in ref:
        qr0 = _pair(src, "reference.start", ref["start"])
    else:
        c = _pair(src, "reference.start_centre", ref.get("start_centre", [25.0, -5.0]))
        qr0 = (c[0] - float(structure.centre[0]), c[1] - float(structure.centre[1]))

    areas = _section(src, data, "areas")
    _check_keys(src, "areas", areas, {"A", "B"})
    area: dict[str, tuple[float, float, float, float]] = {}
    for key, default in (("A", (0.0, 50.0, -30.0, 20.0)), ("B", (90.0, 140.0, 90.0, 140.0))):
        val = areas.get(key, list(default))
        if not isinstance(val, list) or len(val) != 4:
            raise _err(src, f"areas.{key}", f"must be [x_min, x_max, y_min, y_max], got {val!r}")
        x0, x1, y0, y1 = (_num(src, f"areas.{key}[{i}]", x) for i, x in enumerate(val))
        xs = (x0, x1, y0, y1)
        if xs[0] >= xs[1] or xs[2] >= xs[3]:
            raise _err(src, f"areas.{key}", f"min must be below max, got {list(xs)}")
        area[key] = xs

    tcfg = _simple_dc(src, "time", TimeConfig, _section(src, data, "time"))

    osec = _section(src, data, "obstacles")
    _check_keys(src, "obstacles", osec, {"circles", "random"})
    circles = []
    for i, c in enumerate(osec.get("circles", []) or []):
        if not isinstance(c, dict):
            raise _err(src, f"obstacles.circles[{i}]", "must be a mapping with centre and radius")
        _check_keys(src, f"obstacles.circles[{i}]", c, {"centre", "radius"})
        if "centre" not in c or "radius" not in c:
            raise _err(src, f"obstacles.circles[{i}]", "needs both centre and radius")
        cx, cy = _pair(src, f"obstacles.circles[{i}].centre", c["centre"])
        r = _num(src, f"obstacles.circles[{i}].radius", c["radius"], positive=True)
        circles.append((cx, cy, r))
    rnd = osec.get("random", {}) or {}
    if not isinstance(rnd, dict):
        raise _err(src, "obstacles.random", "must be a mapping")
    _check_keys(src, "obstacles.random", rnd, {"count", "radius", "arc", "lateral", "min_gap"})
    count = rnd.get("count", 0)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise _err(src, "obstacles.random.count", f"must be a non-negative integer, got {count!r}")
    ocfg = ObstacleConfig(
        circles=tuple(circles),
        random_count=count,
        radius=_pair(src, "obstacles.random.radius", rnd.get("radius", [1.0, 3.0]), ordered=True),
        arc=_pair(src, "obstacles.random.arc", rnd.get("arc", [45.0, 105.0]), ordered=True),
        lateral=_pair(src, "obstacles.random.lateral", rnd.get("lateral", [-15.0, 15.0]), ordered=True),
        min_gap=_num(src, "obstacles.random.min_gap", rnd.get("min_gap", 8.0), nonneg=True),
    )
    if ocfg.radius[0] <= 0:
        raise _err(src, "obstacles.random.radius", f"radii must be positive, got {list(ocfg.radius)}")

    air = _simple_dc(src, "airframe", AirframeLimits, _section(src, data, "airframe"))
    joins = _parse_join(src, data.get("join"), structure, rows, cols, spacing, qr0, pr, tcfg, air, circles)
    if joins:
        structure = build_structure(rows, cols, spacing[0], spacing[1], extra_blocks=tuple(j.block for j in joins))

    bsec = _section(src, data, "breakdown")
    _check_keys(src, "breakdown", bsec, {"t", "groups", "middle", "t_window", "middle_pool"})
    groups = bsec.get("groups", []) or []
    if not isinstance(groups, list) or not all(isinstance(g, int) and not isinstance(g, bool) for g in groups):
        raise _err(src, "breakdown.groups", f"must be a list of group ids, got {groups!r}")
    for g in groups:
        if not 0 <= g < structure.n_groups:
            raise _err(src, "breakdown.groups", f"group id {g} outside 0..{structure.n_groups - 1}")
    middle = bsec.get("middle", 0)
    if isinstance(middle, bool) or not isinstance(middle, int) or not 0 <= middle <= structure.n_groups:
        raise _err(src, "breakdown.middle", f"must be an integer in 0..{structure.n_groups}, got {middle!r}")
    pool = bsec.get("middle_pool", 0)
    if isinstance(pool, bool) or not isinstance(pool, int) or not 0 <= pool <= structure.n_groups:
        raise _err(src, "breakdown.middle_pool", f"must be an integer in 0..{structure.n_groups}, got {pool!r}")
    if 0 < pool < middle:
        raise _err(src, "breakdown.middle_pool", f"must be at least middle={middle}, got {pool}")
    t_nom = _num(src, "breakdown.t", bsec.get("t", math.inf), nonneg=True, allow_inf=True)
    t_win = _num(src, "breakdown.t_window", bsec.get("t_window", 0.0), nonneg=True)
    if math.isfinite(t_nom) and t_win > t_nom:
        raise _err(src, "breakdown.t_window", f"must not exceed t={t_nom} (no breakdown before t = 0), got {t_win}")
    bcfg = BreakdownConfig(t=t_nom, groups=tuple(groups), middle=middle, t_nominal=t_nom, t_window=t_win,
                           middle_pool=pool)

    icfg = _simple_dc(src, "initial", InitialConfig, _section(src, data, "initial"), tuple_keys=("speed",))
    mcfg = _simple_dc(src, "metrics", MetricConfig, _section(src, data, "metrics"))
    for key in ("d_coll", "window", "t_hold", "d_infl"):
        _num(src, f"metrics.{key}", getattr(mcfg, key), positive=True)
    try:
        law = params_from_mapping(LawParams, _section(src, data, "law"), "law")
        planner = params_from_mapping(PlannerParams, _section(src, data, "planner"), "planner")
        base = params_from_mapping(OlfatiParams, _section(src, data, "baseline"), "baseline")
        safety = params_from_mapping(SafetyParams, _section(src, data, "safety"), "safety")
    except ValueError as exc:
        raise MissionError(f"{src}: {exc}") from exc
    mv = _section(src, data, "mavlink")
    _check_keys(src, "mavlink", mv, {"signing_passphrase_env", "adapter", "profile", "clock", "position", "traffic",
                                     "timing", "start", "bringup_timeout", "require_all"})
    adapter = mv.get("adapter", "auto")
    if adapter not in ("auto", "speed_yawrate", "velocity", "arduplane"):
        raise _err(src, "mavlink.adapter", f"must be auto, speed_yawrate, velocity or arduplane, got {adapter!r}")
    profile = mv.get("profile", "fwswarm")
    if profile not in ("fwswarm", "arduplane", "arduplane-sitl"):
        raise _err(src, "mavlink.profile", f"must be fwswarm, arduplane or arduplane-sitl, got {profile!r}")
    choices: dict[str, str] = {}
    for key, options in (("position", ("local", "global")), ("traffic", ("members", "relay")),
                         ("timing", ("frames", "arrival"))):
        value = mv.get(key, options[0])
        if value not in options:
            raise _err(src, f"mavlink.{key}", f"must be {' or '.join(options)}, got {value!r}")
        choices[key] = str(value)
    clock = mv.get("clock", "lockstep")
    if clock not in ("lockstep", "realtime"):
        raise _err(src, "mavlink.clock", f"must be lockstep or realtime, got {clock!r}")
    start = mv.get("start", "air")
    if start not in ("air", "ground"):
        raise _err(src, "mavlink.start", f"must be air or ground, got {start!r}")
    if start == "ground":
        if choices["timing"] != "arrival" or clock != "realtime":
            raise _err(src, "mavlink.start", "ground needs mavlink.clock: realtime and mavlink.timing: arrival (the "
                                             "take-off runs on the autopilots' own clocks before the formation's t = 0)")
        if joins:
            raise _err(src, "mavlink.start", "ground cannot be combined with join groups (they launch in the air)")
    bringup_timeout = mv.get("bringup_timeout", 60.0)
    if isinstance(bringup_timeout, bool) or not isinstance(bringup_timeout, (int, float)) or not (
            0.0 < float(bringup_timeout) < math.inf):
        raise _err(src, "mavlink.bringup_timeout", f"must be a positive number of seconds, got {bringup_timeout!r}")
    require_all = mv.get("require_all", False)
    if not isinstance(require_all, bool):
        raise _err(src, "mavlink.require_all", f"must be true or false, got {require_all!r}")
    sign_env = mv.get("signing_passphrase_env")
    if sign_env is not None and (not isinstance(sign_env, str) or not sign_env.strip()):
        raise _err(src, "mavlink.signing_passphrase_env", f"must be an environment variable name, got {sign_env!r}")
    observation = data.get("observation", "ideal")
    if observation not in OBSERVATIONS:
        raise _err(src, "observation", f"must be one of {', '.join(OBSERVATIONS)}, got {observation!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, "description", "must be a string")
    return realise_breakdown(Mission(
        name=name, description=desc, seed=seed, method=method, structure=structure,
        block_rows=tuple(rows), block_cols=tuple(cols), spacing=spacing, qr0=qr0, pr=pr,
        area_a=area["A"], area_b=area["B"], time=tcfg, obstacles=ocfg, breakdown=bcfg, initial=icfg,
        metrics=mcfg, airframe=air, law=law, planner=planner, baseline=base, safety=safety,
        signing_passphrase_env=sign_env, mavlink_adapter=adapter, mavlink_profile=profile, mavlink_clock=clock,
        mavlink_position=choices["position"], mavlink_traffic=choices["traffic"], mavlink_timing=choices["timing"],
        mavlink_start=str(start), mavlink_bringup_timeout=float(bringup_timeout), mavlink_require_all=require_all,
        observation=observation, source=src, join=joins,
    ))


_JOIN_OVERLAP_WINDOW = 10.0
"""Launches less than this many seconds apart are checked against each other (s; the earlier one
predicted straight on at its launch velocity)."""


def _ints2(src: str, path: str, val: Any, what: str) -> tuple[int, int]:
    if (not isinstance(val, (list, tuple)) or len(val) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in val)):
        raise _err(src, path, f"must be {what} (two positive integers), got {val!r}")
    return int(val[0]), int(val[1])


def _parse_join(src: str, raw: Any, base: Structure, rows: list[int], cols: list[int],
                spacing: tuple[float, float], qr0: tuple[float, float], pr: tuple[float, float], tcfg: TimeConfig,
                air: AirframeLimits, circles: list[tuple[float, float, float]]) -> tuple[JoinConfig, ...]:
    """Validate the mission's ``join:`` list and resolve every group's block (see :class:`JoinConfig`).

    Checks, each a one-line :class:`MissionError` naming the entry and field: the keys and their types; ``t``
    inside the run (0 < t < t_end) and on the dt grid; the launch speed within the airframe's limits; a named
    block inside the structure, reserved (l + k even) and not given twice; a block size that matches the
    block; a free block left for every join; and the launch layout at least one slot spacing (the smaller of
    ``structure.spacing``) from the nominal formation at the launch time, from every explicit obstacle
    circle's surface and from every other join launched less than 10 s before or after (that one predicted
    straight on at its launch velocity).
    """
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise _err(src, "join", f"must be a list of groups to launch later, got {type(raw).__name__}")
    a, b = len(rows), len(cols)
    entries: list[dict[str, Any]] = []
    named: dict[tuple[int, int], int] = {}
    for n, e in enumerate(raw):
        w = f"join[{n}]"
        if not isinstance(e, dict):
            raise _err(src, w, "must be a mapping with t and at")
        _check_keys(src, w, e, {"t", "at", "velocity", "block", "block_size"})
        for key in ("t", "at"):
            if key not in e:
                raise _err(src, f"{w}.{key}", "is required")
        t = _num(src, f"{w}.t", e["t"])
        if not 0.0 < t < tcfg.t_end:
            raise _err(src, f"{w}.t", f"must be inside the run (0 < t < time.t_end = {tcfg.t_end:g} s), got {t:g}")
        if abs(t / tcfg.dt - round(t / tcfg.dt)) > 1e-6:
            raise _err(src, f"{w}.t", f"must be a multiple of time.dt = {tcfg.dt:g} s, got {t:g}")
        at = _pair(src, f"{w}.at", e["at"])
        vel = _pair(src, f"{w}.velocity", e.get("velocity", list(pr)))
        speed = math.hypot(*vel)
        if not air.v_min - 1e-12 <= speed <= air.v_max + 1e-12:
            raise _err(src, f"{w}.velocity", f"speed {speed:g} m/s outside the airframe's [v_min, v_max] = "
                                             f"[{air.v_min:g}, {air.v_max:g}] m/s")
        size = _ints2(src, f"{w}.block_size", e["block_size"], "[n_l, m_k]") if "block_size" in e else None
        block = None
        if "block" in e:
            l, k = _ints2(src, f"{w}.block", e["block"], "[l, k]")
            if not (l <= a and k <= b):
                raise _err(src, f"{w}.block", f"block ({l}, {k}) is outside the {a} x {b} structure")
            if block_is_occupied(l, k):
                raise _err(src, f"{w}.block", f"block ({l}, {k}) holds a group of the structure (eq. 4: l + k odd); "
                                              "a join needs a reserved block (l + k even)")
            if (l, k) in named:
                raise _err(src, f"{w}.block", f"block ({l}, {k}) is already given to join[{named[(l, k)]}]")
            shape = (rows[l - 1], cols[k - 1])
            if size is not None and size != shape:
                raise _err(src, f"{w}.block_size", f"block ({l}, {k}) holds {shape[0]} x {shape[1]} UAVs, "
                                                   f"got {list(size)}")
            named[(l, k)] = n
            block = (l, k)
        entries.append({"t": t, "at": at, "vel": vel, "size": size, "block": block})
    blocks = resolve_join_blocks(entries, base, qr0, pr)
    row0 = np.concatenate([[0], np.cumsum(rows)])
    col0 = np.concatenate([[0], np.cumsum(cols)])
    out = []
    for n, e in enumerate(entries):
        got = blocks[n]
        if got is None:
            want = f" of {e['size'][0]} x {e['size'][1]}" if e["size"] else ""
            raise _err(src, f"join[{n}].block", f"no free reserved block{want} is left for this group")
        l, k = got
        out.append(JoinConfig(group=base.n_groups + n, t=e["t"], at=e["at"], velocity=e["vel"], block=(l, k),
                              block_size=(rows[l - 1], cols[k - 1]), picked=e["block"] is None))
    # launch layouts: at + the block's slot pattern about its centre
    layouts = []
    for j in out:
        l, k = j.block
        ii, jj = np.meshgrid(np.arange(j.block_size[0]), np.arange(j.block_size[1]), indexing="ij")
        sx = (col0[k - 1] + jj.ravel()) * spacing[0]
        sy = (row0[l - 1] + ii.ravel()) * spacing[1]
        pat = np.stack([sx - sx.mean(), sy - sy.mean()], axis=1)
        layouts.append(np.asarray(j.at) + pat)
    clear = min(spacing)
    for n, j in enumerate(out):
        p = layouts[n]
        nominal = np.asarray(qr0) + np.asarray(pr) * j.t + base.slot
        d = float(np.min(np.hypot(*(p[:, None, :] - nominal[None, :, :]).transpose(2, 0, 1))))
        if d < clear:
            raise _err(src, f"join[{n}].at", f"the launch layout comes within {d:.2f} m of the formation's nominal "
                                             f"slots at t = {j.t:g} s (at least {clear:g} m); launch it farther away")
        for c, (cx, cy, r) in enumerate(circles):
            gap = float(np.min(np.hypot(p[:, 0] - cx, p[:, 1] - cy))) - r
            if gap < clear:
                raise _err(src, f"join[{n}].at", f"the launch layout comes within {gap:.2f} m of obstacles.circles[{c}] "
                                                 f"(at least {clear:g} m)")
        for m, o in enumerate(out):
            if m == n or not (o.t <= j.t and (o.t < j.t or m < n)) or j.t - o.t > _JOIN_OVERLAP_WINDOW:
                continue
            q = layouts[m] + np.asarray(o.velocity) * (j.t - o.t)
            d = float(np.min(np.hypot(*(p[:, None, :] - q[None, :, :]).transpose(2, 0, 1))))
            if d < clear:
                raise _err(src, f"join[{n}]", f"its launch overlaps join[{m}]'s: {d:.2f} m apart at t = {j.t:g} s "
                                              f"(at least {clear:g} m)")
    return tuple(out)


def resolve_join_blocks(entries: list[dict[str, Any]], base: Structure, qr0: tuple[float, float],
                        pr: tuple[float, float]) -> list[tuple[int, int] | None]:
    """The block of every join (the ground station's deterministic pick for those that name none).

    Args:
        entries: per join ``t`` (s), ``at`` (m, ENU), ``block`` ((l, k) or None) and ``size`` ((n_l, m_k) or None).
        base: the structure without the joins.
        qr0, pr: q^r(0) (m) and p^r (m/s).

    Returns:
        Per entry its (l, k), or None when no free reserved block (of the wanted size) is left. Named blocks
        are reserved first; then, in launch order (``t``, then list order), each join without one gets the
        free reserved block of its size on the edge of the structure (first or last block row or column: a
        group flies into it from outside without passing between other groups; inner blocks only when no edge
        block is left) whose nominal centre q^r(t) + B at its launch time is nearest to ``at`` (ties: the
        smallest (l, k)).
    """
    taken = {e["block"] for e in entries if e["block"] is not None}
    out: list[tuple[int, int] | None] = [e["block"] for e in entries]
    row0 = np.concatenate([[0], np.cumsum(base.n_l)])
    col0 = np.concatenate([[0], np.cumsum(base.m_k)])
    free = reserved_blocks(base)
    for n in sorted(range(len(entries)), key=lambda i: (entries[i]["t"], i)):
        e = entries[n]
        if e["block"] is not None:
            continue
        best: tuple[bool, float, tuple[int, int]] | None = None
        for l, k in free:
            if (l, k) in taken or (e["size"] is not None and e["size"] != (base.n_l[l - 1], base.m_k[k - 1])):
                continue
            cx = qr0[0] + pr[0] * e["t"] + (col0[k - 1] + 0.5 * (base.m_k[k - 1] - 1)) * base.dx
            cy = qr0[1] + pr[1] * e["t"] + (row0[l - 1] + 0.5 * (base.n_l[l - 1] - 1)) * base.dy
            inner = not (l in (1, len(base.n_l)) or k in (1, len(base.m_k)))
            key = (inner, round(math.hypot(cx - e["at"][0], cy - e["at"][1]), 9), (l, k))
            if best is None or key < best:
                best = key
        if best is not None:
            out[n] = best[2]
            taken.add(best[2])
    return out


def apply_scale(m: Mission, sec: Any, src: str) -> Mission:
    """The ``scale:`` section applied to the paper-scale mission ``m`` (``docs/scale.md``).

    ``scale: {length: L, speed: V, pinned: {...}}``: every field is multiplied by its factor
    (:func:`gcs.mission.scale.scale_mission`), then the ``pinned`` values -- a mapping laid out like the mission's
    sections ``time``, ``initial``, ``metrics``, ``airframe``, ``law``, ``planner``, ``baseline``,
    ``safety``, in SI units, not scaled -- replace the scaled ones and the sections are validated again.
    E.g. ``pinned: {time: {dt: 0.1, control_period: 0.1}}`` keeps a 10 Hz autopilot's rate at any scale.

    Raises:
        MissionError: naming ``scale.<key>`` and the reason.
    """
    from gcs.mission.scale import SECTIONS, scale_mission

    if not isinstance(sec, dict):
        raise _err(src, "scale", f"must be a mapping {{length: L, speed: V}}, got {type(sec).__name__}")
    _check_keys(src, "scale", sec, {"length", "speed", "pinned"})
    lv = []
    for key in ("length", "speed"):
        if key not in sec:
            raise _err(src, f"scale.{key}", "missing (scale needs both length and speed)")
        lv.append(_num(src, f"scale.{key}", sec[key], positive=True))
    out = realise_breakdown(scale_mission(m, lv[0], lv[1]))
    pins = sec.get("pinned") or {}
    if not isinstance(pins, dict):
        raise _err(src, "scale.pinned", f"must be a mapping of sections, got {type(pins).__name__}")
    _check_keys(src, "scale.pinned", pins, set(SECTIONS))
    for name, pin in pins.items():
        where = f"scale.pinned.{name}"
        if not isinstance(pin, dict):
            raise _err(src, where, f"must be a mapping, got {type(pin).__name__}")
        current = getattr(out, name)
        merged = {f.name: getattr(current, f.name) for f in fields(current)}
        _check_keys(src, where, pin, set(merged))
        merged.update(pin)
        if name in ("time", "initial", "metrics", "airframe"):
            new = _simple_dc(src, where, type(current), merged, tuple_keys=("speed",) if name == "initial" else ())
        else:
            try:
                new = params_from_mapping(type(current), merged, where)
            except ValueError as exc:
                raise MissionError(f"{src}: {exc}") from exc
        if name == "metrics":
            for key in ("d_coll", "window", "t_hold", "d_infl"):
                _num(src, f"{where}.{key}", getattr(new, key), positive=True)
        out = replace(out, **{name: new})
    return out


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission YAML file.

    Raises:
        MissionError: unreadable file, YAML syntax error or invalid field (one line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"{p}: cannot read mission: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise MissionError(f"{p}: not a mission YAML file: not UTF-8 text (byte {exc.start})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "?"
        if isinstance(exc, yaml.reader.ReaderError):  # binary or control characters, no line/column mark
            ch = exc.character
            code = ord(ch) if isinstance(ch, str) and len(ch) == 1 else int(ch) if isinstance(ch, int) else 0
            raise MissionError(f"{p}: not a mission YAML file: unacceptable character #x{code:04x} "
                               f"at position {exc.position}") from exc
        what = " ".join(str(getattr(exc, "problem", None) or exc).split())  # one line
        raise MissionError(f"{p}: YAML syntax error at {where}: {what}") from exc
    return mission_from_mapping(data, str(p))
