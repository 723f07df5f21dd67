"""The sweep engine (studies.sweep): a sweep killed with SIGKILL resumes without losing or
recomputing a row, a failed launch is a row with its error, a Dask cluster gives the local pool's
rows, and bad names or values are rejected before anything runs.

Every sweep here uses the realistic Y preset on coarse meshes (launches of ~15 ms).
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from distributed import Client, LocalCluster

from catapult_cli.main import main
from physics.scenes.ycatapult import PRESETS, YCatapult
from studies.sweep import (
    RESULT_COLUMNS,
    SweepSpec,
    expand_values,
    launch_point,
    load_spec,
    plan_sweep,
    run_sweep,
    spec_path,
    summary_lines,
)

REPO = Path(__file__).resolve().parents[1]
COARSE = {"stem_nodes": 5, "arm_nodes": 5, "string_nodes": 9}
COARSE_SET = [arg for k, v in COARSE.items() for arg in ("--set", f"{k}={v}")]
SOFT_BAND = 10.0  # Pa: the band cannot lift the stone, which leaves the pouch below the ground


def y_spec(**vary) -> SweepSpec:
    return SweepSpec(scene="y", preset="realistic", overrides=COARSE, vary=vary)


def read_rows(path: Path) -> dict[tuple[str, ...], dict[str, str]]:
    """The rows of a sweep CSV keyed by their input cells; fails on a repeated key."""
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        inputs = reader.fieldnames[: reader.fieldnames.index(RESULT_COLUMNS[0])]
        rows = list(reader)
    keyed = {tuple(row[c] for c in inputs): row for row in rows}
    assert len(keyed) == len(rows), "a grid point appears twice"
    return keyed


def grid_keys(spec: SweepSpec) -> set[tuple[str, ...]]:
    return {tuple(p.inputs.values()) for p in plan_sweep(spec).points}


def wait_for_rows(path: Path, proc: subprocess.Popen, rows: int, timeout: float = 60.0) -> None:
    """Poll until ``path`` holds ``rows`` data rows; fails if the sweep ends or times out."""
    deadline = time.monotonic() + timeout
    while not path.exists() or path.read_bytes().count(b"\n") <= rows:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the sweep wrote too few rows"
        time.sleep(0.01)


def test_killed_sweep_resumes_without_losing_or_recomputing_rows(tmp_path, capsys):
    out = tmp_path / "killed.csv"
    command = [sys.executable, "-m", "catapult_cli.main", "sweep", "--scene", "y"]
    command += ["--preset", "realistic", *COARSE_SET, "--param", "pull=0.1:0.4:10"]
    command += ["--param", "angle=20:60:6", "--out", str(out), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: list[psutil.Process] = []
    try:
        wait_for_rows(out, proc, 5)
        workers = psutil.Process(proc.pid).children()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        _, alive = psutil.wait_procs(workers, timeout=10)
        assert not alive, "pool workers outlived the killed sweep"
    finally:
        proc.kill()
        for worker in workers:
            if worker.is_running():
                worker.kill()
    before = out.read_bytes()
    kept = before[: before.rfind(b"\n") + 1]
    n_kept = kept.count(b"\n") - 1
    with out.open("ab") as f:  # a row cut short by the kill
        f.write(b"0.3,45.0,0.0,y,ok,12.")
    spec = load_spec(spec_path(out))
    total = len(grid_keys(spec))
    assert 5 <= n_kept < total
    assert main(["sweep", "--resume", str(out), "--no-progress"]) == 0
    report = capsys.readouterr().out
    assert f"rows: {total} ({total - n_kept} computed, {n_kept} skipped)" in report
    after = out.read_bytes()
    assert after.startswith(kept)
    rows = read_rows(out)
    assert set(rows) == grid_keys(spec)
    assert after.count(b"\n") == total + 1
    assert all(row["status"] == "ok" for row in rows.values())


def test_a_second_sweep_on_a_running_sweeps_file_is_refused(tmp_path, capsys):
    out = tmp_path / "shared.csv"
    command = [sys.executable, "-m", "catapult_cli.main", "sweep", "--scene", "y"]
    command += ["--preset", "realistic", *COARSE_SET, "--param", "pull=0.1:0.4:8"]
    command += ["--param", "angle=20:60:5", "--out", str(out), "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        wait_for_rows(out, proc, 2)
        assert main(["sweep", "--resume", str(out), "--no-progress"]) == 1
        assert f"being written by process {proc.pid} on" in capsys.readouterr().err
        assert proc.wait(timeout=120) == 0
    finally:
        proc.kill()
    rows = read_rows(out)  # no point twice
    assert set(rows) == grid_keys(load_spec(spec_path(out)))


def test_a_grid_equal_but_for_its_last_bits_resumes_its_file(tmp_path):
    # np.geomspace can round the last bit differently on another numpy build: the shipped
    # studies' specs must still be recognised, and their rows reused, not relaunched.
    out = tmp_path / "rounded.csv"
    first = run_sweep(y_spec(string_youngs_modulus=[1.5e6, 7924465.962305569]), out, progress=False)
    again = run_sweep(y_spec(string_youngs_modulus=[1.5e6, 7924465.96230557]), out, progress=False)
    assert (first.computed, again.computed, again.skipped) == (2, 0, 2)
    with pytest.raises(ValueError, match="belongs to another sweep"):
        run_sweep(y_spec(string_youngs_modulus=[1.5e6, 7.9e6]), out, progress=False)


def test_summary_counts_launches_with_warnings(tmp_path):
    # The Table I pull (0.3 m) stretches the realistic band 4.1 times, past its law's range.
    summary = run_sweep(y_spec(bird_mass=[0.02, 0.03]), tmp_path / "warned.csv", progress=False)
    assert (summary.failures, summary.warned) == (0, 2)
    assert "failures: 0, launches with warnings: 2" in list(summary_lines(summary))


def test_failed_launch_is_a_row_with_its_error(tmp_path):
    out = tmp_path / "failed.csv"
    summary = run_sweep(y_spec(string_youngs_modulus=[SOFT_BAND, 1.5e6]), out, progress=False)
    assert (summary.computed, summary.skipped, summary.failures) == (2, 0, 1)
    rows = {row["string_youngs_modulus"]: row for row in read_rows(out).values()}
    failed, ok = rows[repr(SOFT_BAND)], rows[repr(1.5e6)]
    assert failed["status"] == "failed"
    assert "below the ground" in failed["message"]
    assert failed["range"] == ""
    assert ok["status"] == "ok" and float(ok["range"]) > 10.0
    assert json.loads(ok["solver"])["steps"] > 0
    assert float(ok["landing_point_x"]) == float(ok["range"])


def test_launch_raising_an_exception_is_an_error_row(monkeypatch):
    def broken(self, pull, angle, yaw=0.0):
        raise ArithmeticError("no convergence\nat all")

    monkeypatch.setattr(YCatapult, "launch", broken)
    actions = {"pull": 0.3, "angle": 45.0, "yaw": 0.0}
    cells = launch_point("y", PRESETS["realistic"], actions)
    assert list(cells) == list(RESULT_COLUMNS)
    assert cells["status"] == "error"
    assert cells["message"] == "ArithmeticError: no convergence at all"
    assert float(cells["wall_time"]) >= 0.0


def test_dask_cluster_and_local_pool_give_identical_rows(tmp_path):
    spec = y_spec(bird_mass=[0.01, 0.03], angle=[30.0, 50.0], string_youngs_modulus=[1.5e6])
    local = run_sweep(spec, tmp_path / "local.csv", workers=2, progress=False)
    cluster = LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    )
    with cluster, Client(cluster) as client:
        remote = run_sweep(spec, tmp_path / "dask.csv", client=client, progress=False)
    assert local.computed == remote.computed == 4

    local_rows, dask_rows = (read_rows(tmp_path / name) for name in ("local.csv", "dask.csv"))
    for rows in (local_rows, dask_rows):
        for row in rows.values():
            assert float(row.pop("wall_time")) > 0.0
    assert local_rows == dask_rows
    assert all(row["status"] == "ok" for row in dask_rows.values())


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        (
            {"bird_weight": [0.1]},
            r"unknown y sweep name\(s\) \['bird_weight'\]; valid: .*bird_mass",
        ),
        ({"bird_mass": [0.02, -1.0]}, "at bird_mass=-1.0: bird_mass must be a positive"),
        ({"angle": [45.0, 95.0]}, r"angle \(deg\) must be in \[0, 80\], got 95.0"),
        ({"pull": [0.3, 2.0]}, r"at pull=2.0: pull must be in \(0, 0.65\]"),
        ({"pull_increments": "1:4:3"}, "pull_increments takes int values, got 2.5"),
        ({"string_model": ["cable", "spring"]}, "string_model must be one of"),
    ],
)
def test_bad_names_and_values_are_rejected_before_any_launch(tmp_path, vary, message):
    out = tmp_path / "rejected.csv"
    with pytest.raises(ValueError, match=message):
        run_sweep(y_spec(**vary), out, progress=False)
    assert not out.exists() and not spec_path(out).exists()


def test_values_and_ranges():
    assert expand_values("E", float, "1e6:1e8:3:log") == pytest.approx([1e6, 1e7, 1e8])
    assert expand_values("pull", float, "0.1:0.3:3") == pytest.approx([0.1, 0.2, 0.3])
    assert expand_values("stem_nodes", int, "5:9:3") == [5, 7, 9]
    assert expand_values("drag", bool, "true,false") == [True, False]
    assert expand_values("bird_mass", float, [1, 0.5]) == [1.0, 0.5]
    for bad in ("1:2", "1:2:3:lin", "0:1:3:log", "0.1,0.1"):
        with pytest.raises(ValueError):
            expand_values("x", float, bad)


def test_cli_spec_file_resume_and_a_foreign_output(tmp_path, capsys):
    spec_file, out = tmp_path / "spec.json", tmp_path / "cli.csv"
    spec = y_spec(angle="30:40:2").to_dict() | {"actions": {"pull": 0.25}}
    spec_file.write_text(json.dumps(spec))
    command = ["sweep", "--spec", str(spec_file), "--out", str(out), "--no-progress"]
    assert main([*command, "--workers", "1"]) == 0
    assert "rows: 2 (2 computed, 0 skipped)" in capsys.readouterr().out
    rows = read_rows(out)
    assert set(rows) == {("0.25", "30.0", "0.0"), ("0.25", "40.0", "0.0")}
    assert all(row["status"] == "ok" for row in rows.values())
    saved = json.loads(spec_path(out).read_text())
    assert saved["vary"] == {"angle": [30.0, 40.0]}
    assert main(["sweep", "--resume", str(out)]) == 0
    assert "rows: 2 (0 computed, 2 skipped)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="2"):
        main([*command, "--param", "bird_mass=0.01,0.02"])
    assert "belongs to another sweep" in capsys.readouterr().err


def test_beam_names_and_workers_are_checked():
    plan = plan_sweep(SweepSpec(scene="beam", vary={"pull": [0.1, 0.2], "material": ["wood"]}))
    assert plan.input_columns == ("pull", "angle", "material")
    assert [p.inputs["pull"] for p in plan.points] == ["0.1", "0.2"]
    assert plan.points[0].params.material == "wood"
    with pytest.raises(ValueError, match=r"unknown beam sweep name\(s\) \['yaw'\]"):
        plan_sweep(SweepSpec(scene="beam", vary={"yaw": [0.0]}))
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        run_sweep(y_spec(bird_mass=[0.02]), Path("unused.csv"), workers=0)
