"""``fwswarm sweep MISSION --set SECTION.KEY=V1,V2 ... [--seeds K]``: a parameter grid.

Flies every combination of the given values over the seeds S .. S+K-1 and writes
``sweep.md`` / ``sweep.json`` (one row per combination: survival mean / worst, healthy
survival, N_u, T_o, P_u, minimum separation, UAVs far from their slot at the end), plus
each run's ``metrics.json``. Sections are ``law``, ``planner``, ``baseline``, ``safety``, ``airframe``, ``time``,
``metrics``, ``obstacles``, ``breakdown`` and ``initial``. Runs fly in parallel (``--workers``,
``--dask``); a run that fails is reported with its seed and setting and left out of its row.
Rows are ranked by mean survival, then worst survival, then N_u; the first row is the best
setting. Used for the Olfati-Saber gain sweep and for every law
variant reported in ``docs/reproducing-the-paper.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import re
import sys
from typing import Any

import yaml
from rich.table import Table

from gcs.cli.runs import add_parallel_arguments, run_specs, table_console
from gcs.cli.sim import add_output_arguments, load_for_cli

__all__ = ["add_parser", "run", "parse_set", "apply_setting"]

_SECTIONS = ("law", "planner", "baseline", "safety", "airframe", "time", "metrics", "obstacles", "breakdown",
             "initial")


def add_parser(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser("sweep", help="fly a parameter grid over seeds and rank the settings",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file")
    p.add_argument("--method", choices=("ltm", "olfati-saber"), default=None, help="override the mission's method")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=V1,V2",
                   help="grid axis, e.g. baseline.c1_alpha=1,10,30 (repeatable)")
    p.add_argument("--zip", dest="zips", action="append", default=[], metavar="SECTION.KEY=V1,V2",
                   help="axis that varies together with the other --zip axes (same number of values), "
                        "e.g. --zip time.dt=0.05,0.025 --zip time.control_period=0.05,0.025")
    p.add_argument("--seeds", type=int, default=3, help="number of seeds K (default 3)")
    p.add_argument("--seed", type=int, default=None, help="first seed S (default: the mission's)")
    add_output_arguments(p, "runs/<mission>-<method>-sweep-<YYYYMMDD-HHMMSS>")
    add_parallel_arguments(p)
    p.set_defaults(func=run)


def parse_set(text: str) -> tuple[str, str, list[Any]]:
    """Parse ``SECTION.KEY=V1,V2`` into (section, key, values); values are YAML scalars.

    Raises:
        ValueError: naming the malformed axis.
    """
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ValueError(f"--set {text!r}: expected SECTION.KEY=V1,V2")
    lhs, rhs = text.split("=", 1)
    section, key = lhs.split(".", 1)
    if section not in _SECTIONS:
        raise ValueError(f"--set {text!r}: section must be one of {', '.join(_SECTIONS)}")
    values = [yaml.safe_load(v) for v in rhs.split(",") if v.strip()]
    if not values:
        raise ValueError(f"--set {text!r}: no values")
    return section, key, values


def apply_setting(mission: Any, settings: tuple[tuple[str, str, Any], ...]) -> Any:
    """Return ``mission`` with every ``(section, key, value)`` applied.

    All keys of one section are replaced together, so coupled values (dt with the control
    period) are validated as a whole by the section's dataclass.

    Raises:
        ValueError: unknown key or invalid value, naming ``section.key``.
    """
    by_section: dict[str, dict[str, Any]] = {}
    for section, key, value in settings:
        obj = getattr(mission, section)
        names = {f.name for f in dataclasses.fields(obj)}
        if key not in names:
            raise ValueError(f"{section}.{key}: unknown parameter (known: {', '.join(sorted(names))})")
        if isinstance(value, str) and value.lower() in ("inf", ".inf"):
            value = math.inf
        by_section.setdefault(section, {})[key] = value
    for section, values in by_section.items():
        label = ", ".join(f"{section}.{k}={v!r}" for k, v in values.items())
        try:
            new = dataclasses.replace(getattr(mission, section), **values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{label}: {exc}") from exc
        mission = dataclasses.replace(mission, **{section: new})
    return mission


def _stat(values: list[Any], worst: str) -> tuple[float, float]:
    xs = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not xs:
        return math.nan, math.nan
    w = min(xs) if worst == "min" else max(xs)
    return sum(xs) / len(xs), w


def run(args: argparse.Namespace) -> int:
    """Run ``fwswarm sweep``; returns the exit status (1 if a run failed, 2 for bad input)."""
    from gcs.insim.parallel import RunSpec
    from gcs.report.outputs import claim_output_dir, release_if_empty, write_json

    m0 = load_for_cli(args.mission, args.method, args.seed, ideal_only="sweep")
    if m0 is None:
        return 2
    try:
        axes = [parse_set(s) for s in args.sets]
        zips = [parse_set(s) for s in args.zips]
        if args.seeds < 1:
            raise ValueError(f"--seeds: must be >= 1, got {args.seeds}")
        grid: list[list[tuple[tuple[str, str, Any], ...]]] = [[((sec, key, v),) for v in vals] for sec, key, vals in axes]
        if zips:
            n = len(zips[0][2])
            if any(len(z[2]) != n for z in zips):
                raise ValueError("--zip axes need the same number of values")
            grid.append([tuple((sec, key, vals[i]) for sec, key, vals in zips) for i in range(n)])
        combos = [tuple(x for part in c for x in part) for c in itertools.product(*grid)]
        axes = axes + zips
        missions = [apply_setting(m0, combo) for combo in combos]
    except ValueError as exc:
        sys.stderr.write(f"fwswarm sweep: {exc}\n")
        return 2
    seeds = [m0.seed + i for i in range(args.seeds)]
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", m0.name)
    out, why = claim_output_dir(args.out, args.force, f"{safe}-{m0.method}-sweep")
    if out is None:
        sys.stderr.write(f"fwswarm sweep: {why}\n")
        return 2
    console = table_console()
    labels = [", ".join(f"{sec}.{key}={v}" for sec, key, v in combo) or "(mission as is)" for combo in combos]
    specs = [RunSpec(m.with_seed(s), labels[c], str(out / f"combo{c:03d}-seed{s}"))
             for c, m in enumerate(missions) for s in seeds]
    try:
        outcomes = run_specs(console, specs, args, "sweep")
    finally:
        release_if_empty(out)
    if outcomes is None:
        return 2
    n_failed = sum(1 for o in outcomes if not o.ok)
    rows: list[dict[str, Any]] = []
    for c, combo in enumerate(combos):
        mine = outcomes[c * len(seeds):(c + 1) * len(seeds)]
        ok = [(s, o.metrics) for s, o in zip(seeds, mine, strict=True) if o.ok and o.metrics is not None]
        docs = [d for _, d in ok]
        g_mean, g_worst = _stat([d["gamma"] for d in docs], "min")
        h_mean, h_worst = _stat([d.get("healthy_survival") for d in docs], "min")
        nu_mean, nu_worst = _stat([d["N_u"] for d in docs], "min")
        to_mean, _ = _stat([d["T_o"] for d in docs], "max")
        pu_mean, _ = _stat([d["P_u"] for d in docs], "max")
        sep_mean, sep_worst = _stat([d.get("min_separation") for d in docs], "min")
        rb_mean, rb_worst = _stat([d.get("reached_b") for d in docs], "min")
        ef_mean, ef_worst = _stat([d.get("e_pos_final_max") for d in docs], "max")
        rows.append({
            "setting": {f"{sec}.{key}": v for sec, key, v in combo}, "label": labels[c],
            "gamma_mean": g_mean, "gamma_worst": g_worst, "healthy_mean": h_mean, "healthy_worst": h_worst,
            "N_u_mean": nu_mean, "N_u_worst": nu_worst, "T_o_mean": to_mean,
            "T_o_nan": sum(1 for d in docs if _is_nan(d["T_o"])), "P_u_mean": pu_mean,
            "min_sep_mean": sep_mean, "min_sep_worst": sep_worst, "reached_b_mean": rb_mean,
            "reached_b_worst": rb_worst, "e_final_max_mean": ef_mean, "e_final_max_worst": ef_worst,
            "n_runs": len(docs),
            "failed": [{"seed": o.seed, "error": o.error} for o in mine if not o.ok],
            "per_seed": [{"seed": s, "gamma": d["gamma"], "N_u": d["N_u"], "T_o": d["T_o"], "P_u": d["P_u"],
                          "collisions": len(d["collisions"])} for s, d in ok],
        })
    rows.sort(key=lambda r: (-_nz(r["gamma_mean"]), -_nz(r["gamma_worst"]), -_nz(r["N_u_mean"])))
    doc = {"mission": m0.name, "method": m0.method, "seeds": seeds, "axes": [f"{s}.{k}" for s, k, _ in axes],
           "rows": rows, "ranking": "mean survival, then worst survival, then mean N_u"}
    write_json(out / "sweep.json", doc)
    (out / "sweep.md").write_text(_markdown(doc), encoding="utf-8")
    table = Table(title=f"sweep - {m0.name} ({m0.method}), seeds {seeds[0]}..{seeds[-1]}")
    table.add_column("setting", overflow="fold", min_width=24)
    for col in ( "gamma mean", "gamma worst", "N_u mean", "T_o NaN", "in B, formation", "P_u m",
                "min sep m"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["label"], _pct(r["gamma_mean"]), _pct(r["gamma_worst"]), f"{r['N_u_mean']:.1f}",
                      f"{r['T_o_nan']}/{r['n_runs']}", _pct(r["reached_b_mean"]), f"{r['P_u_mean']:.1f}",
                      f"{r['min_sep_worst']:.3f}")
    console.print(table)
    console.print(f"written to [bold]{out}[/bold]: sweep.md, sweep.json; best: {rows[0]['label']}")
    if n_failed:
        console.print(f"[red]{n_failed} run(s) failed[/red]: see 'failed' in sweep.json")
        return 1
    return 0


def _is_nan(x: Any) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def _nz(x: float) -> float:
    return -1e300 if math.isnan(x) else x


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.2f}%"


def _markdown(doc: dict[str, Any]) -> str:
    seeds = doc["seeds"]
    lines = [f"# Sweep: {doc['mission']} ({doc['method']}), seeds {seeds[0]}..{seeds[-1]}", "",
             f"Ranked by {doc['ranking']}. Survival = fraction of all UAVs that never collided.", "",
             "| setting | survival mean | survival worst | healthy mean | N_u mean | T_o NaN | in B in formation "
             "| max slot error at end (m) | P_u (m) | min sep worst (m) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        lines.append(f"| {r['label']} | {_pct(r['gamma_mean'])} | {_pct(r['gamma_worst'])} | {_pct(r['healthy_mean'])} "
                     f"| {r['N_u_mean']:.1f} | {r['T_o_nan']}/{r['n_runs']} | {_pct(r['reached_b_mean'])} "
                     f"| {r['e_final_max_mean']:.2f} | {r['P_u_mean']:.1f} "
                     f"| {r['min_sep_worst']:.3f} |")
    return "\n".join(lines) + "\n"
