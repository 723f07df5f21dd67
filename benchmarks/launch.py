"""Launch speed and accuracy: milliseconds per Y-catapult launch, and its range error.

    python -m benchmarks.launch              # table
    python -m benchmarks.launch --json       # the same rows as JSON
    python -m benchmarks.launch --refine 8   # a finer reference

Every preset of ``physics.scenes.ycatapult`` launches the paper's action (pull 0.3 m at 45
degrees, yaw 0) with its default numerics. ``ms_per_launch`` is the median wall time of several
launches after a warm-up launch (which loads the compiled kernels from numba's cache); a launch is
everything from building the model to the landing point. The reference refines every rod's edges
``--refine`` times and divides the time step by as much; ``range_error_m`` is the default launch's
range minus the reference's. Timings are single-threaded; the machine is shared, so each row
reports the median of several repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import timeit
from functools import partial

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from physics.scenes.ycatapult import PAPER_ACTION, PRESETS, YCatapult, YParams  # noqa: E402


def refined(params: YParams, factor: int) -> YParams:
    """``factor`` times as many edges on every rod and a ``factor`` times shorter time step."""
    return params.with_values(
        stem_nodes=factor * (params.stem_nodes - 1) + 1,
        arm_nodes=factor * (params.arm_nodes - 1) + 1,
        string_nodes=factor * (params.string_nodes - 1) + 1,
        dt=params.dt / factor,
    )


def run_preset(name: str, repeats: int = 5, refine: int = 4) -> dict:
    """Time the default launch of a preset and compare its range with the reference's."""
    pull, angle = PAPER_ACTION["pull"], PAPER_ACTION["angle"]
    scene = YCatapult(PRESETS[name])
    started = time.perf_counter()  # one call, the first: it includes the compilation
    result = scene.launch(pull, angle)
    first_call = time.perf_counter() - started
    launch = partial(scene.launch, pull, angle)
    walls = timeit.repeat(launch, setup="gc.enable()", repeat=repeats, number=1)  # gc on
    reference = YCatapult(refined(PRESETS[name], refine)).launch(pull, angle)
    p = scene.params
    return {
        "preset": name,
        "nodes": f"{p.stem_nodes}/{p.arm_nodes}/{p.string_nodes}",
        "dt_s": p.dt,
        "ms_per_launch": round(1e3 * statistics.median(walls), 2),
        "range_m": round(result.range, 5),
        "reference_range_m": round(reference.range, 5),
        "range_error_m": round(result.range - reference.range, 5),
        "first_call_s": round(first_call, 3),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--refine", type=int, default=4, help="reference refinement factor")
    args = parser.parse_args(argv)
    rows = [run_preset(name, args.repeats, args.refine) for name in PRESETS]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(
            f"{'preset':<11}{'nodes':>10}{'dt (s)':>9}{'ms/launch':>11}{'range (m)':>12}"
            f"{'reference (m)':>15}{'error (m)':>11}{'first call (s)':>16}"
        )
        for r in rows:
            print(
                f"{r['preset']:<11}{r['nodes']:>10}{r['dt_s']:>9.1e}{r['ms_per_launch']:>11.1f}"
                f"{r['range_m']:>12.4f}{r['reference_range_m']:>15.4f}{r['range_error_m']:>11.4f}"
                f"{r['first_call_s']:>16.2f}"
            )
    return rows


if __name__ == "__main__":
    main()
