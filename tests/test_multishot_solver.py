"""The multi-shot solvers (agents.multishot) and their comparison (studies.multishot): the
adjust-fire baseline on a few episodes of ``YCatapultMultiShot-v0``, the count of its
simulations against the launches actually made, its handling of a failed shot, and the
resumable comparison through ``catapult evaluate --task multishot``.

The env runs the realistic preset on coarse meshes (about 25 ms a launch), with the default
priors and a given target interval inside the reach of all of them.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from builders import COARSE

import catapult_env  # noqa: F401  (registers the ids)
import physics.scenes.sensitivity as sensitivity
from agents.base import AimProblem
from agents.multishot import AdjustFireSolver, Shot, ShotHistory, run_episode
from catapult_cli.main import main
from catapult_env.multishot import YCatapultMultiShotEnv
from studies import multishot

KWARGS = {"overrides": COARSE, "target_range": (1.0, 10.0)}
EPISODES = 6


@pytest.fixture(scope="module")
def env():
    return YCatapultMultiShotEnv(**KWARGS)


@pytest.fixture(scope="module")
def problem(env):
    return AimProblem.from_env(env)


def carried_misses(record) -> list[float]:
    """The miss after each shot 1..K; an episode that hit keeps its hit's miss."""
    misses = [math.inf if s.miss is None else s.miss for s in record.shots]
    return misses + [misses[-1]] * (5 - len(misses))


@pytest.mark.parametrize("adjustment", ["aimpoint", "broyden"])
def test_adjusting_fire_improves_the_miss_from_the_first_to_the_third_shot(
    env, problem, adjustment
):
    solver = AdjustFireSolver(adjustment)
    improved = 0
    for seed in range(EPISODES):
        record = run_episode(env, solver, problem, seed=seed)
        misses = carried_misses(record)
        assert record.shots[0].simulations >= 1 and not record.shots[0].failed
        improved += misses[2] < misses[0] or record.shots[0].hit
    assert improved >= EPISODES - 1


def test_broyden_hits_within_the_hit_radius_by_the_fourth_shot(env, problem):
    solver = AdjustFireSolver("broyden")
    hits = 0
    for seed in range(EPISODES):
        record = run_episode(env, solver, problem, seed=seed)
        hits += any(shot.hit for shot in record.shots[:4])
    assert hits >= EPISODES - 1


def test_every_simulation_of_the_solver_is_charged(env, monkeypatch):
    problem = AimProblem.from_env(env)
    made = {"launch": 0, "jacobian": 0}
    launch, jacobian = problem.scene.launch, sensitivity.launch_jacobian

    def counted_launch(**action):
        made["launch"] += 1
        return launch(**action)

    def counted_jacobian(*args, **kwargs):
        made["jacobian"] += 1
        return jacobian(*args, **kwargs)

    monkeypatch.setattr(problem.scene, "launch", counted_launch)
    monkeypatch.setattr(sensitivity, "launch_jacobian", counted_jacobian)
    for adjustment in ("aimpoint", "broyden"):
        made.update(launch=0, jacobian=0)
        record = run_episode(env, AdjustFireSolver(adjustment), problem, seed=1)
        assert record.simulations == made["launch"] + made["jacobian"] > 0
    assert all(s.simulations == 0 for s in record.shots[2:])  # Broyden: none after the second


def test_a_failed_shot_sends_the_next_halfway_back_to_the_last_landing(problem):
    solver = AdjustFireSolver("broyden")
    solver.begin(problem, (6.0, 0.0))
    good = {"pull": 0.1, "angle": 0.7, "yaw": 0.0}
    failed = {"pull": 0.2, "angle": 0.7, "yaw": 0.1}
    history = ShotHistory(np.array([6.0, 0.0]), (Shot(good, (5.0, 0.1)), Shot(failed, None)))
    assert solver.next_shot(history) == pytest.approx({"pull": 0.15, "angle": 0.7, "yaw": 0.05})
    assert solver.simulations == 0


def test_unknown_adjustment_and_method_are_value_errors():
    with pytest.raises(ValueError, match="adjustment must be one of"):
        AdjustFireSolver("bracket")
    with pytest.raises(ValueError, match="unknown multi-shot method"):
        multishot.make_method("oracle", None)


def test_evaluate_multishot_writes_the_table_and_resumes(tmp_path, capsys, monkeypatch):
    argv = [
        "evaluate",
        "--task",
        "multishot",
        "--out",
        str(tmp_path),
        "--episodes",
        "3",
        "--methods",
        "adjust_broyden",
        "--env-kwargs",
        f"overrides={json.dumps(COARSE)}",
        "target_range=[1.0, 10.0]",
        "--no-progress",
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| adjust_broyden |" in out and "mean shots to hit" in out
    rows = multishot.read_rows(tmp_path / "episodes.jsonl")
    assert [r["episode"] for r in rows] == [0, 1, 2]
    assert [r["seed"] for r in rows] == [multishot.HELD_OUT_SEED + i for i in range(3)]

    shots = multishot.shot_frame(rows)
    by_shot, costs = multishot.summarise(shots, max_shots=5)
    first = [r["shots"][0]["miss"] for r in rows]
    assert by_shot.loc[0, "median_miss"] == pytest.approx(float(np.median(first)))
    hit = [any(s["hit"] for s in r["shots"]) for r in rows]
    assert by_shot.iloc[-1]["hit_by_shot"] == pytest.approx(np.mean(hit))
    assert costs.loc[0, "simulations"] == pytest.approx(
        np.mean([sum(s["simulations"] for s in r["shots"]) for r in rows])
    )
    assert (tmp_path / "shots.csv").read_text().count("\n") == len(shots) + 1
    redrawn = multishot.table_of_csv(tmp_path / "shots.csv", max_shots=5, hit_radius=0.1)
    assert redrawn == (tmp_path / "table.md").read_text()

    def no_episode(*args, **kwargs):
        raise AssertionError("an episode already recorded was played again")

    monkeypatch.setattr(multishot, "run_episode", no_episode)
    assert main(argv) == 0
    other = [a.replace("10.0]", "9.0]") for a in argv]
    with pytest.raises(SystemExit) as refused:  # another env's arguments: not mixed in
        main(other)
    assert refused.value.code == 2
    assert "belongs to another comparison" in capsys.readouterr().err
