"""Seeds as independent training jobs, their held-out scores, and a report with intervals.

:func:`train_seeds` trains every (algorithm, seed) of a :class:`SeedRuns` plan as one
:func:`agents.training.train` run in its own directory, ``OUT/ALGO/seed_S``, each run one task on
a Dask cluster (a ``LocalCluster`` of ``workers`` processes, or the cluster of a given client:
``catapult train-seeds --scheduler ADDRESS``), through :func:`studies.sweep.dask_results`.
It resumes: a finished run (its final model ``ENV_ID.zip`` and its ``card.json`` present) is
never retrained, an interrupted one continues from its last checkpoint, and a run already
scored is not scored again.

Every finished run's ``best_model.zip`` (its best evaluation on the training's own evaluation
targets) and final model are aimed through :class:`~agents.policy_solver.PolicySolver` at the
comparison's held-out targets (:func:`studies.aiming.held_out_targets`, the targets of
``catapult evaluate``) on the full simulator, whatever fidelity the run trained on, one
simulation per target. The misses go to ``OUT/held_out.csv`` (:data:`MISS_COLUMNS`, a
:class:`~agents.records.ResultsTable` whose spec is the plan's budget, so runs of two budgets never
mix); every run's learning curve to ``OUT/learning_curves.csv`` (:data:`CURVE_COLUMNS`). Both
are small and are what :func:`report` reads, so the report is redrawn without the runs. Runs on
the multi-shot env (``env_id="YCatapultMultiShot-v0"``, or its residual variant
``"YCatapultMultiShotResidual-v0"``, :mod:`agents.residual`) are scored on held-out episodes
instead, into ``OUT/held_out_episodes.jsonl`` (:mod:`studies.multishot_seeds`, which reports
them).

:func:`report` aggregates with ``rliable`` over seeds, lower misses being better: the
interquartile mean and the median of the per-seed median miss with 95 % stratified-bootstrap
intervals, performance profiles (the fraction of (seed, target) pairs with a miss within tau),
and learning curves (IQM across seeds of the evaluation median miss, with its 95 % band) against
env steps and training wall time. :func:`choose_shipped` is the rule that picks the shipped
policy (:data:`SHIPPING_RULE`) and :func:`ship` copies the model it picks to ``agents/policies``
with its card, if it does at least as well as the policy shipped before.
``python -m studies.seeds report|ship ...`` runs both. Units: m, s.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.learning_curves import CURVE_FIELDS, read_curve
from agents.records import ResultsTable, read_frame
from physics.extras import requires_extra
from physics.validation import check_int_at_least
from studies.sweep import dask_results

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

    from agents.training import TrainConfig

__all__ = [
    "CURVES",
    "CURVE_COLUMNS",
    "MISSES",
    "MISS_COLUMNS",
    "MODELS",
    "MULTISHOT_ENV_IDS",
    "model_file",
    "SHIPPING_RULE",
    "SeedOutcome",
    "SeedRuns",
    "SeedsSummary",
    "aggregate",
    "interval_estimates",
    "choose_shipped",
    "is_finished",
    "parse_seeds",
    "report",
    "run_dir",
    "score_model",
    "seed_job",
    "ship",
    "train_seeds",
]

ENV_ID = "YCatapult-v0"
MULTISHOT_ENV_ID = "YCatapultMultiShot-v0"
RESIDUAL_ENV_ID = "YCatapultMultiShotResidual-v0"  # agents.residual's, registered on its import
MULTISHOT_ENV_IDS = (MULTISHOT_ENV_ID, RESIDUAL_ENV_ID)  # scored on held-out episodes
MISSES = "held_out.csv"
CURVES = "learning_curves.csv"
MISS_COLUMNS = ("algo", "seed", "model", "index", "target_m", "miss_m", "simulations")
CURVE_COLUMNS = ("algo", "seed", *CURVE_FIELDS)
MODELS = ("best", "final")  # the scored models of a run: model_file(kind, env_id)
SIMULATOR_KWARGS = ("fidelity", "launch_map_points", "launch_map_file")  # not the full env's
BOOTSTRAP_REPS = 50_000
CURVE_REPS = 2_000  # per point of a learning curve
SHIPPING_RULE = (
    "the algorithm with the lowest interquartile mean over seeds of the per-seed median miss "
    "of best_model.zip on the held-out targets; of its seeds, the median one (sorted by median "
    "miss, the one at index (n - 1) // 2, so the lower of the two middle ones for even n)"
)
REPLACEMENT_RULE = (
    "it replaces the shipped policy only if its median miss on the same held-out targets is at "
    "most the shipped policy's"
)
OPTIMIZER_SUFFIX = ".optimizer.pth"  # SB3's saved optimizer states in a model zip
RESET = (
    "the optimizers' running averages are reset (a shipped model acts: training it further "
    "starts them afresh)"
)


# ---------------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class SeedRuns:
    """Training runs of several algorithms and seeds on one budget.

    Attributes:
        algos: keys of :data:`agents.policy_solver.ALGOS` (hyperparameters from
            ``agents/hyperparams/ALGO.yml``).
        seeds: training seeds (each seeds the algorithm and its env, :class:`TrainConfig`).
        timesteps: env steps of every run (each a simulation of the training fidelity).
        env_id: the env trained on: ``"YCatapult-v0"`` (default), ``"YCatapultMultiShot-v0"``
            or ``"YCatapultMultiShotResidual-v0"`` (:data:`MULTISHOT_ENV_IDS`, whose runs
            :mod:`studies.multishot_seeds` scores).
        env_kwargs: the training env's arguments (e.g. ``{"fidelity": "launch_map"}``); the
            held-out scores are always on the full simulator.
        hyperparams: entries that override every algorithm's YAML ones (rl-zoo3's
            ``--hyperparams``, e.g. ``{"learning_rate": "lin_1e-3"}``).
        eval_freq, n_eval_targets, save_freq: as in :class:`agents.training.TrainConfig`.
        n_held_out: held-out targets per scored model.
    """

    algos: tuple[str, ...]
    seeds: tuple[int, ...]
    timesteps: int
    env_id: str = ENV_ID
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 1000
    n_eval_targets: int = 50
    save_freq: int = 1000
    n_held_out: int = 200

    def __post_init__(self) -> None:
        from agents.policy_solver import check_algo

        if not self.algos or not self.seeds:
            raise ValueError("algos and seeds must each name at least one")
        if self.env_id not in (ENV_ID, *MULTISHOT_ENV_IDS):
            raise ValueError(
                f"env_id must be one of {[ENV_ID, *MULTISHOT_ENV_IDS]}, got {self.env_id!r}"
            )
        object.__setattr__(self, "algos", tuple(check_algo(a) for a in self.algos))
        seeds = tuple(check_int_at_least("seed", s, 0) for s in self.seeds)
        if len(set(seeds)) < len(seeds) or len(set(self.algos)) < len(self.algos):
            raise ValueError(f"repeated algos or seeds: {self.algos}, {seeds}")
        object.__setattr__(self, "seeds", seeds)
        for name in ("timesteps", "eval_freq", "n_eval_targets", "save_freq", "n_held_out"):
            check_int_at_least(name, getattr(self, name), 1)

    def budget(self) -> dict[str, Any]:
        """What every run shares (the held-out table's spec): all but the algos and seeds
        (and no overrides, where there are none: the spec of the tables before them)."""
        left_out = ("algos", "seeds") + (() if self.hyperparams else ("hyperparams",))
        return {k: v for k, v in asdict(self).items() if k not in left_out}

    def config(self, out: Path, algo: str, seed: int) -> TrainConfig:
        """The training run of ``algo`` and ``seed``, resuming its checkpoint if it has one."""
        from agents.training import TrainConfig, last_checkpoint

        run = run_dir(out, algo, seed)
        return TrainConfig(
            algo=algo,
            out=run,
            timesteps=self.timesteps,
            env_id=self.env_id,
            env_kwargs=dict(self.env_kwargs),
            hyperparams=dict(self.hyperparams),
            seed=seed,
            resume=not is_finished(run, self.env_id) and last_checkpoint(run) is not None,
            eval_freq=self.eval_freq,
            n_eval_targets=self.n_eval_targets,
            save_freq=self.save_freq,
            progress_bar=False,
        )


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4"``, ``"0,2,5"`` or ``"0-2,7"`` as seeds (ranges include both ends)."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ValueError(f"seeds must look like 0-4 or 0,2,5, got {text!r}") from None
        if last < first:
            raise ValueError(f"seed range {part!r} runs backwards")
        seeds.extend(range(first, last + 1))
    return tuple(seeds)


def run_dir(out: Path, algo: str, seed: int) -> Path:
    """The run directory of ``algo`` and ``seed`` under ``out``."""
    return Path(out) / algo / f"seed_{seed}"


def model_file(kind: str, env_id: str = ENV_ID) -> str:
    """The file name of a run's ``"best"`` or ``"final"`` model."""
    return "best_model.zip" if kind == "best" else f"{env_id}.zip"


def is_finished(run: Path, env_id: str = ENV_ID) -> bool:
    """The run's final model and card are both there (the card is written last)."""
    return (run / model_file("final", env_id)).is_file() and (run / "card.json").is_file()


def _check_finished(runs: SeedRuns, run: Path, algo: str, seed: int) -> None:
    """A finished run must be the one the plan asks for: it is never retrained."""
    card = json.loads((run / "card.json").read_text())
    asked = {"algo": algo, "seed": seed, "env_id": runs.env_id, "env_kwargs": dict(runs.env_kwargs)}
    found = {k: card.get(k) for k in asked}
    trained_with = card.get("hyperparams", {})
    asked["hyperparams"] = dict(runs.hyperparams)
    found["hyperparams"] = {k: trained_with.get(k) for k in runs.hyperparams}
    short = int(card.get("timesteps", 0)) < runs.timesteps
    if found != asked or short:
        raise ValueError(
            f"{run} holds a finished run of {found} and {card.get('timesteps')} steps, not "
            f"{asked} and {runs.timesteps}: it is never retrained; give another --out"
        )


# ---------------------------------------------------------------------------------- one job
@dataclass
class SeedOutcome:
    """What one job did: ``status`` "trained", "resumed" or "finished before" (not trained),
    the training's steps and wall time (s, from the card), and the held-out rows."""

    algo: str
    seed: int
    status: str
    timesteps: int
    wall_time: float
    rows: list[dict[str, Any]]


def seed_job(config: TrainConfig, n_held_out: int, score: bool) -> SeedOutcome:
    """Train the run of ``config`` unless it is finished (resuming its checkpoint if
    ``config.resume``), then, if ``score``, aim its models at the held-out targets."""
    from agents.training import train

    if is_finished(config.out, config.env_id):
        status = "finished before"
    else:
        status = "resumed" if config.resume else "trained"
        train(config)
    card = json.loads((config.out / "card.json").read_text())
    rows = []
    if score and config.env_id in MULTISHOT_ENV_IDS:
        from studies.multishot_seeds import score_run

        rows = score_run(config.out, config.algo, config.seed, n_held_out)
    elif score:
        for model in MODELS:
            for index, (target, miss, simulations) in enumerate(
                score_model(config.out / model_file(model, config.env_id), n_held_out)
            ):
                rows.append(
                    {
                        "algo": config.algo,
                        "seed": config.seed,
                        "model": model,
                        "index": index,
                        "target_m": target,
                        "miss_m": miss,
                        "simulations": simulations,
                    }
                )
    return SeedOutcome(
        config.algo, config.seed, status, int(card["timesteps"]), float(card["wall_time_s"]), rows
    )


def score_model(path: Path, n_targets: int) -> list[tuple[float, float, int]]:
    """(downrange target, miss, simulations) of the policy ``path`` on each of the
    comparison's ``n_targets`` held-out targets (m), on the full simulator whatever the
    fidelity it trained on; a failed launch is an infinite miss."""
    import gymnasium as gym

    from agents.base import AimProblem
    from agents.policy_solver import PolicySolver, find_card
    from studies.aiming import held_out_targets

    policy = PolicySolver.load(path)
    kwargs = dict(find_card(path).get("env_kwargs", {}))
    for name in SIMULATOR_KWARGS:
        kwargs.pop(name, None)
    problem = AimProblem.from_env(gym.make(ENV_ID, **kwargs))
    out = []
    for target in held_out_targets(problem, n_targets):
        solution = policy.solve(problem, target)
        miss = math.inf if solution.miss is None else float(solution.miss)
        out.append((float(target[0]), miss, int(solution.simulations)))
    return out


# ---------------------------------------------------------------------------------- all jobs
@dataclass(frozen=True)
class SeedsSummary:
    """What :func:`train_seeds` did: the outcome of each job it ran (in the order they
    finished), the jobs skipped (finished and scored before) and the files written."""

    outcomes: list[SeedOutcome]
    skipped: list[tuple[str, int]]
    misses: Path
    curves: Path


def train_seeds(
    runs: SeedRuns,
    out: str | Path,
    *,
    client: Client | None = None,
    workers: int | None = None,
    on_done: Callable[[SeedOutcome], None] | None = None,
) -> SeedsSummary:
    """Train and score every run of ``runs`` under ``out`` (module docstring), the jobs on the
    cluster of ``client`` or on a ``LocalCluster`` of ``workers`` processes (default 1) of one
    thread each. ``on_done(outcome)`` is called as each job finishes. A job that fails raises
    after the others' rows are written; a rerun resumes."""
    out = Path(out)
    if client is not None and workers is not None:
        raise ValueError("workers applies to the local cluster; the scheduler's sets its own")
    n_workers = check_int_at_least("workers", 1 if workers is None else workers, 1)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(algo, seed) for seed in runs.seeds for algo in runs.algos]  # each seed of all first
    for algo, seed in jobs:
        if is_finished(run_dir(out, algo, seed), runs.env_id):
            _check_finished(runs, run_dir(out, algo, seed), algo, seed)
    table = _held_out_table(runs, out)
    outcomes: list[SeedOutcome] = []
    with table:
        todo, skipped = [], []
        for algo, seed in jobs:
            if table.missing(_held_out_keys(runs, algo, seed)):
                todo.append((runs.config(out, algo, seed), runs.n_held_out, True))
            else:
                skipped.append((algo, seed))
        if todo:
            with _client(client, n_workers) as cluster:
                for _, outcome in dask_results(cluster, seed_job, todo):
                    for row in outcome.rows:  # rows a killed rerun wrote stay as they were
                        if table.get(row) is None:
                            table.append(row)
                    outcomes.append(outcome)
                    write_curves(runs, out)  # kept up to date, should the rest be stopped
                    if on_done is not None:
                        on_done(outcome)
    curves = write_curves(runs, out)
    return SeedsSummary(outcomes, skipped, table.path, curves)


def _held_out_table(runs: SeedRuns, out: Path) -> ResultsTable:
    """``OUT/held_out.csv`` (one row per target), or for the multi-shot env
    ``OUT/held_out_episodes.jsonl`` (one per episode, :mod:`studies.multishot_seeds`)."""
    if runs.env_id in MULTISHOT_ENV_IDS:
        from studies.multishot_seeds import EPISODES

        key: tuple[str, ...] = ("method", "episode")
        return ResultsTable(out / EPISODES, key=key, spec=runs.budget(), what="held-out episodes")
    key = ("algo", "seed", "model", "index")
    return ResultsTable(
        out / MISSES, MISS_COLUMNS, key=key, spec=runs.budget(), what="held-out misses"
    )


def _held_out_keys(runs: SeedRuns, algo: str, seed: int) -> list[dict[str, Any]]:
    """The keys of the held-out rows of one run."""
    if runs.env_id in MULTISHOT_ENV_IDS:
        from studies.multishot_seeds import method_name

        return [
            {"method": method_name(algo, seed, m), "episode": i}
            for m in MODELS
            for i in range(runs.n_held_out)
        ]
    return [
        {"algo": algo, "seed": seed, "model": m, "index": i}
        for m in MODELS
        for i in range(runs.n_held_out)
    ]


# Dask's nanny spawns workers with MALLOC_TRIM_THRESHOLD_=65536, which hands freed memory
# back to the OS at once: torch's training steps then fault their buffers in afresh each time
# (docs/inverse.md, "Longer budgets on the launch map", has what it cost).
TRIM_SETTING = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"


class _client:
    """The given client, or a ``LocalCluster`` of ``workers`` processes and its client, closed
    on exit (a context manager). The local workers keep glibc's default memory trimming
    (:data:`TRIM_SETTING`); a cluster given by its scheduler has its own settings."""

    def __init__(self, client: Client | None, workers: int) -> None:
        self.given = client
        self.workers = workers
        self._own: list[Any] = []

    def __enter__(self) -> Client:
        if self.given is not None:
            return self.given
        with requires_extra("cluster"):
            import dask
            from distributed import Client, LocalCluster

        with dask.config.set({TRIM_SETTING: None}):  # unset before the workers are spawned
            cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=":0"
            )
        client = Client(cluster)
        self._own = [client, cluster]
        return client

    def __exit__(self, *exc: object) -> None:
        for thing in self._own:
            thing.close()


def write_curves(runs: SeedRuns, out: Path) -> Path:
    """Every run's ``learning_curve.csv`` rows in one table, ``out/learning_curves.csv``
    (rewritten whole): the runs of ``runs`` and of any earlier plan trained into ``out``
    (every ``ALGO/seed_S`` there), so that plans added to one folder keep each other's curves;
    runs not started yet have no rows."""
    path = out / CURVES
    found = {(p.parent.parent.name, p.parent.name) for p in out.glob("*/seed_*/learning_curve.csv")}
    planned = {(algo, f"seed_{seed}") for algo in runs.algos for seed in runs.seeds}
    with ResultsTable(path, CURVE_COLUMNS, what="learning curves") as table:
        table.retain(lambda row: False)
        for algo, name in sorted(found | planned):
            seed = int(name.removeprefix("seed_"))
            for row in read_curve(run_dir(out, algo, seed) / "learning_curve.csv"):
                table.append({"algo": algo, "seed": seed, **row})
    return path


# ---------------------------------------------------------------------------------- the report
def _misses(frame: pd.DataFrame, model: str) -> dict[str, np.ndarray]:
    """Algorithm -> (seeds, targets) misses of ``model`` (m), seeds in increasing order; only
    the seeds scored on every target."""
    out = {}
    rows = frame[frame["model"] == model]
    for algo, group in rows.groupby("algo", sort=False):
        table = group.pivot(index="seed", columns="index", values="miss_m").sort_index()
        out[str(algo)] = table.dropna().to_numpy(float)
    return out


def _seed_ids(frame: pd.DataFrame, model: str, algo: str) -> list[int]:
    rows = frame[(frame["model"] == model) & (frame["algo"] == algo)]
    table = rows.pivot(index="seed", columns="index", values="miss_m").sort_index().dropna()
    return [int(s) for s in table.index]


def _iqm_and_median(scores: np.ndarray) -> np.ndarray:
    """[interquartile mean, median] over the runs of a (runs, 1) matrix: rliable's IQM, and
    the plain median (rliable's ``aggregate_median`` is the median over tasks of the mean over
    runs, with one task a mean)."""
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores), np.median(scores)])


def interval_estimates(
    scores: Mapping[str, np.ndarray], func: Callable[[np.ndarray], np.ndarray], reps: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``rliable.library.get_interval_estimates`` (95 % percentile intervals of the
    stratified bootstrap over runs, ``scores[k]`` of shape (runs, tasks, ...)), seeded and
    made to work with the current ``arch``: rliable 1.2 builds its bootstrap with arch's
    former ``random_state`` argument, which arch 8 (the first to import with pandas 3) takes
    for data, and draws its resamples from numpy's global generator whatever it is given. So
    its bootstrap is built here without that argument, and the global generator is seeded
    (and restored) around the call: the intervals are the same from run to run."""
    with requires_extra("rl"):
        import arch.bootstrap
        from rliable import library

    class Stratified(library.StratifiedBootstrap):  # rliable's, but for arch's argument
        def __init__(self, *args: np.ndarray, random_state: Any = None, **kwargs: Any) -> None:
            task_bootstrap = kwargs.pop("task_bootstrap", False)
            arch.bootstrap.IIDBootstrap.__init__(self, *args, **kwargs)
            self._args_shape = args[0].shape
            self._num_tasks = self._args_shape[1]
            self._parameters = [self._num_tasks, task_bootstrap]
            self._task_bootstrap = task_bootstrap
            self._strata_indices = self._get_strata_indices()

    original, state = library.StratifiedBootstrap, np.random.get_state()  # noqa: NPY002
    library.StratifiedBootstrap = Stratified
    np.random.seed(0)  # noqa: NPY002  (rliable's resamples come from the global generator)
    try:
        return library.get_interval_estimates(dict(scores), func, reps=reps)
    finally:
        library.StratifiedBootstrap = original
        np.random.set_state(state)  # noqa: NPY002


def aggregate(frame: pd.DataFrame, model: str = "best", reps: int = BOOTSTRAP_REPS) -> dict:
    """Per algorithm, over seeds of the per-seed median miss of ``model`` on the held-out
    targets (m): ``iqm`` and ``median`` with their 95 % stratified-bootstrap intervals
    (``rliable.library.get_interval_estimates``, seeded), ``seeds`` (the per-seed medians),
    ``p95`` (the per-seed 95th percentiles' median) and ``hit_1cm`` (the fraction of all
    (seed, target) pairs within 1 cm)."""
    misses = _misses(frame, model)
    medians = {a: np.median(m, axis=1)[:, None] for a, m in misses.items()}
    points, intervals = interval_estimates(medians, _iqm_and_median, reps)
    return {
        algo: {
            "n_seeds": len(medians[algo]),
            "iqm": float(points[algo][0]),
            "iqm_ci": tuple(float(v) for v in intervals[algo][:, 0]),
            "median": float(points[algo][1]),
            "median_ci": tuple(float(v) for v in intervals[algo][:, 1]),
            "seeds": [float(v) for v in medians[algo][:, 0]],
            "p95": float(np.median(np.percentile(misses[algo], 95, axis=1, method="higher"))),
            "hit_1cm": float(np.mean(misses[algo] <= 0.01)),
        }
        for algo in medians
    }


def choose_shipped(frame: pd.DataFrame, model: str = "best") -> tuple[str, int, float]:
    """(algorithm, seed, its median miss in m) by :data:`SHIPPING_RULE`."""
    from rliable import metrics

    medians = {a: np.median(m, axis=1) for a, m in _misses(frame, model).items()}
    algo = min(medians, key=lambda a: metrics.aggregate_iqm(medians[a][:, None]))
    order = np.argsort(medians[algo], kind="stable")
    pick = int(order[(len(order) - 1) // 2])
    return algo, _seed_ids(frame, model, algo)[pick], float(medians[algo][pick])


def markdown_table(stats: Mapping[str, Mapping[str, Any]], budgets: Mapping[str, str]) -> str:
    """The aggregates of :func:`aggregate` as a markdown table, misses in cm."""

    def cm(value: float) -> str:
        return f"{100.0 * value:.2f}"

    lines = [
        "| algorithm | budget | seeds | IQM of per-seed median miss (cm) [95 % CI] | "
        "median of per-seed median miss (cm) [95 % CI] | per-seed median misses (cm) | "
        "median p95 miss (cm) | targets within 1 cm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for algo, s in stats.items():
        lo, hi = s["iqm_ci"]
        mlo, mhi = s["median_ci"]
        lines.append(
            f"| {algo.upper()} | {budgets.get(algo, '')} | {s['n_seeds']} | {cm(s['iqm'])} "
            f"[{cm(lo)}, {cm(hi)}] | {cm(s['median'])} [{cm(mlo)}, {cm(mhi)}] | "
            f"{', '.join(cm(v) for v in s['seeds'])} | {cm(s['p95'])} | {s['hit_1cm']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def plot_profiles(
    frame: pd.DataFrame, path: Path, model: str = "best", reps: int = CURVE_REPS
) -> Path:
    """Performance profiles: the fraction of (seed, target) pairs whose miss is within tau,
    with 95 % stratified-bootstrap bands (what ``rliable.library.create_performance_profile``
    computes, on minus the miss, so that "score > -tau" is "miss < tau"), tau on a log axis
    (cm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library

    misses = _misses(frame, model)
    taus = np.geomspace(1e-3, 0.3, 60)
    # create_performance_profile's own computation, through interval_estimates
    profiles, bands = interval_estimates(
        {a: -m for a, m in misses.items()},
        lambda scores: library.score_distributions(scores, -taus),
        reps,
    )
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for algo in misses:
        label = f"{algo.upper()} ({len(misses[algo])} seeds)"
        (line,) = ax.plot(100 * taus, profiles[algo], label=label)
        lo, hi = bands[algo]
        ax.fill_between(100 * taus, lo, hi, color=line.get_color(), alpha=0.2)
    ax.set_xscale("log")
    ax.set_xlabel("miss threshold tau (cm)")
    ax.set_ylabel("fraction of targets with miss <= tau")
    ax.set_ylim(0.0, 1.0)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def curve_bands(
    curves: pd.DataFrame, axis: str, points: int = 40, reps: int = CURVE_REPS
) -> dict[str, tuple]:
    """Per algorithm, (x, IQM, lower, upper) of the evaluation median miss across seeds (m)
    against ``axis`` ("timesteps": at the evaluations every run shares; "wall_s": on a grid up
    to the shortest run's wall time, each run's last evaluation before each point), the band
    the 95 % stratified-bootstrap interval (``rliable``)."""
    from rliable import metrics

    out = {}
    for algo, group in curves.groupby("algo", sort=False):
        runs = [g.sort_values("timesteps") for _, g in group.groupby("seed")]
        if axis == "timesteps":
            shared = sorted(set.intersection(*(set(r["timesteps"]) for r in runs)))
            x = np.array(shared, float)
            y = np.array([r.set_index("timesteps").loc[shared, "median_miss"] for r in runs])
        else:
            end = min(float(r["wall_s"].max()) for r in runs)
            start = max(float(r["wall_s"].min()) for r in runs)
            x = np.linspace(start, end, points)
            y = np.array(
                [
                    r["median_miss"].to_numpy()[
                        np.searchsorted(r["wall_s"].to_numpy(), x, side="right") - 1
                    ]
                    for r in runs
                ]
            )
        y = np.where(np.isfinite(y), y, np.nan)
        scores = {algo: y[:, None, :]}  # (seeds, 1 task, points)

        def iqm_per_point(s: np.ndarray) -> np.ndarray:
            return np.array([metrics.aggregate_iqm(s[..., k]) for k in range(s.shape[-1])])

        point, band = interval_estimates(scores, iqm_per_point, reps)
        out[str(algo)] = (x, point[algo], band[algo][0], band[algo][1])
    return out


def plot_curves(
    curves: pd.DataFrame, folder: Path, prefix: str = "seeds", reps: int = CURVE_REPS
) -> list[Path]:
    """``PREFIX_learning_steps.png`` and ``PREFIX_learning_time.png``: :func:`curve_bands`
    (log scale, cm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for axis, name, label in (
        ("timesteps", "steps", "env steps (launches)"),
        ("wall_s", "time", "training wall time (s)"),
    ):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for algo, (x, y, lo, hi) in curve_bands(curves, axis, reps=reps).items():
            (line,) = ax.plot(x, 100 * y, label=f"{algo.upper()} IQM over seeds")
            ax.fill_between(x, 100 * lo, 100 * hi, color=line.get_color(), alpha=0.2)
        ax.set_yscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("median miss on the evaluation targets (cm)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = folder / f"{prefix}_learning_{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def _read_all(paths: Path | Sequence[Path]) -> pd.DataFrame:
    """The rows of one table, or of several (studies of other plans) one after the other."""
    import pandas as pd

    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    return pd.concat([read_frame(p) for p in paths], ignore_index=True)


def report(
    misses: Path | Sequence[Path],
    curves: Path | Sequence[Path],
    out: Path,
    prefix: str = "seeds",
    reps: tuple[int, int] = (BOOTSTRAP_REPS, CURVE_REPS),
) -> str:
    """From the two tables of :func:`train_seeds` (as committed; or the tables of several
    studies, whose algorithms differ, each given as a sequence): the markdown tables of the
    best and the final models (also written to ``out/PREFIX_table.md``), the chosen seed,
    and the figures (of the best models)
    ``PREFIX_profiles.png``, ``PREFIX_learning_steps.png`` and ``PREFIX_learning_time.png``
    in ``out``. ``reps``: bootstrap resamples of the table's intervals and of the figures'
    bands."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frame = _read_all(misses)
    scored = set(zip(frame["algo"], frame["seed"], strict=True))
    curve_frame = _read_all(curves)
    keep = [(a, s) in scored for a, s in zip(curve_frame["algo"], curve_frame["seed"], strict=True)]
    curve_frame = curve_frame[keep]  # the curves of the runs in the table only
    steps = curve_frame.groupby("algo", sort=False)["timesteps"].max()
    budgets = {str(a): f"{int(n)} steps" for a, n in steps.items()}
    text = ""
    for model in MODELS:
        text += f"\n{model_file(model)} of each run:\n\n"
        text += markdown_table(aggregate(frame, model, reps=reps[0]), budgets)
    algo, seed, miss = choose_shipped(frame)
    text += f"\nChosen by the rule: {algo} seed {seed}, median miss {100 * miss:.2f} cm.\n"
    (out / f"{prefix}_table.md").write_text(text)
    plot_profiles(frame, out / f"{prefix}_profiles.png", reps=reps[1])
    plot_curves(curve_frame, out, prefix, reps=reps[1])
    return text


# ---------------------------------------------------------------------------------- shipping
def _fresh_optimizer(saved: bytes) -> bytes:
    """A saved optimizer state (``torch.save`` of ``state_dict()``) with every per-parameter
    entry (Adam's step count and running moments) zeroed: a model that acts never reads them,
    and zeros compress to nothing, so the shipped zip is about half the size."""
    import io

    import torch

    state = torch.load(io.BytesIO(saved), map_location="cpu", weights_only=True)
    for entry in state["state"].values():
        for value in entry.values():
            if torch.is_tensor(value):
                value.zero_()
    out = io.BytesIO()
    torch.save(state, out)
    return out.getvalue()


def copy_model(source: Path, dest: Path) -> None:
    """Copy the SB3 model zip ``source`` to ``dest``, recompressed (SB3 stores its zips
    uncompressed), with its optimizers' running averages reset (:func:`_fresh_optimizer`)."""
    import zipfile

    dest.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(source) as inner, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for item in inner.infolist():
            data = inner.read(item.filename)
            if item.filename.endswith(OPTIMIZER_SUFFIX):
                data = _fresh_optimizer(data)
            out.writestr(item.filename, data, compresslevel=9)


def _miss_figures(misses: np.ndarray) -> dict[str, float]:
    return {
        "median_miss_m": round(float(np.median(misses)), 5),
        "p95_miss_m": round(float(np.percentile(misses, 95, method="higher")), 5),  # as aggregate
        "within_1cm": round(float(np.mean(misses <= 0.01)), 4),
    }


def ship(
    misses: Path | Sequence[Path],
    runs: Sequence[Path],
    dest: Path,
    *,
    command: str,
    current: Path | None,
) -> dict[str, Any]:
    """Copy the ``best_model.zip`` that :func:`choose_shipped` picks by the held-out misses
    ``misses`` (a ``held_out.csv`` of :func:`train_seeds`, or those of several studies) from the
    first of the ``--out`` folders ``runs`` that holds its run, to ``dest``
    (:func:`copy_model`) with its card ``dest.json``, unless the policy ``current`` (the one
    shipped so far, scored now on the same held-out targets; None: no policy yet) misses less
    at the median (:data:`REPLACEMENT_RULE`). The card is the run's, with the rule and what it
    chose, the held-out figures of both and ``command``, the study that produced the runs; its
    ``env_kwargs`` are those of the full simulator the policy acts on (the fidelity it trained
    on is kept as ``trained_env_kwargs``). Returns the card and ``"shipped"`` True, or only
    ``"shipped"`` False and the selection where ``current`` is kept (then nothing is
    written)."""
    from agents.policy_solver import find_card
    from studies.aiming import HELD_OUT_SEED

    frame = _read_all(misses)
    algo, seed, miss = choose_shipped(frame)
    run = next((r for r in (run_dir(Path(o), algo, seed) for o in runs) if is_finished(r)), None)
    if run is None:
        raise ValueError(f"no finished run of {algo} seed {seed} in {[str(o) for o in runs]}")
    card = json.loads((run / "card.json").read_text())
    trained = dict(card.get("env_kwargs", {}))
    acts_on = {k: v for k, v in trained.items() if k not in SIMULATOR_KWARGS}
    rows = frame[(frame["algo"] == algo) & (frame["seed"] == seed) & (frame["model"] == "best")]
    chosen = rows.sort_values("index")["miss_m"].to_numpy(dtype=float)
    selection: dict[str, Any] = {
        "rule": f"{SHIPPING_RULE}; {REPLACEMENT_RULE}",
        "chosen": f"{algo} seed {seed}, best_model.zip",
        "study": command,
        "held_out": {"targets": len(chosen), "seed": HELD_OUT_SEED, **_miss_figures(chosen)},
    }
    if current is not None:
        theirs = find_card(Path(current)).get("env_kwargs", {})
        if {k: v for k, v in theirs.items() if k not in SIMULATOR_KWARGS} != acts_on:
            raise ValueError(f"{current} acts on the env {theirs}, the runs on {acts_on}")
        before = np.array([m for _, m, _ in score_model(Path(current), len(chosen))])
        selection["previous"] = {"policy": Path(current).name, **_miss_figures(before)}
        if miss > float(np.median(before)):
            return {"shipped": False, "selection": selection}
    dest = Path(dest)
    copy_model(run / model_file("best"), dest)
    card["env_kwargs"] = acts_on
    card["trained_env_kwargs"] = trained
    card["model"] = f"best_model.zip of the run: its evaluation with the best mean reward; {RESET}"
    card["selection"] = selection
    dest.with_suffix(".json").write_text(json.dumps(card, indent=2, default=str) + "\n")
    return {"shipped": True, **card}


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.seeds report --misses CSV [CSV ...] --curves CSV [CSV ...] --out DIR
    [--prefix P]``, or
    ``ship --misses CSV [CSV ...] --runs DIR [DIR ...] --dest NAME.zip --command TEXT
    [--current ZIP]``."""
    parser = argparse.ArgumentParser(prog="python -m studies.seeds")
    sub = parser.add_subparsers(dest="action", required=True)
    rep = sub.add_parser("report", help="the table and figures from the two CSV files")
    rep.add_argument(
        "--misses", type=Path, nargs="+", required=True, help="held_out.csv of train-seeds"
    )
    rep.add_argument("--curves", type=Path, nargs="+", required=True, help="learning_curves.csv")
    rep.add_argument("--out", type=Path, required=True, help="folder of the table and figures")
    rep.add_argument("--prefix", default="seeds", help="file name prefix")
    shp = sub.add_parser("ship", help="copy the model the shipping rule picks, with its card")
    shp.add_argument(
        "--misses", type=Path, nargs="+", required=True, help="held_out.csv of train-seeds"
    )
    shp.add_argument("--runs", type=Path, nargs="+", required=True, help="--out of train-seeds")
    shp.add_argument("--dest", type=Path, required=True, help="NAME.zip to write")
    shp.add_argument("--command", required=True, help="the train-seeds commands of the runs")
    shp.add_argument(
        "--current",
        type=Path,
        help="the policy shipped so far, replaced only by a better one (default: "
        "agents.policy_solver.SHIPPED_POLICY)",
    )
    args = parser.parse_args(argv)
    if args.action == "ship":
        from agents.policy_solver import SHIPPED_POLICY

        current = args.current or SHIPPED_POLICY
        card = ship(args.misses, args.runs, args.dest, command=args.command, current=current)
        print(json.dumps({"shipped": card["shipped"], **card["selection"]}, indent=2))
        return 0
    print(report(args.misses, args.curves, args.out, args.prefix), end="")
    return 0


if __name__ == "__main__":
    sys.exit(_main())
