"""agents.records.ResultsTable: the resumable table every run writes through (append and flush,
a last line cut short repaired, one writer at a time, a spec that ties the file to its run)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.records import (
    FileInUseError,
    ResultsTable,
    cell,
    read_frame,
    read_rows,
    spec_path,
)

COLUMNS = ("name", "x", "status", "range")


def test_rows_are_flushed_as_appended_and_read_back_on_resume(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, COLUMNS, key=("name", "x")) as table:
        table.append({"name": "a", "x": 0.1, "status": "ok", "range": 1.5})
        # flushed: another reader sees the row while the table is still open
        assert read_rows(path) == [{"name": "a", "x": "0.1", "status": "ok", "range": "1.5"}]
        table.append({"name": "b", "x": 1 / 3, "status": "failed", "range": None})
    with ResultsTable(path, COLUMNS, key=("name", "x")) as table:
        assert len(table.rows) == 2
        assert table.get({"name": "b", "x": 1 / 3})["status"] == "failed"  # repr: exact keys
        assert table.get({"name": "b", "x": 0.3333}) is None
        assert table.missing([{"name": "a", "x": 0.1}, {"name": "c", "x": 0.1}] * 2) == 1
        frame = table.frame()
    assert frame["x"].tolist() == [0.1, 1 / 3] and math.isnan(frame["range"][1])
    assert frame["status"].tolist() == ["ok", "failed"]
    assert read_frame(path).equals(frame)


def test_a_last_line_cut_short_is_dropped_before_appending(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, COLUMNS, key=("name",)) as table:
        table.append({"name": "a", "x": 1, "status": "ok", "range": 2.0})
    with path.open("a") as f:
        f.write("b,2,o")  # an interrupted write
    assert [r["name"] for r in read_rows(path)] == ["a"]
    with ResultsTable(path, COLUMNS, key=("name",)) as table:
        assert [r["name"] for r in table.rows] == ["a"]
        table.append({"name": "b", "x": 2, "status": "ok", "range": 3.0})
    assert path.read_text().splitlines() == ["name,x,status,range", "a,1,ok,2.0", "b,2,ok,3.0"]


def test_json_lines_keep_their_values(tmp_path):
    path = tmp_path / "t.jsonl"
    with ResultsTable(path, key=("method", "index")) as table:
        row = table.append({"method": "m", "index": 0, "target": [1.0, 2.0], "miss": None})
        assert row == {"method": "m", "index": 0, "target": [1.0, 2.0], "miss": None}
    data = path.read_bytes()
    path.write_bytes(data + b'{"method": "m", "ind')
    with ResultsTable(path, key=("method", "index")) as table:
        assert table.get({"method": "m", "index": 0})["target"] == [1.0, 2.0]
        assert table.get({"method": "m", "index": 1}) is None
    assert path.read_bytes() == data


def test_another_spec_or_other_columns_are_refused(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, COLUMNS, spec={"grid": [1, 2]}, what="sweep"):
        pass
    assert json.loads(spec_path(path).read_text()) == {"grid": [1, 2]}
    with ResultsTable(path, COLUMNS, spec={"grid": (1, 2)}, what="sweep"):
        pass  # the same spec (compared as JSON) resumes
    with pytest.raises(ValueError, match="belongs to another sweep"):
        with ResultsTable(path, COLUMNS, spec={"grid": [1, 3]}, what="sweep"):
            pass
    with pytest.raises(ValueError, match="other columns than this study"):
        with ResultsTable(path, ("name", "x"), what="study"):
            pass
    with ResultsTable(path, COLUMNS) as table, pytest.raises(ValueError, match="expected"):
        table.append({"name": "a"})  # a row without every column


def test_a_second_writer_is_refused_until_the_first_leaves(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, COLUMNS):
        with pytest.raises(FileInUseError, match="is being written by process"):
            with ResultsTable(path, COLUMNS):
                pass
    with ResultsTable(path, COLUMNS):
        pass


def test_retain_rewrites_only_the_rows_kept(tmp_path):
    path = tmp_path / "curve.csv"
    with ResultsTable(path, ("step", "miss")) as table:
        for step in (100, 200, 300):
            table.append({"step": step, "miss": 0.5 / step})
        table.retain(lambda row: int(row["step"]) <= 200)
        table.append({"step": 300, "miss": 0.25})
    assert [r["step"] for r in read_rows(path)] == ["100", "200", "300"]
    assert read_rows(path)[-1]["miss"] == "0.25"


def test_cells_are_one_line_and_exact():
    assert cell(None) == "" and cell(True) == "True" and cell(np.int64(3)) == "3"
    assert float(cell(np.float64(0.1) + 0.2)) == 0.1 + 0.2
    assert cell({"a": [1, 2]}) == '{"a":[1,2]}' and cell("two\nlines") == "two lines"


def test_floats_read_back_exactly_from_csv(tmp_path):
    """A float column reads back to the bit (pandas' own parser reads some values one unit in
    the last place off); integer and text columns keep their kinds."""
    values = np.random.default_rng(0).random(2000) * 20.0
    path = tmp_path / "t.csv"
    with ResultsTable(path, COLUMNS) as table:
        for i, v in enumerate(values):
            table.append({"name": f"n{i}", "x": i, "status": "ok", "range": float(v)})
    frame = read_frame(path)
    np.testing.assert_array_equal(frame["range"].to_numpy(), values)
    assert frame["x"].dtype.kind == "i" and frame["name"].dtype == object
