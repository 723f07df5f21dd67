"""Input validators that fail early with a ValueError naming the field and the allowed range.

Every public constructor and solver entry point checks its arguments with these helpers, so a
bad value is reported where it enters rather than as a NaN deep inside a solve.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def _as_real(field: str, value: object, requirement: str) -> float:
    """Convert a real scalar to float; bools, strings and complex numbers are rejected."""
    is_real_scalar = isinstance(value, numbers.Real) or (
        isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"
    )
    if isinstance(value, bool | np.bool_) or not is_real_scalar:
        raise ValueError(f"{field} must be {requirement}, got {value!r}")
    return float(value)  # type: ignore[arg-type]  # a real scalar, checked above


def check_finite(field: str, value: float) -> float:
    """Return ``float(value)`` if it is a finite real number."""
    requirement = "a finite real number"
    x = _as_real(field, value, requirement)
    if not math.isfinite(x):
        raise ValueError(f"{field} must be {requirement}, got {x!r}")
    return x


def check_positive(field: str, value: float) -> float:
    """Return ``float(value)`` if it is finite and strictly positive."""
    requirement = "a positive finite number"
    x = _as_real(field, value, requirement)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{field} must be {requirement}, got {x!r}")
    return x


def check_nonnegative(field: str, value: float) -> float:
    """Return ``float(value)`` if it is finite and >= 0."""
    requirement = "a non-negative finite number"
    x = _as_real(field, value, requirement)
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueError(f"{field} must be {requirement}, got {x!r}")
    return x


def check_range(
    field: str,
    value: float,
    lo: float,
    hi: float,
    *,
    lo_inclusive: bool = True,
    hi_inclusive: bool = True,
) -> float:
    """Return ``float(value)`` if it is finite and lies in the interval from ``lo`` to ``hi``.

    Bounds are inclusive unless ``lo_inclusive``/``hi_inclusive`` is False; the message writes
    the interval in bracket notation, e.g. ``(-1, 0.5]``.
    """
    interval = f"{'[' if lo_inclusive else '('}{lo:g}, {hi:g}{']' if hi_inclusive else ')'}"
    requirement = f"in {interval}"
    x = _as_real(field, value, requirement)
    above_lo = x >= lo if lo_inclusive else x > lo
    below_hi = x <= hi if hi_inclusive else x < hi
    if not (math.isfinite(x) and above_lo and below_hi):
        raise ValueError(f"{field} must be {requirement}, got {x!r}")
    return x


def check_int_at_least(field: str, value: int, minimum: int) -> int:
    """Return ``int(value)`` if it is an integer >= ``minimum``.

    Bools are rejected (``True`` is not a count); an integral float such as ``4.0`` is accepted.
    """
    requirement = f"an integer >= {minimum}"
    if isinstance(value, bool | np.bool_):
        raise ValueError(f"{field} must be {requirement}, got {value!r}")
    if isinstance(value, numbers.Integral):
        n = int(value)
    else:
        x = _as_real(field, value, requirement)
        if not (math.isfinite(x) and x.is_integer()):
            raise ValueError(f"{field} must be {requirement}, got {x!r}")
        n = int(x)
    if n < minimum:
        raise ValueError(f"{field} must be {requirement}, got {n}")
    return n


def _format_shape(shape: tuple[int | None, ...]) -> str:
    """Render an expected shape with ``any`` for free dimensions, e.g. ``(any, 3)``."""
    dims = ["any" if d is None else str(d) for d in shape]
    return f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"


def check_finite_array(
    field: str, value: object, shape: tuple[int | None, ...] | None = None
) -> np.ndarray:
    """Return a float64 copy of ``value`` after checking its shape and that every entry is finite.

    ``shape`` gives the expected dimensions; ``None`` in it accepts any size along that axis,
    and ``shape=None`` accepts any shape.
    """
    try:
        raw = np.asarray(value)
    except ValueError as exc:  # ragged nested sequences
        raise ValueError(f"{field} must be a rectangular array of real numbers") from exc
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{field} must be an array of real numbers, got dtype {raw.dtype}")
    arr = np.array(raw, dtype=np.float64, copy=True)
    if shape is not None:
        matches = arr.ndim == len(shape) and all(
            d is None or d == n for d, n in zip(shape, arr.shape, strict=True)
        )
        if not matches:
            raise ValueError(
                f"{field} must have shape {_format_shape(shape)}, got shape {arr.shape}"
            )
    if arr.ndim == 0 and not np.isfinite(arr):
        raise ValueError(f"{field} must be finite (no NaN or inf), got {float(arr)!r}")
    finite = np.isfinite(arr)
    if not finite.all():
        bad = np.argwhere(~finite)
        index = tuple(int(i) for i in bad[0])
        where = f"entry {index[0]}" if arr.ndim == 1 else f"entry {index}" if index else "value"
        raise ValueError(
            f"{field} must be finite (no NaN or inf); {where} is {float(arr[index])!r}"
        )
    return arr
