"""Loading missions: YAML text and mappings validated into :class:`gcs.mission.schema.Mission`.

The file format is the pydantic models of :mod:`gcs.mission.model` (types, defaults, unknown keys, the
sections' own checks); this module builds the runtime :class:`Mission` from a validated
:class:`gcs.mission.model.MissionFile`: the structure, the reference start, the checks that need the built
structure (breakdown group ids and counts, the join groups' launch times, blocks and layouts), and the
``scale:`` section. Invalid input raises :class:`gcs.mission.schema.MissionError` whose message names the
field and the reason in one line, e.g. ``missions/x.yaml: time.dt: must be a positive number, got -1``.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from gcs.mission.model import PINNED, JoinEntry, MissionFile, ScaleSection, SectionError, build_section, first_error
from gcs.mission.schema import (
    BreakdownConfig,
    JoinConfig,
    Mission,
    MissionError,
    ObstacleConfig,
    TimeConfig,
    realise_breakdown,
)
from swarm.limits import AirframeLimits
from swarm.structure import Structure, block_is_occupied, build_structure, reserved_blocks

__all__ = ["load_mission", "mission_from_mapping", "mission_from_file", "resolve_join_blocks", "apply_scale"]


def _err(src: str, path: str, reason: str) -> MissionError:
    return MissionError(f"{src}: {path}: {reason}")


def mission_from_mapping(data: Any, source: str = "<mapping>") -> Mission:
    """Validate a parsed YAML mapping and build a :class:`Mission`.

    Raises:
        MissionError: naming the first invalid field and the reason.
    """
    try:
        doc = MissionFile.model_validate(data)
    except ValidationError as exc:
        raise MissionError(first_error(exc, source)) from exc
    return mission_from_file(doc, source)


def mission_from_file(doc: MissionFile, src: str) -> Mission:
    """The runtime :class:`Mission` of a validated mission file (``src`` names it in errors and ``Mission.source``).

    Raises:
        MissionError: a check that needs the built structure failed (one line naming the field).
    """
    st = doc.structure
    if st.block_rows is not None and st.block_cols is not None:
        rows, cols = list(st.block_rows), list(st.block_cols)
    else:
        rows, cols = [st.block_size[0]] * st.a, [st.block_size[1]] * st.b
    spacing = st.spacing
    try:
        structure = build_structure(rows, cols, spacing[0], spacing[1])
    except ValueError as exc:
        raise _err(src, "structure", str(exc)) from exc
    ref = doc.reference
    pr = ref.velocity
    if ref.start is not None:
        qr0 = ref.start
    else:
        c = ref.start_centre if ref.start_centre is not None else (25.0, -5.0)
        qr0 = (c[0] - float(structure.centre[0]), c[1] - float(structure.centre[1]))
    tcfg = _section(src, doc, "time")
    o = doc.obstacles
    circles = [(c.centre[0], c.centre[1], c.radius) for c in o.circles]
    ocfg = ObstacleConfig(circles=tuple(circles), random_count=o.random.count, radius=o.random.radius,
                          arc=o.random.arc, lateral=o.random.lateral, min_gap=o.random.min_gap)
    air = _section(src, doc, "airframe")
    joins = _parse_join(src, doc.join, structure, rows, cols, spacing, qr0, pr, tcfg, air, circles)
    if joins:
        structure = build_structure(rows, cols, spacing[0], spacing[1], extra_blocks=tuple(j.block for j in joins))
    bcfg = _breakdown(src, doc, structure.n_groups)
    sections = {key: _section(src, doc, key) for key in PINNED if key not in ("time", "airframe")}
    mv = doc.mavlink
    if mv.start == "ground" and joins:
        raise _err(src, "mavlink.start", "ground cannot be combined with join groups (they launch in the air)")
    m = realise_breakdown(Mission(
        name=doc.name if doc.name is not None else Path(src).stem, description=doc.description, seed=doc.seed,
        method=doc.method, structure=structure, block_rows=tuple(rows), block_cols=tuple(cols), spacing=spacing,
        qr0=qr0, pr=pr, area_a=doc.areas.A, area_b=doc.areas.B, time=tcfg, obstacles=ocfg, breakdown=bcfg,
        initial=sections["initial"], metrics=sections["metrics"], airframe=air, law=sections["law"],
        planner=sections["planner"], baseline=sections["baseline"], safety=sections["safety"],
        signing_passphrase_env=mv.signing_passphrase_env, mavlink_adapter=mv.adapter, mavlink_profile=mv.profile,
        mavlink_clock=mv.clock, mavlink_position=mv.position, mavlink_traffic=mv.traffic, mavlink_timing=mv.timing,
        mavlink_start=mv.start, mavlink_bringup_timeout=mv.bringup_timeout,
        mavlink_require_all=mv.require_all, observation=doc.observation, source=src, join=joins,
    ))
    return m if doc.scale is None else apply_scale(m, doc.scale, src)


def _section(src: str, doc: MissionFile, key: str) -> Any:
    """The runtime dataclass of section ``key`` from the keys the file set (its defaults fill in the rest)."""
    sec = getattr(doc, key)
    try:
        return build_section(PINNED[key], {k: getattr(sec, k) for k in sec.model_fields_set}, key)
    except SectionError as exc:  # the section's model ran the same build: only if it was bypassed
        raise MissionError(f"{src}: {exc}") from exc


def _breakdown(src: str, doc: MissionFile, n_groups: int) -> BreakdownConfig:
    b = doc.breakdown
    for g in b.groups:
        if not 0 <= g < n_groups:
            raise _err(src, "breakdown.groups", f"group id {g} outside 0..{n_groups - 1}")
    for key in ("middle", "middle_pool"):
        val = getattr(b, key)
        if isinstance(val, bool) or not isinstance(val, int) or not 0 <= val <= n_groups:
            raise _err(src, f"breakdown.{key}", f"must be an integer in 0..{n_groups}, got {val!r}")
    if 0 < b.middle_pool < b.middle:
        raise _err(src, "breakdown.middle_pool", f"must be at least middle={b.middle}, got {b.middle_pool}")
    return BreakdownConfig(t=b.t, groups=b.groups, middle=b.middle, t_nominal=b.t, t_window=b.t_window,
                           middle_pool=b.middle_pool)


_JOIN_OVERLAP_WINDOW = 10.0
"""Launches less than this many seconds apart are checked against each other (s; the earlier one
predicted straight on at its launch velocity)."""


def _parse_join(src: str, raw: tuple[JoinEntry, ...], base: Structure, rows: list[int], cols: list[int],
                spacing: tuple[float, float], qr0: tuple[float, float], pr: tuple[float, float], tcfg: TimeConfig,
                air: AirframeLimits, circles: list[tuple[float, float, float]]) -> tuple[JoinConfig, ...]:
    """Check the mission's ``join:`` entries against the run and resolve every group's block (see :class:`JoinConfig`).

    The keys and their types are the model's (:class:`gcs.mission.model.JoinEntry`). Checks here, each a one-line
    :class:`MissionError` naming the entry and field: ``t`` inside the run (0 < t < t_end) and on the dt grid;
    the launch speed within the airframe's limits; a named block inside the structure, reserved (l + k even) and
    not given twice; a block size that matches the block; a free block left for every join; and the launch
    layout at least one slot spacing (the smaller of ``structure.spacing``) from the nominal formation at the
    launch time, from every explicit obstacle circle's surface and from every other join launched less than 10 s
    before or after (that one predicted straight on at its launch velocity).
    """
    a, b = len(rows), len(cols)
    entries: list[dict[str, Any]] = []
    named: dict[tuple[int, int], int] = {}
    for n, entry in enumerate(raw):
        w = f"join[{n}]"
        t = entry.t
        if not 0.0 < t < tcfg.t_end:
            raise _err(src, f"{w}.t", f"must be inside the run (0 < t < time.t_end = {tcfg.t_end:g} s), got {t:g}")
        if abs(t / tcfg.dt - round(t / tcfg.dt)) > 1e-6:
            raise _err(src, f"{w}.t", f"must be a multiple of time.dt = {tcfg.dt:g} s, got {t:g}")
        vel = entry.velocity if entry.velocity is not None else pr
        speed = math.hypot(*vel)
        if not air.v_min - 1e-12 <= speed <= air.v_max + 1e-12:
            raise _err(src, f"{w}.velocity", f"speed {speed:g} m/s outside the airframe's [v_min, v_max] = "
                                             f"[{air.v_min:g}, {air.v_max:g}] m/s")
        size = entry.block_size
        block = None
        if entry.block is not None:
            l, k = entry.block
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
        entries.append({"t": t, "at": entry.at, "vel": vel, "size": size, "block": block})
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


def apply_scale(m: Mission, sec: ScaleSection, src: str) -> Mission:
    """The ``scale:`` section applied to the paper-scale mission ``m`` (``docs/scale.md``).

    ``scale: {length: L, speed: V, pinned: {...}}``: every field is multiplied by its factor
    (:func:`gcs.mission.scale.scale_mission`), then the ``pinned`` values -- a mapping laid out like the mission's
    sections ``time``, ``initial``, ``metrics``, ``airframe``, ``law``, ``planner``, ``baseline``,
    ``safety``, in SI units, not scaled -- replace the scaled ones and the sections are validated again.
    E.g. ``pinned: {time: {dt: 0.1, control_period: 0.1}}`` keeps a 10 Hz autopilot's rate at any scale.
    (The section's keys and value types were checked by :class:`gcs.mission.model.ScaleSection`.)

    Raises:
        MissionError: naming ``scale.<key>`` and the reason.
    """
    from gcs.mission.scale import scale_mission

    out = realise_breakdown(scale_mission(m, sec.length, sec.speed))
    for name in PINNED:
        pin = getattr(sec.pinned, name)
        if pin is None:
            continue
        current = getattr(out, name)
        merged = {f.name: getattr(current, f.name) for f in fields(current)}
        merged.update({k: getattr(pin, k) for k in pin.model_fields_set})
        try:
            new = build_section(type(current), merged, f"scale.pinned.{name}")
        except SectionError as exc:
            raise MissionError(f"{src}: {exc}") from exc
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
