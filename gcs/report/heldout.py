"""Statistics of a held-out evaluation: 95 % intervals over layouts (seeds).

Pure functions, no I/O. Rates use the Wilson score interval; means of per-layout values use a
seeded percentile bootstrap over layouts (the layout is the unit: aircraft of one layout are
not independent, so a survival rate over aircraft is shown with both the Wilson interval over
aircraft and the bootstrap interval over layouts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["wilson", "bootstrap_mean", "summarise", "separation_distribution", "parse_seeds",
           "speed_consensus", "lattice_irregularity"]

Z95 = 1.959963984540054
"""Two-sided 95 % normal quantile."""


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (low, high) of a rate ``successes / n``; (nan, nan) for n == 0."""
    if n <= 0:
        return math.nan, math.nan
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean(values: Sequence[float], n_boot: int = 4000, seed: int = 0, level: float = 0.95
                   ) -> tuple[float, float]:
    """Percentile bootstrap interval (low, high) of the mean of the finite ``values`` (seeded)."""
    a = np.asarray([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    if a.size == 1 or np.all(a == a[0]):
        return float(a[0]), float(a[0])
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, (n_boot, a.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def _finite(values: Sequence[Any]) -> np.ndarray:
    return np.asarray([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float)


def summarise(values: Sequence[Any], higher_is_better: bool, seed: int = 0) -> dict[str, Any]:
    """mean, 95 % bootstrap interval, worst, best and NaN count of one indicator over layouts."""
    fin = _finite(values)
    n_nan = len(values) - int(fin.size)
    if fin.size == 0:
        return {"mean": math.nan, "ci": [math.nan, math.nan], "worst": math.nan, "best": math.nan,
                "n": len(values), "n_nan": n_nan}
    lo, hi = bootstrap_mean(fin.tolist(), seed=seed)
    return {"mean": float(fin.mean()), "ci": [lo, hi],
            "worst": float(fin.min() if higher_is_better else fin.max()),
            "best": float(fin.max() if higher_is_better else fin.min()), "n": len(values), "n_nan": n_nan}


def separation_distribution(min_sep: Sequence[Any], thresholds: Sequence[float] = (0.4, 0.5, 0.6, 0.8)
                            ) -> dict[str, Any]:
    """Distribution over layouts of the smallest UAV-UAV distance of each run (m).

    Returns:
        ``quantiles`` (min, 5 %, 25 %, 50 %, max) and ``below`` {threshold: layouts below it}.
    """
    a = _finite(min_sep)
    if a.size == 0:
        return {"quantiles": {}, "below": {}, "n": 0}
    qs = {"min": float(a.min()), "p05": float(np.quantile(a, 0.05)), "p25": float(np.quantile(a, 0.25)),
          "p50": float(np.quantile(a, 0.5)), "max": float(a.max())}
    return {"quantiles": qs, "below": {f"{t:g}": int((a < t).sum()) for t in thresholds}, "n": int(a.size)}


def parse_seeds(text: str, first: int) -> list[int]:
    """Seeds from ``--seeds``: ``K`` (K seeds from ``first``), ``A-B`` (inclusive) or ``A,B,C``.

    Raises:
        ValueError: naming the malformed value.
    """
    t = str(text).strip()
    try:
        if "," in t:
            seeds = [int(x) for x in t.split(",") if x.strip()]
        elif "-" in t[1:]:
            a, b = t.split("-", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError
            seeds = list(range(lo, hi + 1))
        else:
            k = int(t)
            if k < 1:
                raise ValueError
            seeds = [first + i for i in range(k)]
    except ValueError:
        raise ValueError(f"--seeds: expected K (>= 1), A-B or A,B,C, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"--seeds: seeds must be non-negative integers, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: repeated seed in {text!r}")
    return seeds


def speed_consensus(vel: np.ndarray) -> float:
    """Velocity disagreement of a flock (m/s): mean over aircraft of ||v_i - mean v||.

    Args:
        vel: [N, 2] velocities (m/s, ENU) of the aircraft considered.
    """
    if vel.shape[0] == 0:
        return math.nan
    return float(np.linalg.norm(vel - vel.mean(axis=0), axis=1).mean())


def lattice_irregularity(pos: np.ndarray, d: float, r: float) -> float:
    """Olfati-Saber's deviation energy of an alpha-lattice, normalised by d^2 (dimensionless).

    E = 1 / (|E| + 1) * sum over pairs (i, j), ||q_i - q_j|| < r, of (||q_i - q_j|| - d)^2, divided
    by d^2 (0 for a perfect lattice of spacing d).

    Args:
        pos: [N, 2] positions (m); d: desired spacing (m); r: interaction range (m).
    """
    from scipy.spatial import cKDTree

    if pos.shape[0] < 2:
        return math.nan
    pairs = cKDTree(pos).query_pairs(r, output_type="ndarray")
    if pairs.size == 0:
        return 0.0
    dist = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    return float(((dist - d) ** 2).sum() / (pairs.shape[0] + 1) / d**2)
