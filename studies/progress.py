"""Progress bars on stderr with an ETA (tqdm), shared by the sweeps, studies and comparisons.

A :class:`ProgressBar` is created disabled or enabled; work is announced with :meth:`expect`
(the total may grow as a run discovers more of it, e.g. a study's sweeps one after another)
and counted with :meth:`advance`, or both at once with :meth:`update` for callbacks that report
``(label, done, total)``; :meth:`note` prints a line above the bar. A disabled bar draws nothing
and costs nothing.
"""

from __future__ import annotations

import sys
from typing import Any


class ProgressBar:
    """A tqdm bar named ``name`` counting ``unit`` s, drawn on stderr when ``enabled``."""

    def __init__(self, name: str, unit: str, enabled: bool = True) -> None:
        self.name, self.unit, self.enabled = name, unit, enabled
        self._bar: Any = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    @property
    def count(self) -> int:
        """Units done so far."""
        return 0 if self._bar is None else int(self._bar.n)

    def expect(self, n: int) -> None:
        """``n`` more units to do (the bar appears with the first work announced)."""
        bar = self._tqdm() if n or self._bar is not None else None
        if bar is not None:
            bar.total = (bar.total or 0) + n
            bar.refresh()

    def advance(self, label: str = "", n: int = 1) -> None:
        """``n`` more units done; ``label`` (e.g. the current study) is shown beside the bar."""
        bar = self._tqdm() if n or self._bar is not None else None
        if bar is not None:
            if label:
                bar.set_postfix_str(label, refresh=False)
            bar.update(n)

    def note(self, message: str) -> None:
        """A line of text on stderr above the bar (through tqdm, so the bar stays whole)."""
        if self.enabled:
            from tqdm import tqdm

            tqdm.write(message, file=sys.stderr)

    def update(self, label: str, done: int, total: int) -> None:
        """``done`` of ``total`` units (a callback's report)."""
        bar = self._tqdm()
        if bar is not None:
            bar.total = total
            bar.set_postfix_str(label, refresh=False)
            bar.update(done - bar.n)

    def _tqdm(self) -> Any:
        if self.enabled and self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=0, desc=self.name, unit=self.unit, file=sys.stderr)
        return self._bar
