"""``fwswarm diff RUN_A RUN_B``: how far two runs' outputs are apart, and where they first differ.

Compares two output folders of ``fwswarm sim`` / ``fwswarm run`` (``trajectory.npz``, and when both have
them ``sim_truth.json``, ``events.jsonl`` and ``metrics.json``):

* trajectories: the largest position difference (m, ENU) over the common records, the first record where
  the positions differ at all and the first where they differ by more than the tolerance (time, aircraft,
  both values), and the first differing value of any logged field;
* collisions (``sim_truth.json``, else the trajectory's collision list): the same list of (aircraft, time)?
* events (``events.jsonl``): the same (t, kind, who) sequence? the first that differs (the station's
  ``overloaded`` / ``caught_up`` are about its host's load, not the flight, and are left out);
* Table I (``metrics.json``): the indicators that differ.

Exit status 0 when the trajectories agree within the tolerance and the collision lists are equal, 1 when not,
2 for a folder without a readable trajectory.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunDiff", "diff_runs", "add_parser", "run", "TABLE_I_KEYS"]

TABLE_I_KEYS = ("gamma", "N_u", "T_o", "P_u", "n_collisions", "n_survived")
"""metrics.json keys compared as "the same Table I outcome"."""


@dataclass
class RunDiff:
    """The differences between two runs (see the module docstring).

    Attributes:
        records: records compared (the shorter run's count).
        max_pos_m: largest |position A - position B| over the records and live aircraft (m).
        first_diff: (t s, aircraft, field, a, b) of the first logged value that differs, or None.
        first_over: (t s, aircraft, distance m) of the first position difference above the tolerance, or None.
        collisions_equal: the collision lists are the same (aircraft and time).
        collisions: (list A, list B) of (aircraft, t s).
        events_equal: the event sequences (t, kind, who) are the same (None: a run has no events).
        first_event_diff: (index, event A, event B) of the first differing event, or None.
        table_diff: Table I keys whose values differ -> (A, B).
        closest: the physics' closest approach of two aircraft in each run (m, ``sim_truth.json``
            ``min_separation``; None: nothing came within 5 d_coll), or None when a run has no such figure (an
            in-process run, or a simulator that did not keep it).
    """

    records: int
    max_pos_m: float
    tolerance_m: float
    first_diff: tuple[float, int, str, float, float] | None
    first_over: tuple[float, int, float] | None
    collisions_equal: bool
    collisions: tuple[list[tuple[int, float]], list[tuple[int, float]]]
    events_equal: bool | None
    first_event_diff: tuple[int, Any, Any] | None
    table_diff: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    closest: tuple[float | None, float | None] | None = None

    @property
    def agree(self) -> bool:
        """Trajectories within the tolerance and the same collisions."""
        return self.max_pos_m <= self.tolerance_m and self.collisions_equal

    def lines(self) -> list[str]:
        """A human-readable report."""
        out = [f"records compared: {self.records}; largest position difference {self.max_pos_m:.3g} m "
               f"(tolerance {self.tolerance_m:g} m): {'AGREE' if self.agree else 'DIFFER'}"]
        if self.first_diff is None:
            out.append("every logged value is identical")
        else:
            t, i, name, a, b = self.first_diff
            out.append(f"first differing value: t = {t:.3f} s, aircraft {i}, {name}: {a!r} vs {b!r}")
        if self.first_over is not None:
            t, i, d = self.first_over
            out.append(f"first difference above tolerance: t = {t:.3f} s, aircraft {i}, {d:.3g} m")
        ca, cb = self.collisions
        out.append(f"collisions: {len(ca)} vs {len(cb)}, " + ("same list" if self.collisions_equal else
                                                               f"differ: {ca[:5]} vs {cb[:5]}"))
        if self.closest is not None:
            fa, fb = (f"{x:.4f} m" if x is not None else "none within 5 d_coll" for x in self.closest)
            out.append(f"closest approach (sim_truth.json): {fa} vs {fb}"
                       + (", same" if self.closest[0] == self.closest[1] else ""))
        if self.events_equal is not None:
            if self.events_equal:
                out.append("events: same (t, kind, who) sequence")
            else:
                assert self.first_event_diff is not None
                k, a, b = self.first_event_diff
                out.append(f"events: first difference at #{k}: {a} vs {b}")
        if self.table_diff:
            out.append("Table I differs: " + ", ".join(f"{k} {a} vs {b}" for k, (a, b) in self.table_diff.items()))
        else:
            out.append("Table I: same " + ", ".join(TABLE_I_KEYS))
        return out


def _collisions(run: Path, npz: Any) -> list[tuple[int, float]]:
    truth = run / "sim_truth.json"
    if truth.is_file():
        doc = json.loads(truth.read_text())
        return sorted((int(c["i"]), round(float(c["t"]), 6)) for c in doc.get("collisions", []))
    coll = np.asarray(npz["collisions"]).reshape(-1, 6)
    return sorted((int(r[1]), round(float(r[0]), 6)) for r in coll)


HOST_EVENT_KINDS: frozenset[str] = frozenset({"overloaded", "caught_up"})
"""Event kinds about the ground station's own host (its loop fell behind, it keeps up again), not about the
flight: they depend on the machine's load, so two runs of one flight are compared without them."""


def _events(run: Path) -> list[tuple[float, str, int]] | None:
    path = run / "events.jsonl"
    if not path.is_file():
        return None
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            e = json.loads(line)
            if str(e["kind"]) not in HOST_EVENT_KINDS:
                out.append((round(float(e["t"]), 6), str(e["kind"]), int(e["who"])))
    return out


def diff_runs(a: Path, b: Path, tolerance_m: float = 0.01) -> RunDiff:
    """Compare the runs in folders ``a`` and ``b``.

    Raises:
        FileNotFoundError: a folder has no trajectory.npz.
        ValueError: the trajectories have different aircraft counts or fields.
    """
    na = np.load(a / "trajectory.npz", allow_pickle=False)
    nb = np.load(b / "trajectory.npz", allow_pickle=False)
    la, lb = np.asarray(na["log"]), np.asarray(nb["log"])
    fields = [str(f) for f in na["fields"]]
    if la.shape[1:] != lb.shape[1:] or fields != [str(f) for f in nb["fields"]]:
        raise ValueError(f"{a} and {b} do not hold the same aircraft and fields ({la.shape} vs {lb.shape})")
    r = min(la.shape[0], lb.shape[0])
    t = np.asarray(na["t"])[:r]
    ix, iy = fields.index("x"), fields.index("y")
    dpos = np.hypot(la[:r, :, ix].astype(float) - lb[:r, :, ix], la[:r, :, iy].astype(float) - lb[:r, :, iy])
    finite = np.isfinite(dpos)
    max_pos = float(dpos[finite].max()) if finite.any() else 0.0
    over = np.argwhere(finite & (dpos > tolerance_m))
    first_over = None
    if over.size:
        k, i = over[0]
        first_over = (float(t[k]), int(i), float(dpos[k, i]))
    # the first logged value that differs (NaN equals NaN: fields a run cannot observe)
    first_diff = None
    diff = ~((la[:r] == lb[:r]) | (np.isnan(la[:r]) & np.isnan(lb[:r])))
    if diff.any():
        k, i, q = np.argwhere(diff)[0]
        first_diff = (float(t[k]), int(i), fields[q], float(la[k, i, q]), float(lb[k, i, q]))
    ca, cb = _collisions(a, na), _collisions(b, nb)
    ea, eb = _events(a), _events(b)
    events_equal = None
    first_ev = None
    if ea is not None and eb is not None:
        events_equal = ea == eb
        if not events_equal:
            k = next((j for j, (x, y) in enumerate(zip(ea, eb, strict=False)) if x != y), min(len(ea), len(eb)))
            first_ev = (k, ea[k] if k < len(ea) else None, eb[k] if k < len(eb) else None)
    table: dict[str, tuple[Any, Any]] = {}
    ma, mb = a / "metrics.json", b / "metrics.json"
    if ma.is_file() and mb.is_file():
        da, db = json.loads(ma.read_text()), json.loads(mb.read_text())
        for key in TABLE_I_KEYS:
            va, vb = da.get(key), db.get(key)
            same = va == vb or (isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb))
            if not same:
                table[key] = (va, vb)
    return RunDiff(records=r, max_pos_m=max_pos, tolerance_m=tolerance_m, first_diff=first_diff,
                   first_over=first_over, collisions_equal=ca == cb, collisions=(ca, cb), events_equal=events_equal,
                   first_event_diff=first_ev, table_diff=table, closest=_closest(a, b))


def _closest(a: Path, b: Path) -> tuple[float | None, float | None] | None:
    """Both runs' ``sim_truth.json`` ``min_separation`` (see :class:`RunDiff`), or None."""
    out: list[float | None] = []
    for run in (a, b):
        path = run / "sim_truth.json"
        if not path.is_file():
            return None
        doc = json.loads(path.read_text())
        if "min_separation" not in doc:
            return None
        out.append(None if doc["min_separation"] is None else float(doc["min_separation"]))
    return out[0], out[1]


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm diff``."""
    p = subparsers.add_parser("diff", help="compare two runs' outputs: trajectories, collisions, events, Table I",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_a", help="output folder of a run")
    p.add_argument("run_b", help="output folder of another run")
    p.add_argument("--tolerance", type=float, default=0.01, help="position tolerance (m), default 0.01")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``fwswarm diff``: returns the exit status."""
    try:
        d = diff_runs(Path(args.run_a), Path(args.run_b), float(args.tolerance))
    except (OSError, ValueError, KeyError) as exc:
        sys.stderr.write(f"fwswarm diff: {exc}\n")
        return 2
    sys.stdout.write("\n".join(d.lines()) + "\n")
    return 0 if d.agree else 1
