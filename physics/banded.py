"""Banded storage and LU solves for the Newton systems.

Degrees of freedom are numbered by reverse Cuthill-McKee, so every stencil couples DOFs that are
close in number and the Jacobian is a band matrix of small half-width. It is stored in LAPACK's
general-band layout (``A[i, j] = ab[kl + ku + i - j, j]``, with ``kl`` spare rows for the LU fill)
and factorised by ``dgbsv`` (partial pivoting: the Jacobian need not be symmetric or definite).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg.lapack import dgbsv, dgbtrs


class SingularMatrixError(ArithmeticError):
    """The Newton matrix is singular (an unconstrained rigid motion or a mechanism)."""


@njit(cache=True)
def impose_fixed(ab, offset, half_width, fixed_dofs, rhs):
    """Replace the rows and columns of fixed DOFs by identity rows; zero their residual."""
    n = ab.shape[1]
    for i in fixed_dofs:
        lo = max(0, i - half_width)
        hi = min(n, i + half_width + 1)
        for j in range(lo, hi):
            ab[offset + i - j, j] = 0.0
            ab[offset + j - i, i] = 0.0
        ab[offset, i] = 1.0
        rhs[i] = 0.0


class BandMatrix:
    """A square band matrix of half-width ``half_width`` in LAPACK ``gbsv`` layout."""

    def __init__(self, n: int, half_width: int) -> None:
        self.n = n
        self.half_width = half_width
        self.offset = 2 * half_width  # kl + ku
        self.ab = np.zeros((3 * half_width + 1, n), order="F")
        self._lu: np.ndarray | None = None
        self._piv: np.ndarray | None = None

    def clear(self) -> None:
        self.ab[:] = 0.0
        self._lu = None

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs`` by banded LU, in place: afterwards ``ab`` holds the LU factors,
        used by :meth:`resolve` until the matrix is assembled again."""
        kl = self.half_width
        lu, piv, x, info = dgbsv(kl, kl, self.ab, rhs, overwrite_ab=True, overwrite_b=False)
        if info != 0:
            raise SingularMatrixError(f"banded LU failed (LAPACK info {info}): singular matrix")
        self._lu, self._piv = lu, piv
        return x

    def resolve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve with the factors of the last :meth:`solve` (one back substitution)."""
        if self._lu is None:
            raise RuntimeError("resolve() needs a preceding solve()")
        kl = self.half_width
        x, info = dgbtrs(self._lu, kl, kl, rhs, self._piv)
        if info != 0:
            raise SingularMatrixError(f"banded back substitution failed (LAPACK info {info})")
        return x

    def to_dense(self) -> np.ndarray:
        """The full matrix (for tests and small diagnostics only)."""
        out = np.zeros((self.n, self.n))
        for j in range(self.n):
            for i in range(max(0, j - self.half_width), min(self.n, j + self.half_width + 1)):
                out[i, j] = self.ab[self.offset + i - j, j]
        return out
