"""Seeds as independent jobs (studies/seeds.py): two tiny training runs on a Dask
``LocalCluster`` (SAC trained, TQC resumed from the checkpoint of an interrupted run), scored
on the held-out targets of the comparison on the full simulator, the rule that a finished run is
never retrained, and the report's aggregates against their definitions on made-up misses.

Training runs on the launch-map fidelity of a coarse Y catapult, as in tests/test_rl.py.
"""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from builders import COARSE, made_up_curves
from scipy import stats

import catapult_env  # noqa: F401  (registers the env ids)
from agents.base import AimProblem
from agents.policy_solver import PolicySolver
from agents.records import read_frame
from agents.training import TrainConfig, last_checkpoint, train
from studies.aiming import held_out_targets
from studies.seeds import (
    MISSES,
    SeedRuns,
    aggregate,
    choose_shipped,
    parse_seeds,
    report,
    run_dir,
    ship,
    train_seeds,
)

pytest.importorskip("distributed")
pytest.importorskip("rliable")

FAST = {"overrides": COARSE, "fidelity": "launch_map", "launch_map_points": 5}
TINY = {"timesteps": 300, "eval_freq": 100, "n_eval_targets": 4, "save_freq": 100}
DECAYING = {"learning_rate": "lin_1e-3"}  # a schedule: rl-zoo3 reads the string


def test_seeds_train_on_a_local_cluster_resume_and_are_never_retrained(tmp_path):
    from distributed import Client, LocalCluster

    runs = SeedRuns(("sac", "tqc"), (0,), env_kwargs=FAST, hyperparams=DECAYING, n_held_out=6,
                    **TINY)  # fmt: skip
    # An interrupted TQC run: checkpoints up to 200 steps, no final model or card yet.
    tqc = run_dir(tmp_path, "tqc", 0)
    train(TrainConfig(**{**_config_args(runs, "tqc"), "out": tqc, "timesteps": 200}))
    for name in ("YCatapult-v0.zip", "card.json"):
        (tqc / name).unlink()
    assert last_checkpoint(tqc).name == "rl_model_200_steps.zip"

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster:
        with Client(cluster) as client:
            summary = train_seeds(runs, tmp_path, client=client)
    status = {(o.algo, o.seed): o.status for o in summary.outcomes}
    assert status == {("sac", 0): "trained", ("tqc", 0): "resumed"}
    for algo in ("sac", "tqc"):
        card = json.loads((run_dir(tmp_path, algo, 0) / "card.json").read_text())
        assert card["timesteps"] == 300 and card["algo"] == algo and card["env_kwargs"] == FAST
        assert card["hyperparams"]["learning_rate"] == "lin_1e-3"
    curves = read_frame(summary.curves)
    assert sorted(curves[curves.algo == "tqc"].timesteps) == [100, 200, 300]

    # The scores: each model aimed at the comparison's held-out targets on the full simulator.
    misses = read_frame(tmp_path / MISSES)
    assert len(misses) == 2 * 2 * 6 and set(misses.model) == {"best", "final"}
    problem = AimProblem.from_env(gym.make("YCatapult-v0", overrides=COARSE))
    targets = held_out_targets(problem, 6)[:, 0]
    sac = misses[(misses.algo == "sac") & (misses.model == "final")].sort_values("index")
    assert sac.target_m.to_numpy() == pytest.approx(targets)
    policy = PolicySolver.load(run_dir(tmp_path, "sac", 0) / "YCatapult-v0.zip")
    assert sac.miss_m.iloc[2] == pytest.approx(policy.solve(problem, targets[2:3]).miss, abs=1e-9)
    assert (sac.simulations == 1).all()

    # Finished and scored: skipped. Scores lost: rescored, never retrained.
    models = sorted(tmp_path.rglob("*.zip"))
    stamps = {p: p.stat().st_mtime_ns for p in models}
    again = train_seeds(runs, tmp_path, workers=1)
    assert again.outcomes == [] and sorted(again.skipped) == [("sac", 0), ("tqc", 0)]
    (tmp_path / MISSES).unlink()
    rescored = train_seeds(runs, tmp_path, workers=2)
    assert {o.status for o in rescored.outcomes} == {"finished before"}
    assert sorted(tmp_path.rglob("*.zip")) == models
    assert {p: p.stat().st_mtime_ns for p in models} == stamps
    redone = read_frame(tmp_path / MISSES).sort_values(["algo", "model", "index"])
    before = misses.sort_values(["algo", "model", "index"])
    assert redone.miss_m.to_numpy() == pytest.approx(before.miss_m.to_numpy(), rel=1e-12)

    # Shipping: the rule's pick with its card, acting on the full simulator; an equal policy
    # is replaced, a better one kept.
    algo, seed, _ = choose_shipped(read_frame(tmp_path / MISSES))  # ties: the file's order
    best = run_dir(tmp_path, algo, seed) / "best_model.zip"
    dest = tmp_path / "policies" / f"ycatapult_{algo}.zip"
    card = ship(tmp_path / MISSES, [tmp_path], dest, command="train-seeds ...", current=best)
    assert card["shipped"] and (card["algo"], card["seed"]) == (algo, seed)
    assert card["env_kwargs"] == {"overrides": COARSE} and card["trained_env_kwargs"] == FAST
    assert (
        card["selection"]["held_out"]["median_miss_m"]
        == card["selection"]["previous"]["median_miss_m"]
    )
    shipped, original = PolicySolver.load(dest), PolicySolver.load(best)
    for target in targets:
        assert shipped.policy_guess(target) == original.policy_guess(target)
    worse = tmp_path / "worse.csv"
    misses.assign(miss_m=misses.miss_m + 1.0).to_csv(worse, index=False)  # the same pick
    dest.unlink()
    kept = ship(worse, [tmp_path], dest, command="train-seeds ...", current=best)
    assert not kept["shipped"] and not dest.exists()

    # A finished run of another budget, or other hyperparameters, is refused, not retrained.
    longer = SeedRuns(("sac",), (0,), env_kwargs=FAST, hyperparams=DECAYING,
                      **{**TINY, "timesteps": 400})  # fmt: skip
    constant = SeedRuns(("sac",), (0,), env_kwargs=FAST, hyperparams={"learning_rate": 1e-3},
                        **TINY)  # fmt: skip
    for other in (longer, constant):
        with pytest.raises(ValueError, match="never retrained"):
            train_seeds(other, tmp_path, workers=1)


def _config_args(runs: SeedRuns, algo: str) -> dict:
    return {
        "algo": algo,
        "env_kwargs": runs.env_kwargs,
        "hyperparams": runs.hyperparams,
        "seed": 0,
        "eval_freq": runs.eval_freq,
        "n_eval_targets": runs.n_eval_targets,
        "save_freq": runs.save_freq,
        "progress_bar": False,
    }


def test_plans_and_seed_lists_are_checked():
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("0-2,7") == (0, 1, 2, 7)
    for bad in ("a-b", "4-0"):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)
    with pytest.raises(ValueError, match="algo must be one of"):
        SeedRuns(("dqn",), (0,), timesteps=10)
    with pytest.raises(ValueError, match="repeated"):
        SeedRuns(("sac",), (1, 1), timesteps=10)
    with pytest.raises(ValueError, match="timesteps"):
        SeedRuns(("sac",), (0,), timesteps=0)
    with pytest.raises(ValueError, match="env_id must be"):
        SeedRuns(("sac",), (0,), timesteps=10, env_id="CartPole-v1")


def _made_up(per_seed: dict[str, list[float]], n_targets: int = 9) -> pd.DataFrame:
    """Held-out rows whose per-seed median misses are ``per_seed`` (m): each seed's misses are
    its median times factors whose median is 1."""
    factors = np.geomspace(0.2, 5.0, n_targets)
    rows = []
    for algo, medians in per_seed.items():
        for seed, median in enumerate(medians):
            for index, factor in enumerate(factors):
                rows.append(
                    {
                        "algo": algo,
                        "seed": seed,
                        "model": "best",
                        "index": index,
                        "target_m": 1.0 + index,
                        "miss_m": median * factor,
                        "simulations": 1,
                    }
                )
    return pd.DataFrame(rows)


def test_aggregates_are_the_interquartile_mean_and_median_over_seeds_with_intervals():
    per_seed = {"sac": [0.03, 0.01, 0.02, 0.05, 0.012], "td3": [0.04, 0.02, 0.06, 0.03, 0.08]}
    result = aggregate(_made_up(per_seed), reps=500)
    for algo, medians in per_seed.items():
        s = result[algo]
        assert s["seeds"] == pytest.approx(medians)
        assert s["iqm"] == pytest.approx(stats.trim_mean(medians, 0.25))
        assert s["median"] == pytest.approx(np.median(medians))
        for key in ("iqm", "median"):
            lo, hi = s[f"{key}_ci"]
            assert min(medians) <= lo <= s[key] <= hi <= max(medians)
        assert s["hit_1cm"] == pytest.approx(
            np.mean(np.outer(medians, np.geomspace(0.2, 5.0, 9)) <= 0.01)
        )
    # The rule: the algorithm of lower IQM (SAC), its median seed (0.02 m, seed 2).
    assert choose_shipped(_made_up(per_seed)) == ("sac", 2, pytest.approx(0.02))
    # Four seeds: the lower of the two middle ones.
    assert choose_shipped(_made_up({"sac": [0.04, 0.01, 0.03, 0.02]}))[1] == 3


def test_report_writes_the_table_and_figures_from_the_csv_files(tmp_path):
    frame = _made_up({"sac": [0.03, 0.01, 0.02], "td3": [0.04, 0.02, 0.06]})
    frame.to_csv(tmp_path / "misses.csv", index=False)
    curves = made_up_curves({"sac": 3, "td3": 3}, (100, 200, 300))
    curves.to_csv(tmp_path / "curves.csv", index=False)
    text = report(
        tmp_path / "misses.csv", tmp_path / "curves.csv", tmp_path / "out", reps=(500, 100)
    )
    assert "| SAC | 300 steps | 3 | 2.00 [" in text and "sac seed 2" in text
    for name in ("table.md", "profiles.png", "learning_steps.png", "learning_time.png"):
        assert (tmp_path / "out" / f"seeds_{name}").stat().st_size > 0
    assert math.isfinite(aggregate(frame, reps=100)["td3"]["iqm"])
    # Two studies, one algorithm each: the same report from their tables together.
    parts = {}
    for algo in ("sac", "td3"):
        parts[algo] = (tmp_path / f"misses_{algo}.csv", tmp_path / f"curves_{algo}.csv")
        frame[frame.algo == algo].to_csv(parts[algo][0], index=False)
        curves[curves.algo == algo].to_csv(parts[algo][1], index=False)
    together = report(
        [m for m, _ in parts.values()], [c for _, c in parts.values()], tmp_path / "two",
        reps=(500, 100),
    )  # fmt: skip
    assert together == text


def test_cli_refuses_bad_plans_before_training(tmp_path, capsys):
    from catapult_cli.main import main as cli

    out = str(tmp_path / "runs")
    for argv, message in (
        (["--algos", "dqn", "-n", "10"], "algo must be one of"),
        (["--algos", "sac", "--seeds", "3-1", "-n", "10"], "backwards"),
    ):
        with pytest.raises(SystemExit) as stop:
            cli(["train-seeds", *argv, "--out", out])
        assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_curves_of_an_earlier_plan_in_the_same_folder_are_kept(tmp_path):
    from agents.learning_curves import append_row, curve_row
    from studies.seeds import write_curves

    for algo, seed in (("sac", 0), ("sac", 1), ("tqc", 0)):
        for step in (100, 200):
            row = curve_row(step, 1.0 * step, [0.01 * step, 0.02], 0.1)
            append_row(run_dir(tmp_path, algo, seed) / "learning_curve.csv", row)
    later = SeedRuns(("tqc", "ppo"), (0,), timesteps=200)  # sac's runs are an earlier plan's
    curves = read_frame(write_curves(later, tmp_path))
    runs = sorted(set(zip(curves.algo, curves.seed, strict=True)))
    assert runs == [("sac", 0), ("sac", 1), ("tqc", 0)] and len(curves) == 6
