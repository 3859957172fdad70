"""Quadratic tetrahedral mesh of the hand-arm (MODEL.md 1) -> ``solver.handarm.HandArmMesh``.

gmsh (OCC kernel) meshes the tissue of ``solver.geometry``: second-order tetrahedra with
curved edge nodes on the geometry, element size graded with the distance from the handle
surface (fine at the grip, coarse in the arm). The mesh is turned into the data contract:
VTK node orders, compact node numbering, metres, skin triangles with outward normals and
their contact groups, tied nodes of each rigid bone, joints, ground nodes and landmarks.
"""

from __future__ import annotations

import functools
import threading
import time
from dataclasses import dataclass

import gmsh
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from solver import geometry as geo
from solver.anthropometry import anthropometry
from solver.errors import InvalidModelError, MeshingError
from solver.handarm import BONES, Bone, HandArmMesh, HandleGeometry, Joint
from solver.request import Handle, HandSize, Posture, SimulationRequest

MM = 1e-3
"""Geometry is built in millimetres; the contract is in metres."""


@dataclass(frozen=True)
class Sizes:
    """Element size h = contact + growth * (distance from the handle surface), capped at arm (mm)."""

    contact: float
    growth: float
    arm: float
    curvature_points: int


RESOLUTIONS = {
    "coarse": Sizes(contact=7.5, growth=0.8, arm=50.0, curvature_points=3),
    "default": Sizes(contact=3.5, growth=0.25, arm=32.0, curvature_points=7),
    "fine": Sizes(contact=2.4, growth=0.16, arm=24.0, curvature_points=8),
}

GMSH_TET10_TO_VTK = np.array([0, 1, 2, 3, 4, 5, 6, 7, 9, 8])
"""VTK tetra10 node k is gmsh node GMSH_TET10_TO_VTK[k] (gmsh: node 8 on edge (2,3), 9 on (1,3))."""

TET_FACES = np.array([[0, 1, 2, 4, 5, 6], [0, 1, 3, 4, 8, 7], [1, 2, 3, 5, 9, 8], [0, 2, 3, 6, 9, 7]])
"""Faces of a VTK tetra10 as triangle6 (vertices, then edges (0,1) (1,2) (2,0))."""
TET_FACE_OPPOSITE = np.array([3, 2, 0, 1])
FLIP_TRI6 = np.array([0, 2, 1, 5, 4, 3])

_LOCK = threading.Lock()


def tet10_shape_gradients(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gradients dN_i/dxi_a (q, 10, 3) of the VTK tetra10 shape functions at points xi (q, 3).

    Barycentric L0 = 1 - xi - eta - zeta, L1..L3 = xi, eta, zeta; vertex N = L (2L - 1),
    edge N = 4 La Lb.
    """
    lam = np.column_stack([1.0 - xi.sum(1), xi])                      # (q, 4)
    dlam = np.array([[-1.0, -1.0, -1.0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    g = np.empty((xi.shape[0], 10, 3))
    g[:, :4] = (4.0 * lam - 1.0)[:, :, None] * dlam[None]
    for k, (a, b) in enumerate(((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3))):
        g[:, 4 + k] = 4.0 * (lam[:, a, None] * dlam[b] + lam[:, b, None] * dlam[a])
    return g


GAUSS4 = np.array([[0.1381966011250105, 0.1381966011250105, 0.1381966011250105],
                   [0.5854101966249685, 0.1381966011250105, 0.1381966011250105],
                   [0.1381966011250105, 0.5854101966249685, 0.1381966011250105],
                   [0.1381966011250105, 0.1381966011250105, 0.5854101966249685]])
"""4-point rule on the unit tetrahedron, weights 1/24 each."""
CHECK_POINTS = np.vstack([GAUSS4, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0, 0], [0.5, 0.5, 0],
                                   [0, 0.5, 0], [0, 0, 0.5], [0.5, 0, 0.5], [0, 0.5, 0.5], [0.25, 0.25, 0.25]]])
"""Points where the Jacobian sign is checked: Gauss points, nodes and centroid."""


def tet10_jacobians(nodes: NDArray[np.float64], tets: NDArray[np.int64],
                    xi: NDArray[np.float64] = CHECK_POINTS) -> NDArray[np.float64]:
    """det(dx/dxi) (m, q) of VTK tetra10 elements at reference points xi (q, 3)."""
    jac = np.einsum("mia,qib->mqab", nodes[tets], tet10_shape_gradients(xi))
    return np.linalg.det(jac)


def tet10_volumes(nodes: NDArray[np.float64], tets: NDArray[np.int64]) -> NDArray[np.float64]:
    """Element volumes (m,) by the 4-point rule (exact for the curved tetra10 up to degree 2 of detJ)."""
    return tet10_jacobians(nodes, tets, GAUSS4).sum(1) / 24.0


def build_mesh(hand: HandSize, handle: Handle, posture: Posture, resolution: str,
               interference_mm: float = 0.5) -> HandArmMesh:
    """Mesh the hand-arm in the gripping posture at ``resolution`` ('coarse'|'default'|'fine').

    Cached on the inputs (the returned arrays are read-only, shared between callers).
    """
    if resolution not in RESOLUTIONS:
        raise InvalidModelError(f"unknown resolution {resolution!r}; choose from {sorted(RESOLUTIONS)}",
                                stage="mesh")
    return _build_cached(hand.model_dump_json(), handle.model_dump_json(), posture.model_dump_json(),
                         resolution, float(interference_mm))


def request_mesh(request: SimulationRequest) -> HandArmMesh:
    """The request's hand, handle and posture meshed at the request's resolution."""
    return build_mesh(request.hand, request.handle, request.posture, request.mesh.resolution)


@functools.lru_cache(maxsize=8)
def _build_cached(hand_json: str, handle_json: str, posture_json: str, resolution: str,
                  interference_mm: float) -> HandArmMesh:
    hand = HandSize.model_validate_json(hand_json)
    handle = Handle.model_validate_json(handle_json)
    posture = Posture.model_validate_json(posture_json)
    an = anthropometry(hand)
    lay = geo.layout(an, handle, posture, interference_mm)
    with _LOCK:
        t0 = time.perf_counter()
        raw = _gmsh_mesh(lay, RESOLUTIONS[resolution], resolution)
        seconds = time.perf_counter() - t0
    mesh = _assemble(lay, raw, resolution)
    mesh.info.update({"gmsh_attempt": raw.attempt, "anthropometry_mm": an.as_dict(), "layout_mm": lay.info,
                      "meshing_seconds": seconds, "n_nodes": len(mesh.nodes), "n_tets": len(mesh.tets),
                      "n_skin_tris": len(mesh.skin_tris), "sizes_mm": RESOLUTIONS[resolution].__dict__})
    return mesh


@dataclass(frozen=True)
class RawMesh:
    nodes: NDArray[np.float64]               # (n, 3) mm, compact
    tets: NDArray[np.int64]                  # (m, 10) VTK order
    region: NDArray[np.int8]
    bones: tuple[geo.BoneSolid, ...]
    straightened: int
    attempt: str


MESH_ATTEMPTS = ((6, 1.0), (5, 1.0), (6, 0.9), (1, 0.9), (6, 0.8), (5, 0.8))
"""(gmsh 2-D algorithm, size factor) tried in turn: a coarse surface mesh of the thin fingers
can self-intersect ('PLC Error'), which another surface algorithm or a slightly finer size avoids.
The last, (5, 0.8), is for the slenderest accepted hand (225 x 70 mm) on a 40 mm handle at coarse:
in one run the five before it all failed there, in another (6, 0.8) meshed; gmsh's outcome varies
between runs (docs/geometry.md, "Corners of the request space")."""


def _gmsh_mesh(lay: geo.Layout, sizes: Sizes, resolution: str) -> RawMesh:
    """Mesh with order-2 tets, retrying MESH_ATTEMPTS each in a fresh gmsh session (gmsh keeps
    state after a failed 3-D mesh); return compact VTK-ordered arrays (mm)."""
    errors = []
    for algorithm, factor in MESH_ATTEMPTS:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.NumThreads", 1)
            occ_model = geo.build_occ(lay)
            found = _generate(lay, sizes, algorithm, factor, (occ_model.hand_volume, occ_model.arm_volume))
        finally:
            gmsh.finalize()
        if isinstance(found, str):
            errors.append(f"algorithm {algorithm} x{factor}: {found}")
            continue
        xyz, tets, region = found
        t = tets[:, GMSH_TET10_TO_VTK]
        used, compact = np.unique(t, return_inverse=True)
        nodes, t = xyz[used], compact.reshape(t.shape)
        nodes, n_fixed = _straighten_inverted(nodes, t, resolution)
        return RawMesh(nodes, t, region, occ_model.bones, n_fixed, f"algorithm {algorithm}, size factor {factor}")
    raise MeshingError(f"gmsh failed to mesh the '{resolution}' resolution: " + "; ".join(errors), stage="mesh")


def _generate(lay: geo.Layout, sizes: Sizes, algorithm: int, factor: float, volumes: tuple[int, int]
              ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int8]] | str:
    """One meshing attempt in the current gmsh model: (node coordinates (N, 3) indexed by gmsh
    tag order, gmsh tet10 connectivity as row indices (m, 10), region (m,)), or what gmsh said.

    gmsh may leave a volume empty without raising: that counts as a failure too.
    """
    for name, value in (("Geometry.OCCParallel", 0), ("Mesh.MeshSizeExtendFromBoundary", 0),
                        ("Mesh.MeshSizeFromPoints", 0),
                        ("Mesh.MeshSizeFromCurvature", sizes.curvature_points),
                        ("Mesh.MeshSizeMax", factor * sizes.arm), ("Mesh.MeshSizeMin", 0.5 * factor * sizes.contact),
                        ("Mesh.Algorithm", algorithm), ("Mesh.Algorithm3D", 1), ("Mesh.Optimize", 1),
                        ("Mesh.SecondOrderLinear", 0), ("Mesh.HighOrderOptimize", 0)):
        gmsh.option.setNumber(name, value)
    field = gmsh.model.mesh.field
    f = field.add("MathEval")
    field.setString(f, "F", f"{factor * sizes.contact} + {sizes.growth} * Fabs(Sqrt(x*x + z*z) - {lay.handle_radius})")
    field.setAsBackgroundMesh(f)
    gmsh.logger.start()
    try:
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
    except Exception as exc:
        if type(exc) is not Exception:     # gmsh's API raises bare Exception; anything else (a
            raise                          # time limit signalled into a worker) is not a mesh failure
        return str(exc)
    finally:
        said = [m for m in gmsh.logger.get() if m.startswith("Error")][-2:]
        gmsh.logger.stop()
    elements = [gmsh.model.mesh.getElements(3, v) for v in volumes]
    if any(list(types) != [11] for types, _, _ in elements):
        return f"element types {[list(e[0]) for e in elements]} ({' '.join(said)})"
    tags, coords, _ = gmsh.model.mesh.getNodes()
    pos = np.zeros(int(tags.max()) + 1, np.int64)
    pos[tags] = np.arange(len(tags))
    tets = [pos[np.asarray(conn[0], np.int64)].reshape(-1, 10) for _, _, conn in elements]
    region = np.concatenate([np.full(len(t), r, np.int8) for r, t in enumerate(tets)])
    return coords.reshape(-1, 3), np.vstack(tets), region


def _straighten_inverted(nodes: NDArray[np.float64], tets: NDArray[np.int64], resolution: str,
                         min_ratio: float = 0.1) -> tuple[NDArray[np.float64], int]:
    """Move the edge nodes of badly curved elements to their edge midpoints.

    An element is bad where min detJ over CHECK_POINTS is below ``min_ratio`` times the
    straight-sided detJ (6 x volume of its vertex tetrahedron). Straight-sided elements with a
    positive vertex volume have a constant positive Jacobian, so this always terminates.
    """
    nodes = nodes.copy()
    edges = np.array([[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]])
    fixed = np.zeros(len(tets), bool)
    for _ in range(10):
        v = nodes[tets[:, :4]]
        lin = np.einsum("mi,mi->m", np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), v[:, 3] - v[:, 0])
        if np.any(lin <= 0):
            raise MeshingError(f"'{resolution}': {np.sum(lin <= 0)} tetrahedra with non-positive vertex "
                               "volume", stage="mesh")
        bad = tet10_jacobians(nodes, tets).min(1) < min_ratio * lin
        if not np.any(bad):
            return nodes, int(fixed.sum())
        fixed |= bad
        mid = tets[bad][:, 4:]
        nodes[mid] = 0.5 * (nodes[tets[bad][:, edges[:, 0]]] + nodes[tets[bad][:, edges[:, 1]]])
    raise MeshingError(f"'{resolution}': could not untangle curved tetrahedra", stage="mesh")


def _boundary_faces(tets: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Outward triangle6 faces used by one tetrahedron only (f, 6), and their tet index (f,)."""
    faces = tets[:, TET_FACES].reshape(-1, 6)
    key = np.sort(faces[:, :3], axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = np.flatnonzero(cnt[inv.ravel()] == 1)
    return faces[once], once // 4


def _orient_outward(nodes: NDArray[np.float64], faces: NDArray[np.int64], tets: NDArray[np.int64],
                    owner: NDArray[np.int64], local: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flip faces whose right-hand normal points towards their tet's opposite vertex."""
    p = nodes[faces[:, :3]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    opp = nodes[tets[owner, TET_FACE_OPPOSITE[local]]]
    inward = np.einsum("fi,fi->f", n, opp - p[:, 0]) > 0
    out = faces.copy()
    out[inward] = faces[inward][:, FLIP_TRI6]
    return out


def _surface_components(faces: NDArray[np.int64], n_nodes: int) -> NDArray[np.int64]:
    """Connected-component label (f,) of each face (faces sharing a vertex are connected)."""
    rows = np.repeat(np.arange(len(faces)), 3)
    inc = coo_matrix((np.ones(rows.size), (rows, faces[:, :3].ravel())), shape=(len(faces), n_nodes)).tocsr()
    _, lab = connected_components(inc @ inc.T, directed=False)
    return lab


def point_segment_distance(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distances (n, s) from points p (n, 3) to segments a-b (s, 3) and the parameter t (n, s)."""
    ab = b - a
    t = np.clip(np.einsum("nsi,si->ns", p[:, None] - a[None], ab) / np.einsum("si,si->s", ab, ab), 0.0, 1.0)
    d = np.linalg.norm(p[:, None] - (a[None] + t[..., None] * ab[None]), axis=2)
    return d, t


def classify_skin(points: NDArray[np.float64], region: NDArray[np.int8], lay: geo.Layout
                  ) -> tuple[NDArray[np.int8], NDArray[np.int16]]:
    """Skin group and bone id of surface points (n, 3) mm.

    Hand points: the segment whose surface is nearest (capsule distance to the axis minus the
    tissue radius; the palm by its elliptic section); arm points: the nearest segment axis.
    """
    segs = lay.segments
    a = np.array([s.start for s in segs])
    b = np.array([s.end for s in segs])
    d, t = point_segment_distance(points, a, b)
    r0 = np.array([s.r_start for s in segs])
    r1 = np.array([s.r_end for s in segs])
    surf = d - (r0 + t * (r1 - r0))
    palm = BONES.index("palm")
    surf[:, palm] = geo.palm_sdf(points, lay.palm)
    seg_region = np.array([s.region for s in segs])
    score = np.where(region[:, None] == geo.ARM, d, surf)
    score[seg_region[None, :] != region[:, None]] = np.inf
    bone = np.argmin(score, axis=1)
    group = np.array([s.group for s in segs], np.int8)[bone]
    return group, bone.astype(np.int16)


def _assemble(lay: geo.Layout, raw: RawMesh, resolution: str) -> HandArmMesh:
    """Skin, bones, joints, landmarks from the raw mesh; convert to metres."""
    nodes, tets = raw.nodes, raw.tets
    faces, owner = _boundary_faces(tets)
    key_local = _face_local_index(tets, faces, owner)
    faces = _orient_outward(nodes, faces, tets, owner, key_local)
    lab = _surface_components(faces, len(nodes))
    n_comp = lab.max() + 1
    if n_comp != 1 + len(BONES):
        raise MeshingError(f"'{resolution}': tissue boundary has {n_comp} closed surfaces, expected "
                           f"{1 + len(BONES)} (skin + one hole per bone)", stage="mesh")
    area = np.linalg.norm(np.cross(nodes[faces[:, 1]] - nodes[faces[:, 0]],
                                   nodes[faces[:, 2]] - nodes[faces[:, 0]]), axis=1)
    comp_area = np.bincount(lab, area)
    skin_comp = int(np.argmax(comp_area))
    holes = [c for c in range(n_comp) if c != skin_comp]
    centroids = np.array([nodes[np.unique(faces[lab == c, :3])].mean(0) for c in holes])
    bone_c = np.array([bs.centroid for bs in raw.bones])
    match = np.argmin(np.linalg.norm(centroids[:, None] - bone_c[None], axis=2), axis=1)
    if len(set(match.tolist())) != len(BONES):
        raise MeshingError(f"'{resolution}': bone holes do not match the bones one to one", stage="mesh")

    outer = faces[lab == skin_comp]
    outer_owner = owner[lab == skin_comp]
    u, top = lay.arm.upper_dir, lay.arm.top
    on_cut = np.all(np.abs((nodes[outer[:, :3]] - top) @ u) < 1e-3, axis=1)
    skin, skin_owner = outer[~on_cut], outer_owner[~on_cut]
    ground = np.unique(outer[on_cut])
    if ground.size == 0:
        raise MeshingError(f"'{resolution}': no shoulder cut face found", stage="mesh")
    group, sbone = classify_skin(nodes[skin[:, :3]].mean(1), raw.region[skin_owner], lay)

    bones = []
    for i, name in enumerate(BONES):
        c = holes[int(np.flatnonzero(match == i)[0])]
        bs = raw.bones[i]
        bones.append(Bone(name, bs.centroid * MM, bs.volume * MM ** 3, bs.inertia * MM ** 5,
                          np.unique(faces[lab == c])))
    joints = tuple(Joint(j.name, j.kind, j.type, j.parent, j.child, j.centre * MM, j.axes) for j in lay.joints)
    landmarks = _landmarks(nodes, skin, sbone, lay)
    vol = tet10_volumes(nodes, tets)
    seg_vol = _segment_tissue_volumes(nodes, tets, raw.region, vol, lay)
    mesh = HandArmMesh(
        nodes=nodes * MM, tets=tets, tet_region=raw.region, skin_tris=skin, skin_group=group, skin_bone=sbone,
        bones=tuple(bones), joints=joints,
        handle=HandleGeometry(np.zeros(3), np.array([0.0, 1.0, 0.0]), lay.handle_radius * MM, lay.handle_length * MM),
        ground_nodes=ground, landmarks=landmarks,
        segment_radius_m=np.array([_segment_radius(s, lay) for s in lay.segments]) * MM,
        segment_axis_m=np.array([[s.start, s.end] for s in lay.segments]) * MM,
        interference_m=lay.interference * MM, resolution=resolution,
        info={"tissue_volume_m3": {"hand_tissue": float(vol[raw.region == geo.HAND].sum() * MM ** 3),
                                   "arm_tissue": float(vol[raw.region == geo.ARM].sum() * MM ** 3)},
              "segment_tissue_volume_m3": seg_vol, "straightened_tets": raw.straightened})
    _freeze(mesh)
    return mesh


def _face_local_index(tets: NDArray[np.int64], faces: NDArray[np.int64], owner: NDArray[np.int64]) -> NDArray[np.int64]:
    """Which of the 4 TET_FACES of its owner each boundary face is (f,)."""
    cand = tets[owner][:, TET_FACES[:, :3]]                         # (f, 4, 3)
    same = np.all(np.sort(cand, axis=2) == np.sort(faces[:, None, :3], axis=2), axis=2)
    return np.argmax(same, axis=1)


def _segment_radius(s: geo.Segment, lay: geo.Layout) -> float:
    """Outer tissue radius for self-contact capsules (palm: half thickness at the knuckles)."""
    if s.name == "palm":
        return lay.palm.knuckle_semi_axes[1]
    return 0.5 * (s.r_start + s.r_end)


def _segment_tissue_volumes(nodes: NDArray[np.float64], tets: NDArray[np.int64], region: NDArray[np.int8],
                            vol: NDArray[np.float64], lay: geo.Layout) -> dict[str, float]:
    """Tissue volume (m^3) per arm segment (tets by nearest segment axis) and of the whole hand."""
    cen = nodes[tets[:, :4]].mean(1)
    arm = region == geo.ARM
    idx = [BONES.index(n) for n in ("shoulder", "upper_arm", "forearm")]
    a = np.array([lay.segments[i].start for i in idx])
    b = np.array([lay.segments[i].end for i in idx])
    d, _ = point_segment_distance(cen[arm], a, b)
    near = np.argmin(d, axis=1)
    out = {BONES[i]: float(vol[arm][near == k].sum() * MM ** 3) for k, i in enumerate(idx)}
    out["hand"] = float(vol[~arm].sum() * MM ** 3)
    return out


def _landmarks(nodes: NDArray[np.float64], skin: NDArray[np.int64], sbone: NDArray[np.int16],
               lay: geo.Layout) -> dict[str, tuple[int, int]]:
    """Nearest skin node (on a face of the intended segment) to each landmark target."""
    out = {}
    for name, (target, bone) in lay.landmark_targets.items():
        cand = np.unique(skin[sbone == bone])
        if cand.size == 0:
            raise MeshingError(f"no skin faces on segment {BONES[bone]} for landmark {name}", stage="mesh")
        out[name] = (int(cand[np.argmin(np.linalg.norm(nodes[cand] - target, axis=1))]), int(bone))
    return out


def _freeze(mesh: HandArmMesh) -> None:
    """Make the cached mesh's arrays read-only so callers cannot alter the shared copy."""
    for arr in (mesh.nodes, mesh.tets, mesh.tet_region, mesh.skin_tris, mesh.skin_group, mesh.skin_bone,
                mesh.ground_nodes, mesh.segment_radius_m, mesh.segment_axis_m):
        arr.flags.writeable = False
    for b in mesh.bones:
        for arr in (b.centroid_m, b.inertia_m5, b.tied_nodes):
            arr.flags.writeable = False
    for j in mesh.joints:
        j.centre_m.flags.writeable = False
        j.axes.flags.writeable = False
