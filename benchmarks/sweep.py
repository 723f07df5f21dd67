"""Sweep throughput: launches per second of a Y-catapult sweep, locally and on a Dask cluster.

    python -m benchmarks.sweep               # table
    python -m benchmarks.sweep --json        # the same rows as JSON
    python -m benchmarks.sweep --points 50   # a smaller grid

The sweep is the realistic Y preset with its default numerics over a grid of pulls (0.1 to 0.4 m)
and pull angles (20 to 65 degrees), 200 points by default. Rows:

* ``serial``: the launches one after another in this process, after a warm-up launch: the
  single-core rate with no pool at all;
* ``pool``: :func:`studies.sweep.run_sweep` on a local process pool of 1 and 2 workers, end
  to end: starting the workers (about a second: imports and numba's cache) is part of the time;
* ``dask``: ``run_sweep`` on a ``LocalCluster`` of 1 and 2 single-threaded worker processes,
  started and warmed up (one launch on every worker) before the clock starts.

``launches/s`` is the grid's size over the sweep's wall time, ``ms/launch`` the median launch time
measured inside the workers, and ``scaling`` the rate over the same backend's rate with 1 worker.
The machine is shared: the rows are the median of ``--repeats`` runs, and the table ends with the
load average before and after.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from distributed import Client, LocalCluster

from studies.sweep import SweepSpec, launch_point, plan_sweep, run_sweep

PULLS_M = (0.1, 0.4)
ANGLES_DEG = (20.0, 65.0)
ANGLE_COUNT = 10  # the grid is points / ANGLE_COUNT pulls by ANGLE_COUNT angles


def grid(points: int) -> SweepSpec:
    """The realistic Y preset over ``points`` (a multiple of ``ANGLE_COUNT``) pulls x angles."""
    pulls = max(1, points // ANGLE_COUNT)
    return SweepSpec(
        scene="y",
        preset="realistic",
        vary={
            "pull": f"{PULLS_M[0]}:{PULLS_M[1]}:{pulls}",
            "angle": f"{ANGLES_DEG[0]}:{ANGLES_DEG[1]}:{ANGLE_COUNT}",
        },
    )


def serial(spec: SweepSpec) -> dict:
    """Every launch in this process, after a warm-up launch."""
    points = plan_sweep(spec).points
    launch_point(spec.scene, points[0].params, points[0].actions)
    started = time.perf_counter()  # the whole serial sweep, timed once: a rate
    walls = [float(launch_point(spec.scene, p.params, p.actions)["wall_time"]) for p in points]
    return _row("serial", 1, len(points), time.perf_counter() - started, walls)


def pool(spec: SweepSpec, workers: int, folder: Path) -> dict:
    """``run_sweep`` on a local process pool, worker start-up included."""
    out = folder / f"pool-{workers}-{time.perf_counter_ns()}.csv"
    summary = run_sweep(spec, out, workers=workers, progress=False)
    return _row("pool", workers, summary.computed, summary.wall_time, _walls(out))


def dask(spec: SweepSpec, client: Client, workers: int, folder: Path) -> dict:
    """``run_sweep`` on a running cluster whose workers have launched once."""
    out = folder / f"dask-{workers}-{time.perf_counter_ns()}.csv"
    summary = run_sweep(spec, out, client=client, progress=False)
    return _row("dask", workers, summary.computed, summary.wall_time, _walls(out))


def _walls(out: Path) -> list[float]:
    with out.open(newline="") as f:
        return [float(row["wall_time"]) for row in csv.DictReader(f)]


def _row(backend: str, workers: int, launches: int, wall: float, walls: list[float]) -> dict:
    return {
        "backend": backend,
        "workers": workers,
        "launches": launches,
        "wall_s": round(wall, 3),
        "launches_per_s": round(launches / wall, 2),
        "ms_per_launch": round(1e3 * statistics.median(walls), 2),
    }


def median_row(rows: list[dict]) -> dict:
    """The run with the median rate."""
    return sorted(rows, key=lambda r: r["launches_per_s"])[len(rows) // 2]


def run(points: int, repeats: int) -> list[dict]:
    """Time every backend; adds ``scaling`` against the backend's 1-worker rate."""
    spec = grid(points)
    first = plan_sweep(spec).points[0]
    rows = [median_row([serial(spec) for _ in range(repeats)])]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for workers in (1, 2):
            rows.append(median_row([pool(spec, workers, folder) for _ in range(repeats)]))
        for workers in (1, 2):
            with (
                LocalCluster(
                    n_workers=workers,
                    processes=True,
                    threads_per_worker=1,
                    dashboard_address=None,
                ) as cluster,
                Client(cluster) as client,
            ):
                client.run(launch_point, spec.scene, first.params, first.actions)
                runs = [dask(spec, client, workers, folder) for _ in range(repeats)]
            rows.append(median_row(runs))
    one = {r["backend"]: r["launches_per_s"] for r in rows if r["workers"] == 1}
    for r in rows:
        r["scaling"] = round(r["launches_per_s"] / one[r["backend"]], 2)
    return rows


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--points", type=int, default=200, help="grid size (multiple of 10)")
    parser.add_argument("--repeats", type=int, default=1, help="runs per row (median)")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    rows = run(args.points, args.repeats)
    if args.json:
        print(json.dumps(rows, indent=2))
        return rows
    print(
        f"{'backend':<9}{'workers':>8}{'launches':>10}{'wall (s)':>10}{'launches/s':>12}"
        f"{'ms/launch':>11}{'scaling':>9}"
    )
    for r in rows:
        print(
            f"{r['backend']:<9}{r['workers']:>8}{r['launches']:>10}{r['wall_s']:>10.2f}"
            f"{r['launches_per_s']:>12.1f}{r['ms_per_launch']:>11.1f}{r['scaling']:>9.2f}"
        )
    print(
        f"{os.cpu_count()} cores; 1-minute load average {load_before:.2f} before, "
        f"{os.getloadavg()[0]:.2f} after"
    )
    return rows


if __name__ == "__main__":
    main()
