"""Linearisation about the gripped state and the harmonic step (MODEL.md 4.2).

About the converged grip state the reduced system is

    (K + i w C - w^2 M) z = F_e U_h,

K: tangent of tissue (material + geometric, with the prestress), skin, joints, the shoulder
ground springs and the contact in stick (``BOND_PENALTY_FACTOR``); M: consistent mass of
tissue and skin plus the rigid bones' mass and inertia; C: Rayleigh damping alpha M + beta K per
tissue and skin plus the joint dampers. Under base motion the handle and the anchors of the
shoulder's ground springs move together by U_h along axis e (as CalculiX's ``*BASE MOTION``
drives every support), so the load is F_e = B^T (K_contact + K_ground) L_e with L_e the unit
translation. ``alpha M`` acts on absolute velocity, ``beta K_tissue`` on deformation only (the
tissue stiffness annihilates rigid translation); neither damps the contact springs. The grip
moments stay applied as conservative loads, so their load stiffness is part of K.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver import excitation
from solver.errors import InvalidModelError
from solver.grip import GripState
from solver.handarm import TISSUE_REGIONS
from solver.harmonic import frequency_response
from solver.linalg import factorize
from solver.request import Harmonic
from solver.result import (HarmonicPoint, HarmonicResult, MeasuredResponse, PointTransmissibility,
                           SweepAccuracy)
from solver.system import HandArmSystem

BOND_PENALTY_FACTOR = 300.0
"""The skin in contact sticks to the handle in the harmonic step: every face in contact is held
normally (on its mean gap) and tangentially (at its points) by this many times the grip's
penalty (``HandArmSystem.penalty_pa_per_m``, 10 times the hand tissue's initial Young's modulus
per mm, chosen for the grip's Newton), so that the bond, not the penalty, sets the modes. With
the grip's penalty itself the pads' strain-stiffened tissue (``havsim2026_pressure``) was
not much softer than the interface's penalty, and the lowest 14 modes of the coarse 30 N model
lay up to 14 % below the bond's; at 300 times they lie within 0.5 % of a ten times stiffer bond
(a test; docs/harmonic.md, "The contact bond")."""


@dataclass
class LinearSystem:
    """Reduced matrices about the gripped state, shapes (n_dof, n_dof), and loads (n_dof, 3)."""

    K: sp.csr_matrix
    C: sp.csr_matrix
    M: sp.csr_matrix
    F: NDArray[np.float64]


def bond_penalty_pa_per_m(system: HandArmSystem) -> float:
    """Penalty (Pa/m) of the contact in stick in the harmonic step (``BOND_PENALTY_FACTOR``)."""
    return BOND_PENALTY_FACTOR * system.penalty_pa_per_m


def linearise(system: HandArmSystem, state: GripState, bond_pa_per_m: float | None = None) -> LinearSystem:
    """Assemble K, C, M and the base-motion loads of MODEL.md 4.2 at the gripped state; the
    contact in stick held by ``bond_pa_per_m`` (default ``bond_penalty_pa_per_m``)."""
    p, u, bodies = system.params, state.u, system.bodies
    n = system.n_nodes
    c = state.contact
    k_regions = [system.solid.stiffness_of_region(u, i) for i in range(len(TISSUE_REGIONS))]
    _, k_skin = system.skin.residual_and_tangent(u)
    bond = bond_penalty_pa_per_m(system) if bond_pa_per_m is None else bond_pa_per_m
    k_contact = system.contact.harmonic_stiffness(c, bond)
    _, k_self, _ = system.self_contact.evaluate(u)
    k_full = (sum(k_regions) + k_skin + system.ground + k_contact - k_self).tocsr()
    _, K = bodies.reduce(state.evaluation.nodal_force, k_full)
    _, k_joints = system.joints.force_and_tangent()
    k_moments = sum(s * t for s, t in zip(state.scales, state.evaluation.moment_tangents))
    K = (K + k_joints - k_moments).tocsr()

    densities = [p.hand_tissue_density_kg_m3, p.arm_tissue_density_kg_m3]
    alphas = [p.hand_tissue_rayleigh_alpha_per_s, p.arm_tissue_rayleigh_alpha_per_s]
    betas = [p.hand_tissue_rayleigh_beta_s, p.arm_tissue_rayleigh_beta_s]
    m_regions = [system.solid.mass_matrix([rho if j == i else 0.0 for j in range(len(densities))])
                 for i, rho in enumerate(densities)]
    m_skin = system.skin.mass_matrix(p.skin_density_kg_m3)
    m_full = sum(m_regions) + m_skin
    c_full = (sum(a * m + b * k for a, b, m, k in zip(alphas, betas, m_regions, k_regions))
              + p.skin_rayleigh_alpha_per_s * m_skin + p.skin_rayleigh_beta_s * k_skin)
    M = (bodies.reduce_matrix(m_full) + bodies.mass_matrix(system.mesh.bones, p.bone_density_kg_m3)).tocsr()
    C = (bodies.reduce_matrix(c_full) + system.joints.damping_matrix()).tocsr()

    translation = np.zeros((3 * n, 3))
    for e in range(3):
        translation[e::3, e] = 1.0
    support = system.contact.base_motion_load(c, bond) + system.ground @ translation
    F = bodies.tangent_map().T @ support
    return LinearSystem(K, C, M, np.asarray(F))


def rigid_translation(bodies) -> NDArray[np.float64]:
    """(n_dof, 3): the reduced unknowns of a unit rigid translation along x, y and z."""
    L = np.zeros((bodies.n_dof, 3))
    for e in range(3):
        L[e:3 * bodies.n_free:3, e] = 1.0
        L[3 * bodies.n_free + e::6, e] = 1.0
    return L


@dataclass
class ArmEstimate:
    """The arm as one mass on the stiffness that holds its bones (the issue 3 hand estimate)."""

    mass_kg: float                           # arm part: arm tissue and skin, shoulder/upper arm/forearm bones
    stiffness_n_per_m: NDArray[np.float64]   # (3,) x, y, z
    frequency_hz: NDArray[np.float64]        # (3,) sqrt(k / m) / 2 pi


ARM_BONES = ("shoulder", "upper_arm", "forearm")


def arm_on_supports(system: HandArmSystem, lin: LinearSystem) -> ArmEstimate:
    """Natural frequency of the arm's mass on the stiffness between its bones and what holds
    them: through the arm tissue to the shoulder's ground springs, and through the hand to
    the handle.

    The shoulder, upper-arm and forearm bones are given a unit translation together along each
    axis (no rotation) with handle and ground held; every tissue node and the hand's bones
    take their static shape, so the stiffness is the Schur complement
    ``k = L^T (K_bb - K_bt K_tt^-1 K_tb) L`` of the linearised K on those bones. The mass is the
    arm part's ``L^T M L`` (its bones and every node of an arm-tissue element). ``f = sqrt(k/m)
    / 2 pi`` is a one-degree-of-freedom estimate of the principal arm resonance along that axis.
    """
    mesh, bodies = system.mesh, system.bodies
    nf = bodies.n_free
    bones = np.zeros(bodies.n_dof, dtype=bool)
    for j, bone in enumerate(mesh.bones):
        if bone.name in ARM_BONES:
            bones[3 * nf + 6 * j: 3 * nf + 6 * j + 6] = True
    in_arm = np.zeros(len(mesh.nodes), dtype=bool)
    in_arm[mesh.tets[mesh.tet_region == TISSUE_REGIONS.index("arm_tissue")].ravel()] = True
    arm_part = bones.copy()
    arm_part[:3 * nf] = np.repeat(in_arm[bodies.free_nodes], 3)
    b, t = np.flatnonzero(bones), np.flatnonzero(~bones)
    K, M = lin.K.tocsr(), lin.M.tocsr()
    L = rigid_translation(bodies)
    k_tb = K[t][:, b] @ L[b]
    k = np.diag(L[b].T @ (K[b][:, b] @ L[b]) - k_tb.T @ factorize(K[t][:, t].tocsc()).solve(k_tb))
    a = np.flatnonzero(arm_part)
    m = float(L[a, 0] @ (M[a][:, a] @ L[a, 0]))
    return ArmEstimate(m, k, np.sqrt(k / m) / (2 * np.pi))


def output_selector(system: HandArmSystem, names: list[str]) -> tuple[sp.csr_matrix, NDArray[np.int64]]:
    """Rows of the dof map for the x, y, z displacement of each named landmark's skin node."""
    unknown = [name for name in names if name not in system.mesh.landmarks]
    if unknown:
        raise InvalidModelError(f"unknown output point(s) {unknown}; known landmarks: "
                                f"{sorted(system.mesh.landmarks)}", stage="harmonic")
    nodes = np.array([system.mesh.landmarks[name][0] for name in names], dtype=np.int64)
    rows = (3 * nodes[:, None] + np.arange(3)).reshape(-1)
    return system.bodies.tangent_map()[rows].tocsr(), nodes


def _axes(values: NDArray) -> PointTransmissibility:
    """(nf, 4) columns x, y, z, rss -> a point's four spectra."""
    return PointTransmissibility(x=values[:, 0].tolist(), y=values[:, 1].tolist(), z=values[:, 2].tolist(),
                                 rss=values[:, 3].tolist())


def harmonic_result(system: HandArmSystem, state: GripState, spec: Harmonic,
                    progress: Callable[[float], None] | None = None) -> HarmonicResult:
    """The ``harmonic`` block: transfer matrices, Eq. (3) transmissibility, rss, measured response."""
    lin = linearise(system, state)
    selector, nodes = output_selector(system, spec.output_points)
    freqs = np.asarray(spec.frequency_grid_hz(), dtype=float)
    measured_hz = np.asarray([] if spec.measured_spectrum is None else spec.measured_spectrum.frequencies_hz)
    solved_hz = np.union1d(freqs, measured_hz)  # a measured line between two swept ones is solved, not interpolated
    sweep = frequency_response(lin.K, lin.C, lin.M, lin.F, selector, solved_hz, method=spec.method,
                               progress=progress)

    def transfer_at(f: NDArray) -> NDArray:
        return sweep.transfer[np.searchsorted(solved_hz, f)]

    H = transfer_at(freqs)
    amplitudes = np.full(3, spec.acceleration_m_s2)
    mag = excitation.transmissibility(H)
    rss = excitation.rss_transmissibility(H, amplitudes)
    phase = excitation.phase_deg(H)
    x_now = system.mesh.nodes[nodes] + state.u[nodes]
    points = {}
    for k, name in enumerate(spec.output_points):
        points[name] = HarmonicPoint(
            landmark=name, position_mm=(x_now[k] * 1e3).round(3).tolist(),
            transmissibility=_axes(np.column_stack([mag[:, k], rss[:, k]])),
            phase_deg=_axes(np.column_stack([phase[:, k], np.zeros(len(freqs))])),
            transfer_real=H[:, k].real.tolist(), transfer_imag=H[:, k].imag.tolist())
    measured = None
    if spec.measured_spectrum is not None:
        ms = spec.measured_spectrum
        exc, resp, resp_rss = excitation.measured_response(transfer_at(measured_hz), ms)
        measured = MeasuredResponse(
            frequencies_hz=list(ms.frequencies_hz),
            excitation_m_s2={a: exc[:, i].tolist() for i, a in enumerate("xyz")},
            response_m_s2={name: {**{a: resp[:, k, i].tolist() for i, a in enumerate("xyz")}, "rss": resp_rss[:, k].tolist()}
                    for k, name in enumerate(spec.output_points)})
    accuracy = SweepAccuracy(method=sweep.method, basis_size=sweep.basis_size,
                             check_frequencies_hz=list(sweep.check_frequencies_hz),
                             max_relative_error=sweep.max_relative_error, tolerance=sweep.tolerance,
                             fell_back_to_direct=sweep.fell_back_to_direct)
    return HarmonicResult(frequencies_hz=freqs.tolist(), acceleration_m_s2=spec.acceleration_m_s2,
                          points=points, accuracy=accuracy, measured=measured)
