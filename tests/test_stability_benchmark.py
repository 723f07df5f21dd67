"""The stability grid (benchmarks/stability.py): its extreme cases end cleanly.

References: every extreme case of the grid must converge (finite numbers, energy balance within
its integrator's bound) or fail with a typed status whose message names a remedy; cases that
cannot launch (a frame too soft to hold the string's prestretch, a release longer than
``max_time``, a time step too long for the beam's release, a strip too thin to stand) must be
typed failures, and a launch past its wall-time limit a defect, never an escaping exception or a
hang. Independent checks: the rated pull against its own definition (on a frame 10^4 times
stiffer than the realistic fork, the straight band reaches the latex's rated strain), and the
beam's slenderness family against similarity (thinner by r with gravity r^2, bird mass r and
times 1/r is the same motion: the range must not change while EA L^2 / EI grows 300-fold).
"""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import stability
from benchmarks.stability import (
    Case,
    defect_of,
    make_beam_case,
    make_case,
    markdown,
    rated_pull,
    run_case,
    run_grid,
    summary,
)
from physics.launch import LaunchResult
from physics.materials import LATEX
from physics.scenes.beam import BeamCatapult, BeamParams
from physics.scenes.ycatapult import PRESETS


@pytest.fixture(scope="module")
def quick_rows() -> list[dict]:
    """The quick grid's rows (also loads the compiled kernels for the other tests)."""
    return run_grid(quick=True)


def test_quick_grid_has_no_defect(quick_rows):
    defects = [f"{r['key']}: {r['message']}" for r in quick_rows if r["status"] == "defect"]
    assert not defects, "\n".join(defects)
    for r in quick_rows:
        assert r["status"] in ("ok", "failed", "no_release")
        if r["status"] == "ok":
            low, high = stability.BALANCE_BOUNDS[r["scheme"]]
            assert math.isfinite(r["range_m"]) and low <= r["balance"] <= high
        else:
            assert any(word in r["message"] for word in stability.ADVICE)


def test_quick_grid_covers_every_extreme(quick_rows):
    keys = {r["key"] for r in quick_rows}
    expected = {case.key for case in stability.grid(quick=True)}
    assert keys == expected
    families = {(r["scene"], r["case"]) for r in quick_rows}
    assert families == {("y", f) for f in stability.FAMILIES} | {
        ("beam", f) for f in stability.BEAM_FAMILIES
    }
    dt_rows = [r for r in quick_rows if r["case"] == "dt" and r["value"] == 0.02]
    assert {r["scheme"] for r in dt_rows} == set(stability.SCHEMES)


def test_summary_counts_and_exit_code(quick_rows, monkeypatch, capsys):
    line = summary(quick_rows)
    defects = sum(r["status"] == "defect" for r in quick_rows)
    assert line.startswith(f"{len(quick_rows)} cases:") and line.endswith(f"{defects} defects")
    monkeypatch.setattr(stability, "run_grid", lambda quick, seconds, out, progress: quick_rows)
    assert stability.main(["--quick"]) == int(defects > 0)
    assert line in capsys.readouterr().out


def test_markdown_has_a_row_per_case_and_the_summary(quick_rows, tmp_path, monkeypatch):
    text = markdown(quick_rows)
    assert summary(quick_rows) in text
    table_rows = [line for line in text.splitlines() if line.startswith("| y ")]
    table_rows += [line for line in text.splitlines() if line.startswith("| beam ")]
    n_families = len(stability.FAMILIES) + len(stability.BEAM_FAMILIES)
    assert len(table_rows) == len(quick_rows) + n_families
    monkeypatch.setattr(stability, "run_grid", lambda quick, seconds, out, progress: quick_rows)
    stability.main(["--quick", "--markdown", str(tmp_path / "t.md")])
    assert (tmp_path / "t.md").read_text() == text


def test_a_rerun_resumes_from_the_rows_already_written(tmp_path, monkeypatch):
    cases = [make_beam_case("pull", 0.1), make_beam_case("pull", 0.2)]
    monkeypatch.setattr(stability, "grid", lambda quick: cases)
    out = tmp_path / "rows.jsonl"
    first = run_grid(out=out)
    assert [json.loads(line)["key"] for line in out.read_text().splitlines()] == [
        c.key for c in cases
    ]

    def no_run(case, seconds):
        raise AssertionError(f"{case.key} was run again")

    monkeypatch.setattr(stability, "run_case", no_run)
    assert run_grid(out=out) == first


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
    assert "did not leave" in row["message"] and "raise max_time" in row["message"]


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


# ---------------------------------------------------------------------------------- the beam
def test_slender_beams_follow_similarity(quick_rows):
    """L / h = 500 and 5000 on the similar problem land where the default beam (L / h = 286)
    does: the axial stiffness, 12 (L / h)^2 times the bending one, changes nothing."""
    default = BeamCatapult(BeamParams()).launch(stability.BEAM_PULL, stability.BEAM_ANGLE)
    slender = [r for r in quick_rows if r["case"] == "slenderness"]
    assert {r["value"] for r in slender} == {500.0, 5000.0}
    for r in slender:
        assert r["status"] == "ok"
        assert r["range_m"] == pytest.approx(default.range, rel=1e-3)


def test_a_beam_step_too_long_for_the_release_is_a_typed_failure(quick_rows):
    """At dt = 20 ms the 25 ms release is one step: the midpoint rule misses the energy balance
    by more than 1 % and says so; at 1 ms it closes."""
    coarse = run_case(make_beam_case("dt", 0.02, "implicit_midpoint"))
    assert coarse["status"] == "failed" and coarse["message"].endswith("reduce dt")
    assert abs(coarse["balance"]) > 0.01
    fine = run_case(make_beam_case("dt", 1e-3, "implicit_midpoint"))
    assert fine["status"] == "ok" and abs(fine["balance"]) < 1e-3


def test_a_strip_too_thin_to_stand_names_its_weight(quick_rows):
    """A 0.2 mm strip, 1 m tall: q L^3 / EI = 12 rho g L^3 / (E h^2) = 110 > 7.84."""
    row = run_case(make_beam_case("thickness", 5000.0))
    assert row["status"] == "failed"
    ratio = 12 * 7500.0 * 9.80665 / (200e9 * 0.0002**2)
    assert f"q L^3 / EI = {ratio:.3g}" in row["message"] and "thicker" in row["message"]
    advice = BeamCatapult(BeamParams())._pull_advice()
    assert advice == "raise pull_increments or pull less"


# ---------------------------------------------------------------------------------- the check
def _result(status: str, balance: float = 0.0, message: str = "") -> LaunchResult:
    result = LaunchResult(scene="beam", status=status, message=message, range=1.0)
    result.stored_energy = 2.0
    result.energy = {"balance_error": 2.0 * balance}
    return result


@pytest.mark.parametrize(
    ("scheme", "balance", "defect"),
    [
        ("implicit_midpoint", 0.009, False),
        ("implicit_midpoint", -0.011, True),
        ("newmark", 0.011, True),
        ("implicit_euler", -0.5, False),
        ("implicit_euler", 0.002, True),
    ],
)
def test_energy_balance_bounds_per_scheme(scheme, balance, defect):
    assert bool(defect_of(_result("ok", balance), scheme)) is defect


def test_failures_without_a_remedy_or_with_nan_are_defects():
    assert "without a remedy" in defect_of(_result("failed", message="it broke"), "newmark")
    assert defect_of(_result("failed", message="it broke: reduce dt"), "newmark") == ""
    assert "without a message" in defect_of(_result("no_release"), "newmark")
    nan = _result("ok")
    nan.range = float("nan")
    assert defect_of(nan, "newmark") == "non-finite number in the result"
