"""Sparse direct factorisation, chosen by measurement (docs/benchmarks.md).

On the coarse grip tangent (18k dofs, 1.2M non-zeros) PARDISO (MKL, through pypardiso)
factorises about three times faster than SuperLU with its best ordering, and CHOLMOD does not
apply because frictional tangents are not symmetric. Complex systems (the harmonic step) are
solved through their real equivalent form [[Re, -Im], [Im, Re]] by the same PARDISO.
MKL's thread count follows ``MKL_NUM_THREADS``; the worker sets it to keep one solver per core.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from pypardiso import PyPardisoSolver

from solver.errors import ConvergenceError


class Factor(Protocol):
    def solve(self, b: NDArray) -> NDArray: ...


class _Pardiso:
    """A real sparse LU factorisation held by PARDISO (matrix type 11: real, non-symmetric)."""

    def __init__(self, A: sp.csr_matrix) -> None:
        self.A = sp.csr_matrix(A, dtype=np.float64)
        self.A.sort_indices()
        self.solver = PyPardisoSolver(mtype=11)
        self.solver.factorize(self.A)

    def __del__(self) -> None:
        self.solver.free_memory(everything=True)

    def solve(self, b: NDArray) -> NDArray:
        x = self.solver.solve(self.A, np.asarray(b, dtype=np.float64))
        if not np.all(np.isfinite(x)):
            raise ConvergenceError("linear solve produced non-finite values (singular matrix)", stage="linear-solve")
        return x


class _ComplexPardiso:
    """A complex system A x = b solved as the real system [[Re, -Im], [Im, Re]] [xr; xi] = [br; bi]."""

    def __init__(self, A: sp.spmatrix) -> None:
        A = sp.csr_matrix(A)
        self.n = A.shape[0]
        self.real = _Pardiso(sp.bmat([[A.real, -A.imag], [A.imag, A.real]], format="csr"))

    def solve(self, b: NDArray) -> NDArray:
        b = np.asarray(b, dtype=complex)
        x = self.real.solve(np.concatenate([b.real, b.imag], axis=0))
        return x[: self.n] + 1j * x[self.n:]


def factorize(A: sp.spmatrix) -> Factor:
    """Factorise a square sparse matrix (real or complex); ``.solve(b)`` takes (n,) or (n, k)."""
    return _ComplexPardiso(A) if np.iscomplexobj(A.data if sp.issparse(A) else A) else _Pardiso(A)
