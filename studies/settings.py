"""Settings given as text, ``KEY=VALUE``, typed by the fields of a parameters dataclass.

``catapult launch --set``, ``catapult sweep --set`` and ``--param`` and the sweeps' spec files
all read their values here. A key must be a field of the scene's parameters (``BeamParams``,
``YParams``) or one of the extra names a caller allows (the sweep's actions); its value becomes
the field's type, taken from the dataclass's type hints:

* ``float``: any number (``2.5``, ``1e-3``); ``int``: an integer, or a float within 1e-9 of
  one (the points of a range); ``bool``: ``true`` or ``false``; ``str``: the text as given;
* a field typed ``T | None`` also takes ``none`` (the field's "not set").

A key that is no field, or a value that is not of the field's type, raises ValueError naming the
key and what it takes. Whether a value is in range is for the dataclass to check (its
``with_values``), which names the field and its allowed range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields
from types import NoneType, UnionType
from typing import Any, get_args, get_origin, get_type_hints

from physics.extras import requires_extra

__all__ = ["Kind", "coerce", "field_kinds", "parse_settings", "split_pair"]

KINDS = (float, int, bool, str, tuple)  # tuple: of floats, e.g. a vector in m/s


class Kind(tuple):
    """A field's value type (float, int, bool, str or tuple of floats) and whether it may be
    None."""

    __slots__ = ()

    def __new__(cls, kind: type, optional: bool = False) -> Kind:
        return super().__new__(cls, (kind, optional))

    @property
    def type(self) -> type:
        return self[0]

    @property
    def optional(self) -> bool:
        return self[1]

    def describe(self) -> str:
        """What the field takes, for error messages."""
        text = {
            bool: "true or false",
            int: "an integer",
            float: "a number",
            str: "text",
            tuple: "numbers separated by commas",
        }[self.type]
        return f"{text}, or none" if self.optional else text


def field_kinds(params: type, extra: Mapping[str, type] | None = None) -> dict[str, Kind]:
    """Field name -> :class:`Kind` of the dataclass ``params`` (from its type hints), after the
    ``extra`` names (e.g. actions) and their types."""
    hints = get_type_hints(params)
    kinds = {name: Kind(kind) for name, kind in (extra or {}).items()}
    for f in fields(params):
        hint, optional = hints[f.name], False
        if isinstance(hint, UnionType):  # ``float | None``
            args = get_args(hint)
            optional = NoneType in args
            rest = [a for a in args if a is not NoneType]
            hint = rest[0] if len(rest) == 1 else hint
        if get_origin(hint) is tuple and set(get_args(hint)) == {float}:
            hint = tuple
        if hint not in KINDS:
            raise TypeError(f"{params.__name__}.{f.name}: unsupported settings type {hint!r}")
        kinds[f.name] = Kind(hint, optional)
    return kinds


def split_pair(text: str, option: str = "--set") -> tuple[str, str]:
    """``KEY=VALUE`` to ``(KEY, VALUE)``, both stripped; ValueError naming ``option`` if the
    text is not of that form."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise ValueError(f"{option} expects KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def parse_yaml_pairs(pairs: Sequence[str], option: str) -> dict[str, Any]:
    """``KEY=VALUE`` strings to a dict, each value read as YAML (``yaw=true``,
    ``pull_range=[0.03, 0.2]``, ``fidelity=full``, ``learning_rate=3e-4``): keyword arguments of
    an env or an algorithm, which no params dataclass types. ValueError naming ``option`` for
    text not of that form."""
    with requires_extra("rl"):
        import yaml

    split = (split_pair(text, option) for text in pairs)
    return {key: yaml.safe_load(value) for key, value in split}


def coerce(name: str, kind: Kind | type, value: Any) -> Any:
    """``value`` (a value or its text) as the type of ``kind``; ValueError naming ``name`` and
    what it takes if it is not one. An int may be given as a float within 1e-9 of an integer."""
    kind = kind if isinstance(kind, Kind) else Kind(kind)
    if isinstance(value, str) and kind.type is not str:
        value = _parse(name, kind, value.strip())
    if value is None and kind.optional:
        return None
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if kind.type is bool and isinstance(value, bool):
        return value
    if kind.type is int and number and math.isfinite(value):
        if abs(value - round(value)) <= 1e-9 * max(1.0, abs(value)):
            return int(round(value))
    if kind.type is float and number:
        return float(value)
    if kind.type is str and isinstance(value, str):
        return value
    if kind.type is tuple and isinstance(value, list | tuple):
        if all(isinstance(c, int | float) and not isinstance(c, bool) for c in value):
            return tuple(float(c) for c in value)
    raise ValueError(f"{name} takes {kind.type.__name__} values, got {value!r}: {kind.describe()}")


def parse_settings(
    pairs: Iterable[str],
    params: type,
    option: str = "--set",
    extra: Mapping[str, type] | None = None,
) -> dict[str, Any]:
    """``KEY=VALUE`` strings to the typed values of fields of ``params`` (and ``extra`` names),
    key -> value; a later pair of a key replaces an earlier one. ValueError for a pair not of
    that form, a key that is no field (listing the fields) or a value of the wrong type."""
    kinds = field_kinds(params, extra)
    out: dict[str, Any] = {}
    for pair in pairs:
        key, raw = split_pair(pair, option)
        if key not in kinds:
            raise ValueError(
                f"unknown {option} key {key!r} for {params.__name__}; valid: {', '.join(kinds)}"
            )
        out[key] = coerce(key, kinds[key], raw)
    return out


def _parse(name: str, kind: Kind, text: str) -> Any:
    if kind.optional and text.lower() == "none":
        return None
    if kind.type is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"{name} takes true or false, got {text!r}")
        return text.lower() == "true"
    try:
        if kind.type is tuple:
            return tuple(float(part) for part in text.strip("()[]").split(","))
        return float(text)
    except ValueError:
        raise ValueError(
            f"{name} takes {kind.type.__name__} values, got {text!r}: {kind.describe()}"
        ) from None
