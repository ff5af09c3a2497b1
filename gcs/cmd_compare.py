"""``fwswarm compare MISSION``: the proposed method against the Olfati-Saber baseline [34].

Both methods fly the same mission with the same seeds S .. S+K-1 (same obstacles and
initial state). Writes ``table1.md`` and ``table1.json`` laid out like the paper's
Table I (rows N_u, gamma, T_o, T_p, P_u, k_u; columns proposed, baseline [34],
improvement, and the paper's own numbers for reference), plus one ``metrics.json`` per
run under ``<method>-seed<S>/`` (``--save-runs`` adds trajectories and figures).

With K > 1 every cell is "mean / worst / best" over the seeds, where worst and best follow
the indicator's direction. A NaN value (T_o not converged) counts as the worst; the mean
is over the finite values, and the cell says on how many seeds the value was NaN. The
improvement column compares the means with the formulas of ``algorithm.md`` 4.7.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from gcs.cmd_sim import fmt, load_for_cli, percent_progress
from swarm.metrics import MIXED_BASES_NOTE, format_improvement, improvement

__all__ = ["add_parser", "run", "ROWS", "Row", "aggregate", "build_table", "render_markdown"]

METHODS = ("ltm", "olfati-saber")


@dataclass(frozen=True)
class Row:
    """One Table I row: metrics.json key, label, direction and the paper's values (Table I)."""

    key: str
    label: str
    higher_is_better: bool
    paper_proposed: str = ""
    paper_baseline: str = ""
    paper_improvement: str = ""
    percent: bool = False


ROWS = (
    Row("N_u", "N_u", True, "360", "337", "6.8%"),
    Row("gamma", "gamma", True, "100%", "97%", "3.0%", percent=True),
    Row("T_o", "T_o (s)", False, "4.5", "NaN", "95%"),
    Row("T_p", "T_p (s)", False, "15.3", "23.5", "53.6%"),
    Row("P_u", "P_u (m)", False, "152 (printed 'Km')", "164", "7.9%"),
    Row("k_u_traj", "k_u traj, max (1/m)", False, "12 (printed 'Km^-1')", "34", "88.9%"),
    Row("k_u_traj_p99", "k_u traj, p99 (1/m)", False),
    Row("k_u_cmd", "k_u cmd, max (1/m)", False),
    Row("k_u_cmd_p99", "k_u cmd, p99 (1/m)", False),
    Row("k_u_swarm", "k_u swarm (1/m)", False, "12 (printed 'Km^-1')", "34", "88.9%"),
)
"""Rows of the table; the paper's numbers are read from the seed text's Table I."""

FORMULAS = (
    "Improvement (algorithm.md 4.7), always relative to the baseline b, proposed p: "
    "lower-is-better (T_o, T_p, P_u, k_u): (b - p) / b; higher-is-better (N_u, gamma): (p - b) / b; "
    "'n/a' when either value is NaN."
)


def add_parser(subparsers: Any) -> None:
    """Register the ``compare`` subcommand (sets ``func=run``)."""
    p = subparsers.add_parser("compare", help="proposed method vs the Olfati-Saber baseline, Table I",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file")
    p.add_argument("--out", default=None, help="output directory (default runs/<mission>-compare-seed<S>-k<K>)")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds K (default 1)")
    p.add_argument("--seed", type=int, default=None, help="first seed S (default: the mission's)")
    p.add_argument("--save-runs", action="store_true", help="also write each run's trajectory and figures")
    p.set_defaults(func=run)


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def aggregate(values: list[float | None], higher_is_better: bool) -> dict[str, Any]:
    """mean / worst / best of one indicator over seeds (NaN is the worst; mean over finite values).

    Returns:
        {"mean", "worst", "best", "n_nan", "values"}.
    """
    a = np.array([_num(v) for v in values], dtype=float)
    fin = a[np.isfinite(a)]
    n_nan = int(a.size - fin.size)
    if fin.size == 0:
        return {"mean": math.nan, "worst": math.nan, "best": math.nan, "n_nan": n_nan, "values": a.tolist()}
    best = float(fin.max() if higher_is_better else fin.min())
    worst = math.nan if n_nan else float(fin.min() if higher_is_better else fin.max())
    return {"mean": float(fin.mean()), "worst": worst, "best": best, "n_nan": n_nan, "values": a.tolist()}


def _cell(agg: dict[str, Any], k: int, percent: bool) -> str:
    def f(x: float) -> str:
        if percent and math.isfinite(x):
            for digits in (1, 2, 3):  # never print a value below 100 % as "100.0%"
                txt = f"{100 * x:.{digits}f}%"
                if x >= 1.0 or not txt.startswith("100."):
                    return txt
            return txt
        return fmt(x)

    if k == 1:
        return f(agg["mean"])
    text = f"{f(agg['mean'])} / {f(agg['worst'])} / {f(agg['best'])}"
    if agg["n_nan"]:
        text += f" (NaN on {agg['n_nan']}/{k})"
    return text


def build_table(docs: dict[str, list[dict[str, Any]]], seeds: list[int]) -> list[dict[str, Any]]:
    """Table rows from the per-run metrics documents ``docs[method]`` (one per seed, in order)."""
    rows = []
    k = len(seeds)
    for row in ROWS:
        prop = aggregate([d.get(row.key) for d in docs["ltm"]], row.higher_is_better)
        base = aggregate([d.get(row.key) for d in docs["olfati-saber"]], row.higher_is_better)
        imp = improvement(prop["mean"], base["mean"], row.higher_is_better)
        rows.append({
            "key": row.key, "label": row.label, "higher_is_better": row.higher_is_better,
            "proposed": prop, "baseline": base, "improvement": imp, "improvement_text": format_improvement(imp),
            "proposed_text": _cell(prop, k, row.percent), "baseline_text": _cell(base, k, row.percent),
            "paper": {"proposed": row.paper_proposed, "baseline": row.paper_baseline,
                      "improvement": row.paper_improvement},
        })
    return rows


def render_markdown(mission: str, seeds: list[int], rows: list[dict[str, Any]],
                    extras: dict[str, list[dict[str, Any]]]) -> str:
    """``table1.md`` text."""
    k = len(seeds)
    cell = "mean / worst / best over seeds " + ", ".join(map(str, seeds)) if k > 1 else f"seed {seeds[0]}"
    lines = [f"# Table I: {mission}", "", f"Cells: {cell}.", "",
             "| Indicator | This work (LTM) | Method in [34] (Olfati-Saber) | Improvement | Paper: this paper | "
             "Paper: [34] | Paper: improvement |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r["paper"]
        lines.append(f"| {r['label']} | {r['proposed_text']} | {r['baseline_text']} | {r['improvement_text']} | "
                     f"{p['proposed']} | {p['baseline']} | {p['improvement']} |")
    lines += ["", FORMULAS, "", MIXED_BASES_NOTE, "",
              "The paper's P_u 'Km' and k_u 'Km^-1' units are read as m and m^-1 for P_u (A -> B is 150 m); "
              "the paper's k_u matches none of our variants' units with certainty (algorithm.md Part 3 items 25-26). "
              "T_p is the wall time of the main loop on this machine, not the paper's i5-9300H; compare the ratio.",
              "", "## Per seed", "", "| method | seed | gamma | collisions | min sep (m) | N_u | T_o (s) | P_u (m) |",
              "|---|---|---|---|---|---|---|---|"]
    for method in METHODS:
        for s, d in zip(seeds, extras[method], strict=True):
            lines.append(f"| {method} | {s} | {fmt(d['gamma'])} | {d['n_collisions']} | {fmt(d['min_separation'])} | "
                         f"{d['N_u']} | {fmt(d['T_o'])} | {fmt(d['P_u'])} |")
    return "\n".join(lines) + "\n"


def _rich_table(title: str, rows: list[dict[str, Any]]) -> Table:
    tab = Table(title=title)
    for col, just in (("indicator", "left"), ("this work (LTM)", "right"), ("[34] Olfati-Saber", "right"),
                      ("improvement", "right"), ("paper: this / [34] / impr.", "left")):
        tab.add_column(col, justify=just)  # type: ignore[arg-type]
    for r in rows:
        p = r["paper"]
        ref = f"{p['proposed']} / {p['baseline']} / {p['improvement']}" if p["proposed"] else ""
        tab.add_row(r["label"], r["proposed_text"], r["baseline_text"], r["improvement_text"], ref)
    return tab


def run(args: argparse.Namespace) -> int:
    """Run ``fwswarm compare``; returns the exit status."""
    from gcs.report import write_json, write_run
    from gcs.sim import run_mission

    m0 = load_for_cli(args.mission, None, args.seed)
    if m0 is None:
        return 2
    if args.seeds < 1:
        sys.stderr.write(f"fwswarm: --seeds: must be >= 1, got {args.seeds}\n")
        return 2
    seeds = [m0.seed + i for i in range(args.seeds)]
    out = Path(args.out) if args.out else Path("runs") / f"{m0.name}-compare-seed{seeds[0]}-k{len(seeds)}"
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    docs: dict[str, list[dict[str, Any]]] = {meth: [] for meth in METHODS}
    total = len(seeds) * len(METHODS) * m0.time.t_end
    with percent_progress(console) as prog:
        task = prog.add_task("compare", total=total)
        done = 0.0
        for s in seeds:
            for meth in METHODS:
                m = m0.with_seed(s).with_method(meth)
                prog.update(task, description=f"{meth} seed {s}")

                def progress(t_sim: float, t_end: float, base: float = done) -> None:
                    prog.update(task, completed=base + t_sim)

                res = run_mission(m, progress=progress)
                done += m.time.t_end
                outs = write_run(res, out / f"{meth}-seed{s}", figures=args.save_runs, trajectory=args.save_runs)
                docs[meth].append(outs.metrics)
    rows = build_table(docs, seeds)
    per_seed = [{"method": meth, "seed": s, **{k: v for k, v in d.items() if k != "collisions"}}
                for meth in METHODS for s, d in zip(seeds, docs[meth], strict=True)]
    doc = {"mission": m0.name, "source": m0.source, "seeds": seeds, "methods": {"proposed": "ltm",
                                                                               "baseline": "olfati-saber"},
           "rows": rows, "per_seed": per_seed, "improvement_formulas": FORMULAS, "note": MIXED_BASES_NOTE}
    write_json(out / "table1.json", doc)
    (out / "table1.md").write_text(render_markdown(m0.name, seeds, rows, docs), encoding="utf-8")
    title = f"Table I - {m0.name}, N = {m0.n_uav}, seeds {seeds[0]}..{seeds[-1]}"
    console.print(_rich_table(title, rows))
    console.print(FORMULAS)
    console.print(f"written to [bold]{out}[/bold]: table1.md, table1.json, <method>-seed<S>/metrics.json")
    return 0
