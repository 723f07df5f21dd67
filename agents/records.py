"""Append-only record files of resumable runs: one record per line, one writer at a time.

The comparison of aiming methods (``results.jsonl``, :mod:`studies.aiming`) and the sweeps of
``studies.sweep`` (CSV files) both keep what they computed in such a file and skip it when
rerun. :class:`RecordFile` is what they share:

* a lock (``filelock``, on ``FILE.lock``) held for the whole run, so a second run on the same
  file, e.g. a ``--resume`` started while the first still runs, stops at once with
  :class:`FileInUseError` naming the other process (from ``FILE.lock.json``, written by the
  holder) instead of computing and appending the same records twice. The operating system
  releases the lock of a process that dies, even by SIGKILL;
* a last line without its newline (a write cut short by an interruption) is cut off the file
  before anything is appended, so the next record starts on a line of its own;
* every record is written as one line and flushed at once.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import TextIO

from filelock import FileLock, Timeout

__all__ = ["FileInUseError", "RecordFile"]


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
