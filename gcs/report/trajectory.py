"""A run's trajectory: the arrays of one run (in-process or over MAVLink), saved to and loaded from
``trajectory.npz``, and the JSON-safe form of its scalars.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.engine.runner import SimResult
from gcs.mission.schema import MetricConfig
from swarm.airframe import G0, AirframeLimits
from swarm.metrics import Tolerances
from swarm.safety import SAFETY_OUTCOMES

__all__ = ["Trajectory", "trajectory_from_result", "tolerances_from", "json_safe", "save_trajectory",
           "load_trajectory", "savez"]


_COLL_KIND = {"aircraft": 0, "obstacle": 1}


@dataclass(frozen=True)
class Trajectory:
    """A run's arrays (R records, N UAVs, F fields, K obstacles, C collisions).

    Attributes:
        name, method, seed: mission name, method ("ltm"/"olfati-saber"), seed.
        t: [R] s; qr: [R, 2] m; log: [R, N, F] float32 with fields ``fields``.
        group: [N]; slot: [N, 2] m; path: [N] full-rate path length (m).
        alive_end: [N] bool, never collided.
        obstacles: [K, 3] (x, y, radius) m; failed_groups: [G_f] group ids.
        collisions: [C, 6] (t s, i, kind 0 uav / 1 obstacle, j or -1, obstacle or -1, distance m).
        pr: [2] m/s; area_a, area_b: (x_min, x_max, y_min, y_max) m.
        scalars: k_traj_max, k_cmd_max, min_separation, min_obstacle_gap, wall_time_s, sim_time_s.
        tolerances: the metric settings of the run.
        detour: [R, G, 2] group slot offsets of the planner (m, ENU), or None (files written
            before the planner existed).
        launch_t: [N] launch times (s; -inf: flying from the start) of a mission with late groups
            (``join:``), else None.
    """

    name: str
    method: str
    seed: int
    t: np.ndarray
    qr: np.ndarray
    log: np.ndarray
    fields: tuple[str, ...]
    group: np.ndarray
    slot: np.ndarray
    path: np.ndarray
    alive_end: np.ndarray
    obstacles: np.ndarray
    failed_groups: np.ndarray
    collisions: np.ndarray
    pr: np.ndarray
    area_a: tuple[float, float, float, float]
    area_b: tuple[float, float, float, float]
    scalars: dict[str, float]
    tolerances: Tolerances
    detour: np.ndarray | None = None
    launch_t: np.ndarray | None = None

    def f(self, name: str) -> np.ndarray:
        """Log field ``name`` as a [R, N] array."""
        return self.log[:, :, self.fields.index(name)]

    @property
    def n_uav(self) -> int:
        """Number of UAVs N."""
        return int(self.group.shape[0])

    @property
    def pos(self) -> np.ndarray:
        """[R, N, 2] positions (m)."""
        return np.stack([self.f("x"), self.f("y")], axis=-1)

    @property
    def vel(self) -> np.ndarray:
        """[R, N, 2] velocities v (cos phi, sin phi) (m/s)."""
        v, phi = self.f("v").astype(float), self.f("phi").astype(float)
        return np.stack([v * np.cos(phi), v * np.sin(phi)], axis=-1)


def tolerances_from(mc: MetricConfig, airframe: AirframeLimits | None = None) -> Tolerances:
    """The :class:`swarm.metrics.Tolerances` of a mission's metric settings (and its airframe's turn limit, which
    k_u_cmd clips the commands to; default :class:`AirframeLimits`)."""
    af = airframe if airframe is not None else AirframeLimits()
    return Tolerances(window=mc.window, tol_v=mc.tol_v, e_tol=mc.e_tol, v_tol=mc.v_tol, t_hold=mc.t_hold,
                      t0_curv=mc.t0_curv, d_infl=mc.d_infl, slot_tol=mc.slot_tol, sg_window=mc.sg_window,
                      proximity_d=mc.proximity_d, tol_v_sweep=mc.tol_v_sweep, r_min=af.r_min, w_max=af.w_max,
                      n_max=af.n_max_g * G0)


def trajectory_from_result(res: SimResult) -> Trajectory:
    """View a :class:`SimResult` as a :class:`Trajectory` (arrays are shared, not copied)."""
    m = res.mission
    coll = np.array([[e.t, e.i, _COLL_KIND[e.kind], e.j if e.kind == "aircraft" else -1,
                      e.j if e.kind == "obstacle" else -1, e.distance] for e in res.collisions],
                    dtype=float).reshape(-1, 6)
    return Trajectory(
        name=m.name, method=m.method, seed=m.seed, t=res.t, qr=res.qr, log=res.log, fields=tuple(res.fields),
        group=res.group, slot=res.slot, path=res.path, alive_end=res.alive_final, obstacles=res.obstacles,
        failed_groups=res.failed_groups, collisions=coll, pr=np.asarray(m.pr, dtype=float),
        area_a=m.area_a, area_b=m.area_b,
        scalars={"k_traj_max": res.k_traj_max, "k_cmd_max": res.k_cmd_max, "min_separation": res.min_separation,
                 "min_obstacle_gap": res.min_obstacle_gap, "wall_time_s": res.wall_time_s,
                 "sim_time_s": res.sim_time_s,
                 **({f"safety_{k}": float(n) for k, n in zip(SAFETY_OUTCOMES, res.safety_outcomes, strict=True)}
                    if res.mission.safety.enabled else {})},
        tolerances=tolerances_from(m.metrics, m.airframe), detour=res.detour, launch_t=res.launch_t,
    )


def json_safe(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays and tuples to JSON types; NaN and inf become None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def save_trajectory(tr: Trajectory, path: Path, compresslevel: int = 1) -> None:
    """Write ``trajectory.npz`` (deflate level ``compresslevel``: 1 is 3x faster than numpy's default
    6 for 2 % more bytes on scenario b); read it back with :func:`load_trajectory` (or ``np.load``)."""
    arrays: dict[str, Any] = dict(
        t=tr.t, qr=tr.qr, log=tr.log, fields=np.array(tr.fields), group=tr.group, slot=tr.slot,
        path=tr.path, alive_end=tr.alive_end, obstacles=tr.obstacles, failed_groups=tr.failed_groups,
        collisions=tr.collisions, pr=tr.pr, area_a=np.array(tr.area_a), area_b=np.array(tr.area_b),
        meta=np.array(json.dumps(json_safe({"name": tr.name, "method": tr.method, "seed": tr.seed,
                                            "scalars": tr.scalars, "tolerances": asdict(tr.tolerances)}))),
    )
    if tr.detour is not None:
        arrays["detour"] = tr.detour
    if tr.launch_t is not None:
        arrays["launch_t"] = tr.launch_t
    savez(Path(path), arrays, compresslevel)


def savez(path: Path, arrays: dict[str, Any], compresslevel: int) -> None:
    """``np.savez_compressed`` with a chosen deflate level (same file format, readable by ``np.load``)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as z:
        for key, val in arrays.items():
            with z.open(f"{key}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(val), allow_pickle=False)


def load_trajectory(path: str | Path) -> Trajectory:
    """Load a ``trajectory.npz`` written by :func:`save_trajectory`.

    Returns:
        The :class:`Trajectory`: ``t`` [R] (s), ``qr`` [R, 2] (m), ``log`` [R, N, F] float32 with
        ``fields`` (:data:`gcs.engine.core.LOG_FIELDS`), ``group`` [N], ``slot`` [N, 2] (m), ``path`` [N] (m),
        ``alive_end`` [N], ``obstacles`` [K, 3] (m), ``failed_groups``, ``collisions`` [C, 6], ``pr``,
        areas, scalars (null values come back as NaN), tolerances and ``detour`` [R, G, 2] (m; None
        in files without it) and ``launch_t`` [N] (s; only for missions with late groups, else None).

    Raises:
        ValueError: if the file lacks a required array.
    """
    with np.load(Path(path), allow_pickle=False) as z:
        need = ("t", "qr", "log", "fields", "group", "slot", "path", "alive_end", "obstacles", "failed_groups",
                "collisions", "pr", "area_a", "area_b", "meta")
        missing = [k for k in need if k not in z.files]
        if missing:
            raise ValueError(f"{path}: not a fwswarm trajectory, missing {', '.join(missing)}")
        meta = json.loads(str(z["meta"]))
        scalars = {k: (math.nan if v is None else float(v)) for k, v in meta["scalars"].items()}
        tol: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in meta["tolerances"].items()}
        a, b = z["area_a"], z["area_b"]
        return Trajectory(
            name=meta["name"], method=meta["method"], seed=int(meta["seed"]), t=z["t"], qr=z["qr"], log=z["log"],
            fields=tuple(str(s) for s in z["fields"]), group=z["group"], slot=z["slot"], path=z["path"],
            alive_end=z["alive_end"].astype(bool), obstacles=z["obstacles"].reshape(-1, 3),
            failed_groups=z["failed_groups"], collisions=z["collisions"].reshape(-1, 6), pr=z["pr"],
            area_a=(float(a[0]), float(a[1]), float(a[2]), float(a[3])),
            area_b=(float(b[0]), float(b[1]), float(b[2]), float(b[3])),
            scalars=scalars, tolerances=Tolerances(**tol),
            detour=z["detour"] if "detour" in z.files else None,
            launch_t=z["launch_t"] if "launch_t" in z.files else None,
        )
