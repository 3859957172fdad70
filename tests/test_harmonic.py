"""Frequency-response numerics (solver/harmonic.py) against closed forms and the direct solve.

Base-excited oscillators have closed-form transmissibilities (Rao, Mechanical Vibrations,
base excitation: |(k + i w c) / (k - w^2 m + i w c)|); the reduced sweep is compared with
the direct one on a damped 3-D mass-spring lattice with many resonances in 1-500 Hz.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from solver.errors import AccuracyError, InvalidModelError
from solver.harmonic import SweepResult, frequency_response

BAND_HZ = np.arange(1.0, 501.0)
_LATTICE_BONDS = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1),
                  (0, 1, 1), (0, 1, -1))


def _translations(n: int) -> np.ndarray:
    """(n, 3) unit rigid translations L_e of n/3 nodes (node-major dofs)."""
    L = np.zeros((n, 3))
    for e in range(3):
        L[e::3, e] = 1.0
    return L


def _node_selector(nodes: list[int], n: int) -> sp.csr_matrix:
    """Rows x, y, z of each node, (3 len(nodes), n)."""
    rows = (3 * np.asarray(nodes)[:, None] + np.arange(3)).reshape(-1)
    return sp.csr_matrix((np.ones(rows.size), (np.arange(rows.size), rows)), shape=(rows.size, n))


def _block_matrix(i: np.ndarray, j: np.ndarray, blocks: np.ndarray, n: int) -> sp.csr_matrix:
    """Sum of 3x3 blocks (b, 3, 3) at node pairs (i[b], j[b]) as a sparse (n, n) matrix."""
    rows = np.broadcast_to(3 * i[:, None, None] + np.arange(3)[None, :, None], blocks.shape)
    cols = np.broadcast_to(3 * j[:, None, None] + np.arange(3)[None, None, :], blocks.shape)
    return sp.csr_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n))


def lattice_system(shape: tuple[int, int, int], seed: int = 0, spacing_m: float = 0.01,
                   density_kg_m3: float = 1000.0, wave_speed_m_s: float = 7.0,
                   alpha_per_s: float = 2.0, beta_s: float = 2e-4, support_ratio: float = 10.0):
    """A soft-tissue-like block of point masses and springs, base-excited through its z = 0 face.

    Nodes on a cubic grid; springs (axial stiffness k, transverse 0.2 k, lognormal scatter) to
    the axis and face-diagonal neighbours; masses rho h^3 with +-50 % scatter. The z = 0 nodes
    hang on support springs (support_ratio k) and dampers (beta times those) to the moving base.
    Rayleigh damping alpha M + beta K_lattice. With h = 10 mm and c = 7 m/s the resonances fill
    roughly 10 to 600 Hz. Returns K, C, M, F = K_s L, D = C_s L and outputs at four nodes.
    """
    rng = np.random.default_rng(seed)
    index = np.arange(int(np.prod(shape))).reshape(shape)
    pos = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(-1, 3) * spacing_m
    a = np.concatenate([index[tuple(slice(max(0, -d), s - max(0, d)) for d, s in zip(o, shape))].ravel()
                        for o in _LATTICE_BONDS])
    b = np.concatenate([index[tuple(slice(max(0, d), s + min(0, d)) for d, s in zip(o, shape))].ravel()
                        for o in _LATTICE_BONDS])
    n = 3 * index.size
    k0 = wave_speed_m_s ** 2 * density_kg_m3 * spacing_m
    k = k0 * rng.lognormal(0.0, 0.3, a.size)
    e = (pos[b] - pos[a]) / np.linalg.norm(pos[b] - pos[a], axis=1)[:, None]
    nn = e[:, :, None] * e[:, None, :]
    blocks = k[:, None, None] * (nn + 0.2 * (np.eye(3) - nn))
    K_t = (_block_matrix(a, a, blocks, n) + _block_matrix(b, b, blocks, n)
           - _block_matrix(a, b, blocks, n) - _block_matrix(b, a, blocks, n))
    mass = density_kg_m3 * spacing_m ** 3 * rng.uniform(0.5, 1.5, index.size)
    M = sp.diags(np.repeat(mass, 3)).tocsr()
    support_dofs = (3 * index[:, :, 0].ravel()[:, None] + np.arange(3)).ravel()
    K_s = sp.csr_matrix((np.full(support_dofs.size, support_ratio * k0), (support_dofs, support_dofs)),
                        shape=(n, n))
    C_s = beta_s * K_s
    L = _translations(n)
    nx, ny, nz = shape
    outputs = _node_selector([index[nx // 2, ny // 2, nz - 1], index[0, 0, nz - 1],
                              index[nx // 2, 0, nz // 2], index[nx - 1, ny // 2, 1]], n)
    return ((K_t + K_s).tocsr(), (alpha_per_s * M + beta_s * K_t + C_s).tocsr(), M,
            K_s @ L, C_s @ L, outputs)


def _sdof(m: float, k: np.ndarray, c: np.ndarray):
    """One mass m on springs k (3,) and dampers c (3,) to the base, one per axis."""
    K, C, M = sp.diags(k).tocsr(), sp.diags(c).tocsr(), sp.diags(np.full(3, m)).tocsr()
    return K, C, M, np.diag(k), np.diag(c), sp.identity(3, format="csr")


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b)))


SDOF_M = 2.0
SDOF_K = np.array([1.0e5, 4.0e4, 2.0e5])            # 35.6, 22.5, 50.3 Hz
SDOF_C = 2 * 0.05 * np.sqrt(SDOF_K * SDOF_M)        # 5 % of critical damping


@pytest.mark.parametrize("method, bound", [("direct", 1e-10), ("reduced", 1e-3)])
def test_base_excited_sdof_matches_closed_form(method, bound):
    """|H| = |(k + i w c) / (k - w^2 m + i w c)| per axis, no cross-axis response."""
    w = 2 * np.pi * BAND_HZ[:, None]
    closed = (SDOF_K + 1j * w * SDOF_C) / (SDOF_K - w ** 2 * SDOF_M + 1j * w * SDOF_C)
    K, C, M, F, D, out = _sdof(SDOF_M, SDOF_K, SDOF_C)
    sweep = frequency_response(K, C, M, F, out, BAND_HZ, method=method, F_damping=D)
    H = sweep.transfer[:, 0]
    diag = np.einsum("fee->fe", H)
    assert sweep.transfer.shape == (BAND_HZ.size, 1, 3, 3)
    assert _relative(diag, closed) < bound
    assert np.max(np.abs(H - diag[:, :, None] * np.eye(3))) < 1e-12


def test_rayleigh_alpha_on_absolute_velocity_closed_form():
    """C = alpha M damps absolute velocity and does not load the base: H = k / (k - w^2 m + i w alpha m)."""
    alpha = 15.0
    K, _, M, F, _, out = _sdof(SDOF_M, SDOF_K, np.zeros(3))
    sweep = frequency_response(K, alpha * M, M, F, out, BAND_HZ, method="direct")
    w = 2 * np.pi * BAND_HZ[:, None]
    closed = SDOF_K / (SDOF_K - w ** 2 * SDOF_M + 1j * w * alpha * SDOF_M)
    assert _relative(np.einsum("fee->fe", sweep.transfer[:, 0]), closed) < 1e-10


def _chain(m1: float, m2: float, k1: float, k2: float, c1: float, c2: float):
    """base - k1,c1 - m1 - k2,c2 - m2 along each axis; dofs node-major, nodes 1 and 2."""
    I3 = np.eye(3)
    K = sp.csr_matrix(np.kron([[k1 + k2, -k2], [-k2, k2]], I3))
    C = sp.csr_matrix(np.kron([[c1 + c2, -c2], [-c2, c2]], I3))
    M = sp.csr_matrix(np.kron(np.diag([m1, m2]), I3))
    F = np.kron([[k1], [0.0]], I3)
    D = np.kron([[c1], [0.0]], I3)
    return K, C, M, F, D, sp.identity(6, format="csr")


@pytest.mark.parametrize("method, bound", [("direct", 1e-10), ("reduced", 1e-3)])
def test_two_dof_chain_matches_closed_form(method, bound):
    """Cramer's rule on the 2x2 dynamic stiffness: u1 = b a22 / det, u2 = -b a12 / det."""
    m1, m2, k1, k2, c1, c2 = 1.5, 0.4, 8e4, 2e4, 40.0, 6.0
    w = 2 * np.pi * BAND_HZ
    a11 = k1 + k2 - w ** 2 * m1 + 1j * w * (c1 + c2)
    a12 = -(k2 + 1j * w * c2)
    a22 = k2 - w ** 2 * m2 + 1j * w * c2
    b = k1 + 1j * w * c1
    det = a11 * a22 - a12 ** 2
    u1, u2 = b * a22 / det, -b * a12 / det
    K, C, M, F, D, out = _chain(m1, m2, k1, k2, c1, c2)
    sweep = frequency_response(K, C, M, F, out, BAND_HZ, method=method, F_damping=D)
    for e in range(3):
        assert _relative(sweep.transfer[:, 0, e, e], u1) < bound
        assert _relative(sweep.transfer[:, 1, e, e], u2) < bound


def test_two_dof_chain_with_damping_coupling_argument():
    """The same chain through F_damping: dropping it loses exactly the i w c1 U_h load."""
    m1, m2, k1, k2, c1, c2 = 1.5, 0.4, 8e4, 2e4, 40.0, 6.0
    K, C, M, F, D, out = _chain(m1, m2, k1, k2, c1, c2)
    f = np.array([5.0, 40.0, 300.0])
    full = frequency_response(K, C, M, F, out, f, method="direct", F_damping=D).transfer
    stiff = frequency_response(K, C, M, F, out, f, method="direct").transfer
    w = 2 * np.pi * f[:, None, None, None]
    assert np.allclose(stiff * (k1 + 1j * w * c1) / k1, full, rtol=1e-10, atol=0)


def test_lattice_is_symmetric_and_transfer_reciprocal():
    """Symmetric K, C, M: the response at node q to a unit force at node p equals, axis for
    axis transposed, the response at p to a unit force at q (Maxwell-Betti), direct and reduced."""
    K, C, M, _, _, _ = lattice_system((3, 3, 8), seed=3)
    n = K.shape[0]
    for X in (K, C, M):
        assert abs(X - X.T).max() <= 1e-12 * abs(X).max()
    p, q = 5, 60
    sel_p, sel_q = _node_selector([p], n), _node_selector([q], n)
    f = np.linspace(2.0, 400.0, 60)
    for method, bound in (("direct", 1e-10), ("reduced", 1e-2)):
        pq = frequency_response(K, C, M, sel_p.T.toarray(), sel_q, f, method=method).transfer[:, 0]
        qp = frequency_response(K, C, M, sel_q.T.toarray(), sel_p, f, method=method).transfer[:, 0]
        gap = np.linalg.norm(pq - qp.transpose(0, 2, 1), axis=(1, 2)) / np.linalg.norm(pq, axis=(1, 2))
        assert gap.max() < bound


def test_low_frequency_limit_is_rigid_translation():
    """All supports move with the base: at 0 Hz u = L_e exactly (K_lattice L_e = 0), at 1 Hz,
    far below the first resonance and lightly damped, every transmissibility is near 1."""
    K, C, M, F, D, out = lattice_system((4, 4, 10), seed=1, alpha_per_s=0.2, beta_s=2e-5)
    eye = np.broadcast_to(np.eye(3), (4, 3, 3))
    for method in ("direct", "reduced"):
        sweep = frequency_response(K, C, M, F, out, [0.0, 1.0, 100.0], method=method, F_damping=D)
        assert np.max(np.abs(sweep.transfer[0] - eye)) < 1e-9
        assert np.max(np.abs(sweep.transfer[1] - eye)) < 1e-2
        assert np.max(np.abs(sweep.transfer[2] - eye)) > 0.1


def _direct_reference(K, C, M, F, D, out, f):
    return frequency_response(K, C, M, F, out, f, method="direct", F_damping=D).transfer


def _assert_reduced_matches_direct(shape, every, max_basis_fraction):
    K, C, M, F, D, out = lattice_system(shape, seed=0)
    sweep = frequency_response(K, C, M, F, out, BAND_HZ, F_damping=D)
    assert sweep.method == "reduced" and not sweep.fell_back_to_direct
    assert len(sweep.check_frequencies_hz) >= 4 + 4
    assert sweep.max_relative_error <= sweep.tolerance == 0.01
    assert sweep.basis_size < max_basis_fraction * K.shape[0]
    peak = int(np.argmax(np.sum(np.abs(sweep.transfer) ** 2, axis=(1, 2, 3))))
    pick = np.unique(np.r_[np.arange(0, BAND_HZ.size, every), BAND_HZ.size - 1, peak])
    ref = _direct_reference(K, C, M, F, D, out, BAND_HZ[pick])
    scale = np.maximum(np.linalg.norm(ref, axis=(2, 3)), 1e-3 * np.sqrt(3))
    err = np.linalg.norm(sweep.transfer[pick] - ref, axis=(2, 3)) / scale     # per output
    assert err.max() < 0.01
    assert np.abs(ref).max() > 5.0          # resonant: the check is not a quasi-static one
    return sweep


def test_reduced_matches_direct_on_lattice():
    """540 dofs, many resonances in the band: within 1 % of direct at 12 frequencies."""
    _assert_reduced_matches_direct((3, 3, 20), 50, 0.5)


@pytest.mark.slow
def test_reduced_matches_direct_on_larger_lattice():
    """3000 dofs: within 1 % of direct at 50 frequencies."""
    _assert_reduced_matches_direct((5, 5, 40), 10, 0.25)


@pytest.mark.parametrize("skew", [0.0, 0.05])
def test_direct_solve_above_superlu_size_matches_a_reference_lu(skew):
    """2160 dofs, above solver.linalg.SMALL: the symmetric pencil goes to PARDISO's
    complex-symmetric LDL^T of its upper triangle, one with a skew part in K (a follower load's
    stiffness) to its complex LU; both against SuperLU on the whole matrix."""
    from scipy.sparse.linalg import spsolve

    K, C, M, F, D, out = lattice_system((3, 3, 80), seed=4)
    R = sp.random(K.shape[0], K.shape[0], density=2e-4, random_state=6) * abs(K).max()
    K = (K + skew * (R - R.T)).tocsr()
    f = np.array([3.0, 120.0, 480.0])
    H = _direct_reference(K, C, M, F, D, out, f)
    for i, w in enumerate(2 * np.pi * f):
        u = spsolve((K + 1j * w * C - w * w * M).tocsc(), F + 1j * w * D)
        ref = (out @ u).reshape(-1, 3, 3)
        assert np.max(np.abs(H[i] - ref)) <= 1e-8 * np.abs(ref).max()


def test_fall_back_to_direct_when_tolerance_unreachable():
    K, C, M, F, D, out = lattice_system((2, 2, 5), seed=2)
    f = np.linspace(1.0, 500.0, 25)
    sweep = frequency_response(K, C, M, F, out, f, tolerance=1e-15, F_damping=D)
    assert sweep.fell_back_to_direct and sweep.method == "direct"
    assert sweep.max_relative_error > 1e-15
    ref = _direct_reference(K, C, M, F, D, out, f)
    assert np.max(np.abs(sweep.transfer - ref)) <= 1e-12 * np.abs(ref).max()


def test_progress_is_monotone_and_ends_at_one():
    K, C, M, F, D, out = lattice_system((3, 3, 6), seed=2)
    for method in ("reduced", "direct"):
        seen: list[float] = []
        frequency_response(K, C, M, F, out, np.linspace(1, 500, 30), method=method, F_damping=D,
                           progress=seen.append)
        assert seen and seen[-1] == 1.0 and all(0 <= a <= b for a, b in zip(seen, seen[1:]))


def test_singular_dynamic_stiffness_raises():
    """Undamped mass on a spring exactly at its natural frequency: no result, an AccuracyError."""
    w = 2 * np.pi * 10.0
    K, C, M, F, _, out = _sdof(1.0, np.full(3, w * w), np.zeros(3))
    for method in ("direct", "reduced"):
        with pytest.raises(AccuracyError):
            frequency_response(K, C, M, F, out, [5.0, 10.0, 20.0], method=method)


def test_invalid_input_is_rejected():
    K, C, M, F, D, out = _sdof(SDOF_M, SDOF_K, SDOF_C)
    with pytest.raises(InvalidModelError):
        frequency_response(K, C, M, F[:, :2], out, BAND_HZ)
    with pytest.raises(InvalidModelError):
        frequency_response(K, C, M, F, out[:2], BAND_HZ)
    with pytest.raises(InvalidModelError):
        frequency_response(K, C, M, F, out, [-1.0, 2.0])
    with pytest.raises(InvalidModelError):
        frequency_response(K, C, M, 0 * F, out, BAND_HZ)
    with pytest.raises(InvalidModelError):
        frequency_response(K, C, M, F, out, BAND_HZ, method="modal")


def test_direct_sweep_reports_no_reduction():
    sweep = frequency_response(*_sdof(SDOF_M, SDOF_K, SDOF_C)[:4], sp.identity(3, format="csr"),
                               [10.0, 20.0], method="direct")
    assert isinstance(sweep, SweepResult)
    assert (sweep.method, sweep.basis_size, sweep.check_frequencies_hz, sweep.max_relative_error,
            sweep.fell_back_to_direct) == ("direct", 0, [], 0.0, False)
