"""Banded storage and LU solves for the Newton systems.

Degrees of freedom are numbered by reverse Cuthill-McKee, so every stencil couples DOFs that are
close in number and the Jacobian is a band matrix of small half-width. It is stored in LAPACK's
general-band layout (``A[i, j] = ab[kl + ku + i - j, j]``, with ``kl`` spare rows for the LU fill)
and factorised by ``dgbsv`` (partial pivoting: the Jacobian need not be symmetric or definite).
"""

from __future__ import annotations

import ctypes

import numpy as np
import scipy.linalg.cython_lapack
from numba import njit


def _lapack_function(name: str, n_args: int):
    """A ctypes handle on the LAPACK routine ``name`` that SciPy links
    (``scipy.linalg.cython_lapack``; all arguments by reference).

    Compiled code takes these handles as arguments: numba's cache cannot keep a ctypes
    pointer held in a global.
    """
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype = ctypes.c_void_p
    get_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype = ctypes.c_char_p
    get_name.argtypes = [ctypes.py_object]
    capsule = scipy.linalg.cython_lapack.__pyx_capi__[name]
    prototype = ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * n_args))
    return prototype(get_pointer(capsule, get_name(capsule)))


#: (dgbtrf, dgbtrs): banded LU factorisation with partial pivoting, and its back substitution
LAPACK = (_lapack_function("dgbtrf", 8), _lapack_function("dgbtrs", 11))


@njit(cache=True)
def band_factor(lapack, ab, kl, ipiv, ints):
    """LU-factorise the square band matrix ``ab`` (half-width ``kl``, LAPACK layout) in place;
    returns LAPACK's ``info`` (0, or the first zero pivot). ``ints``: int32 scratch (8)."""
    ints[0] = ab.shape[1]
    ints[1] = kl
    ints[2] = ab.shape[0]
    ints[3] = 0
    lapack[0](
        ints.ctypes, ints.ctypes, ints[1:].ctypes, ints[1:].ctypes, ab.ctypes, ints[2:].ctypes,
        ipiv.ctypes, ints[3:].ctypes,
    )  # fmt: skip
    return ints[3]


@njit(cache=True)
def band_solve(lapack, ab, kl, ipiv, ints, b):
    """Solve with the factors of :func:`band_factor`, in place on ``b`` (n, or n x k in Fortran
    order); returns LAPACK's ``info``."""
    ints[0] = ab.shape[1]
    ints[1] = kl
    ints[2] = ab.shape[0]
    ints[3] = 0
    ints[4] = b.size // ab.shape[1]
    ints[5] = ord("N")  # TRANS, read as one byte
    lapack[1](
        ints[5:].ctypes, ints.ctypes, ints[1:].ctypes, ints[1:].ctypes, ints[4:].ctypes,
        ab.ctypes, ints[2:].ctypes, ipiv.ctypes, b.ctypes, ints.ctypes, ints[3:].ctypes,
    )  # fmt: skip
    return ints[3]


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
        self.ipiv = np.zeros(n, dtype=np.int32)
        self.ints = np.zeros(8, dtype=np.int32)
        self.factored = False
        self.workspace: dict = {}  # scratch arrays of the solvers that use this matrix

    def clear(self) -> None:
        self.ab[:] = 0.0
        self.factored = False

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs`` by banded LU, in place: afterwards ``ab`` holds the LU factors,
        used by :meth:`resolve` until the matrix is assembled again."""
        info = band_factor(LAPACK, self.ab, self.half_width, self.ipiv, self.ints)
        if info != 0:
            self.factored = False
            raise SingularMatrixError(f"banded LU failed (LAPACK info {info}): singular matrix")
        self.factored = True
        return self.resolve(rhs)

    def resolve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve with the factors of the last :meth:`solve` (one back substitution)."""
        if not self.factored:
            raise RuntimeError("resolve() needs a preceding solve()")
        x = np.array(rhs, dtype=float, order="F")
        info = band_solve(LAPACK, self.ab, self.half_width, self.ipiv, self.ints, x)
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
