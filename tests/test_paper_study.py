"""The seed paper's parametric studies: quick mode writes every file, each row is a launch that
lands where its release state's vacuum parabola does, and a rerun resumes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physics.scenes.ycatapult import PRESETS
from studies.paper_study import STUDIES, invert_range, linear_fit, read_rows, run_paper_study


def vacuum_landing_x(row: dict[str, str], gravity: float) -> float:
    """Where a point mass released at the row's release position and velocity lands on z = 0
    in vacuum (the paper preset flies without drag), in the launch plane (no yaw)."""
    x0, z0 = float(row["release_position_x"]), float(row["release_position_z"])
    vx, vz = float(row["release_velocity_x"]), float(row["release_velocity_z"])
    return x0 + vx / gravity * (vz + math.sqrt(vz * vz + 2.0 * gravity * z0))


def test_quick_study_writes_every_file_and_rerun_computes_nothing(tmp_path):
    first = run_paper_study(tmp_path, quick=True)
    for name in STUDIES:
        assert (tmp_path / f"paper_{name}.csv").stat().st_size > 0, name
        assert (tmp_path / f"paper_{name}.png").stat().st_size > 0, name
    assert first["launches_computed"] > 0
    rows = [row for path in tmp_path.glob("paper_*.csv") for row in read_rows(path)]
    assert len(rows) == first["launches_computed"]  # one row per launch, failed or not
    landed = [row for row in rows if row["status"] == "ok"]
    assert landed
    gravity = PRESETS["paper"].gravity
    assert not PRESETS["paper"].drag
    for row in landed:
        assert float(row["yaw"]) == 0.0 and float(row["lateral"]) == pytest.approx(0.0, abs=1e-9)
        assert float(row["range"]) == pytest.approx(vacuum_landing_x(row, gravity), abs=1e-9)
    before = {p: p.read_text() for p in tmp_path.glob("paper_*.csv")}
    again = run_paper_study(tmp_path, quick=True)
    assert again["launches_computed"] == 0
    assert {p: p.read_text() for p in tmp_path.glob("paper_*.csv")} == before
    assert again["fig11_frame_radius"] == first["fig11_frame_radius"]


def test_invert_range_interpolates_a_rising_or_falling_run():
    targets, pulls = invert_range(np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]), 1)
    assert targets.tolist() == [2.0] and pulls.tolist() == [0.2]
    # falling, then rising: only the falling run from the shortest pull is used
    targets, pulls = invert_range(np.array([0.1, 0.2, 0.3]), np.array([-1.0, -3.0, 0.0]), 1)
    assert targets.tolist() == [-2.0] and math.isclose(pulls[0], 0.15)


def test_linear_fit_needs_two_points():
    assert math.isnan(linear_fit(np.array([1.0]), np.array([2.0]))["slope"])
    fit = linear_fit(np.array([0.0, 1.0]), np.array([1.0, 3.0]))
    assert math.isclose(fit["slope"], 2.0) and math.isclose(fit["intercept"], 1.0)
