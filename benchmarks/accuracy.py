"""Work-precision: landing-point and release-speed error against CPU time, per scene and numerics.

    python -m benchmarks.accuracy                    # the full grid (a few minutes), resumable
    python -m benchmarks.accuracy --quick            # fewer points, cheaper references (own CSV)
    python -m benchmarks.accuracy --out docs/figures # where the CSV and plots go (the default)
    python -m benchmarks.accuracy --fidelity         # the fidelity levels against "full"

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

Every run is one row of ``accuracy_runs.csv``, written as it finishes: a rerun skips the rows
already there (delete the file to start over). Each case gets a log-log plot
``accuracy_<case>.png``, with its Pareto front (no other run both faster and more accurate).

``--fidelity`` measures every fidelity level of the environments (``with_fidelity`` of each
scene, and the launch map) against ``"full"`` on the beam's default preset and the Y's realistic
and paper presets: each level launches a grid of ``FIDELITY_GRID`` x ``FIDELITY_GRID`` actions
at the cell centres of the environment's default action box (pull and angle) and reports the
largest and the median distance between its landing point and the full model's, and the speed-up
(the full model's CPU time over the level's, summed over the grid; each launch is the least of
two, after a warm-up launch). The launch map is built from ``MAP_POINTS`` x ``MAP_POINTS`` full
launches over the box (its build cost is reported) and evaluated at the same grid (whose actions
lie between the map's nodes). Rows go to ``accuracy_fidelity.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

for _name in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # one thread: CPU time is then the work of one core

from physics.scenes import beam, ycatapult  # noqa: E402

SCHEMES = ("implicit_euler", "implicit_midpoint", "newmark")
DT_FACTORS = (16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25)
NODE_FACTORS = (0.5, 2.0)
ADAPTIVE_TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7)
REFERENCE_FACTORS = (2, 4, 8)
QUICK = {"dt": (4.0, 1.0), "nodes": (0.5,), "adaptive": (1e-6,), "reference": (2, 4)}
TIGHT_NEWTON = {"newton_rtol": 1e-9, "newton_xtol": 1e-8}  # 1e-10 meets round-off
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
    ratio = case.reference_dt_ratio
    runs = [
        Run(
            case,
            "reference",
            case.scaled(f, scheme="implicit_midpoint", dt=p0.dt / (ratio * f), **TIGHT_NEWTON),
        )
        for f in refs
    ]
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


def measure(run: Run, repeats: int) -> dict:
    """Launch a run (timed, after a warm-up when it is cheap) and record its outcome. A
    reference whose tight Newton solves fail (the paper preset's cable goes slack in the pull,
    and whether its singular Jacobian is met depends on the iterates) is rerun with the
    default tolerances, and says so in ``newton_rtol``."""
    params = run.params
    scene = run.case.scene(params)
    started = time.process_time()
    result = scene.launch(**run.case.action)
    if run.kind == "reference" and result.status != "ok":
        default = run.case.params
        params = params.with_values(
            newton_rtol=default.newton_rtol, newton_xtol=default.newton_xtol
        )
        scene = run.case.scene(params)
        started = time.process_time()
        result = scene.launch(**run.case.action)
    cpus = [time.process_time() - started]
    if cpus[0] < 1.0:
        for _ in range(repeats):
            started = time.process_time()
            result = scene.launch(**run.case.action)
            cpus.append(time.process_time() - started)
    row = dict(zip(FIELDS, (*run.key, result.status), strict=False))
    row["dt_used_s"] = f"{result.solver.get('dt', params.dt):g}"  # a Y launch may refine it
    row["newton_rtol"] = f"{params.newton_rtol:g}"
    row["message"] = result.message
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
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {tuple(r[k] for k in FIELDS[:6]): r for r in rows}


def run_all(runs: Iterable[Run], path: Path, repeats: int) -> dict[tuple[str, ...], dict]:
    """Measure the runs not yet in the CSV at ``path``, appending each row as it finishes."""
    done = load_rows(path)
    new_file = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        if new_file:
            writer.writeheader()
        for run in runs:
            if run.key in done:
                continue
            row = measure(run, repeats)
            writer.writerow(row)
            f.flush()
            done[run.key] = row
            print(f"  {' '.join(run.key):<60} {row['status']:<10} {row['cpu_s']:>9} s", flush=True)
    return done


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
    x0, y0 = float(reference["landing_x_m"]), float(reference["landing_y_m"])
    v0 = float(reference["release_speed_m_s"])
    points = [
        Point(
            r,
            math.hypot(float(r["landing_x_m"]) - x0, float(r["landing_y_m"]) - y0),
            abs(float(r["release_speed_m_s"]) - v0),
            float(r["cpu_s"]),
        )
        for r in rows
        if r["status"] == "ok"
    ]
    for p in points:
        p.on_front = not any(
            q.cpu <= p.cpu
            and q.landing_error < p.landing_error
            or q.cpu < p.cpu
            and q.landing_error <= p.landing_error
            for q in points
        )
    return points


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


FIDELITY_GRID = 4
MAP_POINTS = 12
FIDELITY_SCENES = (("beam", "default"), ("y", "realistic"), ("y", "paper"))


def fidelity_rows(out: Path) -> list[dict]:
    """Every fidelity level against "full" (see the module docstring); writes the CSV."""
    import numpy as np

    from catapult_env.beam_env import BeamCatapultEnv
    from catapult_env.ycatapult_env import YCatapultEnv
    from physics.launch_map import LaunchMap

    rows = []
    for scene_name, preset in FIDELITY_SCENES:
        env_class = BeamCatapultEnv if scene_name == "beam" else YCatapultEnv
        env = env_class(preset=preset, target_range=(0.0, 1.0))
        bounds = env.bounds
        centres = (np.arange(FIDELITY_GRID) + 0.5) / FIDELITY_GRID
        grid = [
            {"pull": float(pull), "angle": float(angle)}
            for pull in _within(bounds["pull"], centres)
            for angle in _within(bounds["angle"], centres)
        ]
        full_scene = env.scene_class(env.params)
        full_scene.launch(**grid[0])  # warm-up: the first launch of a process loads the kernels
        full = [_timed(full_scene, action) for action in grid]
        full_cpu = sum(cpu for _, cpu in full)
        for level in env.fidelities[1:]:
            scene = env.scene_class(env.with_fidelity(env.params, level))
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
        print(f"  {scene_name} {preset}: done", flush=True)
    with (out / "accuracy_fidelity.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows


def _within(bounds: tuple[float, float], fractions):
    return bounds[0] + fractions * (bounds[1] - bounds[0])


def _timed(scene, action: dict[str, float], repeats: int = 2) -> tuple[tuple | None, float]:
    """Landing (x, y) (None if the launch did not complete) and CPU time (s) of a launch, the
    least of ``repeats``."""
    cpus = []
    for _ in range(repeats):
        started = time.process_time()
        result = scene.launch(**action)
        cpus.append(time.process_time() - started)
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer points, cheaper reference")
    parser.add_argument("--out", default="docs/figures", help="folder of the CSV and plots")
    parser.add_argument("--repeats", type=int, default=2, help="timed launches of cheap runs")
    parser.add_argument("--case", action="append", help="only these cases (repeatable)")
    parser.add_argument("--fidelity", action="store_true", help="the fidelity levels instead")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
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
    chosen = [c for c in cases() if not args.case or c.name in args.case]
    done: dict[tuple[str, ...], dict] = {}
    for case in chosen:
        print(f"{case.name}:", flush=True)
        done.update(run_all(plan(case, args.quick), csv_path, args.repeats))
    summary = []
    for case in chosen:
        keys = {r.key for r in plan(case, args.quick)}
        rows = [row for key, row in done.items() if key in keys]
        summary += report(case, rows, out)
    print()
    print("\n".join(summary))


if __name__ == "__main__":
    main()
