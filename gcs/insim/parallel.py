"""Run many missions: serially, on a process pool, or on a Dask distributed cluster.

Theory of operation: a multi-run command (``compare``, ``sweep``) turns its grid into a
list of :class:`RunSpec` (a mission with its method and seed, a label, where to write its
files). :func:`run_all` flies them and returns one :class:`RunOutcome` per spec, in spec
order, whatever the order in which they finished. Every run is a pure function of its
mission (all randomness is seeded from it), so the outcome of a run does not depend on
where it ran: serial, ``--workers N`` and ``--dask`` give the same metrics run for run
(only the wall-clock fields ``T_p`` / ``wall_time_s`` differ).

A run that raises is reported as an outcome with ``error`` set (its seed, method and label
are in the outcome) and the others go on. ``on_outcome`` is called in the calling process
as each run finishes, e.g. to advance one progress bar over all runs.

Back-ends:

- ``workers == 1`` and no Dask: in this process (the per-run progress callback is used).
- ``workers > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn``
  start method (no fork of a process holding threads, e.g. the progress bar's).
- ``dask="local"``: a :class:`distributed.LocalCluster` of ``workers`` single-threaded
  worker processes on loopback, closed at the end; ``dask="tcp://host:port"``: an existing
  scheduler. Dask is the optional extra ``pip install .[cluster]``; remote workers need
  fwswarm installed, and the run files they write (``metrics.json`` is written here from
  the returned document) land on the worker's file system.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.mission.schema import Mission

__all__ = ["RunSpec", "RunOutcome", "fly", "run_all", "write_metrics", "default_workers", "WALL_CLOCK_KEYS",
           "DaskUnavailable"]

log = logging.getLogger(__name__)

WALL_CLOCK_KEYS = ("T_p", "wall_time_s", "sim_seconds_per_wall_second")
"""metrics.json keys that depend on the machine's speed, not on the run (excluded from identity checks)."""


class DaskUnavailable(RuntimeError):
    """``--dask`` was asked for but dask.distributed is not installed (``pip install .[cluster]``)."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a multi-run command.

    Attributes:
        mission: the mission, method and seed included.
        label: the setting, for messages (e.g. ``"law.k=2"`` or ``"ltm"``).
        out_dir: directory for the run's files.
        figures: also write the PNG figures and the energy series.
        trajectory: also write ``trajectory.npz``.
    """

    mission: Mission
    label: str
    out_dir: str
    figures: bool = False
    trajectory: bool = False


@dataclass(frozen=True)
class RunOutcome:
    """What one run gave: its ``metrics.json`` document, or the error that ended it."""

    index: int
    seed: int
    method: str
    label: str
    metrics: dict[str, Any] | None
    error: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run finished and has metrics."""
        return self.error is None and self.metrics is not None

    def describe(self) -> str:
        """``"olfati-saber seed 7, law.k=2"`` (for failure messages)."""
        return f"{self.method} seed {self.seed}" + (f", {self.label}" if self.label else "")


ProgressFn = Callable[[float], None]
"""``progress(sim_seconds)``: simulated seconds flown so far in the current run."""


def fly(spec: RunSpec, index: int = 0, progress: ProgressFn | None = None) -> RunOutcome:
    """Fly one run and compute its metrics; never raises for a failing run.

    Module-level (picklable) so that worker processes and Dask workers can call it.
    """
    m = spec.mission
    try:
        from gcs.engine.jitcache import configure_jit_cache

        configure_jit_cache()  # a fresh worker process: before numba is imported (no-op otherwise)
        from gcs.engine.runner import run_mission
        from gcs.report.outputs import compute_indicators, metrics_dict, trajectory_from_result, write_run

        def cb(t_sim: float, t_end: float) -> None:
            if progress is not None:
                progress(t_sim)

        res = run_mission(m, progress=cb if progress is not None else None)
        tr = trajectory_from_result(res)
        if spec.figures or spec.trajectory:
            doc = write_run(res, spec.out_dir, figures=spec.figures, trajectory=spec.trajectory).metrics
        else:
            doc = metrics_dict(tr, compute_indicators(tr), [e.as_dict() for e in res.collisions])
        doc.update(flock_indicators(tr, d=m.baseline.d, r=m.baseline.r))
        return RunOutcome(index=index, seed=m.seed, method=m.method, label=spec.label, metrics=doc)
    except Exception as exc:  # a failed run is an outcome, not the end of the sweep
        log.debug("run %d failed:\n%s", index, traceback.format_exc())
        return RunOutcome(index=index, seed=m.seed, method=m.method, label=spec.label, metrics=None,
                          error=f"{type(exc).__name__}: {exc}")


def flock_indicators(tr: Any, d: float, r: float) -> dict[str, float]:
    """Formation indicators a flock can score, at the last log record, over the healthy aircraft alive.

    ``speed_consensus_final`` (m/s): mean ||v_i - mean v||; ``lattice_irregularity_final``:
    Olfati-Saber's normalised deviation energy for spacing ``d`` and range ``r`` (m).
    """
    from gcs.report.heldout import lattice_irregularity, speed_consensus

    if tr.t.size == 0:
        return {"speed_consensus_final": float("nan"), "lattice_irregularity_final": float("nan")}
    import numpy as np

    keep = tr.alive_end & ~np.isin(tr.group, tr.failed_groups)
    pos = tr.pos[-1][keep].astype(float)
    vel = tr.vel[-1][keep]
    return {"speed_consensus_final": speed_consensus(vel), "lattice_irregularity_final": lattice_irregularity(pos, d, r)}


def _fly_indexed(args: tuple[RunSpec, int]) -> RunOutcome:
    return fly(args[0], args[1])


def default_workers() -> int:
    """Number of usable cores (the default of ``--workers``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_all(specs: Sequence[RunSpec], workers: int = 1, dask: str | None = None,
            on_outcome: Callable[[RunOutcome], None] | None = None,
            on_progress: Callable[[int, float], None] | None = None) -> list[RunOutcome]:
    """Fly every spec and return the outcomes in spec order.

    Args:
        specs: the runs.
        workers: worker processes (``>= 1``); with ``dask="local"`` the number of Dask workers.
        dask: None (no Dask), ``"local"`` (a LocalCluster started and closed here) or the address
            of a running scheduler (``"tcp://10.0.0.5:8786"``).
        on_outcome: called in this process as each run finishes (any order).
        on_progress: ``on_progress(index, sim_seconds)`` within a run; only in-process runs call it.

    Raises:
        ValueError: ``workers < 1``.
        DaskUnavailable: ``dask`` given but dask.distributed is not importable.
    """
    if workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {workers}")
    out: list[RunOutcome | None] = [None] * len(specs)

    def done(o: RunOutcome) -> None:
        out[o.index] = o
        if on_outcome is not None:
            on_outcome(o)

    if dask is not None:
        _run_dask(specs, workers, dask, done)
    elif workers == 1 or len(specs) <= 1:
        for i, spec in enumerate(specs):

            def prog(t: float, i: int = i) -> None:
                if on_progress is not None:
                    on_progress(i, t)

            done(fly(spec, i, prog))
    else:
        _run_pool(specs, workers, done)
    return [o if o is not None else RunOutcome(index=i, seed=s.mission.seed, method=s.mission.method,
                                               label=s.label, metrics=None, error="not run")
            for i, (o, s) in enumerate(zip(out, specs, strict=True))]


def _run_pool(specs: Sequence[RunSpec], workers: int, done: Callable[[RunOutcome], None]) -> None:
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(specs)), mp_context=ctx) as pool:
        futs = {pool.submit(_fly_indexed, (spec, i)): i for i, spec in enumerate(specs)}
        try:
            for fut in cf.as_completed(futs):
                i = futs[fut]
                try:
                    done(fut.result())
                except Exception as exc:  # the worker process died (e.g. killed): report, go on
                    m = specs[i].mission
                    done(RunOutcome(index=i, seed=m.seed, method=m.method, label=specs[i].label, metrics=None,
                                    error=f"worker process failed: {type(exc).__name__}: {exc}"))
        except BaseException:
            for f in futs:
                f.cancel()
            raise


def _run_dask(specs: Sequence[RunSpec], workers: int, address: str, done: Callable[[RunOutcome], None]) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise DaskUnavailable("--dask needs dask.distributed: pip install '.[cluster]'") from exc
    cluster = None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        futs = [client.submit(fly, spec, i, pure=False, key=f"fwswarm-run-{i}-{os.getpid()}")
                for i, spec in enumerate(specs)]
        index = {f.key: i for i, f in enumerate(futs)}
        for fut in as_completed(futs):
            i = index[fut.key]
            try:
                done(fut.result())
            except Exception as exc:  # the worker died or the task was lost
                m = specs[i].mission
                done(RunOutcome(index=i, seed=m.seed, method=m.method, label=specs[i].label, metrics=None,
                                error=f"dask task failed: {type(exc).__name__}: {exc}"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write_metrics(outcomes: Sequence[RunOutcome], specs: Sequence[RunSpec]) -> None:
    """Write each successful run's ``metrics.json`` into its ``out_dir`` (in this process)."""
    from gcs.report.outputs import write_json

    for o, s in zip(outcomes, specs, strict=True):
        if o.ok:
            d = Path(s.out_dir)
            d.mkdir(parents=True, exist_ok=True)
            write_json(d / "metrics.json", o.metrics)
