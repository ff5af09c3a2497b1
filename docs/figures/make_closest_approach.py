"""Figure ``closest_approach.png``: the distribution of the closest approach of two aircraft per layout.

Usage (from the checkout, after the runs of ``docs/reproducing-the-paper.md``, "Safety layer"):
    .venv/bin/python docs/figures/make_closest_approach.py OUT.png LABEL=FOLDER[,FOLDER...] ...

Every FOLDER is a run folder of ``fwswarm compare`` or ``fwswarm sweep``; every ``metrics.json`` below it of
the proposed method (``method: ltm``) adds its ``min_separation`` (m) to the curve LABEL (prefix a folder with
``GLOB:`` to take only its sub-folders matching GLOB, e.g. ``ltm-cell-seed*:runs/x``). Draws one empirical
CDF per label and the 0.4 m collision distance.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _values(spec: str) -> list[float]:
    out: list[float] = []
    for part in spec.split(","):
        pattern, _, folder = part.rpartition(":")
        for f in sorted(Path(folder).glob(f"{pattern or '*'}/metrics.json")):
            doc = json.loads(f.read_text())
            if doc.get("method") == "ltm" and doc.get("min_separation") is not None:
                out.append(float(doc["min_separation"]))
    return out


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        sys.stderr.write(__doc__ or "")
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for arg in argv[1:]:
        label, _, spec = arg.partition("=")
        vals = sorted(_values(spec))
        if not vals:
            sys.stderr.write(f"no runs for {label}\n")
            return 1
        ys = [(k + 1) / len(vals) for k in range(len(vals))]
        ax.step(vals, ys, where="post", label=f"{label} (n = {len(vals)}, closest {vals[0]:.3f} m)")
    ax.axvline(0.4, color="k", linestyle="--", linewidth=1.0, label="collision distance 0.4 m")
    ax.set_xlabel("closest approach of two aircraft in the layout (m)")
    ax.set_ylabel("share of layouts at or below")
    ax.set_xlim(0.3, 1.2)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(argv[0], dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
