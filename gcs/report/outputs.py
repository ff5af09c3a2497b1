"""Run outputs: Table I metrics (``metrics.json``), the trajectory log (``trajectory.npz``)
and the paper-style figures.

Theory of operation: a :class:`gcs.engine.runner.SimResult` is first viewed as a
:class:`Trajectory` (plain arrays, no mission object), which is also what
:func:`load_trajectory` returns, so metrics and figures can be recomputed from a saved
run. :func:`metric_input` maps a Trajectory onto :class:`swarm.metrics.MetricInput`;
:func:`metrics_dict` produces the JSON document whose NaN/inf values become ``null``.
Nothing here prints; the CLI modules own the console.

Atomic outputs: :func:`write_run` writes every file under a temporary name in the output folder
(:class:`OutputStaging`), and only when all of them are complete renames them into place in one
quick step, during which Ctrl-C is deferred; output files of an earlier run that this run does not
produce are removed in the same step, so a folder never mixes two runs. An interruption before
that step leaves the previous outputs untouched (the temporary files are removed); if the process
dies during it (SIGKILL, power loss), the file ``INCOMPLETE`` says so. :func:`write_json` and
:func:`atomic_write_text` replace single files the same way.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.engine.runner import SimResult
from gcs.mission.initial import obstacle_pinches, turning_corridor
from gcs.mission.schema import Mission
from gcs.report.outdir import (  # (re-exported: the run folders, for what imports only them)
    check_output_dir,
    claim_output_dir,
    default_run_dir,
    folder_contents,
    new_run_dir,
    prepare_output_dir,
    release_if_empty,
    run_stem,
)
from gcs.report.trajectory import (
    Trajectory,
    json_safe,
    load_trajectory,
    save_trajectory,
    savez,
    tolerances_from,
    trajectory_from_result,
)
from swarm.energy import EnergySeries, energy_series
from swarm.metrics import Indicators, MetricInput, Tolerances, table1_indicators
from swarm.safety import SAFETY_OUTCOMES
from swarm.structure import member_lists
from vehicle_sim.model import CollisionEvent

__all__ = [
    "Trajectory",
    "RunOutputs",
    "REQUIRED_KEYS",
    "UNITS",
    "trajectory_from_result",
    "tolerances_from",
    "metric_input",
    "compute_indicators",
    "compute_energy",
    "metrics_dict",
    "json_safe",
    "write_json",
    "save_trajectory",
    "load_trajectory",
    "default_run_dir",
    "run_stem",
    "new_run_dir",
    "claim_output_dir",
    "release_if_empty",
    "folder_contents",
    "write_run",
    "OUTPUT_FILES",
    "INCOMPLETE_MARKER",
    "OutputStaging",
    "atomic_write_text",
    "check_output_dir",
    "prepare_output_dir",
    "InterruptedAfterCommit",
]

OUTPUT_FILES = ("metrics.json", "trajectory.npz", "energy.npz", "speed.png", "position_error.png", "paths.png",
                "energy.png", "planner.png")
"""Every file :func:`write_run` may write (a new run removes the ones it does not write)."""

INCOMPLETE_MARKER = "INCOMPLETE"
"""Present in an output folder only while (or if the process died while) its files were being replaced."""

ProgressFn = Callable[[int, int, str], None]
"""``progress(done, total, what)``: ``done`` of ``total`` output steps finished, ``what`` runs next."""

REQUIRED_KEYS = ("n_uav", "method", "gamma", "N_u", "T_o", "T_p", "P_u", "k_u_traj", "k_u_cmd", "k_u_swarm",
                 "collisions", "sim_time_s", "wall_time_s")
"""Top-level keys every ``metrics.json`` has."""

UNITS = {
    "gamma": "fraction", "N_u": "UAVs", "T_o": "s", "T_p": "s (wall, main loop only)", "P_u": "m",
    "k_u_traj": "1/m", "k_u_cmd": "1/m", "k_u_swarm": "1/m",
    "turn_cmd_saturated": "fraction of samples", "e_pos": "m", "sim_time_s": "s",
    "wall_time_s": "s", "min_separation": "m", "min_obstacle_gap": "m", "positions": "m, ENU (x east, y north)",
}
"""Units of the metrics (also written into ``metrics.json``)."""

@dataclass(frozen=True)
class RunOutputs:
    """What :func:`write_run` wrote and computed."""

    directory: Path
    files: dict[str, Path]
    metrics: dict[str, Any]
    indicators: Indicators


def metric_input(tr: Trajectory) -> MetricInput:
    """Map a :class:`Trajectory` onto the arrays of :func:`swarm.metrics.table1_indicators`."""
    return MetricInput(
        t=np.asarray(tr.t, dtype=float), pos=tr.pos, speed=tr.f("v"), n_psi=tr.f("n_psi"),
        n_psi_cmd=tr.f("n_psi_cmd"), alive=tr.f("alive") > 0.5, failed=tr.f("failed") > 0.5,
        qr=np.asarray(tr.qr, dtype=float), pr=tr.pr, slot=tr.slot, path=tr.path, alive_end=tr.alive_end,
        obstacles=tr.obstacles, area_b=tr.area_b, wall_time_s=tr.scalars.get("wall_time_s", math.nan),
        k_traj_max_full=tr.scalars.get("k_traj_max", math.nan), k_cmd_max_full=tr.scalars.get("k_cmd_max", math.nan),
        heading=tr.f("phi"), launch_t=tr.launch_t,
    )


def compute_indicators(tr: Trajectory, tol: Tolerances | None = None) -> Indicators:
    """Table I indicators of a run (``tol`` defaults to the run's own settings)."""
    return table1_indicators(metric_input(tr), tr.tolerances if tol is None else tol)


def compute_energy(res: SimResult, every_s: float = 1.0) -> EnergySeries:
    """Energy (51) of a run, sampled every ``every_s`` seconds, with the run's law parameters."""
    m: Mission = res.mission
    tr = trajectory_from_result(res)
    ml = member_lists(m.structure, m.law.d_mode, m.law.d_single, m.law.neighbour_set, m.law.r_alpha)
    return energy_series(tr.t, tr.pos, tr.vel, tr.qr, tr.pr, tr.f("alive") > 0.5, tr.f("failed") > 0.5, tr.group,
                         tr.slot, ml, tr.obstacles, m.law, every_s=every_s, c1=tr.f("C1"), c2=tr.f("C2"))


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as strict JSON (``allow_nan=False`` after :func:`json_safe`), atomically."""
    atomic_write_text(Path(path), json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def _tmp_name(path: Path) -> Path:
    """A hidden temporary name next to ``path`` that keeps its suffix (matplotlib and numpy go by it)."""
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` (UTF-8): written to a temporary file in the same folder, then renamed,
    so a reader (or an interruption) sees the old file or the new one, never a part."""
    tmp = _tmp_name(Path(path))
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class InterruptedAfterCommit(KeyboardInterrupt):
    """Ctrl-C arrived while :meth:`OutputStaging.commit` was renaming; it was held until the new outputs
    were complete and in place (``files``), then raised."""

    def __init__(self, files: dict[str, Path]) -> None:
        super().__init__("interrupted after the outputs were written")
        self.files = files


@contextmanager
def _sigint_deferred() -> Iterator[list[int]]:
    """Hold a Ctrl-C (SIGINT) that arrives inside the block; yields the list of held SIGINTs, which
    the caller acts on after the block (main thread only; elsewhere nothing is held). SIGALRM is
    held too (``fwswarm sim`` retries a Ctrl-C with it) and re-delivered 50 ms after the block."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return
    alarms: list[int] = []
    prev_alarm = signal.signal(signal.SIGALRM, lambda signum, frame: alarms.append(signum))
    prev = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield got
    finally:
        signal.signal(signal.SIGINT, prev)
        signal.signal(signal.SIGALRM, prev_alarm)
        if alarms:
            signal.setitimer(signal.ITIMER_REAL, 0.05)
        if prev is signal.SIG_IGN:
            got.clear()


class OutputStaging:
    """A set of output files written under temporary names in ``directory`` and put in place together.

    Usage::

        st = OutputStaging(out)
        try:
            write_something(st.path("metrics.json"))    # a temporary name in ``out``
            files = st.commit(OUTPUT_FILES)             # rename all, remove stale outputs
        finally:
            st.discard()                                # no-op after commit
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self._tmp: dict[str, Path] = {}

    def path(self, name: str) -> Path:
        """The temporary path to write final file ``name`` to (created folder, nothing written)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        tmp = self._tmp.get(name)
        if tmp is None:
            tmp = self._tmp[name] = _tmp_name(self.directory / name)
        return tmp

    def commit(self, known: tuple[str, ...] = OUTPUT_FILES) -> dict[str, Path]:
        """Rename every staged file to its final name and remove the files of ``known`` this set does not
        contain; Ctrl-C is deferred meanwhile. Returns {file name: final path}.

        Raises:
            FileNotFoundError: if a staged file was never written.
        """
        missing = [n for n, t in self._tmp.items() if not t.is_file()]
        if missing:
            raise FileNotFoundError(f"{self.directory}: staged outputs not written: {', '.join(missing)}")
        d = self.directory
        marker = d / INCOMPLETE_MARKER
        out: dict[str, Path] = {}
        with _sigint_deferred() as held:
            atomic_write_text(marker, "fwswarm: this folder's files were being replaced when the process stopped; "
                                      "they may mix two runs. Run again to rewrite it.\n")
            for name in known:
                if name not in self._tmp:
                    (d / name).unlink(missing_ok=True)
            for name, tmp in self._tmp.items():
                os.replace(tmp, d / name)
                out[name] = d / name
            self._tmp.clear()
            marker.unlink()
        if held:
            raise InterruptedAfterCommit(out)
        return out

    def discard(self) -> None:
        """Remove the staged files that were not committed. A Ctrl-C meanwhile is held and dropped: this runs
        while a failure or an earlier Ctrl-C is on its way out, and a second one (``fwswarm sim`` re-raises a
        held one 50 ms later) cut the clean-up short and left temporary files behind (seen under load)."""
        if not self._tmp:
            return
        with _sigint_deferred():
            for tmp in self._tmp.values():
                tmp.unlink(missing_ok=True)
            self._tmp.clear()


def metrics_dict(tr: Trajectory, ind: Indicators, collisions: list[dict[str, object]] | None = None,
                 mission: Mission | None = None) -> dict[str, Any]:
    """The ``metrics.json`` document: :data:`REQUIRED_KEYS` first, then every variant.

    Args:
        tr: the run.
        ind: its indicators.
        collisions: event dicts (``CollisionEvent.as_dict()``); None rebuilds them from ``tr``.
        mission: the mission flown (for the blocks of its late groups in ``join``), if known.
    """
    if collisions is None:
        collisions = []
        for row in tr.collisions:
            air = int(row[2]) == 0
            collisions.append(CollisionEvent(t=float(row[0]), i=int(row[1]), j=int(row[3] if air else row[4]),
                                             kind="aircraft" if air else "obstacle",
                                             distance=float(row[5])).as_dict())
    sc = tr.scalars
    wall = float(sc.get("wall_time_s", math.nan))
    sim = float(sc.get("sim_time_s", math.nan))
    doc: dict[str, Any] = {
        "n_uav": tr.n_uav, "method": tr.method, "gamma": ind.gamma, "N_u": ind.N_u, "T_o": ind.T_o,
        "T_p": ind.T_p, "P_u": ind.P_u, "k_u_traj": ind.k_u_traj, "k_u_cmd": ind.k_u_cmd,
        "k_u_swarm": ind.k_u_swarm, "collisions": collisions, "sim_time_s": sim, "wall_time_s": wall,
        "mission": tr.name, "seed": tr.seed, "n_collisions": len(collisions),
        "min_separation": sc.get("min_separation", math.nan),
        "min_obstacle_gap": sc.get("min_obstacle_gap", math.nan),
        "sim_seconds_per_wall_second": sim / wall if wall > 0 else math.nan,
        "failed_groups": [int(g) for g in tr.failed_groups],
    }
    for k, v in ind.as_dict().items():
        doc.setdefault(k, v)
    if "safety_screened" in sc:
        doc["safety"] = {k: int(sc.get(f"safety_{k}", 0)) for k in SAFETY_OUTCOMES}
    if mission is not None and tr.obstacles.shape[0] > 1:
        doc["obstacle_pinches"] = [{"obstacles": [i, j], "gap_m": gap} for i, j, gap in
                                   obstacle_pinches(mission, tr.obstacles)]
        doc["turning_corridor_m"] = turning_corridor(mission)
    if tr.detour is not None and tr.method == "ltm":
        doc["planner"] = planner_summary(tr.t, tr.detour)
    if tr.launch_t is not None:
        doc["join"] = join_summary(tr, mission)
    doc["tolerances"] = asdict(tr.tolerances)
    doc["units"] = UNITS
    doc["notes"] = [
        "gamma at other collision distances is not recomputable from the log (a UAV removed at d_coll changes "
        "the rest of the run); 'proximity' is the fraction of UAVs that came within d of another live UAV at a "
        "log record, which is not gamma.",
        "every k_u is a path curvature (1/m) over healthy alive UAVs and t >= t0, its max and p99 from the same "
        "samples: k_u_traj of the flown paths (circle through three consecutive logged positions), k_u_cmd of the "
        "commanded turns clipped to the airframe's turn-rate limit (turn_cmd_saturated: share of samples whose "
        "command exceeded it), k_u_swarm of the Savitzky-Golay smoothed centroid of the healthy UAVs alive at T_end.",
        "e_pos_avoid_* are over per-UAV errors ||q - q^r - o|| with t in [t_enter, t_exit].",
    ]
    return doc


def join_summary(tr: Trajectory, mission: Mission | None = None) -> dict[str, Any]:
    """``metrics.json`` ``join``: the late groups of the run (:func:`swarm.metrics.joined_groups`, with each
    group's block from the mission), how many reached their slots and the largest final slot error among them."""
    from swarm.metrics import joined_groups

    assert tr.launch_t is not None
    groups = joined_groups(tr.t, tr.pos, tr.qr, tr.slot, tr.f("alive") > 0.5, tr.group, tr.launch_t,
                           tr.tolerances.slot_tol)
    blocks = {j.group: j for j in mission.join} if mission is not None else {}
    out: list[dict[str, Any]] = []
    for g in groups:
        j = blocks.get(int(g["group"]))
        out.append({**g, **({"block": list(j.block), "block_picked": j.picked} if j is not None else {})})
    finals = [float(g["e_pos_final_max"]) for g in groups]
    return {"groups": out, "n_groups": len(groups), "n_uav": int(sum(int(g["size"]) for g in groups)),
            "all_in_formation_end": bool(groups) and all(g["in_formation_end"] == g["size"] for g in groups),
            "e_pos_final_max": max(finals) if finals else math.nan,
            "slot_tol": tr.tolerances.slot_tol,
            "note": "a joining aircraft counts in the formation errors and T_o from the first record at which it is "
                    "within slot_tol of its slot; time_to_slots is from its launch to the first record with every "
                    "alive member of its group within slot_tol"}


def planner_summary(t: np.ndarray, detour: np.ndarray, shifted_m: float = 0.05) -> dict[str, float]:
    """Activity of the group-level planner over a run.

    Args:
        t: [R] log times (s); detour: [R, G, 2] group slot offsets (m).
        shifted_m: an offset larger than this (m) counts as a shifted group.

    Returns:
        ``groups_shifted_max`` (most groups shifted at once), ``groups_shifted_ever``,
        ``largest_offset_m`` and ``active_s`` (seconds with at least one group shifted).
    """
    if detour.size == 0 or len(t) == 0:
        return {"groups_shifted_max": 0, "groups_shifted_ever": 0, "largest_offset_m": 0.0, "active_s": 0.0}
    mag = np.hypot(detour[:, :, 0], detour[:, :, 1])
    shifted = mag > shifted_m
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return {"groups_shifted_max": int(shifted.sum(axis=1).max()), "groups_shifted_ever": int(shifted.any(axis=0).sum()),
            "largest_offset_m": float(mag.max()), "active_s": float(shifted.any(axis=1).sum() * dt)}


def write_run(res: SimResult, out_dir: str | Path, figures: bool = True, trajectory: bool = True,
              energy_every_s: float = 1.0, progress: ProgressFn | None = None) -> RunOutputs:
    """Write a run's outputs into ``out_dir`` (created if needed), atomically as a set
    (:class:`OutputStaging`: an interrupted write leaves the folder's previous outputs).

    Files: ``metrics.json``; ``trajectory.npz`` (if ``trajectory``); with ``figures`` also
    ``speed.png``, ``position_error.png``, ``paths.png``, ``energy.png`` and, for LTM runs with the
    planner, ``planner.png`` (the energy series is also stored as ``energy.npz``). The trajectory is
    compressed in a background thread (zlib releases the GIL) while the figures are drawn.

    Args:
        progress: called as ``progress(done, total, what)`` before each step and once at the end.

    Returns:
        :class:`RunOutputs`.
    """
    from gcs.report import figures as fig

    out = Path(out_dir)
    tell: ProgressFn = progress or (lambda done, total, what: None)
    st = OutputStaging(out)
    saver: threading.Thread | None = None
    failure: list[BaseException] = []
    try:
        tr = trajectory_from_result(res)
        total = 2 + (1 + len(fig.figure_names(tr)) if figures else 0)
        done = 0
        tell(done, total, "metrics")
        ind = compute_indicators(tr)
        doc = metrics_dict(tr, ind, [e.as_dict() for e in res.collisions], mission=res.mission)
        done += 1
        if trajectory:
            traj_tmp = st.path("trajectory.npz")

            def save() -> None:
                try:
                    save_trajectory(tr, traj_tmp)
                except BaseException as exc:  # re-raised in the caller's thread
                    failure.append(exc)

            saver = threading.Thread(target=save, name="save-trajectory", daemon=True)
            saver.start()
        if figures:
            tell(done, total, "energy")
            es = compute_energy(res, energy_every_s)
            doc["energy_final"] = {"J_alpha": es.j_alpha[-1], "J_o": es.j_o[-1], "J_r": es.j_r[-1], "K": es.k[-1],
                                   "L": es.l[-1]} if es.t.size else {}
            savez(st.path("energy.npz"), dict(t=es.t, j_alpha=es.j_alpha, j_o=es.j_o, j_r=es.j_r, k=es.k, l=es.l,
                                               j_alpha_c=es.j_alpha_c, j_o_c=es.j_o_c), 6)
            done += 1
            for name, draw in fig.figure_jobs(tr, ind, es):
                tell(done, total, name)
                draw(st.path(name))
                done += 1
        write_json(st.path("metrics.json"), doc)
        tell(done, total, "trajectory.npz" if trajectory else "metrics.json")
        if saver is not None:
            saver.join()
            saver = None
            if failure:
                raise failure[0]
        files = st.commit()
        tell(total, total, "done")
        return RunOutputs(directory=out, files=files, metrics=doc, indicators=ind)
    finally:
        if saver is not None:  # interrupted: let the writer finish before its file is removed (Ctrl-C held)
            with _sigint_deferred():
                saver.join()
        st.discard()
