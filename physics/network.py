"""Geometry and topology of a rod network: nodes, rods, joints, point masses and supports.

A *rod* is a chain of nodes joined by edges, with one cross section and one material. Rods share
nodes: a node used by two or more rods is a *joint*, one node with one set of degrees of freedom
(never duplicated coordinates). Positions are 3-D ``(x, y, z)`` or, in a planar network, ``(x, z)``;
z is up in both. Nothing here knows about energies or solvers; :class:`physics.model.Model` turns a
network into degrees of freedom and springs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physics.materials import Material
from physics.sections import Section
from physics.validation import check_finite_array, check_int_at_least, check_positive

STRETCH_LAWS = ("hookean", "neo_hookean")


@dataclass(frozen=True)
class Rod:
    """One rod of a network.

    Attributes:
        index: position of the rod in the network.
        nodes: node ids from the rod's start to its end.
        section: cross section (m).
        material: material (SI units).
        m1_hint: vector the first material director of the first edge is aligned with (3-D only).
        tension_only: a cable or band: its edges store no energy while slack.
        bending: False for a string modelled without bending or twisting stiffness.
        stretch_law: "hookean" or "neo_hookean" (rubber at large stretch); see
            :mod:`physics.stretching`.
    """

    index: int
    nodes: tuple[int, ...]
    section: Section
    material: Material
    m1_hint: tuple[float, float, float] | None
    tension_only: bool
    bending: bool
    stretch_law: str = "hookean"


@dataclass(frozen=True)
class Clamp:
    """A rod end held in position and orientation (``end`` is "start" or "end")."""

    rod: int
    end: str


@dataclass
class RodNetwork:
    """A network of elastic rods under construction.

    Args:
        planar: the scene stays in the vertical x-z plane: two coordinates per node, no twist.
    """

    planar: bool = False
    positions: list[np.ndarray] = field(default_factory=list)
    rods: list[Rod] = field(default_factory=list)
    joints: list[int] = field(default_factory=list)
    point_masses: dict[int, float] = field(default_factory=dict)
    clamps: list[Clamp] = field(default_factory=list)
    fixed_nodes: set[int] = field(default_factory=set)

    @property
    def dim(self) -> int:
        """Coordinates per node: 2 in a planar network, else 3."""
        return 2 if self.planar else 3

    @property
    def n_nodes(self) -> int:
        return len(self.positions)

    def add_node(self, position) -> int:
        """Add a free-standing node at ``position`` (m); returns its id."""
        return self._new_node(check_finite_array("position", position, (self.dim,)))

    def _new_node(self, position: np.ndarray) -> int:
        """Append a checked ``position`` as a node; returns its id."""
        self.positions.append(position)
        return len(self.positions) - 1

    def add_joint(self, position) -> int:
        """Add a node that two or more rods will share; checked when the model is built."""
        node = self.add_node(position)
        self.joints.append(node)
        return node

    def add_rod(
        self,
        *,
        section: Section,
        material: Material,
        points=None,
        start=None,
        end=None,
        n_nodes: int | None = None,
        m1_hint=None,
        tension_only: bool = False,
        bending: bool = True,
        stretch_law: str = "hookean",
    ) -> Rod:
        """Add a rod, either through explicit ``points`` or straight from ``start`` to ``end``.

        ``start`` and ``end`` are positions (m) or ids of existing nodes (joints). With ``points``
        the first/last point may be replaced by an existing node given as ``start``/``end``.
        """
        if points is not None:
            pts = check_finite_array("points", points, (None, self.dim))
            check_int_at_least("number of rod points", len(pts), 3)
        else:
            if start is None or end is None or n_nodes is None:
                raise ValueError("add_rod needs either points or start, end and n_nodes")
            check_int_at_least("n_nodes", n_nodes, 3)
            a = self._point(start, "start")
            b = self._point(end, "end")
            if np.linalg.norm(b - a) <= 0.0:
                raise ValueError("a rod's start and end must differ (rod length must be positive)")
            s = np.linspace(0.0, 1.0, n_nodes)[:, None]
            pts = a + s * (b - a)
        nodes = []
        # the points are checked above; a copy of them, so the nodes do not share the caller's
        for i, p in enumerate(np.array(pts, dtype=float)):
            if i == 0 and isinstance(start, (int, np.integer)):
                nodes.append(self._existing(start, "start"))
            elif i == len(pts) - 1 and isinstance(end, (int, np.integer)):
                nodes.append(self._existing(end, "end"))
            else:
                nodes.append(self._new_node(p))
        lengths = np.linalg.norm(
            np.diff(np.array([self.positions[n] for n in nodes]), axis=0), axis=1
        )
        if np.any(lengths <= 1e-12 * max(1.0, lengths.max())):
            raise ValueError("rod points must be distinct: every edge length must be positive")
        hint = None if m1_hint is None else tuple(check_finite_array("m1_hint", m1_hint, (3,)))
        if stretch_law not in STRETCH_LAWS:
            raise ValueError(f"stretch_law must be one of {STRETCH_LAWS}, got {stretch_law!r}")
        rod = Rod(
            len(self.rods),
            tuple(nodes),
            section,
            material,
            hint,
            tension_only,
            bending,
            stretch_law,
        )
        self.rods.append(rod)
        return rod

    def add_mass(self, node: int, mass: float) -> None:
        """Attach a point mass (kg) to a node, e.g. the bird."""
        self._existing(node, "node")
        self.point_masses[node] = self.point_masses.get(node, 0.0) + check_positive("mass", mass)

    def clamp(self, rod: Rod, end: str = "start") -> None:
        """Clamp a rod end: its node cannot move and its end edge cannot turn or twist."""
        if end not in ("start", "end"):
            raise ValueError(f"clamp end must be 'start' or 'end', got {end!r}")
        self.clamps.append(Clamp(rod.index, end))

    def fix(self, node: int) -> None:
        """Pin a node in place (its orientation stays free)."""
        self.fixed_nodes.add(self._existing(node, "node"))

    def _existing(self, node, field_name: str) -> int:
        if not 0 <= int(node) < self.n_nodes:
            raise ValueError(f"{field_name} must be an existing node id in [0, {self.n_nodes - 1}]")
        return int(node)

    def _point(self, value, field_name: str) -> np.ndarray:
        if isinstance(value, (int, np.integer)):
            return self.positions[self._existing(value, field_name)]
        return check_finite_array(field_name, value, (self.dim,))
