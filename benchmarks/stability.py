"""Stability on hard cases: every launch of the Y catapult and of the beam converges, or fails
with a typed status whose message says what to change.

    python -m benchmarks.stability                      # the full grid, as a table
    python -m benchmarks.stability --quick              # each family's extreme values (CI)
    python -m benchmarks.stability --out rows.jsonl     # keep rows; a rerun resumes from them
    python -m benchmarks.stability --markdown table.md  # also write the table as markdown
    python -m benchmarks.stability --json               # the rows as JSON

Around each preset (Y: ``"paper"`` and ``"realistic"``, each with the string as a bending
``"rod"`` and as a tension-only ``"cable"``; beam: ``"default"``) one parameter at a time is
varied, with the preset's numerics and a fixed action (Y: the paper's pull 0.3 m at 45 degrees;
beam: pull 0.2 m with the beam leaning back 20 degrees) unless the pull itself is varied.

Y families:

* ``y_angle``: the angle between the arms, 20 to 150 degrees;
* ``string_E``, ``frame_E``: the string's or the frame's Young's modulus times 1e-2 to 1e2: the
  string-to-frame stiffness ratio over four orders of magnitude, by either modulus;
* ``bird_mass``: 1 g to 2 kg;
* ``pull``: fractions of the *rated pull* (m), the pull that would bring the string to the latex's
  rated stretch (``LATEX.yield_strain``) on a rigid frame: each half of the string then runs
  straight from its tip to the pouch, ``sqrt(s^2 + d^2) = (1 + yield_strain) s / (1 + prestretch)``
  with ``s`` half the tip spacing, capped at the longest pull the scene accepts (the catapult
  height, or just short of the ground). A flexible frame gives way, so every row reports the
  string's peak strain actually reached at the hold;
* ``dt``: time steps of 1 ms to 20 ms, with each of the three integrators;
* ``prestretch``: near-slack strings, tied on with a strain of 1e-4 to 1e-1 (the presets: 1e-2).

Beam families (the seed's 1 m steel strip, L / thickness = 286 by default):

* ``dt``: 1 ms to 20 ms, with each integrator (implicit Euler at 10 ms is the seed's numerics);
* ``thickness``: the 1 m strip made thinner, L / thickness 500 to 5000. Below about 0.8 mm the
  strip cannot carry its own weight as a column (``q L^3 / EI`` above 7.84): the pull folds it;
* ``slenderness``: L / thickness 500 to 5000 on a similar problem: with the thickness ``r``
  times the default's, gravity times ``r^2`` and the bird's mass times ``r`` keep the ratios of
  weight to bending stiffness (``q L^3 / EI``, ``m g L^2 / EI``), and the time step, the hand's
  release and ``max_time`` times ``1 / r`` follow the slower bending modes: the same motion, on an
  ever stiffer ratio of axial to bending stiffness ``EA L^2 / EI = 12 (L / h)^2``;
* ``bird_mass``: 1 g to 2 kg; ``pull``: 0.1 m to the scene's limit 0.8 m.

A case *converges* if its status is ``"ok"``, every number of its result is finite and the energy
balance at separation (``energy["balance_error"]`` / stored energy) lies within its integrator's
bound (:data:`BALANCE_BOUNDS`): the implicit midpoint rule (symplectic) and Newmark's average
acceleration (exact energy conservation on linear systems) conserve energy up to an error that
shrinks as ``(omega dt)^2`` and does not drift: within 1 %, the scenes' own tolerance; implicit
Euler dissipates, so its balance may lose any share of the energy but never gain more than
1e-3 (interpolating the separation inside a step and the Newton tolerance). A case *fails
cleanly* with status ``"failed"`` or ``"no_release"`` and a message that names a remedy (one of
:data:`ADVICE`). Anything else is a *defect*: a non-finite number, an exception escaping the
scene, a failure without a remedy, an energy balance outside its bound, or a launch still running
after ``--time-limit`` seconds of wall time (interrupted by an alarm signal between two Python
operations, every compiled kernel call lasting milliseconds, so the grid always finishes).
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
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from agents.records import ResultsTable  # noqa: E402
from physics.dynamics import STEPPERS  # noqa: E402
from physics.launch import LaunchResult  # noqa: E402
from physics.materials import LATEX  # noqa: E402
from physics.scenes import beam as beam_scene  # noqa: E402
from physics.scenes.ycatapult import (  # noqa: E402
    BALANCE_TOLERANCE,
    PAPER_ACTION,
    PRESETS,
    STRING_MODELS,
    YCatapult,
    YLaunch,
    YParams,
)
from studies.progress import ProgressBar  # noqa: E402

ANGLE = PAPER_ACTION["angle"]
PULL = PAPER_ACTION["pull"]
BEAM_PULL = 0.2  # m
BEAM_ANGLE = math.radians(20.0)
SCHEMES = tuple(STEPPERS)
# (lowest, highest) energy balance error / stored energy that each integrator may leave
BALANCE_BOUNDS: dict[str, tuple[float, float]] = {
    "implicit_midpoint": (-BALANCE_TOLERANCE, BALANCE_TOLERANCE),
    "newmark": (-BALANCE_TOLERANCE, BALANCE_TOLERANCE),
    "implicit_euler": (-1.0, 1e-3),
}
# A failure's message must name at least one remedy
ADVICE = ("try ", "use ", "reduce", "raise", "increase", "pull less", "lighter", "stiffer")
TIME_LIMIT = 60.0  # s of wall time per case
DT_VALUES = (1e-3, 5e-3, 1e-2, 2e-2)  # s
FAMILIES: dict[str, tuple[float, ...]] = {
    "y_angle": (20.0, 30.0, 45.0, 60.0, 80.0, 110.0, 130.0, 150.0),  # deg
    "string_E": (1e-2, 1e-1, 1.0, 1e1, 1e2),  # factor on the preset's string modulus
    "frame_E": (1e-2, 1e-1, 1e1, 1e2),  # factor on the preset's frame modulus
    "bird_mass": (0.001, 0.01, 0.1, 0.5, 1.0, 2.0),  # kg
    "pull": (0.1, 0.25, 0.5, 0.75, 1.0),  # fraction of the rated pull
    "dt": DT_VALUES,
    "prestretch": (1e-4, 1e-3, 1e-2, 1e-1),  # string strain when tied on
}
BEAM_FAMILIES: dict[str, tuple[float, ...]] = {
    "dt": DT_VALUES,
    "thickness": (500.0, 1000.0, 2000.0, 5000.0),  # L / thickness, L = 1 m
    "slenderness": (500.0, 1000.0, 2000.0, 5000.0),  # L / thickness, on the similar problem
    "bird_mass": (0.001, 0.01, 0.1, 0.5, 1.0, 2.0),  # kg
    "pull": (0.1, 0.2, 0.4, 0.6, 0.8),  # m
}


@dataclass(frozen=True)
class Case:
    """One launch of the grid: ``value`` of ``family`` (unit in :data:`FAMILIES` or
    :data:`BEAM_FAMILIES`) around a preset of a scene; ``params``, ``pull`` (m) and ``angle``
    (rad) are what is launched. ``string_model`` is "-" for the beam."""

    family: str
    preset: str
    string_model: str
    value: float
    params: YParams | beam_scene.BeamParams
    pull: float
    angle: float = ANGLE
    scene: str = "y"

    @property
    def key(self) -> str:
        """Identifies the case among the rows of a resumed run."""
        return (
            "/".join((self.scene, self.family, self.preset, self.string_model, self.params.scheme))
            + f"/{self.value:g}"
        )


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


def make_case(
    family: str, preset: str, string_model: str, value: float, scheme: str | None = None
) -> Case:
    """The Y case ``value`` of ``family`` around ``preset`` with ``string_model`` (and, for the
    ``dt`` family, the integrator ``scheme``)."""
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
    elif family == "dt":
        params = base.with_values(dt=value, scheme=scheme or base.scheme)
    elif family == "prestretch":
        params = base.with_values(prestretch=value)
    else:
        raise ValueError(f"family must be one of {sorted(FAMILIES)}, got {family!r}")
    return Case(family, preset, string_model, value, params, pull)


def make_beam_case(family: str, value: float, scheme: str | None = None) -> Case:
    """The beam case ``value`` of ``family`` around the default beam (and, for the ``dt``
    family, the integrator ``scheme``)."""
    base = beam_scene.PRESETS["default"]
    pull = BEAM_PULL
    if family == "dt":
        params = base.with_values(dt=value, scheme=scheme or base.scheme)
    elif family == "thickness":
        params = base.with_values(thickness=base.length / value)
    elif family == "slenderness":
        ratio = base.length / value / base.thickness  # thinner by this factor
        params = base.with_values(
            thickness=ratio * base.thickness,
            gravity=ratio**2 * base.gravity,
            bird_mass=ratio * base.bird_mass,
            dt=base.dt / ratio,
            release_duration=base.release_duration / ratio,
            max_time=base.max_time / ratio,
        )
    elif family == "bird_mass":
        params = base.with_values(bird_mass=value)
    elif family == "pull":
        params, pull = base, value
    else:
        raise ValueError(f"family must be one of {sorted(BEAM_FAMILIES)}, got {family!r}")
    return Case(family, "default", "-", value, params, pull, BEAM_ANGLE, "beam")


def _extremes(values: tuple[float, ...], quick: bool) -> tuple[float, ...]:
    return (values[0], values[-1]) if quick else values


def grid(quick: bool = False) -> list[Case]:
    """Every case of the full grid, Y then beam; ``quick``: each family's extreme values."""
    y_cases = [
        make_case(family, preset, model, value, scheme)
        for preset in PRESETS
        for model in STRING_MODELS
        for family, values in FAMILIES.items()
        for scheme in (SCHEMES if family == "dt" else (None,))
        for value in _extremes(values, quick)
    ]
    beam_cases = [
        make_beam_case(family, value, scheme)
        for family, values in BEAM_FAMILIES.items()
        for scheme in (SCHEMES if family == "dt" else (None,))
        for value in _extremes(values, quick)
    ]
    return y_cases + beam_cases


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


def defect_of(result: LaunchResult, scheme: str) -> str:
    """Why a finished launch (a :class:`~physics.launch.LaunchResult` integrated with
    ``scheme``) is a defect, or "" if it converged or failed cleanly."""
    if not all(math.isfinite(v) for v in result.numbers()):
        return "non-finite number in the result"
    if result.status in ("failed", "no_release"):
        if not result.message:
            return f"status {result.status!r} without a message"
        if not any(word in result.message for word in ADVICE):
            return f"status {result.status!r} without a remedy: {result.message}"
        return ""
    if result.status != "ok":
        return f"unknown status {result.status!r}"
    low, high = BALANCE_BOUNDS[scheme]
    balance = result.energy["balance_error"] / result.stored_energy
    if not low <= balance <= high:
        return f"energy balance error {balance:.2%} outside [{low:.2%}, {high:.2%}] for {scheme}"
    return ""


def _launch(case: Case) -> tuple[LaunchResult, float | None]:
    """Launch a case: its result and the peak string strain at the hold (None for the beam or
    a failed pull)."""
    if case.scene == "beam":
        return beam_scene.BeamCatapult(case.params).launch(case.pull, case.angle), None
    launch = YCatapult(case.params).simulate(case.pull, case.angle)
    held = launch.result.stored_energy is not None
    return launch.result, peak_strain(launch) if held else None


def run_case(case: Case, seconds: float = TIME_LIMIT) -> dict:
    """Launch one case within ``seconds`` (s) of wall time; returns one table row."""
    row = {
        "key": case.key,
        "scene": case.scene,
        "case": case.family,
        "preset": case.preset,
        "string_model": case.string_model,
        "scheme": case.params.scheme,
        "value": case.value,
        "pull_m": round(case.pull, 4),
        "status": "defect",
        "range_m": None,
        "balance": None,
        "strain": None,
        "wall_s": None,
        "message": "",
    }
    started = time.perf_counter()  # one case under its time limit: how long it took
    try:
        with time_limit(seconds):
            result, strain = _launch(case)
    except (Exception, CaseTimeout) as exc:
        row["message"] = f"{type(exc).__name__}: {exc}"
    else:
        row.update(describe(result, case.params.scheme), strain=strain)
    row["wall_s"] = round(time.perf_counter() - started, 3)
    return row


def describe(result: LaunchResult, scheme: str) -> dict:
    """Status, range (m), balance error / stored energy and message of a launch."""
    defect = defect_of(result, scheme)
    balance = result.energy.get("balance_error")
    return {
        "status": "defect" if defect else result.status,
        "range_m": result.range,
        "balance": balance / result.stored_energy if balance is not None else None,
        "message": defect or result.message or "; ".join(result.warnings),
    }


def run_grid(
    quick: bool = False,
    seconds: float = TIME_LIMIT,
    out: Path | None = None,
    progress: bool = False,
) -> list[dict]:
    """Rows of every case of the (quick) grid, each bounded by ``seconds`` (s) of wall time.

    With ``out`` (a JSON-lines :class:`~agents.records.ResultsTable`), each row is appended as
    soon as it is computed and the rows already there are reused, so an interrupted run resumes
    where it stopped; the time limit is its spec (a rerun with another is refused)."""
    cases = grid(quick)
    table = None
    if out is not None:
        table = ResultsTable(out, key=("key",), spec={"time_limit_s": seconds}, what="grid")
    with (
        table if table is not None else nullcontext(),
        ProgressBar("stability", "case", enabled=progress) as bar,
    ):
        done = {} if table is None else {row["key"]: row for row in table.rows}
        bar.expect(sum(case.key not in done for case in cases))
        for case in cases:
            if case.key not in done:
                done[case.key] = run_case(case, seconds)
                if table is not None:
                    table.append(done[case.key])
                bar.advance(case.family)
    return [done[case.key] for case in cases]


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


def family_summary(rows: list[dict]) -> list[dict]:
    """Per scene and family: counts by status, the largest |balance| of the converged cases of
    the second-order schemes, the lowest and highest balance of implicit Euler's, and the longest
    wall time (s)."""
    import pandas as pd

    frame = pd.DataFrame.from_records(rows)
    ok, euler = frame["status"] == "ok", frame["scheme"] == "implicit_euler"
    balance = frame["balance"].astype(float)
    frame = frame.assign(
        **{name: frame["status"] == name for name in ("ok", "failed", "no_release", "defect")},
        second_order=balance.abs().where(ok & ~euler),
        euler=balance.where(ok & euler),
    )
    stats = frame.groupby(["scene", "case"], sort=False).agg(
        cases=("status", "size"),
        ok=("ok", "sum"),
        failed=("failed", "sum"),
        no_release=("no_release", "sum"),
        defect=("defect", "sum"),
        max_balance=("second_order", "max"),
        euler_low=("euler", "min"),
        euler_high=("euler", "max"),
        max_wall_s=("wall_s", "max"),
    )
    return [
        {
            "scene": scene,
            "case": family,
            **{k: int(s[k]) for k in ("cases", "ok", "failed", "no_release", "defect")},
            "max_balance": None if pd.isna(s.max_balance) else float(s.max_balance),
            "euler_balance": (
                None if pd.isna(s.euler_low) else (float(s.euler_low), float(s.euler_high))
            ),
            "max_wall_s": float(s.max_wall_s),
        }
        for (scene, family), s in stats.iterrows()
    ]


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted by ``spec``, or a dash as wide."""
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if value is None else format(value, spec)


def print_table(rows: list[dict]) -> None:
    """The rows as an aligned table, then the summary line."""
    print(
        f"{'scene':<6}{'case':<12}{'preset':<10}{'string':<7}{'scheme':<18}{'value':>9}"
        f"{'pull (m)':>9}  {'status':<11}{'range (m)':>10}{'dE/E':>10}{'strain':>8}"
        f"{'wall (s)':>9}  message"
    )
    for r in rows:
        print(
            f"{r['scene']:<6}{r['case']:<12}{r['preset']:<10}{r['string_model']:<7}"
            f"{r['scheme']:<18}{r['value']:>9.3g}{r['pull_m']:>9.3f}  {r['status']:<11}"
            f"{_number(r['range_m'], '10.3f')}{_number(r['balance'], '10.1e')}"
            f"{_number(r['strain'], '8.3f')}{r['wall_s']:>9.2f}  {r['message']}"
        )
    print(summary(rows))


def _cell(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def markdown(rows: list[dict]) -> str:
    """The per-family summary and every row, as markdown tables."""
    families = [
        {
            "scene": f["scene"],
            "case": f["case"],
            "cases": f["cases"],
            "ok": f["ok"],
            "failed": f["failed"],
            "no_release": f["no_release"],
            "defects": f["defect"],
            "max abs dE/E, midpoint and Newmark (ok)": _cell(f["max_balance"], ".1e"),
            "dE/E, implicit Euler (ok)": (
                "-"
                if f["euler_balance"] is None
                else "{:.1e} to {:.1e}".format(*f["euler_balance"])
            ),
            "max wall (s)": f"{f['max_wall_s']:.2f}",
        }
        for f in family_summary(rows)
    ]
    cases = [
        {
            "scene": r["scene"],
            "case": r["case"],
            "preset": r["preset"],
            "string": r["string_model"],
            "scheme": r["scheme"],
            "value": f"{r['value']:.3g}",
            "pull (m)": f"{r['pull_m']:.3f}",
            "status": r["status"],
            "range (m)": _cell(r["range_m"], ".3f"),
            "dE/E": _cell(r["balance"], ".1e"),
            "strain": _cell(r["strain"], ".3f"),
            "wall (s)": f"{r['wall_s']:.2f}",
            "message": r["message"].replace("|", "/"),
        }
        for r in rows
    ]
    return "\n\n".join((_markdown(families), summary(rows), _markdown(cases))) + "\n"


def _markdown(records: list[dict]) -> str:
    import pandas as pd

    return pd.DataFrame.from_records(records).to_markdown(index=False, disable_numparse=True)


def main(argv: list[str] | None = None) -> int:
    """Run the grid and print it; returns the exit code (1 if any case is a defect)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="each family's extreme values")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument(
        "--time-limit", type=float, default=TIME_LIMIT, help="wall-time limit per case (s)"
    )
    parser.add_argument("--out", type=Path, help="JSON-lines file of rows; a rerun resumes")
    parser.add_argument("--markdown", type=Path, help="write the tables as markdown here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    args = parser.parse_args(argv)
    rows = run_grid(args.quick, args.time_limit, args.out, progress=not args.no_progress)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print_table(rows)
    if args.markdown is not None:
        args.markdown.write_text(markdown(rows))
    return int(any(row["status"] == "defect" for row in rows))


if __name__ == "__main__":
    raise SystemExit(main())
