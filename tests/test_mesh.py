"""Parametric hand-arm geometry and gmsh mesh (solver/anthropometry.py, geometry.py, mesh.py)."""

from __future__ import annotations

import gmsh
import numpy as np
import pytest

from solver import geometry as geo
from solver.anthropometry import FINGERS, anthropometry
from solver.errors import InvalidModelError
from solver.handarm import BONES, SKIN_GROUPS, TISSUE_REGIONS
from solver.mesh import (GMSH_TET10_TO_VTK, TET_FACES, build_mesh,
                         tet10_jacobians, tet10_volumes)
from solver.request import LANDMARKS, Handle, HandSize, Posture

RHO_HAND, RHO_ARM, RHO_BONE = 1200.0, 1100.0, 1600.0    # MODEL.md 2, Table 2
EDGES = np.array([[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]])


@pytest.fixture(scope="module")
def mesh():
    return build_mesh(HandSize(), Handle(), Posture(), "coarse")


@pytest.fixture(scope="module")
def lay():
    return geo.layout(anthropometry(HandSize()), Handle(), Posture(), 0.5)


def boundary_nodes(m) -> np.ndarray:
    faces = m.tets[:, TET_FACES].reshape(-1, 6)
    key = np.sort(faces[:, :3], axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return np.unique(faces[cnt[inv.ravel()] == 1])


def radial(p: np.ndarray) -> np.ndarray:
    """Distance from the handle axis (the model y axis)."""
    return np.hypot(p[:, 0], p[:, 2])


def quadratic_flux_volume(x: np.ndarray) -> float:
    """(1/3) int x . n dA over triangle6 faces x (f, 6, 3), 6-point degree-4 Dunavant rule."""
    a1, b1, a2, b2 = 0.445948490915965, 0.108103018168070, 0.091576213509771, 0.816847572980459
    lam = np.array([[a1, a1, b1], [a1, b1, a1], [b1, a1, a1], [a2, a2, b2], [a2, b2, a2], [b2, a2, a2]])
    w = np.repeat([0.223381589678011, 0.109951743655322], 3) / 2.0
    l0, l1, l2 = lam.T
    n = np.stack([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), 4 * l0 * l1, 4 * l1 * l2, 4 * l2 * l0], 1)
    # d/dxi (L1) and d/deta (L2) with L0 = 1 - xi - eta
    dxi = np.stack([1 - 4 * l0, 4 * l1 - 1, 0 * l0, 4 * (l0 - l1), 4 * l2, -4 * l2], 1)
    deta = np.stack([1 - 4 * l0, 0 * l0, 4 * l2 - 1, -4 * l1, 4 * l1, 4 * (l0 - l2)], 1)
    p = np.einsum("qi,fia->fqa", n, x)
    cross = np.cross(np.einsum("qi,fia->fqa", dxi, x), np.einsum("qi,fia->fqa", deta, x))
    return float(np.einsum("q,fqa,fqa->", w, p, cross) / 3.0)


def test_unit_tet10_volume_and_gradients():
    """Straight unit tetrahedron: volume 1/6, Jacobian identity at every point."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    x = np.vstack([v, 0.5 * (v[EDGES[:, 0]] + v[EDGES[:, 1]])])
    t = np.arange(10)[None]
    assert tet10_volumes(x, t)[0] == pytest.approx(1.0 / 6.0, rel=1e-12)
    assert np.allclose(tet10_jacobians(x, t), 1.0)
    # a quadratically mapped element: x -> x + 0.1 x^2 e_x moves only edge nodes off the midpoint,
    # exact volume = int (1 + 0.2 x) dV = 1/6 + 0.2/24
    x2 = x.copy()
    x2[:, 0] += 0.1 * x2[:, 0] ** 2
    assert tet10_volumes(x2, t)[0] == pytest.approx(1.0 / 6.0 + 0.2 / 24.0, rel=1e-12)


def test_quadratic_flux_volume_of_a_tetrahedron():
    """The boundary of a straight unit tet10 encloses 1/6, with outward TET_FACES flipped."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    x = np.vstack([v, 0.5 * (v[EDGES[:, 0]] + v[EDGES[:, 1]])])
    faces = TET_FACES.copy()
    faces[[0, 3]] = TET_FACES[[0, 3]][:, [0, 2, 1, 5, 4, 3]]     # these two face the opposite vertex
    x = x - [0.3, 0.2, 0.1]                                       # any origin
    assert quadratic_flux_volume(x[faces]) == pytest.approx(1.0 / 6.0, rel=1e-12)
    assert quadratic_flux_volume(x[faces][:, [0, 2, 1, 5, 4, 3]]) == pytest.approx(-1.0 / 6.0, rel=1e-12)


def test_gmsh_tet10_order_matches_vtk_on_a_straight_mesh():
    """gmsh order-2 box mesh with straight edges: after the permutation every edge node is the
    midpoint of its VTK edge and the quadratic volume is positive and sums to the box volume."""
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.occ.addBox(0, 0, 0, 1, 2, 3)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.7)
        gmsh.option.setNumber("Mesh.SecondOrderLinear", 1)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        _, _, conn = gmsh.model.mesh.getElements(3)
    finally:
        gmsh.finalize()
    pos = np.zeros(int(tags.max()) + 1, np.int64)
    pos[tags] = np.arange(len(tags))
    x = xyz.reshape(-1, 3)
    t = pos[np.asarray(conn[0], np.int64).reshape(-1, 10)][:, GMSH_TET10_TO_VTK]
    mid = 0.5 * (x[t[:, EDGES[:, 0]]] + x[t[:, EDGES[:, 1]]])
    assert np.abs(x[t[:, 4:]] - mid).max() < 1e-12
    vol = tet10_volumes(x, t)
    assert vol.min() > 0 and vol.sum() == pytest.approx(6.0, rel=1e-9)


def test_counts_and_numbering(mesh):
    n = len(mesh.nodes)
    assert 3000 <= n <= 9000, n
    assert mesh.tets.shape[1] == 10 and mesh.skin_tris.shape[1] == 6
    assert np.array_equal(np.unique(mesh.tets), np.arange(n))           # compact: every node used
    assert set(np.unique(mesh.tet_region)) == set(range(len(TISSUE_REGIONS)))
    assert mesh.info["meshing_seconds"] < 20.0


def test_edge_nodes_midpoints_inside(mesh):
    """Curved edge nodes only on the boundary and the wrist interface (placed on the geometry):
    other edge nodes are at edge midpoints, which fails for a wrong tetra10 node order."""
    x = mesh.nodes
    mid = 0.5 * (x[mesh.tets[:, EDGES[:, 0]]] + x[mesh.tets[:, EDGES[:, 1]]])
    off = np.linalg.norm(x[mesh.tets[:, 4:]] - mid, axis=2)
    wrist = np.intersect1d(mesh.tets[mesh.tet_region == 0], mesh.tets[mesh.tet_region == 1])
    interior = ~np.isin(mesh.tets[:, 4:], np.union1d(boundary_nodes(mesh), wrist))
    assert interior.sum() > 1000
    assert off[interior].max() < 1e-9
    length = np.linalg.norm(x[mesh.tets[:, EDGES[:, 0]]] - x[mesh.tets[:, EDGES[:, 1]]], axis=2)
    assert (off / length)[~interior].max() < 0.5                           # less than a half circle


def test_jacobians_positive(mesh):
    det = tet10_jacobians(mesh.nodes, mesh.tets)
    assert det.min() > 0.0


def test_masses_near_de_leva(mesh):
    """Segment masses (tissue + bone) within 35 % of de Leva (1996) for 75 kg (MODEL.md appendix)."""
    vol = mesh.info["segment_tissue_volume_m3"]
    bone = {b.name: b.volume_m3 for b in mesh.bones}
    hand_bones = sum(v for k, v in bone.items() if k not in ("shoulder", "upper_arm", "forearm"))
    hand = RHO_HAND * vol["hand"] + RHO_BONE * hand_bones
    forearm = RHO_ARM * vol["forearm"] + RHO_BONE * bone["forearm"]
    upper = RHO_ARM * vol["upper_arm"] + RHO_BONE * bone["upper_arm"]
    assert hand == pytest.approx(0.46, rel=0.35)
    assert forearm == pytest.approx(1.22, rel=0.35)
    assert upper == pytest.approx(2.03, rel=0.35)
    total = tet10_volumes(mesh.nodes, mesh.tets).sum()
    assert total == pytest.approx(sum(vol.values()), rel=1e-9)


def test_skin_closed_except_shoulder_cut_and_outward(mesh):
    skin = mesh.skin_tris
    edges = np.sort(np.vstack([skin[:, [0, 1]], skin[:, [1, 2]], skin[:, [2, 0]]]), axis=1)
    uniq, cnt = np.unique(edges, axis=0, return_counts=True)
    assert set(cnt.tolist()) <= {1, 2}
    open_edges = uniq[cnt == 1]
    assert len(open_edges) > 0 and np.all(np.isin(open_edges, mesh.ground_nodes))
    # divergence theorem on the quadratic skin, origin on the cut plane (the cut face adds
    # nothing): the skin encloses tissue + bone volume (holes inside), and only if outward.
    top = mesh.segment_axis_m[BONES.index("shoulder"), 1]
    enclosed = quadratic_flux_volume(mesh.nodes[skin] - top)
    solid = tet10_volumes(mesh.nodes, mesh.tets).sum() + sum(b.volume_m3 for b in mesh.bones)
    assert enclosed == pytest.approx(solid, rel=0.03)
    u = top - mesh.segment_axis_m[BONES.index("shoulder"), 0]
    assert np.abs((mesh.nodes[mesh.ground_nodes] - top) @ u).max() < 1e-9


def test_bones_tied_and_mass_properties(mesh, lay):
    tied = [set(b.tied_nodes.tolist()) for b in mesh.bones]
    assert [b.name for b in mesh.bones] == list(BONES)
    for i, b in enumerate(mesh.bones):
        assert len(b.tied_nodes) >= 10, b.name
        assert all(not (tied[i] & tied[j]) for j in range(i))
        assert not (tied[i] & set(mesh.skin_tris.ravel().tolist()))
        spec = lay.bones[i]
        if isinstance(spec, geo.CylinderBone):
            # closed form of a solid cylinder: V = pi r^2 L; about the centroid the axial second
            # moment of volume V r^2 / 2, transverse V (3 r^2 + L^2) / 12
            r, L = spec.radius * 1e-3, np.linalg.norm(spec.end - spec.start) * 1e-3
            V = np.pi * r ** 2 * L
            assert b.volume_m3 == pytest.approx(V, rel=1e-6)
            a = (spec.end - spec.start) / np.linalg.norm(spec.end - spec.start)
            want = V * (3 * r ** 2 + L ** 2) / 12 * (np.eye(3) - np.outer(a, a)) + V * r ** 2 / 2 * np.outer(a, a)
            assert np.allclose(b.inertia_m5, want, rtol=1e-5, atol=1e-9 * np.abs(want).max())
            assert np.allclose(b.centroid_m, 0.5e-3 * (spec.start + spec.end), atol=1e-9)
            r_tied = np.linalg.norm(np.cross(mesh.nodes[b.tied_nodes] - spec.start * 1e-3, a), axis=1)
            assert r_tied.max() <= r * (1 + 1e-6)
        assert np.linalg.eigvalsh(b.inertia_m5).min() > 0


def test_joints(mesh):
    names = {j.name for j in mesh.joints}
    want = {f"{f}_{k}" for f in FINGERS for k in ("mcp", "pip", "dip")} | \
        {"thumb_cmc", "thumb_mcp", "thumb_ip", "wrist", "elbow", "shoulder"}
    assert names == want
    for j in mesh.joints:
        assert 0 <= j.parent < len(BONES) and 0 <= j.child < len(BONES) and j.parent != j.child
        assert np.allclose(j.axes @ j.axes.T, np.eye(3), atol=1e-12) and np.linalg.det(j.axes) > 0
        assert j.type == ("universal" if j.name in ("thumb_cmc", "wrist", "shoulder") else "hinge")
        # the centre lies between the two bones: near both their tied nodes
        near = 0.05 if j.name in ("wrist", "elbow", "shoulder") else 0.02
        for b in (j.parent, j.child):
            d = np.linalg.norm(mesh.nodes[mesh.bones[b].tied_nodes] - j.centre_m, axis=1).min()
            assert d < near, (j.name, BONES[b], d)
        if j.kind in ("mcp", "pip", "dip"):
            assert np.allclose(j.axes[0], [0, -1, 0])                    # parallel to the handle
    elbow = next(j for j in mesh.joints if j.name == "elbow")
    assert np.allclose(elbow.axes[0], [1, 0, 0])                         # x = y cross z at 90 deg


def test_finger_closing_sense(lay):
    """A positive rotation of a distal phalanx about its DIP flexion axis moves the fingertip
    towards the handle axis (closes the finger around the handle)."""
    seg = {s.name: s for s in lay.segments}
    for f in FINGERS + ("thumb",):
        j = next(j for j in lay.joints if j.name == (f"{f}_dip" if f != "thumb" else "thumb_ip"))
        tip = seg[f"{f}_distal"].end - j.centre
        a = j.axes[0]
        rot = np.cos(0.1) * tip + np.sin(0.1) * np.cross(a, tip) + (1 - np.cos(0.1)) * np.dot(a, tip) * a
        assert np.hypot(*(j.centre + rot)[[0, 2]]) < np.hypot(*(j.centre + tip)[[0, 2]]), f


# MODEL.md appendix: phalanx lengths / HL (Buchholz et al. 1992) and diameters / HB (Sancho-Bru
# et al.), proximal, middle, distal; the thumb's proximal and distal.
APPENDIX_LENGTH_HL = {"index": (0.245, 0.143, 0.097), "middle": (0.266, 0.170, 0.108),
                      "ring": (0.244, 0.165, 0.107), "little": (0.204, 0.117, 0.093), "thumb": (0.196, 0.158)}
APPENDIX_DIAMETER_HB = {"index": (0.229, 0.198, 0.176), "middle": (0.216, 0.197, 0.180),
                        "ring": (0.203, 0.182, 0.168), "little": (0.183, 0.165, 0.149), "thumb": (0.229, 0.212)}


def test_phalanges_follow_the_appendix_tables():
    """A 181.1 x 78.2 mm hand (ANSUR II female means): each phalanx spans its joint centres over
    its Buchholz fraction of HL, with the radius of half its Sancho-Bru diameter fraction of HB."""
    hl, hb = 181.1, 78.2
    seg = {s.name: s for s in geo.layout(anthropometry(HandSize(hand_length_mm=hl, hand_breadth_mm=hb)),
                                         Handle(), Posture(), 0.5).segments}
    for digit, lengths in APPENDIX_LENGTH_HL.items():
        parts = ("proximal", "distal") if digit == "thumb" else ("proximal", "middle", "distal")
        for part, length, diameter in zip(parts, lengths, APPENDIX_DIAMETER_HB[digit]):
            s = seg[f"{digit}_{part}"]
            assert np.linalg.norm(s.end - s.start) == pytest.approx(length * hl, rel=1e-9), s.name
            assert (s.r_start, s.r_end) == pytest.approx((0.5 * diameter * hb,) * 2, rel=1e-9), s.name


def test_wrap_interference_closed_form(lay):
    """Each phalanx axis comes exactly to R + r - interference from the handle axis."""
    for s in lay.segments:
        if s.region == geo.HAND and s.name not in ("palm", "thumb_metacarpal"):
            t = np.linspace(0, 1, 20001)[:, None]
            p = s.start + t * (s.end - s.start)
            assert radial(p).min() == pytest.approx(20.0 + s.r_start - 0.5, abs=1e-5), s.name


def test_handle_interference_on_mesh(mesh):
    """Contact-group skin penetrates at most the interference; arm skin stays clear."""
    R, delta = mesh.handle.radius_m, mesh.interference_m
    skin_nodes = np.unique(mesh.skin_tris)
    arm = np.unique(mesh.skin_tris[mesh.skin_group == SKIN_GROUPS.index("arm")])
    hand = np.setdiff1d(skin_nodes, arm)
    gap_hand = radial(mesh.nodes[hand]) - R
    assert gap_hand.min() >= -delta - 2e-5
    assert gap_hand.min() < 0                                           # the initial overlap exists
    assert (radial(mesh.nodes[arm]) - R).min() > 0
    all_nodes_gap = radial(mesh.nodes) - R
    assert all_nodes_gap.min() >= -delta - 2e-5                         # no tissue deeper inside
    for b, name in enumerate(BONES):
        n = np.unique(mesh.skin_tris[mesh.skin_bone == b])
        gap = radial(mesh.nodes[n]) - R
        if name.endswith(("_proximal", "_middle", "_distal")):
            assert -delta - 2e-5 <= gap.min() < 0, name                 # every phalanx overlaps
        elif name == "palm":
            assert gap.min() < 0
        else:
            assert gap.min() > 0, name                                  # thenar and arm stay clear


def test_no_finger_overlap(mesh):
    """Fingers (and thumb) lie in separate y bands, at least 1 mm apart, ordered along y."""
    y = mesh.nodes[:, 1]
    bands = []
    for name in ("little", "ring", "middle", "index", "thumb"):
        g = SKIN_GROUPS.index(name)
        phal = np.array([BONES.index(b) for b in BONES if b.startswith(name) and b != "thumb_metacarpal"])
        sel = (mesh.skin_group == g) & np.isin(mesh.skin_bone, phal[1:] if name != "thumb" else phal)
        ys = y[np.unique(mesh.skin_tris[sel])]
        bands.append((ys.min(), ys.max()))
    for (lo0, hi0), (lo1, hi1) in zip(bands[:-1], bands[1:]):
        assert lo1 - hi0 >= 1e-3


def test_skin_groups_and_bones(mesh):
    assert set(np.unique(mesh.skin_group)) == set(range(len(SKIN_GROUPS)))
    assert set(np.unique(mesh.skin_bone)) == set(range(len(BONES)))
    arm_bones = [BONES.index(b) for b in ("shoulder", "upper_arm", "forearm")]
    is_arm = mesh.skin_group == SKIN_GROUPS.index("arm")
    assert np.all(np.isin(mesh.skin_bone[is_arm], arm_bones))
    assert not np.any(np.isin(mesh.skin_bone[~is_arm], arm_bones))
    for g, name in enumerate(SKIN_GROUPS[:5]):
        assert all(BONES[b].startswith(name) for b in np.unique(mesh.skin_bone[mesh.skin_group == g]))


def test_landmarks(mesh):
    skin_nodes = set(np.unique(mesh.skin_tris).tolist())
    assert sorted(mesh.landmarks) == sorted(LANDMARKS)     # what a request may name (solver.request)
    for name, (node, bone) in mesh.landmarks.items():
        assert node in skin_nodes and 0 <= bone < len(BONES), name
    for part in ("proximal", "middle", "distal"):
        node, bone = mesh.landmarks[f"finger_{part}"]
        assert BONES[bone] == f"middle_{part}"
        r = mesh.segment_radius_m[bone]
        assert radial(mesh.nodes[[node]])[0] > mesh.handle.radius_m + 1.2 * r    # outer side
    assert mesh.nodes[mesh.landmarks["hand_dorsum"][0], 0] < mesh.segment_axis_m[BONES.index("palm"), 0, 0]


def test_ground_nodes_on_shoulder(mesh):
    assert len(mesh.ground_nodes) >= 3
    tied = np.concatenate([b.tied_nodes for b in mesh.bones])
    assert not np.isin(mesh.ground_nodes, tied).any()


def test_cache_returns_same_mesh(mesh):
    again = build_mesh(HandSize(), Handle(), Posture(), "coarse")
    assert again is mesh
    assert not mesh.nodes.flags.writeable


def test_posture_angles():
    """Elbow flexion: angle between forearm and upper arm = 180 - flexion; wrist flexion turns
    the forearm by the wrist angle; abduction tilts the upper arm towards +x."""
    an = anthropometry(HandSize())
    lay = geo.layout(an, Handle(), Posture(elbow_flexion_deg=120, wrist_flexion_deg=20,
                                           shoulder_abduction_deg=30), 0.5)
    fa, ua = lay.arm.forearm_dir, lay.arm.upper_dir
    assert np.degrees(np.arccos(np.dot(-fa, ua))) == pytest.approx(60.0, abs=1e-9)
    assert np.degrees(np.arccos(fa[2])) == pytest.approx(20.0, abs=1e-9)
    assert fa[0] > 0          # palmar flexion, hand fixed: the forearm tilts to the palm side (+x)
    elbow = next(j for j in lay.joints if j.name == "elbow")
    assert np.allclose(elbow.axes[0], np.cross(-fa, ua) / np.linalg.norm(np.cross(-fa, ua)))


def test_small_hand_meshes():
    m = build_mesh(HandSize(hand_length_mm=181.1, hand_breadth_mm=78.2), Handle(), Posture(), "coarse")
    assert tet10_jacobians(m.nodes, m.tets).min() > 0
    assert (radial(m.nodes) - m.handle.radius_m).min() >= -m.interference_m - 2e-5


def test_hand_too_wide_for_handle():
    with pytest.raises(InvalidModelError):
        geo.layout(anthropometry(HandSize(hand_length_mm=225, hand_breadth_mm=105)),
                   Handle(length_mm=100), Posture(), 0.5)


def test_an_interrupt_during_meshing_is_not_taken_for_a_gmsh_failure(monkeypatch):
    """gmsh's API raises bare ``Exception``, which the mesher answers by trying the next
    algorithm; anything else raised while gmsh meshes (a worker's soft time limit arrives as an
    ``Exception`` subclass) must pass through, not be swallowed as a failed attempt."""
    class Interrupt(Exception):
        pass

    def interrupted(dim: int) -> None:
        raise Interrupt("time limit")

    monkeypatch.setattr(gmsh.model.mesh, "generate", interrupted)
    with pytest.raises(Interrupt):
        build_mesh(HandSize(hand_length_mm=191.0), Handle(), Posture(), "coarse")


def _tissue_probes(lay) -> dict[str, list[np.ndarray]]:
    """Points in each hand segment's tissue, between its bone (0.40 r) and its skin: the mid-axis
    point offset by 0.7 r along +-y (palm: mid-way between the wrist and knuckle centres, offset
    by 0.7 of the knuckle half thickness along +-x, outside the metacarpal slab)."""
    mid = 0.5 * (lay.palm.wrist_centre + lay.palm.knuckle_centre)
    b = lay.palm.knuckle_semi_axes[1]
    out = {"palm": [mid + [sign * 0.7 * b, 0.0, 0.0] for sign in (-1.0, 1.0)]}
    for s in lay.segments:
        if s.region == geo.HAND and s.name != "palm":
            mid, r = 0.5 * (s.start + s.end), 0.5 * (s.r_start + s.r_end)
            out[s.name] = [mid + [0.0, sign * 0.7 * r, 0.0] for sign in (-1.0, 1.0)]
    return out


@pytest.mark.parametrize("diameter", [30.0, 40.0])
def test_hand_tissue_keeps_every_digit(diameter):
    """On 26-33 mm handles (default hand) OCC's one-shot fuse of palm and capsules dropped the
    ring finger (its MCP sphere-cylinder seam circle dips just below the palm's knuckle face), so
    the mesh lost three bone holes; build_occ must detect that and fuse capsule by capsule."""
    lay = geo.layout(anthropometry(HandSize()), Handle(diameter_mm=diameter), Posture(), 0.5)
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        model = geo.build_occ(lay)
        outside = [name for name, pts in _tissue_probes(lay).items()
                   for p in pts if not gmsh.model.isInside(3, model.hand_volume, list(p))]
    finally:
        gmsh.finalize()
    assert outside == []


@pytest.mark.slow
@pytest.mark.parametrize("hand, diameter", [((193.3, 88.3), 26.0), ((193.3, 88.3), 30.0), ((193.3, 88.3), 32.0),
                                            ((193.3, 88.3), 33.0), ((207.0, 95.0), 30.0)])
def test_thin_handles_mesh_at_coarse(hand, diameter):
    """Common tool grips (26-33 mm; 28-36 mm for a 207 x 95 mm hand) used to fail with 'tissue
    boundary has 17 closed surfaces, expected 20'."""
    m = build_mesh(HandSize(hand_length_mm=hand[0], hand_breadth_mm=hand[1]), Handle(diameter_mm=diameter),
                   Posture(), "coarse")
    assert [b.name for b in m.bones] == list(BONES)
    assert all(b.tied_nodes.size > 0 for b in m.bones)
    assert 7000 < len(m.nodes) < 10000
    assert tet10_jacobians(m.nodes, m.tets).min() > 0
    assert (radial(m.nodes) - m.handle.radius_m).min() >= -m.interference_m - 2e-5


def _arm_tissue_probes(lay) -> dict[str, np.ndarray]:
    """A point in each arm segment's tissue, outside its bone (0.35 r): the mid-axis point moved
    by 0.7 of the mean radius normal to the axis (none of the arm axes runs along x)."""
    out = {}
    for s in lay.segments:
        if s.region == geo.ARM:
            normal = np.cross(s.end - s.start, [1.0, 0.0, 0.0])
            out[s.name] = 0.5 * (s.start + s.end) + 0.35 * (s.r_start + s.r_end) * normal / np.linalg.norm(normal)
    return out


@pytest.mark.parametrize("posture", [Posture(), Posture(shoulder_abduction_deg=45.0),
                                     Posture(shoulder_abduction_deg=20.0),
                                     Posture(shoulder_abduction_deg=35.0, elbow_flexion_deg=60.0, wrist_flexion_deg=-30.0,
                                             wrist_deviation_deg=10.0)])
def test_arm_tissue_keeps_the_upper_arm(posture):
    """At some postures (abduction 45 or 20 deg with elbow 90, ...) OCC's one-shot fuse of the
    forearm loft, elbow sphere and upper-arm cone silently dropped the cone, so the humerus and
    shoulder bones cut open the skin ("tissue boundary has 18 closed surfaces, expected 20");
    build_occ must detect that and fuse the sphere and cone first."""
    lay = geo.layout(anthropometry(HandSize()), Handle(), posture, 0.5)
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        model = geo.build_occ(lay)
        volume = gmsh.model.occ.getMass(3, model.arm_volume)
        outside = [name for name, p in _arm_tissue_probes(lay).items()
                   if not gmsh.model.isInside(3, model.arm_volume, list(p))]
    finally:
        gmsh.finalize()
    assert outside == []
    assert volume > 2.5e6     # mm^3 with the bones cut out; the cone alone is some 2e6


@pytest.mark.slow
def test_slenderest_hand_meshes_at_coarse():
    """A 225 x 70 mm hand on the default handle meshes at coarse (about 15 s). Which attempt
    succeeds varies between runs of gmsh: on 2026-12-21 the first five failed with "PLC Error"
    in one run and the fifth (algorithm 6, size x0.8) meshed in a fresh clone's."""
    m = build_mesh(HandSize(hand_length_mm=225.0, hand_breadth_mm=70.0), Handle(), Posture(), "coarse")
    assert m.info["gmsh_attempt"].endswith("size factor 0.8"), m.info["gmsh_attempt"]
    assert [b.name for b in m.bones] == list(BONES)
    assert tet10_jacobians(m.nodes, m.tets).min() > 0
    assert (radial(m.nodes) - m.handle.radius_m).min() >= -m.interference_m - 2e-5
