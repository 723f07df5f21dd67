"""The ``--front`` mode of ``benchmarks/accuracy.py``: its Pareto marks, one cheap action of the
realistic Y against a refined reference, and its resumption from the CSV."""

from __future__ import annotations

import math

import pytest

from benchmarks import accuracy


def test_pareto_marks_only_the_undominated_points():
    points = [(1.0, 3.0), (2.0, 2.0), (3.0, 1.0), (2.0, 3.0), (1.0, 3.0), (3.0, 2.0)]
    # (2, 3) is beaten by (1, 3) and (2, 2); (3, 2) by (2, 2) and (3, 1); equal points tie
    assert accuracy.pareto(points) == [True, True, True, False, True, False]


def test_front_actions_spread_over_the_box():
    bounds = {"pull": (0.03, 0.3), "angle": (0.0, 1.0)}
    actions = accuracy.front_actions(bounds, 8)
    # a (0, 3, 2)-net: one point in each eighth of either component's range
    for name, (lo, hi) in bounds.items():
        cells = sorted(int(8 * (a[name] - lo) / (hi - lo)) for a in actions)
        assert cells == list(range(8))


def test_front_case_runs_and_resumes(tmp_path, monkeypatch):
    def cheap():
        return accuracy.front_case(
            "y", "realistic", tmp_path, 1, (2.0, 1.0), (1.0,), (2,), repeats=0
        )

    name, candidates, changes = cheap()
    assert name == "y_realistic_cable"
    assert len(changes) == 1 and math.isnan(changes[0])  # one reference: no change to show
    default = next(c for c in candidates if c.default)
    longer = next(c for c in candidates if not c.default)
    assert longer.dt == pytest.approx(2.0 * default.dt)
    # the accuracy target, against a reference with twice the edges and half the step
    assert 0.0 < default.max_error == default.median_error < 0.01
    assert all(c.failed == 0 for c in candidates)
    assert any(c.on_max_front for c in candidates)

    def no_launch(run, repeats):
        raise AssertionError(f"{run.key} was in the CSV")

    monkeypatch.setattr(accuracy, "measure", no_launch)
    _, again, _ = cheap()
    assert [(c.dt, c.max_error, c.cpu) for c in again] == [
        (c.dt, c.max_error, c.cpu) for c in candidates
    ]
