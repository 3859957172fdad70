"""Sparse direct factorisation, chosen by measurement (docs/benchmarks.md).

On the coarse grip tangent (18k dofs, 1.2M non-zeros) PARDISO (MKL, through pypardiso)
factorises about three times faster than SuperLU with its best ordering, and CHOLMOD does not
apply because frictional tangents are not symmetric. Complex systems (the harmonic step) are
solved through their real equivalent form [[Re, -Im], [Im, Re]] by the same PARDISO.
MKL's thread count follows ``MKL_NUM_THREADS``. Small systems (tests, lumped models) go to
SuperLU, where PARDISO's fixed set-up cost would dominate.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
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
        try:
            self.solver.factorize(self.A)
        except ValueError as exc:
            raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None
        perturbed = self.solver.get_iparm(14)
        if perturbed:
            raise ConvergenceError(f"numerically singular matrix: PARDISO perturbed {perturbed} pivot(s)",
                                   stage="linear-solve", perturbed_pivots=int(perturbed))

    def __del__(self) -> None:
        if hasattr(self, "solver"):
            self.solver.free_memory(everything=True)

    def solve(self, b: NDArray) -> NDArray:
        x = self.solver.solve(self.A, np.asarray(b, dtype=np.float64))
        if not np.all(np.isfinite(x)):
            raise ConvergenceError("linear solve produced non-finite values (singular matrix)", stage="linear-solve")
        return x


class _SuperLU:
    """SuperLU for small systems, where PARDISO's set-up (about 0.1 s) dominates."""

    def __init__(self, A: sp.spmatrix) -> None:
        try:
            self.lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None

    def solve(self, b: NDArray) -> NDArray:
        x = self.lu.solve(np.asarray(b, dtype=self.lu.L.dtype) if np.isrealobj(b) else np.asarray(b))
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


SMALL = 2000
"""Below this many unknowns SuperLU is used."""


def factorize(A: sp.spmatrix) -> Factor:
    """Factorise a square sparse matrix (real or complex); ``.solve(b)`` takes (n,) or (n, k)."""
    if A.shape[0] < SMALL:
        return _SuperLU(A)
    return _ComplexPardiso(A) if np.iscomplexobj(A.data if sp.issparse(A) else A) else _Pardiso(A)
