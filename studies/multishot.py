"""The multi-shot comparison: every multi-shot method on one fixed, seeded set of held-out
episodes of ``YCatapultMultiShot-v0``.

Episode ``i`` is the environment reset with ``seed + i`` (:data:`HELD_OUT_SEED` by default):
its target and hidden parameters (band modulus, bird mass, wind) are the environment's draws
from that seed, so every method meets the same episodes, and training, which seeds its
environments with small integers and then draws on, never resets with these seeds.

:func:`run` plays every episode with every method (:func:`agents.multishot.run_episode`) and
appends one JSON line per (method, episode) to ``episodes.jsonl`` in the output directory (an
:class:`~agents.records.ResultsTable`, with the environment's id, arguments and seed as its
spec); a rerun skips what is there, so an interrupted comparison resumes. :func:`shot_frame`
turns the rows into one row per shot, :func:`summarise` into the table: the miss after shot
``k`` for ``k = 1 .. K`` (median and 90th percentile; an episode that hit earlier keeps its
hit's miss, a failed launch counts as an infinite miss), the fraction hit by shot ``k``, the
mean shots to a hit (over the episodes that hit), and the solver's simulations and wall time
per episode.

Methods are named by :data:`METHOD_NAMES` entries, or ``policy:MODEL.zip`` and
``hybrid:MODEL.zip`` for a trained multi-shot policy alone or followed by calibration
(:func:`make_method`); :func:`register` adds a factory under a new
name (it gets the unwrapped environment, e.g. to read its priors, ``env.hidden_bounds()``).
Units: m, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from agents import records
from agents.base import AimProblem
from agents.calibration import CalibratingSolver
from agents.multishot import AdjustFireSolver, HandoverSolver, MultiShotSolver, run_episode
from agents.records import ResultsTable
from physics.validation import check_int_at_least

__all__ = [
    "DEFAULT_METHODS",
    "ENV_ID",
    "HELD_OUT_SEED",
    "by_shot_table",
    "METHOD_NAMES",
    "make_method",
    "read_rows",
    "register",
    "report",
    "run",
    "shot_frame",
    "summarise",
    "table",
    "table_of_csv",
]

ENV_ID = "YCatapultMultiShot-v0"
HELD_OUT_SEED = 20261217
RESULTS = "episodes.jsonl"
SHOTS_CSV = "shots.csv"
HIGH_QUANTILE = 0.9

Factory = Callable[[Any], MultiShotSolver]  # the unwrapped env -> its solver
_FACTORIES: dict[str, Factory] = {
    "adjust_aimpoint": lambda _: AdjustFireSolver("aimpoint"),
    "adjust_broyden": lambda _: AdjustFireSolver("broyden"),
    "calibrate": CalibratingSolver.from_env,
}
METHOD_NAMES = tuple(_FACTORIES)
DEFAULT_METHODS = ("adjust_aimpoint", "adjust_broyden", "calibrate")
POLICY_KINDS = ("policy", "hybrid")  # KIND:MODEL.zip methods


def register(name: str, factory: Factory) -> None:
    """Make ``name`` a method: ``factory(env)`` builds its solver for the unwrapped multi-shot
    env (named ``name`` in the table)."""
    _FACTORIES[name] = factory


def make_method(name: str, env: Any) -> MultiShotSolver:
    """The solver of the method ``name`` for ``env`` (wrapped or not): a :data:`METHOD_NAMES`
    entry (so named in the table), ``policy:MODEL.zip`` (a policy trained on the multi-shot env,
    :class:`~agents.policy_solver.MultiShotPolicySolver`, named ``policy_ALGO``) or
    ``hybrid:MODEL.zip`` (that policy's first shot, then the calibrating solver:
    ``policy_ALGO+calibrate``)."""
    kind, _, path = name.partition(":")
    if path and kind in POLICY_KINDS:
        return _policy_method(kind, path, env.unwrapped)
    if name not in _FACTORIES:
        raise ValueError(
            f"unknown multi-shot method {name!r}; valid: {sorted(_FACTORIES)}, or "
            f"{' or '.join(f'{k}:MODEL.zip' for k in POLICY_KINDS)}"
        )
    solver = _FACTORIES[name](env.unwrapped)
    solver.name = name
    return solver


def _policy_method(kind: str, path: str, env: Any) -> MultiShotSolver:
    """``policy_ALGO`` or ``policy_ALGO+calibrate`` (the names in the table)."""
    from agents.policy_solver import MultiShotPolicySolver

    policy = MultiShotPolicySolver.load(path)
    if kind == "policy":
        return policy
    return HandoverSolver(policy, CalibratingSolver.from_env(env))


# ---------------------------------------------------------------------------------- running
def run(
    env: Any,
    methods: Sequence[MultiShotSolver],
    episodes: int,
    out: str | Path,
    *,
    seed: int = HELD_OUT_SEED,
    spec: Mapping[str, Any] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Play episodes ``0 .. episodes - 1`` (reset seeds ``seed + i``) of the multi-shot ``env``
    with every method, appending rows to ``out/episodes.jsonl`` and skipping those already
    there; returns the rows of these methods and episodes. ``spec`` (plain JSON: e.g. the
    env's id and arguments) is saved with the seed beside the file, and a rerun with another
    is refused (ValueError); :class:`~agents.records.FileInUseError` if another process is
    writing it. ``progress(method, done, total)`` is called before the first episode and
    after each."""
    episodes = check_int_at_least("episodes", episodes, 1)
    problem = AimProblem.from_env(env)
    path = Path(out) / RESULTS
    full_spec = {**dict(spec or {}), "seed": int(seed)}
    with ResultsTable(path, key=("method", "episode"), spec=full_spec, what="comparison") as rows:
        todo = [
            (solver, i)
            for solver in methods
            for i in range(episodes)
            if rows.get({"method": solver.name, "episode": i}) is None
        ]
        for count, (solver, i) in enumerate(todo):
            if progress is not None and count == 0:
                progress(solver.name, 0, len(todo))
            record = run_episode(env, solver, problem, seed=seed + i)
            rows.append(
                {
                    "method": solver.name,
                    "episode": i,
                    "seed": seed + i,
                    "target": list(record.target),
                    "hidden": record.hidden,
                    "shots": [asdict(s) for s in record.shots],
                }
            )
            if progress is not None:
                progress(solver.name, count + 1, len(todo))
        done = {rows.key_of(row): row for row in rows.rows}
    return [done[(m.name, i)] for m in methods for i in range(episodes)]


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of an episodes file (none if it does not exist), without writing to it; a last
    line cut short by an interruption is left out."""
    return records.read_rows(path)


# ---------------------------------------------------------------------------------- reporting
def shot_frame(rows: Iterable[Mapping[str, Any]]) -> Any:
    """One row per shot fired: method, episode, seed, target and hidden parameters, then the
    shot's number, action, landing, miss (NaN for a failed launch), hit, failed, reward, the
    solver's simulations and wall time, and the launch's wall time (a ``pandas.DataFrame``)."""
    import pandas as pd

    records = []
    for row in rows:
        target = list(row["target"]) + [0.0] * (2 - len(row["target"]))
        episode = {
            "method": row["method"],
            "episode": row["episode"],
            "seed": row["seed"],
            "target_x": target[0],
            "target_y": target[1],
            **row["hidden"],
        }
        for shot in row["shots"]:
            landing = shot["landing"] or (math.nan, math.nan)
            records.append(
                {
                    **episode,
                    "shot": shot["shot"],
                    **{f"action_{k}": v for k, v in shot["action"].items()},
                    "landing_x": landing[0],
                    "landing_y": landing[1],
                    "miss": math.nan if shot["miss"] is None else shot["miss"],
                    "hit": shot["hit"],
                    "failed": shot["failed"],
                    "reward": shot["reward"],
                    "simulations": shot["simulations"],
                    "solver_time": shot["solver_time"],
                    "launch_time": shot["launch_time"],
                }
            )
    return pd.DataFrame.from_records(records)


def summarise(shots: Any, max_shots: int) -> tuple[Any, Any]:
    """From :func:`shot_frame`'s rows: per method and shot ``k`` (1 .. ``max_shots``) the
    median and 90th-percentile miss after shot ``k`` and the fraction hit by shot ``k``; and
    per method the episodes, the fraction hit, the mean shots to a hit (over the episodes
    that hit; NaN if none did), the mean simulations of the solver and its mean wall time per
    episode, and the launches' mean wall time per episode. Two DataFrames, in the order the
    methods first appear."""
    order = list(dict.fromkeys(shots["method"]))
    episodes = shots.groupby(["method", "episode"], sort=False).agg(
        hit=("hit", "any"),
        fired=("shot", "max"),
        simulations=("simulations", "sum"),
        solver_time=("solver_time", "sum"),
        launch_time=("launch_time", "sum"),
    )
    episodes["shots_to_hit"] = episodes["fired"].where(episodes["hit"])
    costs = episodes.groupby("method", sort=False).agg(
        episodes=("hit", "size"),
        hit=("hit", "mean"),
        mean_shots_to_hit=("shots_to_hit", "mean"),
        simulations=("simulations", "mean"),
        solver_time=("solver_time", "mean"),
        launch_time=("launch_time", "mean"),
    )
    return by_shot_table(shots, max_shots), costs.reindex(order).reset_index()


def by_shot_table(shots: Any, max_shots: int) -> Any:
    """:func:`summarise`'s first table, from rows with at least the columns ``method``,
    ``episode``, ``shot``, ``miss`` (NaN for a failed launch) and ``hit``."""
    import pandas as pd

    max_shots = check_int_at_least("max_shots", max_shots, 1)
    shots = shots.assign(miss=shots["miss"].fillna(math.inf))
    order = list(dict.fromkeys(shots["method"]))
    per_shot = []
    for k in range(1, max_shots + 1):
        # The episode's last shot up to k: an episode that hit before k keeps that shot.
        upto = shots[shots["shot"] <= k].sort_values("shot").groupby(["method", "episode"]).last()
        stats = upto.groupby("method").agg(
            median_miss=("miss", "median"),
            p90_miss=("miss", lambda m: m.quantile(HIGH_QUANTILE, interpolation="higher")),
            hit_by_shot=("hit", "mean"),
        )
        per_shot.append(stats.assign(shot=k).reset_index())
    by_shot = pd.concat(per_shot, ignore_index=True)
    by_shot["method"] = pd.Categorical(by_shot["method"], order)
    return by_shot.sort_values(["method", "shot"], kind="stable").reset_index(drop=True)


def table(by_shot: Any, costs: Any, hit_radius: float) -> str:
    """The two summaries as markdown tables: the miss and hits shot by shot, then the costs."""
    import pandas as pd

    shot_rows = pd.DataFrame(
        {
            "method": by_shot["method"].astype(str),
            "shot": by_shot["shot"].astype(int).astype(str),
            "median miss (m)": by_shot["median_miss"].map(_metres),
            "p90 miss (m)": by_shot["p90_miss"].map(_metres),
            f"hit by this shot (<= {hit_radius:g} m)": by_shot["hit_by_shot"].map("{:.3f}".format),
        }
    )
    cost_rows = pd.DataFrame(
        {
            "method": costs["method"].astype(str),
            "episodes": costs["episodes"].astype(int).astype(str),
            "hit": costs["hit"].map("{:.3f}".format),
            "mean shots to hit": costs["mean_shots_to_hit"].map(_optional),
            "solver simulations / episode": costs["simulations"].map("{:.2f}".format),
            "solver wall time / episode (s)": costs["solver_time"].map("{:.3f}".format),
            "launches' wall time / episode (s)": costs["launch_time"].map("{:.3f}".format),
        }
    )
    return (
        shot_rows.to_markdown(index=False, disable_numparse=True)
        + "\n\n"
        + cost_rows.to_markdown(index=False, disable_numparse=True)
        + "\n"
    )


def _metres(value: float) -> str:
    return "inf" if math.isinf(value) else f"{value:.3g}"


def _optional(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{value:.2f}"


def report(
    env: Any,
    methods: Sequence[MultiShotSolver],
    episodes: int,
    out: str | Path,
    *,
    seed: int = HELD_OUT_SEED,
    spec: Mapping[str, Any] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> str:
    """Run (resumably, :func:`run`), then write ``table.md`` and ``shots.csv`` (one row per
    shot, :func:`shot_frame`) into ``out``; returns the table."""
    rows = run(env, methods, episodes, out, seed=seed, spec=spec, progress=progress)
    shots = shot_frame(rows)
    unwrapped = env.unwrapped
    text = table(*summarise(shots, unwrapped.max_shots), unwrapped.hit_radius)
    out = Path(out)
    (out / "table.md").write_text(text)
    shots.to_csv(out / SHOTS_CSV, index=False, float_format="%.6g")
    return text


def table_of_csv(path: str | Path, max_shots: int, hit_radius: float) -> str:
    """The table redrawn from a ``shots.csv`` that :func:`report` wrote (e.g. the one in
    ``docs/figures``), without playing an episode: ``max_shots`` and ``hit_radius`` (m) are the
    env's of that run."""
    import pandas as pd

    shots = pd.read_csv(path)
    return table(*summarise(shots, max_shots), hit_radius)
