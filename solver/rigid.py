"""Rigid bones of the hybrid hand-arm model (MODEL.md 1, NUMERICS.md "Bones and joints").

Each bone is a rigid body with six unknowns: the translation ``u_b`` of its reference point
``X_b`` (its centroid) and a finite rotation ``R_b``. Tissue nodes tied to a bone follow it
rigidly::

    x_n = X_b + u_b + R_b (X_n - X_b)                                   (rigid tie)

Global unknowns (the reduced vector ``z``, length ``n_dof``): 3 displacements per free (untied)
tissue node, in the order of ``free_nodes``, then 6 per bone (``delta u_b``, ``delta theta_b``).
The rotational unknowns are *incremental spatial rotation vectors*: an increment updates the
rotation by Rodrigues' formula ``R_b <- expm(skew(dtheta)) R_b`` (so large rotations are exact),
and variations are spatial spins, ``delta x_n = delta u_b + delta theta_b x r_n`` with
``r_n = R_b (X_n - X_b)``. Every tangent here is the derivative with respect to that increment at
zero, which is what a Newton iteration on ``z`` needs.

Rotation helpers (``skew``, ``rodrigues``, ``log_so3``, ``so3_beta``, ``inv_left_jacobian``) are vectorised
over leading dimensions and shared with ``solver.joints``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from solver.handarm import Bone, HandArmMesh

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------------------------
# SO(3) helpers
# ---------------------------------------------------------------------------------------------

def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrices ``[v]`` with ``[v] w = v x w``; (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


def rodrigues(theta: ArrayLike) -> FloatArray:
    """Rotation matrices ``expm(skew(theta))`` by Rodrigues' formula; (..., 3) -> (..., 3, 3).

    ``R = I + sin(t)/t [theta] + (1 - cos t)/t^2 [theta]^2`` with ``t = |theta|``; the two
    coefficients are written with ``np.sinc`` so they are exact down to ``t = 0``.
    """
    theta = np.asarray(theta, dtype=float)
    t = np.linalg.norm(theta, axis=-1)[..., None, None]
    w = skew(theta)
    a = np.sinc(t / np.pi)                       # sin t / t
    b = 0.5 * np.sinc(t / (2.0 * np.pi)) ** 2    # (1 - cos t) / t^2 = 2 sin^2(t/2) / t^2
    return np.eye(3) + a * w + b * (w @ w)


def log_so3(r: ArrayLike) -> FloatArray:
    """Rotation vectors ``psi`` with ``rodrigues(psi) = R``, |psi| in [0, pi]; (..., 3, 3) -> (..., 3).

    Away from pi it uses ``psi = t / sin t * vee(R - R^T) / 2``; beyond 3 pi / 4 (where sin t
    is small) the axis is read from the symmetric part ``(R + R^T)/2 - cos t I = (1 - cos t) n n^T``
    with its sign taken from the skew part.
    """
    r = np.asarray(r, dtype=float)
    axial = 0.5 * np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                            r[..., 1, 0] - r[..., 0, 1]], axis=-1)
    c = np.clip(0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    s = np.linalg.norm(axial, axis=-1)
    t = np.arctan2(s, c)
    small = axial / np.sinc(t / np.pi)[..., None]
    sym = 0.5 * (r + np.swapaxes(r, -1, -2)) - c[..., None, None] * np.eye(3)
    diag = np.diagonal(sym, axis1=-2, axis2=-1)
    k = np.argmax(diag, axis=-1)
    col = np.take_along_axis(sym, k[..., None, None].repeat(3, axis=-1), axis=-2)[..., 0, :]
    n = col / np.sqrt(np.maximum(np.take_along_axis(diag, k[..., None], -1) * (1.0 - c)[..., None],
                                 1e-300))
    n = n * np.where(np.sum(n * axial, axis=-1) < 0.0, -1.0, 1.0)[..., None]
    large = t[..., None] * n
    return np.where((t > 0.75 * np.pi)[..., None], large, small)


def so3_beta(t: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``beta(t) = (1 - (t/2) cot(t/2)) / t^2`` of ``J_l^{-1}`` and ``beta'(t) / t``; (...,) each.

    Series below t = 0.1 (from that of x cot x): ``beta = 1/12 + t^2/720 + t^4/30240 +
    t^6/1209600``, ``beta'/t = 1/360 + t^2/7560 + t^4/201600`` (truncation below 1e-10 relative).
    """
    t = np.asarray(t, dtype=float)
    small = t < 0.1
    ts = np.where(small, 1.0, t)
    q = 0.5 * ts / np.tan(0.5 * ts)
    dq = 0.5 / np.tan(0.5 * ts) - 0.25 * ts / np.sin(0.5 * ts) ** 2
    beta = np.where(small, 1 / 12 + t**2 / 720 + t**4 / 30240 + t**6 / 1209600, (1.0 - q) / ts**2)
    dbeta = np.where(small, 1 / 360 + t**2 / 7560 + t**4 / 201600,
                     (-dq / ts**2 - 2.0 * (1.0 - q) / ts**3) / ts)
    return beta, dbeta


def inv_left_jacobian(psi: ArrayLike) -> FloatArray:
    """Inverse left Jacobian of SO(3); (..., 3) -> (..., 3, 3).

    ``log(expm([w]) expm([psi])) = psi + J_l^{-1}(psi) w + O(w^2)`` with
    ``J_l^{-1} = I - [psi]/2 + beta [psi]^2`` (``so3_beta``).
    """
    psi = np.asarray(psi, dtype=float)
    beta = so3_beta(np.linalg.norm(psi, axis=-1))[0][..., None, None]
    w = skew(psi)
    return np.eye(3) - 0.5 * w + beta * (w @ w)


def point_force_geometric(r: FloatArray, f: FloatArray) -> FloatArray:
    """Second-variation term of a force ``f`` at a point ``r = R (X - X_b)`` on a rotating body.

    The moment ``r x f`` changes under a spin ``dtheta`` through ``dr = dtheta x r`` by
    ``(dtheta x r) x f = (r f^T - (r . f) I) dtheta``; returns that matrix, (..., 3) -> (..., 3, 3).
    """
    rf = np.einsum("...i,...i->...", r, f)[..., None, None]
    return np.einsum("...i,...j->...ij", r, f) - rf * np.eye(3)


def rigid_point_jacobian(r: FloatArray) -> FloatArray:
    """Map ``[I, -[r]]`` from a bone's (du, dtheta) to a point's dx; (..., 3) -> (..., 3, 6)."""
    t = np.zeros(r.shape[:-1] + (3, 6))
    t[..., :, :3] = np.eye(3)
    t[..., :, 3:] = -skew(r)
    return t


# ---------------------------------------------------------------------------------------------
# Rigid bodies
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RigidState:
    """A copy of the bone state (for line search and cut-back): (nb, 3) and (nb, 3, 3)."""

    translations: FloatArray
    rotations: FloatArray


class RigidBodies:
    """Rigid bones with their tied tissue nodes and the reduced dof map (see the module docstring).

    ``n_nodes``: number of mesh nodes; ``ref_points`` (nb, 3): each bone's reference point (its
    centroid); ``tied_nodes``: per bone, the node indices that follow it; ``nodes_m`` (n_nodes, 3):
    reference coordinates of all nodes (needed for the tie offsets ``X_n - X_b``). A node may be
    tied to one bone at most (ValueError otherwise).

    Attributes: ``free_nodes`` (n_free,), ``n_free``, ``n_dof = 3 n_free + 6 nb``,
    ``translations`` (nb, 3) and ``rotations`` (nb, 3, 3) (the bone state; the caller holds the
    full nodal displacement array), ``tied_node``/``tied_bone`` (nt,), ``tied_offset`` (nt, 3).
    """

    def __init__(self, n_nodes: int, ref_points: ArrayLike, tied_nodes: Sequence[ArrayLike], *,
                 nodes_m: ArrayLike) -> None:
        self.n_nodes = int(n_nodes)
        self.ref_points = np.array(ref_points, dtype=float).reshape(-1, 3)
        self.n_bones = self.ref_points.shape[0]
        nodes = np.asarray(nodes_m, dtype=float)
        if nodes.shape != (self.n_nodes, 3):
            raise ValueError(f"nodes_m has shape {nodes.shape}, expected ({self.n_nodes}, 3)")
        if len(tied_nodes) != self.n_bones:
            raise ValueError(f"{len(tied_nodes)} tied-node sets for {self.n_bones} bones")
        per_bone = [np.unique(np.asarray(t, dtype=np.int64).ravel()) for t in tied_nodes]
        tied = np.concatenate(per_bone) if per_bone else np.zeros(0, np.int64)
        if tied.size and (tied.min() < 0 or tied.max() >= self.n_nodes):
            raise ValueError(f"tied node index out of range [0, {self.n_nodes})")
        counts = np.bincount(tied, minlength=self.n_nodes)
        if np.any(counts > 1):
            bad = np.flatnonzero(counts > 1)
            raise ValueError(f"{bad.size} node(s) tied to more than one bone, e.g. {bad[:5].tolist()}")
        self.tied_node = tied
        self.tied_bone = np.repeat(np.arange(self.n_bones), [p.size for p in per_bone])
        self.tied_offset = nodes[tied] - self.ref_points[self.tied_bone]
        self.bone_of_node = np.full(self.n_nodes, -1, dtype=np.int64)
        self.bone_of_node[tied] = self.tied_bone
        self.free_nodes = np.flatnonzero(counts == 0)
        self.n_free = self.free_nodes.size
        self.n_dof = 3 * self.n_free + 6 * self.n_bones
        self.translations = np.zeros((self.n_bones, 3))
        self.rotations = np.tile(np.eye(3), (self.n_bones, 1, 1))

    @classmethod
    def from_mesh(cls, mesh: HandArmMesh) -> RigidBodies:
        """The bones of a hand-arm mesh, reference point at each bone's centroid."""
        return cls(mesh.nodes.shape[0], np.array([b.centroid_m for b in mesh.bones]),
                   [b.tied_nodes for b in mesh.bones], nodes_m=mesh.nodes)

    # -- dof bookkeeping ----------------------------------------------------------------------

    def bone_dof(self, b: int) -> slice:
        """Slice of bone ``b``'s six dofs (delta u then delta theta) in ``z``."""
        if not 0 <= b < self.n_bones:
            raise IndexError(f"bone {b} out of range [0, {self.n_bones})")
        start = 3 * self.n_free + 6 * b
        return slice(start, start + 6)

    def bone_dofs(self, bones: ArrayLike) -> NDArray[np.int64]:
        """Dof indices (k, 6) of bones ``bones`` (k,), vectorised ``bone_dof``."""
        return 3 * self.n_free + 6 * np.asarray(bones, dtype=np.int64)[:, None] + np.arange(6)

    # -- state --------------------------------------------------------------------------------

    def state(self) -> RigidState:
        """A copy of the bone state."""
        return RigidState(self.translations.copy(), self.rotations.copy())

    def restore(self, state: RigidState) -> None:
        """Reset the bone state to a copy of ``state``."""
        self.translations = state.translations.copy()
        self.rotations = state.rotations.copy()

    def tied_arms(self) -> FloatArray:
        """Current arms ``r_n = R_b (X_n - X_b)`` of the tied nodes, (nt, 3)."""
        return np.einsum("tij,tj->ti", self.rotations[self.tied_bone], self.tied_offset)

    def expand(self, z: ArrayLike, u_prev: ArrayLike) -> FloatArray:
        """Apply the increment ``z`` (n_dof,) and return the full displacement field (n, 3).

        Free nodes: ``u += dz``; bones: ``u_b += du_b``, ``R_b <- rodrigues(dtheta_b) R_b``; tied
        nodes are then placed exactly on the rigid motion, ``u_n = u_b + R_b d_n - d_n`` (their
        entries in ``u_prev`` are ignored). Mutates the bone state.
        """
        z = np.asarray(z, dtype=float)
        if z.shape != (self.n_dof,):
            raise ValueError(f"z has shape {z.shape}, expected ({self.n_dof},)")
        u = np.array(u_prev, dtype=float).reshape(self.n_nodes, 3)
        nf = 3 * self.n_free
        u[self.free_nodes] += z[:nf].reshape(-1, 3)
        zb = z[nf:].reshape(self.n_bones, 6)
        self.translations = self.translations + zb[:, :3]
        self.rotations = rodrigues(zb[:, 3:]) @ self.rotations
        u[self.tied_node] = self.translations[self.tied_bone] + self.tied_arms() - self.tied_offset
        return u

    def displacements(self, u_free: ArrayLike | None = None) -> FloatArray:
        """Full displacement field (n, 3) from free-node displacements (n_free, 3) and the bones."""
        u = np.zeros((self.n_nodes, 3))
        if u_free is not None:
            u[self.free_nodes] = np.asarray(u_free, dtype=float).reshape(-1, 3)
        u[self.tied_node] = self.translations[self.tied_bone] + self.tied_arms() - self.tied_offset
        return u

    # -- linear maps --------------------------------------------------------------------------

    def tangent_map(self) -> sp.csr_matrix:
        """B (3n, n_dof) with ``delta u_full = B delta z`` at the current state.

        Free node i: identity block; tied node n of bone b: ``[I, -[r_n]]`` on b's dofs.
        """
        nf = self.free_nodes.size
        rows_f = (3 * self.free_nodes[:, None] + np.arange(3)).ravel()
        cols_f = np.arange(3 * nf)
        blocks = rigid_point_jacobian(self.tied_arms())                       # (nt, 3, 6)
        rows_t = np.broadcast_to((3 * self.tied_node[:, None] + np.arange(3))[:, :, None], blocks.shape)
        cols_t = np.broadcast_to(self.bone_dofs(self.tied_bone)[:, None, :], blocks.shape)
        rows = np.concatenate([rows_f, rows_t.ravel()])
        cols = np.concatenate([cols_f, cols_t.ravel()])
        vals = np.concatenate([np.ones(3 * nf), blocks.ravel()])
        b = sp.coo_matrix((vals, (rows, cols)), shape=(3 * self.n_nodes, self.n_dof)).tocsr()
        b.eliminate_zeros()
        return b

    def _geometric_blocks(self, f_full: ArrayLike) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]:
        """Per-bone rotation blocks (nb, 3, 3) of ``geometric_stiffness`` and their rows/cols (9 nb,)."""
        f = np.asarray(f_full, dtype=float).reshape(self.n_nodes, 3)[self.tied_node]
        g = np.zeros((self.n_bones, 3, 3))
        np.add.at(g, self.tied_bone, point_force_geometric(self.tied_arms(), f))
        rot = self.bone_dofs(np.arange(self.n_bones))[:, 3:]                   # (nb, 3)
        rows = np.broadcast_to(rot[:, :, None], g.shape).ravel()
        cols = np.broadcast_to(rot[:, None, :], g.shape).ravel()
        return g, rows, cols

    def geometric_stiffness(self, f_full: ArrayLike) -> sp.csr_matrix:
        """Rotational second-variation term of nodal forces on tied nodes, (n_dof, n_dof).

        On bone b's rotation block: ``sum_n (r_n f_n^T - (r_n . f_n) I)`` over its tied nodes
        (``point_force_geometric``); zero elsewhere. Not symmetric unless the bone's moment
        ``sum r_n x f_n`` vanishes (as it does at equilibrium).
        """
        g, rows, cols = self._geometric_blocks(f_full)
        return sp.coo_matrix((g.ravel(), (rows, cols)), shape=(self.n_dof, self.n_dof)).tocsr()

    def reduce(self, f_full: ArrayLike, K_full: sp.spmatrix) -> tuple[FloatArray, sp.csr_matrix]:
        """Reduced force (n_dof,) and its consistent tangent (n_dof, n_dof).

        ``f_full`` (3n,) is any nodal force field (conventionally the residual: internal minus
        external force) and ``K_full`` (3n, 3n) its derivative ``d f_full / d u_full``. Returns
        ``f_z = B^T f`` (bone rows: the force and the moment ``sum r_n x f_n`` about the bone's
        current reference point) and ``K_z = d f_z / d z = B^T K B + G`` with G the geometric
        term from the rotation of the arms r_n (``geometric_stiffness``). So Newton on
        ``f_z(z) = 0`` with ``K_z`` converges quadratically. G is added in place on the bone
        rotation blocks (a sparse sum would copy the whole matrix).
        """
        f = np.asarray(f_full, dtype=float).ravel()
        b = self.tangent_map()
        k_z = (b.T.tocsr() @ (sp.csr_matrix(K_full) @ b)).tocsr()
        g, rows, cols = self._geometric_blocks(f)
        with warnings.catch_warnings():        # only bones without tied nodes lack these entries
            warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
            k_z[rows, cols] = np.asarray(k_z[rows, cols]).ravel() + g.ravel()
        return b.T @ f, k_z

    def block_reduction(self, indptr: NDArray[np.int32], indices: NDArray[np.int32]) -> BlockReduction:
        """``reduce`` for nodal matrices of one fixed CSR pattern (``BlockReduction``)."""
        return BlockReduction(self, indptr, indices)

    def reduce_matrix(self, A_full: sp.spmatrix) -> sp.csr_matrix:
        """``B^T A B`` (n_dof, n_dof) of a nodal matrix A (3n, 3n), e.g. tissue mass or damping."""
        b = self.tangent_map()
        return (b.T @ sp.csr_matrix(A_full) @ b).tocsr()

    def point_map(self, bone: int, X: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Current position (3,) of bone ``bone``'s material point X (3,), and T (3, 6), dx = T dz_b."""
        r = self.rotations[bone] @ (np.asarray(X, dtype=float) - self.ref_points[bone])
        return self.ref_points[bone] + self.translations[bone] + r, rigid_point_jacobian(r)

    # -- inertia ------------------------------------------------------------------------------

    def mass_matrix(self, bones: Sequence[Bone], density_kg_m3: float) -> sp.csr_matrix:
        """Rigid-body mass matrix of the bones on their dofs (zero on free-node dofs), (n_dof, n_dof).

        From the kinetic energy of ``v = du_b - [r] dtheta_b``: ``M_uu = m I``,
        ``M_utheta = -m [c]``, ``M_thetau = m [c]``, ``M_thetatheta = R J R^T + m (|c|^2 I - c c^T)``
        with ``m = rho V``, ``J = rho * inertia_m5`` about the centroid and ``c = R (X_c - X_b)``
        the centroid's arm (zero when the reference point is the centroid).
        """
        if len(bones) != self.n_bones:
            raise ValueError(f"{len(bones)} bones given for {self.n_bones} rigid bodies")
        m = density_kg_m3 * np.array([b.volume_m3 for b in bones])
        j0 = density_kg_m3 * np.array([b.inertia_m5 for b in bones]).reshape(-1, 3, 3)
        c0 = np.array([b.centroid_m for b in bones]).reshape(-1, 3) - self.ref_points
        rot = self.rotations
        c = np.einsum("bij,bj->bi", rot, c0)
        j = np.einsum("bij,bjk,blk->bil", rot, j0, rot) - m[:, None, None] * skew(c) @ skew(c)
        blocks = np.zeros((self.n_bones, 6, 6))
        blocks[:, :3, :3] = m[:, None, None] * np.eye(3)
        blocks[:, :3, 3:] = -m[:, None, None] * skew(c)
        blocks[:, 3:, :3] = m[:, None, None] * skew(c)
        blocks[:, 3:, 3:] = j
        dofs = self.bone_dofs(np.arange(self.n_bones))
        rows = np.broadcast_to(dofs[:, :, None], blocks.shape).ravel()
        cols = np.broadcast_to(dofs[:, None, :], blocks.shape).ravel()
        return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(self.n_dof, self.n_dof)).tocsr()


class BlockReduction:
    """``B^T K B + G`` (``RigidBodies.reduce``) for nodal matrices K on one fixed CSR pattern.

    The pattern (3n x 3n, sorted indices) must consist of full 3 x 3 node blocks, as the
    element assemblies produce. Each block K_AB of nodes A, B is mapped by the tie maps
    T = [I, -[r]] of tied nodes (identity for free nodes): free-free blocks are copied,
    free-tied ones become K_AB T_B (3 x 6) and T_A^T K_AB (6 x 3), tied-tied ones
    T_A^T K_AB T_B (6 x 6), all scattered onto a reduced pattern fixed at construction (the
    union of these targets and every bone-bone block, so joint and moment tangents fit in too).
    Every call then returns a CSR matrix with the same ``indptr`` and ``indices`` arrays, which a
    factorisation can reuse its analysis on (``solver.linalg.Refactorizer``).
    """

    def __init__(self, bodies: RigidBodies, indptr: NDArray[np.int32], indices: NDArray[np.int32]) -> None:
        self.bodies = bodies
        n = bodies.n_nodes
        rows = np.repeat(np.arange(3 * n), np.diff(indptr))
        node_keys = (rows // 3) * n + indices // 3
        blocks, first = np.unique(node_keys, return_index=True)
        if len(blocks) * 9 != len(indices):
            raise ValueError("nodal pattern is not made of full 3 x 3 node blocks")
        a, b = blocks // n, blocks % n
        # entry (i, k) of block (A, B): row 3A+i holds the blocks of A in column order, 3 each
        col_offset = first - indptr[3 * a]                                    # 3 * (rank of B in row A)
        comp = np.arange(3)
        self.gather = (indptr[3 * a[:, None, None] + comp[None, :, None]]
                       + col_offset[:, None, None] + comp[None, None, :])    # (nb, 3, 3)
        bone = bodies.bone_of_node
        free_index = np.full(n, -1, dtype=np.int64)
        free_index[bodies.free_nodes] = np.arange(bodies.n_free)
        nf = 3 * bodies.n_free
        node_dofs = np.where((bone >= 0)[:, None], nf + 6 * bone[:, None] + np.arange(6),
                             np.where(np.arange(6) < 3, 3 * free_index[:, None] + np.arange(6), -1))
        tied_a, tied_b = bone[a] >= 0, bone[b] >= 0
        kinds = [(np.flatnonzero(~tied_a & ~tied_b), False, False), (np.flatnonzero(~tied_a & tied_b), False, True),
                 (np.flatnonzero(tied_a & ~tied_b), True, False), (np.flatnonzero(tied_a & tied_b), True, True)]
        targets = [(node_dofs[a[sel], :(6 if ta else 3)][:, :, None] * bodies.n_dof
                    + node_dofs[b[sel], :(6 if tb else 3)][:, None, :]).ravel() for sel, ta, tb in kinds]
        bone_dofs = nf + np.arange(6 * bodies.n_bones)
        keys, inverse = np.unique(np.concatenate(
            targets + [(bone_dofs[:, None] * bodies.n_dof + bone_dofs[None, :]).ravel()]), return_inverse=True)
        split = np.cumsum([t.size for t in targets])
        self.copy_source = self.gather[kinds[0][0]].ravel()                  # free-free: data -> data
        self.copy_target = inverse[:split[0]]
        self.mapped = [(self.gather[sel], a[sel] if ta else None, b[sel] if tb else None)
                       for sel, ta, tb in kinds[1:]]
        self.mapped_target = inverse[split[0]:split[-1]]
        self.bone_positions = inverse[split[-1]:].reshape(len(bone_dofs), len(bone_dofs))
        self.nnz = len(keys)
        self.indices = (keys % bodies.n_dof).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(keys // bodies.n_dof,
                                                                 minlength=bodies.n_dof))]).astype(np.int32)

    def matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """A reduced matrix (n_dof, n_dof) from its data (nnz,) on the fixed reduced pattern."""
        n = self.bodies.n_dof
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(n, n))

    def reduce(self, f_full: ArrayLike, data: NDArray[np.float64]) -> tuple[FloatArray, sp.csr_matrix]:
        """``RigidBodies.reduce(f_full, K)`` for K given by its CSR data (nnz,) on the pattern."""
        bodies = self.bodies
        arm = np.zeros((bodies.n_nodes, 3))
        arm[bodies.tied_node] = bodies.tied_arms()
        values = []
        for gather, node_a, node_b in self.mapped:
            k = data[gather]                                                  # (c, 3, 3)
            if node_b is not None:                                            # K T_B = [K, -K [r_B]]
                k = np.concatenate([k, -_cross_rows(k, arm[node_b])], axis=2)
            if node_a is not None:                                            # T_A^T K = [K; [r_A] K]
                k = np.concatenate([k, _cross_columns(arm[node_a], k)], axis=1)
            values.append(k.ravel())
        out = np.bincount(self.mapped_target, weights=np.concatenate(values), minlength=self.nnz)
        out[self.copy_target] = data[self.copy_source]
        f = np.asarray(f_full, dtype=float).ravel()
        g, _, _ = bodies._geometric_blocks(f)
        rot = 6 * np.arange(bodies.n_bones)[:, None] + np.arange(3, 6)       # rows of the bone block
        out[self.bone_positions[rot[:, :, None], rot[:, None, :]]] += g
        return bodies.tangent_map().T @ f, self.matrix(out)


def _cross_rows(k: FloatArray, r: FloatArray) -> FloatArray:
    """``K [r]`` (c, 3, 3) for K (c, 3, 3), r (c, 3): row i is K_i x r."""
    r = r[:, None, :]
    return np.stack([k[..., 1] * r[..., 2] - k[..., 2] * r[..., 1], k[..., 2] * r[..., 0] - k[..., 0] * r[..., 2],
                     k[..., 0] * r[..., 1] - k[..., 1] * r[..., 0]], axis=-1)


def _cross_columns(r: FloatArray, k: FloatArray) -> FloatArray:
    """``[r] K`` (c, 3, m) for r (c, 3), K (c, 3, m): column j is r x K_j."""
    r = r[:, :, None]
    return np.stack([r[:, 1] * k[:, 2] - r[:, 2] * k[:, 1], r[:, 2] * k[:, 0] - r[:, 0] * k[:, 2],
                     r[:, 0] * k[:, 1] - r[:, 1] * k[:, 0]], axis=1)
