"""VTU export of the hand-arm model and its fields for ParaView (meshio).

The file holds the **reference configuration** (``HandArmMesh.nodes``, the gripping posture as
meshed) with the displacement as the point field ``displacement``: ParaView's "Warp By Vector"
on it (scale 1) shows the deformed state, and the undeformed geometry stays available.

Two cell blocks: the tissue as ``tetra10`` (block 0) and the skin as ``triangle6`` (block 1),
both in VTK node order (``solver/handarm.py``). VTU cell data are per block, so every cell field
has a value on both blocks: a field given per tetrahedron is padded on the skin block, one given
per skin triangle on the tetra block, with NaN for floating-point fields and -1 for integer
ones. Always written: ``tissue_region`` (index into ``TISSUE_REGIONS``, -1 on skin),
``skin_group`` (index into ``SKIN_GROUPS``, -1 on tetrahedra) and ``skin_bone`` (bone id of the
skin face, -1 on tetrahedra).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import meshio
import numpy as np
from numpy.typing import NDArray

from solver.errors import InvalidModelError
from solver.handarm import HandArmMesh


def _two_blocks(name: str, values: NDArray, n_tets: int, n_tris: int) -> list[NDArray]:
    """A cell field given on one block, as [tetra values, triangle values] with padding.

    ``values`` (n_tets, ...) or (n_tris, ...); trailing dimensions are flattened to components.
    """
    values = np.asarray(values)
    flat = values.reshape(len(values), -1) if values.ndim > 1 else values
    if len(values) == n_tets:
        on_tets = True
    elif len(values) == n_tris:
        on_tets = False
    else:
        raise InvalidModelError(f"cell field {name!r} has {len(values)} rows; the model has "
                                f"{n_tets} tetrahedra and {n_tris} skin triangles", stage="export")
    dtype = flat.dtype if np.issubdtype(flat.dtype, np.floating) else np.dtype(np.int32)
    other = np.full((n_tris if on_tets else n_tets,) + flat.shape[1:],
                    np.nan if dtype.kind == "f" else -1, dtype)
    return [flat.astype(dtype), other] if on_tets else [other, flat.astype(dtype)]


def write_vtu(mesh: HandArmMesh, displacement_m: NDArray[np.float64],
              point_data: dict[str, NDArray], cell_data: dict[str, NDArray]) -> bytes:
    """The model as VTU bytes: reference nodes, tetra10 + triangle6 blocks, fields.

    ``displacement_m`` (n, 3) nodal displacement (m); ``point_data`` name -> (n, ...) nodal fields
    (e.g. ``contact_pressure_kpa`` (n,)); ``cell_data`` name -> (m, ...) per tetrahedron (e.g.
    ``log_strain`` (m,); a tensor field (m, 3, 3) is flattened to 9 components) or (s, ...) per
    skin triangle.
    """
    n, m, s = len(mesh.nodes), len(mesh.tets), len(mesh.skin_tris)
    disp = np.asarray(displacement_m, dtype=float)
    if disp.shape != (n, 3):
        raise InvalidModelError(f"displacement has shape {disp.shape}, expected ({n}, 3)",
                                stage="export")
    points: dict[str, NDArray] = {"displacement": disp}
    for name, values in point_data.items():
        values = np.asarray(values)
        if len(values) != n:
            raise InvalidModelError(f"point field {name!r} has {len(values)} rows; the model "
                                    f"has {n} nodes", stage="export")
        points[name] = values.reshape(n, -1) if values.ndim > 1 else values
    cells: dict[str, list[NDArray]] = {
        "tissue_region": [np.asarray(mesh.tet_region, np.int32), np.full(s, -1, np.int32)],
        "skin_group": [np.full(m, -1, np.int32), np.asarray(mesh.skin_group, np.int32)],
        "skin_bone": [np.full(m, -1, np.int32), np.asarray(mesh.skin_bone, np.int32)],
    }
    for name, values in cell_data.items():
        cells[name] = _two_blocks(name, values, m, s)
    out = meshio.Mesh(np.asarray(mesh.nodes, float),
                      [("tetra10", np.asarray(mesh.tets)), ("triangle6", np.asarray(mesh.skin_tris))],
                      point_data=points, cell_data=cells)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.vtu"
        meshio.write(path, out, file_format="vtu")
        return path.read_bytes()


def read_vtu(data: bytes) -> meshio.Mesh:
    """Parse VTU bytes (as written by ``write_vtu``) with meshio."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.vtu"
        path.write_bytes(data)
        return meshio.read(path, file_format="vtu")
