"""Section properties against hand values, material presets, and early input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physics.materials import (
    LATEX,
    MATERIALS,
    SEED_STEEL,
    STEEL,
    Material,
    get_material,
)
from physics.sections import HollowCircle, Rectangle, Section, SolidCircle
from physics.validation import (
    check_finite_array,
    check_int_at_least,
    check_positive,
    check_range,
)

BAD_POSITIVE = [0.0, -1.0, math.nan, math.inf, -math.inf]


def test_solid_circle_hand_values() -> None:
    sec = SolidCircle(radius=0.01)
    assert sec.area == pytest.approx(3.14159265e-4)
    assert sec.I1 == pytest.approx(7.85398163e-9)
    assert sec.I2 == pytest.approx(7.85398163e-9)
    assert sec.J == pytest.approx(1.57079633e-8)
    assert sec.polar == pytest.approx(1.57079633e-8)


def test_hollow_circle_hand_values() -> None:
    sec = HollowCircle(r_out=0.02, r_in=0.01)
    assert sec.area == pytest.approx(math.pi * 3e-4)
    assert sec.I1 == pytest.approx(math.pi * 15e-8 / 4)
    assert sec.I2 == pytest.approx(sec.I1)
    assert sec.J == pytest.approx(math.pi * 15e-8 / 2)


def test_hollow_circle_without_bore_is_solid() -> None:
    hollow, solid = HollowCircle(r_out=0.013, r_in=0.0), SolidCircle(radius=0.013)
    for name in ("area", "I1", "I2", "J", "polar"):
        assert getattr(hollow, name) == pytest.approx(getattr(solid, name), rel=1e-15)


def test_rectangle_hand_values() -> None:
    sec = Rectangle(width=0.02, thickness=0.005)
    assert sec.area == pytest.approx(1e-4)
    assert sec.I1 == pytest.approx(2.0833333e-10)  # 0.02 * 0.005^3 / 12, thickness along m1
    assert sec.I2 == pytest.approx(3.3333333e-9)  # 0.005 * 0.02^3 / 12
    # a = 0.02, b = 0.005: 0.02 * 0.005^3 * (1/3 - 0.21 * 0.25 * (1 - 0.25^4 / 12))
    assert sec.J == pytest.approx(7.0212604e-10)
    assert sec.polar == pytest.approx(sec.I1 + sec.I2)


def test_rectangle_j_is_symmetric_in_sides() -> None:
    assert Rectangle(0.02, 0.005).J == pytest.approx(Rectangle(0.005, 0.02).J, rel=1e-15)


def test_square_torsion_constant_matches_roark() -> None:
    a = 0.03
    assert Rectangle(width=a, thickness=a).J == pytest.approx(0.1406 * a**4, rel=0.01)


def test_sections_share_the_base_class() -> None:
    for sec in (SolidCircle(0.01), HollowCircle(0.02, 0.01), Rectangle(0.02, 0.005)):
        assert isinstance(sec, Section)
    with pytest.raises(TypeError):
        Section()  # type: ignore[abstract]


@pytest.mark.parametrize("bad", BAD_POSITIVE)
@pytest.mark.parametrize(
    ("factory", "field"),
    [
        (lambda v: SolidCircle(radius=v), "radius"),
        (lambda v: HollowCircle(r_out=v, r_in=0.0), "r_out"),
        (lambda v: Rectangle(width=v, thickness=0.01), "width"),
        (lambda v: Rectangle(width=0.01, thickness=v), "thickness"),
    ],
)
def test_sections_reject_non_positive_dimensions(factory, field: str, bad: float) -> None:
    with pytest.raises(ValueError, match=field):
        factory(bad)


@pytest.mark.parametrize("r_in", [-0.001, math.nan, math.inf])
def test_hollow_circle_rejects_bad_inner_radius(r_in: float) -> None:
    with pytest.raises(ValueError, match="r_in"):
        HollowCircle(r_out=0.02, r_in=r_in)


@pytest.mark.parametrize("r_in", [0.02, 0.03])
def test_hollow_circle_rejects_bore_not_smaller_than_outside(r_in: float) -> None:
    with pytest.raises(ValueError, match="r_in") as info:
        HollowCircle(r_out=0.02, r_in=r_in)
    assert "r_out" in str(info.value)


def test_material_presets_are_consistent() -> None:
    assert set(MATERIALS) == {"steel", "aluminium", "titanium", "wood", "latex", "seed_steel"}
    for key, mat in MATERIALS.items():
        assert mat.name == key
        assert mat.source
        assert get_material(key) is mat
    assert STEEL.yield_strain == pytest.approx(1.25e-3)
    assert SEED_STEEL.density == 7500.0 and SEED_STEEL.youngs_modulus == 200e9
    assert SEED_STEEL.source.startswith("seed paper, section II.A")


def test_shear_modulus() -> None:
    assert STEEL.shear_modulus == pytest.approx(200e9 / 2.6)
    assert LATEX.shear_modulus == pytest.approx(1.5e6 / 2.998)


def test_get_material_is_case_insensitive() -> None:
    assert get_material("  Steel ") is STEEL


def test_unknown_material_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="material name") as info:
        get_material("unobtainium")
    assert all(name in str(info.value) for name in MATERIALS)


def _material(**overrides: float | None) -> Material:
    fields = {"youngs_modulus": 1e9, "density": 1000.0, "poisson_ratio": 0.3}
    return Material(name="test", **{**fields, **overrides})


@pytest.mark.parametrize("bad", BAD_POSITIVE)
@pytest.mark.parametrize("field", ["youngs_modulus", "density", "yield_strain"])
def test_material_rejects_non_positive(field: str, bad: float) -> None:
    with pytest.raises(ValueError, match=field):
        _material(**{field: bad})


@pytest.mark.parametrize("nu", [-1.0, -1.5, 0.5000001, 0.6, math.nan, math.inf])
def test_material_rejects_poisson_ratio_out_of_range(nu: float) -> None:
    with pytest.raises(ValueError, match=r"poisson_ratio must be in \(-1, 0.5\]"):
        _material(poisson_ratio=nu)


def test_material_accepts_incompressible_limit() -> None:
    assert _material(poisson_ratio=0.5).shear_modulus == pytest.approx(1e9 / 3.0)


def test_material_rejects_empty_name() -> None:
    with pytest.raises(ValueError, match="name"):
        Material(name="", youngs_modulus=1e9, density=1000.0, poisson_ratio=0.3)


def test_validator_messages() -> None:
    with pytest.raises(ValueError, match=r"^E must be a positive finite number, got -1.0$"):
        check_positive("E", -1.0)
    with pytest.raises(ValueError, match=r"^alpha must be in \[20, 150\], got 5.0$"):
        check_range("alpha", 5.0, 20.0, 150.0)
    with pytest.raises(ValueError, match=r"^alpha must be in \(20, 150\], got 20.0$"):
        check_range("alpha", 20.0, 20.0, 150.0, lo_inclusive=False)
    points = np.zeros((5, 3))
    points[3, 1] = np.nan
    expected = r"^points must be finite \(no NaN or inf\); entry \(3, 1\) is nan$"
    with pytest.raises(ValueError, match=expected):
        check_finite_array("points", points)


def test_check_finite_array_shape_and_copy() -> None:
    source = [[1, 2, 3], [4, 5, 6]]
    arr = check_finite_array("points", source, (None, 3))
    assert arr.dtype == np.float64 and arr.shape == (2, 3)
    original = np.ones(3)
    assert check_finite_array("v", original, (3,)) is not original
    with pytest.raises(ValueError, match=r"points must have shape \(any, 3\), got shape \(2, 2\)"):
        check_finite_array("points", [[1, 2], [3, 4]], (None, 3))
    with pytest.raises(ValueError, match="points"):
        check_finite_array("points", ["a", "b"])


@pytest.mark.parametrize("bad", [True, 2.5, 1, math.nan, "3"])
def test_check_int_at_least_rejects(bad: object) -> None:
    with pytest.raises(ValueError, match="n_nodes must be an integer >= 2"):
        check_int_at_least("n_nodes", bad, 2)


def test_check_int_at_least_accepts_integral_values() -> None:
    assert check_int_at_least("n_nodes", np.int64(5), 2) == 5
    assert check_int_at_least("n_nodes", 4.0, 2) == 4
