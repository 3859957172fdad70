"""Vectorised total-Lagrangian assembly: tetra10 soft tissue and triangle6 skin membrane.

Both assemblers share one kernel. At each quadrature point of each element, with reference
gradients G_aL = dN_a/dX_L (d = 3 for the solid, d = 2 in-plane for the membrane) and the
(3 x d) deformation gradient F = F_ref + sum_a u_a G_a:
  internal force  f_ai = int F_iJ S_JL G_aL dV,
  tangent         K_aibk = int G_aL (F_iJ CC_JLMN F_kM + delta_ik S_LN) G_bN dV
(material + geometric part; Bathe, *Finite Element Procedures*, 6.2.3; Bonet & Wood 2008,
ch. 9). Dofs are node-major, ``3 * node + component``.

Vectorisation: G_qaL = dN_a/dxi_alpha (q) J^-1_alpha L (q, e), and dN/dxi is the same for
every element, so after pulling D back to the reference cell (H_alpha i beta k =
J^-1_alpha L D_iLkN J^-1_beta N per (q, e)) the element matrices of all elements are one BLAS
product Phi @ H with the constant Phi_(ab),(q alpha beta) = dN_a/dxi_alpha dN_b/dxi_beta over
the node pairs a <= b (likewise for forces and mass). Element arrays are laid out
(pair, e, i, k) so no transposes are needed. The sparse pattern, the map from element
entries to CSR data and the transpose permutation (the matrix is assembled as A + A^T,
exactly symmetric) are built once per mesh; each call refills values with one
``np.bincount`` and one gather.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.elements import (solid_jacobians, surface_frames, tet10_shape, tet10_shape_gradients,
                             tet_quadrature, tri6_shape, tri6_shape_gradients, tri_quadrature)
from solver.errors import ConvergenceError, InvalidModelError
from solver.materials import InvariantTangent, LinearElasticMembrane, MooneyRivlin, cofactor3, det3

STIFFNESS_DEGREE_TET = 2
"""4-point rule (C3D10): exact for the linear stiffness of a straight-sided tetra10."""
MASS_DEGREE_TET = 5
"""14-point rule: the consistent mass N_a N_b is degree 4."""
STIFFNESS_DEGREE_TRI = 2
"""3-point rule (STRI65/CPS6)."""
MASS_DEGREE_TRI = 4
"""6-point rule for the consistent membrane mass."""


class _SparsePattern:
    """CSR pattern of a mesh's element matrices and the map from element entries to CSR data.

    conn (m, k); ``parts`` are contiguous element slices (the material regions) with one
    entry map each, so a part's element matrices are scattered without copying. A symmetric
    element matrix is passed as its node-pair blocks for the pairs a <= b (``pairs``,
    P = k (k + 1) / 2) laid out (P, m', 3, 3) = (pair, e, i, k'), with the diagonal blocks
    halved (``pair_weight``); the global matrix is then A + A^T, exactly symmetric. Element
    vectors are (k, m, 3) = (a, e, i). The pattern is built at node-block level (one unique
    over the m k^2 node pairs), then expanded to dofs; ``transpose`` maps the CSR data of A
    to the CSR data of A^T.
    """

    def __init__(self, conn: NDArray[np.int64], n_nodes: int, parts: Sequence[slice]) -> None:
        m, k = conn.shape
        self.n_dofs = 3 * n_nodes
        self.pairs = np.array(np.triu_indices(k)).T                          # (P, 2)
        self.pair_weight = np.where(self.pairs[:, 0] == self.pairs[:, 1], 0.5, 1.0)
        keys = conn.T[:, None, :] * n_nodes + conn.T[None, :, :]              # (a, b, e)
        block_keys, block_of = np.unique(keys.ravel(), return_inverse=True)
        block_of = block_of.reshape(k, k, m)[self.pairs[:, 0], self.pairs[:, 1]][..., None, None]
        block_row, block_col = block_keys // n_nodes, block_keys % n_nodes
        count = np.bincount(block_row, minlength=n_nodes)
        block_ptr = np.concatenate([[0], np.cumsum(count)])
        # Dof row 3A+i holds 3*count[A] entries, from 9*block_ptr[A] + 3*i*count[A].
        row_start = 9 * block_ptr[:-1, None] + 3 * np.arange(3)[None, :] * count[:, None]
        self.nnz = int(9 * block_ptr[-1])
        self.indptr = np.append(row_start.ravel(), self.nnz).astype(np.int32)
        a_node = conn.T[self.pairs[:, 0]][:, :, None, None]                   # (P, e, 1, 1)
        i = np.arange(3)[:, None]
        kk = np.arange(3)[None, :]
        entry_map = (9 * block_ptr[a_node] + 3 * i * count[a_node]
                     + 3 * (block_of - block_ptr[a_node]) + kk)             # (P, e, i, k)
        self.entry_maps = tuple(np.ascontiguousarray(entry_map[:, part]) for part in parts)
        local = np.arange(len(block_keys)) - block_ptr[block_row]
        block_pos = (9 * block_ptr[block_row, None, None] + 3 * i * count[block_row, None, None]
                     + 3 * local[:, None, None] + kk)                        # (blocks, i, k)
        self.indices = np.empty(self.nnz, dtype=np.int32)
        self.indices[block_pos.ravel()] = np.broadcast_to(
            3 * block_col[:, None, None] + kk, block_pos.shape).ravel()
        probe = sp.csr_matrix((np.arange(self.nnz, dtype=float), self.indices, self.indptr),
                              shape=(self.n_dofs, self.n_dofs)).T.tocsr()
        probe.sort_indices()
        self.transpose = probe.data.astype(np.int64)
        self.dofs = 3 * conn.T[:, :, None] + np.arange(3)                   # (a, e, i)

    def accumulate(self, ke: NDArray[np.float64], part: int) -> NDArray[np.float64]:
        """CSR data (nnz,) of A from the pair blocks ke (P, m', 3, 3) of part ``part``."""
        return np.bincount(self.entry_maps[part].ravel(), weights=ke.ravel(),
                           minlength=self.nnz)

    def symmetric(self, data: NDArray[np.float64]) -> NDArray[np.float64]:
        """CSR data (nnz,) of A + A^T from the CSR data of A."""
        return data + data[self.transpose]

    def matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """The symmetric (3n, 3n) CSR matrix A + A^T from the CSR data of A."""
        return sp.csr_matrix((self.symmetric(data), self.indices.copy(),
                              self.indptr.copy()), shape=(self.n_dofs, self.n_dofs))

    def vector(self, fe: NDArray[np.float64]) -> NDArray[np.float64]:
        """Sum of element vectors fe (k, m, 3) into the global (3n,) vector."""
        return np.bincount(self.dofs.ravel(), weights=fe.ravel(), minlength=self.n_dofs)


class _Kernel:
    """Total-Lagrangian kinematics, forces and tangents on one element set (q points, k nodes).

    dn_dxi (q, k, d) reference gradients; jinv (q, m, d, d) inverse reference Jacobians
    (dN/dX = dN/dxi jinv); wdet (q, m) weight * det J (* thickness for the membrane);
    f_ref (q, m, 3, d) dX/dY (identity for the solid, the in-plane basis for the membrane).
    Element matrices come out as node-pair blocks in the layout of ``_SparsePattern``.
    """

    def __init__(self, pattern: _SparsePattern, conn: NDArray[np.int64],
                 dn_dxi: NDArray[np.float64], jinv: NDArray[np.float64],
                 wdet: NDArray[np.float64], f_ref: NDArray[np.float64]) -> None:
        q, k, d = dn_dxi.shape
        self.conn, self.jinv, self.wdet, self.f_ref = conn, jinv, wdet, f_ref
        self.dn_rows = dn_dxi.transpose(0, 2, 1).reshape(q * d, k)          # (q alpha, a)
        self.dn_cols = self.dn_rows.T.copy()                                # (a, q alpha)
        a, b = pattern.pairs.T
        self.pair_weight = pattern.pair_weight
        self.phi = (pattern.pair_weight[:, None, None, None]
                    * np.einsum("qpx,qpy->pqxy", dn_dxi[:, a], dn_dxi[:, b])
                    ).reshape(len(a), q * d * d)                            # (P, q alpha beta)
        self.pairs = pattern.pairs
        self.shape = (q, k, d)

    def deformation_gradient(self, u: NDArray[np.float64], elements: slice = slice(None)
                             ) -> NDArray[np.float64]:
        """F (q, m', 3, d) at the quadrature points of ``elements``."""
        q, k, d = self.shape
        u_t = np.asarray(u, dtype=float).reshape(-1, 3)[self.conn[elements].T]  # (a, e, i)
        m = u_t.shape[1]
        grad_xi = (self.dn_rows @ u_t.reshape(k, m * 3)).reshape(q, d, m, 3)
        return self.f_ref[:, elements] + np.einsum("qxmi,qmxl->qmil", grad_xi,
                                                    self.jinv[:, elements])

    def forces(self, f: NDArray[np.float64], s: NDArray[np.float64],
               elements: slice = slice(None)) -> NDArray[np.float64]:
        """Element forces (k, m', 3): f_ai = sum_q w F_iJ S_JL G_aL."""
        return self.nodal_forces(np.matmul(f, s) * self.wdet[:, elements, None, None], elements)

    def nodal_forces(self, p: NDArray[np.float64], elements: slice = slice(None)) -> NDArray[np.float64]:
        """Element forces (k, m', 3): f_ai = sum_q P_iL G_aL from the weighted first
        Piola-Kirchhoff stress p (q, m', 3, d) = w P at the quadrature points of ``elements``.

        r_(q alpha)(e i) = J^-1_alpha L P_iL as batched d x d by d x 3 products (on the coarse
        mesh's hand tissue 1.6 to 1.8 times as fast as the equivalent einsum, 2026-12-21)."""
        q, k, d = self.shape
        r = np.matmul(self.jinv[:, elements], np.swapaxes(p, -1, -2))       # (q, e, alpha, i)
        r = np.ascontiguousarray(r.transpose(0, 2, 1, 3))                   # (q, alpha, e, i)
        return (self.dn_cols @ r.reshape(q * d, -1)).reshape(k, -1, 3)

    def tangents(self, f: NDArray[np.float64], s: NDArray[np.float64], cc: NDArray[np.float64],
                 elements: slice = slice(None)) -> NDArray[np.float64]:
        """Element tangent pair blocks (P, m', 3, 3), material plus geometric part.

        D_iLkN = w (F_iJ CC_JLMN F_kM + delta_ik S_LN); H_alpha i beta k = J^-1_alpha L
        D_iLkN J^-1_beta N; K_(ab)(eik) = Phi_(ab)(q alpha beta) H_(q alpha beta)(e i k).
        """
        q, k, d = self.shape
        d4 = np.einsum("qmij,qmjlpn,qmkp->qmilkn", f, cc, f, optimize=True)
        d4 += np.einsum("ik,qmln->qmilkn", np.eye(3), s)
        d4 *= self.wdet[:, elements, None, None, None, None]
        jinv = self.jinv[:, elements]
        h = np.einsum("qmxl,qmilkn,qmyn->qxymik", jinv, d4, jinv, optimize=True)
        return (self.phi @ h.reshape(q * d * d, -1)).reshape(len(self.phi), -1, 3, 3)

    def invariant_tangents(self, f: NDArray[np.float64], s: NDArray[np.float64], t: InvariantTangent,
                           elements: slice = slice(None)) -> NDArray[np.float64]:
        """Element tangent pair blocks (P, m', 3, 3) of a solid law given by its invariant terms
        (``solver.materials.InvariantTangent``), without forming the 81 components of CC.

        Each term of CC pulls back to the reference cell in closed form. With A_p = F V_p J^-T
        (i, alpha), B = A_1 = F J^-T, E = A_3 = F C^-1 J^-T, b = F F^T, G = J^-1 J^-T and
        G_i = J^-1 (S - 2 w3_i3 C^-1) J^-T, using F C^-1 F^T = 1:
        H_(alpha i)(beta k) = w [4 sum_pq M_pq A_p,i alpha A_q,k beta - 2 w2 b_ik G_alpha beta
                                 - 2 w2 B_i beta B_k alpha - 2 w3_i3 E_i beta E_k alpha
                                 + delta_ik G_i,alpha beta],
        the H of ``tangents`` (material plus geometric part). The quadrature points are put on
        the trailing axes (q, m') so every product runs over them in one contiguous loop.
        """
        q, _, d = self.shape
        fs, js = _trailing(f), _trailing(self.jinv[:, elements])             # (3, 3, q, m)
        m = fs.shape[-1]
        basis = _trailing(t.basis)                                                  # (p, 3, 3, q, m)
        a = np.einsum("pilqm,alqm->piaqm", np.einsum("ijqm,pjlqm->pilqm", fs, basis), js)
        c = np.einsum("prqm,rkbqm->pkbqm", _trailing(t.coef), a)
        h = 4.0 * np.einsum("piaqm,pkbqm->aibkqm", a, c)                     # (alpha, i, beta, k, q, m)
        w2, w3_i3 = 2.0 * t.w2, 2.0 * t.w3_i3                                 # (q, m)
        b_left = np.einsum("ijqm,kjqm->ikqm", fs, fs)
        g = np.einsum("alqm,blqm->abqm", js, js)
        g_i = np.einsum("anqm,bnqm->abqm",
                        np.einsum("alqm,lnqm->anqm", js, _trailing(s) - w3_i3 * _trailing(t.c_inv)), js)
        h -= (w2 * g)[:, None, :, None] * b_left[None, :, None, :]
        for coef, z in ((w2, a[0]), (w3_i3, a[2])):
            h -= (coef * z)[None, :, :, None] * np.swapaxes(z, 0, 1)[:, None, None, :]
        for i in range(3):
            h[:, i, :, i] += g_i
        h *= np.ascontiguousarray(self.wdet[:, elements])
        h = np.ascontiguousarray(h.transpose(4, 0, 2, 5, 1, 3)).reshape(q * d * d, m * 9)
        return (self.phi @ h).reshape(len(self.phi), m, 3, 3)

    def masses(self, shape: NDArray[np.float64], wdet_rho: NDArray[np.float64]
               ) -> NDArray[np.float64]:
        """Consistent element mass pair blocks (P, m, 3, 3) from N (q', k), rho w det J (q', m)."""
        a, b = self.pairs.T
        n_ab = self.pair_weight[:, None] * (shape[:, a] * shape[:, b]).T     # (P, q')
        return (n_ab @ wdet_rho)[:, :, None, None] * np.eye(3)


def _trailing(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """A per-quadrature-point array (q, m, ...) as a contiguous (..., q, m) array."""
    return np.ascontiguousarray(np.moveaxis(x, (0, 1), (-2, -1)))


def _right_cauchy_green(f: NDArray[np.float64]) -> NDArray[np.float64]:
    """C = F^T F (..., d, d) from F (..., 3, d)."""
    return np.einsum("...ji,...jk->...ik", f, f)


class SolidAssembler:
    """Total-Lagrangian tetra10 Mooney-Rivlin soft tissue (Eq. (1)), 4-point quadrature.

    nodes (n, 3) reference coordinates in m; tets (m, 10) VTK order; ``materials[region[e]]``
    is element e's law. Displacements u are (n, 3) or (3n,) node-major, in m. Internally the
    elements are sorted by region so each material works on a contiguous slice.

    ``mean_dilatation`` (the default) makes the element the mixed P2/P0 one of Simo, Taylor and
    Pister (1985) with the pressure condensed out: the volumetric energy of element e is
    V_e U(Theta_e), Theta_e = (1/V_e) int J dV its mean dilatation, so one pressure
    p_e = U'(Theta_e) acts on the whole element; the isochoric part of Eq. (1) is unchanged.
    It removes the volumetric stiffening the pointwise U(J) keeps in thin, confined layers of
    nearly incompressible tissue such as the finger pads (docs/elements.md). ``False`` is the
    plain displacement element (CalculiX's C3D10).
    """

    def __init__(self, nodes: NDArray[np.float64], tets: NDArray[np.int64],
                 materials: Sequence[MooneyRivlin], region: NDArray[np.int64],
                 mean_dilatation: bool = True) -> None:
        self.mean_dilatation = mean_dilatation
        self.nodes = np.asarray(nodes, dtype=float)
        self.tets = np.asarray(tets, dtype=np.int64)
        self.materials = tuple(materials)
        self.region = np.asarray(region, dtype=np.int64)
        if self.region.shape != (len(self.tets),) or (
                len(self.tets) and not 0 <= self.region.min() <= self.region.max()
                < len(self.materials)):
            raise InvalidModelError("tet regions must index the material list, one per tet",
                                    stage="assembly")
        self.order = np.argsort(self.region, kind="stable")                 # internal -> input
        bounds = np.searchsorted(self.region[self.order], np.arange(len(self.materials) + 1))
        self.region_slices = tuple(slice(int(lo), int(hi))
                                   for lo, hi in zip(bounds[:-1], bounds[1:]))
        conn = self.tets[self.order]
        xi, w = tet_quadrature(STIFFNESS_DEGREE_TET)
        dn_dxi = tet10_shape_gradients(xi)
        jinv, det = solid_jacobians(self.nodes[conn], dn_dxi)
        self.pattern = _SparsePattern(conn, len(self.nodes), self.region_slices)
        self.kernel = _Kernel(self.pattern, conn, dn_dxi, jinv, w[:, None] * det,
                              np.broadcast_to(np.eye(3), jinv.shape))
        self.volume = self.kernel.wdet.sum(axis=0)                          # (m,) V_e

    def _checked_gradient(self, u: NDArray[np.float64], elements: slice = slice(None)
                          ) -> NDArray[np.float64]:
        """F (q, m', 3, 3); raises ConvergenceError if some det F <= 0 (an inverted element)."""
        f = self.kernel.deformation_gradient(u, elements)
        det = det3(f)
        if det.size and det.min() <= 0.0:
            internal = np.arange(len(self.tets))[elements][np.unravel_index(np.argmin(det),
                                                                             det.shape)[1]]
            worst = int(self.order[internal])
            raise ConvergenceError(
                f"element {worst} inverted: det F = {det.min():.3g} <= 0 at a quadrature point",
                stage="assembly", element=worst, min_det_f=float(det.min()))
        return f

    def residual_and_tangent(self, u: NDArray[np.float64]
                             ) -> tuple[NDArray[np.float64], sp.csr_matrix]:
        """Internal force f_int (3n,) = int B^T S dV and the consistent tangent (3n, 3n),
        material plus geometric, exactly symmetric. Raises ConvergenceError if det F <= 0."""
        force, data = self.residual_and_tangent_data(u)
        p = self.pattern
        return force, sp.csr_matrix((data, p.indices.copy(), p.indptr.copy()), shape=(p.n_dofs, p.n_dofs))

    def residual_and_tangent_data(self, u: NDArray[np.float64]
                                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``residual_and_tangent`` with the tangent as its CSR data (nnz,) on ``pattern``
        (``pattern.indptr``, ``pattern.indices``: the same for every u)."""
        f = self._checked_gradient(u)
        s = np.empty_like(f)
        data = np.zeros(self.pattern.nnz)
        for r, sel in enumerate(self.region_slices):
            s[:, sel], ke = self._region_stress_and_tangent(f[:, sel], r)
            data += self.pattern.accumulate(ke, r)
        return self.pattern.vector(self.kernel.forces(f, s)), self.pattern.symmetric(data)

    def _dilatation(self, f: NDArray[np.float64], elements: slice) -> NDArray[np.float64]:
        """Theta_e = (1/V_e) int J dV (m',), the mean dilatation of each of ``elements``."""
        return (det3(f) * self.kernel.wdet[:, elements]).sum(axis=0) / self.volume[elements]

    def _pressure(self, f: NDArray[np.float64], theta: NDArray[np.float64] | None, r: int
                  ) -> NDArray[np.float64] | None:
        """p_e = U'(Theta_e) at the quadrature points (q, m') of region r; None if pointwise."""
        if theta is None:
            return None
        return np.broadcast_to(self.materials[r].volumetric_pressure(theta), f.shape[:2])

    def _region_dilatation(self, f: NDArray[np.float64], r: int) -> NDArray[np.float64] | None:
        """Theta_e (m',) of region r's elements, or None for the plain displacement element."""
        return self._dilatation(f, self.region_slices[r]) if self.mean_dilatation else None

    def _region_stress_and_tangent(self, f: NDArray[np.float64], r: int
                                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """S (q, m', 3, 3) and the element tangent pair blocks (P, m', 3, 3) of region r from F."""
        mat, sel = self.materials[r], self.region_slices[r]
        c = _right_cauchy_green(f)
        theta = self._region_dilatation(f, r)
        s, terms = mat.pk2_and_tangent_terms(c, self._pressure(f, theta, r))
        ke = self.kernel.invariant_tangents(f, s, terms, sel)
        if theta is not None:
            ke += self._dilatation_tangent(f, theta, r)
        return s, ke

    def _dilatation_tangent(self, f: NDArray[np.float64], theta: NDArray[np.float64], r: int
                            ) -> NDArray[np.float64]:
        """Pair blocks (P, m', 3, 3) of U''(Theta_e) / V_e b_e b_e^T, the stiffness of the element's
        pressure: b_ai = d(int J dV)/du_ai = int J F^-T_iL G_aL dV = int cof(F)_iL G_aL dV
        (``_Kernel.nodal_forces`` with P = cof F)."""
        sel = self.region_slices[r]
        b = self.kernel.nodal_forces(cofactor3(f) * self.kernel.wdet[:, sel, None, None], sel)  # (k, m', 3)
        coef = self.materials[r].volumetric_modulus(theta) / self.volume[sel]
        first, second = self.pattern.pairs.T
        return ((self.pattern.pair_weight[:, None] * coef)[:, :, None, None]
                * b[first][:, :, :, None] * b[second][:, :, None, :])

    def internal_force(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Internal force f_int (3n,); raises ConvergenceError if some det F <= 0."""
        f = self._checked_gradient(u)
        s = np.empty_like(f)
        for r, (mat, sel) in enumerate(zip(self.materials, self.region_slices)):
            fr = f[:, sel]
            s[:, sel] = mat.pk2(_right_cauchy_green(fr), self._pressure(fr, self._region_dilatation(fr, r), r))
        return self.pattern.vector(self.kernel.forces(f, s))

    def energy(self, u: NDArray[np.float64]) -> float:
        """Stored strain energy in J; +inf if some det F <= 0 (an inadmissible state, so a
        backtracking line search rejects it)."""
        f = self.kernel.deformation_gradient(u)
        if f.size and np.linalg.det(f).min() <= 0.0:
            return float("inf")
        return float(sum(self._region_energy(f[:, sel], r) for r, sel in enumerate(self.region_slices)))

    def _region_energy(self, f: NDArray[np.float64], r: int) -> float:
        """Strain energy (J) of region r from its F (q, m', 3, 3): int W dV, with V_e U(Theta_e)
        for the volumetric part of a mean-dilatation element."""
        mat, sel = self.materials[r], self.region_slices[r]
        wdet = self.kernel.wdet[:, sel]
        c = _right_cauchy_green(f)
        theta = self._region_dilatation(f, r)
        if theta is None:
            return float(np.sum(mat.strain_energy_density(c) * wdet))
        return float(np.sum(mat.isochoric_energy_density(c) * wdet)
                     + np.sum(mat.volumetric_energy(theta) * self.volume[sel]))

    def stiffness_of_region(self, u: NDArray[np.float64], region_index: int) -> sp.csr_matrix:
        """Tangent (3n, 3n) of the elements of region ``region_index`` only (Rayleigh beta K
        per tissue). Same sparsity pattern as the full tangent (explicit zeros elsewhere)."""
        f = self._checked_gradient(u, self.region_slices[region_index])
        _, ke = self._region_stress_and_tangent(f, region_index)
        return self.pattern.matrix(self.pattern.accumulate(ke, region_index))

    def mass_matrix(self, density_kg_m3: Sequence[float]) -> sp.csr_matrix:
        """Consistent mass (3n, 3n), ``density_kg_m3[r]`` for region r (14-point rule)."""
        if len(density_kg_m3) != len(self.materials):
            raise InvalidModelError(f"{len(density_kg_m3)} densities for "
                                    f"{len(self.materials)} regions", stage="assembly")
        xi, w = tet_quadrature(MASS_DEGREE_TET)
        _, det = solid_jacobians(self.nodes[self.tets[self.order]], tet10_shape_gradients(xi))
        shape = tet10_shape(xi)
        data = np.zeros(self.pattern.nnz)
        for r, (rho, sel) in enumerate(zip(density_kg_m3, self.region_slices)):
            data += self.pattern.accumulate(
                self.kernel.masses(shape, w[:, None] * det[:, sel] * float(rho)), r)
        return self.pattern.matrix(data)

    def log_strain(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Peak absolute principal logarithmic strain per element (m,), input element order:
        max over quadrature points and i of |ln lambda_i|, lambda_i the principal stretches
        (square roots of the eigenvalues of C)."""
        eig_c = np.linalg.eigvalsh(_right_cauchy_green(self.kernel.deformation_gradient(u)))
        peak = np.empty(len(self.tets))
        peak[self.order] = np.abs(0.5 * np.log(eig_c)).max(axis=(0, 2))
        return peak

    def min_jacobian(self, u: NDArray[np.float64]) -> float:
        """Smallest det F over all quadrature points (<= 0: an inverted element)."""
        return float(det3(self.kernel.deformation_gradient(u)).min())


class MembraneAssembler:
    """Total-Lagrangian triangle6 skin membrane (plane-stress St Venant-Kirchhoff), 3 points.

    The surface Green strain is taken in a local orthonormal in-plane basis E of the reference
    surface at each quadrature point (``solver.elements.surface_frames``): F (3 x 2) =
    E + sum_a u_a (dN_a/dY)^T, C = F^T F (2 x 2). nodes (n, 3), tris (s, 6) VTK order.
    """

    def __init__(self, nodes: NDArray[np.float64], tris: NDArray[np.int64],
                 material: LinearElasticMembrane) -> None:
        self.nodes = np.asarray(nodes, dtype=float)
        self.tris = np.asarray(tris, dtype=np.int64)
        self.material = material
        xi, w = tri_quadrature(STIFFNESS_DEGREE_TRI)
        dn_dxi = tri6_shape_gradients(xi)
        basis, jinv, area = surface_frames(self.nodes[self.tris], dn_dxi)
        self.pattern = _SparsePattern(self.tris, len(self.nodes), [slice(0, len(self.tris))])
        self.kernel = _Kernel(self.pattern, self.tris, dn_dxi, jinv,
                              w[:, None] * area * material.thickness_m, basis)

    def _stress(self, u: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        f = self.kernel.deformation_gradient(u)
        s, cc = self.material.pk2_and_tangent(_right_cauchy_green(f))
        return f, s, cc

    def residual_and_tangent(self, u: NDArray[np.float64]
                             ) -> tuple[NDArray[np.float64], sp.csr_matrix]:
        """Internal force (3n,) and consistent tangent (3n, 3n) of the skin."""
        force, data = self.residual_and_tangent_data(u)
        p = self.pattern
        return force, sp.csr_matrix((data, p.indices.copy(), p.indptr.copy()), shape=(p.n_dofs, p.n_dofs))

    def residual_and_tangent_data(self, u: NDArray[np.float64]
                                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``residual_and_tangent`` with the tangent as its CSR data (nnz,) on ``pattern``."""
        f, s, cc = self._stress(u)
        return (self.pattern.vector(self.kernel.forces(f, s)),
                self.pattern.symmetric(self.pattern.accumulate(self.kernel.tangents(f, s, cc), 0)))

    def internal_force(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Internal force (3n,) of the skin."""
        f = self.kernel.deformation_gradient(u)
        s = self.material.pk2(_right_cauchy_green(f))
        return self.pattern.vector(self.kernel.forces(f, s))

    def stiffness(self, u: NDArray[np.float64]) -> sp.csr_matrix:
        """Consistent tangent (3n, 3n) of the skin."""
        f, s, cc = self._stress(u)
        return self.pattern.matrix(self.pattern.accumulate(self.kernel.tangents(f, s, cc), 0))

    def energy(self, u: NDArray[np.float64]) -> float:
        """Stored membrane strain energy in J."""
        c = _right_cauchy_green(self.kernel.deformation_gradient(u))
        return float(np.sum(self.material.strain_energy_density(c) * self.kernel.wdet))

    def mass_matrix(self, density_kg_m3: float) -> sp.csr_matrix:
        """Consistent mass (3n, 3n) of the skin layer, density * thickness per area (6 points)."""
        xi, w = tri_quadrature(MASS_DEGREE_TRI)
        _, _, area = surface_frames(self.nodes[self.tris], tri6_shape_gradients(xi))
        wdet_rho = w[:, None] * area * self.material.thickness_m * density_kg_m3
        return self.pattern.matrix(
            self.pattern.accumulate(self.kernel.masses(tri6_shape(xi), wdet_rho), 0))
