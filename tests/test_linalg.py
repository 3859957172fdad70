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


@pytest.mark.parametrize("n", [3, SMALL + 1])
def test_singular_matrix_is_an_error_not_a_number(n):
    """A duplicated row: both back ends (SuperLU below SMALL unknowns, PARDISO above) refuse it."""
    A = sp.eye(n, format="lil") * 2.0
    A[0, 1] = A[1, 0] = A[1, 1] = A[0, 0] = 1.0
    with pytest.raises(ConvergenceError, match="singular"):
        factorize(A.tocsr()).solve(np.ones(n))
