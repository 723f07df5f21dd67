"""The comparison: every aiming method on one fixed, seeded, held-out set of targets.

:func:`held_out_targets` spreads ``n`` targets over the reachable set by stratified sampling
(one downrange distance drawn uniformly in each of ``n`` equal slices of the interval, and a
bearing uniform in the fan with yaw) from ``numpy.random.default_rng(seed)``; the training
environments draw their targets from their own seeded generators, so these are held out.

:func:`run` solves every target with every method and appends one JSON line per (method,
target) to ``results.jsonl`` in the output directory (an :class:`~agents.records.ResultsTable`:
one writer at a time, a line cut short by an interruption cut off before the next is written);
a rerun skips what is there, so an interrupted comparison resumes. :func:`summarise` turns the
rows into the table (median and 95th-percentile miss, hit rate within the hit radius,
simulations and wall time per target, build or training cost) and :func:`plot` into the log-log
plot of miss against cost.

Methods are named by :data:`METHOD_NAMES` entries, or ``KIND:PATH`` for a trained policy
(``ppo:run/ppo.zip``, ``sac:...``, ``td3:...``, ``tqc:...``) and the hybrid, the policy's
action refined by Newton's method on the simulator within 3 simulations (``hybrid:PATH``,
finite differences: one Newton step; ``hybrid_exact:PATH``, forward sensitivities: two steps).
:func:`register` adds a factory under a new kind. Units: m, s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import records
from agents.base import AimProblem, InverseSolver, Solution
from agents.classical import BrentSolver, NewtonSolver, SecantSolver, SeedEnergySolver
from agents.preferred_hit import AngleChoiceSolver, SurrogateSolver
from agents.records import ResultsTable
from physics.extras import requires_extra
from physics.launch_map import LaunchMap
from physics.validation import check_int_at_least

__all__ = [
    "DEFAULT_METHODS",
    "HELD_OUT_SEED",
    "METHOD_NAMES",
    "Method",
    "held_out_targets",
    "make_method",
    "plot",
    "read_rows",
    "register",
    "report",
    "run",
    "summarise",
    "table",
]

HELD_OUT_SEED = 20261213
RESULTS = "results.jsonl"
MAP_FILE = "launch_map.npz"
MAP_POINTS = {"pull": 16, "angle": 10, "yaw": 7}  # nodes per component of the surrogate's map
HYBRID_BUDGET = 3  # simulations of the hybrid, its check included
NELDER_MEAD_BUDGET = 80


@dataclass
class Method:
    """A solver with what it cost before the first target (a map's build, a policy's training).

    Attributes:
        name: in the table. solver: the solver.
        build_simulations: full simulations before solving (0 for methods that need none;
            None when unknown, e.g. a policy without its training record).
        build_wall_time: s (None when unknown).
    """

    name: str
    solver: InverseSolver
    build_simulations: int | None = 0
    build_wall_time: float | None = 0.0


@dataclass(frozen=True)
class _Context:
    problem: AimProblem
    out: Path


Factory = Callable[[_Context, str | None], Method]


def _plain(name: str, solver: Callable[[], InverseSolver]) -> Factory:
    def make(_: _Context, __: str | None) -> Method:
        return Method(name, solver())

    return make


def _surrogate(context: _Context, _: str | None) -> Method:
    launch_map = _launch_map(context)
    return Method(
        "surrogate",
        SurrogateSolver(launch_map, name="surrogate"),
        launch_map.build_simulations,
        launch_map.build_wall_time,
    )


def _surrogate_newton(context: _Context, _: str | None) -> Method:
    launch_map = _launch_map(context)
    surrogate = SurrogateSolver(launch_map)
    newton = NewtonSolver(
        "fd",
        initial=lambda target: surrogate.guess(target, context.problem),
        name="surrogate_newton",
    )
    return Method(
        "surrogate_newton", newton, launch_map.build_simulations, launch_map.build_wall_time
    )


def _launch_map(context: _Context) -> LaunchMap:
    """The surrogate's map: loaded from the output directory, or built there (resumably)."""
    problem = context.problem
    path = context.out / MAP_FILE
    if path.exists():
        return LaunchMap.load(path, problem.scene, problem.bounds)
    points = {k: MAP_POINTS[k] for k in problem.names}
    partial = context.out / f"{path.stem}.partial.npz"
    launch_map = LaunchMap.build(problem.scene, problem.bounds, points, checkpoint=partial)
    launch_map.save(path)
    partial.unlink()
    return launch_map


def _policy(kind: str) -> Factory:
    def make(context: _Context, path: str | None) -> Method:
        from agents.policy_solver import PolicySolver

        if path is None:
            raise ValueError(f"method {kind!r} needs a model: {kind}:PATH/TO/MODEL.zip")
        policy = PolicySolver.load(path, algo=None if kind.startswith("hybrid") else kind)
        simulations, wall = _training_cost(Path(path))
        if not kind.startswith("hybrid"):
            policy.name = f"policy_{kind}"
            return Method(policy.name, policy, simulations, wall)
        derivatives = "exact" if kind == "hybrid_exact" else "fd"
        name = f"{kind}_{policy.name.removeprefix('policy_')}"
        newton = NewtonSolver(
            derivatives, initial=policy.policy_guess, max_simulations=HYBRID_BUDGET, name=name
        )
        return Method(name, newton, simulations, wall)

    return make


def _training_cost(model: Path) -> tuple[int | None, float | None]:
    """Simulations and wall time (s) of a policy's training, from the card beside the model
    (None where the card does not say)."""
    for card in (model.with_suffix(".json"), model.parent / "card.json"):
        if card.exists():
            data = json.loads(card.read_text())
            simulations, wall = data.get("simulations"), data.get("wall_time_s")
            return (
                None if simulations is None else int(simulations),
                None if wall is None else float(wall),
            )
    return None, None


_FACTORIES: dict[str, Factory] = {
    "seed": _plain("seed", SeedEnergySolver),
    "brent": _plain("brent", BrentSolver),
    "secant": _plain("secant", SecantSolver),
    "newton_fd": _plain("newton_fd", lambda: NewtonSolver("fd")),
    "newton_exact": _plain("newton_exact", lambda: NewtonSolver("exact")),
    "slsqp_fd": _plain("slsqp_fd", lambda: AngleChoiceSolver(name="slsqp_fd")),
    "slsqp_exact": _plain(
        "slsqp_exact", lambda: AngleChoiceSolver(derivatives="exact", name="slsqp_exact")
    ),
    "nelder_mead": _plain(
        "nelder_mead",
        lambda: AngleChoiceSolver(
            method="nelder-mead", max_simulations=NELDER_MEAD_BUDGET, name="nelder_mead"
        ),
    ),
    "surrogate": _surrogate,
    "surrogate_newton": _surrogate_newton,
    "ppo": _policy("ppo"),
    "sac": _policy("sac"),
    "td3": _policy("td3"),
    "tqc": _policy("tqc"),
    "hybrid": _policy("hybrid"),
    "hybrid_exact": _policy("hybrid_exact"),
}
METHOD_NAMES = tuple(_FACTORIES)
DEFAULT_METHODS = (
    "seed",
    "brent",
    "secant",
    "newton_fd",
    "newton_exact",
    "slsqp_fd",
    "slsqp_exact",
    "nelder_mead",
    "surrogate",
    "surrogate_newton",
)


def register(kind: str, factory: Callable[[AimProblem, str | None], Method]) -> None:
    """Make ``kind`` (or ``kind:ARG``) a method name: ``factory(problem, arg)`` builds it."""
    _FACTORIES[kind] = lambda context, arg: factory(context.problem, arg)


def make_method(spec: str, problem: AimProblem, out: str | Path) -> Method:
    """The method named ``spec`` (``NAME`` or ``KIND:PATH``); ``out`` holds cached builds."""
    kind, _, arg = spec.partition(":")
    if kind not in _FACTORIES:
        raise ValueError(
            f"unknown method {spec!r}; valid: {sorted(_FACTORIES)} (policies as KIND:PATH)"
        )
    return _FACTORIES[kind](_Context(problem, Path(out)), arg or None)


# ---------------------------------------------------------------------------------- targets
def held_out_targets(problem: AimProblem, n: int, seed: int = HELD_OUT_SEED) -> np.ndarray:
    """(n, 1) downrange targets, or (n, 2) (x, y) with yaw, one per equal slice of the
    reachable interval (m), bearings uniform in the fan (module docstring)."""
    n = check_int_at_least("n", n, 1)
    rng = np.random.default_rng(seed)
    lo, hi = problem.downrange
    distance = lo + (hi - lo) * (np.arange(n) + rng.random(n)) / n
    if not problem.lateral:
        return distance[:, None]
    bearing = rng.uniform(-problem.bearing, problem.bearing, n)
    return np.column_stack([distance * np.cos(bearing), distance * np.sin(bearing)])


# ---------------------------------------------------------------------------------- running
def run(
    problem: AimProblem,
    methods: Sequence[Method],
    targets: np.ndarray,
    out: str | Path,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Solve every target with every method, appending rows to ``out/results.jsonl`` and
    skipping (method, target) pairs already there; returns all rows for these methods and
    targets. Raises ValueError if the file holds other targets under the same indices, and
    :class:`~agents.records.FileInUseError` if another process is writing it.

    ``progress(method, done, total)``, if given, is called before the first solve (``done``
    0) and after every solve, with the counts of this run's solves."""
    path = Path(out) / RESULTS
    with ResultsTable(path, key=("method", "index"), what="comparison") as table:
        for row in table.rows:
            index = row["index"]
            if index < len(targets) and not np.allclose(row["target"], targets[index]):
                raise ValueError(
                    f"{path} holds other targets (index {index}: {row['target']} m, not "
                    f"{targets[index].tolist()} m): use another output directory"
                )
        todo = [
            (method, index)
            for method in methods
            for index in range(len(targets))
            if table.get({"method": method.name, "index": index}) is None
        ]
        for count, (method, index) in enumerate(todo):
            if progress is not None and count == 0:
                progress(method.name, 0, len(todo))
            table.append(_row(method, index, method.solver.solve(problem, targets[index])))
            if progress is not None:
                progress(method.name, count + 1, len(todo))
        done = {table.key_of(row): row for row in table.rows}
    return [done[(m.name, i)] for m in methods for i in range(len(targets))]


def _row(method: Method, index: int, solution: Solution) -> dict[str, Any]:
    row = asdict(solution)
    row.pop("history")
    row.pop("method")
    return {
        "method": method.name,
        "index": index,
        **row,
        "build_simulations": method.build_simulations,
        "build_wall_time": method.build_wall_time,
    }


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results file (none if it does not exist), without writing to it; a last
    line cut short by an interruption is left out."""
    return records.read_rows(path)


# ---------------------------------------------------------------------------------- reporting
@dataclass(frozen=True)
class Summary:
    """One method's line of the table (misses in m, times in s). A target without a miss (no
    action, or a failed check launch) counts as an infinite miss."""

    method: str
    targets: int
    median_miss: float
    p95_miss: float
    hit_rate: float
    within_1mm: float
    unreachable: int
    simulations: float
    wall_time: float
    build_simulations: int | None
    build_wall_time: float | None


def summarise(rows: Iterable[Mapping[str, Any]], hit_radius: float) -> list[Summary]:
    """Per method, in the order first seen."""
    import pandas as pd

    frame = pd.DataFrame.from_records(list(rows))
    if frame.empty:
        return []
    miss = frame["miss"].astype(float).fillna(math.inf)  # no miss: an infinite one
    frame = frame.assign(
        miss=miss,
        hit=miss <= hit_radius,
        within_1mm=miss <= 1e-3,
        unreachable=~frame["reachable"].astype(bool),
    )
    stats = frame.groupby("method", sort=False).agg(
        targets=("miss", "size"),
        median_miss=("miss", "median"),
        p95_miss=("miss", lambda m: m.quantile(0.95, interpolation="higher")),
        hit_rate=("hit", "mean"),
        within_1mm=("within_1mm", "mean"),
        unreachable=("unreachable", "sum"),
        simulations=("simulations", "mean"),
        wall_time=("wall_time", "mean"),
        build_simulations=("build_simulations", lambda b: b.iloc[-1]),
        build_wall_time=("build_wall_time", lambda b: b.iloc[-1]),
    )
    return [
        Summary(
            method=str(method),
            targets=int(s.targets),
            median_miss=float(s.median_miss),
            p95_miss=float(s.p95_miss),
            hit_rate=float(s.hit_rate),
            within_1mm=float(s.within_1mm),
            unreachable=int(s.unreachable),
            simulations=float(s.simulations),
            wall_time=float(s.wall_time),
            build_simulations=_optional(s.build_simulations, int),
            build_wall_time=_optional(s.build_wall_time, float),
        )
        for method, s in stats.iterrows()
    ]


def _optional(value: Any, kind: type) -> Any:
    """``value`` as ``kind``, None for a missing one (None or NaN in a DataFrame)."""
    missing = value is None or (isinstance(value, float) and math.isnan(value))
    return None if missing else kind(value)


def table(summaries: Sequence[Summary], hit_radius: float) -> str:
    """The comparison as a markdown table."""
    import pandas as pd

    columns: dict[str, Callable[[Summary], str]] = {
        "method": lambda s: s.method,
        "targets": lambda s: str(s.targets),
        "median miss (m)": lambda s: f"{s.median_miss:.2e}",
        "p95 miss (m)": lambda s: f"{s.p95_miss:.2e}",
        f"hit rate (<= {hit_radius:.3g} m)": lambda s: f"{s.hit_rate:.3f}",
        "within 1 mm": lambda s: f"{s.within_1mm:.3f}",
        "reported unreachable": lambda s: str(s.unreachable),
        "simulations / target": lambda s: f"{s.simulations:.2f}",
        "wall time / target (s)": lambda s: f"{s.wall_time:.3f}",
        "build or training: simulations": lambda s: _known(s.build_simulations, "d"),
        "build or training: wall time (s)": lambda s: _known(s.build_wall_time, ".1f"),
    }
    cells = [{name: show(s) for name, show in columns.items()} for s in summaries]
    frame = pd.DataFrame(cells, columns=list(columns))
    return frame.to_markdown(index=False, disable_numparse=True) + "\n"


def _known(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def plot(summaries: Sequence[Summary], path: str | Path) -> None:
    """Log-log: median miss (with the 95th percentile as a bar) against simulations per target
    and against wall time per target; the dashed line (in the legend) is 1 mm."""
    with requires_extra("plot"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    figure = Figure(figsize=(12.5, 4.5))
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, 2, sharey=True)
    floor = 1e-9  # a miss of exactly 0 m on a log axis
    for k, summary in enumerate(summaries):
        median = max(summary.median_miss, floor)
        p95 = max(summary.p95_miss, floor)
        if not math.isfinite(median):
            continue
        for ax, cost in zip(axes, (summary.simulations, summary.wall_time), strict=True):
            upper = p95 - median if math.isfinite(p95) else 0.0
            marker = "os^Dv"[k // 10 % 5]  # the colour cycle has 10 colours
            ax.errorbar(
                cost,
                median,
                yerr=[[0.0], [upper]],
                fmt=marker,
                color=f"C{k % 10}",
                capsize=3,
                label=summary.method,
            )
    for ax, label in zip(axes, ("simulations per target", "wall time per target (s)"), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axhline(1e-3, color="grey", linestyle="--", linewidth=0.8, label="1 mm")
        ax.set_xlabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("miss (m): median, bar to the 95th percentile")
    axes[1].legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def report(
    problem: AimProblem,
    methods: Sequence[Method],
    targets: np.ndarray,
    out: str | Path,
    progress: Callable[[str, int, int], None] | None = None,
) -> tuple[list[Summary], str]:
    """Run (resumably), then write ``table.md`` and ``comparison.png`` into ``out``; returns
    the summaries and the table."""
    rows = run(problem, methods, targets, out, progress)
    summaries = summarise(rows, problem.hit_radius)
    text = table(summaries, problem.hit_radius)
    out = Path(out)
    (out / "table.md").write_text(text)
    plot(summaries, out / "comparison.png")
    return summaries, text
