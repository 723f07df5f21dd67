"""Rod cross sections: area, second moments of area and torsion constant (SI units).

Convention: the section lies in the plane of the material directors m1, m2 (perpendicular to
the centreline tangent). ``I1`` is the second moment of area for bending that moves the
centreline along m1, i.e. I1 = integral of (coordinate along m1)^2 dA, which is the bending
about the m2 axis; ``I2`` is the same along m2. The bending stiffnesses are E*I1 and E*I2,
the twisting stiffness is G*J, and ``polar`` = I1 + I2 gives the rotational inertia per unit
length about the centreline, density * polar (kg m).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from physics.validation import check_nonnegative, check_positive


class Section(ABC):
    """A cross section; lengths in m, areas in m^2, second moments in m^4."""

    @property
    @abstractmethod
    def area(self) -> float:
        """Cross-sectional area (m^2)."""

    @property
    @abstractmethod
    def I1(self) -> float:
        """Second moment of area for bending along m1 (m^4)."""

    @property
    @abstractmethod
    def I2(self) -> float:
        """Second moment of area for bending along m2 (m^4)."""

    @property
    @abstractmethod
    def J(self) -> float:
        """Saint-Venant torsion constant (m^4)."""

    @property
    def polar(self) -> float:
        """Polar second moment I1 + I2 (m^4), for rotational inertia about the centreline."""
        return self.I1 + self.I2


@dataclass(frozen=True)
class SolidCircle(Section):
    """Solid circular section of the given radius (m)."""

    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", check_positive("radius", self.radius))

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def I1(self) -> float:
        return math.pi * self.radius**4 / 4.0

    @property
    def I2(self) -> float:
        return self.I1

    @property
    def J(self) -> float:
        # For a circle the torsion constant equals the polar moment (no warping).
        return math.pi * self.radius**4 / 2.0


@dataclass(frozen=True)
class HollowCircle(Section):
    """Circular tube with outer radius ``r_out`` and inner radius ``r_in`` (m), r_out > r_in."""

    r_out: float
    r_in: float

    def __post_init__(self) -> None:
        r_out = check_positive("r_out", self.r_out)
        r_in = check_nonnegative("r_in", self.r_in)
        if not r_in < r_out:
            raise ValueError(f"r_in must be smaller than r_out, got r_in={r_in!r}, r_out={r_out!r}")
        object.__setattr__(self, "r_out", r_out)
        object.__setattr__(self, "r_in", r_in)

    @property
    def area(self) -> float:
        return math.pi * (self.r_out**2 - self.r_in**2)

    @property
    def I1(self) -> float:
        return math.pi * (self.r_out**4 - self.r_in**4) / 4.0

    @property
    def I2(self) -> float:
        return self.I1

    @property
    def J(self) -> float:
        return math.pi * (self.r_out**4 - self.r_in**4) / 2.0


@dataclass(frozen=True)
class Rectangle(Section):
    """Solid rectangle: ``thickness`` (m) lies along m1, ``width`` (m) along m2.

    Bending along m1 flexes the rod through its thickness, so I1 = width * thickness^3 / 12.
    """

    width: float
    thickness: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "width", check_positive("width", self.width))
        object.__setattr__(self, "thickness", check_positive("thickness", self.thickness))

    @property
    def area(self) -> float:
        return self.width * self.thickness

    @property
    def I1(self) -> float:
        return self.width * self.thickness**3 / 12.0

    @property
    def I2(self) -> float:
        return self.thickness * self.width**3 / 12.0

    @property
    def J(self) -> float:
        """Torsion constant J = a b^3 (1/3 - 0.21 (b/a) (1 - b^4 / (12 a^4))) (m^4).

        a >= b are the long and short sides. This is Roark's Formulas for Stress and Strain,
        Table 10.7 (solid rectangle), rewritten from half-sides to full sides; it is within
        0.5 % of the exact Saint-Venant series for every aspect ratio.
        """
        a = max(self.width, self.thickness)
        b = min(self.width, self.thickness)
        r = b / a
        return a * b**3 * (1.0 / 3.0 - 0.21 * r * (1.0 - r**4 / 12.0))
