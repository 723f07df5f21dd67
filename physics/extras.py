"""Imports of optional libraries that name the extra to install when one is missing.

The core of this package (``physics``) needs only numpy, scipy and numba. The layers above it
import libraries that come with optional extras of ``elastic-catapult`` (pyproject.toml):
``plot`` (matplotlib, plotly), ``env`` (gymnasium), ``rl`` (stable-baselines3, torch, pyyaml,
rl-zoo3), ``cluster`` (dask.distributed). They import them inside :func:`requires_extra`::

    with requires_extra("env"):
        import gymnasium as gym

so that a missing library stops with the pip command that installs it instead of a bare
``No module named 'gymnasium'``. This module imports none of them.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

DISTRIBUTION = "elastic-catapult"


class MissingExtraError(ModuleNotFoundError):
    """An optional library is not installed; the message names the extra that brings it.

    Attributes:
        extra: the extra to install. missing: the original error. name: the missing module.
    """

    def __init__(self, extra: str, missing: ModuleNotFoundError) -> None:
        message = f"{missing.msg}; it comes with the {extra!r} extra: {install_hint(extra)}"
        super().__init__(message, name=missing.name, path=missing.path)
        self.extra, self.missing = extra, missing

    def __reduce__(self) -> tuple[type[MissingExtraError], tuple[str, ModuleNotFoundError]]:
        return type(self), (self.extra, self.missing)  # for errors sent back by worker processes


def install_hint(extra: str) -> str:
    """The pip command that installs ``extra`` of this package."""
    return f'pip install "{DISTRIBUTION}[{extra}]"'


@contextmanager
def requires_extra(extra: str) -> Iterator[None]:
    """Run the imports in the ``with`` block; a module they miss raises
    :class:`MissingExtraError` (a :class:`ModuleNotFoundError`, so an :class:`ImportError`) for
    that module, whose message names ``extra`` and how to install it."""
    try:
        yield
    except MissingExtraError:
        raise
    except ModuleNotFoundError as exc:
        raise MissingExtraError(extra, exc) from exc
