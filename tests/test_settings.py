"""studies.settings: ``KEY=VALUE`` text typed by the parameter dataclasses' fields."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from physics.scenes.beam import BeamParams
from physics.scenes.ycatapult import YParams
from studies.settings import coerce, field_kinds, parse_settings, split_pair


@dataclass(frozen=True)
class Params:
    length: float = 1.0
    nodes: int = 10
    drag: bool = False
    scheme: str = "newmark"
    tolerance: float | None = None


def test_values_take_their_fields_types():
    pairs = ["length=2", "nodes=30", "drag=TRUE", "scheme=implicit_euler", "tolerance=1e-6"]
    assert parse_settings(pairs, Params) == {
        "length": 2.0,
        "nodes": 30,
        "drag": True,
        "scheme": "implicit_euler",
        "tolerance": 1e-6,
    }
    typed = parse_settings(pairs, Params)
    assert type(typed["length"]) is float and type(typed["nodes"]) is int
    assert parse_settings(["tolerance=none", "nodes=12.0", "nodes=13"], Params) == {
        "tolerance": None,
        "nodes": 13,  # a later pair replaces an earlier one
    }


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("nodes=2.5", r"nodes takes int values, got 2.5: an integer"),
        ("drag=yes", r"drag takes true or false, got 'yes'"),
        ("length=long", r"length takes float values, got 'long': a number"),
        ("length=none", r"length takes float values, got 'none': a number"),
        ("width=1", r"unknown --set key 'width' for Params; valid: length, nodes, drag"),
        ("nodes", r"--set expects KEY=VALUE, got 'nodes'"),
        ("=3", r"--set expects KEY=VALUE"),
    ],
)
def test_bad_pairs_name_the_key_and_what_it_takes(pair, message):
    with pytest.raises(ValueError, match=message):
        parse_settings([pair], Params)


def test_the_scenes_params_have_only_supported_types():
    for params in (BeamParams, YParams):
        kinds = field_kinds(params, extra={"pull": float})
        assert next(iter(kinds)) == "pull"
        assert kinds["adaptive_tolerance"].optional and kinds["adaptive_tolerance"].type is float
        assert kinds["drag"].type is bool and kinds["scheme"].type is str
    settings = parse_settings(["n_nodes=20", "material=wood", "drag=true"], BeamParams)
    assert BeamParams().with_values(**settings).n_nodes == 20


def test_split_and_coerce():
    assert split_pair(" dt = 1e-3 ", "--param") == ("dt", "1e-3")
    with pytest.raises(ValueError, match="--param expects KEY=VALUE"):
        split_pair("dt=", "--param")
    assert coerce("n", int, 4.0000000001) == 4
    with pytest.raises(ValueError, match="n takes int values"):
        coerce("n", int, float("inf"))
    with pytest.raises(ValueError, match="flag takes bool values"):
        coerce("flag", bool, 1)


def test_a_vector_setting_takes_comma_separated_numbers():
    assert parse_settings(["wind=2.5, -1,0"], YParams) == {"wind": (2.5, -1.0, 0.0)}
    assert coerce("wind", field_kinds(YParams)["wind"], [1, 2, 0]) == (1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="wind takes tuple values"):
        parse_settings(["wind=east"], YParams)
