"""Sparse direct factorisation, chosen by measurement (docs/benchmarks.md).

On the coarse grip tangent (18k dofs, 1.2M non-zeros) PARDISO (MKL, through pypardiso)
factorises about three times faster than SuperLU with its best ordering, and CHOLMOD does not
apply because frictional tangents are not symmetric. Complex systems (the harmonic step) are
solved through their real equivalent form [[Re, -Im], [Im, Re]] by the same PARDISO.
MKL's thread count follows ``MKL_NUM_THREADS``. Small systems (tests, lumped models) go to
SuperLU, where PARDISO's fixed set-up cost would dominate.

A Newton iteration factorises a sequence of matrices of one sparsity pattern: ``Refactorizer``
keeps one PARDISO handle and repeats only the numerical factorisation (phase 22) while the
pattern stays inside the one it analysed (phase 11: METIS ordering, symbolic factorisation,
matching and scaling; on the coarse grip tangent 0.5 s of the 0.7 s of a full factorisation).
"""

from __future__ import annotations

import os
from typing import Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from pypardiso import PyPardisoSolver

from solver.errors import ConvergenceError


class Factor(Protocol):
    def solve(self, b: NDArray) -> NDArray: ...


def _pardiso_solver() -> PyPardisoSolver:
    """A new PARDISO handle (matrix type 11: real, non-symmetric).

    pypardiso looks for MKL's runtime library by a recursive glob over ``sys.prefix`` in every
    constructor unless ``PYPARDISO_MKL_RT`` names it (measured 0.2 to 0.4 s per handle); the
    path found by the first handle is handed on to the later ones.
    """
    solver = PyPardisoSolver(mtype=11)
    os.environ.setdefault("PYPARDISO_MKL_RT", solver.libmkl._name)
    return solver


def _checked(x: NDArray) -> NDArray:
    if not np.all(np.isfinite(x)):
        raise ConvergenceError("linear solve produced non-finite values (singular matrix)", stage="linear-solve")
    return x


def _pardiso_factorize(solver: PyPardisoSolver, A: sp.csr_matrix, phase: int) -> int:
    """Run PARDISO ``phase`` (12: analysis and factorisation, 22: factorisation only) on the
    sorted float64 CSR matrix A; returns the number of perturbed pivots (iparm(14))."""
    solver._check_A(A)
    solver.factorized_A = A
    solver.set_phase(phase)
    try:
        solver._call_pardiso(A, np.zeros((A.shape[0], 1)))
    except ValueError as exc:
        raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None
    return int(solver.get_iparm(14))


def _singular(perturbed: int) -> ConvergenceError:
    return ConvergenceError(f"numerically singular matrix: PARDISO perturbed {perturbed} pivot(s)",
                            stage="linear-solve", perturbed_pivots=perturbed)


def _sorted_csr(A: sp.spmatrix) -> sp.csr_matrix:
    A = sp.csr_matrix(A, dtype=np.float64)
    A.sort_indices()
    return A


class _Pardiso:
    """A real sparse LU factorisation held by PARDISO (matrix type 11: real, non-symmetric)."""

    def __init__(self, A: sp.csr_matrix) -> None:
        self.A = _sorted_csr(A)
        self.solver = _pardiso_solver()
        perturbed = _pardiso_factorize(self.solver, self.A, 12)
        if perturbed:
            raise _singular(perturbed)

    def __del__(self) -> None:
        if hasattr(self, "solver"):
            self.solver.free_memory(everything=True)

    def solve(self, b: NDArray) -> NDArray:
        return _checked(self.solver.solve(self.A, np.asarray(b, dtype=np.float64)))


class _SuperLU:
    """SuperLU for small systems, where PARDISO's set-up (about 0.1 s) dominates."""

    def __init__(self, A: sp.spmatrix) -> None:
        try:
            self.lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None

    def solve(self, b: NDArray) -> NDArray:
        return _checked(self.lu.solve(np.asarray(b, dtype=self.lu.L.dtype) if np.isrealobj(b) else np.asarray(b)))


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


def _pattern_keys(A: sp.csr_matrix) -> NDArray[np.int64]:
    """Sorted keys ``row * n + col`` (nnz,) of a CSR matrix with sorted indices."""
    rows = np.repeat(np.arange(A.shape[0], dtype=np.int64), np.diff(A.indptr))
    return rows * A.shape[1] + A.indices


class _RefactorizedPardiso:
    """The current factor of a ``Refactorizer``: valid until its next ``factorize``."""

    def __init__(self, owner: Refactorizer, A: sp.csr_matrix, generation: int) -> None:
        self.owner, self.A, self.generation = owner, A, generation

    def solve(self, b: NDArray) -> NDArray:
        if self.generation != self.owner.generation:
            raise RuntimeError("this factor was replaced by a later Refactorizer.factorize")
        solver = self.owner.solver
        solver.factorized_A = self.A
        solver.set_phase(33)
        return _checked(solver._call_pardiso(self.A, np.asfortranarray(b, dtype=np.float64)))


class Refactorizer:
    """Factorises a sequence of real square matrices (Newton tangents), reusing PARDISO's analysis.

    The first matrix is analysed and factorised (phase 12). A later matrix whose pattern lies
    inside the analysed one (equal, the common case, or with entries missing, which are then
    stored as explicit zeros) is only factorised numerically (phase 22), with the ordering,
    matching and scaling of the analysis; a matrix with new entries is analysed again on the
    union of both patterns. If the numerical factorisation with the old analysis perturbs
    pivots (iparm(14) > 0; the weighted matching and scaling of the analysis depend on the
    values it saw), the matrix is analysed afresh, and only if that perturbs pivots too it is
    reported singular (ConvergenceError), as ``factorize`` does. Below ``SMALL`` unknowns every
    matrix goes to SuperLU. Only the factor of the latest ``factorize`` can be used.
    """

    def __init__(self) -> None:
        self.solver: PyPardisoSolver | None = None
        self.indptr: NDArray[np.int32] | None = None
        self.indices: NDArray[np.int32] | None = None
        self.keys: NDArray[np.int64] | None = None
        self.generation = 0
        self.analyses = 0
        self.factorizations = 0

    def __del__(self) -> None:
        if self.solver is not None:
            self.solver.free_memory(everything=True)

    def factorize(self, A: sp.spmatrix) -> Factor:
        """Factor of the square real sparse matrix ``A``; ``.solve(b)`` takes (n,) or (n, k)."""
        self.generation += 1
        self.factorizations += 1
        if A.shape[0] < SMALL:
            return _SuperLU(A)
        A = _sorted_csr(A)
        embedded = self._embed(A)
        if embedded is not None and _pardiso_factorize(self.solver, embedded, 22) == 0:
            return _RefactorizedPardiso(self, embedded, self.generation)
        if embedded is None:
            self._take_union(A)
            embedded = self._embed(A)
        if self.solver is None:
            self.solver = _pardiso_solver()
        self.analyses += 1
        perturbed = _pardiso_factorize(self.solver, embedded, 12)
        if perturbed:
            raise _singular(perturbed)
        self._no_refinement()
        return _RefactorizedPardiso(self, embedded, self.generation)

    def _no_refinement(self) -> None:
        """Keep PARDISO's defaults (filled in by the first call) but iterative refinement off
        (iparm(8) = 0: only after perturbed pivots, which are rejected here). A Newton iteration
        needs no more than the direct solve's accuracy (relative residual 1e-8 on the coarse grip
        tangent against 2e-9 with two refinement steps, which take two thirds of a solve)."""
        self.solver.set_iparm(1, 1)
        self.solver.set_iparm(8, 0)

    def _embed(self, A: sp.csr_matrix) -> sp.csr_matrix | None:
        """A on the analysed pattern, or None if A has entries outside it (or none was analysed)."""
        if self.indptr is None or A.shape[0] + 1 != len(self.indptr):
            return None
        if np.array_equal(A.indptr, self.indptr) and np.array_equal(A.indices, self.indices):
            return sp.csr_matrix((A.data, self.indices, self.indptr), shape=A.shape)
        keys = _pattern_keys(A)
        pos = np.minimum(np.searchsorted(self.keys, keys), len(self.keys) - 1)
        if not np.array_equal(self.keys[pos], keys):
            return None
        data = np.zeros(len(self.keys))
        data[pos] = A.data
        return sp.csr_matrix((data, self.indices, self.indptr), shape=A.shape)

    def _take_union(self, A: sp.csr_matrix) -> None:
        """Make the union of A's pattern and the analysed one (if of A's size) the pattern."""
        n = A.shape[0]
        keys = _pattern_keys(A)
        if self.keys is not None and len(self.indptr) == n + 1:
            keys = np.union1d(self.keys, keys)
        self.keys = keys
        self.indices = (keys % n).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(keys // n, minlength=n))]).astype(np.int32)
