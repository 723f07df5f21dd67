"""Isotropic linear-elastic materials for rods, with cited preset values.

All quantities are SI: moduli in Pa, density in kg/m^3, strains dimensionless. ``yield_strain``
is the strain at which the linear-elastic model stops being trustworthy (yield for metals,
rupture for wood, rated stretch for rubber); it is a reporting limit, not used by the solver.
"""

from __future__ import annotations

from dataclasses import dataclass

from physics.validation import check_positive, check_range


@dataclass(frozen=True)
class Material:
    """An isotropic material: Young's modulus E (Pa), density (kg/m^3), Poisson ratio nu."""

    name: str
    youngs_modulus: float
    density: float
    poisson_ratio: float
    yield_strain: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.source, str):
            raise ValueError(f"source must be a string, got {self.source!r}")
        # Frozen dataclass: normalise the stored values to plain floats after validation.
        validated = {
            "youngs_modulus": check_positive("youngs_modulus", self.youngs_modulus),
            "density": check_positive("density", self.density),
            # 0.5 is allowed: rubber is modelled as (nearly) incompressible.
            "poisson_ratio": check_range(
                "poisson_ratio", self.poisson_ratio, -1.0, 0.5, lo_inclusive=False
            ),
        }
        if self.yield_strain is not None:
            validated["yield_strain"] = check_positive("yield_strain", self.yield_strain)
        for key, value in validated.items():
            object.__setattr__(self, key, value)

    @property
    def shear_modulus(self) -> float:
        """Shear modulus G = E / (2 (1 + nu)) in Pa."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


STEEL = Material(
    name="steel",
    youngs_modulus=200e9,
    density=7850.0,
    poisson_ratio=0.30,
    yield_strain=250e6 / 200e9,
    source="Structural steel ASTM A36, typical ASM/MatWeb values: E 200 GPa, 7850 kg/m^3, "
    "nu 0.30, yield strength 250 MPa (yield_strain = 250 MPa / E)",
)

ALUMINIUM = Material(
    name="aluminium",
    youngs_modulus=68.9e9,
    density=2700.0,
    poisson_ratio=0.33,
    yield_strain=276e6 / 68.9e9,
    source="Aluminium 6061-T6, ASM Aerospace Specification Metals / MatWeb: E 68.9 GPa, "
    "2700 kg/m^3, nu 0.33, tensile yield strength 276 MPa (yield_strain = 276 MPa / E)",
)

TITANIUM = Material(
    name="titanium",
    youngs_modulus=113.8e9,
    density=4430.0,
    poisson_ratio=0.342,
    yield_strain=880e6 / 113.8e9,
    source="Titanium Ti-6Al-4V (Grade 5, annealed), ASM Aerospace Specification Metals / "
    "MatWeb: E 113.8 GPa, 4430 kg/m^3, nu 0.342, tensile yield strength 880 MPa "
    "(yield_strain = 880 MPa / E)",
)

# Sugar maple along the grain at 12 % moisture content. The handbook gives specific gravity
# 0.63 on oven-dry mass, so density = 0.63 * 1000 kg/m^3 * 1.12 (moisture) ~ 705 kg/m^3.
WOOD = Material(
    name="wood",
    youngs_modulus=12.6e9,
    density=705.0,
    poisson_ratio=0.424,
    yield_strain=109e6 / 12.6e9,
    source="Sugar maple (Acer saccharum), clear wood at 12% MC, Forest Products Laboratory "
    "Wood Handbook FPL-GTR-190 (2010): MOE 12.6 GPa, MOR 109 MPa, specific gravity 0.63 "
    "(Table 5-3a); nu_LR 0.424 (Table 5-2); yield_strain = MOR / MOE",
)

LATEX = Material(
    name="latex",
    youngs_modulus=1.5e6,
    density=950.0,
    poisson_ratio=0.499,
    yield_strain=5.0,
    source="Natural latex rubber, typical published data: small-strain E ~1.5 MPa, "
    "~950 kg/m^3, nearly incompressible (nu 0.499); elongation at break ~600%; "
    "yield_strain = rated working stretch of 500% as engineering strain",
)

SEED_STEEL = Material(
    name="seed_steel",
    youngs_modulus=200e9,
    density=7500.0,
    poisson_ratio=0.3,
    yield_strain=1.0e9 / 200e9,
    source="seed paper, section II.A (E, density); nu 0.3 and a 1 GPa yield strength are "
    "assumed, typical of tempered carbon spring steel: the seed gives neither",
)

MATERIALS: dict[str, Material] = {
    m.name: m for m in (STEEL, ALUMINIUM, TITANIUM, WOOD, LATEX, SEED_STEEL)
}


def get_material(name: str) -> Material:
    """Look up a preset by name (case and surrounding whitespace are ignored)."""
    key = name.strip().lower() if isinstance(name, str) else None
    if key not in MATERIALS:
        raise ValueError(
            f"material name must be one of {', '.join(sorted(MATERIALS))}, got {name!r}"
        )
    return MATERIALS[key]
