"""Inverse solvers (agents/classical.py, agents/preferred_hit.py) and the comparison harness
(studies/aiming.py, ``catapult evaluate``).

Every returned action is launched again here, outside the solver, and must land where the
solver says (its reported miss) and, for the iterative solvers, within their tolerance. The Y
catapult runs the realistic preset on coarse meshes (about 20 ms a launch)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from builders import COARSE

from agents.base import AimProblem, Found, InverseSolver, Launcher, miss_distance
from agents.classical import (
    DEFAULT_TOLERANCE,
    BrentSolver,
    NewtonSolver,
    SecantSolver,
    SeedEnergySolver,
    seed_energy_pull,
)
from agents.preferred_hit import AngleChoiceSolver, Preference, SurrogateSolver
from catapult_cli.main import main
from physics.launch_map import LaunchMap
from physics.scenes.reach import Reach
from physics.scenes.ycatapult import PRESETS, YCatapult
from studies.aiming import (
    Method,
    held_out_targets,
    make_method,
    read_rows,
    register,
    run,
    summarise,
    table,
)

SEED_ANGLE = math.radians(45.0)
ANGLE_MAX = math.radians(60.0)
BOUNDS = {"pull": (0.03, 0.3), "angle": (0.0, ANGLE_MAX)}
YAW_BOUNDS = {**BOUNDS, "yaw": (-math.radians(10.0), math.radians(10.0))}


@pytest.fixture(scope="module")
def scene() -> YCatapult:
    return YCatapult(PRESETS["realistic"].with_values(**COARSE))


@pytest.fixture(scope="module")
def problem(scene) -> AimProblem:
    return AimProblem(scene, BOUNDS, reach=Reach((0.2, 23.0)), hit_radius=0.45)


@pytest.fixture(scope="module")
def yaw_problem(scene) -> AimProblem:
    return AimProblem(scene, YAW_BOUNDS, Reach((0.2, 23.0), math.radians(9.0)), 0.45)


@pytest.fixture(scope="module")
def launch_map(scene) -> LaunchMap:
    return LaunchMap.build(scene, BOUNDS, {"pull": 12, "angle": 8})


def relaunch_miss(problem: AimProblem, action: dict, target) -> float:
    """Miss of an action launched afresh (m)."""
    result = problem.scene.launch(**action)
    assert result.status == "ok", result.message
    return miss_distance(np.array([result.range, result.lateral]), problem.check_target(target))


def check_solution(problem, solution, target, tolerance: float | None) -> None:
    assert solution.reachable and solution.action is not None, solution.message
    miss = relaunch_miss(problem, solution.action, target)
    assert miss == pytest.approx(solution.miss, abs=1e-12)
    for name, (lo, hi) in problem.bounds.items():
        assert lo <= solution.action[name] <= hi
    if tolerance is not None:
        assert solution.converged, solution.message
        assert miss <= tolerance


# ---------------------------------------------------------------------------------- solvers
@pytest.mark.parametrize("target", [0.8, 9.0, 21.0])
def test_fixed_angle_root_finders_hit_within_tolerance_in_few_simulations(problem, target):
    for solver, budget in ((BrentSolver(), 12), (SecantSolver(), 8), (NewtonSolver("fd"), 10)):
        solution = solver.solve(problem, [target])
        check_solution(problem, solution, [target], DEFAULT_TOLERANCE)
        assert solution.simulations <= budget, (solver.name, solution.simulations)
        assert solution.action["angle"] == pytest.approx(math.radians(43.0))
        assert [h["simulations"] for h in solution.history] == list(
            range(1, solution.simulations + 1)
        )


def test_newton_with_forward_sensitivities_needs_fewer_simulations(problem):
    fd = NewtonSolver("fd").solve(problem, [15.0])
    exact = NewtonSolver("exact").solve(problem, [15.0])
    check_solution(problem, exact, [15.0], DEFAULT_TOLERANCE)
    assert exact.simulations <= 5 and exact.simulations < fd.simulations


def test_launcher_jacobian_matches_central_differences_column_by_column():
    # Tight Newton tolerances make the launch smooth enough to difference
    # (physics/scenes/sensitivity).
    tight = PRESETS["realistic"].with_values(**COARSE, newton_rtol=1e-11, newton_xtol=1e-13)
    problem = AimProblem(YCatapult(tight), YAW_BOUNDS, Reach((0.2, 23.0), math.radians(9.0)), 0.45)
    action = {"pull": 0.2, "angle": 0.6, "yaw": 0.1}
    landing, jac = Launcher(problem).jacobian(action)
    launcher = Launcher(problem)
    np.testing.assert_allclose(landing, launcher.landing(action), rtol=1e-12)
    step = 1e-5
    for j, name in enumerate(problem.names):
        ahead = launcher.landing({**action, name: action[name] + step})
        behind = launcher.landing({**action, name: action[name] - step})
        np.testing.assert_allclose(jac[:, j], (ahead - behind) / (2 * step), rtol=1e-5, atol=1e-5)


def test_a_launch_without_a_derivative_keeps_its_landing(problem, monkeypatch):
    import physics.scenes.sensitivity as sensitivity
    from physics.launch import NotDifferentiableError

    action = {"pull": 0.2, "angle": 0.6}
    completed = problem.scene.launch(**action)

    def kinked(scene, pull, angle, yaw):
        raise NotDifferentiableError("the separation force touches zero", completed)

    monkeypatch.setattr(sensitivity, "launch_jacobian", kinked)
    launcher = Launcher(problem)
    assert launcher.jacobian(action) is None
    assert launcher.landing(action) == pytest.approx([completed.range, completed.lateral])
    assert launcher.simulations == 1 and not launcher.failures


def test_sensitivities_raise_a_typed_error_where_the_release_has_no_derivative(scene, monkeypatch):
    import physics.scenes.sensitivity as sensitivity
    from physics.errors import SolverError
    from physics.launch import NotDifferentiableError

    def kinked(*args):
        raise SolverError("the separation force touches zero without crossing it")

    monkeypatch.setattr(sensitivity, "release_sensitivity", kinked)
    with pytest.raises(NotDifferentiableError, match="no derivative") as info:
        sensitivity.launch_jacobian(scene, 0.2, 0.6)
    assert info.value.result.status == "ok" and info.value.result.range > 0.0


def test_seed_energy_method_is_checked_and_stays_approximate(problem):
    solution = SeedEnergySolver().solve(problem, [12.0])
    check_solution(problem, solution, [12.0], None)
    assert solution.simulations == 1
    # All of the stored energy to the bird, no drag: it lands short, but not far off.
    assert 0.01 < solution.miss < 3.0
    assert solution.action["angle"] == pytest.approx(math.radians(45.0))
    assert "angle: 45 deg" in repr(solution) and " m, " in repr(solution)  # units shown


def test_seed_energy_method_reports_targets_behind_or_aside_as_unreachable(problem, yaw_problem):
    # Its projectile flies forwards: a target behind the catapult has no pull (the method
    # used to aim at the distance and land 2.33 m on the other side of the base).
    cases = ((problem, [-2.33]), (yaw_problem, [-2.0, 0.5]), (yaw_problem, [3.0, 3.0]))
    for where, target in cases:
        solution = SeedEnergySolver().solve(where, target)
        assert not solution.reachable and not solution.converged, solution.message
        assert solution.action is None and solution.simulations == 0


def test_hybrid_refines_an_initial_guess_within_its_budget(problem, launch_map):
    exact = SurrogateSolver(launch_map).guess([10.0], problem)
    off = {**exact, "pull": 0.97 * exact["pull"]}  # a rough guess, as from a policy
    guess_miss = relaunch_miss(problem, off, [10.0])
    hybrid = NewtonSolver("fd", initial=lambda target: off, max_simulations=3, name="hybrid")
    solution = hybrid.solve(problem, [10.0])
    check_solution(problem, solution, [10.0], None)
    assert solution.simulations == 3 and solution.method == "hybrid"
    assert solution.action["angle"] == off["angle"]  # the guess's angle is kept
    assert solution.miss < 0.05 * guess_miss  # one Newton step (quadratic: 0.6 m -> 1 cm)


def test_newton_aims_lateral_targets_with_the_yaw(yaw_problem):
    target = [12.0, 1.2]
    solution = NewtonSolver("fd").solve(yaw_problem, target)
    check_solution(yaw_problem, solution, target, DEFAULT_TOLERANCE)
    assert solution.simulations <= 10
    with pytest.raises(ValueError, match="downrange targets only"):
        BrentSolver().solve(yaw_problem, target)


def test_least_pull_shot_needs_no_more_pull_than_fixed_angle_shots(problem):
    target = [6.0]
    least = AngleChoiceSolver().solve(problem, target)
    check_solution(problem, least, target, DEFAULT_TOLERANCE)
    for angle in (math.radians(25.0), math.radians(43.0), math.radians(55.0)):
        other = NewtonSolver("fd", angle=angle).solve(problem, target)
        assert other.converged
        assert least.action["pull"] <= other.action["pull"] + 1e-6


def test_preferred_angle_and_nelder_mead_baseline(problem):
    target = [8.0]
    preferred = AngleChoiceSolver(Preference("preferred_angle", math.radians(30.0)))
    solution = preferred.solve(problem, target)
    check_solution(problem, solution, target, DEFAULT_TOLERANCE)
    assert solution.action["angle"] == pytest.approx(math.radians(30.0), abs=1e-4)
    baseline = AngleChoiceSolver(method="nelder-mead", max_simulations=40).solve(problem, target)
    check_solution(problem, baseline, target, None)
    assert baseline.simulations <= 40 and baseline.miss < 0.05


def test_surrogate_inverts_the_map_with_one_simulation(problem, launch_map, scene):
    solver = SurrogateSolver(launch_map)
    assert solver.build_simulations == 96
    for target in ([0.5], [7.0], [22.0]):
        solution = solver.solve(problem, target)
        check_solution(problem, solution, target, None)
        assert solution.simulations == 1
        assert solution.miss < 0.02  # the 12 x 8 map's interpolation error
    other = AimProblem(YCatapult(PRESETS["realistic"]), BOUNDS, Reach((0.2, 23.0)), 0.45)
    with pytest.raises(ValueError, match="other parameters"):
        solver.solve(other, [7.0])


@pytest.mark.parametrize("target", [40.0, 0.05])
def test_unreachable_targets_are_reported_not_missed(problem, launch_map, target):
    solvers = [
        SeedEnergySolver(),
        BrentSolver(),
        SecantSolver(max_simulations=15),
        NewtonSolver("fd", max_simulations=15),
        AngleChoiceSolver(max_simulations=25),
        SurrogateSolver(launch_map),
    ]
    for solver in solvers:
        solution = solver.solve(problem, [target])
        if target > 1.0 or not isinstance(solver, SeedEnergySolver):
            assert not solution.reachable, (solver.name, solution.message)
            assert not solution.converged
        assert solution.simulations <= 26


def test_bad_arguments_raise_value_errors(problem):
    with pytest.raises(ValueError, match="derivatives"):
        NewtonSolver("central")
    with pytest.raises(ValueError, match="method"):
        AngleChoiceSolver(method="cma")
    with pytest.raises(ValueError, match="preferred_angle"):
        Preference("preferred_angle")
    with pytest.raises(ValueError, match="angle"):
        BrentSolver(angle=math.radians(70.0)).solve(problem, [5.0])
    with pytest.raises(ValueError, match="target"):
        NewtonSolver().solve(problem, [5.0, 1.0])


# ---------------------------------------------------------------------------------- harness
def test_held_out_targets_are_stratified_and_seeded(problem, yaw_problem):
    targets = held_out_targets(problem, 50)
    lo, hi = problem.downrange
    slices = np.floor((targets[:, 0] - lo) / (hi - lo) * 50)
    np.testing.assert_array_equal(slices, np.arange(50))
    np.testing.assert_array_equal(targets, held_out_targets(problem, 50))
    assert not np.allclose(targets, held_out_targets(problem, 50, seed=1))
    lateral = held_out_targets(yaw_problem, 20)
    bearings = np.arctan2(lateral[:, 1], lateral[:, 0])
    assert lateral.shape == (20, 2) and np.all(np.abs(bearings) <= yaw_problem.bearing)


class _Counting(InverseSolver):
    """A stand-in policy: a fixed guess per target, counting its solves."""

    name = "dummy"

    def __init__(self) -> None:
        self.solves = 0

    def _solve(self, problem, target, launcher) -> Found:
        self.solves += 1
        return Found({"pull": 0.1 + 0.005 * target[0], "angle": 0.75}, converged=True)


def test_run_resumes_and_policies_plug_in_by_name(problem, tmp_path):
    dummy = _Counting()
    register("dummy", lambda p, arg: Method(f"dummy_{arg}", dummy, 1000, 60.0))
    policy = make_method("dummy:model.zip", problem, tmp_path)
    hybrid = Method("hybrid", NewtonSolver("fd", initial=lambda t: {"pull": 0.12, "angle": 0.7}))
    targets = held_out_targets(problem, 3)
    rows = run(problem, [policy, hybrid], targets, tmp_path)
    assert dummy.solves == 3 and len(rows) == 6
    again = run(problem, [policy, hybrid], targets, tmp_path)
    assert dummy.solves == 3 and again == rows
    summaries = summarise(rows, problem.hit_radius)
    assert [s.method for s in summaries] == ["dummy_model.zip", "hybrid"]
    assert summaries[0].build_simulations == 1000 and summaries[0].simulations == 1.0
    assert summaries[1].median_miss <= DEFAULT_TOLERANCE and summaries[1].hit_rate == 1.0
    assert re.search(r"\| hybrid +\| 3 +\|", table(summaries, problem.hit_radius))
    with pytest.raises(ValueError, match="other targets"):
        run(problem, [policy], targets + 1.0, tmp_path)
    with pytest.raises(ValueError, match="unknown method"):
        make_method("cmaes", problem, tmp_path)


def test_a_row_cut_short_is_recomputed_once_and_the_file_stays_readable(problem, tmp_path):
    dummy = _Counting()
    policy = Method("dummy", dummy)
    targets = held_out_targets(problem, 3)
    run(problem, [policy], targets, tmp_path)
    results = tmp_path / "results.jsonl"
    data = results.read_bytes()
    results.write_bytes(data[: len(data) - 25])  # the last row cut short by an interruption
    rows = run(problem, [policy], targets, tmp_path)
    assert dummy.solves == 4 and len(rows) == 3
    lines = results.read_text().splitlines()
    assert len(lines) == 3 and [json.loads(line)["index"] for line in lines] == [0, 1, 2]
    assert run(problem, [policy], targets, tmp_path) == rows and dummy.solves == 4


def test_a_second_writer_is_refused_naming_the_first(problem, tmp_path):
    import os

    from agents.records import FileInUseError, RecordFile

    methods, targets = [Method("dummy", _Counting())], held_out_targets(problem, 2)
    with RecordFile(tmp_path / "results.jsonl"):
        with pytest.raises(FileInUseError, match=f"process {os.getpid()} on"):
            run(problem, methods, targets, tmp_path)
    assert len(run(problem, methods, targets, tmp_path)) == 2  # released


def test_cli_evaluates_resumably_and_writes_table_and_plot(tmp_path, capsys):
    args = [
        "evaluate",
        "--out",
        str(tmp_path),
        "--targets",
        "2",
        "--methods",
        "seed,newton_fd",
        "--no-progress",
        "--env-kwargs",
        f"overrides={json.dumps(COARSE)}",
        "target_range=[1.0, 20.0]",
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert re.search(r"\| newton_fd +\| 2 +\|", printed)
    assert re.search(r"\| seed +\| 2 +\|", printed)
    rows = read_rows(tmp_path / "results.jsonl")
    assert len(rows) == 4 and {r["method"] for r in rows} == {"seed", "newton_fd"}
    assert (tmp_path / "comparison.png").stat().st_size > 0
    assert main(args) == 0  # everything done: nothing is solved again
    assert len(read_rows(tmp_path / "results.jsonl")) == 4
    with pytest.raises(SystemExit):
        main([*args[:6], "--methods", "nonsense"])


# ---------------------------------------------------------------------------------- seed method
def test_seed_inverse_method_stores_the_energy_but_misses_the_range():
    """The returned pull stores m v^2 / 2 with v from R = v^2 sin(2 theta) / g; simulated, it
    falls short of the target: the structure keeps part of the energy."""
    scene = YCatapult(PRESETS["realistic"].with_values(**COARSE, drag=False, string_law="hookean"))
    target = 20.0
    pull = seed_energy_pull(scene, target, SEED_ANGLE)
    p = scene.params
    needed = 0.5 * p.bird_mass * p.gravity * target / math.sin(2.0 * SEED_ANGLE)
    assert scene.stored_energy(pull, SEED_ANGLE) == pytest.approx(needed, rel=1e-4)
    r = scene.launch(pull, SEED_ANGLE)
    assert r.status == "ok"
    assert r.range < 0.99 * target
    with pytest.raises(ValueError, match="target_range"):
        seed_energy_pull(scene, 1e4, SEED_ANGLE)
    with pytest.raises(ValueError, match="target_range"):
        seed_energy_pull(scene, -1.0, SEED_ANGLE)
