"""Typed errors of the solvers: a numerical failure is reported, never returned as NaN.

The errors of a launch (no landing point, no derivative) belong to the scenes layer:
:mod:`physics.launch`.
"""

from __future__ import annotations

from typing import Any


class SolverError(RuntimeError):
    """Base class of every numerical failure raised by the physics package."""


class ConvergenceError(SolverError):
    """Newton iterations did not converge, even after the step was cut back.

    Attributes:
        step: index of the failing time step or load increment.
        time: time (s) or load factor at the start of the failing step.
        residual: norm of the last force residual (N).
        partial: what was computed before the failure (a trajectory or a state).
    """

    def __init__(self, message: str, *, step: int, time: float, residual: float, partial: Any):
        super().__init__(
            f"{message} (step {step}, t = {time:.6g}, residual {residual:.3e}); "
            "try a smaller time step or load increment, or more damping"
        )
        self.step = step
        self.time = time
        self.residual = residual
        self.partial = partial
