"""The state of a rod network at one instant, and the loads applied to it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RodState:
    """Configuration and rates of a rod network (model DOF order; SI units).

    Attributes:
        time: s.
        q: generalised coordinates: node coordinates (m) and, in 3-D, edge twist angles (rad).
        v: their rates (m/s, rad/s).
        a: their accelerations (m/s^2, rad/s^2); kept by the Newmark scheme, else None.
        tangents: unit edge tangents (n_edges, dim).
        directors: reference directors u of the edges (n_edges, 3); empty in planar scenes.
        ref_twist: reference twist of every bend-twist stencil (rad); empty in planar scenes.
        edge_angles: unwrapped in-plane edge angles (rad), planar scenes only (end moments).
    """

    time: float
    q: np.ndarray
    v: np.ndarray
    tangents: np.ndarray
    directors: np.ndarray
    ref_twist: np.ndarray
    edge_angles: np.ndarray
    a: np.ndarray | None = None

    def copy(self) -> RodState:
        return RodState(
            self.time,
            self.q.copy(),
            self.v.copy(),
            self.tangents.copy(),
            self.directors.copy(),
            self.ref_twist.copy(),
            self.edge_angles.copy(),
            None if self.a is None else self.a.copy(),
        )


@dataclass
class Loads:
    """Dead loads (constant in direction and size).

    Attributes:
        forces: node id -> force (N), one component per coordinate.
        torques: edge id -> axial torque (N m) on the edge's twist angle (3-D only).
        end_moments: edge id -> in-plane moment (N m, counter-clockwise in x-z) on that edge
            (planar only): the work of a dead moment is ``M`` times the edge's rotation.
    """

    forces: dict[int, np.ndarray] = field(default_factory=dict)
    torques: dict[int, float] = field(default_factory=dict)
    end_moments: dict[int, float] = field(default_factory=dict)

    def scaled(self, factor: float) -> Loads:
        """The same loads times ``factor`` (load stepping)."""
        return Loads(
            {n: factor * np.asarray(f, float) for n, f in self.forces.items()},
            {e: factor * m for e, m in self.torques.items()},
            {e: factor * m for e, m in self.end_moments.items()},
        )
