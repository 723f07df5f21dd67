"""The speed benchmark's harness (benchmarks/speed.py): its rows, statistics and results check.

No speed is asserted here: the smoke run checks the table's structure and that two measurements
of one tree agree; the results check is tested on fingerprints that differ by known amounts.
"""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from benchmarks import engine, speed, speed_worker


def _output(fingerprint: dict, samples: dict | None = None, repeat_spread: float = 0.0) -> dict:
    """A worker's output for one case, with the same samples on both clocks."""
    return {
        "samples": {"cpu": samples or {}, "wall": samples or {}},
        "fingerprint": fingerprint,
        "repeat_spread": repeat_spread,
        "first_call_s": {"cpu": 1.0, "wall": 1.5},
        "peak_rss_mb": 100.0,
    }


def test_quick_run_against_the_same_tree(capsys):
    rows = speed.main(
        [
            "--quick",
            "--json",
            "--case",
            "engine:beam2d_n50",
            "--against-tree",
            str(speed.CURRENT_TREE),
        ]
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["rows"] == json.loads(json.dumps(rows))
    assert set(printed["meta"]["trees"]) == {"current", "baseline"}
    assert printed["meta"]["machine"]["cores"] >= 1
    (row,) = rows
    assert row["case"] == "engine:beam2d_n50" and row["unit"] == "ms"
    for tree in ("current", "baseline"):
        figures = row[tree]
        assert figures["records"] == 1
        assert 0.0 < figures["best"] <= figures["median"] < math.inf
        assert 0.0 < figures["wall_best"] <= figures["wall_median"] < math.inf
    assert row["gain"] == pytest.approx(row["baseline"]["best"] / row["current"]["best"])
    assert row["paired_gain"] == pytest.approx(row["gain"])  # one pair of repeats
    assert row["results"]["agree"] is True
    assert row["results"]["text"].startswith("same (final_q")


def test_results_check_flags_what_differs():
    landing = {"landing_0": [12.0, 0.5], "landing_1": [3.0, -0.1]}
    close = {"landing_0": [12.0 + 4e-7, 0.5], "landing_1": [3.0, -0.1]}
    far = {"landing_0": [12.0, 0.5 + 3e-6], "landing_1": [3.0, -0.1]}
    failed = {"landing_0": [12.0, 0.5], "landing_1": None}
    same = speed.results_check([_output(landing)], [_output(close)])
    assert same["agree"] is True and same["text"].startswith("same (landing 4.0e-07")
    different = speed.results_check([_output(landing)], [_output(far)])
    assert different["agree"] is False and "landing 3.0e-06" in different["text"]
    assert speed.results_check([_output(landing)], [_output(failed)])["agree"] is False
    assert speed.results_check([_output(failed)], [_output(failed)])["agree"] is True
    unstable = speed.results_check([_output(landing), _output(far)], None)
    assert unstable["agree"] is False and unstable["text"].startswith("UNSTABLE current")
    repeats = speed.results_check([_output(landing, repeat_spread=1e-3)], None)
    assert repeats["agree"] is False
    assert speed.results_check([_output(landing)], None) == {"agree": None, "text": "reproducible"}
    assert speed.results_check([_output({})], [_output({})])["agree"] is False


def test_jacobians_are_compared_relative_to_their_largest_entry():
    jacobian = {"jacobian_0": [40.0, -2.0, 0.0, 1.0, 0.5, 0.0]}
    nudged = {"jacobian_0": [40.0 + 2e-5, -2.0, 0.0, 1.0, 0.5, 0.0]}  # 5e-7 relative
    moved = {"jacobian_0": [40.0, -2.0 + 1e-4, 0.0, 1.0, 0.5, 0.0]}  # 2.5e-6 relative
    assert speed.results_check([_output(jacobian)], [_output(nudged)])["agree"] is True
    assert speed.results_check([_output(jacobian)], [_output(moved)])["agree"] is False


def test_statistics_take_the_fastest_repeat_of_every_worker():
    first = _output({}, {"a0": [0.030, 0.020], "a1": [0.050]})
    second = _output({}, {"a0": [0.025], "a1": [0.040, 0.060]})
    best, median = speed.per_call(1e3)([first, second], "cpu")
    assert best == pytest.approx((20.0 + 40.0) / 2)
    assert median == pytest.approx((25.0 + 50.0) / 2)
    steps = _output({}, {"step": [0.5, 0.25, 1.0]})
    assert speed.per_second([steps], "wall") == pytest.approx((4.0, 2.0))
    sens = _output(
        {},
        {"launch_0": [1.0, 2.0], "jacobian_0": [3.0], "launch_1": [1.0], "jacobian_1": [1.0, 5.0]},
    )
    assert speed.sensitivity_multiple([sens], "cpu")[0] == pytest.approx((3.0 + 1.0) / (1.0 + 1.0))
    assert speed.per_process("first_call_s")([first, second], "wall") == (1.5, 1.5)
    assert speed.per_process("peak_rss_mb")([first, second], "cpu") == (100.0, 100.0)


def test_worker_cases_are_the_engine_benchmarks_cases():
    for name, build in speed_worker.ENGINE_MODELS.items():
        mine, theirs = build(), engine.CASES[name]()
        assert mine.n_dofs == theirs.n_dofs
        np.testing.assert_array_equal(mine.rest_state().q, theirs.rest_state().q)
        np.testing.assert_array_equal(mine.mass, theirs.mass)
        np.testing.assert_array_equal(mine.fixed, theirs.fixed)


def test_baseline_worktree_is_a_checkout_removed_afterwards():
    head = speed.git(speed.CURRENT_TREE, "rev-parse", "HEAD")
    with speed.baseline_worktree("HEAD") as tree:
        assert (tree.path / "physics" / "__init__.py").is_file()
        assert speed.git(tree.path, "rev-parse", "HEAD") == head
        path = tree.path
    assert not path.exists()
    listed = subprocess.run(
        ["git", "-C", str(speed.CURRENT_TREE), "worktree", "list"], capture_output=True, text=True
    ).stdout
    assert str(path) not in listed


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="--against must name a git revision"):
        speed.main(["--against", "no-such-revision-xyz"])
    with pytest.raises(ValueError, match="--rounds"):
        speed.main(["--rounds", "0"])
    with pytest.raises(ValueError, match="--against-tree"):
        speed.main(["--against-tree", "/"])


class FakeWorker:
    """Stands in for a worker process: records the commands, answers like one."""

    log: list[tuple[str, str]] = []

    def __init__(self, tree, cache_dir=None) -> None:
        self.tree = tree

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass

    def ask(self, op: str, case: str | None = None) -> dict:
        FakeWorker.log.append((self.tree.label, op))
        if op == "open":
            return {"first_call_s": {"cpu": 1.0, "wall": 1.0}}
        if op == "sample":
            return {"samples": {"cpu": {"step": [1e-3]}, "wall": {"step": [1e-3]}}}
        return {"fingerprint": {"final_q": [0.0]}, "repeat_spread": 0.0}

    def exit(self) -> float:
        return 100.0


def test_repeats_alternate_the_trees_and_flip_every_round(monkeypatch):
    monkeypatch.setattr(speed, "Worker", FakeWorker)
    FakeWorker.log = []
    trees = [
        speed.Tree("current", speed.CURRENT_TREE, "a"),
        speed.Tree("baseline", speed.CURRENT_TREE, "b"),
    ]
    found = speed.measure(trees, ["engine:beam2d_n50"], 2, {"engine:beam2d_n50": 3}, warm=False)
    order = "".join(label[0] for label, op in FakeWorker.log if op == "sample")
    assert order == "cbbccb" + "bccbbc"  # round 1: AB BA AB; round 2: BA AB BA
    assert len(found["current"].repeats["engine:beam2d_n50"]) == 6
    assert len(found["baseline"].results["engine:beam2d_n50"]) == 2  # one process per round


def test_a_failing_worker_is_reported_with_its_error(tmp_path):
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "__init__.py").write_text("raise ImportError('a broken tree')\n")
    with speed.Worker(speed.Tree("baseline", tmp_path, "broken")) as worker:
        with pytest.raises(RuntimeError, match="a broken tree"):
            worker.ask("open", "engine:beam2d_n50")
    with speed.Worker(speed.Tree("current", speed.CURRENT_TREE, "here")) as worker:
        with pytest.raises(RuntimeError, match="KeyError"):
            worker.ask("sample", "engine:beam2d_n50")  # not opened
        assert worker.exit() > 0.0
