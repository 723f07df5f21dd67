"""The peer benchmark's case (benchmarks/peer.py): its reference and both engines' runs.

References: the Euler-Bernoulli clamped-free roots ``beta_n L`` (1.87510407, 4.69409113,
7.85475744, tabulated), the modal series of the static tip deflection against ``P L^3 / 3 EI``,
and, for the runs, that this engine's tip error against the modal solution falls at second order
in the edge length. PyElastica's run is checked only if it is installed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.peer import (
    BLOW_UP,
    Cantilever,
    front,
    ratios,
    run_elastica,
    run_ours,
    stable_elastica,
)


@pytest.fixture(scope="module")
def case() -> Cantilever:
    return Cantilever()


def test_modal_reference_matches_closed_forms(case):
    assert case.beta[:3] * case.length == pytest.approx([1.87510407, 4.69409113, 7.85475744])
    assert np.abs(case.tip_mode_values()) == pytest.approx(2.0)  # |phi_n(L)| = 2
    static = case.tip_force * case.length**3 / (3.0 * case.bending_stiffness)
    assert static == pytest.approx(case.deflection, rel=1e-12)
    assert case.static_tip_series() == pytest.approx(static, rel=1e-6)
    # From rest, the tip swings to about twice the static deflection at half a period.
    tip = case.tip_reference(np.array([0.0, 0.5 * case.period]))
    assert tip[0] == 0.0 and tip[1] == pytest.approx(2.0 * static, rel=0.05)


def test_our_engine_converges_to_the_modal_solution(case):
    """With steps short enough for the second and third modes, the error is the mesh's: it
    falls at second order from 11 to 21 nodes (edges of L / 10 and L / 20)."""
    coarse = run_ours(case, 11, 800)
    fine = run_ours(case, 21, 800)
    assert 0.0 < fine.error < coarse.error < 0.1
    order = math.log2(coarse.error / fine.error)
    assert 1.6 < order < 2.4
    assert fine.steps == 800 and fine.dt == pytest.approx(case.period / 800)


def test_planar_and_3d_runs_agree(case):
    planar, spatial = run_ours(case, 11, 25), run_ours(case, 11, 25, planar=False)
    assert spatial.engine == "ours (3-D)"
    assert spatial.error == pytest.approx(planar.error, rel=1e-6)


def test_front_and_ratios_pick_the_cheapest_run(case):
    runs = [run_ours(case, 11, 25), run_ours(case, 21, 50)]
    slow = run_ours(case, 11, 25)
    slow.wall_s, slow.error = 10.0, 1.0
    runs.append(slow)
    assert slow not in front(runs, "ours (planar)")
    assert all(r["ratio"] is None for r in ratios(runs))  # no PyElastica run


def test_pyelastica_runs_the_same_case():
    pytest.importorskip("elastica")
    thick = Cantilever(radius=0.02, deflection=4e-3)  # a larger stable step: a quick run
    coarse, fine = run_elastica(thick, 11, samples=50), run_elastica(thick, 21, samples=50)
    assert coarse.engine == "pyelastica" and coarse.steps % 50 == 0
    assert 0.0 < fine.error < 0.7 * coarse.error < 1.0  # first order: the clamp's half element
    assert stable_elastica(thick, 11).error < BLOW_UP
