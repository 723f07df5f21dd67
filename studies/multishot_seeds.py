"""Seeds of the multi-shot policies: their held-out episodes, and a report with intervals.

The runs are those of :func:`studies.seeds.train_seeds` on ``YCatapultMultiShot-v0`` (``catapult
train-seeds --env-id YCatapultMultiShot-v0``) or on its residual variant
(``YCatapultMultiShotResidual-v0``, :mod:`agents.residual`, played with its base solver). Each
finished run's best and final models play the multi-shot comparison's held-out episodes
(:mod:`studies.multishot`: reset seeds ``HELD_OUT_SEED + i``, so the targets, band moduli, bird
masses and winds the classical solvers meet) through
:class:`~agents.policy_solver.MultiShotPolicySolver`, on the full simulator with the run's priors
whatever fidelity it trained on (:func:`score_run`). The rows are the comparison's (method
``ALGO/seed_S/MODEL``) plus ``algo``, ``train_seed`` and ``model``, in
``OUT/held_out_episodes.jsonl``.

:func:`report` aggregates over seeds with ``rliable``: per algorithm, the interquartile mean
and the median over seeds of the per-seed fraction of episodes hit by shot ``k`` and of the
per-seed median miss after shot ``k`` (an episode that hit earlier keeps its hit's miss), with
95 % stratified-bootstrap intervals (:func:`aggregate`); the per-shot curves of both with their
bands beside the classical solvers' (:func:`plot_shots`); performance profiles of the miss
after shot ``k``; and the learning curves (:func:`studies.seeds.plot_curves`; their miss is
that of each evaluation episode's last shot). :func:`choose_shipped` is the shipping rule
(:data:`SHIPPING_RULE`), and :func:`ship` copies the model it picks to ``agents/policies``
with its card. ``python -m studies.multishot_seeds report|ship ...`` runs both. Units: m.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from physics.validation import check_int_at_least
from studies import multishot
from studies.seeds import (
    CURVE_REPS,
    MODELS,
    RESET,
    SIMULATOR_KWARGS,
    interval_estimates,
    model_file,
    plot_curves,
    plot_profiles,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ENV_ID",
    "EPISODES",
    "REPORT_SHOT",
    "SHIPPING_RULE",
    "aggregate",
    "choose_shipped",
    "method_name",
    "per_seed",
    "read_shots",
    "seed_shots",
    "plot_shots",
    "report",
    "score_run",
    "ship",
]

ENV_ID = multishot.ENV_ID
EPISODES = "held_out_episodes.jsonl"
SHOT_COLUMNS = ("algo", "seed", "model", "method", "episode", "shot", "miss", "hit", "failed")
REPORT_SHOT = 3  # the table's shot: the goal is a hit by the third shot
BOOTSTRAP_REPS = 20_000
SHIPPING_RULE = (
    "the algorithm with the highest interquartile mean over seeds of the per-seed fraction of "
    "held-out episodes hit by shot 3 (best_model.zip; ties broken by the lower interquartile "
    "mean of the per-seed median miss after shot 3); of its seeds, the median one (sorted by "
    "hit fraction then median miss, the one at index (n - 1) // 2)"
)


def method_name(algo: str, seed: int, model: str) -> str:
    """The comparison's method name of a scored model: ``ALGO/seed_S/MODEL``."""
    return f"{algo}/seed_{seed}/{model}"


# ---------------------------------------------------------------------------------- scoring
def score_run(run: Path, algo: str, seed: int, n_episodes: int) -> list[dict[str, Any]]:
    """Play the comparison's first ``n_episodes`` held-out episodes with the run's best and
    final models (:mod:`studies.multishot`, resumably, in ``run/held_out``), on the full
    simulator with the run's env arguments otherwise; the rows, tagged with ``algo``,
    ``train_seed`` and ``model``."""
    import gymnasium as gym

    import catapult_env  # noqa: F401  (registers the env ids)
    from agents.policy_solver import MultiShotPolicySolver
    from agents.residual import RESIDUAL_KWARGS

    card = json.loads((run / "card.json").read_text())
    kwargs = {k: v for k, v in card.get("env_kwargs", {}).items() if k not in SIMULATOR_KWARGS}
    # a residual policy plays the multi-shot env's episodes, its base inside the solver
    episode_kwargs = {k: v for k, v in kwargs.items() if k not in RESIDUAL_KWARGS}
    env = gym.make(ENV_ID, **episode_kwargs)
    solvers = [
        MultiShotPolicySolver.load(
            run / model_file(model, card["env_id"]), name=method_name(algo, seed, model)
        )
        for model in MODELS
    ]
    spec = {"env_id": ENV_ID, "env_kwargs": episode_kwargs}
    rows = multishot.run(env, solvers, n_episodes, run / "held_out", spec=spec)
    tags = {s.name: model for s, model in zip(solvers, MODELS, strict=True)}
    return [{**r, "algo": algo, "train_seed": seed, "model": tags[r["method"]]} for r in rows]


# ---------------------------------------------------------------------------------- aggregates
def seed_shots(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """The held-out rows (:func:`score_run`'s) as one row per shot (:data:`SHOT_COLUMNS`:
    algorithm, training seed, model, method, episode, shot number, miss in m (NaN for a failed
    launch), hit, failed): what the report needs, small enough for the repository."""
    import pandas as pd

    return pd.DataFrame.from_records(
        [
            {
                "algo": r["algo"],
                "seed": int(r["train_seed"]),
                "model": r["model"],
                "method": r["method"],
                "episode": int(r["episode"]),
                "shot": int(shot["shot"]),
                "miss": math.nan if shot["miss"] is None else float(shot["miss"]),
                "hit": bool(shot["hit"]),
                "failed": bool(shot["failed"]),
            }
            for r in rows
            for shot in r["shots"]
        ],
        columns=list(SHOT_COLUMNS),
    )


def read_shots(path: Path) -> pd.DataFrame:
    """The shots of a held-out episodes file (``.jsonl``) or of the CSV :func:`report` writes
    from one (``.csv``, ``.csv.gz``)."""
    import pandas as pd

    from agents.records import read_rows

    path = Path(path)
    if path.suffix == ".jsonl":
        return seed_shots(read_rows(path))
    return pd.read_csv(path)


def per_seed(shots: pd.DataFrame, max_shots: int, model: str = "best") -> dict:
    """Per algorithm, ``(seeds, hit, miss)``: the training seeds in increasing order and, of
    shape (seeds, max_shots), each seed's fraction of episodes hit by shot ``k`` and median
    miss after shot ``k`` (m; a failed launch is an infinite miss), ``k = 1 .. max_shots``,
    from :func:`seed_shots`' rows. Only the seeds that played as many episodes as the
    algorithm's most."""
    max_shots = check_int_at_least("max_shots", max_shots, 1)
    chosen = shots[shots["model"] == model]
    if chosen.empty:
        return {}
    by_shot = multishot.by_shot_table(chosen, max_shots)
    episodes = chosen.groupby("method")["episode"].nunique()
    out = {}
    for algo, group in chosen.groupby("algo", sort=False):
        methods = group.groupby("seed")["method"].first().sort_index()
        full = max(episodes[m] for m in methods)
        seeds = [int(s) for s, m in methods.items() if episodes[m] == full]
        hit = np.empty((len(seeds), max_shots))
        miss = np.empty((len(seeds), max_shots))
        for i, seed in enumerate(seeds):
            table = by_shot[by_shot["method"] == methods[seed]].sort_values("shot")
            hit[i] = table["hit_by_shot"].to_numpy(float)
            miss[i] = table["median_miss"].to_numpy(float)
        out[str(algo)] = (seeds, hit, miss)
    return out


def _iqm_and_median(scores: np.ndarray) -> np.ndarray:
    """[IQM, median] over the runs (axis 0) of each column of a (runs, columns) matrix, the
    IQM rliable's (``scipy.stats.trim_mean`` at 25 %)."""
    from rliable import metrics

    columns = scores.reshape(scores.shape[0], -1)
    iqm = [metrics.aggregate_iqm(columns[:, [j]]) for j in range(columns.shape[1])]
    return np.concatenate([iqm, np.median(columns, axis=0)])


def aggregate(
    shots: pd.DataFrame,
    max_shots: int,
    model: str = "best",
    reps: int = BOOTSTRAP_REPS,
) -> dict[str, dict[str, Any]]:
    """Per algorithm, over seeds, for every shot ``k``: ``hit_iqm``, ``hit_median``,
    ``miss_iqm`` and ``miss_median`` (arrays over ``k``), each with its 95 %
    stratified-bootstrap interval (``*_ci``, shape (2, max_shots);
    :func:`studies.seeds.interval_estimates`, seeded), and the per-seed values (``seeds``,
    ``hit``, ``miss``: :func:`per_seed`)."""
    scores = per_seed(shots, max_shots, model)
    stacked = {a: np.concatenate([h, m], axis=1)[:, None, :] for a, (_, h, m) in scores.items()}
    points, intervals = interval_estimates(stacked, _iqm_and_median, reps)
    out = {}
    for algo, (seeds, hit, miss) in scores.items():
        k = max_shots
        p, ci = points[algo], intervals[algo]  # [hit IQM, miss IQM, hit median, miss median]
        out[algo] = {
            "seeds": seeds,
            "hit": hit,
            "miss": miss,
            "hit_iqm": p[:k],
            "miss_iqm": p[k : 2 * k],
            "hit_median": p[2 * k : 3 * k],
            "miss_median": p[3 * k :],
            "hit_iqm_ci": ci[:, :k],
            "miss_iqm_ci": ci[:, k : 2 * k],
            "hit_median_ci": ci[:, 2 * k : 3 * k],
            "miss_median_ci": ci[:, 3 * k :],
        }
    return out


def choose_shipped(
    shots: pd.DataFrame, max_shots: int, model: str = "best"
) -> tuple[str, int, float, float]:
    """(algorithm, seed, its hit fraction by shot 3, its median miss after shot 3 in m) by
    :data:`SHIPPING_RULE`."""
    from rliable import metrics

    k = REPORT_SHOT - 1
    scores = per_seed(shots, max_shots, model)

    def rank(algo: str) -> tuple[float, float]:
        _, hit, miss = scores[algo]
        return (-metrics.aggregate_iqm(hit[:, [k]]), metrics.aggregate_iqm(miss[:, [k]]))

    algo = min(scores, key=rank)
    seeds, hit, miss = scores[algo]
    order = sorted(range(len(seeds)), key=lambda i: (-hit[i, k], miss[i, k]))
    pick = order[(len(order) - 1) // 2]
    return algo, seeds[pick], float(hit[pick, k]), float(miss[pick, k])


def markdown_table(stats: Mapping[str, Mapping[str, Any]], budgets: Mapping[str, str]) -> str:
    """:func:`aggregate`'s figures at shot 3 (and the last shot) as a markdown table."""
    k = REPORT_SHOT - 1

    def cm(value: float) -> str:
        return "inf" if math.isinf(value) else f"{100.0 * value:.1f}"

    def frac(value: float) -> str:
        return f"{value:.3f}"

    lines = [
        "| algorithm | budget | seeds | hit by shot 3: IQM [95 % CI] | median [95 % CI] | "
        "per-seed | median miss after shot 3 (cm): IQM [95 % CI] | per-seed (cm) | "
        "hit by the last shot: IQM |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for algo, s in stats.items():
        lines.append(
            f"| {algo.upper()} | {budgets.get(algo, '')} | {len(s['seeds'])} | "
            f"{frac(s['hit_iqm'][k])} [{frac(s['hit_iqm_ci'][0, k])}, "
            f"{frac(s['hit_iqm_ci'][1, k])}] | {frac(s['hit_median'][k])} "
            f"[{frac(s['hit_median_ci'][0, k])}, {frac(s['hit_median_ci'][1, k])}] | "
            f"{', '.join(frac(v) for v in s['hit'][:, k])} | {cm(s['miss_iqm'][k])} "
            f"[{cm(s['miss_iqm_ci'][0, k])}, {cm(s['miss_iqm_ci'][1, k])}] | "
            f"{', '.join(cm(v) for v in s['miss'][:, k])} | {frac(s['hit_iqm'][-1])} |"
        )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- figures
def plot_shots(
    stats: Mapping[str, Mapping[str, Any]],
    path: Path,
    classical: pd.DataFrame | None = None,
    hit_radius: float | None = None,
) -> Path:
    """Two panels against the shot number: the fraction hit by shot ``k`` and the median miss
    after shot ``k`` (cm, log), the policies' IQM over seeds with its 95 % band, and the
    classical solvers' lines (``classical``: :func:`studies.multishot.summarise`'s per-shot
    table of the same episodes) dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for algo, s in stats.items():
        shots = np.arange(1, len(s["hit_iqm"]) + 1)
        label = f"{algo.upper()} ({len(s['seeds'])} seeds, IQM)"
        (line,) = left.plot(shots, s["hit_iqm"], marker="o", label=label)
        left.fill_between(shots, *s["hit_iqm_ci"], color=line.get_color(), alpha=0.2)
        right.plot(shots, 100 * s["miss_iqm"], marker="o", color=line.get_color(), label=label)
        right.fill_between(shots, *(100 * s["miss_iqm_ci"]), color=line.get_color(), alpha=0.2)
    if classical is not None:
        for method, group in classical.groupby("method", sort=False, observed=True):
            group = group.sort_values("shot")
            left.plot(group["shot"], group["hit_by_shot"], ls="--", marker=".", label=method)
            right.plot(group["shot"], 100 * group["median_miss"], ls="--", marker=".", label=method)
    radius = "" if hit_radius is None else f" (within {hit_radius:g} m)"
    left.set_ylabel(f"fraction of episodes hit by shot k{radius}")
    left.set_ylim(0.0, 1.0)
    right.set_ylabel("median miss after shot k (cm)")
    right.set_yscale("log")
    for ax in (left, right):
        ax.set_xlabel("shot k")
        ax.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _profile_frame(shots: pd.DataFrame) -> pd.DataFrame:
    """The miss after shot 3 of every (algo, seed, model, episode), in the columns of the
    one-shot held-out table, for :func:`studies.seeds.plot_profiles`."""
    shots = shots.assign(miss=shots["miss"].fillna(math.inf))
    upto = shots[shots["shot"] <= REPORT_SHOT].sort_values("shot")
    last = upto.groupby(["algo", "seed", "model", "episode"], sort=False).last().reset_index()
    return last.rename(columns={"episode": "index", "miss": "miss_m"})


# ---------------------------------------------------------------------------------- report
def report(
    episodes: Path,
    curves: Path,
    out: Path,
    *,
    max_shots: int,
    hit_radius: float,
    classical: Path | None = None,
    prefix: str = "multishot_seeds",
    reps: tuple[int, int] = (BOOTSTRAP_REPS, CURVE_REPS),
) -> str:
    """From the tables of :func:`studies.seeds.train_seeds` on the multi-shot env (the
    held-out episodes, or the shots CSV this writes from them, and ``learning_curves.csv``)
    and optionally the classical solvers' ``shots.csv`` of the same episodes: the markdown
    tables of the best and final models (also ``out/PREFIX_table.md``), the chosen seed, and
    the figures ``PREFIX_shots.png``, ``PREFIX_profiles.png`` (miss after shot 3),
    ``PREFIX_learning_steps.png`` and ``PREFIX_learning_time.png`` in ``out``; from an episodes
    file, also ``out/PREFIX_shots.csv.gz`` (:func:`seed_shots`), which it redraws them from.
    ``max_shots`` and ``hit_radius`` (m) are the env's of the runs."""
    import pandas as pd

    from agents.records import read_frame

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shots = read_shots(episodes)
    if Path(episodes).suffix == ".jsonl":
        shots.to_csv(out / f"{prefix}_shots.csv.gz", index=False, float_format="%.6g")
    curve_frame = read_frame(curves)
    steps = curve_frame.groupby("algo", sort=False)["timesteps"].max()
    budgets = {str(a): f"{int(n)} shots" for a, n in steps.items()}
    text = ""
    stats = {}
    for model in MODELS:
        stats[model] = aggregate(shots, max_shots, model, reps=reps[0])
        label = model_file(model) if model == "best" else "The final model"
        text += f"\n{label} of each run:\n\n"
        text += markdown_table(stats[model], budgets)
    algo, seed, hit, miss = choose_shipped(shots, max_shots)
    text += (
        f"\nChosen by the rule: {algo} seed {seed}, hit by shot 3 on {hit:.3f} of the "
        f"episodes, median miss after shot 3 {100 * miss:.1f} cm.\n"
    )
    (out / f"{prefix}_table.md").write_text(text)
    by_shot = None
    if classical is not None:
        by_shot = multishot.by_shot_table(pd.read_csv(classical), max_shots)
    plot_shots(stats["best"], out / f"{prefix}_shots.png", by_shot, hit_radius)
    plot_profiles(_profile_frame(shots), out / f"{prefix}_profiles.png", reps=reps[1])
    plot_curves(curve_frame, out, prefix, reps=reps[1])
    return text


# ---------------------------------------------------------------------------------- shipping
def ship(
    runs: Path, dest: Path, *, max_shots: int, hit_radius: float, command: str
) -> dict[str, Any]:
    """Copy the model :func:`choose_shipped` picks among the runs under ``runs`` (their
    ``held_out_episodes.jsonl``) to ``dest`` (``NAME.zip``, recompressed: SB3 stores its
    zips uncompressed) with its card ``NAME.json``: the run's card, the rule and what it chose,
    the model's held-out figures by shot and ``command``, the study that produced the runs.
    Returns the card."""
    from studies.seeds import copy_model, run_dir

    shots = read_shots(Path(runs) / EPISODES)
    algo, seed, hit, miss = choose_shipped(shots, max_shots)
    run = run_dir(Path(runs), algo, seed)
    source = run / model_file("best", ENV_ID)
    dest = Path(dest)
    copy_model(source, dest)
    chosen = shots[shots["method"] == method_name(algo, seed, "best")]
    by_shot = multishot.by_shot_table(chosen, max_shots)
    card = json.loads((run / "card.json").read_text())
    card["model"] = f"best_model.zip of the run: its evaluation with the best mean reward; {RESET}"
    card["selection"] = {
        "rule": SHIPPING_RULE,
        "chosen": f"{algo} seed {seed}, best_model.zip",
        "study": command,
    }
    card["held_out"] = {
        "episodes": int(chosen["episode"].nunique()),
        "seed": multishot.HELD_OUT_SEED,
        "hit_radius_m": hit_radius,
        "by_shot": [
            {
                "shot": int(r.shot),
                "median_miss_m": round(float(r.median_miss), 4),
                "p90_miss_m": round(float(r.p90_miss), 4),
                "hit_by_shot": round(float(r.hit_by_shot), 4),
            }
            for r in by_shot.itertuples()
        ],
        "hit_by_shot_3": hit,
        "median_miss_after_shot_3_m": round(miss, 4),
    }
    dest.with_suffix(".json").write_text(json.dumps(card, indent=2, default=str) + "\n")
    return card


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.multishot_seeds report --episodes JSONL --curves CSV --out DIR
    [--classical shots.csv] [--max-shots K] [--hit-radius M] [--prefix P]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m studies.multishot_seeds")
    sub = parser.add_subparsers(dest="action", required=True)
    rep = sub.add_parser("report", help="the tables and figures from the runs' files")
    rep.add_argument(
        "--episodes",
        type=Path,
        required=True,
        help=f"{EPISODES} of train-seeds, or the PREFIX_shots.csv.gz a report wrote from it",
    )
    rep.add_argument("--curves", type=Path, required=True, help="learning_curves.csv")
    rep.add_argument("--out", type=Path, required=True, help="folder of the tables and figures")
    rep.add_argument(
        "--classical", type=Path, help="shots.csv of catapult evaluate --task multishot"
    )
    rep.add_argument("--prefix", default="multishot_seeds", help="file name prefix")
    shp = sub.add_parser("ship", help="copy the model the shipping rule picks, with its card")
    shp.add_argument("--runs", type=Path, required=True, help="the --out of train-seeds")
    shp.add_argument("--dest", type=Path, required=True, help="NAME.zip to write")
    shp.add_argument("--command", required=True, help="the train-seeds command of the runs")
    for parsed in (rep, shp):
        parsed.add_argument("--max-shots", type=int, default=5, help="the env's max_shots")
        parsed.add_argument("--hit-radius", type=float, default=0.1, help="the env's hit_radius")
    args = parser.parse_args(argv)
    if args.action == "ship":
        card = ship(
            args.runs,
            args.dest,
            max_shots=args.max_shots,
            hit_radius=args.hit_radius,
            command=args.command,
        )
        print(json.dumps(card["selection"], indent=2))
        return 0
    text = report(
        args.episodes,
        args.curves,
        args.out,
        max_shots=args.max_shots,
        hit_radius=args.hit_radius,
        classical=args.classical,
        prefix=args.prefix,
    )
    print(text, end="")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(_main())
