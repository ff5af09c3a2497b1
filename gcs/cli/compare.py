"""``fwswarm compare MISSION``: the proposed method against the Olfati-Saber baseline [34].

Both methods fly the same mission with the same seeds S .. S+K-1 (same obstacles and
initial state). Writes ``table1.md`` and ``table1.json`` laid out like the paper's
Table I (rows N_u, gamma, T_o, T_p, P_u, k_u; columns proposed, baseline [34],
improvement, and the paper's own numbers for reference), plus one ``metrics.json`` per
run under ``<method>-seed<S>/`` (``--save-runs`` adds trajectories and figures).

With K > 1 every cell is "mean / worst / best" over the seeds, where worst and best follow
the indicator's direction. A NaN value (T_o not converged) counts as the worst; the mean
is over the finite values, and the cell says on how many seeds the value was NaN. The
improvement column compares the means with the formulas of ``docs/algorithm.md`` section 10.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.table import Table

from gcs.cli.runs import add_parallel_arguments, run_specs, table_console
from gcs.cli.sim import add_output_arguments, fmt, load_for_cli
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
    baseline_na: str = ""
    """Non-empty: a flock cannot score this indicator; the baseline cell shows "n/a" and this reason."""


ROWS = (
    Row("N_u", "N_u", True, "360", "337", "6.8%"),
    Row("gamma", "gamma", True, "100%", "97%", "3.0%", percent=True),
    Row("T_o", "T_o (s)", False, "4.5", "NaN", "95%", baseline_na="no slots to converge to"),
    Row("T_p", "T_p (s)", False, "15.3", "23.5", "53.6%"),
    Row("P_u", "P_u (m)", False, "152 (printed 'Km')", "164", "7.9%"),
    Row("k_u_traj", "k_u traj, max (1/m)", False, "12 (printed 'Km^-1')", "34", "88.9%"),
    Row("k_u_traj_p99", "k_u traj, p99 (1/m)", False),
    Row("k_u_cmd", "k_u cmd, max (1/m)", False),
    Row("k_u_cmd_p99", "k_u cmd, p99 (1/m)", False),
    Row("turn_cmd_saturated", "turn commands beyond the airframe's limit", False, percent=True),
    Row("k_u_swarm", "k_u swarm (1/m)", False, "12 (printed 'Km^-1')", "34", "88.9%"),
    Row("speed_consensus_final", "speed disagreement at T_end (m/s)", False),
    Row("lattice_irregularity_final", "lattice irregularity at T_end (d = 1.5 m)", False),
)
"""Rows of the table; the paper's numbers are read from the seed text's Table I."""

FORMULAS = (
    "Improvement (docs/algorithm.md section 10), always relative to the baseline b, proposed p: "
    "lower-is-better (T_o, T_p, P_u, k_u): (b - p) / b; higher-is-better (N_u, gamma): (p - b) / b; "
    "'n/a' when either value is NaN."
)


PERTURBATIONS = {
    "none": "the mission as it is",
    "cell": "neighbour list reach +1 m (time.neighbour_margin = 1): only the order of the sums changes",
    "relabel": "aircraft stored in a seeded permuted order (Mission.relabelled(1)): same layout, other array order",
    "dt-half": "integration step dt / 2 (control period and log rate kept)",
}
"""Perturbations of ``--perturb`` that must not change a robust result."""


def add_parser(subparsers: Any) -> None:
    """Register the ``compare`` subcommand (sets ``func=run``)."""
    p = subparsers.add_parser("compare", help="proposed method vs the Olfati-Saber baseline, Table I",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file")
    add_output_arguments(p, "runs/<mission>-compare-seed<S>-k<K>-<YYYYMMDD-HHMMSS>")
    p.add_argument("--seeds", default="1", metavar="K|A-B|A,B",
                   help="K seeds from --seed (default 1), an inclusive range A-B (e.g. 101-200) or a list")
    p.add_argument("--seed", type=int, default=None, help="first seed S for --seeds K (default: the mission's)")
    p.add_argument("--save-runs", action="store_true", help="also write each run's trajectory and figures")
    p.add_argument("--intervals", action="store_true",
                   help="held-out table: 95%% intervals (Wilson for rates, bootstrap over layouts for means), "
                        "layouts with any loss, minimum-separation distribution (heldout.md / heldout.json)")
    p.add_argument("--perturb", action="append", default=[], choices=sorted(PERTURBATIONS), metavar="NAME",
                   help="also fly every run under this perturbation (repeatable): "
                        + "; ".join(f"{k}: {v}" for k, v in PERTURBATIONS.items() if k != "none"))
    p.add_argument("--perturb-methods", choices=("both", "ltm"), default="both",
                   help="fly the --perturb runs with both methods (default) or only the proposed one "
                        "(half the runs; the held-out table then has no baseline column under perturbations)")
    add_parallel_arguments(p)
    p.set_defaults(func=run)


def perturbed(m: Any, name: str) -> Any:
    """The mission ``m`` under perturbation ``name`` (:data:`PERTURBATIONS`)."""
    if name == "none":
        return m
    if name == "cell":
        return dataclasses.replace(m, time=dataclasses.replace(m.time, neighbour_margin=m.time.neighbour_margin + 1.0))
    if name == "relabel":
        return m.relabelled(1)
    if name == "dt-half":
        t = m.time
        return dataclasses.replace(m, time=dataclasses.replace(t, dt=t.dt / 2, log_every=t.log_every * 2))
    raise ValueError(f"--perturb: unknown perturbation {name!r} (known: {', '.join(PERTURBATIONS)})")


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


def improvement_text(prop_mean: float, base_mean: float, imp: float) -> str:
    """The improvement cell; a ratio instead of a percentage when the two differ by more than 10x
    (a percentage of -5 000 % says less than "51x [34]")."""
    if math.isfinite(imp) and abs(imp) > 10 and base_mean != 0:
        return f"{prop_mean / base_mean:.3g}x [34]"
    return format_improvement(imp)


def build_table(docs: dict[str, list[dict[str, Any]]], seeds: list[int]) -> list[dict[str, Any]]:
    """Table rows from the per-run metrics documents ``docs[method]`` (one per seed, in order)."""
    rows = []
    k = len(seeds)
    for row in ROWS:
        prop = aggregate([d.get(row.key) for d in docs["ltm"]], row.higher_is_better)
        base = aggregate([d.get(row.key) for d in docs["olfati-saber"]], row.higher_is_better)
        imp = math.nan if row.baseline_na else improvement(prop["mean"], base["mean"], row.higher_is_better)
        rows.append({
            "key": row.key, "label": row.label, "higher_is_better": row.higher_is_better,
            "proposed": prop, "baseline": base, "improvement": imp,
            "improvement_text": improvement_text(prop["mean"], base["mean"], imp),
            "proposed_text": _cell(prop, k, row.percent),
            "baseline_text": f"n/a ({row.baseline_na})" if row.baseline_na else _cell(base, k, row.percent),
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
              "the paper's k_u matches none of our variants' units with certainty (docs/algorithm.md section 11). "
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
    """Run ``fwswarm compare``; returns the exit status (1 if a run failed, 2 for bad input)."""
    from gcs.insim.parallel import RunSpec
    from gcs.report.heldout import parse_seeds
    from gcs.report.outputs import claim_output_dir, release_if_empty, write_json

    m0 = load_for_cli(args.mission, None, args.seed, ideal_only="compare")
    if m0 is None:
        return 2
    try:
        seeds = parse_seeds(args.seeds, m0.seed)
        perturbs = ["none"] + [p for p in dict.fromkeys(args.perturb) if p != "none"]
        variants = {p: perturbed(m0, p) for p in perturbs}
    except ValueError as exc:
        sys.stderr.write(f"fwswarm compare: {exc}\n")
        return 2
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", m0.name)
    out, why = claim_output_dir(args.out, args.force, f"{safe}-compare-seed{seeds[0]}-k{len(seeds)}")
    if out is None:
        sys.stderr.write(f"fwswarm compare: {why}\n")
        return 2
    console = table_console()
    def flown(p: str) -> tuple[str, ...]:
        return METHODS if p == "none" or args.perturb_methods == "both" else ("ltm",)

    keys = [(p, s, meth) for p in perturbs for s in seeds for meth in flown(p)]
    specs = [RunSpec(variants[p].with_seed(s).with_method(meth), "" if p == "none" else f"perturb {p}",
                     str(out / ("" if p == "none" else p) / f"{meth}-seed{s}"), figures=args.save_runs,
                     trajectory=args.save_runs) for p, s, meth in keys]
    try:
        outcomes = run_specs(console, specs, args, "compare")
    finally:
        release_if_empty(out)
    if outcomes is None:
        return 2
    by_key = dict(zip(keys, outcomes, strict=True))
    n_failed = sum(1 for o in outcomes if not o.ok)
    held: dict[str, Any] = {}
    for p in perturbs:
        meths = flown(p)
        ok_seeds = [s for s in seeds if all(by_key[(p, s, meth)].ok for meth in meths)]
        failed = [{"method": by_key[(p, s, meth)].method, "seed": s, "error": by_key[(p, s, meth)].error}
                  for s in seeds for meth in meths if not by_key[(p, s, meth)].ok]
        if not ok_seeds:
            console.print(f"[red]no seed flew with {' and '.join(meths)}[/red] under perturbation {p}")
            continue
        docs: dict[str, list[dict[str, Any]]] = {meth: [by_key[(p, s, meth)].metrics or {} for s in ok_seeds]
                                                 for meth in meths}
        if len(meths) == 1:
            if args.intervals:
                held[p] = heldout_section(docs, ok_seeds, PERTURBATIONS[p])
            continue
        rows = build_table(docs, ok_seeds)
        per_seed = [{"method": meth, "seed": s, **{k: v for k, v in d.items() if k != "collisions"}}
                    for meth in METHODS for s, d in zip(ok_seeds, docs[meth], strict=True)]
        doc = {"mission": m0.name, "source": m0.source, "seeds": ok_seeds, "perturbation": p,
               "perturbation_text": PERTURBATIONS[p], "failed_runs": failed,
               "methods": {"proposed": "ltm", "baseline": "olfati-saber"},
               "rows": rows, "per_seed": per_seed, "improvement_formulas": FORMULAS, "note": MIXED_BASES_NOTE}
        stem = "table1" if p == "none" else f"table1-{p}"
        write_json(out / f"{stem}.json", doc)
        (out / f"{stem}.md").write_text(render_markdown(m0.name, ok_seeds, rows, docs), encoding="utf-8")
        suffix = "" if p == "none" else f", perturbation {p}"
        title = f"Table I - {m0.name}, N = {m0.n_uav}, seeds {_seed_text(ok_seeds)}{suffix}"
        console.print(_rich_table(title, rows))
        if args.intervals:
            held[p] = heldout_section(docs, ok_seeds, PERTURBATIONS[p])
    console.print(FORMULAS)
    written = "table1.md, table1.json, <method>-seed<S>/metrics.json"
    if args.intervals and held:
        hdoc = {"mission": m0.name, "source": m0.source, "seeds": seeds, "perturbations": held}
        write_json(out / "heldout.json", hdoc)
        (out / "heldout.md").write_text(render_heldout(m0.name, seeds, held), encoding="utf-8")
        console.print(render_heldout(m0.name, seeds, held), markup=False, highlight=False)
        written += ", heldout.md, heldout.json"
    console.print(f"written to [bold]{out}[/bold]: {written}")
    if n_failed:
        console.print(f"[red]{n_failed} run(s) failed[/red]: see 'failed_runs' in table1*.json")
        return 1
    return 0


def _seed_text(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


HELDOUT_ROWS = (
    ("gamma", "survival gamma", True, True),
    ("N_u", "N_u", True, False),
    ("T_o", "T_o (s)", False, False),
    ("P_u", "P_u (m)", False, False),
    ("T_p", "T_p (s)", False, False),
    ("k_u_traj_p99", "k_u traj p99 (1/m)", False, False),
    ("k_u_cmd_p99", "k_u cmd p99 (1/m)", False, False),
    ("turn_cmd_saturated", "turn commands beyond the airframe's limit", False, True),
    ("min_separation", "min separation (m)", True, False),
    ("speed_consensus_final", "speed disagreement at T_end (m/s)", False, False),
    ("lattice_irregularity_final", "lattice irregularity at T_end", False, False),
)
"""(key, label, higher is better, is a rate) of the held-out table."""


def heldout_section(docs: dict[str, list[dict[str, Any]]], seeds: list[int], text: str) -> dict[str, Any]:
    """Intervals of one perturbation: per method, every :data:`HELDOUT_ROWS` indicator (mean, 95 %
    bootstrap interval over layouts, worst, best), survival over aircraft with its Wilson interval,
    layouts with any loss (Wilson interval of the loss-free rate) and the minimum-separation distribution."""
    from gcs.report.heldout import separation_distribution, summarise, wilson

    sec: dict[str, Any] = {"text": text, "n_layouts": len(seeds), "methods": {}}
    for meth in METHODS:
        if meth not in docs:
            continue
        ds = docs[meth]
        ind = {key: summarise([d.get(key) for d in ds], hib, seed=i)
               for i, (key, _, hib, _) in enumerate(HELDOUT_ROWS)}
        n_air = sum(int(d["n_uav"]) for d in ds)
        n_alive = sum(int(round(float(d["gamma"]) * int(d["n_uav"]))) for d in ds)
        lossy = [s for s, d in zip(seeds, ds, strict=True) if int(d.get("n_collisions", 0)) > 0]
        sec["methods"][meth] = {
            "indicators": ind,
            "survival_aircraft": {"survived": n_alive, "n": n_air, "rate": n_alive / n_air if n_air else math.nan,
                                  "wilson95": list(wilson(n_alive, n_air))},
            "layouts_with_loss": {"count": len(lossy), "n": len(ds), "seeds": lossy,
                                  "loss_free_wilson95": list(wilson(len(ds) - len(lossy), len(ds)))},
            "aircraft_lost": {str(s): int(d["n_uav"]) - int(round(float(d["gamma"]) * int(d["n_uav"])))
                              for s, d in zip(seeds, ds, strict=True) if int(d.get("n_collisions", 0)) > 0},
            "min_separation": separation_distribution([d.get("min_separation") for d in ds]),
        }
        if meth == "olfati-saber":
            sec["methods"][meth]["indicators"]["T_o"]["not_applicable"] = "a flock has no slots"
    return sec


def _ci(x: dict[str, Any], pct: bool = False) -> str:
    def f(v: float) -> str:
        return "NaN" if not math.isfinite(v) else (f"{100 * v:.2f}%" if pct else fmt(v))

    text = f"{f(x['mean'])} [{f(x['ci'][0])}, {f(x['ci'][1])}] (worst {f(x['worst'])}, best {f(x['best'])})"
    if x["n_nan"]:
        text += f", NaN on {x['n_nan']}/{x['n']}"
    return text


def render_heldout(mission: str, seeds: list[int], held: dict[str, Any]) -> str:
    """``heldout.md``: one table per perturbation, LTM and Olfati-Saber side by side."""
    lines = [f"# Held-out Table I: {mission}, {len(seeds)} layouts (seeds {_seed_text(seeds)})", "",
             "Cells: mean over layouts [95 % percentile bootstrap interval over layouts] (worst, best). "
             "Survival over aircraft: rate [95 % Wilson interval] (aircraft of one layout are not independent; "
             "the bootstrap interval of the per-layout mean is the layout-level one). NaN T_o: not converged.", ""]
    for p, sec in held.items():
        ms = sec["methods"]
        lines += [f"## Perturbation: {p} ({sec['text']}), {sec['n_layouts']} layouts", "",
                  "| indicator | this work (LTM) | [34] Olfati-Saber |", "|---|---|---|"]
        both = "olfati-saber" in ms
        for key, label, _, is_rate in HELDOUT_ROWS:
            a = _ci(ms["ltm"]["indicators"][key], is_rate)
            b = ("not flown" if not both else "n/a (a flock has no slots)" if key == "T_o"
                 else _ci(ms["olfati-saber"]["indicators"][key], is_rate))
            lines.append(f"| {label} | {a} | {b} |")
        cells = []
        for meth in METHODS:
            if meth not in ms:
                cells.append("not flown")
                continue
            sa = ms[meth]["survival_aircraft"]
            cells.append(f"{sa['survived']}/{sa['n']} = {100 * sa['rate']:.3f}% "
                         f"[{100 * sa['wilson95'][0]:.3f}%, {100 * sa['wilson95'][1]:.3f}%]")
        lines.append(f"| survival over aircraft | {cells[0]} | {cells[1]} |")
        cells = []
        for meth in METHODS:
            if meth not in ms:
                cells.append("not flown")
                continue
            lw = ms[meth]["layouts_with_loss"]
            lost = ms[meth]["aircraft_lost"]
            worst = max(lost.values()) if lost else 0
            cells.append(f"{lw['count']}/{lw['n']} (loss-free [{100 * lw['loss_free_wilson95'][0]:.1f}%, "
                         f"{100 * lw['loss_free_wilson95'][1]:.1f}%]; most lost on one layout: {worst})")
        lines.append(f"| layouts with any loss | {cells[0]} | {cells[1]} |")
        cells = []
        for meth in METHODS:
            if meth not in ms:
                cells.append("not flown")
                continue
            sd = ms[meth]["min_separation"]
            q = sd["quantiles"]
            below = ", ".join(f"< {k} m: {v}" for k, v in sd["below"].items())
            cells.append(f"min {fmt(q.get('min'))}, p5 {fmt(q.get('p05'))}, p25 {fmt(q.get('p25'))}, "
                         f"median {fmt(q.get('p50'))}; layouts {below}" if q else "n/a")
        lines.append(f"| min separation distribution (m) | {cells[0]} | {cells[1]} |")
        lines.append("")
    return "\n".join(lines) + "\n"
