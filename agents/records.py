"""Resumable results tables: one record per line, one writer at a time.

Every run that must survive an interruption (the sweeps of ``studies.sweep``, the beam studies,
the comparison of aiming methods, the accuracy and stability benchmarks, the learning curve of a
training) keeps what it computed in a :class:`ResultsTable` and skips it when rerun. A table is
a CSV file with a header, or JSON lines (a ``.jsonl`` path), kept in a :class:`RecordFile`:

* a lock (``filelock``, on ``FILE.lock``) held for the whole run, so a second run on the same
  file, e.g. a ``--resume`` started while the first still runs, stops at once with
  :class:`FileInUseError` naming the other process (from ``FILE.lock.json``, written by the
  holder) instead of computing and appending the same records twice. The operating system
  releases the lock of a process that dies, even by SIGKILL;
* a last line without its newline (a write cut short by an interruption) is cut off the file
  before anything is appended, so the next record starts on a line of its own;
* every record is written as one line and flushed at once.

A :class:`ResultsTable` adds the rows on top: their columns (a CSV whose header differs is
refused), the key columns that identify a row among those of a resumed run, and an optional spec
saved beside the file as ``FILE.spec.json`` (a run with another spec is refused, so rows of two
different runs never mix). Rows read back as dicts (CSV: cells as text) or as a
``pandas.DataFrame`` (:meth:`ResultsTable.frame`, :func:`read_frame`).
"""

from __future__ import annotations

import csv
import io
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self, TextIO

import numpy as np
from filelock import FileLock, Timeout

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FileInUseError",
    "RecordFile",
    "ResultsTable",
    "cell",
    "cells_frame",
    "read_frame",
    "read_rows",
    "spec_path",
]


class FileInUseError(RuntimeError):
    """Another process holds the lock of a record file.

    Attributes:
        path: the record file. owner: what the holder recorded about itself (pid, host, start
            time, command), empty if it recorded nothing.
    """

    def __init__(self, path: Path, owner: dict) -> None:
        who = "another process"
        if owner:
            who = (
                f"process {owner.get('pid')} on {owner.get('host')} (since "
                f"{owner.get('started')}: {owner.get('command')})"
            )
        super().__init__(
            f"{path} is being written by {who}; wait for it to finish, or stop it, and run "
            "again to resume"
        )
        self.path = path
        self.owner = owner


class RecordFile:
    """An append-only file of records, one per line, held by one process (a context manager).

    Entering takes the lock (or raises :class:`FileInUseError`), makes the folder, cuts off a
    last line left without its newline and reads the complete ``lines``; :meth:`append` writes
    one record line and flushes it. Leaving releases the lock.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.lines: list[str] = []
        self._lock = FileLock(f"{self.path}.lock", timeout=0)
        self._owner = Path(f"{self.path}.lock.json")
        self._stream: TextIO | None = None

    def __enter__(self) -> RecordFile:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire()
        except Timeout:
            raise FileInUseError(self.path, self._read_owner()) from None
        try:
            self._write_owner()
            self.lines = self._complete_lines()
            self._stream = self.path.open("a", encoding="utf-8", newline="")
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None
        self._release()

    def append(self, line: str) -> None:
        """Write one record (a line without newlines) and flush it."""
        if self._stream is None:
            raise RuntimeError(f"{self.path} is not open: use RecordFile as a context manager")
        if "\n" in line or "\r" in line:
            raise ValueError("a record must be one line")
        self._stream.write(line + "\n")
        self._stream.flush()

    def rewrite(self, lines: Iterable[str]) -> None:
        """Replace the file's records by ``lines`` (written to a temporary file, then moved
        over the file, so an interruption leaves the old records or the new ones)."""
        if self._stream is None:
            raise RuntimeError(f"{self.path} is not open: use RecordFile as a context manager")
        self.lines = list(lines)
        if any("\n" in line or "\r" in line for line in self.lines):
            raise ValueError("a record must be one line")
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(line + "\n" for line in self.lines), encoding="utf-8")
        self._stream.close()
        tmp.replace(self.path)
        self._stream = self.path.open("a", encoding="utf-8", newline="")

    def _complete_lines(self) -> list[str]:
        """The file's complete lines, after truncating a last line cut short."""
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            with self.path.open("r+b") as f:
                f.truncate(end)
        return data[:end].decode("utf-8").splitlines()

    def _write_owner(self) -> None:
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "command": " ".join(sys.argv),
        }
        tmp = self._owner.with_name(self._owner.name + ".tmp")
        tmp.write_text(json.dumps(record) + "\n")
        tmp.replace(self._owner)

    def _read_owner(self) -> dict:
        try:
            return json.loads(self._owner.read_text())
        except (OSError, ValueError):
            return {}

    def _release(self) -> None:
        self._owner.unlink(missing_ok=True)
        self._lock.release()


def spec_path(path: str | Path) -> Path:
    """Where the spec of the run writing ``path`` is saved: ``path`` + ``.spec.json``."""
    return Path(f"{path}.spec.json")


def cell(value: Any) -> str:
    """A CSV cell on one line: "" for None, ``repr`` for floats (which reads back exactly),
    compact JSON for lists and dicts, newlines of text as spaces."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, list | dict):
        return json.dumps(value, separators=(",", ":"))
    return " ".join(str(value).splitlines())


class ResultsTable:
    """A resumable table of rows in a :class:`RecordFile` (a context manager).

    Args:
        path: the file; JSON lines if it ends in ``.jsonl``, else CSV.
        columns: the CSV's columns (its header), in order; JSON lines take any keys.
        key: the columns that identify a row (a rerun skips the keys already there).
        spec: what the run is (plain JSON types), saved as ``FILE.spec.json`` by the first
            run; a later run with another spec is refused with ValueError. None: no spec.
        what: the run's name in error messages ("sweep", "study", ...).

    Entering takes the lock (:class:`FileInUseError` if another process holds it), cuts off a
    last line cut short, checks the spec and the header (ValueError), saves the spec and
    writes the header of a new file, and reads the rows. CSV rows are dicts of cells (text);
    JSON-lines rows are the decoded objects. A key holds the cells of the key columns (CSV,
    as :func:`cell` writes them) or their values (JSON lines).
    """

    def __init__(
        self,
        path: str | Path,
        columns: Sequence[str] | None = None,
        *,
        key: Sequence[str] = (),
        spec: Mapping[str, Any] | None = None,
        what: str = "run",
    ) -> None:
        self.path = Path(path)
        self.jsonl = self.path.suffix == ".jsonl"
        if not self.jsonl and not columns:
            raise ValueError(f"{self.path}: a CSV table needs its columns")
        self.columns = tuple(columns) if columns else None
        missing = [k for k in key if self.columns is not None and k not in self.columns]
        if missing:
            raise ValueError(f"key column(s) {missing} are not among the columns")
        self.key = tuple(key)
        self.spec = None if spec is None else json.loads(json.dumps(spec))  # as saved
        self.what = what
        self.rows: list[dict[str, Any]] = []
        self._index: dict[tuple, dict[str, Any]] = {}
        self._records = RecordFile(self.path)

    def __enter__(self) -> Self:
        self._records.__enter__()
        try:
            self._claim()
        except BaseException:
            self._records.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._records.__exit__(kind, error, traceback)

    def key_of(self, row: Mapping[str, Any]) -> tuple:
        """The key of a row (or of a mapping holding at least the key columns)."""
        if self.jsonl:
            return tuple(row[c] for c in self.key)
        return tuple(cell(row[c]) for c in self.key)

    def get(self, key: Mapping[str, Any]) -> dict[str, Any] | None:
        """The row with the key of ``key`` (a mapping of the key columns), None if absent."""
        return self._index.get(self.key_of(key))

    def missing(self, keys: Iterable[Mapping[str, Any]]) -> int:
        """How many distinct keys of ``keys`` have no row yet."""
        return len({self.key_of(k) for k in keys} - set(self._index))

    def append(self, row: Mapping[str, Any]) -> dict[str, Any]:
        """Write one row and flush it; returns it as a rerun reads it back. A CSV row must hold
        every column (and no other)."""
        if self.jsonl:
            line = json.dumps(dict(row))
            read = json.loads(line)
        else:
            if set(row) != set(self.columns):
                raise ValueError(
                    f"a row of {self.path} has columns {sorted(row)}, expected {list(self.columns)}"
                )
            cells = [cell(row[c]) for c in self.columns]
            line = _csv_line(cells)
            read = dict(zip(self.columns, cells, strict=True))
        self._records.append(line)
        self._add(read)
        return read

    def retain(self, keep: Callable[[dict[str, Any]], bool]) -> None:
        """Keep only the rows for which ``keep(row)`` is true (the file is rewritten whole)."""
        kept = [row for row in self.rows if keep(row)]
        lines = (
            [json.dumps(r) for r in kept]
            if self.jsonl
            else [
                _csv_line(self.columns),
                *(_csv_line(r[c] for c in self.columns) for r in kept),
            ]
        )
        self._records.rewrite(lines)
        self.rows, self._index = [], {}
        for row in kept:
            self._add(row)

    def frame(self) -> pd.DataFrame:
        """The rows as a DataFrame (CSV cells that are all numbers become numbers)."""
        return _frame(self.rows, self.columns, self.jsonl)

    def _claim(self) -> None:
        saved = spec_path(self.path)
        if self.spec is not None and saved.exists() and json.loads(saved.read_text()) != self.spec:
            raise ValueError(
                f"{self.path} belongs to another {self.what} (see {saved}); choose another output"
            )
        lines = self._records.lines
        if not self.jsonl and lines:
            header = tuple(next(csv.reader(lines[:1])))
            if header != self.columns:
                raise ValueError(
                    f"{self.path} has other columns than this {self.what} ({list(header)}, "
                    f"expected {list(self.columns)}); choose another output or move it away"
                )
        if self.spec is not None and not saved.exists():
            tmp = saved.with_name(saved.name + ".tmp")
            tmp.write_text(json.dumps(self.spec, indent=2) + "\n")
            tmp.replace(saved)
        if not self.jsonl and not lines:
            self._records.append(_csv_line(self.columns))
        for row in _parse(lines, self.jsonl):
            self._add(row)

    def _add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if self.key:
            self._index[self.key_of(row)] = row


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results table without taking its lock or writing to it (none if the file
    does not exist); a last line cut short is left out."""
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    return _parse(text[: text.rfind("\n") + 1].splitlines(), path.suffix == ".jsonl")


def read_frame(path: str | Path) -> pd.DataFrame:
    """:func:`read_rows` as a DataFrame."""
    path = Path(path)
    jsonl = path.suffix == ".jsonl"
    columns = None
    if not jsonl and path.exists():
        with path.open(newline="", encoding="utf-8") as f:
            columns = next(csv.reader(f), None)
    return _frame(read_rows(path), columns, jsonl)


def _parse(lines: Sequence[str], jsonl: bool) -> list[dict[str, Any]]:
    if jsonl:
        return [json.loads(line) for line in lines if line.strip()]
    return list(csv.DictReader(lines))


def cells_frame(
    rows: Sequence[Mapping[str, str]], columns: Sequence[str] | None = None
) -> pd.DataFrame:
    """CSV rows (dicts of cells) as a DataFrame: a column whose cells are all numbers or empty
    becomes numbers (empty cells NaN; ``repr`` floats read back exactly), others stay text."""
    import pandas as pd

    frame = pd.DataFrame.from_records(list(rows), columns=columns)
    for name in frame.columns:
        cells = frame[name].replace("", None)
        try:
            numbers = pd.to_numeric(cells)
        except (ValueError, TypeError):
            continue
        if numbers.dtype.kind == "f":
            # pandas' parser is not correctly rounded (it reads some repr floats one unit in
            # the last place off); Python's float() is
            numbers = pd.Series(
                [np.nan if c is None else float(c) for c in cells], index=cells.index
            )
        frame[name] = numbers
    return frame


def _frame(rows: list[dict[str, Any]], columns: Sequence[str] | None, jsonl: bool) -> pd.DataFrame:
    if jsonl:
        import pandas as pd

        return pd.DataFrame.from_records(rows)
    return cells_frame(rows, columns)


def _csv_line(cells: Iterable[str]) -> str:
    """One CSV row as a line (cells hold no newlines)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow(cells)
    return buffer.getvalue()
