"""The meshed hand-arm model as the solver stages see it: arrays in SI, in the model frame.

Model frame (ISO 5349-1 basicentric axes at the handle, MODEL.md 4.2): origin on the handle
axis at mid-length; ``y`` along the handle axis; ``z`` along the forearm, positive from the
hand towards the elbow; ``x = y cross z``, normal to the palm.

Element node orders are VTK's (= Abaqus/CalculiX C3D10 and STRI65/CPS6 orders):
tetra10 vertices 0-3 then edge nodes (0,1) (1,2) (2,0) (0,3) (1,3) (2,3);
triangle6 vertices 0-2 then edge nodes (0,1) (1,2) (2,0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

TISSUE_REGIONS = ("hand_tissue", "arm_tissue")
"""Index into this tuple is ``HandArmMesh.tet_region``."""

SKIN_GROUPS = ("thumb", "index", "middle", "ring", "little", "palm", "arm")
"""Index into this tuple is ``HandArmMesh.skin_group``: the contact surfaces of MODEL.md 1."""

BONES = ("shoulder", "upper_arm", "forearm", "palm",
         "thumb_metacarpal", "thumb_proximal", "thumb_distal",
         "index_proximal", "index_middle", "index_distal",
         "middle_proximal", "middle_middle", "middle_distal",
         "ring_proximal", "ring_middle", "ring_distal",
         "little_proximal", "little_middle", "little_distal")
"""Rigid bones, one per segment; index into this tuple is a bone id."""


@dataclass(frozen=True)
class Bone:
    """A rigid bone (MODEL.md 1): the tissue nodes on its surface move with it.

    ``volume_m3`` and ``inertia_m5`` (second moment of volume about ``centroid_m``, shape (3, 3))
    are of the bone solid; multiplied by bone density they give mass and inertia.
    """

    name: str
    centroid_m: NDArray[np.float64]          # (3,)
    volume_m3: float
    inertia_m5: NDArray[np.float64]          # (3, 3) int (|r|^2 I - r r^T) dV about centroid
    tied_nodes: NDArray[np.int64]            # (k,) indices into HandArmMesh.nodes


@dataclass(frozen=True)
class Joint:
    """A joint between two bones at ``centre_m`` (MODEL.md 3).

    ``axes[0]`` is the flexion axis (unit, model frame, right-hand rule: a positive rotation of
    the child about it closes the finger/flexes); ``axes`` is a right-handed orthonormal frame
    (3, 3), rows are axes. A hinge rotates about ``axes[0]`` only; a universal joint about all
    three. ``kind``: 'dip' | 'pip' | 'mcp' (fingers), 'thumb_ip' | 'thumb_mcp' | 'thumb_cmc',
    'wrist', 'elbow', 'shoulder'.
    """

    name: str                                # e.g. "index_pip"
    kind: str
    type: Literal["hinge", "universal"]
    parent: int                              # bone id (proximal)
    child: int                               # bone id (distal)
    centre_m: NDArray[np.float64]            # (3,)
    axes: NDArray[np.float64]                # (3, 3)


@dataclass(frozen=True)
class HandleGeometry:
    """Rigid cylinder: axis through ``centre_m`` along ``axis`` (unit), radius, length."""

    centre_m: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius_m: float
    length_m: float


@dataclass(frozen=True)
class HandArmMesh:
    """Quadratic tetrahedral mesh of the soft tissue with skin, bones, joints and landmarks.

    Shapes: ``nodes`` (n, 3) metres, reference configuration (already in the gripping posture,
    fingers with ``interference_m`` of initial overlap with the handle); ``tets`` (m, 10);
    ``tet_region`` (m,) index into TISSUE_REGIONS; ``skin_tris`` (s, 6) outer surface with
    outward normals by the right-hand rule on vertices 0,1,2; ``skin_group`` (s,) index into
    SKIN_GROUPS; ``skin_bone`` (s,) id of the bone whose segment the face covers.
    ``ground_nodes`` are the shoulder-end nodes held by the ground springs.
    ``landmarks`` name points on the skin (output points of MODEL.md 4.2 and more): name ->
    (node index on the skin, bone id the point is read on).
    """

    nodes: NDArray[np.float64]
    tets: NDArray[np.int64]
    tet_region: NDArray[np.int8]
    skin_tris: NDArray[np.int64]
    skin_group: NDArray[np.int8]
    skin_bone: NDArray[np.int16]
    bones: tuple[Bone, ...]
    joints: tuple[Joint, ...]
    handle: HandleGeometry
    ground_nodes: NDArray[np.int64]
    landmarks: dict[str, tuple[int, int]]
    segment_radius_m: NDArray[np.float64]   # (len(BONES),) outer tissue radius of each segment
    segment_axis_m: NDArray[np.float64]     # (len(BONES), 2, 3) start/end points of each segment axis
    interference_m: float
    resolution: str
    info: dict[str, object] = field(default_factory=dict)  # anthropometry used, sources, gmsh stats
