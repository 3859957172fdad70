"""The sparse direct solver wrapper: accurate for real and complex systems, loud when singular."""

import numpy as np
import pytest
import scipy.sparse as sp

from solver.errors import ConvergenceError
from solver.linalg import SMALL, factorize


def _laplacian(n: int) -> sp.csr_matrix:
    return sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")


def test_real_nonsymmetric_solve():
    rng = np.random.default_rng(1)
    A = (_laplacian(SMALL + 200) + sp.random(SMALL + 200, SMALL + 200, density=0.01, random_state=2) * 0.1).tocsr()
    x = rng.standard_normal((SMALL + 200, 3))
    np.testing.assert_allclose(factorize(A).solve(A @ x), x, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("n", [150, SMALL + 150])
def test_complex_solve(n):
    rng = np.random.default_rng(3)
    A = (_laplacian(n) + 1j * 0.3 * sp.eye(n) - 0.5 * sp.eye(n)).tocsr()
    x = rng.standard_normal((n, 2)) + 1j * rng.standard_normal((n, 2))
    np.testing.assert_allclose(factorize(A).solve(A @ x), x, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("n", [150, SMALL + 150])
def test_complex_symmetric_solve_from_the_upper_triangle(n):
    """A complex symmetric (not Hermitian), indefinite matrix like the harmonic pencil
    K + i w C - w^2 M past its first resonances, given by its upper triangle."""
    rng = np.random.default_rng(4)
    R = sp.random(n, n, density=0.004, random_state=5)
    A = (_laplacian(n) + 0.1 * (R + R.T) + 1j * 0.05 * sp.eye(n) - 1.5 * sp.eye(n)).tocsr()
    x = rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3))
    lu = factorize(sp.triu(A, format="csr"), symmetric=True)
    np.testing.assert_allclose(lu.solve(A @ x), x, rtol=1e-8, atol=1e-10)
    b = rng.standard_normal(n)
    np.testing.assert_allclose(A @ lu.solve(b), b, rtol=1e-8, atol=1e-10)


def test_matrix_declared_symmetric_must_be_its_upper_triangle():
    A = (_laplacian(SMALL + 5) * (1 + 1j)).tocsr()
    with pytest.raises(ValueError, match="upper triangle"):
        factorize(A, symmetric=True)


@pytest.mark.parametrize("n", [3, SMALL + 1])
@pytest.mark.parametrize("symmetric", [False, True])
def test_singular_matrix_is_an_error_not_a_number(n, symmetric):
    """A duplicated row: both back ends (SuperLU below SMALL unknowns, PARDISO above) refuse it,
    PARDISO's symmetric LDL^T and the LU it then falls back to alike."""
    A = sp.eye(n, format="lil", dtype=complex if symmetric else float) * 2.0
    A[0, 1] = A[1, 0] = A[1, 1] = A[0, 0] = 1.0
    A = sp.triu(A, format="csr") if symmetric else A.tocsr()
    with pytest.raises(ConvergenceError, match="singular"):
        factorize(A, symmetric=symmetric).solve(np.ones(n))


def _perturbed(A: sp.csr_matrix, rng: np.random.Generator) -> sp.csr_matrix:
    """A with the same pattern and values changed by up to 20 %."""
    B = A.copy()
    B.data = B.data * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, B.nnz))
    return B


def test_refactorizer_reuses_the_analysis_for_one_pattern():
    """A Newton-like sequence: same pattern, new values, then a subset pattern (explicit zeros)
    and a pattern with new entries; every solve exact, analyses only where the pattern grows."""
    from solver.linalg import Refactorizer

    rng = np.random.default_rng(5)
    n = SMALL + 300
    A = (_laplacian(n) + sp.random(n, n, density=0.002, random_state=3) * 0.1).tocsr()
    A.sort_indices()
    ref = Refactorizer()
    x = rng.standard_normal((n, 5))
    for k in range(3):
        M = _perturbed(A, rng)
        np.testing.assert_allclose(ref.factorize(M).solve(M @ x), x, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(ref.factorize(M).solve(M @ x[:, 0]), x[:, 0], rtol=1e-8, atol=1e-10)
    assert ref.analyses == 1 and ref.factorizations == 6
    sub = A.tolil()
    sub[0, 1] = 0.0
    sub = sub.tocsr()
    sub.eliminate_zeros()
    assert sub.nnz == A.nnz - 1
    np.testing.assert_allclose(ref.factorize(sub).solve(sub @ x), x, rtol=1e-8, atol=1e-10)
    assert ref.analyses == 1
    grown = (A + sp.coo_matrix(([0.05], ([0], [n - 1])), shape=(n, n))).tocsr()
    np.testing.assert_allclose(ref.factorize(grown).solve(grown @ x), x, rtol=1e-8, atol=1e-10)
    assert ref.analyses == 2


def test_refactorizer_factor_is_valid_until_the_next_factorize():
    from solver.linalg import Refactorizer

    A = (_laplacian(SMALL + 10) + 0.5 * sp.eye(SMALL + 10)).tocsr()
    ref = Refactorizer()
    first = ref.factorize(A)
    ref.factorize(2.0 * A)
    with pytest.raises(RuntimeError, match="replaced"):
        first.solve(np.ones(SMALL + 10))


def test_refactorizer_singular_matrix_is_an_error_not_a_number():
    from solver.linalg import Refactorizer

    n = SMALL + 1
    ref = Refactorizer()
    ref.factorize((2.0 * sp.eye(n)).tocsr())
    A = sp.eye(n, format="lil") * 2.0
    A[0, 1] = A[1, 0] = A[1, 1] = A[0, 0] = 1.0
    with pytest.raises(ConvergenceError, match="singular"):
        ref.factorize(A.tocsr()).solve(np.ones(n))


def test_symmetric_refactorizer_reuses_one_analysis_over_a_frequency_sweep():
    """The harmonic pencil's use: K + i w C - w^2 M at one frequency after another, upper
    triangles of one pattern; one analysis, every solve exact, complex right-hand sides."""
    from solver.linalg import Refactorizer

    rng = np.random.default_rng(8)
    n = SMALL + 200
    R = sp.random(n, n, density=0.003, random_state=9)
    K = (_laplacian(n) + 0.1 * (R + R.T)).tocsr()
    C, M = 0.01 * sp.eye(n, format="csr"), sp.eye(n, format="csr")
    ref = Refactorizer(symmetric=True)
    x = rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3))
    for w in (0.1, 0.9, 1.7):
        A = (K + 1j * w * C - w * w * M).tocsr()
        np.testing.assert_allclose(ref.factorize(sp.triu(A, format="csr")).solve(A @ x), x, rtol=1e-8, atol=1e-10)
    assert ref.analyses == 1 and ref.factorizations == 3
    with pytest.raises(ValueError, match="one kind"):
        ref.factorize(sp.triu(K, format="csr"))
