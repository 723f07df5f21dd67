"""The seed paper's parametric studies: quick mode writes every file, and a rerun resumes."""

from __future__ import annotations

import math

import numpy as np

from studies.paper_study import STUDIES, invert_range, linear_fit, run_paper_study


def test_quick_study_writes_every_file_and_rerun_computes_nothing(tmp_path):
    first = run_paper_study(tmp_path, quick=True)
    for name in STUDIES:
        assert (tmp_path / f"paper_{name}.csv").stat().st_size > 0, name
        assert (tmp_path / f"paper_{name}.png").stat().st_size > 0, name
    assert first["launches_computed"] > 0
    assert first["fig9_height"]["seed_slope"] == -31.63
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
