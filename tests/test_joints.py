"""Joints (solver/joints.py): springs, tangent, oscillators, applied moments, dampers, ground springs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from solver.handarm import Bone, Joint
from solver.joints import HINGE_LOCK_N_M_PER_RAD, JointSpring, Joints, ground_springs, springs_from_parameters
from solver.parameters import load_set
from solver.rigid import RigidBodies, rodrigues

AXES = rodrigues(np.array([0.3, -0.5, 0.2]))           # a right-handed frame, rows are the axes
CENTRE = np.array([0.02, 0.01, -0.01])
REFS = np.array([[0.0, 0.0, 0.0], [0.04, 0.01, -0.02]])


def make_joints(kind: str = "hinge", penalty: float = 1e6, axes: np.ndarray = AXES,
                refs: np.ndarray = REFS, centre: np.ndarray = CENTRE) -> Joints:
    """Parent bone 0, child bone 1 (no tied nodes, one free node); k = 0.025 (hinge), 0.05 (universal)."""
    bodies = RigidBodies(1, refs, [np.zeros(0, np.int64)] * 2, nodes_m=np.zeros((1, 3)))
    joint = Joint("j", "pip" if kind == "hinge" else "wrist", kind, 0, 1, centre, axes)
    spring = JointSpring(0.025, 0.015) if kind == "hinge" else JointSpring(0.05, 0.02)
    return Joints([joint], [spring], bodies, translational_penalty_n_per_m=penalty)


def set_bone(bodies: RigidBodies, b: int, rotation: np.ndarray, translation: np.ndarray) -> None:
    """Move bone b to an absolute rotation and translation through expand (from the reference)."""
    z = np.zeros(bodies.n_dof)
    z[bodies.bone_dof(b)] = np.r_[translation - bodies.translations[b], np.zeros(3)]
    bodies.expand(z, np.zeros((bodies.n_nodes, 3)))
    bodies.rotations[b] = rotation


def place_about_centre(joints: Joints, r_p: np.ndarray, rel: np.ndarray) -> None:
    """Parent rotated by r_p about its reference point; child at r_p rel with C coincident."""
    b = joints.bodies
    set_bone(b, 0, r_p, np.zeros(3))
    c_now = b.ref_points[0] + r_p @ (CENTRE - b.ref_points[0])
    r_c = r_p @ rel
    set_bone(b, 1, r_c, c_now - r_c @ (CENTRE - b.ref_points[1]) - b.ref_points[1])


def fd_force_and_tangent(joints: Joints, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the energy (-> force) and of the force (-> tangent) over bone dofs."""
    b = joints.bodies
    saved, u = b.state(), np.zeros((b.n_nodes, 3))
    n = b.n_dof
    f, k = np.zeros(n), np.zeros((n, n))
    for i in range(3, n):
        e = np.zeros(n)
        e[i] = h
        b.expand(e, u)
        ep, fp = joints.energy(), joints.force_and_tangent()[0]
        b.restore(saved)
        b.expand(-e, u)
        em, fm = joints.energy(), joints.force_and_tangent()[0]
        b.restore(saved)
        f[i], k[:, i] = (ep - em) / (2 * h), (fp - fm) / (2 * h)
    return f, k


@pytest.mark.parametrize("kind", ["hinge", "universal"])
@pytest.mark.parametrize("penalty", [1e6, 0.0])
@pytest.mark.parametrize("angle", [0.0, 0.05, 0.8, 1.5])
def test_force_is_energy_gradient_and_tangent_is_consistent(kind: str, penalty: float, angle: float) -> None:
    joints = make_joints(kind, penalty)
    b = joints.bodies
    rel = rodrigues(angle * np.array([0.6, 0.7, -0.39]) / np.linalg.norm([0.6, 0.7, -0.39]))
    set_bone(b, 0, rodrigues(np.array([0.4, 0.9, -0.3])), np.array([1e-3, -2e-3, 5e-4]))
    set_bone(b, 1, b.rotations[0] @ rel, np.array([-1e-3, 1e-3, 2e-3]))
    f, k = joints.force_and_tangent()
    f_fd, k_fd = fd_force_and_tangent(joints)
    scale_f, scale_k = max(np.abs(f).max(), 1e-3), np.abs(k).max()
    assert np.abs(f - f_fd).max() < 1e-7 * scale_f
    assert np.abs(k.toarray() - k_fd).max() < 1e-7 * scale_k


@pytest.mark.parametrize("axis, stiffness", [(0, 0.025), (1, HINGE_LOCK_N_M_PER_RAD), (2, HINGE_LOCK_N_M_PER_RAD)])
def test_hinge_locks_off_axis_rotation_but_not_flexion(axis: int, stiffness: float) -> None:
    joints = make_joints("hinge")
    b = joints.bodies
    r_p, phi = rodrigues(np.array([0.2, -0.7, 0.5])), 0.6
    place_about_centre(joints, r_p, rodrigues(phi * AXES[axis]))
    f, _ = joints.force_and_tangent()
    child = f[b.bone_dof(1)]
    np.testing.assert_allclose(child[3:], stiffness * phi * (r_p @ AXES[axis]), rtol=1e-9)
    np.testing.assert_allclose(f[b.bone_dof(0)][3:], -child[3:], rtol=1e-9)
    np.testing.assert_allclose(f[b.bone_dof(1)][:3], 0.0, atol=1e-9)         # C stays coincident
    np.testing.assert_allclose(joints.energy(), 0.5 * stiffness * phi**2, rtol=1e-10)
    assert joints.flexion_angles()["j"] == pytest.approx(phi if axis == 0 else 0.0, abs=1e-12)


def test_universal_joint_is_soft_about_all_axes() -> None:
    joints = make_joints("universal")
    r_p, psi = rodrigues(np.array([0.1, 0.3, -0.2])), np.array([0.3, -0.4, 0.5])
    place_about_centre(joints, r_p, rodrigues(AXES.T @ psi))                  # psi in joint axes
    np.testing.assert_allclose(joints.energy(), 0.5 * 0.05 * psi @ psi, rtol=1e-10)


def cylinder(radius: float, length: float, centroid: np.ndarray, axis: np.ndarray) -> Bone:
    """Solid cylinder bone with closed-form volume and second moment of volume."""
    v = np.pi * radius**2 * length
    nn = np.outer(axis, axis)
    j = v * (radius**2 / 2 * nn + (3 * radius**2 + length**2) / 12 * (np.eye(3) - nn))
    return Bone("cyl", centroid, v, j, np.zeros(0, np.int64))


@pytest.mark.parametrize("offset", [0.0, 0.02])
@pytest.mark.parametrize("rotated", [False, True])
def test_torsion_pendulum_frequency(offset: float, rotated: bool) -> None:
    """Child cylinder on a hinge about its own axis (z) at distance d from its centroid (along x),
    parent held. Closed form of the (u_y, theta_z) pair with the penalty k_t:
    (k_t - lam m)(k + k_t d^2 - lam J) = k_t^2 d^2; lam -> k / (J + m d^2) as k_t -> inf."""
    a, ell, rho, k, k_t = 0.005, 0.04, 1600.0, 0.025, 1e6
    refs = np.array([[-0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    centre = np.array([offset, 0.0, 0.0])
    axes = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    joints = make_joints("hinge", k_t, axes=axes, refs=refs, centre=centre)
    b = joints.bodies
    bones = [cylinder(a, ell, refs[0], np.array([1.0, 0.0, 0.0])),
             cylinder(a, ell, refs[1], np.array([0.0, 0.0, 1.0]))]
    if rotated:                                          # both bones turned together: psi = 0
        r = rodrigues(np.array([0.7, -0.2, 1.1]))
        for i in range(2):
            set_bone(b, i, r, r @ refs[i] - refs[i])
    kk = joints.force_and_tangent()[1].toarray()
    mm = b.mass_matrix(bones, rho).toarray()
    child = b.bone_dof(1)
    lam = sla.eigh(kk[child, child], mm[child, child], eigvals_only=True)[0]
    m, j = rho * np.pi * a**2 * ell, rho * np.pi * a**2 * ell * a**2 / 2
    p, q = m * j, -(k_t * j + m * (k + k_t * offset**2))
    exact = (-q - np.sqrt(q**2 - 4 * p * k_t * k)) / (2 * p)
    assert lam == pytest.approx(exact, rel=1e-9)
    assert lam == pytest.approx(k / (j + m * offset**2), rel=1e-3)


def test_spring_mass_on_the_ground_springs_rings_near_27_hz() -> None:
    """3.5 kg on 100 kN/m (MODEL.md 3 sanity figure): sqrt(k/m)/(2 pi) = 26.9 Hz in x, y, z;
    six ground nodes at +-rho on the axes also give a rotational frequency (2/3) k rho^2 / J."""
    m, rho_bone, r, j0 = 3.5, 1600.0, 0.05, 0.002
    nodes = np.vstack([np.eye(3) * r, -np.eye(3) * r])
    bodies = RigidBodies(6, np.zeros((1, 3)), [np.arange(6)], nodes_m=nodes)
    bone = Bone("shoulder", np.zeros(3), m / rho_bone, np.eye(3) * j0 / rho_bone, np.arange(6))
    kk = bodies.reduce_matrix(ground_springs(6, np.arange(6), 1e5)).toarray()
    lam = sla.eigh(kk, bodies.mass_matrix([bone], rho_bone).toarray(), eigvals_only=True)
    freq = np.sqrt(lam) / (2 * np.pi)
    np.testing.assert_allclose(freq[:3], np.sqrt(1e5 / m) / (2 * np.pi), rtol=1e-12)
    assert freq[0] == pytest.approx(26.90, abs=0.01)
    np.testing.assert_allclose(lam[3:], 2 / 3 * 1e5 * r**2 / j0, rtol=1e-12)


def test_ground_springs_share_the_total_stiffness() -> None:
    k = ground_springs(5, np.array([1, 3, 4]), 1e5).toarray()
    np.testing.assert_allclose(np.diag(k)[3:6], 1e5 / 3)
    np.testing.assert_allclose(np.diag(k)[:3], 0.0)
    np.testing.assert_allclose(k.reshape(5, 3, 5, 3).sum(axis=(0, 2)), 1e5 * np.eye(3))
    with pytest.raises(ValueError):
        ground_springs(5, np.zeros(0, np.int64), 1e5)


def two_joint_chain() -> Joints:
    """Three bones 0 -> 1 -> 2 (MCP-like then PIP-like hinges)."""
    refs = np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.06, 0.0, 0.01]])
    bodies = RigidBodies(1, refs, [np.zeros(0, np.int64)] * 3, nodes_m=np.zeros((1, 3)))
    js = [Joint("mcp", "mcp", "hinge", 0, 1, np.array([0.015, 0.0, 0.0]), AXES),
          Joint("pip", "pip", "hinge", 1, 2, np.array([0.045, 0.0, 0.005]), AXES[[1, 2, 0]])]
    return Joints(js, [JointSpring(0.025, 0.015)] * 2, bodies)


def test_moment_load_is_balanced_and_follows_the_parent() -> None:
    joints = two_joint_chain()
    b = joints.bodies
    for i, v in enumerate([[0.3, 0.1, -0.2], [0.5, -0.4, 0.2], [0.1, 0.9, 0.3]]):
        set_bone(b, i, rodrigues(np.array(v)), np.zeros(3))
    load = joints.moment_load(["mcp", "pip"], [0.2, 0.05])
    per_bone = load[3:].reshape(3, 6)
    np.testing.assert_allclose(per_bone[:, :3], 0.0, atol=0)                 # no net force
    np.testing.assert_allclose(per_bone[:, 3:].sum(axis=0), 0.0, atol=1e-16)  # no net moment
    np.testing.assert_allclose(per_bone[2, 3:], 0.05 * b.rotations[1] @ AXES[1], rtol=1e-14)
    np.testing.assert_allclose(per_bone[0, 3:], -0.2 * b.rotations[0] @ AXES[0], rtol=1e-14)
    with pytest.raises(ValueError, match="unknown joint"):
        joints.moment_load(["dip"], [1.0])


@pytest.mark.parametrize("conservative", [False, True])
def test_moment_load_tangent_matches_finite_differences(conservative: bool) -> None:
    """Also: the conservative load is M times the gradient of the flexion angle."""
    joints = two_joint_chain()
    b = joints.bodies
    set_bone(b, 0, rodrigues(np.array([0.3, 0.1, -0.2])), np.zeros(3))
    set_bone(b, 1, rodrigues(np.array([0.5, -0.4, 0.2])), np.zeros(3))
    names, moments, h = ["mcp", "pip"], [0.2, -0.05], 1e-6
    kt = joints.moment_load_tangent(names, moments, conservative=conservative).toarray()
    load = joints.moment_load(names, moments, conservative=conservative)
    saved, fd, work = b.state(), np.zeros_like(kt), np.zeros(b.n_dof)
    for i in range(b.n_dof):
        e = np.zeros(b.n_dof)
        e[i] = h
        cols, angles = [], []
        for sign in (1.0, -1.0):
            b.expand(sign * e, np.zeros((1, 3)))
            cols.append(joints.moment_load(names, moments, conservative=conservative))
            phi = joints.flexion_angles()
            angles.append(0.2 * phi["mcp"] - 0.05 * phi["pip"])
            b.restore(saved)
        fd[:, i] = (cols[0] - cols[1]) / (2 * h)
        work[i] = (angles[0] - angles[1]) / (2 * h)
    np.testing.assert_allclose(kt, fd, atol=1e-9)
    assert np.abs(kt).max() > 0.01
    if conservative:
        np.testing.assert_allclose(load, work, atol=1e-9)
    else:
        assert np.abs(load - work).max() > 1e-3          # the follower load does other work


def test_follower_and_conservative_moments_agree_for_pure_flexion() -> None:
    joints = make_joints("hinge")
    place_about_centre(joints, rodrigues(np.array([0.2, -0.7, 0.5])), rodrigues(0.7 * AXES[0]))
    np.testing.assert_allclose(joints.moment_load(["j"], [0.3], conservative=True),
                               joints.moment_load(["j"], [0.3]), atol=1e-15)


@pytest.mark.parametrize("conservative", [False, True])
def test_hinge_under_flexion_moment_settles_at_m_over_k(conservative: bool) -> None:
    """Parent held at a finite rotation, flexion moment M on the child: Newton on
    f_int(z) = load(z) reaches phi = M / k (23 degrees) about the hinge axis, quadratically.
    With the conservative load the converged tangent is symmetric; with the follower load not."""
    joints = make_joints("hinge")
    b = joints.bodies
    set_bone(b, 0, rodrigues(np.array([0.4, -0.3, 0.6])), np.array([1e-3, 0.0, 0.0]))
    place_about_centre(joints, b.rotations[0], np.eye(3))
    m, k = 0.01, 0.025
    child = b.bone_dof(1)
    norms = []
    for _ in range(20):
        f, kk = joints.force_and_tangent()
        r = (f - joints.moment_load(["j"], [m], conservative=conservative))[child]
        norms.append(np.linalg.norm(r))
        if norms[-1] < 1e-10:                            # round-off floor: k_t * eps * arm ~ 1e-11
            break
        kr = (kk - joints.moment_load_tangent(["j"], [m], conservative=conservative)).toarray()[child, child]
        z = np.zeros(b.n_dof)
        z[child] = np.linalg.solve(kr, -r)
        b.expand(z, np.zeros((1, 3)))
    assert norms[-1] < 1e-10 and len(norms) <= 8, norms
    assert joints.flexion_angles()["j"] == pytest.approx(m / k, rel=1e-10)
    np.testing.assert_allclose(joints.relative_rotations()[0], m / k * AXES[0], atol=1e-10)
    kr = (joints.force_and_tangent()[1]
          - joints.moment_load_tangent(["j"], [m], conservative=conservative)).toarray()[child, child]
    asym = np.abs(kr - kr.T).max()
    assert asym < 1e-9 * m if conservative else asym > 0.1 * m


def test_damping_matrix_acts_on_relative_spin_about_free_axes() -> None:
    for kind, c in (("hinge", 0.015), ("universal", 0.02)):
        joints = make_joints(kind)
        b = joints.bodies
        r_p = rodrigues(np.array([0.3, -0.6, 0.2]))
        place_about_centre(joints, r_p, rodrigues(0.4 * AXES[0]))
        cc = joints.damping_matrix().toarray()
        np.testing.assert_allclose(cc, cc.T, atol=0)
        p, ch = b.bone_dof(0), b.bone_dof(1)

        def dissipation(w_p: np.ndarray, w_c: np.ndarray) -> float:
            v = np.zeros(b.n_dof)
            v[p.start + 3: p.stop], v[ch.start + 3: ch.stop] = w_p, w_c
            return float(v @ cc @ v)

        e0, e1 = r_p @ AXES[0], r_p @ AXES[1]
        assert dissipation(0.2 * e0, 0.2 * e0) == pytest.approx(0.0, abs=1e-18)   # rigid spin
        assert dissipation(np.zeros(3), 2.0 * e0) == pytest.approx(c * 4.0, rel=1e-12)
        assert dissipation(-e1, np.zeros(3)) == pytest.approx(0.0 if kind == "hinge" else c, abs=1e-15)


def test_springs_from_parameters_and_invalid_input() -> None:
    """wang2022 carries MODEL.md 3's table; with every group's values made distinct, each joint
    kind takes its own group's (finger: dip, pip, mcp; thumb: thumb_ip, thumb_mcp, thumb_cmc)."""
    p = load_set("wang2022").parameters
    kinds = ["dip", "pip", "mcp", "thumb_ip", "thumb_mcp", "thumb_cmc", "wrist", "elbow", "shoulder"]
    js = [Joint(k, k, "hinge", 0, 1, CENTRE, AXES) for k in kinds]
    got = [(s.stiffness_n_m_per_rad, s.damping_n_m_s_per_rad) for s in springs_from_parameters(js, p)]
    assert got == [(0.025, 0.015)] * 6 + [(0.05, 0.02), (0.025, 0.015), (0.05, 0.02)]
    values = {g: (0.1 + i, 0.01 * (i + 1)) for i, g in enumerate(["finger", "thumb", "wrist", "elbow", "shoulder"])}
    update = {}
    for g, (k, c) in values.items():
        update |= {f"{g}_joint_stiffness_n_m_per_rad": k, f"{g}_joint_damping_n_m_s_per_rad": c}
    got = [(s.stiffness_n_m_per_rad, s.damping_n_m_s_per_rad)
           for s in springs_from_parameters(js, p.model_copy(update=update))]
    groups = ["finger"] * 3 + ["thumb"] * 3 + ["wrist", "elbow", "shoulder"]
    assert got == [values[g] for g in groups]
    with pytest.raises(ValueError, match="unknown joint kind"):
        springs_from_parameters([Joint("x", "knee", "hinge", 0, 1, CENTRE, AXES)], p)
    bodies = RigidBodies(1, REFS, [np.zeros(0, np.int64)] * 2, nodes_m=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="orthonormal"):
        Joints([Joint("j", "pip", "hinge", 0, 1, CENTRE, 1.1 * AXES)], [JointSpring(1, 1)], bodies)
    with pytest.raises(ValueError, match="different bones"):
        Joints([Joint("j", "pip", "hinge", 1, 1, CENTRE, AXES)], [JointSpring(1, 1)], bodies)
