"""Console side of the multi-run commands (``compare``, ``sweep``): the ``--workers`` /
``--dask`` options, one progress bar over all runs, and a one-line report per failed run.

The runs themselves are flown by :func:`gcs.insim.parallel.run_all`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from rich.console import Console

from gcs.cli.sim import percent_progress
from gcs.insim.parallel import DaskUnavailable, RunOutcome, RunSpec, default_workers, run_all, write_metrics

__all__ = ["add_parallel_arguments", "run_specs", "table_console", "outcome_docs"]


def add_parallel_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--workers N`` and ``--dask ADDRESS`` to a multi-run subcommand."""
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"worker processes (default: the number of cores, here {default_workers()}); "
                        "1 flies the runs in this process")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed scheduler at ADDRESS (tcp://host:port), or 'local' for a "
                        "LocalCluster of --workers processes (needs pip install '.[cluster]')")


def run_specs(console: Console, specs: Sequence[RunSpec], args: argparse.Namespace, what: str
              ) -> list[RunOutcome] | None:
    """Fly ``specs`` with one progress bar; print one line per failed run (seed and setting).

    Returns:
        The outcomes in spec order (``metrics.json`` written for each successful run as it ends), or None
        after a one-line error on stderr for bad ``--workers`` / ``--dask``.
    """
    workers = default_workers() if args.workers is None else int(args.workers)
    if workers < 1:
        console.file.flush()
        _err(f"--workers: must be >= 1, got {workers}")
        return None
    t_end = [float(s.mission.time.t_end) for s in specs]
    finished = [0.0]
    n_done = [0]
    failures: list[RunOutcome] = []
    where = f"Dask {args.dask}" if args.dask else (f"{workers} workers" if workers > 1 else "in process")
    try:
        with percent_progress(console) as prog:
            task = prog.add_task(f"{what}: {len(specs)} runs, {where}", total=sum(t_end))

            def on_outcome(o: RunOutcome) -> None:
                write_metrics([o], [specs[o.index]])  # as each run ends: an interrupted sweep keeps its runs
                finished[0] += t_end[o.index]
                n_done[0] += 1
                if not o.ok:
                    failures.append(o)
                    prog.console.print(f"[red]run failed[/red]: {o.describe()}: {o.error}")
                prog.update(task, completed=finished[0],
                            description=f"{what}: {n_done[0]}/{len(specs)} runs, {where}, last {o.describe()}")

            def on_progress(i: int, t: float) -> None:
                prog.update(task, completed=finished[0] + t)

            outcomes = run_all(specs, workers=workers, dask=args.dask, on_outcome=on_outcome, on_progress=on_progress)
    except (DaskUnavailable, ValueError, OSError) as exc:
        _err(str(exc))
        return None
    if failures:
        console.print(f"[red]{len(failures)} of {len(specs)} runs failed[/red] (listed above); "
                      "the tables below use the others")
    return outcomes


def _err(text: str) -> None:
    import sys

    sys.stderr.write(f"fwswarm: {text}\n")


def outcome_docs(outcomes: Sequence[RunOutcome]) -> list[dict[str, Any] | None]:
    """The metrics documents (None for a failed run), in order."""
    return [o.metrics if o.ok else None for o in outcomes]


def table_console() -> Console:
    """A console for tables: the terminal's width, or 200 columns into a pipe or file (rich's
    default of 80 there cuts the tables), unless COLUMNS says otherwise."""
    import os

    c = Console()
    if not c.is_terminal and "COLUMNS" not in os.environ:
        c = Console(width=200)
    return c
