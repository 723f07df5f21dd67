"""The band factorisation: Cholesky where the band is symmetric and positive definite, LU with
partial pivoting otherwise, and the same solutions either way (against dense solves)."""

from __future__ import annotations

import numpy as np
import pytest

from physics.banded import _CHOLESKY, _MAY_BE_SYMMETRIC, BandMatrix, SingularMatrixError

N, HALF_WIDTH = 40, 4


def band_of(dense: np.ndarray, half_width: int, symmetric: bool = True) -> BandMatrix:
    band = BandMatrix(dense.shape[0], half_width, symmetric)
    for j in range(band.n):
        for i in range(max(0, j - half_width), min(band.n, j + half_width + 1)):
            band.ab[band.offset + i - j, j] = dense[i, j]
    return band


def random_band(rng: np.random.Generator, half_width: int = HALF_WIDTH) -> np.ndarray:
    a = rng.normal(size=(N, N))
    rows, cols = np.indices(a.shape)
    return np.where(np.abs(rows - cols) <= half_width, a, 0.0)


def definite(rng) -> np.ndarray:
    a = random_band(rng, HALF_WIDTH // 2)
    return a @ a.T + 0.1 * np.eye(N)  # half-width HALF_WIDTH


def indefinite(rng) -> np.ndarray:
    s = random_band(rng)
    return s + s.T  # symmetric, eigenvalues of both signs


def unsymmetric(rng) -> np.ndarray:
    return definite(rng) + 1e-3 * random_band(rng)


@pytest.mark.parametrize(
    ("make", "cholesky"), [(definite, True), (indefinite, False), (unsymmetric, False)]
)
def test_the_factorisation_solves_like_a_dense_solve(make, cholesky):
    rng = np.random.default_rng(3)
    dense = make(rng)
    band = band_of(dense, HALF_WIDTH)
    rhs = rng.normal(size=N)
    x = band.solve(rhs)
    assert bool(band.ints[_CHOLESKY]) is cholesky
    np.testing.assert_allclose(x, np.linalg.solve(dense, rhs), rtol=1e-9, atol=1e-11)
    many = np.asfortranarray(rng.normal(size=(N, 3)))  # the sensitivities' matrix right side
    np.testing.assert_allclose(band.resolve(many), np.linalg.solve(dense, many), rtol=1e-9)


def test_a_band_declared_unsymmetric_takes_lu():
    """A 3-D model's Jacobian (symmetric only at its frames' source) is not checked for
    symmetry: LU, with the same solution; a planar model's may take Cholesky."""
    from builders import cantilever

    rng = np.random.default_rng(7)
    dense = definite(rng)
    band = band_of(dense, HALF_WIDTH, symmetric=False)
    rhs = rng.normal(size=N)
    x = band.solve(rhs)
    assert not band.ints[_CHOLESKY]
    np.testing.assert_allclose(x, np.linalg.solve(dense, rhs), rtol=1e-9, atol=1e-11)
    assert cantilever(11, planar=True)[0].new_jacobian().ints[_MAY_BE_SYMMETRIC] == 1
    assert cantilever(11, planar=False)[0].new_jacobian().ints[_MAY_BE_SYMMETRIC] == 0


def test_round_off_asymmetry_still_takes_cholesky():
    """Assembly sums A[i, j] and A[j, i] in different orders: round-off of the diagonal's size
    does not count as asymmetry; a difference of 1e-9 of it does."""
    rng = np.random.default_rng(4)
    dense = definite(rng)
    scale = np.sqrt(np.abs(np.outer(np.diag(dense), np.diag(dense))))
    for size, cholesky in ((1e-15, True), (1e-9, False)):
        tilted = dense + np.triu(size * scale * (np.abs(dense) > 0), 1)
        band = band_of(tilted, HALF_WIDTH)
        band.solve(np.ones(N))
        assert bool(band.ints[_CHOLESKY]) is cholesky


def test_an_indefinite_band_is_restored_for_its_lu():
    """A Cholesky factorisation that fails part-way leaves the matrix as it was for the LU: the
    same solution as a fresh band of the matrix factorised directly by LU."""
    rng = np.random.default_rng(5)
    dense = indefinite(rng)
    np.testing.assert_array_less(np.linalg.eigvalsh(dense)[0], 0.0)
    band = band_of(dense, HALF_WIDTH)
    rhs = rng.normal(size=N)
    x = band.solve(rhs)
    assert not band.ints[_CHOLESKY]
    residual = dense @ x - rhs
    assert np.abs(residual).max() <= 1e-10 * np.abs(dense).max() * np.abs(x).max()


def test_a_singular_band_raises():
    dense = definite(np.random.default_rng(6))
    dense[:, 7] = dense[7, :] = 0.0  # symmetric, singular
    with pytest.raises(SingularMatrixError, match="singular"):
        band_of(dense, HALF_WIDTH).solve(np.ones(N))


def test_a_diagonal_band_solves():
    band = band_of(np.diag(np.arange(1.0, N + 1)), 0)
    np.testing.assert_allclose(band.solve(np.ones(N)), 1.0 / np.arange(1.0, N + 1))


def test_the_dof_ordering_is_kept_per_connectivity():
    """Models of the same connectivity (the beam at two clamp angles) share one ordering,
    equal to a fresh one; another connectivity gets its own."""
    from physics import model as model_module
    from physics.scenes.beam import PRESETS, BeamCatapult

    beam = BeamCatapult(PRESETS["default"])
    first, _, _ = beam._build(0.1)
    kept = dict(model_module._ORDERINGS)
    second, _, _ = beam._build(0.7)
    assert model_module._ORDERINGS.keys() == kept.keys()  # found, not computed again
    np.testing.assert_array_equal(first.node_dofs, second.node_dofs)
    model_module._ORDERINGS.clear()
    fresh, _, _ = beam._build(0.7)
    np.testing.assert_array_equal(fresh.node_dofs, second.node_dofs)
    assert fresh.half_width == second.half_width
    finer = BeamCatapult(PRESETS["default"].with_values(n_nodes=20))._build(0.7)[0]
    assert len(model_module._ORDERINGS) == 2 and finer.n_dofs != fresh.n_dofs
