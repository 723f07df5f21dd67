"""Banded storage and LU solves for the Newton systems.

Degrees of freedom are numbered by reverse Cuthill-McKee, so every stencil couples DOFs that are
close in number and the Jacobian is a band matrix of small half-width. It is stored in LAPACK's
general-band layout (``A[i, j] = ab[kl + ku + i - j, j]``, with ``kl`` spare rows for the LU fill)
and factorised in place. A planar model's Newton matrix ``c M + hess E`` is symmetric and, away
from instabilities, positive definite: there LAPACK's band Cholesky factorisation (``dpbtrf``,
on the lower band of the same storage) serves, at about half the work of LU and a back
substitution of two triangular band solves. Elsewhere (a band that is not symmetric or not
definite, and every 3-D model's, which the twist's holonomy makes unsymmetric away from its
frames' source) the LU factorisation with partial pivoting (``dgbtrf``), which needs neither.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import get_cython_function_address, intrinsic

from physics.jit import compiled_only

#: The addresses of (dgbtrf, dgbtrs, dpbtrf, dpbtrs): banded LU factorisation with partial
#: pivoting, banded Cholesky factorisation, and their back substitutions, as SciPy links them
#: (``scipy.linalg.cython_lapack``). Compiled code takes them as arguments (integers, cheap to
#: pass; numba's cache cannot keep an address held in a global, which changes from process to
#: process).
LAPACK = tuple(
    get_cython_function_address("scipy.linalg.cython_lapack", name)
    for name in ("dgbtrf", "dgbtrs", "dpbtrf", "dpbtrs")
)

#: Difference between ``A[i, j]`` and ``A[j, i]``, relative to ``sqrt(|A[i, i] A[j, j]|)``, up
#: to which a band counts as symmetric (assembly sums the two in different orders: they differ
#: by round-off of the diagonal's size, which bounds an off-diagonal entry of a definite matrix).
SYMMETRY_TOLERANCE = 1e-12
_CHOLESKY = 6  # the index in ``ints`` that records which factorisation ``ab`` holds
_MAY_BE_SYMMETRIC = 7  # the index in ``ints`` of BandMatrix's ``symmetric``


@intrinsic
def _call_by_reference(typingctx, address, arrays):
    """Call the C function at ``address`` (an integer) with the data pointers of ``arrays``
    (a tuple of arrays) as its arguments: a Fortran routine taking every argument by
    reference, a scalar as a one-element array (or a view starting at it)."""
    if not isinstance(address, types.Integer) or not all(
        isinstance(t, types.Array) for t in arrays
    ):
        return None

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        function_type = ir.FunctionType(ir.VoidType(), [pointer] * len(arrays))
        function = builder.inttoptr(args[0], function_type.as_pointer())
        data = []
        for i, array_type in enumerate(arrays):
            value = builder.extract_value(args[1], i)
            array = context.make_array(array_type)(context, builder, value)
            data.append(builder.bitcast(array.data, pointer))
        builder.call(function, data)
        return context.get_dummy_value()

    return types.void(address, arrays), codegen


@njit(cache=True)
def band_factor(lapack, ab, kl, ipiv, ints):
    """Factorise the square band matrix ``ab`` (half-width ``kl``, LAPACK's general-band
    layout) in place: by Cholesky where the matrix may be symmetric (``ints[7]``, set by
    :class:`BandMatrix`), is symmetric (:data:`SYMMETRY_TOLERANCE`) and is positive definite,
    else by LU with partial pivoting. Returns LAPACK's ``info`` of the LU (0, or the first zero
    pivot; 0 after a Cholesky factorisation). ``ints``: int32 scratch (8), which also records
    the factorisation for :func:`band_solve`."""
    ints[0] = ab.shape[1]
    ints[1] = kl
    ints[2] = ab.shape[0]
    ints[_CHOLESKY] = 0
    if ints[_MAY_BE_SYMMETRIC] == 1 and kl > 0 and _symmetric(ab, kl):
        ints[3] = 0
        ints[5] = 76  # UPLO = "L", read as one byte
        # the diagonal, kept in the LU's fill rows (free until dgbtrf, which needs them unset)
        for j in range(ab.shape[1]):
            ab[0, j] = ab[2 * kl, j]
        # dpbtrf(uplo, n, kd, ab, ldab, info) on the lower band: rows 2 kl .. 3 kl of ab
        _call_by_reference(lapack[2], (ints[5:], ints, ints[1:], ab[2 * kl :], ints[2:], ints[3:]))
        if ints[3] == 0:
            ints[_CHOLESKY] = 1
            return 0
        _restore_lower(ab, kl)  # not definite: the matrix again, for LU
    ints[3] = 0
    # dgbtrf(m, n, kl, ku, ab, ldab, ipiv, info)
    _call_by_reference(lapack[0], (ints, ints, ints[1:], ints[1:], ab, ints[2:], ipiv, ints[3:]))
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
    if ints[_CHOLESKY] == 1:
        ints[5] = 76  # UPLO = "L"
        # dpbtrs(uplo, n, kd, nrhs, ab, ldab, b, ldb, info)
        _call_by_reference(
            lapack[3],
            (ints[5:], ints, ints[1:], ints[4:], ab[2 * kl :], ints[2:], b, ints, ints[3:]),
        )
        return ints[3]
    ints[5] = 78  # TRANS = "N", read as one byte
    # dgbtrs(trans, n, kl, ku, nrhs, ab, ldab, ipiv, b, ldb, info)
    _call_by_reference(
        lapack[1],
        (ints[5:], ints, ints[1:], ints[1:], ints[4:], ab, ints[2:], ipiv, b, ints, ints[3:]),
    )
    return ints[3]


@compiled_only
def _symmetric(ab, kl) -> bool:
    """Whether the band in ``ab`` is symmetric to :data:`SYMMETRY_TOLERANCE`."""
    n, d = ab.shape[1], 2 * kl
    tol2 = SYMMETRY_TOLERANCE * SYMMETRY_TOLERANCE
    for j in range(n):
        for i in range(j + 1, min(n, j + kl + 1)):
            gap = ab[d + i - j, j] - ab[d + j - i, i]  # A[i, j] - A[j, i]
            if gap * gap > tol2 * abs(ab[d, i] * ab[d, j]):  # squared: no root per entry
                return False
    return True


@compiled_only
def _restore_lower(ab, kl) -> None:
    """Undo a failed Cholesky factorisation of a symmetric band: the diagonal from row 0, where
    :func:`band_factor` kept it, and ``A[i, j] = A[j, i]`` below it, from the upper band."""
    n, d = ab.shape[1], 2 * kl
    for j in range(n):
        ab[d, j] = ab[0, j]
        for i in range(j + 1, min(n, j + kl + 1)):
            ab[d + i - j, j] = ab[d + j - i, i]


class SingularMatrixError(ArithmeticError):
    """The Newton matrix is singular (an unconstrained rigid motion or a mechanism)."""


@compiled_only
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
    """A square band matrix of half-width ``half_width`` in LAPACK ``gbsv`` layout.

    ``symmetric``: whether the matrices it holds may be symmetric. Only then does a
    factorisation check the band's symmetry and try Cholesky (a pass over every pair of
    entries, spent for nothing on matrices known to be unsymmetric).
    """

    def __init__(self, n: int, half_width: int, symmetric: bool = True) -> None:
        self.n = n
        self.half_width = half_width
        self.offset = 2 * half_width  # kl + ku
        self.ab = np.zeros((3 * half_width + 1, n), order="F")
        self.ipiv = np.zeros(n, dtype=np.int32)
        self.ints = np.zeros(8, dtype=np.int32)
        self.ints[_MAY_BE_SYMMETRIC] = int(symmetric)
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
