"""Implicit discrete elastic rods for networks of rods: the physics core.

Build a :class:`RodNetwork` (nodes, rods, joints, point masses, clamps), turn it into a
:class:`Model`, then solve for a static equilibrium (:func:`solve_static`) or march in time
(:func:`integrate` with :class:`ImplicitEuler`, :class:`ImplicitMidpoint` or :class:`Newmark`).
SI units throughout; z is up. Nothing here depends on Gymnasium, RL or plotting.
"""

from physics.dynamics import (
    DynamicsResult,
    Event,
    ImplicitEuler,
    ImplicitMidpoint,
    Newmark,
    TimeStepper,
    integrate,
)
from physics.errors import ConvergenceError, SolverError
from physics.materials import MATERIALS, Material, get_material
from physics.model import Model
from physics.network import RodNetwork
from physics.newton import NewtonOptions
from physics.sections import HollowCircle, Rectangle, Section, SolidCircle
from physics.state import Loads, RodState
from physics.statics import StaticResult, solve_static

__all__ = [
    "ConvergenceError",
    "DynamicsResult",
    "Event",
    "HollowCircle",
    "ImplicitEuler",
    "ImplicitMidpoint",
    "Loads",
    "MATERIALS",
    "Material",
    "Model",
    "Newmark",
    "NewtonOptions",
    "Rectangle",
    "RodNetwork",
    "RodState",
    "Section",
    "SolidCircle",
    "SolverError",
    "StaticResult",
    "TimeStepper",
    "get_material",
    "integrate",
    "solve_static",
]
