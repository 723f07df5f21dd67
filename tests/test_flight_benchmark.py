"""The drag-flight benchmark (benchmarks/flight.py): its rows and its reference.

No speed is asserted here: the smoke run checks the tables' structure and that the compiled
landings agree with the reference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import flight as bench

G = bench.G


def test_quick_run_rows(capsys):
    out = bench.main(["--releases", "2", "--repeats", "1", "--json"])
    assert [r["regime"] for r in out["accuracy"][:-1]] == list(bench.REGIMES)
    for row in out["accuracy"]:
        assert row["compiled"] < 1e-8  # m, or relative for the Jacobian row
    assert {r["case"].split(",")[0] for r in out["speed"]} == {"fly", "landing Jacobian"}
    assert all(r["compiled_us"] > 0 and r["solve_ivp_us"] > 0 for r in out["speed"])
    assert '"accuracy"' in capsys.readouterr().out


@pytest.mark.parametrize("w", [2e-3, 4.0])
def test_reference_lands_a_throw_from_the_ground_after_its_apex(w):
    """The reference restarts at the apex: a vertical throw from the ground lasts
    (atan(w / v_t) + acosh(exp(k H))) / sqrt(g k), H its rise ln(1 + k w^2 / g) / (2 k)."""
    k = 0.3
    t_end, end = bench.reference_flight(np.array([0.0, 0.0, 0.0, 0.0, 0.0, w]), k)
    rise = math.log1p(k * w * w / G) / (2.0 * k)
    expected = (math.atan(w / math.sqrt(G / k)) + math.acosh(math.exp(k * rise))) / math.sqrt(G * k)
    assert t_end == pytest.approx(expected, rel=1e-10)
    assert end[2] == pytest.approx(0.0, abs=1e-12)
