"""Frequency response of the linearised hand-arm about the gripped state (MODEL.md 4.2).

The handle (and every support that moves with it) moves by ``U_h e^{i w t}`` along model axis
``e``. In absolute displacements the steady state solves

    (K + i w C - w^2 M) u = (F_e + i w D_e) U_h,

with ``F_e = K_support L_e`` (column ``e`` of ``F``) and ``D_e = C_support L_e`` (column ``e`` of
``F_damping``, zero when no damper couples to the moving supports). Base acceleration is
``A_h = -w^2 U_h`` and the response acceleration ``A = -w^2 u``, so the acceleration
transmissibility of Eq. (3) is the complex transfer ``H = u / U_h`` read at the output dofs.

Two paths (docs/harmonic.md):

* ``direct``: one sparse factorisation of the complex matrix per frequency (PARDISO's
  complex-symmetric LDL^T, one analysis of the pattern for all frequencies); the reference.
* ``reduced``: a multi-point second-order Krylov (moment-matching) basis. At each expansion
  frequency ``w_j`` a block Arnoldi process on the linearisation of the quadratic pencil
  about ``s_j = i w_j`` spans the moments of ``u(s)``, started from the load block; the real
  and imaginary parts of all blocks form one real orthonormal basis ``V`` (plain Euclidean
  inner product). ``K, C, M, F`` are projected (Galerkin, ``V^T X V``) and the small system is
  solved at every frequency through one QZ decomposition of its linearisation. Expansion
  points are added greedily where a residual indicator is largest, then the basis is checked
  against direct solves (band ends, the reduced response's peak, the indicator's largest
  maxima, at least ``MIN_CHECKS``); a failed check becomes a new expansion point, and after
  ``MAX_ENRICHMENTS`` rounds the sweep falls back to direct solves at every frequency.

Error measure: the largest over check frequencies f and outputs p of
``||H_red,p(f) - H_dir,p(f)||_F / max(||H_dir,p(f)||_F, 1e-3 sqrt(3))``, the Frobenius norm
over the 3x3 response-by-excitation block of one output; below a transmissibility of 1e-3
(-60 dB) the error counts absolutely.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from solver.errors import AccuracyError, InvalidModelError, SolverError
from solver.linalg import Factor, Refactorizer

STAGE = "harmonic"
INITIAL_EXPANSION_POINTS = 4
"""Expansion frequencies of the first reduced basis, spread over the band."""
MOMENTS_PER_POINT = 4
"""Block Arnoldi steps (matched moments) per expansion frequency."""
POINTS_PER_ROUND = 2
"""Greedy expansion points added per round (the largest indicator maxima), one QZ per round."""
MIN_CHECKS = 4
"""Direct solves that check the first reduced basis (fewer only if the grid is shorter)."""
MAX_ENRICHMENTS = 8
"""Enrichment rounds (each adds up to POINTS_PER_ROUND expansion points, or one after a failed
check) before falling back to direct solves."""
ERROR_FLOOR = 1e-3
"""Transmissibility below which an output's error is measured absolutely (-60 dB)."""
DEFLATION = 1e-10
"""Relative size below which a new Krylov or basis direction counts as already spanned."""

Progress = Callable[[float], None]


@dataclass
class SweepResult:
    """Transfer functions of one sweep and how far they can be trusted.

    ``transfer`` (nf, n_out, 3, 3) complex is ``[frequency, output, response axis r, excitation
    axis e] = H_re = u_r / U_h,e``, equal to the acceleration ratio A_r / A_h,e of Eq. (3).
    ``method`` is the path that produced ``transfer`` ('reduced' or 'direct'). For a reduced
    sweep ``basis_size`` is the number of basis vectors, ``check_frequencies_hz`` the direct
    check points and ``max_relative_error`` the error measure of the module docstring there.
    After a fall-back to direct (``fell_back_to_direct``) those fields describe the rejected
    reduced basis, whose error exceeded ``tolerance``. A sweep asked to be direct has no basis,
    no checks and error 0.
    """

    frequencies_hz: NDArray[np.float64]
    transfer: NDArray[np.complex128]
    method: str
    basis_size: int
    check_frequencies_hz: list[float]
    max_relative_error: float
    tolerance: float
    fell_back_to_direct: bool


class _Pencil:
    """The quadratic pencil K + s C + s^2 M with the load F + s D, on one sparse pattern.

    K, C and M are stored as value arrays aligned to the union of their patterns and the
    diagonal (CSC), so forming the matrix at a frequency is one vectorised sum and no sparse
    addition. When all three are symmetric only the upper triangle is formed and factorised.
    """

    def __init__(self, K: sp.spmatrix, C: sp.spmatrix, M: sp.spmatrix,
                 F: NDArray[np.float64], D: NDArray[np.float64]) -> None:
        n = K.shape[0]
        mats = [sp.csc_matrix(X, dtype=np.float64) for X in (K, C, M)]
        for X in mats:
            X.sum_duplicates()
            X.sort_indices()
        diagonal = np.arange(n)
        pattern = sp.csc_matrix((np.ones(sum(X.nnz for X in mats) + n),
                                 (np.concatenate([X.tocoo().row for X in mats] + [diagonal]),
                                  np.concatenate([X.tocoo().col for X in mats] + [diagonal]))), shape=(n, n))
        pattern.sum_duplicates()
        pattern.sort_indices()
        key = _column_major_keys(pattern)
        self.indices, self.indptr, self.n = pattern.indices, pattern.indptr, n
        self.values = np.zeros((3, pattern.nnz))
        for i, X in enumerate(mats):
            self.values[i, np.searchsorted(key, _column_major_keys(X))] = X.data
        self.K, self.C, self.M = (X.tocsr() for X in mats)
        self.F, self.D = F, D
        self.products, self.multiplied = np.zeros((3, n, 0)), np.zeros((n, 0))
        self.symmetric = all(_is_symmetric(X) for X in mats)
        self.factorizer = Refactorizer(symmetric=self.symmetric)
        if self.symmetric:
            self._keep_upper_triangle()

    def _keep_upper_triangle(self) -> None:
        """Store only the upper triangle, as CSR: the lower triangle of the CSC pattern read by
        rows (the pencil is symmetric, so both are the same entries)."""
        columns = np.repeat(np.arange(self.n), np.diff(self.indptr))
        lower = self.indices >= columns
        self.values, self.indices = self.values[:, lower], self.indices[lower]
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(columns[lower], minlength=self.n))])

    def matrix(self, w: float) -> sp.csr_matrix | sp.csc_matrix:
        """K + i w C - w^2 M (n, n) complex: whole (CSC) if the pencil is not symmetric, else its
        upper triangle (CSR)."""
        data = self.values[0] + 1j * w * self.values[1] - w * w * self.values[2]
        layout = sp.csr_matrix if self.symmetric else sp.csc_matrix
        return layout((data, self.indices, self.indptr), shape=(self.n, self.n))

    def times(self, V: NDArray[np.float64]) -> NDArray[np.float64]:
        """[K V, C V, M V] (3, n, r). The reduced sweep's basis only grows by columns, so the
        products of the columns multiplied last time (``multiplied``) are kept and only new
        columns are multiplied; any other V is multiplied whole."""
        r_old = self.multiplied.shape[1]
        if V.shape[1] < r_old or not np.array_equal(V[:, :r_old], self.multiplied):
            self.products, self.multiplied, r_old = np.zeros((3, self.n, 0)), np.zeros((self.n, 0)), 0
        new = V[:, r_old:]
        self.products = np.concatenate([self.products, np.stack([X @ new for X in (self.K, self.C, self.M)])], axis=2)
        self.multiplied = V.copy()
        return self.products

    def load(self, w: float) -> NDArray[np.complex128]:
        """F + i w D, (n, 3)."""
        return self.F + 1j * w * self.D

    def factor(self, w: float) -> Factor:
        """Sparse factorisation of the pencil at w, valid until the next one (``solver.linalg``:
        PARDISO's complex-symmetric LDL^T when K, C and M are symmetric, else its complex LU,
        with one analysis of the pattern for all frequencies); AccuracyError if it is singular
        (an undamped resonance)."""
        try:
            lu = self.factorizer.factorize(self.matrix(w))
        except (RuntimeError, SolverError) as exc:
            raise AccuracyError(f"the dynamic stiffness K + i w C - w^2 M is singular at "
                                f"{w / (2 * np.pi):.6g} Hz ({exc}); an undamped mode sits exactly "
                                f"at this frequency", stage=STAGE, frequency_hz=w / (2 * np.pi)) from None
        return lu


def _is_symmetric(X: sp.csc_matrix) -> bool:
    """X = X^T to round-off (1e-12 of its largest entry)."""
    return X.nnz == 0 or abs(X - X.T).max() <= 1e-12 * abs(X).max()


def _column_major_keys(X: sp.csc_matrix) -> NDArray[np.int64]:
    """col * n + row of every stored entry of a CSC matrix with sorted indices (ascending)."""
    cols = np.repeat(np.arange(X.shape[1], dtype=np.int64), np.diff(X.indptr))
    return cols * X.shape[0] + X.indices.astype(np.int64)


def _solve(lu: Factor, rhs: NDArray[np.complex128], w: float) -> NDArray[np.complex128]:
    """lu \\ rhs, refusing a non-finite answer (a numerically singular matrix)."""
    try:
        x = lu.solve(np.ascontiguousarray(rhs, dtype=np.complex128))
    except SolverError:
        x = np.full(rhs.shape, np.nan)
    if not np.all(np.isfinite(x)):
        raise AccuracyError(f"the direct solve at {w / (2 * np.pi):.6g} Hz gave non-finite values "
                            f"(numerically singular dynamic stiffness)", stage=STAGE,
                            frequency_hz=w / (2 * np.pi))
    return x


class _Tracker:
    """Monotone progress reports from an estimate of the work units still to come."""

    def __init__(self, progress: Progress | None, total: float) -> None:
        self.progress, self.total, self.done, self.last = progress, max(total, 1.0), 0.0, 0.0

    def step(self, units: float = 1.0) -> None:
        self.done += units
        self.report(min(self.done / self.total, 0.99))

    def retarget(self, remaining: float) -> None:
        """Rescale so that ``remaining`` more units end at 1 from where progress now stands."""
        self.total = max(remaining, 1.0) / max(1.0 - self.last, 0.01)
        self.done = self.total - max(remaining, 1.0)

    def report(self, fraction: float) -> None:
        if self.progress is not None and fraction >= self.last:
            self.last = fraction
            self.progress(float(fraction))


def frequency_response(K: ArrayLike, C: ArrayLike, M: ArrayLike, F: ArrayLike, outputs: ArrayLike,
                       frequencies_hz: ArrayLike, method: Literal["reduced", "direct"] = "reduced",
                       tolerance: float = 0.01, progress: Progress | None = None,
                       F_damping: ArrayLike | None = None) -> SweepResult:
    """Transfer H = u / U_h at the output dofs for base motion along x, y, z (module docstring).

    K, C, M: sparse (n, n), symmetric for the stick state (any square sparse pattern works;
    symmetry is what makes the one-sided projection match the most moments). F: (n, 3) stiffness
    coupling to the moving supports times their unit translations; F_damping: (n, 3) damping
    coupling likewise, or None. outputs: sparse (3 n_out, n), rows x, y, z of output 0, then of
    output 1, ... frequencies_hz: (nf,) non-negative. Returns a SweepResult; raises
    InvalidModelError for inconsistent input and AccuracyError when the direct solve itself is
    impossible (singular dynamic stiffness).
    """
    pencil, out, freqs = _validated(K, C, M, F, F_damping, outputs, frequencies_hz, tolerance)
    if method == "direct":
        tracker = _Tracker(progress, len(freqs))
        transfer = _direct(pencil, out, freqs, tracker)
        tracker.report(1.0)
        return SweepResult(freqs, transfer, "direct", 0, [], 0.0, tolerance, False)
    if method != "reduced":
        raise InvalidModelError(f"unknown sweep method {method!r}; use 'reduced' or 'direct'", stage=STAGE)
    return _reduced(pencil, out, freqs, tolerance, progress)


def _validated(K: ArrayLike, C: ArrayLike, M: ArrayLike, F: ArrayLike, D: ArrayLike | None,
               outputs: ArrayLike, frequencies_hz: ArrayLike,
               tolerance: float) -> tuple[_Pencil, sp.csr_matrix, NDArray[np.float64]]:
    """Shapes, finiteness and ranges of the inputs, as the pencil, output map and grid."""
    n = K.shape[0]
    for name, X in (("K", K), ("C", C), ("M", M)):
        if X.shape != (n, n):
            raise InvalidModelError(f"{name} has shape {X.shape}, expected ({n}, {n})", stage=STAGE)
        data = sp.csc_matrix(X).data
        if not np.all(np.isfinite(data)):
            raise InvalidModelError(f"{name} has non-finite entries", stage=STAGE)
    F = np.asarray(F, dtype=np.float64)
    D = np.zeros_like(F) if D is None else np.asarray(D, dtype=np.float64)
    for name, X in (("F", F), ("F_damping", D)):
        if X.shape != (n, 3) or not np.all(np.isfinite(X)):
            raise InvalidModelError(f"{name} must be finite with shape ({n}, 3), got {X.shape}", stage=STAGE)
    if not (np.any(F) or np.any(D)):
        raise InvalidModelError("F and F_damping are zero: no support couples the model to the moving base",
                                stage=STAGE)
    out = sp.csr_matrix(outputs, dtype=np.float64)
    if out.shape[1] != n or out.shape[0] == 0 or out.shape[0] % 3:
        raise InvalidModelError(f"outputs has shape {out.shape}, expected (3 n_out, {n})", stage=STAGE)
    freqs = np.asarray(frequencies_hz, dtype=np.float64).reshape(-1)
    if freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs < 0):
        raise InvalidModelError("frequencies_hz must be a non-empty list of finite values >= 0", stage=STAGE)
    if not tolerance > 0:
        raise InvalidModelError(f"tolerance must be positive, got {tolerance}", stage=STAGE)
    return _Pencil(K, C, M, F, D), out, freqs


def _as_transfer(y: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """(..., 3 n_out, 3) output rows -> (..., n_out, 3, 3) [output, response axis, excitation axis]."""
    return y.reshape(*y.shape[:-2], y.shape[-2] // 3, 3, 3)


def _direct_at(pencil: _Pencil, out: sp.csr_matrix, w: float) -> NDArray[np.complex128]:
    """The exact transfer at w, (n_out, 3, 3)."""
    return _as_transfer(out @ _solve(pencil.factor(w), pencil.load(w), w))


def _direct(pencil: _Pencil, out: sp.csr_matrix, freqs: NDArray[np.float64], tracker: _Tracker,
            known: dict[float, NDArray[np.complex128]] | None = None) -> NDArray[np.complex128]:
    """Direct solves at every frequency, (nf, n_out, 3, 3); ``known`` holds ones already done."""
    transfer = np.empty((len(freqs), out.shape[0] // 3, 3, 3), dtype=np.complex128)
    for i, f in enumerate(freqs):
        if known is not None and f in known:
            transfer[i] = known[f]
            continue
        transfer[i] = _direct_at(pencil, out, 2 * np.pi * f)
        tracker.step()
    return transfer


def _arnoldi_moments(pencil: _Pencil, lu: Factor, w0: float, u0: NDArray[np.complex128],
                     steps: int) -> NDArray[np.complex128]:
    """Spanning set of the second-order Krylov space at s0 = i w0, (n, m) complex, from the
    factor ``lu`` of A0 and u0 = A0^-1 [F, D] (n, 6).

    About s0 the pencil is A0 + sigma A1 + sigma^2 A2 (A0 = K + s0 C + s0^2 M, A1 = C + 2 s0 M,
    A2 = M) and the load b0 + sigma b1 (b0 = F + s0 D, b1 = D), so the moments of u obey
    A0 u_k = b_k - A1 u_{k-1} - A2 u_{k-2}. On pairs [u_k; u_{k-1}] this is the first-order
    operator Op[x; y] = [-A0^-1 (A1 x + A2 y); x] started from [A0^-1 [F, D]; 0]: block
    Arnoldi on it (2n-vectors, full re-orthogonalisation, deflation) keeps the directions
    independent where plain moment recursion would align them with the nearest pole. The
    top halves span u_0 .. u_{steps-1}.
    """
    n, s0 = pencil.n, 1j * w0
    block = _orthonormal_new(np.vstack([u0, np.zeros_like(u0)]), None)
    blocks = [block]
    for _ in range(steps - 1):
        x, y = block[:n], block[n:]
        rhs = pencil.C @ x + 2 * s0 * (pencil.M @ x) + pencil.M @ y
        candidate = np.vstack([-_solve(lu, rhs, w0), x])
        block = _orthonormal_new(candidate, np.hstack(blocks))
        if block.shape[1] == 0:
            break
        blocks.append(block)
    return np.hstack(blocks)[:n]


def _orthonormal_new(candidate: NDArray, basis: NDArray | None) -> NDArray:
    """Orthonormal directions of ``candidate`` (columns) not yet in the orthonormal ``basis``.

    Columns are normalised, projected out of ``basis`` twice (classical Gram-Schmidt with
    re-orthogonalisation) and compressed by a thin SVD; singular values below DEFLATION
    (relative to the unit columns) are spanned already and dropped.
    """
    norms = np.linalg.norm(candidate, axis=0)
    cand = candidate[:, norms > 0] / norms[norms > 0]
    if basis is not None and basis.shape[1]:
        for _ in range(2):
            cand = cand - basis @ (basis.conj().T @ cand)
    if cand.shape[1] == 0:
        return cand
    u, s, _ = la.svd(cand, full_matrices=False, check_finite=False)
    return u[:, s > DEFLATION]


@dataclass
class _ReducedModel:
    """Galerkin projection on the real orthonormal basis V (n, r), evaluated through one QZ.

    The reduced quadratic K_r + s C_r + s^2 M_r is linearised with y = s z / g as the pencil
    A + s B, A = [[K_r, 0], [0, d g I]], B = [[C_r, g M_r], [-d I, 0]] (second row: d (g y - s z)
    = 0), with g = sqrt(|K_r| / |M_r|) and d = |K_r| / g so that all blocks are of one size. Its
    complex QZ (generalised Schur) form A = Q S Z^H, B = Q T Z^H turns every frequency into one
    triangular solve (S + s T) p = Q^H [b; 0], O(r^2) instead of a dense LU per frequency, and
    is backward stable however close to defective the reduced modes are. ``gram`` = W^T W of
    W = [F, D, K V, C V, M V] (6 + 3r square) gives the residual indicator.
    """

    S: NDArray[np.complex128]
    T: NDArray[np.complex128]
    QF: NDArray[np.complex128]
    QD: NDArray[np.complex128]
    Z: NDArray[np.complex128]
    out: NDArray[np.float64]
    gram: NDArray[np.float64]

    @classmethod
    def project(cls, pencil: _Pencil, out: sp.csr_matrix, V: NDArray[np.float64]) -> "_ReducedModel":
        KV, CV, MV = pencil.times(V)
        W = np.hstack([pencil.F, pencil.D, KV, CV, MV])
        Kr, Cr, Mr, r = V.T @ KV, V.T @ CV, V.T @ MV, V.shape[1]
        k_norm = max(np.linalg.norm(Kr), np.finfo(float).tiny)
        g = np.sqrt(k_norm / max(np.linalg.norm(Mr), np.finfo(float).tiny))
        d, eye, zero = k_norm / g, np.eye(r), np.zeros((r, r))
        A = np.block([[Kr, zero], [zero, d * g * eye]])
        B = np.block([[Cr, g * Mr], [-d * eye, zero]])
        S, T, Q, Z = la.qz(A, B, output="complex", check_finite=False)
        pad = np.zeros((r, 3))
        QF = Q.conj().T @ np.vstack([V.T @ pencil.F, pad])
        QD = Q.conj().T @ np.vstack([V.T @ pencil.D, pad])
        return cls(S, T, QF, QD, Z[:r], np.asarray(out @ V), W.T @ W)

    def solve(self, freqs: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Reduced coordinates z (nf, r, 3) of (K_r + i w C_r - w^2 M_r) z = F_r + i w D_r;
        NaN where the small system is singular."""
        p = np.empty((len(freqs), self.S.shape[0], 3), dtype=np.complex128)
        for i, f in enumerate(freqs):
            s = 2j * np.pi * f
            try:
                p[i] = la.solve_triangular(self.S + s * self.T, self.QF + s * self.QD, check_finite=False)
            except la.LinAlgError:
                p[i] = np.nan
        return self.Z @ p

    def transfer(self, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """(nf, n_out, 3, 3) from reduced coordinates (nf, r, 3)."""
        return _as_transfer(self.out @ z)

    def relative_residual(self, freqs: NDArray[np.float64], z: NDArray[np.complex128]) -> NDArray[np.float64]:
        """||b - A V z||_F / ||b||_F per frequency (nf,), from the Gram matrix: the error
        indicator that places checks and expansion points (it follows the output error
        within a small factor on the test lattices, docs/harmonic.md)."""
        w = 2 * np.pi * freqs[:, None, None]
        eye = np.broadcast_to(np.eye(3), (len(freqs), 3, 3))
        coef = np.concatenate([eye, 1j * w * eye, -z, -1j * w * z, w ** 2 * z], axis=1)
        res2 = np.sum(coef.conj() * (self.gram @ coef), axis=(1, 2)).real
        load2 = np.sum(coef[:, :6].conj() * (self.gram[:6, :6] @ coef[:, :6]), axis=(1, 2)).real
        eta = np.sqrt(np.clip(res2, 0.0, None) / load2)
        return np.where(np.isfinite(eta), eta, np.inf)


def _relative_error(H: NDArray[np.complex128], H_ref: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Error measure per frequency (nf,) of transfers (nf, n_out, 3, 3): the largest over the
    outputs p of ||H_p - H_ref,p||_F / max(||H_ref,p||_F, ERROR_FLOOR ||I||_F); an output whose
    transmissibility is below ERROR_FLOOR is judged by its absolute error."""
    diff = np.sqrt(np.sum(np.abs(H - H_ref) ** 2, axis=(2, 3)))
    scale = np.maximum(np.sqrt(np.sum(np.abs(H_ref) ** 2, axis=(2, 3))), ERROR_FLOOR * np.sqrt(3.0))
    err = np.max(diff / scale, axis=1)
    return np.where(np.isfinite(err), err, np.inf)


def initial_expansion_hz(freqs: NDArray[np.float64], count: int = INITIAL_EXPANSION_POINTS) -> NDArray[np.float64]:
    """Expansion frequencies of the first basis: the lowest grid frequency and ``count - 1``
    points at the centres of equal sub-bands above it (dense resonances fill the upper band
    evenly; the low end is quasi-static and one point there carries the static correction)."""
    lo, hi = float(freqs.min()), float(freqs.max())
    if hi == lo:
        return np.array([lo])
    return np.concatenate([[lo], lo + (hi - lo) * (np.arange(count - 1) + 0.5) / (count - 1)])


def _indicator_maxima(grid: NDArray[np.float64], eta: NDArray[np.float64], taken: set[float]) -> list[float]:
    """Grid frequencies of the local maxima of eta, largest first, leaving out ``taken``."""
    padded = np.concatenate([[-np.inf], eta, [-np.inf]])
    peaks = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]))
    ordered = grid[peaks[np.argsort(-eta[peaks], kind="stable")]]
    return [float(f) for f in ordered if float(f) not in taken]


def _check_candidates(grid: NDArray[np.float64], H_red: NDArray[np.complex128], eta: NDArray[np.float64],
                      taken: set[float], wanted: int, first: bool) -> list[float]:
    """Grid frequencies to check next, not yet ``taken``: on the first round the band ends;
    always the peak of ||H_red||; then the largest local maxima of the residual indicator eta."""
    norm = np.sqrt(np.sum(np.abs(H_red) ** 2, axis=(1, 2, 3)))
    first_picks = [grid[0], grid[-1]] if first else []
    picks = first_picks + [grid[np.argmax(np.where(np.isfinite(norm), norm, np.inf))]]
    picks += _indicator_maxima(grid, eta, set())
    chosen: list[float] = []
    for f in picks:
        if float(f) not in taken and float(f) not in chosen and (len(chosen) < wanted or f in first_picks):
            chosen.append(float(f))
    return chosen


def _expand(pencil: _Pencil, out: sp.csr_matrix, basis: NDArray[np.float64],
            f: float) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """The basis grown by the real and imaginary parts of the Krylov space at f, and the
    exact transfer at f (n_out, 3, 3) that the same factorisation gives for free."""
    w = 2 * np.pi * f
    lu = pencil.factor(w)
    u0 = _solve(lu, np.hstack([pencil.F, pencil.D]), w)
    exact = _as_transfer(out @ (u0[:, :3] + 1j * w * u0[:, 3:]))
    moments = _arnoldi_moments(pencil, lu, w, u0, MOMENTS_PER_POINT)
    return np.hstack([basis, _orthonormal_new(np.hstack([moments.real, moments.imag]), basis)]), exact


def _reduced(pencil: _Pencil, out: sp.csr_matrix, freqs: NDArray[np.float64], tolerance: float,
             progress: Progress | None) -> SweepResult:
    """The reduced sweep: greedy enrichment on the residual indicator, direct checks, fall-back.

    While the calibrated indicator ``rho * eta`` exceeds the tolerance somewhere on the grid, the
    grid frequencies of its largest local maxima (POINTS_PER_ROUND of them) become expansion
    points; each one's factorisation also gives the
    exact transfer there, i.e. the true error of the previous basis, which calibrates
    ``rho = max(error / eta)``. Then the basis is checked by direct solves (band ends, reduced
    peak, largest indicator maxima); a failed check becomes the next expansion point.
    """
    tracker = _Tracker(progress, INITIAL_EXPANSION_POINTS + MIN_CHECKS + 4)
    grid = np.unique(freqs)
    basis = np.zeros((pencil.n, 0))
    exact: dict[float, NDArray[np.complex128]] = {}
    for f in initial_expansion_hz(grid):
        basis, exact[float(f)] = _expand(pencil, out, basis, float(f))
        tracker.step()
    rho, first_check = 1.0, True
    for _ in range(MAX_ENRICHMENTS + 1):
        reduced = _ReducedModel.project(pencil, out, basis)
        z = reduced.solve(grid)
        H_grid, eta = reduced.transfer(z), reduced.relative_residual(grid, z)
        greedy = [f for f in _indicator_maxima(grid, eta, set(exact))
                  if rho * eta[np.searchsorted(grid, f)] > tolerance]
        if greedy:
            for f in greedy[:POINTS_PER_ROUND]:
                i = int(np.searchsorted(grid, f))
                basis, exact[f] = _expand(pencil, out, basis, f)
                rho = max(rho, float(_relative_error(H_grid[i][None], exact[f][None])[0]) / eta[i])
                tracker.step()
            continue
        new = _check_candidates(grid, H_grid, eta, set(exact), MIN_CHECKS if first_check else 2, first_check)
        first_check = False
        for f in new:
            exact[f] = _direct_at(pencil, out, 2 * np.pi * f)
            j = int(np.searchsorted(grid, f))
            if eta[j] > 0:
                rho = max(rho, float(_relative_error(H_grid[j][None], exact[f][None])[0]) / eta[j])
            tracker.step()
        checks = sorted(exact)
        errors = _relative_error(reduced.transfer(reduced.solve(np.array(checks))),
                                 np.array([exact[f] for f in checks]))
        worst = float(errors.max())
        if worst <= tolerance:
            tracker.report(1.0)
            return SweepResult(freqs, reduced.transfer(reduced.solve(freqs)), "reduced", basis.shape[1],
                               checks, worst, tolerance, False)
        if basis.shape[1] + _block_size(pencil) > pencil.n // 2:
            break
        f_worst = checks[int(np.argmax(errors))]
        basis, exact[f_worst] = _expand(pencil, out, basis, f_worst)
    else:
        checks = sorted(exact)
        reduced = _ReducedModel.project(pencil, out, basis)
        worst = float(_relative_error(reduced.transfer(reduced.solve(np.array(checks))),
                                      np.array([exact[f] for f in checks])).max())
    tracker.retarget(len(freqs) - len(exact))
    transfer = _direct(pencil, out, freqs, tracker, exact)
    tracker.report(1.0)
    return SweepResult(freqs, transfer, "direct", basis.shape[1], checks, worst, tolerance, True)


def _block_size(pencil: _Pencil) -> int:
    """Largest number of basis vectors one expansion point can add."""
    return 2 * MOMENTS_PER_POINT * int(np.count_nonzero(np.linalg.norm(np.hstack([pencil.F, pencil.D]), axis=0)))
