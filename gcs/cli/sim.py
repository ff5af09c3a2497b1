"""``fwswarm sim MISSION``: fly one mission in-process and write its outputs.

Output directory: by default a new folder for every run, ``runs/<mission-name>-<method>-seed<N>-<YYYYMMDD-HHMMSS>``
(``-loopback-`` before ``seed`` with ``--observation mavlink``); ``--out DIR`` names it, and a DIR that already
holds files is refused unless ``--force``. Files: ``metrics.json``, ``trajectory.npz`` and, unless
``--no-figures``, ``speed.png``, ``position_error.png``, ``paths.png``, ``energy.png`` (+ ``energy.npz``),
written atomically as a set: a run into an existing folder (``--force``) replaces all of its outputs or, if
interrupted, none of them.

Exit status 0 on success, 2 for an invalid or unreadable mission or an unusable --out (one line on
stderr naming the file or field, checked before flying), 130 on Ctrl-C (the folder keeps its
previous outputs).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # (rich is imported where it is used: `fwswarm run`'s parent process never needs it)
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

__all__ = ["add_parser", "run", "load_for_cli", "summary_table", "fmt", "cli_console", "add_output_arguments",
           "mission_data_as_flown"]


def add_output_arguments(p: argparse.ArgumentParser, default: str) -> None:
    """``--out DIR`` and ``--force``, the same for every command that writes a run folder."""
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"output folder (default: a new folder for each run, {default}); refused if it already holds "
                        "files, unless --force")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it already holds files (a run's outputs are replaced)")


def add_flight_arguments(p: argparse.ArgumentParser) -> None:
    """``--seed``, ``--method`` and ``--t-end``, the same for ``fwswarm sim`` and ``fwswarm run``."""
    p.add_argument("--method", choices=("ltm", "olfati-saber"), default=None,
                   help="control method (default: the mission's)")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the mission's)")
    p.add_argument("--t-end", type=float, default=None, metavar="S",
                   help="simulated seconds to fly (default: the mission's time.t_end)")


def add_parser(subparsers: Any) -> None:
    """Register the ``sim`` subcommand (sets ``func=run``)."""
    p = subparsers.add_parser("sim", help="fly a mission in-process and write metrics, trajectory and figures",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file")
    add_flight_arguments(p)
    add_output_arguments(p, "runs/<mission>-<method>-seed<N>-<YYYYMMDD-HHMMSS>")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures and the energy series")
    p.add_argument("--observation", choices=("ideal", "mavlink"), default=None,
                   help="what the controllers observe (default: the mission's `observation`, else ideal): mavlink "
                        "= the autopilots, ground station and controllers of `fwswarm run` in this process, "
                        "coupled by in-memory MAVLink datagrams (same outputs as `fwswarm run`)")
    p.add_argument("--profile", choices=("fwswarm", "arduplane", "arduplane-sitl"), default=None,
                   help="autopilot profile of the simulated vehicles with --observation mavlink (default: the "
                        "mission's mavlink.profile)")
    p.set_defaults(func=run)


def mission_data_as_flown(data: Any, t_end: float) -> Any:
    """The mission mapping ``data`` (parsed YAML) with its end time set to ``t_end`` (SI seconds: pinned under
    ``scale`` when the mission is scaled, so it is not scaled again), and without the groups of ``join`` that
    would take off at or after ``t_end`` (they would never fly). A mapping that is not a mission is returned
    as it is (the loader reports it)."""
    import copy

    if not isinstance(data, dict):
        return data
    data = copy.deepcopy(data)
    if isinstance(data.get("scale"), dict):
        pinned = data["scale"].get("pinned") or {}
        data["scale"]["pinned"] = pinned
        if not isinstance(pinned.get("time"), dict):
            pinned["time"] = {}
        pinned["time"]["t_end"] = t_end
    else:
        if not isinstance(data.get("time"), dict):
            data["time"] = {}
        data["time"]["t_end"] = t_end
    if isinstance(data.get("join"), list):  # launch times are in the mission's units (scaled by L/V)
        sc = data.get("scale") if isinstance(data.get("scale"), dict) else {}
        try:
            t_unit = float(sc.get("length", 1.0)) / float(sc.get("speed", 1.0))
        except (TypeError, ValueError, ZeroDivisionError):
            t_unit = 1.0  # an invalid scale is reported by the mission loader
        data["join"] = [j for j in data["join"] if not (isinstance(j, dict) and isinstance(j.get("t"), (int, float))
                                                        and j["t"] * t_unit >= t_end)]
    return data


def load_for_cli(path: str, method: str | None, seed: int | None, ideal_only: str | None = None,
                 t_end: float | None = None, mavlink: bool = False) -> Any:
    """Load a mission and apply --method/--seed/--t-end; None (after printing the one-line error to
    stderr) when the mission is invalid or unreadable, when ``ideal_only`` names a command that
    runs only the ideal compiled path and the mission asks for ``observation: mavlink``, or when ``mavlink`` (it is
    to fly over MAVLink) and it has more groups than MAVLink's system ids allow."""
    import yaml

    from gcs.mission.load import load_mission, mission_from_mapping
    from gcs.mission.schema import MissionError, mavlink_group_problem

    try:
        m = load_mission(path)
        if t_end is not None:
            if not (t_end > 0 and math.isfinite(t_end)):
                raise MissionError(f"{path}: --t-end: must be a positive number of seconds, got {t_end:g}")
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))  # read and parsed just above
            m = mission_from_mapping(mission_data_as_flown(data, float(t_end)), f"{path} (--t-end {t_end:g})")
        if method is not None:
            m = m.with_method(method)
        if seed is not None:
            if seed < 0:
                raise MissionError(f"{path}: --seed: must be a non-negative integer, got {seed}")
            m = m.with_seed(seed)
        why = mavlink_group_problem(m.structure.n_groups, path) if mavlink else None
        if why is not None:
            raise MissionError(why)
        warn_pinches(m, path)
    except MissionError as exc:
        sys.stderr.write(f"fwswarm: {exc}\n")
        return None
    if ideal_only and m.observation != "ideal":
        sys.stderr.write(f"fwswarm {ideal_only}: {path}: observation: {m.observation} is flown by `fwswarm sim` and "
                         f"`fwswarm run`; {ideal_only} runs only the ideal in-process path (remove the key)\n")
        return None
    return m


def warn_pinches(m: Any, path: str) -> None:
    """One warning line on stderr when two obstacles leave a gap narrower than the formation's turning corridor
    (:func:`gcs.mission.initial.turning_corridor`). The flight goes ahead: the safety layer still acts there,
    but its separation argument (``docs/algorithm.md`` 5.1) does not cover a group pushed through such a gap."""
    from gcs.mission.initial import obstacle_pinches, turning_corridor
    from gcs.mission.schema import generate_obstacles

    pinches = obstacle_pinches(m, generate_obstacles(m))
    if pinches:
        i, j, gap = min(pinches, key=lambda p: p[2])
        sys.stderr.write(f"fwswarm: warning: {path} (seed {m.seed}): {len(pinches)} obstacle gap(s) narrower than the "
                         f"{turning_corridor(m):.2f} m a group needs to turn away in (narrowest: {gap:.2f} m, obstacles "
                         f"{i} and {j}); the safety layer's separation argument does not cover a group pushed through "
                         "(docs/algorithm.md 5.1)\n")


def fmt(value: Any, digits: int = 3) -> str:
    """Compact display of a metric value ("NaN" for NaN/None, %.3g-style otherwise)."""
    if value is None:
        return "NaN"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    f = float(value)
    if not math.isfinite(f):
        return "NaN" if math.isnan(f) else str(f)
    if f != 0 and (abs(f) >= 1e5 or abs(f) < 1e-3):
        return f"{f:.{digits}e}"
    return f"{f:.{digits}g}" if abs(f) < 1000 else f"{f:.0f}"


def percent_progress(console: Console) -> Progress:
    """The progress bar of the multi-run commands (compare, sweep): description, bar, percent, time."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                    TimeElapsedColumn(), console=console)


def summary_table(doc: dict[str, Any], title: str) -> Table:
    """Rich table of the Table I indicators of one ``metrics.json`` document."""
    from rich.table import Table

    tab = Table(title=title, show_lines=False)
    tab.add_column("indicator")
    tab.add_column("value", justify="right")
    tab.add_column("notes")
    n = doc["n_uav"]
    rows = [
        ("gamma (survival)", f"{100 * doc['gamma']:.1f}%" if doc["gamma"] is not None else "NaN",
         f"{doc['n_survived']}/{n} never collided"),
        ("N_u (same final speed)", fmt(doc["N_u"]), f"v* = {fmt(doc['v_star'])} m/s; v*=|p^r|: {doc['N_u_ref']}"),
        ("T_o (s)", fmt(doc["T_o"]), f"t_exit = {fmt(doc['t_exit'])} s, t_conv = {fmt(doc['t_conv'])} s"),
        ("T_p (s, main loop)", fmt(doc["T_p"]), f"{fmt(doc['sim_seconds_per_wall_second'])} sim s / wall s"),
        ("P_u (m)", fmt(doc["P_u"]), "mean path of UAVs alive at T_end"),
        ("k_u traj (1/m)", fmt(doc["k_u_traj"]), f"p99 {fmt(doc['k_u_traj_p99'])}"),
        ("k_u cmd (1/m)", fmt(doc["k_u_cmd"]), f"p99 {fmt(doc['k_u_cmd_p99'])}; beyond the airframe's turn limit: "
         + ("NaN" if doc.get("turn_cmd_saturated") is None else f"{100 * doc['turn_cmd_saturated']:.2f}% of samples")),
        ("k_u swarm (1/m)", fmt(doc["k_u_swarm"]), "smoothed centroid path"),
        ("collisions", str(doc["n_collisions"]), ""),
        ("min separation (m)", fmt(doc["min_separation"]), f"min obstacle gap {fmt(doc['min_obstacle_gap'])} m"),
        ("e_pos during avoidance (m)", fmt(doc["e_pos_avoid_max"]),
         f"min {fmt(doc['e_pos_avoid_min'])}, mean {fmt(doc['e_pos_avoid_mean'])}"),
        ("e_pos at T_end, max (m)", fmt(doc["e_pos_final_max"]), ""),
    ]
    pl = doc.get("planner")
    if pl:
        rows.append(("planner: groups shifted", str(pl["groups_shifted_ever"]),
                     f"at most {pl['groups_shifted_max']} at once, largest offset {fmt(pl['largest_offset_m'])} m, "
                     f"active {fmt(pl['active_s'])} s"))
    sf = doc.get("safety")
    if sf:
        total = max(1, sum(sf.values()))
        rows.append(("safety layer: commands changed", str(sf["modified"]),
                     f"{100 * sf['modified'] / total:.3f}% of UAV control steps; no admissible command: "
                     f"{sf['infeasible']}"))
    ctl = doc.get("controllers")
    if isinstance(ctl, dict) and "safety_modified_total" in ctl:
        rows.append(("safety layer: commands changed", str(ctl["safety_modified_total"]),
                     f"by the group controllers; no admissible command: {ctl['safety_infeasible_total']}"))
    if doc.get("failed_groups"):
        rows.append(("healthy survival", fmt(doc["healthy_survival"]), f"failed groups {doc['failed_groups']}"))
        rows.append(("reached B in formation", fmt(doc["reached_b"]),
                     f"{doc['reached_b_count']} UAVs; all healthy: {doc['healthy_goal_met']}"))
    for r in rows:
        tab.add_row(*r)
    return tab


def cli_console() -> Console:
    """The console of a command's tables and progress: the terminal's width, or wide enough for every
    table when stdout is a pipe or a file (rich would cut it to 80 columns)."""
    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=240)


def run(args: argparse.Namespace) -> int:
    """Run ``fwswarm sim``; returns the exit status."""
    from gcs.cli.interrupt import SafeInterrupt
    from gcs.engine.runner import run_mission
    from gcs.report.outputs import InterruptedAfterCommit, claim_output_dir, release_if_empty, run_stem, write_run

    m = load_for_cli(args.mission, args.method, args.seed, t_end=args.t_end)
    if m is None:
        return 2
    observation = args.observation or m.observation
    profile = args.profile or m.mavlink_profile
    if observation == "mavlink":
        from gcs.mission.schema import mavlink_group_problem

        why = mavlink_group_problem(m.structure.n_groups, args.mission)
        if why is not None:
            sys.stderr.write(f"fwswarm sim: {why}\n")
            return 2
        if m.mavlink_start == "ground":  # a take-off before t = 0 has no place in the loopback's lockstep frames
            sys.stderr.write(f"fwswarm sim: {m.source}: mavlink.start: ground needs real time (fwswarm run); the "
                             "loopback runs lockstep\n")
            return 2
        if profile == "arduplane-sitl":  # its own boot clocks have no place in the loopback's lockstep frames
            sys.stderr.write("fwswarm sim: mavlink.profile arduplane-sitl needs real time (fwswarm run --clock "
                             "realtime); the loopback runs lockstep: use --profile arduplane\n")
            return 2
    elif args.profile is not None:
        sys.stderr.write("fwswarm sim: --profile needs --observation mavlink (the ideal path has no autopilots)\n")
        return 2
    claimed, why = claim_output_dir(args.out, args.force, run_stem(m, "loopback" if observation == "mavlink" else ""))
    if claimed is None:
        sys.stderr.write(f"fwswarm sim: {why}\n")
        return 2
    out = claimed
    console = cli_console()
    if observation == "mavlink":
        try:
            return _run_loopback(m, out, console, figures=not args.no_figures, profile=profile)
        finally:
            release_if_empty(out)
    committed: list[bool] = []
    # a Ctrl-C is raised only where it can be caught (gcs.cli.interrupt): the one fwswarm installed for the
    # command, or one of our own when run() is called in-process
    own = SafeInterrupt.current() is None
    interrupts = SafeInterrupt().install() if own else SafeInterrupt.current()
    assert interrupts is not None
    checkpoint = interrupts.checkpoint  # at every progress step: a Ctrl-C that library code swallowed stops here
    try:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[t]}"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=False) as prog:
            task = prog.add_task(f"{m.name} {m.method} seed {m.seed}", total=m.time.t_end, t="")

            def progress(t_sim: float, t_end: float) -> None:
                checkpoint()
                prog.update(task, completed=t_sim, t=f"{t_sim:.0f}/{t_end:.0f} s")

            res = run_mission(m, progress=progress)
            wtask = prog.add_task("writing outputs", total=None, t="")

            def writing(done: int, total: int, what: str) -> None:
                if what == "done":
                    committed.append(True)
                else:
                    checkpoint()
                prog.update(wtask, completed=done, total=total, t=f"{done}/{total} {what}")

            outputs = write_run(res, out, figures=not args.no_figures, progress=writing)
    except KeyboardInterrupt as exc:
        if committed or isinstance(exc, InterruptedAfterCommit):
            what = f"this run's outputs were already complete in {out}"
        else:
            what = f"the outputs in {out} were not changed"
        sys.stderr.write(f"fwswarm sim: interrupted; {what}\n")
        return 130
    finally:
        if own:
            interrupts.restore()
        release_if_empty(out)
    console.print(summary_table(outputs.metrics, f"{m.name} - {m.method}, seed {m.seed}, N = {m.n_uav}"))
    console.print(f"outputs written to [bold]{outputs.directory}[/bold]: {', '.join(sorted(outputs.files))}")
    return 0


def _run_loopback(m: Any, out: Path, console: Console, *, figures: bool, profile: str) -> int:
    """``fwswarm sim`` with ``observation: mavlink`` (:mod:`gcs.insim.loopback`); returns the exit status."""
    from gcs.insim.loopback import run_loopback

    try:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[t]}"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=False) as prog:
            task = prog.add_task(f"{m.name} {m.method} seed {m.seed} (observation: mavlink)", total=m.time.t_end,
                                 t="")

            def progress(t_sim: float, t_end: float) -> None:
                prog.update(task, completed=t_sim, t=f"{t_sim:.0f}/{t_end:.0f} s")

            doc = run_loopback(m, out, figures=figures, profile=profile, progress=progress)
    except KeyboardInterrupt:
        sys.stderr.write(f"fwswarm sim: interrupted; events.jsonl in {out} is complete up to the interruption\n")
        return 130
    console.print(summary_table(doc, f"{m.name} - {m.method}, seed {m.seed}, N = {m.n_uav}, observation: mavlink"))
    console.print(f"outputs written to [bold]{out}[/bold]")
    if doc.get("outcome") != "end":
        sys.stderr.write(f"fwswarm sim: {doc.get('outcome')}\n")
        return 1
    return 0
