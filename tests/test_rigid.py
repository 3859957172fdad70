"""Rigid bones (solver/rigid.py): rotation update, tie map, reduced tangent, mass and inertia."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from solver.handarm import Bone, HandArmMesh, HandleGeometry
from solver.rigid import RigidBodies, inv_left_jacobian, log_so3, rodrigues, so3_beta



def rot_z(angle: float) -> np.ndarray:
    """Closed-form rotation about z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def two_bone_model(rng: np.random.Generator) -> tuple[RigidBodies, np.ndarray]:
    """10 nodes: 0-2 tied to bone 0, 5-7 to bone 1, the rest free."""
    nodes = rng.normal(size=(10, 3)) * 0.03
    refs = np.array([nodes[0:3].mean(axis=0), nodes[5:8].mean(axis=0)])
    return RigidBodies(10, refs, [np.array([0, 1, 2]), np.array([5, 6, 7])], nodes_m=nodes), nodes


def random_increment(bodies: RigidBodies, rng: np.random.Generator, rot: float, disp: float) -> np.ndarray:
    """An increment with free-node and bone translations ~disp and bone rotations ~rot."""
    z = rng.normal(size=bodies.n_dof) * disp
    for b in range(bodies.n_bones):
        z[bodies.bone_dof(b).start + 3: bodies.bone_dof(b).stop] = rng.normal(size=3) * rot
    return z


def test_node_tied_to_two_bones_raises() -> None:
    with pytest.raises(ValueError, match="more than one bone"):
        RigidBodies(4, np.zeros((2, 3)), [np.array([0, 1]), np.array([1, 2])], nodes_m=np.zeros((4, 3)))


def test_dof_bookkeeping() -> None:
    rng = np.random.default_rng(7)
    bodies, _ = two_bone_model(rng)
    assert bodies.n_free == 4
    assert bodies.free_nodes.tolist() == [3, 4, 8, 9]
    assert bodies.n_dof == 3 * 4 + 12
    assert bodies.bone_dof(1) == slice(18, 24)


def test_coaxial_increments_compose_to_rodrigues_of_total() -> None:
    rng = np.random.default_rng(7)
    bodies, nodes = two_bone_model(rng)
    steps = [0.3, 0.7, -0.2, 1.1]
    u = np.zeros((10, 3))
    for s in steps:
        z = np.zeros(bodies.n_dof)
        z[bodies.bone_dof(0).start + 5] = s                                      # about z
        u = bodies.expand(z, u)
    np.testing.assert_allclose(bodies.rotations[0], rot_z(sum(steps)), atol=1e-14)
    np.testing.assert_allclose(bodies.rotations[1], np.eye(3), atol=0)
    d = nodes[0:3] - bodies.ref_points[0]
    np.testing.assert_allclose(u[0:3], d @ rot_z(sum(steps)).T - d, atol=1e-15)


def test_rotation_update_stays_orthonormal() -> None:
    rng = np.random.default_rng(7)
    bodies, _ = two_bone_model(rng)
    u = np.zeros((10, 3))
    for _ in range(2000):
        u = bodies.expand(random_increment(bodies, rng, 0.5, 0.0), u)
    r = bodies.rotations
    assert np.abs(np.einsum("bki,bkj->bij", r, r) - np.eye(3)).max() < 1e-12
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_log_and_inverse_left_jacobian() -> None:
    axis = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])
    for angle in (0.0, 1e-7, 0.05, 1.3, 3.0, np.pi - 1e-6):
        np.testing.assert_allclose(log_so3(rodrigues(angle * axis)), angle * axis, atol=1e-12)
    psi = np.array([0.4, -0.9, 0.3])
    w = np.array([0.3, 0.2, -0.5])
    h = 1e-6
    fd = (log_so3(rodrigues(h * w) @ rodrigues(psi)) - log_so3(rodrigues(-h * w) @ rodrigues(psi))) / (2 * h)
    np.testing.assert_allclose(inv_left_jacobian(psi) @ w, fd, rtol=1e-8)
    beta, dbeta = so3_beta(np.array([0.1 - 1e-12, 0.1 + 1e-12]))      # series | closed form
    assert abs(beta[0] - beta[1]) < 1e-12 and abs(dbeta[0] - dbeta[1]) < 1e-10 * dbeta[0]
    for t in (0.05, 0.6):
        db_fd = (so3_beta(t + 1e-6)[0] - so3_beta(t - 1e-6)[0]) / 2e-6 / t
        assert so3_beta(t)[1] == pytest.approx(db_fd, rel=1e-6)


def test_expand_places_tied_nodes_on_rigid_motion() -> None:
    rng = np.random.default_rng(7)
    bodies, nodes = two_bone_model(rng)
    z = np.zeros(bodies.n_dof)
    z[:12] = 1e-3
    sl = bodies.bone_dof(1)
    z[sl] = [0.01, -0.02, 0.005, 0.0, 0.0, np.pi / 2]
    u = bodies.expand(z, np.zeros((10, 3)))
    np.testing.assert_allclose(u[[3, 4, 8, 9]], 1e-3)
    d = nodes[5:8] - bodies.ref_points[1]
    x = bodies.ref_points[1] + np.array([0.01, -0.02, 0.005]) + np.c_[-d[:, 1], d[:, 0], d[:, 2]]
    np.testing.assert_allclose(nodes[5:8] + u[5:8], x, atol=1e-15)
    np.testing.assert_allclose(u[0:3], 0.0, atol=0)
    np.testing.assert_allclose(bodies.displacements(u[bodies.free_nodes]), u, atol=1e-16)


def test_state_restore_round_trip() -> None:
    rng = np.random.default_rng(7)
    bodies, _ = two_bone_model(rng)
    bodies.expand(random_increment(bodies, rng, 0.4, 1e-3), np.zeros((10, 3)))
    saved = bodies.state()
    r0 = bodies.rotations.copy()
    bodies.expand(random_increment(bodies, rng, 0.4, 1e-3), np.zeros((10, 3)))
    assert np.abs(bodies.rotations - r0).max() > 1e-3
    bodies.restore(saved)
    np.testing.assert_array_equal(bodies.rotations, r0)


def test_tangent_map_and_point_map_match_finite_differences() -> None:
    rng = np.random.default_rng(7)
    bodies, nodes = two_bone_model(rng)
    u = bodies.expand(random_increment(bodies, rng, 0.8, 1e-3), np.zeros((10, 3)))
    b = bodies.tangent_map().toarray()
    saved, h = bodies.state(), 1e-6
    X = np.array([0.01, 0.02, -0.01])
    x0, t = bodies.point_map(1, X)
    np.testing.assert_allclose(x0, bodies.ref_points[1] + bodies.translations[1]
                               + bodies.rotations[1] @ (X - bodies.ref_points[1]))
    fd = np.zeros_like(b)
    fd_point = np.zeros((3, 6))
    for i in range(bodies.n_dof):
        e = np.zeros(bodies.n_dof)
        e[i] = h
        up = bodies.expand(e, u).ravel()
        xp = bodies.point_map(1, X)[0]
        bodies.restore(saved)
        um = bodies.expand(-e, u).ravel()
        xm = bodies.point_map(1, X)[0]
        bodies.restore(saved)
        fd[:, i] = (up - um) / (2 * h)
        if i >= bodies.bone_dof(1).start:
            fd_point[:, i - bodies.bone_dof(1).start] = (xp - xm) / (2 * h)
    np.testing.assert_allclose(b, fd, atol=1e-9)
    np.testing.assert_allclose(t, fd_point, atol=1e-9)


# -- reduced residual and tangent: a nonlinear spring network with tied nodes --------------------

def spring_network(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node pairs (s, 2), stiffness (s,), rest length (s,) of a random spring network."""
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n) if (i + 2 * j) % 3 != 0])
    return pairs, rng.uniform(50.0, 150.0, len(pairs)), rng.uniform(0.01, 0.05, len(pairs))


def spring_force_and_tangent(x: np.ndarray, pairs: np.ndarray, k: np.ndarray, rest: np.ndarray,
                             load: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
    """Residual f = dPi/du of springs E = k/2 (l - L)^2 minus a dead load, and K = df/du."""
    d = x[pairs[:, 1]] - x[pairs[:, 0]]
    ln = np.linalg.norm(d, axis=1)
    e = d / ln[:, None]
    t = k * (ln - rest)
    f = np.zeros_like(x)
    np.add.at(f, pairs[:, 1], t[:, None] * e)
    np.add.at(f, pairs[:, 0], -t[:, None] * e)
    ee = np.einsum("si,sj->sij", e, e)
    ks = k[:, None, None] * ee + (t / ln)[:, None, None] * (np.eye(3) - ee)
    blocks = np.concatenate([np.concatenate([ks, -ks], 2), np.concatenate([-ks, ks], 2)], 1)
    dofs = np.concatenate([3 * pairs[:, :1] + np.arange(3), 3 * pairs[:, 1:] + np.arange(3)], axis=1)
    rows = np.broadcast_to(dofs[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], blocks.shape).ravel()
    n3 = x.size
    return (f - load).ravel(), sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n3, n3)).tocsr()


def reduced_force_differences(bodies: RigidBodies, u: np.ndarray, force, nodes: np.ndarray,
                              h: float = 1e-6) -> np.ndarray:
    """(n_dof, n_dof) central differences of the reduced force ``B^T force(nodes + u)`` at ``u``
    along each reduced unknown (rotations as spatial increments, B at the perturbed state), the
    bodies' state kept."""
    saved = bodies.state()
    fd = np.zeros((bodies.n_dof, bodies.n_dof))
    for i in range(bodies.n_dof):
        e = np.zeros(bodies.n_dof)
        e[i] = h
        cols = []
        for sign in (1.0, -1.0):
            f = force(nodes + bodies.expand(sign * e, u))      # moves the bodies, then B at that state
            cols.append(bodies.tangent_map().T @ f)
            bodies.restore(saved)
        fd[:, i] = (cols[0] - cols[1]) / (2 * h)
    return fd


def test_reduce_is_the_consistent_tangent_at_a_finitely_rotated_state() -> None:
    rng = np.random.default_rng(7)
    bodies, nodes = two_bone_model(rng)
    pairs, k, rest = spring_network(10, rng)
    load = rng.normal(size=(10, 3))
    u = bodies.expand(random_increment(bodies, rng, 1.0, 5e-3), np.zeros((10, 3)))
    f_z, k_z = bodies.reduce(*spring_force_and_tangent(nodes + u, pairs, k, rest, load))
    k_z = k_z.toarray()
    fd = reduced_force_differences(bodies, u, lambda x: spring_force_and_tangent(x, pairs, k, rest, load)[0], nodes)
    assert np.abs(k_z - fd).max() < 1e-6 * np.abs(k_z).max()
    geometric = bodies.geometric_stiffness(spring_force_and_tangent(nodes + u, pairs, k, rest, load)[0])
    assert np.abs(geometric.toarray()).max() > 1e-3 * np.abs(k_z).max()     # the term matters here


def newton_to_rotated_targets(load_scale: float) -> tuple[list[float], RigidBodies, np.ndarray, np.ndarray]:
    """Stress-free springs plus ground springs (20 N/m) to a rigidly rotated copy (R0 = rot of
    (0.6, -0.4, 0.8), shifted) of the nodes, plus a dead load; Newton on the reduced system from
    a rigid placement 0.2 rad off R0. Returns residual norms, bodies, final x and the targets."""
    rng = np.random.default_rng(7)
    bodies, nodes = two_bone_model(rng)
    pairs, k, _ = spring_network(10, rng)
    rest = np.linalg.norm(nodes[pairs[:, 1]] - nodes[pairs[:, 0]], axis=1)
    target = nodes @ rodrigues(np.array([0.6, -0.4, 0.8])).T + np.array([0.01, -0.02, 0.03])
    load = rng.normal(size=(10, 3)) * load_scale
    start_rot = np.array([0.5, -0.3, 0.7])
    z0 = np.zeros(bodies.n_dof)
    z0[:12] = (nodes @ rodrigues(start_rot).T - nodes)[bodies.free_nodes].ravel()
    for b in range(2):
        x_b = bodies.ref_points[b]
        z0[bodies.bone_dof(b)] = np.r_[rodrigues(start_rot) @ x_b - x_b, start_rot]
    u = bodies.expand(z0, np.zeros((10, 3)))
    norms: list[float] = []
    for _ in range(15):
        f, kk = spring_force_and_tangent(nodes + u, pairs, k, rest, load)
        f_z, k_z = bodies.reduce(f + 20.0 * (nodes + u - target).ravel(), kk + 20.0 * sp.identity(30))
        norms.append(float(np.linalg.norm(f_z)))
        if norms[-1] < 1e-12:
            break
        u = bodies.expand(np.linalg.solve(k_z.toarray(), -f_z), u)
    return norms, bodies, nodes + u, target


def test_newton_on_reduced_system_reaches_the_exact_rotated_solution() -> None:
    norms, bodies, x, target = newton_to_rotated_targets(0.0)
    assert norms[-1] < 1e-12, norms
    r0 = rodrigues(np.array([0.6, -0.4, 0.8]))
    np.testing.assert_allclose(bodies.rotations, np.stack([r0, r0]), atol=1e-12)
    np.testing.assert_allclose(x, target, atol=1e-12)


def test_newton_on_reduced_system_converges_quadratically_under_load() -> None:
    """With a load the tied nodes carry force at the solution, so the geometric term matters."""
    norms = newton_to_rotated_targets(0.3)[0]
    assert norms[-1] < 1e-12, norms
    rates = [norms[i + 1] / norms[i] ** 2 for i in range(len(norms) - 1)
             if norms[i] < 1e-2 and norms[i + 1] > 1e-13]                  # above round-off
    assert len(rates) >= 2 and max(rates) < 1e3, (norms, rates)   # linear convergence: >1e5


# -- mass and inertia -----------------------------------------------------------------------------

def cylinder_bone(radius: float, length: float, axis: np.ndarray, centroid: np.ndarray,
                  nodes: np.ndarray) -> Bone:
    """A solid cylinder with the closed-form second moment of volume."""
    v = np.pi * radius**2 * length
    n = axis / np.linalg.norm(axis)
    j = v * (radius**2 / 2 * np.outer(n, n) + (3 * radius**2 + length**2) / 12 * (np.eye(3) - np.outer(n, n)))
    return Bone("cyl", centroid, v, j, nodes)


@pytest.mark.parametrize("psi", [(np.pi / 2, 0.0, 0.0), (0.5, -0.9, 0.3)], ids=["z_to_minus_y", "oblique"])
def test_cylinder_mass_matrix_in_a_rotated_state(psi: tuple[float, float, float]) -> None:
    """Cylinder along z turned by the rotation vector psi about its centroid: m I on the
    translations, no coupling, and about the centroid m a^2/2 along the turned axis n = R e_z,
    m (3 a^2 + l^2)/12 across it (n from scipy's rotation, independently of the bones' own)."""
    a, ell, rho = 0.01, 0.3, 1600.0
    centroid = np.array([0.1, 0.0, 0.0])
    bone = cylinder_bone(a, ell, np.array([0.0, 0.0, 1.0]), centroid, np.zeros(0, np.int64))
    bodies = RigidBodies(1, centroid[None], [np.zeros(0, np.int64)], nodes_m=np.zeros((1, 3)))
    z = np.zeros(bodies.n_dof)
    z[bodies.bone_dof(0).start + 3:] = psi
    bodies.expand(z, np.zeros((1, 3)))
    m6 = bodies.mass_matrix([bone], rho).toarray()[bodies.bone_dof(0), bodies.bone_dof(0)]
    m = rho * np.pi * a**2 * ell
    np.testing.assert_allclose(m6[:3, :3], m * np.eye(3), rtol=1e-14)
    np.testing.assert_allclose(m6[:3, 3:], 0.0, atol=0)
    n = Rotation.from_rotvec(psi).apply([0.0, 0.0, 1.0])
    i_t, i_a = m * (3 * a**2 + ell**2) / 12, m * a**2 / 2
    np.testing.assert_allclose(m6[3:, 3:], i_a * np.outer(n, n) + i_t * (np.eye(3) - np.outer(n, n)),
                               rtol=0, atol=1e-12 * i_t)


def test_mass_matrix_about_an_offset_reference_point_uses_parallel_axes() -> None:
    a, ell, rho = 0.01, 0.3, 1600.0
    centroid = np.array([0.0, 0.0, ell / 2])
    bone = cylinder_bone(a, ell, np.array([0.0, 0.0, 1.0]), centroid, np.zeros(0, np.int64))
    bodies = RigidBodies(1, np.zeros((1, 3)), [np.zeros(0, np.int64)], nodes_m=np.zeros((1, 3)))
    m6 = bodies.mass_matrix([bone], rho).toarray()[bodies.bone_dof(0), bodies.bone_dof(0)]
    m = rho * np.pi * a**2 * ell
    i_end = m * (a**2 / 4 + ell**2 / 3)                                        # about the end face
    np.testing.assert_allclose(np.diag(m6)[3:], [i_end, i_end, m * a**2 / 2], rtol=1e-14)
    np.testing.assert_allclose(m6, m6.T, atol=1e-18)
    # a spin about x of the end-pivoted cylinder moves its centroid along -y at ell/2 per rad
    np.testing.assert_allclose(m6[:3, 3], [0.0, -m * ell / 2, 0.0], atol=1e-15)


def test_reduce_matrix_of_point_masses_gives_rigid_body_inertia() -> None:
    d, mu = 0.05, 0.2
    nodes = np.array([[d, 0.0, 0.0], [-d, 0.0, 0.0], [0.0, 0.0, 0.0]])
    bodies = RigidBodies(3, np.zeros((1, 3)), [np.array([0, 1])], nodes_m=nodes)
    lumped = sp.diags(np.r_[np.full(6, mu), np.full(3, 7.0)])
    m = bodies.reduce_matrix(lumped).toarray()
    np.testing.assert_allclose(m[:3, :3], 7.0 * np.eye(3))
    bone = m[3:, 3:]
    np.testing.assert_allclose(bone, np.diag([2 * mu] * 3 + [0.0, 2 * mu * d**2, 2 * mu * d**2]), atol=1e-15)


def test_from_mesh_and_a_bone_without_tied_nodes() -> None:
    nodes = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]])
    bones = (Bone("a", np.array([0.005, 0.0, 0.0]), 1e-6, np.eye(3) * 1e-12, np.array([0, 1])),
             Bone("b", np.array([0.0, 0.0, 0.1]), 1e-6, np.eye(3) * 1e-12, np.zeros(0, np.int64)))
    mesh = HandArmMesh(nodes, np.zeros((0, 10), np.int64), np.zeros(0, np.int8), np.zeros((0, 6), np.int64),
                       np.zeros(0, np.int8), np.zeros(0, np.int16), bones, (),
                       HandleGeometry(np.zeros(3), np.array([0.0, 1.0, 0.0]), 0.02, 0.15),
                       np.zeros(0, np.int64), {}, np.zeros(2), np.zeros((2, 2, 3)), 0.0, "test")
    bodies = RigidBodies.from_mesh(mesh)
    assert bodies.free_nodes.tolist() == [2, 3] and bodies.n_dof == 18
    np.testing.assert_allclose(bodies.tied_offset, [[-0.005, 0.0, 0.0], [0.005, 0.0, 0.0]])
    f = np.arange(12.0)
    f_z, k_z = bodies.reduce(f, sp.identity(12, format="csr"))
    np.testing.assert_allclose(f_z[bodies.bone_dof(0)][:3], f[0:3] + f[3:6])
    np.testing.assert_allclose(f_z[bodies.bone_dof(1)], 0.0)
    np.testing.assert_allclose(k_z.toarray()[bodies.bone_dof(1)], 0.0)


def test_block_reduction_matches_finite_differences_on_a_fixed_pattern() -> None:
    """``BlockReduction`` (the grip's reduction on a fixed CSR pattern) against central differences
    of the reduced residual at a finitely rotated state, and its pattern the same at two states."""
    rng = np.random.default_rng(11)
    bodies, nodes = two_bone_model(rng)
    pairs, k, rest = spring_network(10, rng)
    load = rng.normal(size=(10, 3))
    u = bodies.expand(random_increment(bodies, rng, 0.8, 5e-3), np.zeros((10, 3)))
    f, kk = spring_force_and_tangent(nodes + u, pairs, k, rest, load)
    reduction = bodies.block_reduction(kk.indptr, kk.indices)
    f_z, k_z = reduction.reduce(f, kk.data)
    fd = reduced_force_differences(bodies, u, lambda x: spring_force_and_tangent(x, pairs, k, rest, load)[0], nodes)
    assert np.abs(k_z.toarray() - fd).max() < 1e-6 * np.abs(fd).max()
    np.testing.assert_allclose(f_z, bodies.tangent_map().T @ f, rtol=1e-13, atol=1e-13)
    u2 = bodies.expand(random_increment(bodies, rng, 0.3, 1e-3), u)
    f2, kk2 = spring_force_and_tangent(nodes + u2, pairs, k, rest, load)
    assert np.array_equal(kk2.indices, kk.indices)
    k_z2 = reduction.reduce(f2, kk2.data)[1]
    assert np.array_equal(k_z2.indptr, k_z.indptr) and np.array_equal(k_z2.indices, k_z.indices)
    bone_rows = slice(3 * bodies.n_free, bodies.n_dof)
    assert k_z[bone_rows, bone_rows].nnz == (6 * bodies.n_bones) ** 2        # room for joint tangents


def test_block_reduction_rejects_a_pattern_without_full_node_blocks() -> None:
    bodies, _ = two_bone_model(np.random.default_rng(1))
    k = sp.identity(30, format="csr")
    with pytest.raises(ValueError, match="3 x 3 node blocks"):
        bodies.block_reduction(k.indptr, k.indices)
