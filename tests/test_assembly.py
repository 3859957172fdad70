"""Checks of the tetra10/triangle6 kernels and the total-Lagrangian assemblers.

Closed forms only: quadrature exactness on barycentric monomials, the patch test (a
homogeneous F gives f_int = consistent boundary tractions of P.N, zero at interior nodes),
finite differences of the residual (element and assembled), masses, the plane-stress
membrane in uniaxial stretch, and the Lame thick-walled sphere (no volumetric locking).
"""

from __future__ import annotations

from itertools import permutations
from math import factorial

import gmsh
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial.transform import Rotation

from solver.assembly import MembraneAssembler, SolidAssembler
from solver.elements import (TET10_EDGES, TRI6_EDGES, tet10_shape, tet10_shape_gradients,
                             tet_quadrature, tri6_shape, tri6_shape_gradients, tri_quadrature)
from solver.errors import ConvergenceError, InvalidModelError
from solver.materials import LinearElasticMembrane, MooneyRivlin, WrinklingMembrane

HAND = MooneyRivlin.from_parameters(1.9, 3.4, 3.2)
ARM = MooneyRivlin.from_parameters(1.5, 3.3, 3.6)
SKIN = LinearElasticMembrane.from_parameters(1.5, 0.46, 1.5)
WRINKLING_SKIN = WrinklingMembrane.from_parameters(1.5, 0.46, 1.5)

# Faces of a VTK tetra10 as triangle6 (vertices, then the edge nodes (0,1) (1,2) (2,0)).
TET10_FACES = np.array([[0, 1, 2, 4, 5, 6], [0, 1, 3, 4, 8, 7],
                        [1, 2, 3, 5, 9, 8], [0, 2, 3, 6, 9, 7]])


# ---------------------------------------------------------------- meshes

def add_edge_nodes(vertices: np.ndarray, cells: np.ndarray, edges: tuple) -> tuple:
    """Quadratic mesh from a linear one: one node at the midpoint of each unique edge."""
    pairs = np.sort(cells[:, np.array(edges)], axis=2).reshape(-1, 2)
    unique, inverse = np.unique(pairs, axis=0, return_inverse=True)
    nodes = np.vstack([vertices, 0.5 * (vertices[unique[:, 0]] + vertices[unique[:, 1]])])
    return nodes, np.hstack([cells, len(vertices) + inverse.reshape(len(cells), -1)])


def cube_tet10(n: int, size: float = 1.0, jitter: float = 0.0) -> tuple:
    """Cube [0, size]^3: n^3 hexes, 6 Kuhn tetrahedra each, straight-edged tetra10.

    ``jitter`` moves interior vertices by up to that fraction of the spacing (edge nodes
    stay at edge midpoints, so the elements stay affine).
    """
    g = np.linspace(0.0, size, n + 1)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    tets = []
    for order in permutations(range(3)):
        corner = [np.zeros(3, dtype=int)]
        for axis in order:
            corner.append(corner[-1] + np.eye(3, dtype=int)[axis])
        tets.append(np.stack([idx[o[0]:o[0] + n, o[1]:o[1] + n, o[2]:o[2] + n].ravel()
                              for o in corner], axis=1))
    tets = np.concatenate(tets)
    if jitter:
        inner = np.all((x > 1e-9 * size) & (x < size * (1 - 1e-9)), axis=1)
        x[inner] += jitter * size / n * np.random.default_rng(0).uniform(-1, 1, (inner.sum(), 3))
    e = x[tets[:, 1:]] - x[tets[:, :1]]
    flip = np.linalg.det(e) < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    return add_edge_nodes(x, tets, TET10_EDGES)


def sheet_tri6(nx: int, ny: int, lx: float, ly: float, jitter: float = 0.0) -> tuple:
    """Flat rectangle [0, lx] x [0, ly] in z = 0 of straight-edged triangle6."""
    gx, gy = np.linspace(0, lx, nx + 1), np.linspace(0, ly, ny + 1)
    x = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
    idx = np.arange(len(x)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    if jitter:
        inner = (x[:, 0] > 1e-9) & (x[:, 0] < lx - 1e-9) & (x[:, 1] > 1e-9) & (x[:, 1] < ly - 1e-9)
        x[inner] += jitter * min(lx / nx, ly / ny) * np.random.default_rng(1).uniform(
            -1, 1, (inner.sum(), 2))
    return add_edge_nodes(np.hstack([x, np.zeros((len(x), 1))]), tris, TRI6_EDGES)


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Triangle6 faces (f, 6) that belong to one tetrahedron only."""
    faces = tets[:, TET10_FACES].reshape(-1, 6)
    _, inverse, counts = np.unique(np.sort(faces[:, :3], axis=1), axis=0,
                                   return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def face_load(nodes: np.ndarray, faces: np.ndarray, traction) -> np.ndarray:
    """Consistent nodal forces (3n,) of sum_faces int N_a t(X, n) dA, 6-point rule.

    ``traction(x (q, f, 3), n (q, f, 3) unit normal as ordered) -> (q, f, 3)``.
    """
    xi, w = tri_quadrature(4)
    shape, grads = tri6_shape(xi), tri6_shape_gradients(xi)
    x = nodes[faces]
    tangents = np.einsum("fai,qaj->qfij", x, grads)
    normal = np.cross(tangents[..., 0], tangents[..., 1])
    area = np.linalg.norm(normal, axis=-1)
    t = traction(np.einsum("qa,fai->qfi", shape, x), normal / area[..., None])
    fe = np.einsum("q,qa,qf,qfi->fai", w, shape, area, t)
    f = np.zeros(nodes.size)
    np.add.at(f, (3 * faces[:, :, None] + np.arange(3)).ravel(), fe.ravel())
    return f


# ---------------------------------------------------------------- elements

def barycentric_integral(powers: tuple) -> float:
    """int over the reference simplex (volume 1/d!) of prod l_i^p_i = prod p_i! / (sum p + d)!."""
    d = len(powers) - 1
    return (np.prod([factorial(p) for p in powers]) / factorial(sum(powers) + d))


@pytest.mark.parametrize("degree", [2, 5])
def test_tet_quadrature_is_exact_to_its_degree(degree: int) -> None:
    xi, w = tet_quadrature(degree)
    lam = np.column_stack([1 - xi.sum(1), xi])
    for powers in [(degree, 0, 0, 0), (1, 1, 0, 0), (0, 1, 1, 0), (2, 1, 1, 0),
                   (2, 2, 1, 0), (3, 1, 1, 0), (1, 1, 1, 1), (4, 1, 0, 0), (1, 1, 1, 2)]:
        if sum(powers) <= degree:
            assert np.sum(w * np.prod(lam ** np.array(powers), axis=1)) == pytest.approx(
                barycentric_integral(powers), rel=1e-12)
    assert np.all(w > 0) and np.all(lam > 0)


@pytest.mark.parametrize("degree", [2, 4])
def test_tri_quadrature_is_exact_to_its_degree(degree: int) -> None:
    xi, w = tri_quadrature(degree)
    lam = np.column_stack([1 - xi.sum(1), xi])
    for powers in [(degree, 0, 0), (1, 1, 0), (2, 1, 1), (2, 2, 0), (3, 1, 0), (1, 1, 0)]:
        if sum(powers) <= degree:
            assert np.sum(w * np.prod(lam ** np.array(powers), axis=1)) == pytest.approx(
                barycentric_integral(powers), rel=1e-12)


@pytest.mark.parametrize("kind", ["tet10", "tri6"])
def test_shape_functions_interpolate_nodes_and_gradients_match(kind: str) -> None:
    """N_a(X_b) = delta_ab at the VTK node positions; dN/dxi equals central differences."""
    if kind == "tet10":
        vertices, edges, shape, grads = (np.vstack([np.zeros(3), np.eye(3)]), TET10_EDGES,
                                         tet10_shape, tet10_shape_gradients)
    else:
        vertices, edges, shape, grads = (np.vstack([np.zeros(2), np.eye(2)]), TRI6_EDGES,
                                         tri6_shape, tri6_shape_gradients)
    points = np.vstack([vertices, [0.5 * (vertices[i] + vertices[j]) for i, j in edges]])
    np.testing.assert_allclose(shape(points), np.eye(len(points)), atol=1e-14)
    xi = np.random.default_rng(2).uniform(0, 0.3, (5, vertices.shape[1]))
    h = 1e-6
    num = np.stack([(shape(xi + h * e) - shape(xi - h * e)) / (2 * h)
                    for e in np.eye(vertices.shape[1])], axis=-1)
    np.testing.assert_allclose(grads(xi), num, atol=1e-8)
    np.testing.assert_allclose(shape(xi).sum(1), 1.0, atol=1e-14)


# ---------------------------------------------------------------- solid

def random_f(rng: np.random.Generator, scale: float = 0.25) -> np.ndarray:
    f = np.eye(3) + scale * rng.standard_normal((3, 3))
    assert np.linalg.det(f) > 0.3
    return f


def test_patch_test_homogeneous_deformation() -> None:
    """u = (F - 1) X on a distorted cube mesh: f_int equals int N_a P.N dA on the boundary,
    which is zero at interior nodes. P = F S(F^T F), S from the closed form."""
    nodes, tets = cube_tet10(3, jitter=0.25)
    region = np.arange(len(tets)) % 2
    mats = [HAND, HAND]
    f = random_f(np.random.default_rng(7))
    p = f @ HAND.pk2(f.T @ f)
    solid = SolidAssembler(nodes, tets, mats, region)
    f_int = solid.internal_force(nodes @ (f - np.eye(3)).T)
    faces = boundary_faces(tets)
    centroid = nodes[faces[:, :3]].mean(1)
    outward = np.sign(np.einsum("fi,fi->f", np.cross(
        nodes[faces[:, 1]] - nodes[faces[:, 0]], nodes[faces[:, 2]] - nodes[faces[:, 0]]),
        centroid - 0.5))
    faces[outward < 0] = faces[outward < 0][:, [0, 2, 1, 5, 4, 3]]
    traction = face_load(nodes, faces, lambda x, n: np.einsum("ij,qfj->qfi", p, n))
    scale = np.abs(p).max() / 9
    interior = np.ones(len(nodes), bool)
    interior[np.unique(faces)] = False
    assert interior.sum() > 20
    assert np.abs(f_int.reshape(-1, 3)[interior]).max() < 1e-10 * scale
    np.testing.assert_allclose(f_int, traction, atol=1e-10 * scale)


def fd_tangent_error(residual, tangent: sp.spmatrix, u: np.ndarray, seed: int) -> float:
    """max over 3 random directions d of |(r(u + h d) - r(u - h d))/2h - K d| / |K d|."""
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(3):
        d = rng.standard_normal(u.size) * np.abs(u).max()
        h = 1e-6
        num = (residual(u.ravel() + h * d) - residual(u.ravel() - h * d)) / (2 * h)
        errors.append(np.linalg.norm(num - tangent @ d) / np.linalg.norm(tangent @ d))
    return max(errors)


@pytest.mark.parametrize("mean_dilatation", [True, False])
def test_element_tangent_matches_finite_differences(mean_dilatation: bool) -> None:
    """One curved tetra10 (edge nodes moved off the midpoints), random finite deformation."""
    nodes, tets = cube_tet10(1)
    tets = tets[:1]
    rng = np.random.default_rng(4)
    nodes = nodes.copy()
    nodes[tets[0, 4:]] += 0.03 * rng.standard_normal((6, 3))
    solid = SolidAssembler(nodes, tets, [HAND], np.zeros(1, int), mean_dilatation=mean_dilatation)
    u = nodes @ (random_f(rng) - np.eye(3)).T + 0.02 * rng.standard_normal(nodes.shape)
    assert solid.min_jacobian(u) > 0
    _, k = solid.residual_and_tangent(u)
    assert fd_tangent_error(solid.internal_force, k, u, 1) < 1e-6


@pytest.mark.parametrize("mean_dilatation", [True, False])
def test_assembled_tangent_two_tissues(mean_dilatation: bool) -> None:
    """Assembled tangent vs finite differences; symmetric; region stiffnesses sum to it;
    f_int is the gradient of the energy."""
    nodes, tets = cube_tet10(2, jitter=0.2)
    region = (nodes[tets[:, :4]].mean(1)[:, 0] > 0.5).astype(int)
    solid = SolidAssembler(nodes, tets, [HAND, ARM], region, mean_dilatation=mean_dilatation)
    rng = np.random.default_rng(9)
    u = nodes @ (random_f(rng) - np.eye(3)).T + 0.02 * rng.standard_normal(nodes.shape)
    f_int, k = solid.residual_and_tangent(u)
    assert f_int.shape == (nodes.size,) and k.shape == (nodes.size, nodes.size)
    assert fd_tangent_error(solid.internal_force, k, u, 2) < 1e-6
    assert abs(k - k.T).max() == 0.0
    np.testing.assert_allclose(solid.internal_force(u), f_int, rtol=1e-12, atol=1e-12)
    k_sum = solid.stiffness_of_region(u, 0) + solid.stiffness_of_region(u, 1)
    assert abs(k_sum - k).max() < 1e-12 * abs(k).max()
    assert abs(solid.stiffness_of_region(u, 0)).max() > 0.1 * abs(k).max()
    d = rng.standard_normal(u.size) * 1e-3
    h = 1e-4
    de = (solid.energy(u.ravel() + h * d) - solid.energy(u.ravel() - h * d)) / (2 * h)
    assert de == pytest.approx(f_int @ d, rel=1e-7)


def test_rigid_motion_gives_zero_force_and_energy() -> None:
    nodes, tets = cube_tet10(2, jitter=0.2)
    solid = SolidAssembler(nodes, tets, [HAND], np.zeros(len(tets), int))
    rot = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    u = nodes @ rot.T - nodes + np.array([0.1, 0.2, -0.3])
    f_int, k = solid.residual_and_tangent(u)
    assert np.abs(f_int).max() < 1e-9 * HAND.mu0_pa
    assert abs(solid.energy(u)) < 1e-9 * HAND.mu0_pa
    assert solid.min_jacobian(u) == pytest.approx(1.0, rel=1e-12)
    assert np.abs(solid.log_strain(u)).max() < 1e-12
    assert np.linalg.norm(k @ u.ravel()) > 0          # geometric stiffness is not zero
    # The tangent at a rotated stress-free state has the 6 rigid modes as null space.
    modes = [np.tile(e, len(nodes)) for e in np.eye(3)]
    x = nodes + u
    modes += [np.cross(e, x).ravel() for e in np.eye(3)]
    assert max(np.linalg.norm(k @ m) for m in modes) < 1e-9 * abs(k).max() * np.sqrt(nodes.size)


def test_log_strain_min_jacobian_and_inversion() -> None:
    """Homogeneous stretch diag(1.5, 0.8, 1): peak |ln lambda| = ln 1.5, min det F = 1.2."""
    nodes, tets = cube_tet10(2)
    solid = SolidAssembler(nodes, tets, [HAND, ARM], np.arange(len(tets)) % 2)
    u = nodes @ (np.diag([1.5, 0.8, 1.0]) - np.eye(3)).T
    np.testing.assert_allclose(solid.log_strain(u), np.log(1.5), rtol=1e-12)
    assert solid.min_jacobian(u) == pytest.approx(1.2, rel=1e-12)
    u = nodes @ (np.diag([1.0, 0.8, 0.5]) - np.eye(3)).T
    np.testing.assert_allclose(solid.log_strain(u), -np.log(0.5), rtol=1e-12)
    inverted = nodes @ (np.diag([-0.5, 1.0, 1.0]) - np.eye(3)).T
    assert solid.min_jacobian(inverted) == pytest.approx(-0.5)
    assert solid.energy(inverted) == float("inf")
    with pytest.raises(ConvergenceError):
        solid.residual_and_tangent(inverted)
    with pytest.raises(ConvergenceError):
        solid.internal_force(inverted)


def test_invalid_meshes_are_rejected() -> None:
    nodes, tets = cube_tet10(1)
    with pytest.raises(InvalidModelError):
        SolidAssembler(nodes, tets[:, [0, 2, 1, 3, 6, 5, 4, 7, 9, 8]], [HAND],
                       np.zeros(len(tets), int))
    with pytest.raises(InvalidModelError):
        SolidAssembler(nodes, tets, [HAND], np.ones(len(tets), int))


def test_solid_mass_matrix() -> None:
    """Total mass rho V in each of x, y, z, per region; also with a curved (quadratic) edge."""
    nodes, tets = cube_tet10(2, size=0.1, jitter=0.2)
    region = np.arange(len(tets)) % 2
    solid = SolidAssembler(nodes, tets, [HAND, ARM], region)
    x = nodes[tets[:, :4]]
    vol = np.abs(np.linalg.det(x[:, 1:] - x[:, :1])) / 6
    mass = solid.mass_matrix([1200.0, 1100.0])
    expected = 1200.0 * vol[region == 0].sum() + 1100.0 * vol[region == 1].sum()
    for c in range(3):
        e = np.zeros((len(nodes), 3))
        e[:, c] = 1
        assert e.ravel() @ mass @ e.ravel() == pytest.approx(expected, rel=1e-12)
    assert abs(mass - mass.T).max() == 0.0
    # The quadratic field x^2, which the affine tetra10 carry exactly: e.M.e = int rho x^4 dV =
    # rho L^7 / 5 over the cube, a degree-4 integrand that needs a rule of degree >= 4.
    e = np.zeros((len(nodes), 3))
    e[:, 0] = nodes[:, 0] ** 2
    one = solid.mass_matrix([1000.0, 1000.0])
    assert e.ravel() @ one @ e.ravel() == pytest.approx(1000.0 * 0.1 ** 7 / 5, rel=1e-12)


# ---------------------------------------------------------------- membrane

def test_membrane_uniaxial_stretch() -> None:
    """Sheet 2 x 1 m stretched lambda along x, free laterally: mu^2 = 1 - nu (lambda^2 - 1)
    (E22 = -nu E11), S11 = E_Y E11, force per reference width t lambda S11 at the end x = 2;
    interior nodes carry no force."""
    nodes, tris = sheet_tri6(4, 3, 2.0, 1.0, jitter=0.2)
    skin = MembraneAssembler(nodes, tris, SKIN)
    for lam in (1.3, 0.9):
        mu = np.sqrt(1 - SKIN.nu * (lam ** 2 - 1))
        u = nodes * np.array([lam - 1, mu - 1, 0.0])
        f = skin.internal_force(u).reshape(-1, 3)
        e11 = 0.5 * (lam ** 2 - 1)
        end = np.isclose(nodes[:, 0], 2.0)
        assert f[end, 0].sum() == pytest.approx(SKIN.thickness_m * lam * SKIN.e_pa * e11, rel=1e-12)
        assert np.abs(f[end, 1:]).max() < 1e-9 * SKIN.e_pa * SKIN.thickness_m
        edge = (np.isclose(nodes[:, 0], 0.0) | end | np.isclose(nodes[:, 1], 0.0)
                | np.isclose(nodes[:, 1], 1.0))
        assert np.abs(f[~edge]).max() < 1e-9 * SKIN.e_pa * SKIN.thickness_m
        assert skin.energy(u) == pytest.approx(
            SKIN.thickness_m * 2.0 * 0.5 * SKIN.e_pa * e11 ** 2, rel=1e-12)


def curved_sheet() -> tuple:
    """A quarter cylinder of radius 0.05 m, edge nodes placed on the cylinder."""
    nodes, tris = sheet_tri6(4, 3, np.pi / 2, 0.08, jitter=0.2)
    theta, y = nodes[:, 0], nodes[:, 1]
    return np.column_stack([0.05 * np.cos(theta), y, 0.05 * np.sin(theta)]), tris


def test_membrane_rigid_motion_and_tangent() -> None:
    nodes, tris = curved_sheet()
    skin = MembraneAssembler(nodes, tris, SKIN)
    rot = Rotation.from_rotvec([0.3, 0.8, -0.5]).as_matrix()
    u = nodes @ rot.T - nodes + np.array([1.0, 2.0, 3.0])
    assert np.abs(skin.internal_force(u)).max() < 1e-9 * SKIN.e_pa * SKIN.thickness_m * 1e-3
    assert abs(skin.energy(u)) < 1e-12
    rng = np.random.default_rng(8)
    u = 0.005 * rng.standard_normal(nodes.shape) + nodes @ (random_f(rng, 0.1) - np.eye(3)).T
    f, k = skin.residual_and_tangent(u)
    assert fd_tangent_error(skin.internal_force, k, u, 3) < 1e-6
    np.testing.assert_allclose(skin.internal_force(u), f, rtol=1e-12, atol=1e-12)
    assert abs(skin.stiffness(u) - k).max() == 0.0 and abs(k - k.T).max() == 0.0
    d = rng.standard_normal(u.size) * 1e-3
    h = 1e-4
    de = (skin.energy(u.ravel() + h * d) - skin.energy(u.ravel() - h * d)) / (2 * h)
    assert de == pytest.approx(f @ d, rel=1e-7)


def test_membrane_mass() -> None:
    """rho t A per direction; the quarter cylinder's area is (pi/2) R L to the O(h^4) of the
    quadratic geometry. On a flat 2 x 1 m sheet the quadratic field x^2 gives e.M.e =
    rho t int x^4 dA = rho t 2^5 / 5, a degree-4 integrand that needs a rule of degree >= 4."""
    nodes, tris = curved_sheet()
    mass = MembraneAssembler(nodes, tris, SKIN).mass_matrix(1100.0)
    e = np.zeros((len(nodes), 3))
    e[:, 1] = 1
    area = np.pi / 2 * 0.05 * 0.08
    assert e.ravel() @ mass @ e.ravel() == pytest.approx(1100.0 * SKIN.thickness_m * area,
                                                         rel=2e-4)
    nodes, tris = sheet_tri6(4, 3, 2.0, 1.0, jitter=0.2)
    e = np.zeros((len(nodes), 3))
    e[:, 2] = nodes[:, 0] ** 2
    flat = MembraneAssembler(nodes, tris, SKIN).mass_matrix(1100.0)
    assert e.ravel() @ flat @ e.ravel() == pytest.approx(1100.0 * SKIN.thickness_m * 2.0 ** 5 / 5, rel=1e-12)


# ---------------------------------------------------------------- locking (Lame sphere)

SPHERE_A, SPHERE_B, PRESSURE = 0.01, 0.02, 100.0


def sphere_octant_tet10(h: float) -> tuple:
    """gmsh octant of the hollow sphere a <= r <= b, order-2 tets (curved boundary nodes)."""
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("octant")
        occ = gmsh.model.occ
        shell, _ = occ.cut([(3, occ.addSphere(0, 0, 0, SPHERE_B))],
                           [(3, occ.addSphere(0, 0, 0, SPHERE_A))])
        occ.intersect(shell, [(3, occ.addBox(0, 0, 0, SPHERE_B, SPHERE_B, SPHERE_B))])
        occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, element_nodes = gmsh.model.mesh.getElementsByType(11)
    finally:
        gmsh.finalize()
    index = np.zeros(int(tags.max()) + 1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    # gmsh's tetra10 lists edge (2,3) before (1,3); VTK the other way round.
    tets = index[element_nodes.astype(np.int64)].reshape(-1, 10)[:, [0, 1, 2, 3, 4, 5, 6, 7, 9, 8]]
    return coords.reshape(-1, 3), tets


def tet4_linear_stiffness(nodes: np.ndarray, tets4: np.ndarray, mu: float, k: float
                          ) -> sp.csr_matrix:
    """Small-strain linear-elastic stiffness of linear tetrahedra (the locking reference)."""
    x = nodes[tets4]
    jac = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=-1)
    vol = np.linalg.det(jac) / 6
    grads = np.einsum("aj,mji->mai", np.vstack([-np.ones(3), np.eye(3)]), np.linalg.inv(jac))
    eye = np.eye(3)
    lam = k - 2 * mu / 3
    d = (lam * np.einsum("ij,kl->ijkl", eye, eye)
         + mu * (np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye)))
    ke = np.einsum("maj,ijkl,mbl,m->maibk", grads, d, grads, vol).reshape(len(tets4), 12, 12)
    dofs = (3 * tets4[:, :, None] + np.arange(3)).reshape(-1, 12)
    return sp.csr_matrix((ke.ravel(), (np.repeat(dofs, 12, axis=1).ravel(),
                                       np.tile(dofs, (1, 12)).ravel())),
                         shape=(nodes.size, nodes.size))


def sphere_compliance_error(nodes: np.ndarray, tets: np.ndarray, mat: MooneyRivlin,
                            linear_tet4: bool, mean_dilatation: bool = True) -> float:
    """Relative error of the compliance f.u against Lame's closed form.

    Octant, symmetry planes u_n = 0, internal pressure p on r = a, r = b free.
    Lame: u(r) = p a^3 / (b^3 - a^3) (r / (3K) + b^3 / (4 mu r^2)), so the exact work of the
    pressure on the octant's inner surface is f.u = p u(a) (pi a^2 / 2).
    """
    r = np.linalg.norm(nodes, axis=1)
    faces = boundary_faces(tets)
    inner = faces[np.all(np.isclose(r[faces], SPHERE_A, rtol=1e-6), axis=1)]
    assert len(inner) > 0
    if linear_tet4:
        k = tet4_linear_stiffness(nodes, tets[:, :4], mat.mu0_pa, mat.k0_pa)
        x = nodes[inner[:, :3]]
        normal = 0.5 * np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
        normal *= np.sign(np.einsum("fi,fi->f", normal, x.mean(1)))[:, None]
        f = np.zeros(nodes.size)
        np.add.at(f, (3 * inner[:, :3, None] + np.arange(3)).ravel(),
                  np.repeat(PRESSURE * normal[:, None, :] / 3, 3, axis=1).ravel())
        used = np.unique(tets[:, :4])
    else:
        solid = SolidAssembler(nodes, tets, [mat], np.zeros(len(tets), int), mean_dilatation=mean_dilatation)
        _, k = solid.residual_and_tangent(np.zeros_like(nodes))
        f = face_load(nodes, inner, lambda x, n: PRESSURE * np.sign(
            np.einsum("qfi,qfi->qf", x, n))[..., None] * n)
        used = np.unique(tets)
    fixed = np.isclose(nodes, 0.0, atol=1e-9 * SPHERE_B)
    fixed[np.setdiff1d(np.arange(len(nodes)), used)] = True
    free = np.flatnonzero(~fixed.ravel())
    u = np.zeros(nodes.size)
    u[free] = spla.spsolve(k[free][:, free].tocsc(), f[free])
    u_a = PRESSURE * SPHERE_A ** 3 / (SPHERE_B ** 3 - SPHERE_A ** 3) * (
        SPHERE_A / (3 * mat.k0_pa) + SPHERE_B ** 3 / (4 * mat.mu0_pa * SPHERE_A ** 2))
    return f @ u / (PRESSURE * u_a * np.pi * SPHERE_A ** 2 / 2) - 1


def tissue_with_poisson(nu: float) -> MooneyRivlin:
    """Table 2 hand C10, C01 with D1 set for the initial Poisson ratio nu."""
    mu0 = 2 * (HAND.c10_pa + HAND.c01_pa)
    return MooneyRivlin(HAND.c10_pa, HAND.c01_pa, 2 / (2 * mu0 * (1 + nu) / (3 * (1 - 2 * nu))))


@pytest.mark.parametrize("mean_dilatation", [True, False])
@pytest.mark.parametrize("nu", [HAND.nu0, 0.499])
def test_no_volumetric_locking_lame_sphere(nu: float, mean_dilatation: bool) -> None:
    """tetra10, mean-dilatation or not, converges to Lame (< 1 % at h = a/4, error falling at
    least 2.5x from h = a/2); linear tetrahedra on the same meshes lock (compliance 30-70 % too small)."""
    mat = tissue_with_poisson(nu)
    assert mat.nu0 == pytest.approx(nu)
    coarse = sphere_octant_tet10(SPHERE_A / 2)
    fine = sphere_octant_tet10(SPHERE_A / 4)
    e_coarse = sphere_compliance_error(*coarse, mat, linear_tet4=False, mean_dilatation=mean_dilatation)
    e_fine = sphere_compliance_error(*fine, mat, linear_tet4=False, mean_dilatation=mean_dilatation)
    assert abs(e_fine) < 0.01
    assert abs(e_coarse) / abs(e_fine) > 2.5
    assert sphere_compliance_error(*fine, mat, linear_tet4=True) < -0.3


def bonded_layer_modulus(n: int, mean_dilatation: bool) -> float:
    """Apparent modulus (F / A) / (delta / t) over mu0 of a 1 x 1 x 0.5 block of Table 2 hand
    tissue (nu0 = 0.4916) bonded to two rigid plates, compressed by delta (small strain),
    on an n x n x n tetra10 mesh. Its sides are free, so the tissue must flow out sideways."""
    nodes, tets = cube_tet10(n)
    nodes = nodes * np.array([1.0, 1.0, 0.5])
    solid = SolidAssembler(nodes, tets, [HAND], np.zeros(len(tets), int), mean_dilatation=mean_dilatation)
    _, k = solid.residual_and_tangent(np.zeros_like(nodes))
    top, plates = np.isclose(nodes[:, 2], 0.5), np.isclose(nodes[:, 2], 0.0) | np.isclose(nodes[:, 2], 0.5)
    u = np.zeros(nodes.shape)
    u[top, 2] = -1e-3
    fixed = np.repeat(plates, 3)
    u = u.ravel()
    u[~fixed] = spla.spsolve(k[~fixed][:, ~fixed].tocsc(), -k[~fixed][:, fixed] @ u[fixed])
    return -(k @ u).reshape(-1, 3)[top, 2].sum() / (1e-3 / 0.5) / HAND.mu0_pa


def test_mean_dilatation_removes_the_volumetric_stiffening_of_a_confined_layer() -> None:
    """The plain displacement element is too stiff on a coarse mesh of a confined, nearly
    incompressible layer (like a finger pad between bone and handle) and converges from above;
    the mean-dilatation element converges from below to the same limit and is already close
    on the coarsest mesh (docs/elements.md: +15 % against -2.5 % at one element per half thickness)."""
    plain = [bonded_layer_modulus(n, False) for n in (2, 4, 8)]
    mixed = [bonded_layer_modulus(n, True) for n in (2, 4, 8)]
    assert plain[0] > plain[1] > plain[2] > mixed[2] > mixed[1] > mixed[0]
    assert plain[2] / mixed[2] - 1 < 0.03                   # one limit, bracketed within 3 %
    assert plain[0] / plain[2] - 1 > 3 * (1 - mixed[0] / mixed[2])


@pytest.mark.parametrize("mat", [HAND, MooneyRivlin.from_parameters(1.9, 3.4, 3.2, c20_kpa=5.0, c30_kpa=8.0)],
                         ids=["table2", "stiffening"])
def test_invariant_pull_back_equals_the_expanded_material_tensor(mat: MooneyRivlin) -> None:
    """The closed-form pull-back of the Mooney-Rivlin terms (``invariant_tangents``) against the
    generic pull-back of the expanded CC (``tangents``) at a finite deformation, and the data
    form of the tangent on the fixed pattern at two states."""
    nodes, tets = cube_tet10(2, jitter=0.2)
    solid = SolidAssembler(nodes, tets, [mat], np.zeros(len(tets), int))
    rng = np.random.default_rng(12)
    u = nodes @ (random_f(rng) - np.eye(3)).T + 0.02 * rng.standard_normal(nodes.shape)
    f = solid.kernel.deformation_gradient(u)
    c = np.einsum("...ji,...jk->...ik", f, f)
    s, cc = mat.pk2_and_tangent(c)
    s_terms, terms = mat.pk2_and_tangent_terms(c)
    np.testing.assert_array_equal(s, s_terms)
    expanded = solid.kernel.tangents(f, s, cc)
    closed = solid.kernel.invariant_tangents(f, s, terms)
    assert np.abs(closed - expanded).max() < 1e-11 * np.abs(expanded).max()
    force, data = solid.residual_and_tangent_data(u)
    _, k = solid.residual_and_tangent(u)
    np.testing.assert_array_equal(k.data, data)
    assert np.array_equal(k.indices, solid.pattern.indices) and np.array_equal(k.indptr, solid.pattern.indptr)
    _, data0 = solid.residual_and_tangent_data(np.zeros_like(u))
    assert data0.shape == data.shape and np.abs(data0 - data).max() > 1e-3 * np.abs(data).max()


def test_wrinkling_skin_tangent_in_mixed_states() -> None:
    """The tension-field skin (solver.materials.WrinklingMembrane) on the curved sheet squeezed
    along its arc and stretched across it, so taut, wrinkled and slack points all occur: the
    assembled tangent matches finite differences of the force and the force the energy."""
    nodes, tris = curved_sheet()
    skin = MembraneAssembler(nodes, tris, WRINKLING_SKIN)
    rng = np.random.default_rng(11)
    squeeze = np.diag([0.8, 1.15, 0.8])
    u = nodes @ squeeze.T - nodes + 0.002 * rng.standard_normal(nodes.shape)
    f = skin.kernel.deformation_gradient(u)
    taut, wrinkled = WRINKLING_SKIN.states(np.einsum("...ki,...kj->...ij", f, f))
    assert taut.any() and wrinkled.any() and (~taut & ~wrinkled).any()
    f, k = skin.residual_and_tangent(u)
    assert fd_tangent_error(skin.internal_force, k, u, 3) < 1e-6
    d = rng.standard_normal(u.size) * 1e-3
    h = 1e-5
    de = (skin.energy(u.ravel() + h * d) - skin.energy(u.ravel() - h * d)) / (2 * h)
    assert de == pytest.approx(f @ d, rel=1e-6)
