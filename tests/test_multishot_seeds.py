"""Seeds of the multi-shot policies (studies/multishot_seeds.py): two tiny runs trained and
scored on a Dask ``LocalCluster`` on the multi-shot comparison's held-out episodes, the rule that
a finished run is never retrained, and the report's aggregates against their definitions on
made-up episodes.
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from builders import COARSE, made_up_curves
from scipy import stats

import catapult_env  # noqa: F401  (registers the env ids)
from agents.multishot import run_episode
from agents.policy_solver import MultiShotPolicySolver, PolicySolver
from agents.records import read_frame, read_rows
from studies.multishot import HELD_OUT_SEED
from studies.multishot_seeds import (
    EPISODES,
    aggregate,
    choose_shipped,
    method_name,
    per_seed,
    report,
    seed_shots,
    ship,
)
from studies.seeds import SeedRuns, run_dir, train_seeds

pytest.importorskip("distributed")
pytest.importorskip("rliable")

ENV_ID = "YCatapultMultiShot-v0"
KWARGS = {"overrides": COARSE, "target_range": [2.0, 8.0], "max_shots": 3, "fidelity": "coarse"}


def test_multishot_seeds_train_on_a_local_cluster_and_play_the_held_out_episodes(tmp_path):
    import gymnasium as gym

    runs = SeedRuns(
        ("td3", "ppo_lstm"),
        (0,),
        timesteps=40,
        env_id=ENV_ID,
        env_kwargs=KWARGS,
        eval_freq=40,
        n_eval_targets=2,
        save_freq=40,
        n_held_out=3,
    )
    summary = train_seeds(runs, tmp_path, workers=2)
    assert {(o.algo, o.status) for o in summary.outcomes} == {
        ("td3", "trained"),
        ("ppo_lstm", "trained"),
    }
    assert summary.misses == tmp_path / EPISODES
    rows = read_rows(tmp_path / EPISODES)
    assert len(rows) == 2 * 2 * 3  # algorithms, models, episodes
    assert sorted(read_frame(summary.curves).algo.unique()) == ["ppo_lstm", "td3"]

    # A row is the comparison's episode: reset seed HELD_OUT_SEED + i, on the full simulator.
    final = method_name("td3", 0, "final")
    row = next(r for r in rows if r["method"] == final and r["episode"] == 2)
    assert row["seed"] == HELD_OUT_SEED + 2 and row["algo"] == "td3" and row["model"] == "final"
    full = {k: v for k, v in KWARGS.items() if k != "fidelity"}
    env = gym.make(ENV_ID, **full)
    solver = MultiShotPolicySolver.load(run_dir(tmp_path, "td3", 0) / f"{ENV_ID}.zip")
    again = run_episode(env, solver, seed=HELD_OUT_SEED + 2)
    assert [s["miss"] for s in row["shots"]] == pytest.approx([s.miss for s in again.shots])
    assert row["hidden"] == pytest.approx(again.hidden)

    # Shipped by the rule: recompressed, with its card, loadable by both policy solvers.
    card = ship(tmp_path, tmp_path / "ship" / "ms.zip", max_shots=3, hit_radius=0.1, command="c")
    algo, seed = card["algo"], card["seed"]
    assert card["selection"]["chosen"] == f"{algo} seed {seed}, best_model.zip"
    assert [r["shot"] for r in card["held_out"]["by_shot"]] == [1, 2, 3]
    with zipfile.ZipFile(tmp_path / "ship" / "ms.zip") as packed:
        assert {i.compress_type for i in packed.infolist()} == {zipfile.ZIP_DEFLATED}
    shipped = MultiShotPolicySolver.load(tmp_path / "ship" / "ms.zip")
    replay = run_episode(env, shipped, seed=HELD_OUT_SEED + 1)
    kept = next(
        r for r in rows if r["method"] == method_name(algo, seed, "best") and r["episode"] == 1
    )
    assert [s.miss for s in replay.shots] == pytest.approx([s["miss"] for s in kept["shots"]])
    assert PolicySolver.load(tmp_path / "ship" / "ms.zip").name == f"policy_{algo}"

    # Finished and scored: skipped, never retrained.
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*.zip")}
    assert train_seeds(runs, tmp_path, workers=1).skipped == [("td3", 0), ("ppo_lstm", 0)]
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*.zip")} == stamps


def _made_up(hits: dict[str, list[list[int]]], max_shots: int = 4) -> list[dict]:
    """Episodes of every (algo, seed): episode i of a seed hits at shot ``hits[algo][seed][i]``
    (0: never), missing by 1 m before and 5 cm at its hit."""
    rows = []
    for algo, per_seed_hits in hits.items():
        for seed, episodes in enumerate(per_seed_hits):
            for i, hit_at in enumerate(episodes):
                fired = hit_at or max_shots
                shots = [
                    {
                        "shot": k,
                        "action": {"pull": 0.1},
                        "landing": [1.0, 0.0],
                        "miss": 0.05 if k == hit_at else 1.0 + 0.1 * seed,
                        "hit": k == hit_at,
                        "failed": False,
                        "reward": -1.0,
                        "simulations": 0,
                        "solver_time": 0.0,
                        "launch_time": 0.01,
                    }
                    for k in range(1, fired + 1)
                ]
                rows.append(
                    {
                        "method": method_name(algo, seed, "best"),
                        "episode": i,
                        "seed": 100 + i,
                        "target": [2.0, 0.0],
                        "hidden": {"bird_mass": 0.02},
                        "shots": shots,
                        "algo": algo,
                        "train_seed": seed,
                        "model": "best",
                    }
                )
    return rows


HITS = {
    # per seed, the shot each of 4 episodes hits at (0: never)
    "sac": [[1, 2, 3, 0], [1, 1, 2, 4], [2, 2, 2, 2], [0, 0, 3, 1], [1, 4, 4, 3]],
    "td3": [[0, 0, 0, 1], [2, 0, 0, 0], [1, 1, 0, 0]],
}


def test_aggregates_are_the_iqm_and_median_over_seeds_of_hits_and_misses_by_shot():
    shots = seed_shots(_made_up(HITS))
    result = aggregate(shots, max_shots=4, reps=300)
    for algo, seeds in HITS.items():
        s = result[algo]
        for k in range(1, 5):
            fractions = [np.mean([0 < h <= k for h in episodes]) for episodes in seeds]
            assert s["hit"][:, k - 1] == pytest.approx(fractions)
            assert s["hit_iqm"][k - 1] == pytest.approx(stats.trim_mean(fractions, 0.25))
            assert s["hit_median"][k - 1] == pytest.approx(np.median(fractions))
            lo, hi = s["hit_iqm_ci"][:, k - 1]
            assert min(fractions) <= lo <= s["hit_iqm"][k - 1] <= hi <= max(fractions)
            misses = [
                np.median([0.05 if 0 < h <= k else 1.0 + 0.1 * seed for h in episodes])
                for seed, episodes in enumerate(seeds)
            ]
            assert s["miss"][:, k - 1] == pytest.approx(misses)
            assert s["miss_iqm"][k - 1] == pytest.approx(stats.trim_mean(misses, 0.25))
    # The rule: SAC (more hits by shot 3). Its seeds sorted by hit fraction by shot 3, then by
    # median miss after it: seed 2 (1.0), seeds 0 and 1 (0.75, both 5 cm: in seed order), seeds
    # 3 and 4 (0.5); the median of the five is the third, seed 1.
    assert choose_shipped(shots, max_shots=4) == ("sac", 1, 0.75, pytest.approx(0.05))
    assert per_seed(shots, 4, model="final") == {}


def test_report_writes_the_tables_and_figures(tmp_path):
    import json

    rows = _made_up(HITS)
    rows += [{**r, "model": "final", "method": r["method"].replace("best", "final")} for r in rows]
    path = tmp_path / "episodes.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    curves = made_up_curves({a: len(s) for a, s in HITS.items()}, (100, 200))
    curves.to_csv(tmp_path / "curves.csv", index=False)
    curves_csv, out = tmp_path / "curves.csv", tmp_path / "out"
    text = report(path, curves_csv, out, max_shots=4, hit_radius=0.1, reps=(200, 50))
    assert "| SAC | 200 shots | 5 |" in text and "Chosen by the rule: sac seed 1" in text
    for name in ("table.md", "shots.png", "profiles.png", "learning_steps.png", "shots.csv.gz"):
        assert (out / f"multishot_seeds_{name}").stat().st_size > 0
    # Redrawn from the compact shots it wrote: the same tables.
    again = report(
        out / "multishot_seeds_shots.csv.gz", curves_csv, tmp_path / "again", max_shots=4,
        hit_radius=0.1, reps=(200, 50),
    )  # fmt: skip
    assert again == text
