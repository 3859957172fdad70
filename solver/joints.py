"""Hinge and universal joints between rigid bones, applied joint moments, shoulder ground springs.

MODEL.md 3 and NUMERICS.md "Bones and joints". A joint links a parent and a child bone
(``solver.handarm.Joint``) by

* a stiff translational penalty ``k_t`` between the joint centre C as a material point of the
  parent and as one of the child: ``E_t = k_t/2 |x_p(C) - x_c(C)|^2``;
* rotational springs on the relative rotation ``psi = log(R_p^T R_c)`` (relative to the
  reference configuration, where all R = I; expressed in the parent's frame), with components
  ``psi_a = axes[a] . psi``: ``E_r = 1/2 sum_a k_a psi_a^2``, where ``k_a`` is the physical joint
  stiffness (Table 2 / MODEL.md 3) on the free axes (hinge: axes[0]; universal: all three) and
  the stiff lock ``k_lock`` on the others.

Forces are internal forces ``f = dE/dz`` on the bone dofs of ``solver.rigid.RigidBodies`` (a
residual is ``f_int - f_ext``); moments are spatial, conjugate to the spin increments. The
rotational moment is ``m_c = R_p J_l^{-T}(psi) S psi = -m_p`` with ``S = A^T diag(k) A``
(``J_l`` the left Jacobian of SO(3), since a child spin w changes psi by ``J_l^{-1} R_p^T w``).

Tangent: exact (consistent) for both parts: ``k_t D^T D`` plus the point-force geometric terms
of the rotating arms for the penalty; for the springs the derivative of ``J_l^{-T}(psi) S psi``
through the log map and the rotation of the parent's frame (``_log_map_moments``).
It is not symmetric where the joint moments are non-zero (a spin parametrisation is not a
coordinate system; the antisymmetric part is of the order of the moments and cancels at an
equilibrium of conservative forces). ``tests/test_joints.py`` checks it against central
differences at tens of degrees.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from solver.handarm import Joint
from solver.parameters import Parameters
from solver.rigid import (RigidBodies, inv_left_jacobian, log_so3, point_force_geometric,
                          rigid_point_jacobian, skew, so3_beta)

FloatArray = NDArray[np.float64]

HINGE_LOCK_N_M_PER_RAD = 5.0e3
"""Stiffness on the two rotations a hinge does not allow (N m/rad), 2e5 times the finger joint's:
a penalty, stiff enough that raising it further no longer moves the hand's modes (at 50 N m/rad
they lay up to 8 % low, docs/harmonic.md)."""


@dataclass(frozen=True)
class JointSpring:
    """Physical rotational spring and damper of a joint's free axes (MODEL.md 3)."""

    stiffness_n_m_per_rad: float
    damping_n_m_s_per_rad: float


def springs_from_parameters(joints: Sequence[Joint], params: Parameters) -> list[JointSpring]:
    """Each joint's spring and damper from a parameter set by ``Joint.kind`` (MODEL.md 3 table).

    dip/pip/mcp: finger values; thumb_ip/thumb_mcp/thumb_cmc: thumb values; wrist, elbow, shoulder.
    """
    group = {"dip": "finger", "pip": "finger", "mcp": "finger", "thumb_ip": "thumb",
             "thumb_mcp": "thumb", "thumb_cmc": "thumb", "wrist": "wrist", "elbow": "elbow",
             "shoulder": "shoulder"}
    unknown = sorted({j.kind for j in joints} - set(group))
    if unknown:
        raise ValueError(f"unknown joint kind(s) {unknown}; known: {sorted(group)}")
    return [JointSpring(getattr(params, f"{group[j.kind]}_joint_stiffness_n_m_per_rad"),
                        getattr(params, f"{group[j.kind]}_joint_damping_n_m_s_per_rad"))
            for j in joints]


def _log_map_moments(r_p: FloatArray, psi: FloatArray, v: FloatArray, s: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """Spatial moments (nj, 6) [m_p, m_c] of a potential W(psi), psi = log(R_p^T R_c), and their
    exact tangent (nj, 6, 6) on [dtheta_p, dtheta_c], given ``v = dW/dpsi`` (nj, 3) and
    ``s = dv/dpsi`` (nj, 3, 3, symmetric).

    ``m_c = R_p g = -m_p``, ``g = J_l^{-T}(psi) v = v + psi x v / 2 + beta psi x (psi x v)``
    (a child spin changes psi by ``J_l^{-1} R_p^T dtheta_c``, a parent spin by
    ``-J_l^{-1} R_p^T dtheta_p`` and also turns ``R_p``). With ``H = (dg/dpsi) J_l^{-1}``:
    ``K_cc = R_p H R_p^T``, ``K_cp = -[m_c] - K_cc``, ``K_pc = -K_cc``, ``K_pp = [m_c] + K_cc``.
    """
    t2 = np.einsum("ji,ji->j", psi, psi)
    beta, dbeta = so3_beta(np.sqrt(t2))
    pv = np.einsum("ji,ji->j", psi, v)
    ppv = psi * pv[:, None] - v * t2[:, None]                                   # psi x (psi x v)
    g = v + 0.5 * np.cross(psi, v) + beta[:, None] * ppv
    d_ppv = (pv[:, None, None] * np.eye(3)
             + np.einsum("ji,jk->jik", psi, v + np.einsum("jki,jk->ji", s, psi))
             - t2[:, None, None] * s - 2.0 * np.einsum("ji,jk->jik", v, psi))
    dg = (s + 0.5 * (np.einsum("jik,jkl->jil", skew(psi), s) - skew(v))
          + dbeta[:, None, None] * np.einsum("ji,jk->jik", ppv, psi) + beta[:, None, None] * d_ppv)
    m_c = np.einsum("jik,jk->ji", r_p, g)
    k_cc = r_p @ dg @ inv_left_jacobian(psi) @ np.swapaxes(r_p, 1, 2)
    k = np.empty((psi.shape[0], 6, 6))
    k[:, :3, :3] = skew(m_c) + k_cc
    k[:, :3, 3:] = -k_cc
    k[:, 3:, :3] = -skew(m_c) - k_cc
    k[:, 3:, 3:] = k_cc
    return np.concatenate([-m_c, m_c], axis=1), k


def _scatter(dofs: NDArray[np.int64], blocks: FloatArray, n: int) -> sp.csr_matrix:
    """Assemble per-joint blocks (nj, k, k) on dof indices (nj, k) into an (n, n) csr matrix."""
    rows = np.broadcast_to(dofs[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], blocks.shape).ravel()
    return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n, n)).tocsr()


class Joints:
    """All joints of the model, vectorised over joints (see the module docstring).

    ``joints`` and ``springs`` are parallel sequences; ``bodies`` is the live rigid-body state
    the joints read (they never change it). ``translational_penalty_n_per_m`` is ``k_t``;
    ``rotational_lock_n_m_per_rad`` is the stiffness on a hinge's locked axes (axes[1], axes[2]).
    Array attributes: ``parent``/``child`` (nj,), ``axes`` (nj, 3, 3), ``free_axes`` (nj, 3) bool,
    ``stiffness`` and ``damping`` (nj, 3) per axis, ``dofs`` (nj, 12) = parent's 6 then child's 6
    bone dofs.
    """

    def __init__(self, joints: Sequence[Joint], springs: Sequence[JointSpring], bodies: RigidBodies,
                 translational_penalty_n_per_m: float = 1e6,
                 rotational_lock_n_m_per_rad: float = HINGE_LOCK_N_M_PER_RAD) -> None:
        if len(joints) != len(springs):
            raise ValueError(f"{len(joints)} joints but {len(springs)} springs")
        self.bodies = bodies
        self.names = [j.name for j in joints]
        self.index = {name: i for i, name in enumerate(self.names)}
        if len(self.index) != len(self.names):
            raise ValueError("joint names are not unique")
        self.parent = np.array([j.parent for j in joints], dtype=np.int64)
        self.child = np.array([j.child for j in joints], dtype=np.int64)
        if np.any(self.parent == self.child) or np.any(np.r_[self.parent, self.child] < 0) \
                or np.any(np.r_[self.parent, self.child] >= bodies.n_bones):
            raise ValueError("each joint needs two different bones in range")
        self.centre = np.array([j.centre_m for j in joints], dtype=float).reshape(-1, 3)
        self.axes = np.array([j.axes for j in joints], dtype=float).reshape(-1, 3, 3)
        ortho = np.abs(self.axes @ np.swapaxes(self.axes, 1, 2) - np.eye(3)).max(initial=0.0)
        if ortho > 1e-8 or np.any(np.linalg.det(self.axes) < 0):
            raise ValueError("joint axes must be right-handed orthonormal frames (rows)")
        kinds = np.array([j.type for j in joints])
        if not np.all(np.isin(kinds, ["hinge", "universal"])):
            raise ValueError(f"joint type must be 'hinge' or 'universal', got {sorted(set(kinds))}")
        free = np.ones((len(joints), 3), dtype=bool)
        free[kinds == "hinge", 1:] = False
        k = np.array([s.stiffness_n_m_per_rad for s in springs], dtype=float).reshape(-1, 1)
        c = np.array([s.damping_n_m_s_per_rad for s in springs], dtype=float).reshape(-1, 1)
        self.free_axes = free
        self.stiffness = np.where(free, k, rotational_lock_n_m_per_rad)
        self.damping = np.where(free, c, 0.0)
        self.k_t = float(translational_penalty_n_per_m)
        self.arm_p0 = self.centre - bodies.ref_points[self.parent]
        self.arm_c0 = self.centre - bodies.ref_points[self.child]
        self.dofs = np.concatenate([bodies.bone_dofs(self.parent), bodies.bone_dofs(self.child)], axis=1)

    # -- kinematics ---------------------------------------------------------------------------

    def _gap(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Gap ``x_p(C) - x_c(C)`` (nj, 3) and the current arms a_p, a_c (nj, 3) of C."""
        b = self.bodies
        a_p = np.einsum("jik,jk->ji", b.rotations[self.parent], self.arm_p0)
        a_c = np.einsum("jik,jk->ji", b.rotations[self.child], self.arm_c0)
        x_p = b.ref_points[self.parent] + b.translations[self.parent] + a_p
        x_c = b.ref_points[self.child] + b.translations[self.child] + a_c
        return x_p - x_c, a_p, a_c

    def relative_rotations(self) -> FloatArray:
        """``psi = log(R_p^T R_c)`` (nj, 3) in the parent's (reference) frame."""
        r = self.bodies.rotations
        return log_so3(np.swapaxes(r[self.parent], 1, 2) @ r[self.child])

    def flexion_angles(self) -> dict[str, float]:
        """Flexion angle (rad) of each joint: ``axes[0] . psi`` (positive closes/flexes)."""
        ang = np.einsum("ji,ji->j", self.axes[:, 0], self.relative_rotations())
        return dict(zip(self.names, ang.tolist()))

    def _rotational_moments(self) -> tuple[FloatArray, FloatArray]:
        """Spring moments (nj, 6) [m_p, m_c] and their exact tangent (nj, 6, 6): ``v = S psi``."""
        r_p = self.bodies.rotations[self.parent]
        psi = log_so3(np.swapaxes(r_p, 1, 2) @ self.bodies.rotations[self.child])
        s = np.einsum("jai,ja,jak->jik", self.axes, self.stiffness, self.axes)     # S = A^T k A
        return _log_map_moments(r_p, psi, np.einsum("jik,jk->ji", s, psi), s)

    # -- energy, forces, tangents ---------------------------------------------------------------

    def energy(self) -> float:
        """Stored energy (J) of the translational penalties and rotational springs."""
        gap = self._gap()[0]
        psi_a = np.einsum("jai,ji->ja", self.axes, self.relative_rotations())
        return 0.5 * self.k_t * float(np.sum(gap**2)) + 0.5 * float(np.sum(self.stiffness * psi_a**2))

    def force_and_tangent(self) -> tuple[FloatArray, sp.csr_matrix]:
        """Internal force ``f = dE/dz`` (n_dof,) and tangent ``K = df/dz`` (n_dof, n_dof).

        Translational penalty, exact: with ``D = [T_p, -T_c]`` (``T = [I, -[a]]``) and
        ``F = k_t gap``, ``f = D^T F`` and ``K = k_t D^T D + G_p(a_p, F) - G_c(a_c, F)`` on the
        rotation blocks (``point_force_geometric``). Rotational springs: ``_log_map_moments``.
        """
        b = self.bodies
        gap, a_p, a_c = self._gap()
        force = self.k_t * gap
        d = np.concatenate([rigid_point_jacobian(a_p), -rigid_point_jacobian(a_c)], axis=2)  # (nj,3,12)
        f_j = np.einsum("jki,jk->ji", d, force)
        k_j = self.k_t * np.einsum("jki,jkl->jil", d, d)
        k_j[:, 3:6, 3:6] += point_force_geometric(a_p, force)
        k_j[:, 9:12, 9:12] -= point_force_geometric(a_c, force)
        rot = np.r_[3:6, 9:12]
        m_rot, k_rot = self._rotational_moments()
        f_j[:, rot] += m_rot
        k_j[:, rot[:, None], rot[None, :]] += k_rot
        f = np.zeros(b.n_dof)
        np.add.at(f, self.dofs, f_j)
        return f, _scatter(self.dofs, k_j, b.n_dof)

    def damping_matrix(self) -> sp.csr_matrix:
        """Linearised rotational dampers (n_dof, n_dof), symmetric.

        Dissipation ``1/2 sum_a c_a (e_a . (w_c - w_p))^2`` over the free axes, with
        ``e_a = R_p axes[a]`` the current axis carried by the parent and ``w`` the bones' spatial
        angular velocities (exact for rotation about the hinge axis, where J_l^{-1} e_a = e_a).
        """
        e = np.einsum("jik,jak->jai", self.bodies.rotations[self.parent], self.axes)   # (nj,3,3)
        w = np.sqrt(self.damping)[:, :, None] * np.concatenate([-e, e], axis=2)       # (nj,3,6)
        c_j = np.einsum("jai,jak->jik", w, w)                                          # exactly symmetric
        rot_dofs = self.dofs[:, np.r_[3:6, 9:12]]
        return _scatter(rot_dofs, c_j, self.bodies.n_dof)

    # -- applied moments ----------------------------------------------------------------------

    def _moment_load_blocks(self, joint_names: Sequence[str], moments_n_m: Sequence[float],
                            conservative: bool) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """Rotation dofs (k, 6) of the loaded joints, load (k, 6) and its tangent (k, 6, 6)."""
        if len(joint_names) != len(moments_n_m):
            raise ValueError(f"{len(joint_names)} joint names but {len(moments_n_m)} moments")
        unknown = [n for n in joint_names if n not in self.index]
        if unknown:
            raise ValueError(f"unknown joint(s) {unknown}")
        idx = np.array([self.index[n] for n in joint_names], dtype=np.int64)
        m = np.asarray(moments_n_m, dtype=float)
        r_p = self.bodies.rotations[self.parent[idx]]
        dofs = self.dofs[idx][:, np.r_[3:6, 9:12]]
        if conservative:
            psi = self.relative_rotations()[idx]
            load, tangent = _log_map_moments(r_p, psi, m[:, None] * self.axes[idx, 0],
                                             np.zeros((idx.size, 3, 3)))
            return dofs, load, tangent
        e = np.einsum("jik,jk->ji", r_p, self.axes[idx, 0])
        se = m[:, None, None] * skew(e)
        tangent = np.zeros((idx.size, 6, 6))
        tangent[:, :3, :3] = se
        tangent[:, 3:, :3] = -se
        return dofs, np.concatenate([-m[:, None] * e, m[:, None] * e], axis=1), tangent

    def moment_load(self, joint_names: Sequence[str], moments_n_m: Sequence[float], *,
                    conservative: bool = False) -> FloatArray:
        """External flexion moments (n_dof,): +M e on the child, -M e on the parent.

        Default: ``e = R_p axes[0]``, the current flexion axis carried by the parent (a follower
        moment). ``conservative=True``: the work-conjugate of the flexion angle, ``M d(axes[0].psi)/dz``,
        i.e. ``e = R_p J_l^{-T}(psi) axes[0]``; the two agree when the relative rotation is about
        the flexion axis (a hinge, up to its lock compliance), and only the conservative one makes
        the tangent at equilibrium symmetric. A positive moment closes the finger; net force and
        net moment are zero.
        """
        dofs, load, _ = self._moment_load_blocks(joint_names, moments_n_m, conservative)
        out = np.zeros(self.bodies.n_dof)
        np.add.at(out, dofs, load)
        return out

    def moment_load_tangent(self, joint_names: Sequence[str], moments_n_m: Sequence[float], *,
                            conservative: bool = False) -> sp.csr_matrix:
        """Derivative ``d moment_load / dz`` (n_dof, n_dof); the residual's tangent is ``K_int - this``.

        Follower: ``d e = dtheta_p x e = -[e] dtheta_p``, so the parent-rotation columns get
        ``-M [e]`` on the child rows and ``+M [e]`` on the parent rows. Conservative: the exact
        tangent of ``_log_map_moments`` with ``v = M axes[0]``, ``dv/dpsi = 0``.
        """
        dofs, _, tangent = self._moment_load_blocks(joint_names, moments_n_m, conservative)
        return _scatter(dofs, tangent, self.bodies.n_dof)


def ground_springs(n_nodes: int, ground_nodes: ArrayLike, total_stiffness_n_per_m: float) -> sp.csr_matrix:
    """Shoulder's translational springs to ground (MODEL.md 3), (3n, 3n), force = K u.

    ``total_stiffness_n_per_m`` in each of x, y and z, shared equally by the ``ground_nodes``.
    """
    nodes = np.unique(np.asarray(ground_nodes, dtype=np.int64).ravel())
    if nodes.size == 0:
        raise ValueError("no ground nodes for the shoulder springs")
    if nodes.min() < 0 or nodes.max() >= n_nodes:
        raise ValueError(f"ground node index out of range [0, {n_nodes})")
    dofs = (3 * nodes[:, None] + np.arange(3)).ravel()
    vals = np.full(dofs.size, total_stiffness_n_per_m / nodes.size)
    return sp.csr_matrix((vals, (dofs, dofs)), shape=(3 * n_nodes, 3 * n_nodes))
