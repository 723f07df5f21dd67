"""The launch-map interpolant (physics/launch_map.py): convergence of the cubic spline on a
closed-form launch map, its derivatives against finite differences, failed launches, files,
resuming a build, and its error against fresh launches of the Y catapult (coarse meshes)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from builders import COARSE

from catapult_cli.launch_map import main as launch_map_main
from physics.launch import LaunchResult
from physics.launch_map import LaunchMap
from physics.scenes.ycatapult import PRESETS, YCatapult

G = 9.80665
BOUNDS = {"pull": (0.05, 0.3), "angle": (0.1, 1.0)}


@dataclass(frozen=True)
class ToyParams:
    """Launch speed per metre of pull (1/s), and the pull beyond which launches fail (m)."""

    speed_per_pull: float = 60.0
    fail_above: float = math.inf


class Toy:
    """Vacuum projectile from the ground at speed ``k pull``, elevation ``angle``, turned by
    ``yaw``: range ``v^2 sin(2 angle) cos(yaw) / g``, lateral ``... sin(yaw)``."""

    name = "toy"

    def __init__(self, params: ToyParams | None = None, interrupt_after: int | None = None):
        self.params = params or ToyParams()
        self.launches = 0
        self.interrupt_after = interrupt_after

    def exact(self, pull: float, angle: float, yaw: float = 0.0) -> np.ndarray:
        distance = (self.params.speed_per_pull * pull) ** 2 * math.sin(2.0 * angle) / G
        return distance * np.array([math.cos(yaw), math.sin(yaw)])

    def launch(self, pull: float, angle: float, yaw: float = 0.0) -> LaunchResult:
        if self.interrupt_after is not None and self.launches >= self.interrupt_after:
            raise KeyboardInterrupt
        self.launches += 1
        if pull > self.params.fail_above:
            return LaunchResult(scene=self.name, status="failed", message="toy failure")
        x, y = self.exact(pull, angle, yaw)
        return LaunchResult(scene=self.name, status="ok", range=float(x), lateral=float(y))


def random_actions(bounds, n: int, seed: int = 0) -> np.ndarray:
    lo, hi = (np.array(v) for v in zip(*bounds.values(), strict=True))
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, len(bounds)))


def max_error(launch_map: LaunchMap, scene: Toy, actions: np.ndarray) -> float:
    exact = np.array([scene.exact(*a) for a in actions])
    return float(np.max(np.linalg.norm(launch_map.landing(actions) - exact, axis=1)))


def test_cubic_spline_converges_at_fourth_order_on_a_closed_form_map():
    scene = Toy()
    actions = random_actions(BOUNDS, 300)
    errors = [max_error(LaunchMap.build(scene, BOUNDS, n), scene, actions) for n in (9, 17, 33)]
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]
    assert errors[-1] < 1e-4
    assert min(orders) > 3.5, (errors, orders)


def test_build_counts_launches_and_hits_the_nodes_exactly():
    scene = Toy()
    launch_map = LaunchMap.build(scene, BOUNDS, {"pull": 6, "angle": 5})
    assert launch_map.build_simulations == scene.launches == 30
    assert launch_map.build_wall_time > 0.0
    node = np.array([launch_map.axes[0][2], launch_map.axes[1][3]])
    np.testing.assert_allclose(launch_map.landing(node), scene.exact(*node), atol=1e-12)
    batch = random_actions(BOUNDS, 7).reshape(7, 1, 2)
    assert launch_map.landing(batch).shape == (7, 1, 2)


def test_jacobian_matches_central_differences_of_the_interpolant():
    launch_map = LaunchMap.build(Toy(), {**BOUNDS, "yaw": (-0.2, 0.2)}, 7)
    action = np.array([0.17, 0.55, 0.05])
    jac = launch_map.jacobian(action)
    fd = np.empty((2, 3))
    for k in range(3):
        h = np.zeros(3)
        h[k] = 1e-6
        fd[:, k] = (launch_map.landing(action + h) - launch_map.landing(action - h)) / 2e-6
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)


def test_failed_launches_are_flagged_and_the_interpolant_stays_finite():
    scene = Toy(ToyParams(fail_above=0.26))
    launch_map = LaunchMap.build(scene, BOUNDS, {"pull": 11, "angle": 5})
    assert launch_map.failed[-2:].all() and not launch_map.failed[:-2].any()
    actions = random_actions(BOUNDS, 200)
    assert np.all(np.isfinite(launch_map.landing(actions)))
    trusted = launch_map.trusted(actions)
    pulls = actions[:, 0]
    # Pull nodes every 0.025 m; failures from 0.275 m: cells up to two nodes away are untrusted.
    assert not trusted[pulls > 0.225].any()
    assert trusted[pulls < 0.2].all()
    near_ok = actions[pulls < 0.2]
    assert max_error(launch_map, scene, near_ok) < 0.05


def test_actions_outside_the_box_and_bad_grids_raise_value_errors():
    launch_map = LaunchMap.build(Toy(), BOUNDS, 4)
    with pytest.raises(ValueError, match=r"pull.*\[0.05, 0.3\]"):
        launch_map.landing([0.31, 0.5])
    with pytest.raises(ValueError, match="shape"):
        launch_map.landing([0.1, 0.5, 0.0])
    with pytest.raises(ValueError, match="finite"):
        launch_map.landing([math.nan, 0.5])
    with pytest.raises(ValueError, match="points_per_axis"):
        LaunchMap.build(Toy(), BOUNDS, 3)
    with pytest.raises(ValueError, match="every launch"):
        LaunchMap.build(Toy(ToyParams(fail_above=0.0)), BOUNDS, 4)


def test_save_and_load_round_trip_and_refuse_other_scenes_or_bounds(tmp_path):
    scene = Toy()
    launch_map = LaunchMap.build(scene, BOUNDS, 5)
    path = tmp_path / "map.npz"
    launch_map.save(path)
    loaded = LaunchMap.load(path, scene, BOUNDS)
    actions = random_actions(BOUNDS, 20)
    np.testing.assert_array_equal(loaded.landing(actions), launch_map.landing(actions))
    assert loaded.build_simulations == 25
    assert loaded.bounds == launch_map.bounds
    with pytest.raises(ValueError, match="speed_per_pull"):
        LaunchMap.load(path, Toy(ToyParams(speed_per_pull=61.0)))
    with pytest.raises(ValueError, match="bounds"):
        LaunchMap.load(path, scene, {"pull": (0.05, 0.25), "angle": (0.1, 1.0)})


def test_an_interrupted_build_resumes_from_its_checkpoint(tmp_path):
    checkpoint = tmp_path / "partial.npz"
    with pytest.raises(KeyboardInterrupt):
        LaunchMap.build(Toy(interrupt_after=23), BOUNDS, 6, checkpoint=checkpoint, save_every=5)
    with pytest.raises(ValueError, match="partial"):
        LaunchMap.load(checkpoint)
    with pytest.raises(ValueError, match="another scene, box or grid"):
        LaunchMap.build(Toy(), BOUNDS, 7, checkpoint=checkpoint)
    rest = Toy()
    resumed = LaunchMap.build(rest, BOUNDS, 6, checkpoint=checkpoint)
    assert rest.launches == 36 - 20  # 20 saved before the interruption
    assert resumed.build_simulations == 36
    fresh = LaunchMap.build(Toy(), BOUNDS, 6)
    actions = random_actions(BOUNDS, 10)
    np.testing.assert_allclose(resumed.landing(actions), fresh.landing(actions), rtol=1e-14)


@pytest.mark.regression
def test_error_against_fresh_launches_of_the_y_catapult():
    scene = YCatapult(PRESETS["realistic"].with_values(**COARSE))
    bounds = {"pull": (0.03, 0.3), "angle": (0.0, math.radians(60.0))}
    launch_map = LaunchMap.build(scene, bounds, {"pull": 10, "angle": 6})
    error = launch_map.error(scene, samples=8, seed=3)
    assert error.samples == 8 and error.failures == 0
    # Ranges up to 24 m: the coarse 10 x 6 grid interpolates them to about a centimetre.
    assert error.median < 0.01 and error.max < 0.05, error
    with pytest.raises(ValueError, match="other parameters"):
        launch_map.error(YCatapult(PRESETS["realistic"]), samples=1)


def test_the_command_tabulates_maps_of_the_beam(capsys):
    """``python -m catapult_cli.launch_map`` on the beam (the seed's coarse numerics): one
    table row per grid with its launches, and errors that stay clear of the scene's limits."""
    # pulls from 0.12 m: a shorter pull of the seed's beam does not throw the bird within 1 s
    args = ["--scene", "beam", "--preset", "seed", "--pull", "0.12", "0.3", "--grids", "4x4"]
    args += ["--samples", "2"]
    assert launch_map_main(args) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows[0].startswith("| grid | launches |") and len(rows) == 3
    cells = [c.strip() for c in rows[2].strip("|").split("|")]
    assert cells[:2] == ["4x4", "16"] and cells[-1] == "0"
    assert float(cells[3]) < 0.5  # median interpolation error (m) of a 4 x 4 grid
    with pytest.raises(SystemExit):
        launch_map_main(["--scene", "beam", "--max-yaw-deg", "10"])
    with pytest.raises(SystemExit):
        launch_map_main(["--scene", "beam", "--preset", "realistic"])
