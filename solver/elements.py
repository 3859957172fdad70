"""Quadratic isoparametric elements: tetra10 (solid) and triangle6 (skin membrane).

Node orders are VTK's (``solver/handarm.py``): tetra10 vertices 0-3 then edge nodes on
``TET10_EDGES``; triangle6 vertices 0-2 then edge nodes on ``TRI6_EDGES``. Reference
coordinates: tetra ``xi = (xi, eta, zeta)`` with barycentric ``l0 = 1 - xi - eta - zeta,
l1 = xi, l2 = eta, l3 = zeta`` (reference volume 1/6); triangle ``xi = (xi, eta)`` with
``l0 = 1 - xi - eta`` (reference area 1/2). Quadratic Lagrange functions in barycentrics:
vertex ``N_i = l_i (2 l_i - 1)``, edge ``N_ij = 4 l_i l_j`` (Zienkiewicz & Taylor, ch. 8).

Quadrature weights are for the reference cell (they sum to 1/6 and 1/2).
"""

from __future__ import annotations

from itertools import permutations

import numpy as np
from numpy.typing import NDArray

from solver.errors import InvalidModelError

TET10_EDGES = ((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3))
"""Vertex pairs of tetra10 edge nodes 4..9 (VTK / Abaqus C3D10 order)."""

TRI6_EDGES = ((0, 1), (1, 2), (2, 0))
"""Vertex pairs of triangle6 edge nodes 3..5 (VTK / Abaqus STRI65 order)."""


def _barycentric(xi: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Barycentrics (q, d+1) of points xi (q, d) and their constant gradients (d+1, d)."""
    d = xi.shape[1]
    lam = np.concatenate([1.0 - xi.sum(axis=1, keepdims=True), xi], axis=1)
    dlam = np.vstack([-np.ones((1, d)), np.eye(d)])
    return lam, dlam


def _quadratic_shape(xi: NDArray[np.float64], edges: tuple[tuple[int, int], ...]
                     ) -> NDArray[np.float64]:
    """Quadratic Lagrange functions (q, nv + ne) on a simplex with the given edge list."""
    lam, _ = _barycentric(np.atleast_2d(xi))
    i, j = np.array(edges).T
    return np.concatenate([lam * (2.0 * lam - 1.0), 4.0 * lam[:, i] * lam[:, j]], axis=1)


def _quadratic_gradients(xi: NDArray[np.float64], edges: tuple[tuple[int, int], ...]
                         ) -> NDArray[np.float64]:
    """Reference gradients (q, nv + ne, d) of the quadratic Lagrange functions."""
    lam, dlam = _barycentric(np.atleast_2d(xi))
    i, j = np.array(edges).T
    vertex = (4.0 * lam - 1.0)[:, :, None] * dlam[None, :, :]
    edge = 4.0 * (lam[:, i, None] * dlam[None, j, :] + lam[:, j, None] * dlam[None, i, :])
    return np.concatenate([vertex, edge], axis=1)


def tet10_shape(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """tetra10 shape functions N (q, 10) at reference points xi (q, 3)."""
    return _quadratic_shape(xi, TET10_EDGES)


def tet10_shape_gradients(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """tetra10 reference gradients dN/dxi (q, 10, 3) at reference points xi (q, 3)."""
    return _quadratic_gradients(xi, TET10_EDGES)


def tri6_shape(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """triangle6 shape functions N (q, 6) at reference points xi (q, 2)."""
    return _quadratic_shape(xi, TRI6_EDGES)


def tri6_shape_gradients(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """triangle6 reference gradients dN/dxi (q, 6, 2) at reference points xi (q, 2)."""
    return _quadratic_gradients(xi, TRI6_EDGES)


def _symmetric_orbits(orbits: list[tuple[tuple[float, ...], float]]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points (q, d) and weights (q,) from barycentric orbit generators (lam, weight).

    Every distinct permutation of each barycentric tuple is a point with that weight; the
    reference coordinates are the barycentrics without l0.
    """
    points, weights = [], []
    for lam, w in orbits:
        for perm in sorted(set(permutations(lam))):
            points.append(perm[1:])
            weights.append(w)
    return np.array(points, dtype=float), np.array(weights, dtype=float)


def tet_quadrature(degree: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tetrahedron rule exact for polynomials of ``degree``: points (q, 3), weights (q,).

    degree 2: 4 points, a = (5 - sqrt 5)/20 (the C3D10 stiffness rule; exact for B^T D B of a
    straight-sided tetra10). degree 5: 14 points, all weights positive (Walkington 2000 /
    Keast), for the consistent mass N_a N_b (degree 4) also on curved elements.
    """
    if degree <= 2:
        a = (5.0 - np.sqrt(5.0)) / 20.0
        return _symmetric_orbits([((1.0 - 3.0 * a, a, a, a), 1.0 / 24.0)])
    if degree <= 5:
        a1, a2, a3 = 0.0927352503108912, 0.3108859192633006, 0.4544962958743504
        return _symmetric_orbits([
            ((1.0 - 3.0 * a1, a1, a1, a1), 0.01224884051939366),
            ((1.0 - 3.0 * a2, a2, a2, a2), 0.01878132095300264),
            ((a3, a3, 0.5 - a3, 0.5 - a3), 0.007091003462846911),
        ])
    raise ValueError(f"no tetrahedron rule of degree {degree} (have 2 and 5)")


def tri_quadrature(degree: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Triangle rule exact for polynomials of ``degree``: points (q, 2), weights (q,).

    degree 2: 3 points (1/6, 1/6, 2/3), the STRI65/CPS6 stiffness rule. degree 4: 6 points
    (Dunavant 1985), for the consistent membrane mass.
    """
    if degree <= 2:
        return _symmetric_orbits([((2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0), 1.0 / 6.0)])
    if degree <= 4:
        a1, a2 = 0.445948490915964886, 0.091576213509770743
        return _symmetric_orbits([
            ((1.0 - 2.0 * a1, a1, a1), 0.5 * 0.223381589678011466),
            ((1.0 - 2.0 * a2, a2, a2), 0.5 * 0.109951743655321868),
        ])
    raise ValueError(f"no triangle rule of degree {degree} (have 2 and 4)")


def solid_jacobians(node_coords: NDArray[np.float64], dn_dxi: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse Jacobians and their determinants of solid elements at quadrature points.

    node_coords (m, k, 3) element nodes; dn_dxi (q, k, 3) reference gradients. Returns
    (dX/dxi)^-1 (q, m, 3, 3), so that dN/dX = dN/dxi (dX/dxi)^-1, and det(dX/dxi) (q, m)
    (positive). Raises InvalidModelError for an inverted or degenerate element.
    """
    jac = np.einsum("mai,qaj->qmij", node_coords, dn_dxi)
    det = np.linalg.det(jac)
    _require_positive(det, "tetra10 reference Jacobian <= 0 (inverted or degenerate element)")
    return np.linalg.inv(jac), det


def surface_frames(node_coords: NDArray[np.float64], dn_dxi: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Local orthonormal in-plane reference basis of surface elements at quadrature points.

    node_coords (m, k, 3); dn_dxi (q, k, 2). With A = dX/dxi (3 x 2), the basis is
    e1 = A_1/|A_1|, n = A_1 x A_2 / |A_1 x A_2|, e2 = n x e1. Returns the basis E = [e1 e2]
    (q, m, 3, 2), the inverse of the in-plane Jacobian J2 = E^T A (q, m, 2, 2), so that
    dN/dY = dN/dxi J2^-1 in that basis, and the area Jacobian det J2 = |A_1 x A_2| (q, m).
    Since A = E J2 on the surface, dX/dY = E. Raises InvalidModelError for a degenerate
    element (zero area Jacobian).
    """
    a = np.einsum("mai,qaj->qmij", node_coords, dn_dxi)
    normal = np.cross(a[..., 0], a[..., 1])
    area = np.linalg.norm(normal, axis=-1)
    _require_positive(area, "triangle6 area Jacobian is zero (degenerate skin element)")
    e1 = a[..., 0] / np.linalg.norm(a[..., 0], axis=-1, keepdims=True)
    e2 = np.cross(normal / area[..., None], e1)
    basis = np.stack([e1, e2], axis=-1)
    j2 = np.einsum("qmia,qmib->qmab", basis, a)
    return basis, np.linalg.inv(j2), area


def _require_positive(values: NDArray[np.float64], what: str) -> None:
    """Raise InvalidModelError if any of ``values`` (q, m) is <= 0, naming the element."""
    if values.size and values.min() <= 0.0:
        worst = int(np.unravel_index(np.argmin(values), values.shape)[1])
        raise InvalidModelError(f"{what}: element {worst}, value {values.min():.3g}",
                                stage="assembly", element=worst)
