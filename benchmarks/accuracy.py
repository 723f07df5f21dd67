"""Work-precision: landing-point and release-speed error against CPU time, per scene and numerics.

    python -m benchmarks.accuracy                    # the full grid (a few minutes), resumable
    python -m benchmarks.accuracy --quick            # fewer points, cheaper references (own CSV)
    python -m benchmarks.accuracy --out docs/figures # where the CSV and plots go (the default)
    python -m benchmarks.accuracy --fidelity         # the fidelity levels against "full"
    python -m benchmarks.accuracy --front            # the defaults' numerics over many actions

Cases (one launch each, yaw 0): the beam's ``"default"`` preset (pull 0.2 m, clamp angle 20 deg)
and the Y catapult's ``"realistic"`` and ``"paper"`` presets (the paper's action, pull 0.3 m at
45 deg), the Y with each string model (``"rod"`` and ``"cable"``). For each case and each
integrator (implicit Euler, implicit midpoint, Newmark), the time step is scaled by
``DT_FACTORS`` at the preset's node counts and the node counts by ``NODE_FACTORS`` at its time
step (the number of edges of every rod times the factor); the second-order schemes also run with
adaptive steps (``adaptive_tolerance`` in ``ADAPTIVE_TOLERANCES``, m). The seed's numerics
(implicit Euler, dt = 0.01 s, 50 beam nodes) are a marked point.

The reference of a case is the implicit midpoint rule with every rod's edges and the time step
refined ``REFERENCE_FACTORS`` times and tight Newton tolerances (``TIGHT_NEWTON``); the finest is
the reference, and the change of the landing point between the last two refinements shows how far
it has converged (printed with each case's table). The landing error of a run is the distance on
the ground from its landing point to the reference's, the speed error the difference of the
release speeds. The time of a run is the CPU time of a whole launch (model,
pull, release, flight) on one thread, the minimum of ``--repeats`` launches after a warm-up (cheap
runs only), ``cpu_s``: on a shared machine, wall time varies by a factor of 2 with the other
processes' load, CPU time far less.

Every run is one row of ``accuracy_runs.csv`` (an :class:`agents.records.ResultsTable`), written as
it finishes: a rerun skips the rows already there (delete the file to start over). Each case gets a
log-log plot ``accuracy_<case>.png``, with its Pareto front (no other run both faster and more
accurate).

``--fidelity`` measures every fidelity level of the environments (``with_fidelity`` of each
scene, and the launch map) against ``"full"`` on the beam's default preset and the Y's realistic
and paper presets: each level launches a grid of ``FIDELITY_GRID`` x ``FIDELITY_GRID`` actions
spread evenly over the whole of the environment's default action box, its edges included (pull
and angle; the shortest pulls are where a loose adaptive tolerance shows first), and reports the
largest and the median distance between its landing point and the full model's, and the speed-up
(the full model's CPU time over the level's, summed over the grid; each launch is the least of
two, after a warm-up launch). The launch map is built from ``MAP_POINTS`` x ``MAP_POINTS`` full
launches over the box (its build cost is reported) and evaluated at the same grid (inside the
box its actions lie between the map's nodes; on its edges, between nodes along the edge). Rows
go to ``accuracy_fidelity.csv``.

Rows already in a CSV are not measured again: a run into the shipped ``docs/figures`` reads
their numbers (and CPU times) from the file and says so, first and last, with the command that
measures afresh (``--out`` with an empty folder). ``--fidelity`` always measures.

``--front`` asks whether the defaults are on the Pareto front over many actions rather than one:
on the default scenes (the beam's ``"default"``, the Y's ``"realistic"`` and ``"paper"`` with
their own strings) it launches ``FRONT_ACTIONS`` actions of a scrambled Sobol' sequence (seed 0)
over the environment's default action box (pull and angle). Each action gets its own references
(the recipe above, refined ``FRONT_REFERENCE`` times; the finest is the reference). The
candidates are the preset's scheme with the time step scaled by ``FRONT_DT`` and the edges by
``FRONT_NODES``. Per candidate: the largest and the median landing error over the actions, the
mean CPU time per launch, and whether it is on the front of (largest error, CPU time) and of
(median error, CPU time). Rows go to ``accuracy_front_runs.csv`` (resumable as above), the plot
to ``accuracy_front.png``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import timeit
from collections.abc import Iterable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

for _name in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # one thread: CPU time is then the work of one core

from agents.records import ResultsTable, cells_frame, read_rows  # noqa: E402
from physics.scenes import beam, ycatapult  # noqa: E402
from studies.progress import ProgressBar  # noqa: E402

SCHEMES = ("implicit_euler", "implicit_midpoint", "newmark")
DT_FACTORS = (16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25)
NODE_FACTORS = (0.5, 2.0)
ADAPTIVE_TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7)
REFERENCE_FACTORS = (2, 4, 8)
QUICK = {"dt": (4.0, 1.0), "nodes": (0.5,), "adaptive": (1e-6,), "reference": (2, 4)}
TIGHT_NEWTON = {"newton_rtol": 1e-9, "newton_xtol": 1e-13}  # tighter than the defaults
REFERENCE_RETRY_INCREMENTS = 8  # a failed reference's pull is rerun with more load steps
SEED_NUMERICS = {"scheme": "implicit_euler", "dt": 0.01, "n_nodes": 50}
ERROR_FLOOR = 1e-7  # m (m/s): errors below it are drawn at it on the log axes
FIELDS = (
    "case",
    "kind",
    "scheme",
    "dt_s",
    "nodes",
    "adaptive_tol_m",
    "status",
    "range_m",
    "landing_x_m",
    "landing_y_m",
    "release_speed_m_s",
    "release_time_s",
    "dt_used_s",
    "newton_rtol",
    "steps",
    "cpu_s",
    "message",
)
KEY = FIELDS[:6]  # the columns that identify a run (Run.key)


@dataclass(frozen=True)
class Case:
    """One launch of one scene whose numerics are varied."""

    name: str
    scene: type
    params: object
    action: dict[str, float]
    node_fields: tuple[str, ...]
    reference_dt_ratio: int = 1  # the reference's time step is refined this much more than its mesh

    def scaled(self, factor: float, **changes) -> object:
        """The case's parameters with every rod's edges scaled by ``factor`` (a Y string keeps
        an odd node count: its middle node is the pouch) and ``changes``."""
        counts = {}
        for name in self.node_fields:
            n = max(3, round(factor * (getattr(self.params, name) - 1)) + 1)
            if name == "string_nodes" and n % 2 == 0:
                n += 1
            counts[name] = n
        return self.params.with_values(**counts, **changes)

    def nodes(self, params) -> str:
        """Node counts of ``params`` as ``"n"`` (beam) or ``"stem/arm/string"`` (Y)."""
        return "/".join(str(getattr(params, name)) for name in self.node_fields)


def cases() -> list[Case]:
    """The beam's default launch and the Y presets with each string model."""
    y_action = dict(ycatapult.PAPER_ACTION)
    y_nodes = ("stem_nodes", "arm_nodes", "string_nodes")
    out = [
        Case(
            "beam",
            beam.BeamCatapult,
            beam.PRESETS["default"],
            {"pull": 0.2, "angle": math.radians(20.0)},
            ("n_nodes",),
        )
    ]
    for preset in ("realistic", "paper"):
        base = ycatapult.PRESETS[preset]
        for model in ("cable", "rod"):
            name = f"y_{preset}_{model}"
            params = base.with_values(string_model=model)
            # The realistic band as a bending rod (1.26 mm latex) needs far shorter steps than
            # its mesh alone: refined meshes fail with the mesh's step.
            ratio = 4 if (preset, model) == ("realistic", "rod") else 1
            out.append(Case(name, ycatapult.YCatapult, params, y_action, y_nodes, ratio))
    return out


@dataclass(frozen=True)
class Run:
    """One point of the grid: a case with some numerics."""

    case: Case
    kind: str  # "grid", "seed", "default" or "reference"
    params: object

    @property
    def key(self) -> tuple[str, ...]:
        p = self.params
        tol = "" if p.adaptive_tolerance is None else f"{p.adaptive_tolerance:g}"
        return (self.case.name, self.kind, p.scheme, f"{p.dt:g}", self.case.nodes(p), tol)


def plan(case: Case, quick: bool) -> list[Run]:
    """Every run of a case: the references, the default, the dt, node and adaptive sweeps."""
    dts = QUICK["dt"] if quick else DT_FACTORS
    node_factors = QUICK["nodes"] if quick else NODE_FACTORS
    tolerances = QUICK["adaptive"] if quick else ADAPTIVE_TOLERANCES
    refs = QUICK["reference"] if quick else REFERENCE_FACTORS
    p0 = case.params
    runs = reference_runs(case, refs)
    runs.append(Run(case, "default", p0))
    for scheme in SCHEMES:
        runs += [Run(case, "grid", case.scaled(1.0, scheme=scheme, dt=p0.dt * f)) for f in dts]
        runs += [Run(case, "grid", case.scaled(f, scheme=scheme)) for f in node_factors]
        if scheme != "implicit_euler":
            runs += [
                Run(case, "grid", case.scaled(1.0, scheme=scheme, adaptive_tolerance=tol))
                for tol in tolerances
            ]
    if case.scene is beam.BeamCatapult:
        runs.append(Run(case, "seed", p0.with_values(**SEED_NUMERICS)))
    return [r for r in runs if not (r.kind == "grid" and r.params == p0)]


def reference_runs(case: Case, factors: Iterable[int]) -> list[Run]:
    """The case's references: implicit midpoint, edges and step refined by each factor (the step
    ``reference_dt_ratio`` times more), tight Newton tolerances."""
    p0 = case.params
    ratio = case.reference_dt_ratio
    return [
        Run(
            case,
            "reference",
            case.scaled(f, scheme="implicit_midpoint", dt=p0.dt / (ratio * f), **TIGHT_NEWTON),
        )
        for f in factors
    ]


def measure(run: Run, repeats: int) -> dict:
    """Launch a run (timed, after a warm-up when it is cheap) and record its outcome. A
    reference that fails is rerun with ``REFERENCE_RETRY_INCREMENTS`` times the pull's load
    steps (the paper Y's 481-node string at 16 times the edges: the first of the preset's 5
    steps diverges), then also with the default Newton tolerances (the paper preset's cable
    goes slack in the pull, and whether its singular Jacobian is met depends on the iterates);
    the row says so in ``message`` and ``newton_rtol``."""
    params = run.params
    scene = run.case.scene(params)
    started = time.process_time()
    result = scene.launch(**run.case.action)
    retried = ""
    if run.kind == "reference" and result.status != "ok":
        default = run.case.params
        increments = REFERENCE_RETRY_INCREMENTS * params.pull_increments
        for changes in (
            {"pull_increments": increments},
            {"newton_rtol": default.newton_rtol, "newton_xtol": default.newton_xtol},
        ):
            params = params.with_values(**changes)
            scene = run.case.scene(params)
            started = time.process_time()
            result = scene.launch(**run.case.action)
            retried = f"rerun with {increments} pull increments"
            if result.status == "ok":
                break
    cpus = [time.process_time() - started]  # timed once: an expensive run is launched once
    if cpus[0] < 1.0:  # a cheap run: the least of more launches
        launch = partial(scene.launch, **run.case.action)
        cpus += timeit.repeat(
            launch, setup="gc.enable()", timer=time.process_time, repeat=repeats, number=1
        )
    row = dict.fromkeys(FIELDS, "") | dict(zip(FIELDS, (*run.key, result.status), strict=False))
    row["dt_used_s"] = f"{result.solver.get('dt', params.dt):g}"  # a Y launch may refine it
    row["newton_rtol"] = f"{params.newton_rtol:g}"
    row["message"] = "; ".join(m for m in (retried, result.message) if m)
    row["cpu_s"] = f"{min(cpus):.5g}"
    row["steps"] = str(result.solver.get("steps", ""))
    if result.status == "ok":
        speed = math.sqrt(sum(v * v for v in result.release_velocity))
        row.update(
            range_m=f"{result.range:.9g}",
            landing_x_m=f"{result.landing_point[0]:.9g}",
            landing_y_m=f"{result.landing_point[1]:.9g}",
            release_speed_m_s=f"{speed:.9g}",
            release_time_s=f"{result.release_time:.9g}",
        )
    return row


def load_rows(path: Path) -> dict[tuple[str, ...], dict]:
    """The rows of a runs CSV by key, read without writing to it (none if it does not exist)."""
    return {tuple(r[k] for k in KEY): r for r in read_rows(path)}


def run_all(runs: Iterable[Run], path: Path, repeats: int) -> dict[tuple[str, ...], dict]:
    """Measure the runs not yet in the CSV at ``path`` (a :class:`~agents.records.ResultsTable`
    keyed by ``KEY``), appending each row as it finishes; returns every row by key."""
    runs = list(runs)
    with ResultsTable(path, FIELDS, key=KEY, what="benchmark") as table:
        todo = [run for run in runs if table.get(dict(zip(KEY, run.key, strict=True))) is None]
        with ProgressBar(path.stem, "run", enabled=bool(todo)) as bar:
            bar.expect(len(todo))
            for run in todo:
                row = table.append(measure(run, repeats))
                bar.advance(f"{' '.join(run.key)}: {row['status']}, {row['cpu_s']} s")
        return {table.key_of(row): row for row in table.rows}


@dataclass
class Point:
    """A run's errors against its case's reference."""

    row: dict
    landing_error: float
    speed_error: float
    cpu: float
    on_front: bool = False


def errors(rows: list[dict], reference: dict) -> list[Point]:
    """Errors of the completed runs; the Pareto front (in landing error and CPU time) marked."""
    import numpy as np

    ok = [r for r in rows if r["status"] == "ok"]
    numbers = cells_frame(ok, FIELDS)
    x0, y0, v0 = (float(reference[k]) for k in ("landing_x_m", "landing_y_m", "release_speed_m_s"))
    landing = np.hypot(numbers["landing_x_m"] - x0, numbers["landing_y_m"] - y0)
    speed = (numbers["release_speed_m_s"] - v0).abs()
    points = [
        Point(row, float(land), float(v), float(cpu))
        for row, land, v, cpu in zip(ok, landing, speed, numbers["cpu_s"], strict=True)
    ]
    front = pareto([(p.cpu, p.landing_error) for p in points])
    for p, on in zip(points, front, strict=True):
        p.on_front = on
    return points


def pareto(points: list[tuple[float, float]]) -> list[bool]:
    """Which (cost, error) points no other point dominates (no worse in both, better in one)."""
    return [
        not any((c <= cost and e < error) or (c < cost and e <= error) for c, e in points)
        for cost, error in points
    ]


def references(rows: list[dict]) -> tuple[dict, float]:
    """The finest reference and its landing point's change from the one before (m)."""
    refs = sorted(
        (r for r in rows if r["kind"] == "reference" and r["status"] == "ok"),
        key=lambda r: float(r["dt_s"]),
    )
    if not refs:
        raise RuntimeError(f"no reference of case {rows[0]['case']} completed")
    change = math.nan
    if len(refs) > 1:
        change = math.hypot(
            float(refs[0]["landing_x_m"]) - float(refs[1]["landing_x_m"]),
            float(refs[0]["landing_y_m"]) - float(refs[1]["landing_y_m"]),
        )
    return refs[0], change


def describe(row: dict) -> str:
    tol = f" tol {row['adaptive_tol_m']}" if row["adaptive_tol_m"] else ""
    return f"{row['kind']:<9} {row['scheme']:<18} dt {row['dt_s']:<8} nodes {row['nodes']:<10}{tol}"


def report(case: Case, rows: list[dict], out: Path) -> list[str]:
    """Print the case's table, draw its plot; the summary lines for the end of the run."""
    reference, change = references(rows)
    others = [r for r in rows if r["kind"] != "reference"]
    points = errors(others, reference)
    print(
        f"\n{case.name}: reference {describe(reference)}, range "
        f"{float(reference['range_m']):.4f} m, change from the previous refinement {change:.2e} m"
    )
    print(f"  {'run':<66}{'cpu (s)':>10}{'landing err (m)':>17}{'speed err (m/s)':>17}  front")
    for p in sorted(points, key=lambda p: p.cpu):
        print(
            f"  {describe(p.row):<66}{p.cpu:>10.4f}{p.landing_error:>17.2e}"
            f"{p.speed_error:>17.2e}  {'*' if p.on_front else ''}"
        )
    failed = [r for r in others if r["status"] != "ok"]
    for r in failed:
        print(f"  {describe(r):<66} {r['status']}")
    plot(case, points, change, out / f"accuracy_{case.name}.png")
    default = next(p for p in points if p.row["kind"] == "default")
    good = [p for p in points if p.landing_error < 0.01]
    cheapest = min(good, key=lambda p: p.cpu) if good else None
    best = (
        f"{describe(cheapest.row).strip()} ({cheapest.landing_error:.2e} m, {cheapest.cpu:.3f} s)"
        if cheapest
        else "none"
    )
    return [
        f"{case.name}: default landing error {default.landing_error:.2e} m, "
        f"{default.cpu:.3f} s, {'on' if default.on_front else 'off'} the front; cheapest under "
        f"1 cm: {best}; reference change {change:.2e} m"
    ]


def plot(case: Case, points: list[Point], change: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    markers = {"implicit_euler": "s", "implicit_midpoint": "o", "newmark": "^"}
    for ax, attr, unit in zip(
        axes,
        ("landing_error", "speed_error"),
        ("landing error (m)", "release speed error (m/s)"),
        strict=True,
    ):
        for scheme, marker in markers.items():
            for sweep, fill in (("dt", "full"), ("nodes", "none"), ("adaptive", "left")):
                chosen = [p for p in points if _sweep(p.row, case) == (scheme, sweep)]
                if sweep == "nodes":  # through the preset's nodes, at the preset's dt
                    chosen += [
                        p
                        for p in points
                        if _sweep(p.row, case) == (scheme, "dt")
                        and float(p.row["dt_s"]) == case.params.dt
                    ]
                chosen.sort(key=lambda p: _resolution(p.row))
                if not chosen:
                    continue
                ax.plot(
                    [p.cpu for p in chosen],
                    [max(getattr(p, attr), ERROR_FLOOR) for p in chosen],
                    marker=marker,
                    fillstyle=fill,
                    ls="-" if sweep != "nodes" else ":",
                    label=f"{scheme}, {sweep}",
                )
        for kind, style in (("default", "k*"), ("seed", "rX")):
            for p in points:
                if p.row["kind"] == kind:
                    ax.plot(p.cpu, max(getattr(p, attr), ERROR_FLOOR), style, ms=14, label=kind)
        if attr == "landing_error":
            ax.axhline(0.01, color="0.5", ls="--", lw=1, label="1 cm")
            if math.isfinite(change):
                ax.axhline(
                    max(change, ERROR_FLOOR),
                    color="tab:red",
                    ls=":",
                    lw=1,
                    label="reference change",
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time per launch (s), one thread")
        ax.set_ylabel(unit)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"work-precision: {case.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _resolution(row: dict) -> tuple[float, ...]:
    """Order along a sweep: longer steps, fewer nodes, looser tolerances first."""
    tol = float(row["adaptive_tol_m"] or 0.0)
    return (-tol, -float(row["dt_s"]), *(int(n) for n in row["nodes"].split("/")))


def _sweep(row: dict, case: Case) -> tuple[str, str] | None:
    """(scheme, which sweep) of a grid row: the default's node counts and no adaptivity is a
    dt sweep, other node counts a node sweep, a tolerance an adaptive run."""
    if row["kind"] not in ("grid", "default"):
        return None
    if row["adaptive_tol_m"]:
        return row["scheme"], "adaptive"
    if row["nodes"] != case.nodes(case.params):
        return row["scheme"], "nodes"
    return row["scheme"], "dt"


FIDELITY_GRID = 5
MAP_POINTS = 12
FIDELITY_SCENES = (("beam", "default"), ("y", "realistic"), ("y", "paper"))


def fidelity_rows(out: Path) -> list[dict]:
    """Every fidelity level against "full" (see the module docstring); writes the CSV."""
    import numpy as np
    import pandas as pd

    from physics.launch_map import LaunchMap

    rows = []
    bar = ProgressBar("fidelity", "scene")
    bar.expect(len(FIDELITY_SCENES))
    for scene_name, preset in FIDELITY_SCENES:
        env = _env(scene_name, preset)
        bounds = env.bounds
        spread = np.linspace(0.0, 1.0, FIDELITY_GRID)
        grid = [
            {"pull": float(pull), "angle": float(angle)}
            for pull in _within(bounds["pull"], spread)
            for angle in _within(bounds["angle"], spread)
        ]
        full_scene = env.scene_class(env.params)
        full_scene.launch(**grid[0])  # warm-up: the first launch of a process loads the kernels
        full = [_timed(full_scene, action) for action in grid]
        full_cpu = sum(cpu for _, cpu in full)
        for level in env.fidelities[1:]:
            scene = env.scene_class(env.params.with_fidelity(level))
            runs = [_timed(scene, action) for action in grid]
            rows.append(
                _fidelity_row(scene_name, preset, level, grid, full, runs, full_cpu, 0.0, 0)
            )
        map_scene = env.scene_class(env.params)
        started = time.process_time()
        launch_map = LaunchMap.build(map_scene, bounds, MAP_POINTS)
        build = time.process_time() - started
        runs = []
        for action in grid:
            started = time.process_time()
            x, y = launch_map.landing([action["pull"], action["angle"]])
            runs.append(((float(x), float(y)), time.process_time() - started))
        rows.append(
            _fidelity_row(
                scene_name, preset, "launch_map", grid, full, runs, full_cpu, build, MAP_POINTS**2
            )
        )
        bar.advance(f"{scene_name} {preset}")
    bar.close()
    pd.DataFrame.from_records(rows).to_csv(out / "accuracy_fidelity.csv", index=False)
    return rows


def _env(scene_name: str, preset: str):
    """The scene's environment at the preset, with its default action box."""
    from catapult_env.beam_env import BeamCatapultEnv
    from catapult_env.ycatapult_env import YCatapultEnv

    env_class = BeamCatapultEnv if scene_name == "beam" else YCatapultEnv
    return env_class(preset=preset)


def _within(bounds: tuple[float, float], fractions):
    return bounds[0] + fractions * (bounds[1] - bounds[0])


def _timed(scene, action: dict[str, float], repeats: int = 2) -> tuple[tuple | None, float]:
    """Landing (x, y) (None if the launch did not complete) and CPU time (s) of a launch, the
    least of ``repeats``."""
    results: list = []
    cpus = timeit.repeat(
        lambda: results.append(scene.launch(**action)),
        setup="gc.enable()",  # the collector runs, as it does outside a benchmark
        timer=time.process_time,
        repeat=repeats,
        number=1,
    )
    result = results[-1]
    return ((result.range, result.lateral) if result.status == "ok" else None), min(cpus)


def _fidelity_row(scene, preset, level, grid, full, runs, full_cpu, build, n_build) -> dict:
    """The level's landing differences from the full model over the grid, and its speed."""
    pairs = [
        (math.dist(a, b), action)
        for action, (a, _), (b, _) in zip(grid, full, runs, strict=True)
        if a and b
    ]
    distances = sorted(d for d, _ in pairs)
    worst = max(pairs, key=lambda pair: pair[0])[1]
    level_cpu = sum(cpu for _, cpu in runs)
    return {
        "scene": scene,
        "preset": preset,
        "level": level,
        "actions": len(runs),
        "compared": len(pairs),
        "max_landing_diff_m": f"{distances[-1]:.3g}",
        "median_landing_diff_m": f"{distances[len(distances) // 2]:.3g}",
        "speedup": f"{full_cpu / max(level_cpu, 1e-9):.3g}",
        "build_cpu_s": f"{build:.3g}",
        "build_launches": n_build,
        "worst_pull_m": f"{worst['pull']:.4g}",
        "worst_angle_deg": f"{math.degrees(worst['angle']):.4g}",
    }


FRONT_ACTIONS = 8
FRONT_DT = (4.0, 2.0, 1.0, 0.5)
FRONT_NODES = (0.5, 1.0, 2.0)
# The beam's and the paper preset's 8x references still move by 1.6 mm and 3.3 mm at their
# worst actions (the 4x to 8x change), as much as the candidates' differences: one more level.
FRONT_REFERENCE = {"beam": (8, 16), "y_realistic_cable": (4, 8), "y_paper_rod": (8, 16)}


@dataclass
class Candidate:
    """One setting of the numerics over the actions: its errors (m) and mean CPU time (s)."""

    dt: float
    nodes: str
    default: bool
    max_error: float
    median_error: float
    cpu: float
    failed: int
    on_max_front: bool = False
    on_median_front: bool = False


def front_actions(bounds: dict[str, tuple[float, float]], n: int) -> list[dict[str, float]]:
    """``n`` actions (pull m, angle rad) of a scrambled Sobol' sequence (seed 0) over the box."""
    from scipy.stats import qmc

    unit = qmc.Sobol(d=2, scramble=True, seed=0).random(n)
    lows, highs = zip(bounds["pull"], bounds["angle"], strict=True)
    return [{"pull": float(p), "angle": float(a)} for p, a in qmc.scale(unit, lows, highs)]


def front_plan(case: Case, dt_factors, node_factors, reference_factors) -> list[Run]:
    """The references and the candidates (the preset's scheme) of one action's case."""
    p0 = case.params
    runs = reference_runs(case, reference_factors)
    for nf in node_factors:
        for df in dt_factors:
            if (nf, df) == (1.0, 1.0):
                runs.append(Run(case, "default", p0))
            else:
                runs.append(Run(case, "grid", case.scaled(nf, dt=p0.dt * df)))
    return runs


def front_case(
    scene_name: str,
    preset: str,
    out: Path,
    n_actions: int = FRONT_ACTIONS,
    dt_factors: Iterable[float] = FRONT_DT,
    node_factors: Iterable[float] = FRONT_NODES,
    reference_factors: Iterable[int] | None = None,
    repeats: int = 2,
) -> tuple[str, list[Candidate], list[float]]:
    """The candidates of a default scene over its actions (launching the runs not yet in
    ``accuracy_front_runs.csv``), and each action's reference change (m). The references are
    refined ``reference_factors`` times (None: the scene's ``FRONT_REFERENCE``)."""
    if n_actions < 1:
        raise ValueError(f"n_actions must be at least 1, got {n_actions}")
    env = _env(scene_name, preset)
    own = "beam" if scene_name == "beam" else f"y_{preset}_{env.params.string_model}"
    base = next(c for c in cases() if c.name == own)
    refs = tuple(FRONT_REFERENCE[own] if reference_factors is None else reference_factors)
    launches: list[dict] = []  # one per candidate and action
    changes = []
    for action in front_actions(env.bounds, n_actions):
        name = f"{base.name} pull {action['pull']:.4f} angle {math.degrees(action['angle']):.2f}"
        case = Case(name, base.scene, base.params, action, base.node_fields)
        runs = front_plan(case, tuple(dt_factors), tuple(node_factors), refs)
        done = run_all(runs, out / "accuracy_front_runs.csv", repeats)
        rows = [done[r.key] for r in runs]
        try:
            reference, change = references(rows)
        except RuntimeError:
            print(f"  {name}: no reference completed, action left out", flush=True)
            continue
        changes.append(change)
        measured = [r for r in rows if r["kind"] != "reference"]
        lands = {id(p.row): p for p in errors(measured, reference)}  # the completed launches
        for row in measured:
            point = lands.get(id(row))
            launches.append(
                {
                    "dt": float(row["dt_s"]),
                    "nodes": row["nodes"],
                    "default": row["kind"] == "default",
                    "error": point.landing_error if point else math.inf,  # a failed launch
                    "failed": point is None,
                    "cpu": float(row["cpu_s"]),
                }
            )
    candidates = _candidates(launches)
    for attr in ("max", "median"):
        marks = pareto([(c.cpu, getattr(c, f"{attr}_error")) for c in candidates])
        for c, on in zip(candidates, marks, strict=True):
            setattr(c, f"on_{attr}_front", on and c.failed == 0)
    return base.name, candidates, changes


def _candidates(launches: list[dict]) -> list[Candidate]:
    """Per setting of the numerics (dt, nodes, default), in the order first seen: the largest
    and the median landing error over the actions (a failed launch's is infinite), the mean
    CPU time and the failures."""
    import pandas as pd

    stats = (
        pd.DataFrame.from_records(launches)
        .groupby(["dt", "nodes", "default"], sort=False)
        .agg(
            max_error=("error", "max"),
            median_error=("error", "median"),
            cpu=("cpu", "mean"),
            failed=("failed", "sum"),
        )
    )
    return [
        Candidate(
            dt=float(dt),
            nodes=str(nodes),
            default=bool(default),
            max_error=float(c.max_error),
            median_error=float(c.median_error),
            cpu=float(c.cpu),
            failed=int(c.failed),
        )
        for (dt, nodes, default), c in stats.iterrows()
    ]


def front_report(name: str, candidates: list[Candidate], changes: list[float]) -> str:
    """Print a default scene's candidate table; a summary line about its default."""
    print(
        f"\n{name}: {len(changes)} actions, reference change from the previous refinement "
        f"{max(changes):.1e} m at most, median {sorted(changes)[len(changes) // 2]:.1e} m"
    )
    print(
        f"  {'dt (s)':<10}{'nodes':<11}{'max err (m)':>12}{'median (m)':>12}{'cpu (s)':>10}"
        f"{'failed':>8}  front (max, median)"
    )
    for c in sorted(candidates, key=lambda c: c.cpu):
        marks = f"{'*' if c.on_max_front else ' '} {'*' if c.on_median_front else ' '}"
        print(
            f"  {c.dt:<10g}{c.nodes:<11}{c.max_error:>12.2e}{c.median_error:>12.2e}"
            f"{c.cpu:>10.4f}{c.failed:>8}  {marks}{'  default' if c.default else ''}"
        )
    default = next(c for c in candidates if c.default)
    parts = [
        f"{name}: default max {default.max_error:.2e} m, median {default.median_error:.2e}"
        f" m, {default.cpu:.3f} s"
    ]
    for attr in ("max", "median"):
        parts.append(f"{'on' if getattr(default, f'on_{attr}_front') else 'off'} the {attr} front")
        better = [
            c
            for c in candidates
            if getattr(c, f"on_{attr}_front")
            and getattr(c, f"{attr}_error") <= getattr(default, f"{attr}_error")
            and c.cpu < default.cpu
        ]
        if better:
            best = min(better, key=lambda c: c.cpu)
            parts.append(
                f"(dt {best.dt:g} nodes {best.nodes} as good on the {attr} at "
                f"{best.cpu / default.cpu:.2f} of the CPU)"
            )
    return ", ".join(parts)


def front_plot(results: list[tuple[str, list[Candidate], list[float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.0), squeeze=False)
    for ax, (name, candidates, changes) in zip(axes[0], results, strict=True):
        for nodes in sorted({c.nodes for c in candidates}, key=lambda n: int(n.split("/")[0])):
            chosen = sorted((c for c in candidates if c.nodes == nodes), key=lambda c: -c.dt)
            cpu = [c.cpu for c in chosen]
            line = ax.plot(cpu, [c.max_error for c in chosen], "o-", label=f"{nodes} max")[0]
            ax.plot(
                cpu,
                [c.median_error for c in chosen],
                "o:",
                fillstyle="none",
                color=line.get_color(),
                label=f"{nodes} median",
            )
        default = next(c for c in candidates if c.default)
        for error in (default.max_error, default.median_error):
            ax.plot(default.cpu, error, "k*", ms=13)
        ax.axhline(0.01, color="0.5", ls="--", lw=1, label="1 cm")
        ax.axhline(max(changes), color="tab:red", ls=":", lw=1, label="largest reference change")
        ax.set_xscale("log")
        ax.set_yscale("log")
        # Each panel spans less than a decade of CPU time: labelled ticks at 1, 2 and 5.
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(f"{name}, {len(changes)} actions", fontsize=9)
        ax.set_xlabel("mean CPU time per launch (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, title="nodes; dt shorter to the right", title_fontsize=6)
    axes[0][0].set_ylabel("landing error over the actions (m)")
    fig.suptitle("defaults (stars) against dt x 4, 2, 1, 1/2 and edges x 1/2, 1, 2", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reuse_notice(path: Path) -> str | None:
    """What a run reads from ``path`` instead of measuring it, and how to measure afresh."""
    rows = len(load_rows(path))
    if not rows:
        return None
    args, skip = [], False
    for arg in sys.argv[1:]:  # the same command with its --out replaced
        if skip or arg == "--out" or arg.startswith("--out="):
            skip = arg == "--out"
            continue
        args.append(arg)
    return (
        f"note: {rows} rows of {path} were measured earlier and are read, not measured again: "
        "their errors and CPU times are those of that run and machine. To measure afresh: "
        f"python -m benchmarks.accuracy {' '.join([*args, '--out', 'NEW_EMPTY_FOLDER'])}"
    ).replace("  ", " ")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer points, cheaper reference")
    parser.add_argument("--out", default="docs/figures", help="folder of the CSV and plots")
    parser.add_argument("--repeats", type=int, default=2, help="timed launches of cheap runs")
    parser.add_argument("--case", action="append", help="only these cases (repeatable)")
    parser.add_argument("--fidelity", action="store_true", help="the fidelity levels instead")
    parser.add_argument("--front", action="store_true", help="the defaults over many actions")
    parser.add_argument("--actions", type=int, default=FRONT_ACTIONS, help="actions of --front")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.front:
        notice = reuse_notice(out / "accuracy_front_runs.csv")
        if notice:
            print(notice, flush=True)
        results = [
            front_case(scene, preset, out, args.actions, repeats=args.repeats)
            for scene, preset in FIDELITY_SCENES
        ]
        summary = [front_report(*result) for result in results]
        front_plot(results, out / "accuracy_front.png")
        print()
        print("\n".join(summary + ([notice] if notice else [])))
        return
    if args.fidelity:
        rows = fidelity_rows(out)
        print(
            f"{'scene':<6}{'preset':<11}{'level':<12}{'max diff (m)':>14}{'median (m)':>12}"
            f"{'speed-up':>10}{'build (s)':>11}{'compared':>10}"
        )
        for r in rows:
            print(
                f"{r['scene']:<6}{r['preset']:<11}{r['level']:<12}{r['max_landing_diff_m']:>14}"
                f"{r['median_landing_diff_m']:>12}{r['speedup']:>10}{r['build_cpu_s']:>11}"
                f"{r['compared']:>6}/{r['actions']}  (worst at {r['worst_pull_m']} m, "
                f"{r['worst_angle_deg']} deg)"
            )
        return
    csv_path = out / ("accuracy_quick_runs.csv" if args.quick else "accuracy_runs.csv")
    notice = reuse_notice(csv_path)
    if notice:
        print(notice, flush=True)
    chosen = [c for c in cases() if not args.case or c.name in args.case]
    done: dict[tuple[str, ...], dict] = {}
    for case in chosen:
        done.update(run_all(plan(case, args.quick), csv_path, args.repeats))
    summary = []
    for case in chosen:
        keys = {r.key for r in plan(case, args.quick)}
        rows = [row for key, row in done.items() if key in keys]
        summary += report(case, rows, out)
    print()
    print("\n".join(summary + ([notice] if notice else [])))


if __name__ == "__main__":
    main()
