"""Tests of solver/contact.py against closed forms (MODEL.md 7: Hertz-type contact).

Meshes are built here: flat triangle6 sheets on rectilinear grids, and a small tetra10 block
with a compact linear-elastic assembly of its own for the Hertz line-contact check.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import quad

from solver.contact import CylinderContact, SelfContact
from solver.errors import ConvergenceError, InvalidModelError
from solver.handarm import HandleGeometry

R = 0.02          # handle radius (m), MODEL.md 1
AXIS_Y = np.array([0.0, 1.0, 0.0])


def refined(xs: np.ndarray) -> np.ndarray:
    """Grid lines plus the cell midpoints (where the quadratic mid-edge nodes sit)."""
    return np.sort(np.concatenate([xs, 0.5 * (xs[1:] + xs[:-1])]))


def sheet(xs: np.ndarray, ys: np.ndarray, z: float = 0.0,
          down: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Flat triangle6 sheet on the grid xs x ys at height z; normals +z (or -z if ``down``)."""
    xr, yr = refined(xs), refined(ys)
    gx, gy = np.meshgrid(xr, yr, indexing="ij")
    nodes = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
    ny = len(yr)
    i, j = (a.ravel() for a in np.meshgrid(2 * np.arange(len(xs) - 1),
                                           2 * np.arange(len(ys) - 1), indexing="ij"))

    def idx(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return a * ny + b

    a, b, c, d = idx(i, j), idx(i + 2, j), idx(i + 2, j + 2), idx(i, j + 2)
    t1 = np.column_stack([a, b, c, idx(i + 1, j), idx(i + 2, j + 1), idx(i + 1, j + 1)])
    t2 = np.column_stack([a, c, d, idx(i + 1, j + 1), idx(i + 1, j + 2), idx(i, j + 1)])
    faces = np.vstack([t1, t2])
    if down:
        faces = faces[:, [0, 2, 1, 5, 4, 3]]
    return nodes, faces


def handle_above(depth: float, length: float = 0.1, y0: float = 0.0) -> HandleGeometry:
    """Handle along y whose lowest line is ``depth`` below the plane z = 0."""
    return HandleGeometry(centre_m=np.array([0.0, y0, R - depth]), axis=AXIS_Y,
                          radius_m=R, length_m=length)


# ----------------------------------------------------------------------------------- kernel
def overlap_sheet(n_cells: int, length: float, d: float = 1e-3,
                  eps: float = 3e8) -> tuple[CylinderContact, object, float]:
    """Flat sheet z = 0 under the cylinder sunk by d, grid lines on x = +-xc (the edge of the
    overlap, ``n_cells`` cells across it) and y = +-L/2 (the handle's ends), so every face lies
    wholly in or wholly out of the overlap; groups x < 0 and x > 0. Returns the contact, its
    pure-penalty evaluation at u = 0 and xc."""
    xc = np.sqrt(R**2 - (R - d)**2)
    xs = np.unique(np.concatenate([np.linspace(-xc, xc, n_cells + 1), np.linspace(-0.012, -xc, 6),
                                   np.linspace(xc, 0.012, 6)]))
    ys = np.unique(np.concatenate([np.linspace(-length / 2, length / 2, 13), [-0.02, 0.02]]))
    nodes, faces = sheet(xs, ys)
    groups = (nodes[faces[:, 0], 0] > 0).astype(int)
    c = CylinderContact(nodes, faces, groups, 2, handle_above(d, length), eps, 0.0)
    return c, c.evaluate(np.zeros_like(nodes)), xc


def test_kernel_integrates_penalty_overlap_exactly() -> None:
    """Pure penalty on ``overlap_sheet``: the pointwise overlap is -g = R - sqrt(x^2 + h^2),
    h = R - d, and each face presses with p_s = -eps g_s, its mean (Eq. (C1)).

    Closed forms over the overlap |x| < xc = sqrt(R^2 - h^2), |y| < L/2:
    N = sum p_s A_s = eps L (R xc - h^2 asinh(xc/h)) exactly (no face straddles the edge),
    area = 2 xc L; the vertical resultant of the face-constant pressures tends to
    F_z = -2 eps L h (R asinh(xc/h) - xc) at second order in the face size (the face means
    differ from the point values by O(h^2)). The deepest face's mean lies between the overlap
    at its far edge and eps d.
    """
    d, length, eps = 1e-3, 0.03, 3e8
    h = R - d
    c, res, xc = overlap_sheet(24, length)
    n_exact = eps * length * (R * xc - h**2 * np.arcsinh(xc / h))
    fz_exact = -2 * eps * length * h * (R * np.arcsinh(xc / h) - xc)
    assert res.group_normal_force_n.sum() == pytest.approx(n_exact, rel=1e-9)
    assert res.group_normal_force_n == pytest.approx([n_exact / 2, n_exact / 2], rel=1e-9)
    errors = [abs(r.force[2::3].sum() / fz_exact - 1) for r in (res, overlap_sheet(48, length)[1])]
    assert errors[0] < 1e-3 and errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    assert abs(res.force[0::3].sum()) < 1e-9 * abs(fz_exact)
    assert res.group_area_m2.sum() == pytest.approx(2 * xc * length, rel=1e-12)
    dx = 2 * xc / 24
    assert eps * (d - dx**2 / (2 * h)) < res.group_max_pressure_pa.max() <= eps * d
    assert res.group_max_pressure_pa.max() == res.face_pressure_pa.max()
    x = res.qp_points_m
    assert np.allclose(res.gap_m, np.hypot(x[..., 0], x[..., 2] - h) - R, atol=1e-15)
    # the unrolled map (area-weighted mean per cell): its integral over the handle is N up to
    # the skin/handle area ratio (h/R at the bottom line) and the cell size; max = peak
    th, y, pk = c.pressure_map(res, 90, 30)
    cell = R * (2 * np.pi / 90) * (length / 30)
    assert 1e3 * pk.sum() * cell == pytest.approx(n_exact, rel=0.06)
    assert th[np.argmax(pk.max(axis=0))] == pytest.approx(-90.0, abs=2.0)  # below the axis: -z
    assert y[0] == pytest.approx(-0.5e3 * length * (1 - 1 / 30))
    _, _, pmax = c.pressure_map(res, 90, 30, statistic="max")
    assert 1e3 * pmax.max() == pytest.approx(res.face_pressure_pa.max(), rel=1e-9)


def test_group_force_is_the_resultant_of_the_tractions() -> None:
    """``overlap_sheet``: each half carries F_z / 2 and, the pressure leaning outwards, F_x
    tends to +-eps L d^2 / 2 (the integral of eps (R - r) x / r over 0 < x < xc) at second
    order in the face size, so |F| of a half is less than its scalar sum of p dA; the groups'
    resultants sum to the nodal forces."""
    d, length, eps = 1e-3, 0.03, 3e8
    c, res, _ = overlap_sheet(24, length)
    F = c.group_force(res)
    fx = eps * length * d**2 / 2
    errors = [np.abs(c_.group_force(r)[:, 0] / [-fx, fx] - 1).max()
              for c_, r, _ in ((c, res, 0), overlap_sheet(48, length))]
    assert errors[0] < 1e-2 and errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    np.testing.assert_allclose(F[:, 2], res.force[2::3].sum() / 2, rtol=1e-9)
    assert np.all(np.linalg.norm(F, axis=1) < res.group_normal_force_n)
    np.testing.assert_allclose(F.sum(axis=0), res.force.reshape(-1, 3).sum(axis=0), rtol=1e-12,
                               atol=1e-12 * abs(F).max())


def test_pressure_map_cells_finer_than_faces() -> None:
    """Coarse faces (columns of 0.8 xc = 5 mm, xc the overlap's half-width) under a fine map
    (5 deg x 0.2 mm cells): the map reads the face-constant pressure of the face under each cell.
    The two faces of the central column press alike (mirror images in x), the highest; cells
    within that column read exactly it, cells beyond the faces that reach the overlap read 0.
    A skin point at x lies under the handle at theta = atan(x / h) - 90 deg."""
    d, eps = 1e-3, 3e8
    h = R - d
    xc = np.sqrt(R**2 - h**2)
    nodes, faces = sheet(np.linspace(-2 * xc, 2 * xc, 6), np.linspace(-0.01, 0.01, 5))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(d), eps, 0.0)
    res = c.evaluate(np.zeros_like(nodes))
    th, y, pk = c.pressure_map(res, 72, 100)
    row = 1e3 * pk[np.argmin(np.abs(y))]
    half = 2.5                                                  # half a cell, degrees
    x_lo = h * np.tan(np.radians(np.abs(th + 90) - half))
    x_hi = h * np.tan(np.radians(np.abs(th + 90) + half))
    central = (np.abs(th + 90) < 90 - half) & (x_hi < 0.4 * xc)
    outside = (np.abs(th + 90) < 90 - half) & (x_lo > 1.2 * xc)
    assert central.sum() == 2 and outside.sum() >= 3
    np.testing.assert_allclose(row[central], res.face_pressure_pa.max(), rtol=1e-9)
    assert np.all(row[outside] == 0.0)
    assert 1e3 * pk.max() == pytest.approx(res.face_pressure_pa.max(), rel=1e-9)


def disc_mean_of_overlap(eps: float, h: float, r: float) -> float:
    """Mean of p = max(0, eps (R - sqrt(x^2 + h^2))) over the disc of radius r centred on x = 0
    (where p is largest), by chords: (1 / pi r^2) int 2 sqrt(r^2 - x^2) p dx; a disc wider than
    the overlap takes its zero-pressure part into the mean."""
    xc = np.sqrt(R**2 - h**2)
    val, _ = quad(lambda x: 2.0 * np.sqrt(r**2 - x**2) * eps * max(0.0, R - np.hypot(x, h)), -r, r,
                  points=[-xc, xc] if xc < r else None)
    return val / (np.pi * r**2)


@pytest.mark.parametrize("diameter", [2e-3, 6e-3, 10e-3, 16e-3])
def test_sensor_peak_is_the_disc_mean_of_the_closed_form_field(diameter: float) -> None:
    """Sheet on a graded grid (faces 0.5 to 1.6 mm) under the sunk handle (overlap half-width
    6.2 mm): the sensor peak is the mean of the exact field over the disc centred on the line
    x = 0 (closed form by chords), within 0.5 %: the field is constant per face and the disc is
    sampled about a quarter of its radius apart, so which samples fall inside its edge moves
    with the last bits of rounding. Measured on AMD EPYC: -0.05 / -0.17 / -0.32 / -0.32 % for
    the four diameters (2026-12-20), -0.05 / -0.17 / -0.28 / -0.31 % (2026-12-21), up to -0.36 %
    with a diameter 1e-9 larger or smaller; on the machine of session 10 the 10 mm disc was
    within the 0.3 % this test then asked. A second group far off the handle reads 0."""
    d, eps = 1e-3, 3e8
    h = R - d
    xs = np.concatenate([-np.geomspace(0.012, 5e-4, 13), [0.0], np.linspace(1e-3, 0.024, 24)])
    nodes, faces = sheet(xs, np.linspace(-0.012, 0.012, 25))
    groups = (nodes[faces[:, :3], 0].mean(axis=1) > 0.015).astype(int)
    c = CylinderContact(nodes, faces, groups, 2, handle_above(d), eps, 0.0)
    peak = c.sensor_peak_pressure(c.evaluate(np.zeros_like(nodes)), diameter)
    assert peak[0] == pytest.approx(disc_mean_of_overlap(eps, h, diameter / 2), rel=5e-3)
    assert peak[0] < eps * d and peak[1] == 0.0


def test_small_sensor_reads_the_point_peak_and_bad_diameters_are_refused() -> None:
    d, eps = 1e-3, 3e8
    nodes, faces = sheet(np.linspace(-0.012, 0.012, 25), np.linspace(-0.01, 0.01, 5))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(d), eps, 0.0)
    res = c.evaluate(np.zeros_like(nodes))
    assert c.sensor_peak_pressure(res, 0.2e-3)[0] == pytest.approx(res.face_pressure_pa.max(),
                                                                   rel=1e-9)
    far = c.evaluate(np.zeros_like(nodes), offset_m=2 * d)
    assert c.sensor_peak_pressure(far, 6e-3)[0] == 0.0
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(InvalidModelError, match="sensor diameter"):
            c.sensor_peak_pressure(res, bad)


def test_offset_and_uzawa_multiplier() -> None:
    """A positive offset withdraws the handle; Uzawa with the rigid sheet held in place
    accumulates lambda_k = k eps |g_s| (gap unchanged): the first change is the largest face
    pressure, eps times the deepest face's mean overlap (just under eps d)."""
    d, eps = 1e-3, 1e8
    nodes, faces = sheet(np.linspace(-0.01, 0.01, 11), np.linspace(-0.01, 0.01, 5))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(d), eps, 0.0)
    u = np.zeros_like(nodes)
    assert c.evaluate(u, offset_m=d).group_normal_force_n[0] == 0.0
    r0 = c.evaluate(u)
    assert c.augment(r0) == pytest.approx(-eps * r0.face_gap_m.min(), rel=1e-12)
    assert 0.98 * eps * d < c.multipliers.max() < eps * d
    r1 = c.evaluate(u)
    assert r1.group_normal_force_n[0] == pytest.approx(2 * r0.group_normal_force_n[0], rel=1e-12)
    c.reset_multipliers()
    assert c.evaluate(u).group_normal_force_n[0] == pytest.approx(r0.group_normal_force_n[0])


def test_nodal_pressure_reproduces_uniform_pressure() -> None:
    """Nearly flat handle (R = 100 m): p = eps d (1 + O(x^2/(2 R d))) at every node in contact."""
    d, eps = 1e-4, 1e8
    nodes, faces = sheet(np.linspace(-0.005, 0.005, 6), np.linspace(-0.005, 0.005, 6))
    big = HandleGeometry(np.array([0.0, 0.0, 100.0 - d]), AXIS_Y, 100.0, 0.1)
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, big, eps, 0.0)
    pn = c.nodal_pressure(c.evaluate(np.zeros_like(nodes)))
    assert np.allclose(pn, eps * d, rtol=2e-3)


def test_face_mean_of_a_linear_nodal_field_is_its_centroid_value() -> None:
    """``face_mean`` integrates the quadratic interpolant: on flat faces a linear nodal field
    averages to its value at the centroid, a constant to itself."""
    nodes, faces = sheet(np.linspace(-0.01, 0.01, 5), np.linspace(-0.01, 0.01, 4))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(1e-3), 3e8, 0.0)
    res = c.evaluate(np.zeros_like(nodes))
    field = 2.0 + 300.0 * nodes[:, 0] - 50.0 * nodes[:, 1]
    centroid = nodes[faces[:, :3]].mean(axis=1)
    np.testing.assert_allclose(c.face_mean(res, field), 2.0 + 300.0 * centroid[:, 0] - 50.0 * centroid[:, 1],
                               rtol=1e-12)
    np.testing.assert_allclose(c.face_mean(res, np.full(len(nodes), 7.0)), 7.0, rtol=1e-12)


def test_collapsed_iterate_raises() -> None:
    """A face squashed to zero area is not a contact state: ConvergenceError, no number."""
    nodes, faces = sheet(np.linspace(0, 0.01, 3), np.linspace(0, 0.01, 3))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(1e-3), 3e8, 0.5)
    squash = np.zeros_like(nodes)
    squash[:, 0] = -nodes[:, 0]
    with pytest.raises(ConvergenceError):
        c.evaluate(squash)


# ------------------------------------------------------------------------------ tangents
def wavy_state(seed: int) -> tuple[CylinderContact, np.ndarray]:
    """Sheet pressed 1 mm into the handle with a smooth random deformation, mu = 0.5."""
    rng = np.random.default_rng(seed)
    nodes, faces = sheet(np.linspace(-0.008, 0.008, 9), np.linspace(-0.006, 0.006, 5))
    groups = (nodes[faces[:, 0], 1] > 0).astype(int)
    c = CylinderContact(nodes, faces, groups, 2, handle_above(0.0), 3e8, 0.5, 3e7)
    x, y = nodes[:, 0], nodes[:, 1]
    u = np.zeros_like(nodes)
    u[:, 2] = (1e-3 + 2e-4 * np.sin(300 * x + 1.0) * np.cos(200 * y)
               + 1e-5 * rng.standard_normal(len(x)))
    u[:, 0] = 1e-4 * np.sin(250 * y)
    return c, u


def directional_fd(c: CylinderContact, u: np.ndarray, v: np.ndarray,
                   h: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of force and group normal force along v."""
    rp, rm = c.evaluate(u + h * v), c.evaluate(u - h * v)
    return ((rp.force - rm.force) / (2 * h),
            (rp.group_normal_force_n - rm.group_normal_force_n) / (2 * h))


@pytest.mark.parametrize("slide,state", [(0.0, "frictionless"), (2e-5, "stick"), (2e-2, "slip")])
def test_tangent_and_force_gradient_match_finite_differences(slide: float, state: str) -> None:
    """d force/du and d(group normal force)/du against central differences, in the three states
    (history committed at the pressed state, then the sheet slid along x and y)."""
    c, u0 = wavy_state(1)
    if state == "frictionless":
        c.mu = 0.0
    c.commit(c.evaluate(u0))
    c.augment(c.evaluate(u0))
    u = u0.copy()
    u[:, 0] += 0.1 * slide
    u[:, 1] += slide
    res = c.evaluate(u)
    act = res.active
    assert act.sum() > 50
    if state == "stick":
        assert res.stick.sum() > 0.9 * act.sum()
    if state == "slip":
        assert not res.stick.any()
        assert not np.allclose(res.tangent.toarray(), res.tangent.toarray().T, atol=1.0)
    rng = np.random.default_rng(7)
    for _ in range(3):
        v = rng.standard_normal(u.shape)
        df, dn = directional_fd(c, u, v)
        tv = res.tangent @ v.ravel()
        assert np.linalg.norm(tv - df) < 1e-6 * np.linalg.norm(df)
        assert np.allclose(res.group_normal_force_gradient @ v.ravel(), dn, rtol=1e-6)


# ------------------------------------------------------------------------------- friction
def test_friction_sticks_below_and_slides_at_mu_n() -> None:
    """Rigid flat block, the handle pressed d into it (``offset_m = -d``: no skin motion, no
    friction history), committed, then the block dragged along the handle axis by delta:
    points with mu p >= eps_t delta stick with traction eps_t delta, the rest slide at mu p, so
    the drag force is sum min(eps_t delta, mu p) dA < mu N; once all slide it equals mu N. Two
    committed half-steps give the same force as one step (friction history)."""
    mu, eps, eps_t, d = 0.5, 3e8, 3e7, 1e-3
    nodes, faces = sheet(np.linspace(-0.01, 0.01, 21), np.linspace(-0.01, 0.01, 11))
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle_above(0.0), eps, mu,
                        eps_t)
    r0 = c.evaluate(np.zeros_like(nodes), offset_m=-d)
    assert np.all(r0.tangential_traction_pa == 0.0)
    c.commit(r0)
    p = r0.pressure_pa
    normal_force = r0.group_normal_force_n[0]

    def drag(delta: float):
        u = np.zeros_like(nodes)
        u[:, 1] = delta
        res = c.evaluate(u, offset_m=-d)
        return res.force[1::3].sum(), res

    small = 0.6 * mu * p.max() / eps_t
    f_small, rs = drag(small)
    assert np.array_equal(rs.stick, r0.active & (mu * p >= eps_t * small))
    assert rs.stick.any() and (rs.active & ~rs.stick).any()
    assert 0.5 * mu * normal_force < -f_small < 0.99 * mu * normal_force
    assert -f_small == pytest.approx(np.sum(np.minimum(eps_t * small, mu * p) * r0.qp_area_m2),
                                     rel=1e-12)
    f_slip, rl = drag(2 * mu * p.max() / eps_t)
    assert not rl.stick.any() and rl.active.sum() == r0.active.sum()
    assert -f_slip == pytest.approx(mu * rl.group_normal_force_n[0], rel=1e-10)
    assert c.group_force(rl)[0, 1] == pytest.approx(f_slip, rel=1e-12)
    assert rl.group_normal_force_n[0] == pytest.approx(normal_force, rel=1e-12)
    c.commit(drag(0.5 * small)[1])
    f_two, _ = drag(small)
    assert f_two == pytest.approx(f_small, rel=1e-10)


# ------------------------------------------------------------------------------ harmonic
def test_harmonic_stiffness_and_base_motion_load() -> None:
    """K_c is symmetric PSD; base_motion_load = K_c T (rigid translation T); in a committed stick
    state it is -tangent T of a grip whose stick slope equals its normal penalty, up to the
    prestress terms (p/r, current area) of a few per cent; the resultant in z is eps sum_s (sum_q n_z dA)^2 / A_s + eps sum (1 - n_z^2)
    dA (the penalty on each face's mean gap, Eq. (C1), and at its points), below eps A by the
    spread of the normals within each face (Cauchy-Schwarz), and linear in eps."""
    c, u = wavy_state(2)
    res = c.evaluate(u)
    c.commit(res)
    res = c.evaluate(u)
    kc = c.harmonic_stiffness(res, c.eps_n)
    assert abs(kc - kc.T).max() < 1e-9 * abs(kc).max()
    v = np.random.default_rng(3).standard_normal(kc.shape[0])
    assert v @ (kc @ v) > 0
    t = np.tile(np.eye(3), (len(c.nodes), 1))
    load = c.base_motion_load(res, c.eps_n)
    assert np.allclose(load, kc @ t, rtol=0, atol=1e-12 * abs(load).max())
    nz2 = res.normal[..., 2] ** 2
    dA = res.qp_area_m2 * res.active
    normal = np.sum((res.normal[..., 2] * dA).sum(axis=1) ** 2 / np.maximum(dA.sum(axis=1), 1e-300))
    assert load[2::3, 2].sum() == pytest.approx(c.eps_n * (normal + np.sum((1 - nz2) * dA)), rel=1e-12)
    assert 0.99 * c.eps_n * dA.sum() < load[2::3, 2].sum() < c.eps_n * dA.sum()
    np.testing.assert_allclose(c.base_motion_load(res, 300 * c.eps_n), 300 * load, rtol=1e-12,
                               atol=1e-12 * 300 * abs(load).max())
    c.eps_t = c.eps_n                      # the grip's tangent with one penalty, as K_c has
    consistent = -(c.evaluate(u).tangent @ t)
    assert np.linalg.norm(consistent[:, 2] - load[:, 2]) < 0.05 * np.linalg.norm(load[:, 2])


# ---------------------------------------------------------------------------- self-contact
def test_self_contact_two_sheets_equal_and_opposite() -> None:
    """Sheet A (normal +z, z = 0) and sheet B (normal -z, sunk to z = -d) on non-matching grids:
    both ways with half penalty each, the total force is eps d area on each, opposite, with no
    net moment; the penetration is force/(penalty area). Lifted clear: no force."""
    d, eps, side = 1e-4, 2e8, 0.01
    na, fa = sheet(np.linspace(0, side, 7), np.linspace(0, side, 5))
    nb, fb = sheet(np.linspace(0, side, 4), np.linspace(0, side, 9), z=-d, down=True)
    nodes = np.vstack([na, nb])
    faces = np.vstack([fa, fb + len(na)])
    groups = np.r_[np.zeros(len(fa), int), np.ones(len(fb), int)]
    sc = SelfContact(nodes, faces, groups, [(0, 1)], eps, search_radius_m=2e-3)
    force, tangent, n_active = sc.evaluate(np.zeros_like(nodes))
    fz = force[2::3]
    on_a, on_b = fz[: len(na)].sum(), fz[len(na):].sum()
    area = side * side
    assert on_b == pytest.approx(eps * d * area, rel=1e-9)
    assert on_a == pytest.approx(-on_b, rel=1e-12)
    assert d == pytest.approx(on_b / (eps * area), rel=1e-9)
    assert np.abs(force[0::3]).max() < 1e-12 and np.abs(force[1::3]).max() < 1e-12
    moment = np.cross(nodes, force.reshape(-1, 3)).sum(axis=0)
    assert np.abs(moment).max() < 1e-12 * on_b
    assert n_active == len(na) + len(nb)
    ta = tangent.toarray()
    assert np.allclose(ta, ta.T)
    lift = np.zeros_like(nodes)
    lift[len(na):, 2] = 2 * d
    assert sc.evaluate(lift)[2] == 0


def test_self_contact_tangent_against_finite_differences() -> None:
    """Tilted, wavy penetration: the consistent tangent matches central differences."""
    d, eps, side = 1e-4, 2e8, 0.01
    na, fa = sheet(np.linspace(0, side, 6), np.linspace(0, side, 6))
    nb, fb = sheet(np.linspace(0.001, side - 0.001, 5), np.linspace(0.001, side - 0.001, 4),
                   z=-d, down=True)
    nodes = np.vstack([na, nb])
    faces = np.vstack([fa, fb + len(na)])
    groups = np.r_[np.zeros(len(fa), int), np.ones(len(fb), int)]
    sc = SelfContact(nodes, faces, groups, [(0, 1)], eps, search_radius_m=2e-3)
    u = np.zeros_like(nodes)
    u[:, 2] = 2e-5 * np.sin(400 * nodes[:, 0]) + 1e-3 * nodes[:, 1]
    force, tangent, n_active = sc.evaluate(u)
    assert n_active > 20
    v = np.random.default_rng(5).standard_normal(u.shape)
    h = 1e-10
    df = (sc.evaluate(u + h * v)[0] - sc.evaluate(u - h * v)[0]) / (2 * h)
    assert np.linalg.norm(tangent @ v.ravel() - df) < 1e-6 * np.linalg.norm(df)
    ta = tangent.toarray()
    assert np.allclose(ta, ta.T, atol=1e-9 * abs(ta).max())


# ------------------------------------------------------------------- Hertz line contact (FE)
def tet10_box(xs: np.ndarray, ys: np.ndarray, zs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tetra10 mesh of a rectilinear box: each hex in 6 Kuhn tets (conforming), mid-edge nodes
    on the refined grid; positive volumes, VTK node order."""
    rx, ry, rz = refined(xs), refined(ys), refined(zs)
    dims = np.array([len(rx), len(ry), len(rz)])
    g = np.stack(np.meshgrid(rx, ry, rz, indexing="ij"), -1).reshape(-1, 3)
    base = np.stack(np.meshgrid(2 * np.arange(len(xs) - 1), 2 * np.arange(len(ys) - 1),
                                2 * np.arange(len(zs) - 1), indexing="ij"), -1).reshape(-1, 1, 3)
    perms = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    paths = np.array([[np.zeros(3), np.eye(3)[p[0]] * 2, (np.eye(3)[p[0]] + np.eye(3)[p[1]]) * 2,
                       np.full(3, 2.0)] for p in perms]).astype(int)       # (6, 4, 3)
    verts = (base[:, None] + paths[None]).reshape(-1, 4, 3)               # refined indices
    pos = g[np.ravel_multi_index(verts.reshape(-1, 3).T, dims)].reshape(-1, 4, 3)
    vol = np.einsum("ei,ei->e", np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0]),
                    pos[:, 3] - pos[:, 0])
    verts[vol < 0] = verts[vol < 0][:, [0, 2, 1, 3]]
    edges = [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)]
    mids = np.stack([(verts[:, a] + verts[:, b]) // 2 for a, b in edges], axis=1)
    allv = np.concatenate([verts, mids], axis=1)
    tets = np.ravel_multi_index(allv.reshape(-1, 3).T, dims).reshape(-1, 10)
    return g, tets


def tet10_stiffness(nodes: np.ndarray, tets: np.ndarray, e_mod: float, nu: float) -> sp.csr_matrix:
    """Linear-elastic stiffness (small strain) of straight-sided tetra10, 4-point rule (exact)."""
    a, b = 0.5854101966249685, 0.1381966011250105
    lq = np.full((4, 4), b) + np.eye(4) * (a - b)                          # barycentric points
    edges = [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)]
    dn_dl = np.zeros((4, 10, 4))                                           # dN/dL at each point
    for v in range(4):
        dn_dl[:, v, v] = 4 * lq[:, v] - 1
    for k, (i, j) in enumerate(edges):
        dn_dl[:, 4 + k, i], dn_dl[:, 4 + k, j] = 4 * lq[:, j], 4 * lq[:, i]
    xv = nodes[tets[:, :4]]
    mat = np.concatenate([np.ones((len(tets), 1, 4)), xv.transpose(0, 2, 1)], axis=1)
    inv = np.linalg.inv(mat)                                               # L = inv @ [1, x]
    grad_l = inv[:, :, 1:]                                                 # (e, 4, 3)
    vol = np.abs(np.linalg.det(mat)) / 6
    dn = np.einsum("qal,elk->eqak", dn_dl, grad_l)                         # (e, q, 10, 3)
    lam, mu = e_mod * nu / ((1 + nu) * (1 - 2 * nu)), e_mod / (2 * (1 + nu))
    # K_aibj = int (lam dNa_i dNb_j + mu (dNa_j dNb_i + delta_ij dNa.dNb)) dV
    kb = (lam * np.einsum("eqai,eqbj->eaibj", dn, dn) + mu * np.einsum("eqaj,eqbi->eaibj", dn, dn)
          + mu * np.einsum("eqak,eqbk,ij->eaibj", dn, dn, np.eye(3)))
    kb *= (vol / 4)[:, None, None, None, None]
    dofs = (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 30)
    rows = np.repeat(dofs, 30, axis=1).ravel()
    cols = np.tile(dofs, (1, 30)).ravel()
    return sp.coo_matrix((kb.reshape(-1), (rows, cols)), shape=(3 * len(nodes),) * 2).tocsr()


def graded(fine: float, fine_len: float, total: float, ratio: float) -> np.ndarray:
    """Grid 0..total: uniform cells of ``fine`` up to ``fine_len``, then growing by ``ratio``."""
    pts = list(np.arange(0.0, fine_len + 0.5 * fine, fine))
    h = fine
    while pts[-1] < total - 1e-12:
        h *= ratio
        pts.append(min(pts[-1] + h, total))
    return np.array(pts)


def newton(k: sp.csr_matrix, free: np.ndarray, c: CylinderContact, u: np.ndarray,
           offset: float) -> tuple[object, int]:
    """Solve K u = force(u) over the free dofs in place (fixed dofs keep their values)."""
    for it in range(40):
        res = c.evaluate(u.reshape(-1, 3), offset)
        r = (k @ u - res.force)[free]
        du = spla.spsolve((k - res.tangent)[free][:, free].tocsc(), -r)
        u[free] += du
        if np.abs(du).max() < 1e-13:
            return c.evaluate(u.reshape(-1, 3), offset), it + 1
    raise AssertionError("Newton did not converge in the contact test")


def solve_contact(k: sp.csr_matrix, free: np.ndarray, c: CylinderContact, offsets: np.ndarray,
                  n_aug: int) -> tuple[np.ndarray, object, list[float]]:
    """Offset load steps (each committed), then ``n_aug`` Uzawa updates, from u = 0."""
    u = np.zeros(k.shape[0])
    changes: list[float] = []
    for off in offsets:
        res, _ = newton(k, free, c, u, off)
        c.commit(res)
    for _ in range(n_aug):
        changes.append(c.augment(res))
        res, _ = newton(k, free, c, u, offsets[-1])
    return u, res, changes


def hertz_block(xs: np.ndarray, zs: np.ndarray, thick: float, e_mod: float,
                nu: float) -> tuple[np.ndarray, np.ndarray, sp.csr_matrix, np.ndarray, np.ndarray]:
    """Plane-strain tetra10 block under z = 0: nodes, top faces, K, fixed mask (n, 3), bottom."""
    nodes, tets = tet10_box(xs, np.array([0.0, thick]), zs)
    k = tet10_stiffness(nodes, tets, e_mod, nu)
    nz = len(refined(zs))
    faces = sheet(xs, np.array([0.0, thick]))[1] * nz + nz - 1          # top layer z = 0
    fixed = np.zeros((len(nodes), 3), bool)
    fixed[:, 1] = True
    bottom = np.isclose(nodes[:, 2], zs[0])
    fixed[bottom] = True
    return nodes, faces, k, fixed, bottom


def test_hertz_line_contact_of_elastic_block() -> None:
    """Plane-strain Hertz: rigid cylinder R on an elastic block (E, nu) with load P per unit
    length: a = sqrt(4 P R/(pi E*)), p0 = 2 P/(pi a), E* = E/(1 - nu^2) (Johnson 1985, 4.3).
    Half model (x >= 0, symmetry), one element layer with u_y = 0 (plane strain), bottom fixed,
    40 mm (about 20 a) deep and wide, 0.3 mm elements under the contact; the cylinder is sunk
    0.4 mm in two steps, then 5 Uzawa updates, the last changing no face pressure by 1 % of p0
    (measured 0.27 %); P is measured. a is measured as 2 sqrt(<x^2>_p) (the second moment of the
    elliptical Hertz pressure is a^2/4), p0 as the peak face pressure. Equilibrium: the contact
    resultant equals the bottom reaction."""
    e_mod, nu, depth, thick = 1e5, 0.3, 4e-4, 2.5e-4
    xs = graded(3e-4, 3e-3, 0.04, 1.5)
    zs = -graded(3e-4, 1.5e-3, 0.04, 1.5)[::-1]
    nodes, faces, k, fixed, bottom = hertz_block(xs, zs, thick, e_mod, nu)
    assert np.allclose(nodes[faces, 2], 0.0)
    fixed[np.isclose(nodes[:, 0], 0.0), 0] = True
    free = np.flatnonzero(~fixed.ravel())
    handle = HandleGeometry(np.array([0.0, thick / 2, R]), AXIS_Y, R, 0.1)
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle, 10 * e_mod / 1e-3, 0.0)
    u, res, changes = solve_contact(k, free, c, depth * np.array([-0.5, -1.0]), 5)
    p_load = 2 * res.group_normal_force_n[0] / thick                      # both halves, N/m
    support = (k @ u)[3 * np.flatnonzero(bottom) + 2].sum()              # force of the support
    assert -res.force[2::3].sum() == pytest.approx(support, rel=1e-8)
    assert -res.force[2::3].sum() == pytest.approx(res.group_normal_force_n[0], rel=0.02)
    e_star = e_mod / (1 - nu**2)
    a_hertz = np.sqrt(4 * p_load * R / (np.pi * e_star))
    p0_hertz = 2 * p_load / (np.pi * a_hertz)
    w = res.pressure_pa * res.qp_area_m2
    a_fe = 2 * np.sqrt(np.sum(w * res.qp_points_m[..., 0] ** 2) / w.sum())
    p0_fe = res.pressure_pa.max()
    assert a_fe == pytest.approx(a_hertz, rel=0.03)
    assert p0_fe == pytest.approx(p0_hertz, rel=0.03)
    assert changes[-1] < 0.01 * p0_hertz < changes[0]           # pointwise multipliers stalled at 2-3 %
    assert -res.gap_m[res.active].min() < 1e-3 * depth


def test_elastic_block_dragged_under_friction_sticks_then_slides() -> None:
    """Elastic plane-strain block pressed by the cylinder (mu = 0.5), then its base dragged
    along x in committed steps: the friction resultant |sum t_T dA| stays below mu N while a
    stick zone remains and reaches mu N (within 1 %, the curvature of the contact arc) once every
    point slides; Newton converges with the non-symmetric slip tangent."""
    e_mod, nu, depth, thick, mu = 1e5, 0.3, 3e-4, 3e-4, 0.5
    half = graded(3e-4, 2.4e-3, 0.025, 1.7)
    xs = np.r_[-half[:0:-1], half]
    zs = -graded(3e-4, 1.2e-3, 0.025, 1.7)[::-1]
    nodes, faces, k, fixed, bottom = hertz_block(xs, zs, thick, e_mod, nu)
    free = np.flatnonzero(~fixed.ravel())
    handle = HandleGeometry(np.array([0.0, thick / 2, R]), AXIS_Y, R, 0.1)
    c = CylinderContact(nodes, faces, np.zeros(len(faces), int), 1, handle, 10 * e_mod / 1e-3,
                        mu, e_mod / 1e-3)
    u, res, _ = solve_contact(k, free, c, np.array([-depth]), 0)
    ratios, iters = [], []
    for drag in [2e-5, 1e-4, 6e-4]:
        u[3 * np.flatnonzero(bottom)] = drag
        res, it = newton(k, free, c, u, -depth)
        c.commit(res)
        t_res = np.einsum("sqi,sq->i", res.tangential_traction_pa, res.qp_area_m2)
        ratios.append(np.linalg.norm(t_res) / (mu * res.group_normal_force_n[0]))
        iters.append(it)
        if res.stick.any():
            assert ratios[-1] < 0.99
    assert ratios[0] < 0.5 and np.all(np.diff(ratios) > 0)
    assert not res.stick.any() and res.active.sum() > 20
    assert 0.99 < ratios[-1] <= 1.0 + 1e-12
    assert max(iters) < 25
