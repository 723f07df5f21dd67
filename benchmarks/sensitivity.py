"""Landing-point Jacobians: forward sensitivities against central finite differences.

    python -m benchmarks.sensitivity              # table
    python -m benchmarks.sensitivity --json       # the same rows as JSON

Per preset and action (pull m, angle and yaw in degrees), with the preset's default numerics:
``launch_ms`` is one launch, ``jacobian_ms`` one
:func:`physics.scenes.sensitivity.launch_jacobian` (the launch and its 2 x 3 landing Jacobian),
both at the default Newton tolerances; ``fd_ms`` is
:func:`~physics.scenes.sensitivity.launch_jacobian_fd` (1 + 2 x 3 launches) at the tight
tolerances finite differences need (rtol 1e-11, xtol 1e-13), ``tight_launch_ms`` one launch at
those.
``rel_diff`` is the largest relative difference (per action column, Euclidean over range and
lateral) between the finite differences and the sensitivities at the default tolerances,
``rel_diff_tight`` with the sensitivities at the tight ones. A second table shows central
differences at looser Newton tolerances against the sensitivities. Times are medians of
``--repeats`` runs after a warm-up, single-threaded; the machine is shared, so compare ratios
within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import timeit
from collections.abc import Callable

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from physics.scenes.sensitivity import (  # noqa: E402
    launch_jacobian,
    launch_jacobian_fd,
    relative_difference,
)
from physics.scenes.ycatapult import PRESETS, YCatapult  # noqa: E402

TIGHT = {"newton_rtol": 1e-11, "newton_xtol": 1e-13}
ACTIONS = {
    "realistic": [(0.3, 45.0, 0.0), (0.25, 35.0, 10.0), (0.35, 30.0, -15.0)],
    "paper": [(0.3, 45.0, 0.0), (0.25, 35.0, 10.0)],
}


def median_time(call: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Median wall time (s) of ``repeats`` calls after a warm-up call, and the last result."""
    out = call()
    walls = timeit.repeat(call, setup="gc.enable()", repeat=repeats, number=1)  # gc on, as in use
    return statistics.median(walls), out


def run_action(preset: str, action: tuple[float, float, float], repeats: int) -> dict:
    pull, angle, yaw = action[0], math.radians(action[1]), math.radians(action[2])
    default = YCatapult(PRESETS[preset])
    tight = YCatapult(PRESETS[preset].with_values(**TIGHT))
    launch_s, _ = median_time(lambda: default.launch(pull, angle, yaw), repeats)
    tight_s, _ = median_time(lambda: tight.launch(pull, angle, yaw), repeats)
    jac_s, (_, jac) = median_time(lambda: launch_jacobian(default, pull, angle, yaw), repeats)
    _, jac_tight = launch_jacobian(tight, pull, angle, yaw)
    fd_s, (result, fd) = median_time(lambda: launch_jacobian_fd(tight, pull, angle, yaw), 1)
    return {
        "preset": preset,
        "pull_m": pull,
        "angle_deg": action[1],
        "yaw_deg": action[2],
        "range_m": round(result.range, 4),
        "launch_ms": round(1e3 * launch_s, 1),
        "jacobian_ms": round(1e3 * jac_s, 1),
        "tight_launch_ms": round(1e3 * tight_s, 1),
        "fd_ms": round(1e3 * fd_s, 1),
        "rel_diff": relative_difference(fd, jac),
        "rel_diff_tight": relative_difference(fd, jac_tight),
        "jacobian": jac.round(6).tolist(),
    }


def tolerance_rows(preset: str = "paper", action=(0.25, 35.0, 10.0)) -> list[dict]:
    """Central differences at several Newton tolerances against the sensitivities at tight
    ones: why finite differences of the simulator need tight tolerances."""
    pull, angle, yaw = action[0], math.radians(action[1]), math.radians(action[2])
    params = PRESETS[preset]
    _, exact = launch_jacobian(YCatapult(params.with_values(**TIGHT)), pull, angle, yaw)
    rows = []
    for rtol, xtol in ((1e-3, 1e-6), (1e-4, 1e-8), (1e-6, 1e-12), (1e-11, 1e-13)):
        scene = YCatapult(params.with_values(newton_rtol=rtol, newton_xtol=xtol))
        row = {"preset": preset, "newton_rtol": rtol, "newton_xtol": xtol}
        for step in (1e-4, 1e-5, 1e-6):
            _, fd = launch_jacobian_fd(scene, pull, angle, yaw, steps=(step,) * 3)
            row[f"rel_diff_step_{step:g}"] = relative_difference(fd, exact)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rows = [
        run_action(preset, action, args.repeats)
        for preset, actions in ACTIONS.items()
        for action in actions
    ]
    tolerances = tolerance_rows()
    if args.json:
        print(json.dumps({"jacobians": rows, "fd_tolerances": tolerances}, indent=2))
        return rows
    print(
        f"{'preset':<10}{'pull':>6}{'angle':>7}{'yaw':>6}{'range (m)':>11}{'launch ms':>11}"
        f"{'jacobian ms':>13}{'tight launch ms':>17}{'FD ms':>9}{'rel diff':>10}"
        f"{'(tight)':>10}"
    )
    for r in rows:
        print(
            f"{r['preset']:<10}{r['pull_m']:>6.2f}{r['angle_deg']:>7.0f}{r['yaw_deg']:>6.0f}"
            f"{r['range_m']:>11.3f}{r['launch_ms']:>11.1f}{r['jacobian_ms']:>13.1f}"
            f"{r['tight_launch_ms']:>17.1f}{r['fd_ms']:>9.1f}{r['rel_diff']:>10.1e}"
            f"{r['rel_diff_tight']:>10.1e}"
        )
    print("\nFinite differences at several Newton tolerances against the exact Jacobian")
    print("(paper preset, pull 0.25 m, angle 35 deg, yaw 10 deg), by difference step:")
    print(f"{'rtol':>8}{'xtol':>8}{'1e-4':>10}{'1e-5':>10}{'1e-6':>10}")
    for r in tolerances:
        print(
            f"{r['newton_rtol']:>8.0e}{r['newton_xtol']:>8.0e}{r['rel_diff_step_0.0001']:>10.1e}"
            f"{r['rel_diff_step_1e-05']:>10.1e}{r['rel_diff_step_1e-06']:>10.1e}"
        )
    return rows


if __name__ == "__main__":
    main()
