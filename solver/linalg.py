"""Sparse direct factorisation, chosen by measurement (docs/benchmarks.md).

On the coarse grip tangent (18k dofs, 1.2M non-zeros) PARDISO (MKL, through pypardiso)
factorises about three times faster than SuperLU with its best ordering, and CHOLMOD does not
apply because frictional tangents are not symmetric. Complex systems (the harmonic step) go to
the same PARDISO in complex arithmetic: its complex-symmetric LDL^T where the caller declares
the matrix symmetric (the harmonic pencil, K, C and M symmetric), five times cheaper on the
default hand-arm pencil than the real equivalent form [[Re, -Im], [Im, Re]] it replaced.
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


def _pardiso_solver(mtype: int = 11) -> PyPardisoSolver:
    """A new PARDISO handle for matrix type ``mtype`` (``MATRIX_TYPES``).

    pypardiso looks for MKL's runtime library by a recursive glob over ``sys.prefix`` in every
    constructor unless ``PYPARDISO_MKL_RT`` names it (measured 0.2 to 0.4 s per handle); the
    path found by the first handle is handed on to the later ones.
    """
    solver = PyPardisoSolver(mtype=mtype)
    os.environ.setdefault("PYPARDISO_MKL_RT", solver.libmkl._name)
    return solver


MATRIX_TYPES = {(False, False): 11, (False, True): 13, (True, False): -2, (True, True): 6}
"""PARDISO's matrix type by (symmetric, complex): 11 and 13 are LU with partial pivoting and
weighted matching; -2 and 6 are LDL^T with Bunch-Kaufman pivoting of the upper triangle
(real symmetric indefinite; complex symmetric, not Hermitian)."""


def _checked(x: NDArray) -> NDArray:
    if not np.all(np.isfinite(x)):
        raise ConvergenceError("linear solve produced non-finite values (singular matrix)", stage="linear-solve")
    return x


def _pardiso_factorize(solver: PyPardisoSolver, A: sp.csr_matrix, phase: int) -> int:
    """Run PARDISO ``phase`` (12: analysis and factorisation, 22: factorisation only) on the
    sorted CSR matrix A (float64 or complex128, of the handle's matrix type); returns the
    number of perturbed pivots (iparm(14))."""
    if not np.all(np.diff(A.indptr)):
        raise ConvergenceError("singular matrix: it has an empty row", stage="linear-solve")
    solver.set_iparm(12, 0)
    solver.factorized_A = A
    solver.set_phase(phase)
    try:
        solver._call_pardiso(A, np.zeros((A.shape[0], 1), dtype=A.dtype))
    except ValueError as exc:
        raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None
    return int(solver.get_iparm(14))


def _no_refinement(solver: PyPardisoSolver) -> None:
    """Keep PARDISO's defaults (filled in by the first call) but iterative refinement off
    (iparm(8) = 0: only after perturbed pivots, which are rejected here). The direct solve alone
    is accurate enough: relative residual 1e-8 on the coarse grip tangent against 2e-9 with two
    refinement steps, 1e-13 on the default harmonic pencil, and the two steps take two thirds
    of a solve."""
    solver.set_iparm(1, 1)
    solver.set_iparm(8, 0)


def _pardiso_solve(solver: PyPardisoSolver, A: sp.csr_matrix, b: NDArray) -> NDArray:
    """Solve with the factor ``solver`` holds of A (phase 33); b (n,) or (n, k), real or complex."""
    b = np.asarray(b)
    if np.iscomplexobj(b) and not np.iscomplexobj(A.data):
        return _pardiso_solve(solver, A, b.real) + 1j * _pardiso_solve(solver, A, b.imag)
    solver.factorized_A = A
    solver.set_phase(33)
    return _checked(solver._call_pardiso(A, np.asfortranarray(b, dtype=A.dtype)))


def _singular(perturbed: int) -> ConvergenceError:
    return ConvergenceError(f"numerically singular matrix: PARDISO perturbed {perturbed} pivot(s)",
                            stage="linear-solve", perturbed_pivots=perturbed)


def _sorted_csr(A: sp.spmatrix) -> sp.csr_matrix:
    """A as CSR with sorted indices, complex128 if complex else float64."""
    dtype = np.complex128 if np.iscomplexobj(A.data if sp.issparse(A) else A) else np.float64
    A = sp.csr_matrix(A, dtype=dtype)
    A.sort_indices()
    return A


def _require_upper(A: sp.csr_matrix) -> None:
    if np.any(A.indices < np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))):
        raise ValueError("a matrix declared symmetric is passed as its upper triangle only")


def _full(upper: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix whose upper triangle (diagonal included) is ``upper``."""
    return (upper + sp.triu(upper, 1).T).tocsr()


class _Pardiso:
    """A sparse factorisation held by PARDISO; ``A`` is the whole matrix for a non-symmetric
    matrix type and the upper triangle for a symmetric one (``MATRIX_TYPES``)."""

    def __init__(self, A: sp.csr_matrix, symmetric: bool) -> None:
        self.A = A
        self.solver = _pardiso_solver(MATRIX_TYPES[symmetric, np.iscomplexobj(A.data)])
        perturbed = _pardiso_factorize(self.solver, A, 12)
        if perturbed:
            raise _singular(perturbed)
        _no_refinement(self.solver)

    def __del__(self) -> None:
        if hasattr(self, "solver"):
            self.solver.free_memory(everything=True)

    def solve(self, b: NDArray) -> NDArray:
        return _pardiso_solve(self.solver, self.A, b)


class _SuperLU:
    """SuperLU for small systems, where PARDISO's set-up (about 0.1 s) dominates."""

    def __init__(self, A: sp.spmatrix) -> None:
        try:
            self.lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise ConvergenceError(f"singular matrix: {exc}", stage="linear-solve") from None

    def solve(self, b: NDArray) -> NDArray:
        return _checked(self.lu.solve(np.asarray(b, dtype=self.lu.L.dtype) if np.isrealobj(b) else np.asarray(b)))


SMALL = 2000
"""Below this many unknowns SuperLU is used."""


def factorize(A: sp.spmatrix, symmetric: bool = False) -> Factor:
    """Factorise a square sparse matrix (real or complex); ``.solve(b)`` takes (n,) or (n, k).

    ``symmetric=True`` declares A symmetric (A = A^T; complex symmetric, not Hermitian, for the
    harmonic pencil) and passes only its upper triangle, diagonal stored even where zero, as
    PARDISO's symmetric types read it. The LDL^T factorisation then costs half the complex LU
    and a fifth of the real equivalent form on the default hand-arm pencil (docs/benchmarks.md). Should its Bunch-Kaufman
    pivoting perturb pivots, the whole matrix is factorised by LU instead, and only if that
    perturbs pivots too is the matrix reported singular.
    """
    A = _sorted_csr(A)
    if symmetric:
        _require_upper(A)
    if A.shape[0] < SMALL:
        return _SuperLU(_full(A) if symmetric else A)
    if symmetric:
        try:
            return _Pardiso(A, symmetric=True)
        except ConvergenceError:
            A = _sorted_csr(_full(A))
    return _Pardiso(A, symmetric=False)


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
        return _pardiso_solve(self.owner.solver, self.A, b)


class Refactorizer:
    """Factorises a sequence of square matrices of one kind and pattern, reusing PARDISO's
    analysis: real Newton tangents, or (``symmetric=True``) the complex harmonic pencil at one
    frequency after another, passed as upper triangles as ``factorize`` takes them.

    The first matrix is analysed and factorised (phase 12). A later matrix whose pattern lies
    inside the analysed one (equal, the common case, or with entries missing, which are then
    stored as explicit zeros) is only factorised numerically (phase 22), with the ordering,
    matching and scaling of the analysis; a matrix with new entries is analysed again on the
    union of both patterns. If the numerical factorisation with the old analysis perturbs
    pivots (iparm(14) > 0; the weighted matching and scaling of the analysis depend on the
    values it saw), the matrix is analysed afresh; if that perturbs pivots too, a symmetric
    matrix is factorised whole by LU (``factorize``'s fall-back) and any other is reported
    singular (ConvergenceError). Below ``SMALL`` unknowns every matrix goes to SuperLU. Only
    the factor of the latest ``factorize`` can be used; all matrices must be real, or all
    complex.
    """

    def __init__(self, symmetric: bool = False) -> None:
        self.symmetric = symmetric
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
        """Factor of the square sparse matrix ``A``; ``.solve(b)`` takes (n,) or (n, k)."""
        self.generation += 1
        self.factorizations += 1
        if A.shape[0] < SMALL:
            return factorize(A, self.symmetric)
        A = _sorted_csr(A)
        if self.symmetric:
            _require_upper(A)
        mtype = MATRIX_TYPES[self.symmetric, np.iscomplexobj(A.data)]
        if self.solver is not None and self.solver.mtype != mtype:
            raise ValueError("a Refactorizer factorises matrices of one kind: all real or all complex")
        embedded = self._embed(A)
        if embedded is not None and _pardiso_factorize(self.solver, embedded, 22) == 0:
            return _RefactorizedPardiso(self, embedded, self.generation)
        if embedded is None:
            self._take_union(A)
            embedded = self._embed(A)
        if self.solver is None:
            self.solver = _pardiso_solver(mtype)
        self.analyses += 1
        perturbed = _pardiso_factorize(self.solver, embedded, 12)
        if perturbed and self.symmetric:
            return factorize(_full(A))
        if perturbed:
            raise _singular(perturbed)
        _no_refinement(self.solver)
        return _RefactorizedPardiso(self, embedded, self.generation)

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
        data = np.zeros(len(self.keys), dtype=A.dtype)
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
