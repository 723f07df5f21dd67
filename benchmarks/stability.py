"""Stability grid: the Y catapult's hard cases converge, or fail with a typed status.

    python -m benchmarks.stability            # the full grid, as a table
    python -m benchmarks.stability --quick    # only the grid's corners (under 30 s)
    python -m benchmarks.stability --json     # the same rows as JSON

The seed reports its Y catapult diverging on these cases; every one must end cleanly here. Around
each preset of ``physics.scenes.ycatapult`` (``"paper"`` and ``"realistic"``, each with the string
as a bending ``"rod"`` and as a tension-only ``"cable"``), one parameter at a time is varied, with
the preset's numerics (node counts, time step, ``max_time``) and the paper's action (pull 0.3 m at
45 degrees, yaw 0) unless the pull itself is varied:

* ``y_angle``: the angle between the arms, 20 to 150 degrees;
* ``string_E``: the string's Young's modulus times 1e-2 to 1e2, and ``frame_E``: the frame's times
  1e-2 to 1e2: the string-to-frame stiffness ratio over four orders of magnitude, by either modulus;
* ``bird_mass``: 1 g to 2 kg;
* ``pull``: fractions of the *rated pull* (m), the pull that would bring the string to the latex's
  rated stretch (``LATEX.yield_strain``) on a rigid frame: each half of the string then runs
  straight from its tip to the pouch, ``sqrt(s^2 + d^2) = (1 + yield_strain) s / (1 + prestretch)``
  with ``s`` half the tip spacing. It is capped at the longest pull the scene accepts (the
  catapult height, or just short of the ground). A flexible frame gives way, so every row reports
  the string's peak strain actually reached at the hold.

A case *converges* if its status is ``"ok"``, every number of its result is finite and the energy
balance at separation is within 1 % of the stored energy (the presets integrate with the
energy-conserving implicit midpoint rule). It *fails cleanly* with status ``"failed"`` or
``"no_release"`` and a message. Anything else is a *defect*: a non-finite number, an exception
escaping the scene, a failure without a message, an energy error beyond 1 %, or a launch still
running after ``--time-limit`` seconds of wall time (interrupted, so the grid always finishes).
The exit code is 1 if any case is a defect. Timings are single-threaded, on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from physics.materials import LATEX  # noqa: E402
from physics.scenes.ycatapult import (  # noqa: E402
    PAPER_ACTION,
    PRESETS,
    STRING_MODELS,
    YCatapult,
    YLaunch,
    YParams,
)

ANGLE = PAPER_ACTION["angle"]
PULL = PAPER_ACTION["pull"]
BALANCE_TOLERANCE = 0.01  # |balance error| / stored energy
TIME_LIMIT = 60.0  # s of wall time per case
FAMILIES: dict[str, tuple[float, ...]] = {
    "y_angle": (20.0, 30.0, 45.0, 60.0, 80.0, 110.0, 130.0, 150.0),  # deg
    "string_E": (1e-2, 1e-1, 1.0, 1e1, 1e2),  # factor on the preset's string modulus
    "frame_E": (1e-2, 1e-1, 1e1, 1e2),  # factor on the preset's frame modulus
    "bird_mass": (0.001, 0.01, 0.1, 0.5, 1.0, 2.0),  # kg
    "pull": (0.1, 0.25, 0.5, 0.75, 1.0),  # fraction of the rated pull
}


@dataclass(frozen=True)
class Case:
    """One launch of the grid: ``value`` of ``family`` (unit in :data:`FAMILIES`) around a preset
    with a string model; ``params`` and ``pull`` (m) are what is launched, at :data:`ANGLE`."""

    family: str
    preset: str
    string_model: str
    value: float
    params: YParams
    pull: float


class CaseTimeout(BaseException):
    """A launch ran past its wall-time limit (a BaseException, so the scene cannot catch it)."""


# ---------------------------------------------------------------------------------- the grid
def longest_pull(params: YParams, angle: float = ANGLE) -> float:
    """Longest pull (m) the scene accepts at ``angle`` (rad): the catapult height, or 99.9 % of
    the way to the ground along the pull."""
    return min(params.catapult_height, 0.999 * params.tip_height / math.sin(angle))


def rated_pull(params: YParams, angle: float = ANGLE) -> float:
    """Pull (m) that stretches the string to the latex's rated strain on a rigid frame, capped at
    :func:`longest_pull`."""
    half = 0.5 * params.tip_spacing
    rated_half = (1.0 + LATEX.yield_strain) * half / (1.0 + params.prestretch)
    return min(math.sqrt(rated_half**2 - half**2), longest_pull(params, angle))


def make_case(family: str, preset: str, string_model: str, value: float) -> Case:
    """The case ``value`` of ``family`` around ``preset`` with ``string_model``."""
    base = PRESETS[preset].with_values(string_model=string_model)
    pull = PULL
    if family == "y_angle":
        params = base.with_values(y_angle=math.radians(value))
    elif family == "string_E":
        params = base.with_values(string_youngs_modulus=value * base.string_youngs_modulus)
    elif family == "frame_E":
        params = base.with_values(frame_youngs_modulus=value * base.frame_youngs_modulus)
    elif family == "bird_mass":
        params = base.with_values(bird_mass=value)
    elif family == "pull":
        params, pull = base, value * rated_pull(base)
    else:
        raise ValueError(f"family must be one of {sorted(FAMILIES)}, got {family!r}")
    return Case(family, preset, string_model, value, params, pull)


def grid(quick: bool = False) -> list[Case]:
    """Every case of the full grid; ``quick``: only its corners, each family's smallest and
    largest value."""
    return [
        make_case(family, preset, model, value)
        for preset in PRESETS
        for model in STRING_MODELS
        for family, values in FAMILIES.items()
        for value in ((values[0], values[-1]) if quick else values)
    ]


# ---------------------------------------------------------------------------------- one case
@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`CaseTimeout` in the main thread after ``seconds`` (s) of wall time."""

    def expire(signum: int, frame: object) -> None:
        raise CaseTimeout(f"still running after the {seconds:g} s wall-time limit")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def peak_strain(launch: YLaunch) -> float:
    """Largest engineering strain of the string's edges at the hold."""
    model = launch.model
    edges = model.rod_edges[launch.rig.string.index]
    x = model.positions(launch.hold)
    ends = model.edge_nodes[edges]
    lengths = np.linalg.norm(x[ends[:, 1]] - x[ends[:, 0]], axis=1)
    return float(np.max(lengths / model.rest_length[edges] - 1.0))


def defect_of(launch: YLaunch) -> str:
    """Why a finished launch is a defect, or "" if it converged or failed cleanly."""
    r = launch.result
    if not all(math.isfinite(v) for v in r.numbers()):
        return "non-finite number in the result"
    if r.status in ("failed", "no_release"):
        return "" if r.message else f"status {r.status!r} without a message"
    if r.status != "ok":
        return f"unknown status {r.status!r}"
    balance = abs(r.energy["balance_error"]) / r.stored_energy
    if balance > BALANCE_TOLERANCE:
        return f"energy balance error {balance:.2%} of the stored energy"
    return ""


def run_case(case: Case, seconds: float = TIME_LIMIT) -> dict:
    """Launch one case within ``seconds`` (s) of wall time; returns one table row."""
    row = {
        "case": case.family,
        "preset": case.preset,
        "string_model": case.string_model,
        "value": case.value,
        "pull_m": round(case.pull, 4),
        "status": "defect",
        "range_m": None,
        "balance": None,
        "strain": None,
        "wall_s": None,
        "message": "",
    }
    started = time.perf_counter()
    try:
        with time_limit(seconds):
            launch = YCatapult(case.params).simulate(case.pull, ANGLE)
    except (Exception, CaseTimeout) as exc:
        row["message"] = f"{type(exc).__name__}: {exc}"
    else:
        row.update(describe(launch))
    row["wall_s"] = round(time.perf_counter() - started, 3)
    return row


def describe(launch: YLaunch) -> dict:
    """Status, range (m), balance error / stored energy, peak strain and message of a launch."""
    r = launch.result
    defect = defect_of(launch)
    held = r.stored_energy is not None
    balance = r.energy.get("balance_error")
    return {
        "status": "defect" if defect else r.status,
        "range_m": r.range,
        "balance": balance / r.stored_energy if balance is not None else None,
        "strain": peak_strain(launch) if held else None,
        "message": defect or r.message or "; ".join(r.warnings),
    }


def run_grid(quick: bool = False, seconds: float = TIME_LIMIT) -> list[dict]:
    """Rows of every case of the (quick) grid, each bounded by ``seconds`` (s) of wall time."""
    return [run_case(case, seconds) for case in grid(quick)]


# ---------------------------------------------------------------------------------- report
def summary(rows: list[dict]) -> str:
    """One line: how many cases converged, failed with a typed status, or are defects."""
    counts = Counter(row["status"] for row in rows)
    typed = counts["failed"] + counts["no_release"]
    return (
        f"{len(rows)} cases: {counts['ok']} ok, {typed} typed failures "
        f"({counts['failed']} failed, {counts['no_release']} no_release), "
        f"{counts['defect']} defects"
    )


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted by ``spec``, or a dash as wide."""
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if value is None else format(value, spec)


def print_table(rows: list[dict]) -> None:
    """The rows as an aligned table, then the summary line."""
    print(
        f"{'case':<10}{'preset':<10}{'string':<7}{'value':>9}{'pull (m)':>9}  {'status':<11}"
        f"{'range (m)':>10}{'dE/E':>10}{'strain':>8}{'wall (s)':>9}  message"
    )
    for r in rows:
        print(
            f"{r['case']:<10}{r['preset']:<10}{r['string_model']:<7}{r['value']:>9.3g}"
            f"{r['pull_m']:>9.3f}  {r['status']:<11}{_number(r['range_m'], '10.3f')}"
            f"{_number(r['balance'], '10.1e')}{_number(r['strain'], '8.3f')}"
            f"{r['wall_s']:>9.2f}  {r['message']}"
        )
    print(summary(rows))


def main(argv: list[str] | None = None) -> int:
    """Run the grid and print it; returns the exit code (1 if any case is a defect)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the corners of the grid")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument(
        "--time-limit", type=float, default=TIME_LIMIT, help="wall-time limit per case (s)"
    )
    args = parser.parse_args(argv)
    rows = run_grid(args.quick, args.time_limit)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print_table(rows)
    return int(any(row["status"] == "defect" for row in rows))


if __name__ == "__main__":
    raise SystemExit(main())
