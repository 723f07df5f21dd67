"""Learning curves of training runs: the ``learning_curve.csv`` rows that
:class:`agents.training.MissEvalCallback` writes, and their figures.

One row per evaluation (``CURVE_FIELDS``): env steps (one step is one full simulation),
training wall time (s, evaluations excluded), median, 95th-percentile and mean miss on the
evaluation targets (m), the hit rate and the failed launches.

``python -m agents.learning_curves LABEL=DIR ... [--out DIR]`` draws the figures of run
directories.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from agents.records import ResultsTable

__all__ = ["CURVE_FIELDS", "curve_row", "plot_learning_curves", "read_curve"]

CURVE_FIELDS = (
    "timesteps",
    "wall_s",
    "median_miss",
    "p95_miss",
    "mean_miss",
    "hit_rate",
    "failures",
)


def curve_row(
    timesteps: int, wall: float, misses: Sequence[float | None], radius: float
) -> dict[str, float]:
    """Statistics of one evaluation (``misses`` in m, None for a failed launch; ``radius`` the
    hit radius, m). A failed launch counts as an infinite miss: it sorts above every completed
    one, so medians and percentiles stay defined while failures are fewer than the share above
    them."""
    values = np.array([math.inf if m is None else m for m in misses])
    return {
        "timesteps": timesteps,
        "wall_s": round(wall, 3),
        "median_miss": float(np.median(values)),
        "p95_miss": float(np.percentile(values, 95, method="higher")),
        "mean_miss": float(np.mean(values)),
        "hit_rate": float(np.mean(values <= radius)),
        "failures": int(np.sum(np.isinf(values))),
    }


def append_row(path: Path, row: Mapping[str, float]) -> None:
    """Append one row to ``path`` (a :class:`~agents.records.ResultsTable`: locked, a torn last
    line cut off, the header written first if the file is new)."""
    with ResultsTable(path, CURVE_FIELDS, what="learning curve") as curve:
        curve.append(row)


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a ``learning_curve.csv`` as floats (none if it does not exist yet); a row
    with fields missing (the last line of a run killed while writing it) is left out."""
    if not path.exists():
        return []
    with open(path, newline="") as stream:
        rows = list(csv.DictReader(stream))
    return [
        {k: float(v) for k, v in row.items()}
        for row in rows
        if None not in row and all(row.get(k) not in (None, "") for k in CURVE_FIELDS)
    ]


def truncate_curve(path: Path, timesteps: int) -> float:
    """Drop the rows after ``timesteps`` (evaluations a resumed run repeats); return the
    training wall time (s) of the last row kept, 0 without one."""
    if not path.exists():
        return 0.0
    with ResultsTable(path, CURVE_FIELDS, what="learning curve") as curve:
        curve.retain(lambda row: float(row["timesteps"]) <= timesteps)
    rows = read_curve(path)
    return rows[-1]["wall_s"] if rows else 0.0


def plot_learning_curves(runs: Mapping[str, Path], out: Path) -> list[Path]:
    """Median miss (m, log scale; shaded to the 95th percentile) of each run's
    ``learning_curve.csv`` against env steps and training wall time:
    ``out/rl_learning_steps.png``, ``out/rl_learning_time.png`` and the rows of all runs in
    ``out/rl_learning.csv`` (column ``algo``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    curves = {label: read_curve(Path(p) / "learning_curve.csv") for label, p in runs.items()}
    written = []
    for axis, name, xlabel in (
        ("timesteps", "steps", "env steps (full simulations)"),
        ("wall_s", "time", "training wall time (s)"),
    ):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for label, rows in curves.items():
            x = [r[axis] for r in rows]
            (line,) = ax.plot(x, [r["median_miss"] for r in rows], label=f"{label} median")
            ax.fill_between(
                x,
                [r["median_miss"] for r in rows],
                [r["p95_miss"] for r in rows],
                color=line.get_color(),
                alpha=0.15,
                lw=0,
            )
        ax.axhline(0.1, color="k", ls=":", lw=1, label="10 cm")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("miss on the evaluation targets (m)")
        ax.set_title("YCatapult-v0: median (line) to 95th percentile (band)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"rl_learning_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    table = out / "rl_learning.csv"
    with open(table, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=("algo", *CURVE_FIELDS))
        writer.writeheader()
        for label, rows in curves.items():
            writer.writerows({"algo": label, **r} for r in rows)
    return [*written, table]


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.learning_curves LABEL=DIR ... [--out DIR]``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m agents.learning_curves", description="plot run directories' curves"
    )
    parser.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--out", default="docs/figures")
    args = parser.parse_args(argv)
    bad = [item for item in args.runs if "=" not in item]
    if bad:
        parser.error(f"runs are LABEL=DIR, got {bad}")
    runs = dict(item.split("=", 1) for item in args.runs)
    for path in plot_learning_curves({k: Path(v) for k, v in runs.items()}, Path(args.out)):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
