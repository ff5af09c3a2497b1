"""Paper-style figures of one run (Li et al. Figs. 7-11), written as PNG files.

Theory of operation: every plot draws whole UAV populations as one ``LineCollection``
over a time-subsampled copy of the log (at most ``max_points`` samples per UAV), so a
360-UAV run plots in a few seconds. matplotlib's Agg backend is selected inside
:func:`_pyplot` at first use, never at import.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.energy import EnergySeries
from swarm.metrics import Indicators, formation_errors

if TYPE_CHECKING:
    from gcs.report.trajectory import Trajectory

__all__ = ["plot_speed", "plot_position_error", "plot_paths", "plot_energy", "plot_planner", "figure_names", "figure_jobs",
           "write_figures", "subsample_rows"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def subsample_rows(r: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread rows of ``r`` (first and last included)."""
    if r <= max_points:
        return np.arange(r)
    return np.unique(np.linspace(0, r - 1, max_points).round().astype(np.int64))


def _segments(x: np.ndarray, y: np.ndarray, valid: np.ndarray) -> list[np.ndarray]:
    """Per-column polylines [M, 2] of the valid rows of x, y [R, N]."""
    out = []
    for i in range(x.shape[1]):
        v = valid[:, i]
        if v.sum() >= 2:
            out.append(np.column_stack([x[v, i], y[v, i]]))
    return out


def _save(plt: Any, fig: Any, path: Path) -> None:
    """Lay out, write (PNG, 110 dpi) and close a figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_speed(path: Path, t: np.ndarray, speed: np.ndarray, alive: np.ndarray, failed: np.ndarray,
               pr_norm: float, max_points: int = 800) -> None:
    """Fig. 7a: speed (m/s) of every UAV over time (s), |p^r| dashed; broken-down UAVs grey.

    Args:
        t: [R]; speed, alive, failed: [R, N]; pr_norm: |p^r| (m/s).
    """
    from matplotlib.collections import LineCollection

    plt = _pyplot()
    rows = subsample_rows(len(t), max_points)
    tt = np.broadcast_to(np.asarray(t)[rows, None], speed[rows].shape)
    sp, al, fl = speed[rows], alive[rows], failed[rows]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ever_failed = fl.any(axis=0)
    healthy = _segments(tt[:, ~ever_failed], sp[:, ~ever_failed], al[:, ~ever_failed])
    broken = _segments(tt[:, ever_failed], sp[:, ever_failed], al[:, ever_failed])
    if healthy:
        ax.add_collection(LineCollection(healthy, linewidths=0.5, colors="tab:blue", alpha=0.35))
    if broken:
        ax.add_collection(LineCollection(broken, linewidths=0.5, colors="0.5", alpha=0.5, label="broken-down groups"))
    ax.axhline(pr_norm, color="k", linestyle="--", linewidth=1.2, label=f"|p^r| = {pr_norm:.2f} m/s")
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_ylim(0.0, max(1.05 * float(np.nanmax(sp)) if sp.size else 1.0, 1.1 * pr_norm))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed |p_i| (m/s)")
    ax.set_title("Speed of every UAV")
    ax.legend(loc="upper right")
    _save(plt, fig, path)


def plot_position_error(path: Path, t: np.ndarray, e_max: np.ndarray, e_mean: np.ndarray, e_median: np.ndarray,
                        e_tol: float, t_exit: float | None = None, t_conv: float | None = None) -> None:
    """Fig. 7b: max / mean / median of ||q_i - q^r - o_i|| (m) over time (s), log y axis.

    Args:
        t, e_max, e_mean, e_median: [R]; e_tol: tolerance line (m); t_exit, t_conv: markers (s).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    floor = 1e-4
    for y, lab, st in ((e_max, "max", "-"), (e_mean, "mean", "-"), (e_median, "median", ":")):
        ax.plot(t, np.maximum(y, floor), st, linewidth=1.0, label=lab)
    ax.axhline(e_tol, color="k", linestyle="--", linewidth=0.8, label=f"e_tol = {e_tol:g} m")
    if t_exit is not None and np.isfinite(t_exit):
        ax.axvline(t_exit, color="tab:red", linestyle="--", linewidth=0.8, label="obstacle exit")
    if t_conv is not None and np.isfinite(t_conv):
        ax.axvline(t_conv, color="tab:green", linestyle="--", linewidth=0.8, label="converged")
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("||q - q^r - o|| (m)")
    ax.set_title("Formation position error (healthy, alive UAVs)")
    ax.legend(loc="upper right", fontsize=8)
    _save(plt, fig, path)


def plot_paths(path: Path, pos: np.ndarray, alive: np.ndarray, group: np.ndarray, failed_any: np.ndarray,
               obstacles: np.ndarray, collisions_xy: np.ndarray, area_a: tuple[float, float, float, float],
               area_b: tuple[float, float, float, float], title: str = "Flight paths",
               max_points: int = 400) -> None:
    """Figs. 7c/8/9/11: flight paths coloured by group, broken-down groups dashed black,
    obstacles as filled circles, collisions as red x, areas A and B as rectangles (m, ENU).

    Args:
        pos: [R, N, 2]; alive: [R, N]; group: [N]; failed_any: [N] bool;
        obstacles: [K, 3]; collisions_xy: [C, 2] positions of the lost UAVs.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle, Rectangle

    plt = _pyplot()
    rows = subsample_rows(pos.shape[0], max_points)
    x, y, al = pos[rows, :, 0], pos[rows, :, 1], alive[rows].copy()
    # keep the first dead record so a lost UAV's path ends where it was lost
    al[1:] |= al[:-1]
    fig, ax = plt.subplots(figsize=(8, 8))
    cmap = plt.get_cmap("tab20")
    ok = ~failed_any
    segs = _segments(x[:, ok], y[:, ok], al[:, ok])
    cols = [cmap(int(g) % 20) for g, v in zip(group[ok], (al[:, ok].sum(axis=0) >= 2), strict=True) if v]
    if segs:
        ax.add_collection(LineCollection(segs, linewidths=0.5, colors=cols, alpha=0.8))
    fsegs = _segments(x[:, failed_any], y[:, failed_any], al[:, failed_any])
    if fsegs:
        ax.add_collection(LineCollection(fsegs, linewidths=0.8, colors="k", linestyles="--",
                                         label="broken-down groups"))
    for cx, cy, r in np.asarray(obstacles, dtype=float).reshape(-1, 3):
        ax.add_patch(Circle((cx, cy), r, color="0.35", alpha=0.9, zorder=3))
    for (x0, x1, y0, y1), name, c in ((area_a, "A", "tab:green"), (area_b, "B", "tab:purple")):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, linestyle="--", edgecolor=c, linewidth=1.2))
        ax.text(x0 + 1.0, y1 - 4.0, name, color=c, fontsize=12)
    cxy = np.asarray(collisions_xy, dtype=float).reshape(-1, 2)
    if cxy.size:
        ax.plot(cxy[:, 0], cxy[:, 1], "x", color="red", markersize=7, mew=1.5, zorder=4,
                label=f"collisions ({cxy.shape[0]} UAVs)")
    xs = np.concatenate([x[al], [area_a[0], area_a[1], area_b[0], area_b[1]]])
    ys = np.concatenate([y[al], [area_a[2], area_a[3], area_b[2], area_b[3]]])
    ax.set_xlim(float(xs.min()) - 3, float(xs.max()) + 3)
    ax.set_ylim(float(ys.min()) - 3, float(ys.max()) + 3)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title)
    if cxy.size or fsegs:
        ax.legend(loc="lower right", fontsize=8)
    _save(plt, fig, path)


def plot_energy(path: Path, es: EnergySeries) -> None:
    """Energy terms J_alpha, J_o, J_r, K and L over time (s), log y axis (zeros clipped)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    floor = 1e-6
    for y, lab in ((es.j_alpha, "J_alpha"), (es.j_o, "J_o"), (es.j_r, "J_r"), (es.k, "K"), (es.l, "L")):
        ax.plot(es.t, np.maximum(y, floor), linewidth=1.0 if lab != "L" else 1.8, label=lab)
    ax.set_yscale("log")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy (51), C-free")
    ax.set_title("Energy terms (alive, healthy UAVs)")
    ax.legend(loc="upper right", fontsize=8)
    _save(plt, fig, path)


def plot_planner(path: Path, t: np.ndarray, detour: np.ndarray) -> None:
    """Group-level planner activity: groups with a slot offset and the largest offset (m) over t (s).

    Args:
        t: [R] s; detour: [R, G, 2] group slot offsets (m, ENU) of :mod:`swarm.detour`.
    """
    plt = _pyplot()
    mag = np.hypot(detour[:, :, 0], detour[:, :, 1]) if detour.size else np.zeros((len(t), 0))
    fig, ax = plt.subplots(figsize=(8, 4.0))
    ax.plot(t, mag.max(axis=1) if mag.shape[1] else np.zeros(len(t)), color="C3", label="largest offset (m)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("slot offset (m)")
    ax2 = ax.twinx()
    ax2.plot(t, (mag > 0.05).sum(axis=1), color="C0", linewidth=1.0, label="groups shifted")
    ax2.set_ylabel("groups with an offset")
    ax.set_title("Group-level planner: give-way lanes and detours")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    _save(plt, fig, path)


def figure_names(tr: Trajectory) -> list[str]:
    """File names of the figures :func:`figure_jobs` draws for ``tr``, in order."""
    names = ["speed.png", "position_error.png", "paths.png", "energy.png"]
    if tr.detour is not None and tr.method == "ltm":
        names.append("planner.png")
    return names


def figure_jobs(tr: Trajectory, ind: Indicators, es: EnergySeries) -> list[tuple[str, Callable[[Path], None]]]:
    """The figures of a run as ``(file name, draw(path))`` jobs, cheapest data preparation first:
    speed.png, position_error.png, paths.png, energy.png and planner.png (when the run has
    planner offsets). Each job writes one PNG to the path it is given."""
    alive = tr.f("alive") > 0.5
    failed = tr.f("failed") > 0.5
    failed_any = np.asarray(failed.any(axis=0), dtype=bool)
    speed = tr.f("v")
    pos = tr.pos
    pr_norm = float(np.hypot(*tr.pr))

    def speed_png(path: Path) -> None:
        plot_speed(path, tr.t, speed, alive, failed, pr_norm)

    def position_error_png(path: Path) -> None:
        fe = formation_errors(pos, np.asarray(tr.qr, dtype=float), tr.slot, speed, pr_norm,
                              alive & ~failed_any[None, :])
        plot_position_error(path, tr.t, fe["e_pos_max"], fe["e_pos_mean"], fe["e_pos_median"], tr.tolerances.e_tol,
                            ind.t_exit, ind.t_conv)

    def paths_png(path: Path) -> None:
        lost = tr.collisions
        cxy = np.zeros((0, 2))
        if lost.shape[0]:
            rec = np.clip(np.searchsorted(tr.t, lost[:, 0]), 0, len(tr.t) - 1)
            ids = lost[:, 1].astype(np.int64)
            cxy = pos[rec, ids]
            uav = lost[:, 3] >= 0
            if uav.any():
                cxy = np.concatenate([cxy, pos[rec[uav], lost[uav, 3].astype(np.int64)]])
        title = f"{tr.name} ({tr.method}, seed {tr.seed}): {int(tr.alive_end.sum())}/{tr.n_uav} survived"
        plot_paths(path, pos, alive, tr.group, failed_any, tr.obstacles, cxy, tr.area_a, tr.area_b, title)

    def energy_png(path: Path) -> None:
        plot_energy(path, es)

    jobs: list[tuple[str, Callable[[Path], None]]] = [
        ("speed.png", speed_png), ("position_error.png", position_error_png), ("paths.png", paths_png),
        ("energy.png", energy_png)]
    if "planner.png" in figure_names(tr) and tr.detour is not None:
        detour = tr.detour

        def planner_png(path: Path) -> None:
            plot_planner(path, tr.t, detour)

        jobs.append(("planner.png", planner_png))
    return jobs


def write_figures(tr: Trajectory, ind: Indicators, es: EnergySeries, out: Path) -> dict[str, Path]:
    """Write the :func:`figure_jobs` figures into ``out`` (see :func:`gcs.report.outputs.write_run` for the
    atomic, staged version).

    Returns:
        {file name: path}.
    """
    files = {}
    for name, draw in figure_jobs(tr, ind, es):
        files[name] = out / name
        draw(files[name])
    return files
