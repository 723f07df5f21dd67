"""The Y catapult's stability grid (benchmarks/stability.py): its corners end cleanly.

References: every corner of the grid must converge (finite numbers, energy balance within 1 % of
the stored energy) or fail with a typed status and a message; cases that cannot launch (a frame
too soft to hold the string's prestretch, a release longer than ``max_time``) must be typed
failures, and a launch past its wall-time limit a defect, never an escaping exception or a hang.
The rated pull is checked against its own definition: on a frame 10^4 times stiffer than the
realistic fork, the straight band reaches the latex's rated strain.
"""

from __future__ import annotations

import math

import pytest

from benchmarks import stability
from benchmarks.stability import Case, make_case, rated_pull, run_case, run_grid, summary
from physics.materials import LATEX
from physics.scenes.ycatapult import PRESETS


@pytest.fixture(scope="module")
def quick_rows() -> list[dict]:
    """The quick grid's rows (also loads the compiled kernels for the other tests)."""
    return run_grid(quick=True)


def test_quick_grid_has_no_defect(quick_rows):
    defects = [
        f"{r['case']} {r['preset']} {r['string_model']} {r['value']:g}: {r['message']}"
        for r in quick_rows
        if r["status"] == "defect"
    ]
    assert not defects, "\n".join(defects)
    for r in quick_rows:
        assert r["status"] in ("ok", "failed", "no_release")
        assert r["status"] == "ok" or r["message"]
        if r["status"] == "ok":
            assert math.isfinite(r["range_m"]) and abs(r["balance"]) <= 0.01


def test_quick_grid_covers_every_corner(quick_rows):
    corners = {(r["case"], r["preset"], r["string_model"], r["value"]) for r in quick_rows}
    for family, values in stability.FAMILIES.items():
        for preset in PRESETS:
            for model in ("rod", "cable"):
                assert {(family, preset, model, v) for v in (values[0], values[-1])} <= corners


def test_summary_counts_and_exit_code(quick_rows, monkeypatch, capsys):
    line = summary(quick_rows)
    defects = sum(r["status"] == "defect" for r in quick_rows)
    assert line.startswith(f"{len(quick_rows)} cases:") and line.endswith(f"{defects} defects")
    monkeypatch.setattr(stability, "run_grid", lambda quick, seconds: quick_rows)
    assert stability.main(["--quick"]) == int(defects > 0)
    assert line in capsys.readouterr().out


def test_a_frame_too_soft_for_the_prestretch_is_a_typed_failure(quick_rows):
    """The paper frame at 1 % of its modulus cannot hold the cable's prestretch: the pull fails."""
    row = run_case(make_case("frame_E", "paper", "cable", 1e-2))
    assert row["status"] == "failed"
    assert row["message"].startswith("pull:") and "try" in row["message"]
    assert row["range_m"] is None and row["balance"] is None


def test_a_release_longer_than_max_time_is_a_typed_failure(quick_rows):
    """The garden catapult's bird leaves after about 19 ms: 1 ms is not enough."""
    params = PRESETS["realistic"].with_values(max_time=1e-3)
    row = run_case(Case("max_time", "realistic", "cable", 1e-3, params, 0.3))
    assert row["status"] == "no_release"
    assert "did not leave" in row["message"]


def test_a_launch_past_its_time_limit_is_cut_off_as_a_defect(quick_rows):
    """A heavy stone on the bending band takes seconds; a 50 ms limit interrupts it."""
    row = run_case(make_case("bird_mass", "realistic", "rod", 2.0), seconds=0.05)
    assert row["status"] == "defect"
    assert row["message"].startswith("CaseTimeout:")
    assert row["wall_s"] < 1.0


def test_rated_pull_reaches_the_rated_strain_on_a_stiff_frame(quick_rows):
    base = PRESETS["realistic"]
    params = base.with_values(frame_youngs_modulus=1e4 * base.frame_youngs_modulus)
    row = run_case(Case("pull", "realistic", "cable", 1.0, params, rated_pull(params)))
    assert row["status"] == "ok"
    assert row["strain"] == pytest.approx(LATEX.yield_strain, rel=1e-2)


def test_rated_pull_is_capped_at_the_longest_pull():
    paper = PRESETS["paper"]
    assert rated_pull(paper) == pytest.approx(paper.catapult_height, rel=1e-12)
    assert rated_pull(PRESETS["realistic"]) < stability.longest_pull(PRESETS["realistic"])
