"""The hand-arm system: every force of the quasi-static model in one residual and tangent.

Unknowns ``z`` (``solver.rigid.RigidBodies`` layout): displacements of the tissue nodes not tied
to a bone, then 6 per rigid bone. With ``u`` the full nodal displacement field (n, 3),

    r(z) = B^T [f_solid(u) + f_skin(u) + K_ground u - f_contact(u) - f_self(u)] + f_joints
           - sum_i s_i m_i

where ``B`` maps bone and free-node increments to nodal increments, ``f_contact`` and
``f_self`` are the contact forces on the skin (handle, Coulomb friction; self-contact between
digits), ``f_joints`` the joint springs and ``m_i`` the flexion moments of finger i in the ratio
DIP : PIP : MCP (MODEL.md 4.1), scaled by ``s_i`` (force control, ``solver.grip``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.assembly import MembraneAssembler, SolidAssembler
from solver.contact import CylinderContact, SelfContact
from solver.handarm import BONES, SKIN_GROUPS, TISSUE_REGIONS, HandArmMesh
from solver.joints import Joints, ground_springs, springs_from_parameters
from solver.materials import LinearElasticMembrane, MooneyRivlin
from solver.parameters import Parameters
from solver.result import FINGERS
from solver.rigid import RigidBodies

SELF_CONTACT_PAIRS = (("thumb", "index"), ("index", "middle"), ("middle", "ring"), ("ring", "little"))
"""Neighbouring digits that may press on each other (self-contact of the hand)."""


def contact_penalty_pa_per_m(params: Parameters) -> float:
    """Normal penalty: 10 times the hand tissue's initial Young's modulus per millimetre.

    The augmented-Lagrangian updates in ``solver.grip`` make the converged pressure independent
    of it (docs/contact.md: 1e8 to 1e10 Pa/m agree to 0.1 % on the Hertz test); it only sets how
    stiff the Newton matrix is.
    """
    mu0 = 2e3 * (params.hand_tissue_c10_kpa + params.hand_tissue_c01_kpa)
    k0 = 2.0 / (params.hand_tissue_d1_per_mpa * 1e-6)
    e0 = 9.0 * k0 * mu0 / (3.0 * k0 + mu0)
    return 10.0 * e0 / 1e-3


@dataclass
class Evaluation:
    """Residual and tangent of the reduced system at one state, with the contact state.

    The applied moments are kept apart because force control scales them: the full residual is
    ``residual - moments @ s`` and its tangent ``tangent - sum_i s_i moment_tangents[i]``
    (follower moments about the parent's current flexion axis).
    """

    residual: NDArray[np.float64]          # (n_dof,) without the applied moments
    tangent: sp.csr_matrix                 # (n_dof, n_dof)
    moments: NDArray[np.float64]           # (n_dof, 4) unit-scale flexion moments per finger
    moment_tangents: list[sp.csr_matrix]   # 4 x (n_dof, n_dof)
    contact: object                        # solver.contact.ContactResult
    nodal_force: NDArray[np.float64]       # (3n,) full nodal force before reduction
    self_contact_active: int


class HandArmSystem:
    """Assembles the quasi-static hand-arm model of MODEL.md 1-4.1 from a mesh and parameters."""

    def __init__(self, mesh: HandArmMesh, params: Parameters) -> None:
        self.mesh = mesh
        self.params = params
        n = len(mesh.nodes)
        self.n_nodes = n
        tissues = [MooneyRivlin.from_parameters(getattr(params, f"{r}_c10_kpa"), getattr(params, f"{r}_c01_kpa"),
                                                getattr(params, f"{r}_d1_per_mpa")) for r in TISSUE_REGIONS]
        self.solid = SolidAssembler(mesh.nodes, mesh.tets, tissues, mesh.tet_region)
        self.skin = MembraneAssembler(mesh.nodes, mesh.skin_tris, LinearElasticMembrane(
            params.skin_e_mpa * 1e6, params.skin_nu, params.skin_thickness_mm * 1e-3))
        self.bodies = RigidBodies.from_mesh(mesh)
        self.joints = Joints(mesh.joints, springs_from_parameters(mesh.joints, params), self.bodies)
        self.ground = ground_springs(n, mesh.ground_nodes, params.shoulder_ground_stiffness_n_per_m)
        hand = mesh.skin_group != SKIN_GROUPS.index("arm")
        self.contact_faces = np.flatnonzero(hand)
        self.penalty_pa_per_m = contact_penalty_pa_per_m(params)
        self.contact = CylinderContact(mesh.nodes, mesh.skin_tris[hand], mesh.skin_group[hand], len(SKIN_GROUPS),
                                       mesh.handle, self.penalty_pa_per_m, params.friction_coefficient)
        pairs = [(SKIN_GROUPS.index(a), SKIN_GROUPS.index(b)) for a, b in SELF_CONTACT_PAIRS]
        self.self_contact = SelfContact(mesh.nodes, mesh.skin_tris[hand], mesh.skin_group[hand], pairs,
                                        self.penalty_pa_per_m, search_radius_m=5e-3)
        self.finger_groups = [SKIN_GROUPS.index(f) for f in FINGERS]
        self.finger_joints = [[f"{f}_dip", f"{f}_pip", f"{f}_mcp"] for f in FINGERS]
        self.moment_ratio = np.array([params.moment_ratio_dip, params.moment_ratio_pip, params.moment_ratio_mcp])

    @property
    def n_dof(self) -> int:
        return self.bodies.n_dof

    def evaluate(self, u: NDArray[np.float64], offset_m: float) -> Evaluation:
        """Reduced residual (internal minus contact forces, applied moments excluded) and tangent."""
        f_solid, k_solid = self.solid.residual_and_tangent(u)
        f_skin, k_skin = self.skin.residual_and_tangent(u)
        c = self.contact.evaluate(u, offset_m)
        f_self, k_self, n_self = self.self_contact.evaluate(u)
        uf = u.reshape(-1)
        f_full = f_solid + f_skin + self.ground @ uf - c.force - f_self
        k_full = (k_solid + k_skin + self.ground - c.tangent - k_self).tocsr()
        f_z, k_z = self.bodies.reduce(f_full, k_full)
        f_j, k_j = self.joints.force_and_tangent()
        moments = np.column_stack([self.joints.moment_load(j, self.moment_ratio, conservative=True) for j in self.finger_joints])
        moment_tangents = [self.joints.moment_load_tangent(j, self.moment_ratio, conservative=True) for j in self.finger_joints]
        return Evaluation(f_z + f_j, (k_z + k_j).tocsr(), moments, moment_tangents, c, f_full, n_self)

    def residual(self, ev: Evaluation, scales: NDArray[np.float64]) -> NDArray[np.float64]:
        """Reduced residual with the finger moments scaled by ``scales`` (4,)."""
        return ev.residual - ev.moments @ scales

    def tangent(self, ev: Evaluation, scales: NDArray[np.float64]) -> sp.csr_matrix:
        """Tangent of ``residual`` with respect to the unknowns at fixed scales."""
        return (ev.tangent - sum(s * t for s, t in zip(scales, ev.moment_tangents))).tocsr()

    def finger_force_gradient(self, c) -> sp.csr_matrix:
        """(4, n_dof): derivative of each finger's normal contact force w.r.t. the unknowns."""
        g = c.group_normal_force_gradient[self.finger_groups]
        return (g @ self.bodies.tangent_map()).tocsr()
