"""Contact of the skin with the rigid handle (Coulomb friction) and self-contact of the hand.

MODEL.md 4.1 asks for surface-to-surface contact of the skin with the handle, Coulomb friction
0.5, and self-contact so fingers do not pass through each other; NUMERICS.md "Contact" suggests
the approach taken here.

Handle (``CylinderContact``): a rigid analytic cylinder of finite length (``HandleGeometry``).
At every quadrature point of every skin face (triangle6, VTK order, 6-point degree-4 Dunavant
rule) the gap is ``g = |x_perp| - R + offset`` with ``x_perp`` the part of ``x - c`` normal to
the axis, and the contact normal is the radial unit vector ``n = x_perp/|x_perp|`` (from the
axis outwards). Points whose axial coordinate lies beyond ``+-L/2`` are not in contact.

- Normal: one pressure per face from the face's mean gap (a mortar-type weak constraint with a
  piecewise-constant multiplier), augmented-Lagrangian penalty

      g_s = (1/A_s) sum_q g dA,   p_s = max(0, lambda_s - eps_n g_s)          (C1)

  (sums over the face's points within the handle's length, ``A_s`` their area); ``augment`` is
  the Uzawa update ``lambda_s <- p_s``. One constraint per face, about one per two normal
  unknowns of the skin (a triangle6 surface has about two nodes per face), where the pointwise
  law (6 per face) over-constrained the surface: its Uzawa updates did not settle on the hand
  and its point peak had no limit (docs/contact.md).
- Friction: regularised Coulomb, trial ``t_tr = P (t_T^n - eps_t (x - x^n))`` with ``P = I - n n``,
  ``t_T^n`` and ``x^n`` the tangential traction and the point's position at the last ``commit``
  (the handle is fixed, so ``x - x^n`` is the displacement increment); stick if
  ``|t_tr| <= mu p_s`` else the return ``t_T = mu p_s t_tr/|t_tr|``, at each quadrature point.
- Traction on the skin ``t = p_s n + t_T`` at each point, integrated over the **current** area
  of the face at the quadrature point, ``dA = w_q |x_,xi x x_,eta|``; the tangent includes the
  derivative of that area, of the normal, of the face pressure (through ``g_s``: a rank-one
  block per face) and of the friction return (non-symmetric: area term, slip).

Sign conventions: ``force`` is the external force ON the skin nodes (add it to the right-hand
side: residual ``r = f_int(u) - f_ext - force(u)``); ``tangent = d force / d u`` (so the Newton
matrix is ``K_int - tangent``); ``harmonic_stiffness`` is a stiffness ``K_c`` (positive
semi-definite, add it to ``K``).

Self-contact (``SelfContact``): frictionless node-to-surface penalty between skin groups, each
triangle6 split into its 4 flat sub-triangles; see its docstring.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from solver.errors import ConvergenceError, InvalidModelError
from solver.handarm import HandleGeometry

# 6-point degree-4 rule on the reference triangle (Dunavant 1985), barycentric (L1, L2, L3);
# weights include the reference area 1/2.
_A1, _W1 = 0.445948490915965, 0.223381589678011
_A2, _W2 = 0.091576213509771, 0.109951743655322
_QP_BARY = np.array([[_A1, _A1, 1 - 2 * _A1], [_A1, 1 - 2 * _A1, _A1], [1 - 2 * _A1, _A1, _A1],
                     [_A2, _A2, 1 - 2 * _A2], [_A2, 1 - 2 * _A2, _A2], [1 - 2 * _A2, _A2, _A2]])
_QP_W = 0.5 * np.array([_W1, _W1, _W1, _W2, _W2, _W2])

# Flat sub-triangles of a triangle6 (VTK order), each with the orientation of (0, 1, 2).
_SUB_TRIANGLES = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])


def _triangle6_shape(bary: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Quadratic triangle shape functions at barycentric points (q, 3), VTK node order.

    Returns ``N``, ``dN/dxi``, ``dN/deta`` each (q, 6), with ``xi = L2``, ``eta = L3``.
    """
    l1, l2, l3 = bary.T
    n = np.stack([l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), l3 * (2 * l3 - 1),
                  4 * l1 * l2, 4 * l2 * l3, 4 * l3 * l1], axis=1)
    z = np.zeros_like(l1)
    dxi = np.stack([1 - 4 * l1, 4 * l2 - 1, z, 4 * (l1 - l2), 4 * l3, -4 * l3], axis=1)
    deta = np.stack([1 - 4 * l1, z, 4 * l3 - 1, -4 * l2, 4 * l2, 4 * (l1 - l3)], axis=1)
    return n, dxi, deta


def _sub_triangle_hats(bary: NDArray[np.float64]) -> NDArray[np.float64]:
    """Piecewise-linear hat functions of the 6 nodes on the 4 flat sub-triangles, (q, 6).

    Non-negative and summing to one: the weights that project point values to the nodes.
    """
    l1, l2, l3 = bary.T
    h = np.zeros((len(bary), 6))
    c0, c1, c2 = l1 >= 0.5, l2 >= 0.5, l3 >= 0.5
    mid = ~(c0 | c1 | c2)
    h[c0, 0], h[c0, 3], h[c0, 5] = 2 * l1[c0] - 1, 2 * l2[c0], 2 * l3[c0]
    h[c1, 1], h[c1, 3], h[c1, 4] = 2 * l2[c1] - 1, 2 * l1[c1], 2 * l3[c1]
    h[c2, 2], h[c2, 5], h[c2, 4] = 2 * l3[c2] - 1, 2 * l1[c2], 2 * l2[c2]
    h[mid, 3], h[mid, 4], h[mid, 5] = 1 - 2 * l3[mid], 1 - 2 * l1[mid], 1 - 2 * l2[mid]
    return h


_N, _DXI, _DETA = _triangle6_shape(_QP_BARY)
_HATS = _sub_triangle_hats(_QP_BARY)
_NN = np.einsum("qa,qb->qab", _N, _N)
_N_INV = np.linalg.inv(_N)          # positions at the 6 points -> the face's nodal positions


def _subdivision_centroids(m: int) -> NDArray[np.float64]:
    """Barycentrics (m*m, 3) of the centroids of the m*m congruent sub-triangles of a triangle."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up, down = i + j <= m - 1, i + j <= m - 2
    xi = np.r_[i[up] + 1 / 3, i[down] + 2 / 3] / m
    eta = np.r_[j[up] + 1 / 3, j[down] + 2 / 3] / m
    return np.column_stack([1 - xi - eta, xi, eta])


def _shape_weighted(v: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sum_q N_a(q) v(q) w(q)`` per face node, (s, 6, 3), from point vectors v (s, q, 3) and
    point weights w (s, q): the nodal integral of a traction-like field (w = dA)."""
    return np.einsum("qa,sqi,sq->sai", _N, v, w)


def _face_dofs(faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """Global dofs of each face's nodes, (s, 18), node-major ``3*node + comp``."""
    return (3 * faces[:, :, None] + np.arange(3)).reshape(len(faces), -1)


def _assemble_blocks(dofs: NDArray[np.int64], blocks: NDArray[np.float64],
                     ndof: int) -> sp.csr_matrix:
    """Sum element blocks (e, k, k) with dofs (e, k) into a (ndof, ndof) CSR matrix."""
    k = dofs.shape[1]
    rows = np.broadcast_to(dofs[:, :, None], (len(dofs), k, k)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (len(dofs), k, k)).ravel()
    return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(ndof, ndof)).tocsr()


def _rigid_translation(n_nodes: int) -> NDArray[np.float64]:
    """(3n, 3): column k is a unit translation of every node along axis k."""
    return np.tile(np.eye(3), (n_nodes, 1))


@dataclass(frozen=True)
class ContactResult:
    """Skin-handle contact at one displacement state. Shapes: s faces, q = 6 points per face.

    ``force`` (3n,) is the force ON the skin nodes (external-force sign); ``tangent`` (3n, 3n) is
    ``d force / d u`` (consistent; non-symmetric in slip and through the current-area term),
    assembled on first use from ``tangent_blocks`` (f, 18, 18), the blocks of the faces
    ``tangent_faces`` (f,) in contact, on the face dofs ``3 node + comp`` in node order
    (a caller with its own sparsity pattern scatters the blocks itself).
    ``face_pressure_pa`` (s,) and ``face_gap_m`` (s,) are ``p_s`` and ``g_s`` of Eq. (C1) (``inf``
    for a face wholly beyond the handle's ends); ``pressure_pa`` (s, q) is ``p_s`` at the face's
    points on the handle's length, ``gap_m`` (s, q) the pointwise gap.
    ``group_normal_force_n`` = sum of ``p_s A_s`` per skin group (N), ``group_normal_force_gradient``
    (n_groups, 3n) its derivative w.r.t. ``u``. ``stick`` is True at active points in stick.
    ``normal`` (s, q, 3) radial unit vectors, ``tangential_traction_pa`` (s, q, 3) the friction
    traction on the skin, ``active`` (s, q) points with ``p > 0``.
    """

    force: NDArray[np.float64]
    tangent_blocks: NDArray[np.float64]
    tangent_faces: NDArray[np.int64]
    tangent_dofs: NDArray[np.int64]
    n_dof: int
    face_pressure_pa: NDArray[np.float64]
    face_gap_m: NDArray[np.float64]
    pressure_pa: NDArray[np.float64]
    gap_m: NDArray[np.float64]
    qp_points_m: NDArray[np.float64]
    qp_area_m2: NDArray[np.float64]
    group_normal_force_n: NDArray[np.float64]
    group_normal_force_gradient: sp.csr_matrix
    group_area_m2: NDArray[np.float64]
    group_max_pressure_pa: NDArray[np.float64]
    stick: NDArray[np.bool_]
    active: NDArray[np.bool_]
    normal: NDArray[np.float64]
    tangential_traction_pa: NDArray[np.float64]

    @cached_property
    def tangent(self) -> sp.csr_matrix:
        """``d force / d u`` (3n, 3n) from ``tangent_blocks`` on ``tangent_dofs`` (f, 18)."""
        return _assemble_blocks(self.tangent_dofs, self.tangent_blocks, self.n_dof)


class CylinderContact:
    """Skin triangle6 faces against the rigid finite cylinder ``handle`` (module docstring).

    ``nodes`` (n, 3) reference positions; ``faces`` (s, 6) skin faces (VTK order, outward
    normals); ``face_group`` (s,) in ``[0, n_groups)``. ``penalty_pa_per_m`` is ``eps_n``,
    ``stick_penalty_pa_per_m`` is ``eps_t`` (default ``eps_n / 10``), ``friction_coefficient``
    ``mu`` (0 gives frictionless contact). The last converged state starts at ``u = 0`` with
    zero friction traction; the multipliers start at zero.
    """

    def __init__(self, nodes: NDArray[np.float64], faces: NDArray[np.int64],
                 face_group: NDArray[np.int64], n_groups: int, handle: HandleGeometry,
                 penalty_pa_per_m: float, friction_coefficient: float,
                 stick_penalty_pa_per_m: float | None = None) -> None:
        self.nodes = np.asarray(nodes, dtype=float)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.face_group = np.asarray(face_group, dtype=np.int64)
        self.n_groups = int(n_groups)
        if self.faces.ndim != 2 or self.faces.shape[1] != 6:
            raise InvalidModelError("skin faces must be triangle6, shape (s, 6)", stage="contact")
        if self.face_group.shape != (len(self.faces),) or (
                len(self.faces) and (self.face_group.min() < 0
                                     or self.face_group.max() >= self.n_groups)):
            raise InvalidModelError("face_group must be (s,) in [0, n_groups)", stage="contact")
        if penalty_pa_per_m <= 0 or friction_coefficient < 0 or (
                stick_penalty_pa_per_m is not None and stick_penalty_pa_per_m <= 0):
            raise InvalidModelError("contact penalties must be > 0 and friction >= 0",
                                    stage="contact")
        if handle.radius_m <= 0 or handle.length_m <= 0:
            raise InvalidModelError("handle radius and length must be > 0", stage="contact")
        self.handle = handle
        self.axis = np.asarray(handle.axis, float) / np.linalg.norm(handle.axis)
        self.centre = np.asarray(handle.centre_m, float)
        self.eps_n = float(penalty_pa_per_m)
        self.eps_t = float(stick_penalty_pa_per_m if stick_penalty_pa_per_m is not None
                           else 0.1 * penalty_pa_per_m)
        self.mu = float(friction_coefficient)
        self.dofs = _face_dofs(self.faces)
        self.ndof = 3 * len(self.nodes)
        self.multipliers = np.zeros(len(self.faces))
        self.t_old = np.zeros((len(self.faces), len(_QP_W), 3))
        self.x_old = np.einsum("qa,sai->sqi", _N, self.nodes[self.faces])

    # ----------------------------------------------------------------------------- geometry
    def _geometry(self, u: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Quadrature-point positions, surface tangents, current area and handle frame."""
        xe = self.nodes[self.faces] + np.asarray(u, float).reshape(-1, 3)[self.faces]
        xq = np.einsum("qa,sai->sqi", _N, xe)
        t1 = np.einsum("qa,sai->sqi", _DXI, xe)
        t2 = np.einsum("qa,sai->sqi", _DETA, xe)
        jv = np.cross(t1, t2)
        jn = np.linalg.norm(jv, axis=2)
        rel = xq - self.centre
        s_ax = rel @ self.axis
        xperp = rel - s_ax[..., None] * self.axis
        r = np.linalg.norm(xperp, axis=2)
        if not (np.all(jn > 0) and np.all(r > 0)):
            raise ConvergenceError("a skin face collapsed or a skin point reached the handle axis:"
                                   " the displacement iterate is not physical", stage="contact",
                                   collapsed_faces=int(np.sum(~(jn > 0).all(axis=1))),
                                   points_on_axis=int(np.sum(~(r > 0))))
        return {"xq": xq, "t1": t1, "t2": t2, "jhat": jv / jn[..., None], "dA": _QP_W * jn,
                "s_ax": s_ax, "r": r, "n": xperp / r[..., None]}

    def _area_gradient(self, geo: dict[str, NDArray]) -> NDArray[np.float64]:
        """d(dA)/du of each face node, (s, q, 6, 3): ``w (dN/dxi t2 x j + dN/deta j x t1)``."""
        a = np.cross(geo["t2"], geo["jhat"])
        b = np.cross(geo["jhat"], geo["t1"])
        return _QP_W[None, :, None, None] * (np.einsum("qb,sqj->sqbj", _DXI, a)
                                             + np.einsum("qb,sqj->sqbj", _DETA, b))

    # ----------------------------------------------------------------------------- evaluate
    def evaluate(self, u: NDArray[np.float64], offset_m: float = 0.0) -> ContactResult:
        """Contact force, consistent tangent and pressures at displacement ``u`` (n, 3).

        ``offset_m`` is added to the gap (a positive value withdraws the handle surface
        radially, a negative one presses it in without moving the skin). Tractions, tangents and gradients are computed on the
        faces in contact only (index ``f``). The pressure is one value per face, from the face's
        mean gap (module docstring, Eq. (C1)).
        """
        geo = self._geometry(u)
        gap = geo["r"] - self.handle.radius_m + offset_m
        inside = np.abs(geo["s_ax"]) <= 0.5 * self.handle.length_m
        w = geo["dA"] * inside                                       # dA over the handle's length
        area = w.sum(axis=1)                                         # A_s
        face_gap = np.divide((w * gap).sum(axis=1), area, out=np.full(len(area), np.inf),
                             where=area > 0)                         # g_s = int g dA / A_s
        face_p = np.where(area > 0, np.maximum(0.0, self.multipliers - self.eps_n * face_gap), 0.0)
        p = face_p[:, None] * inside
        active = p > 0.0
        f = np.flatnonzero(face_p > 0.0)
        sub = {key: val[f] for key, val in geo.items()}
        n, r, dA, pf, af = sub["n"], sub["r"], sub["dA"], p[f], active[f]
        nn = n[..., :, None] * n[..., None, :]
        proj_t = np.eye(3) - nn                                      # P = I - n n
        q_circ = proj_t - np.outer(self.axis, self.axis)             # Q = I - a a - n n
        t_f, d_t, dt_dp, stick_f = self._friction(f, sub["xq"], n, r, pf, af, proj_t, q_circ)
        traction = pf[..., None] * n + t_f
        d_trac = ((pf / r)[..., None, None] * q_circ + d_t) * af[..., None, None]
        force = np.bincount(self.dofs[f].ravel(),
                            weights=_shape_weighted(traction, dA).ravel(),
                            minlength=self.ndof)
        grad_a = self._area_gradient(sub) * af[..., None, None]
        dp = self._face_pressure_gradient(n, dA * af, area[f], gap[f] - face_gap[f, None], grad_a)
        dforce_dp = _shape_weighted(af[..., None] * n + dt_dp, dA)
        blocks = (self._tangent_blocks(dA, d_trac, traction, grad_a)
                  + np.einsum("sai,sbj->saibj", dforce_dp, dp).reshape(-1, 18, 18))
        gnf_grad = self._group_force_gradient(f, area[f, None, None] * dp
                                              + face_p[f, None, None] * grad_a.sum(axis=1))
        gnf = np.bincount(self.face_group, weights=face_p * area, minlength=self.n_groups)
        contact_area = np.bincount(self.face_group, weights=(geo["dA"] * active).sum(1),
                                   minlength=self.n_groups)
        pmax = np.zeros(self.n_groups)
        np.maximum.at(pmax, self.face_group[f], face_p[f])
        t_t = np.zeros_like(geo["xq"])
        t_t[f] = t_f
        stick = np.zeros_like(active)
        stick[f] = stick_f
        return ContactResult(force=force, tangent_blocks=blocks, tangent_faces=f,
                             tangent_dofs=self.dofs[f], n_dof=self.ndof, face_pressure_pa=face_p,
                             face_gap_m=face_gap, pressure_pa=p, gap_m=gap,
                             qp_points_m=geo["xq"], qp_area_m2=geo["dA"],
                             group_normal_force_n=gnf, group_normal_force_gradient=gnf_grad,
                             group_area_m2=contact_area, group_max_pressure_pa=pmax, stick=stick,
                             active=active, normal=geo["n"], tangential_traction_pa=t_t)

    def _face_pressure_gradient(self, n: NDArray, w: NDArray, area: NDArray, gap_dev: NDArray,
                                grad_a: NDArray) -> NDArray[np.float64]:
        """d p_s / d u_b (f, 6, 3) of the faces in contact: ``-eps_n d g_s/du_b`` with
        ``A_s d g_s/du_b = sum_q w_q N_b n_q + (g_q - g_s) d(dA_q)/du_b`` (``w`` = dA on the
        handle's length, ``gap_dev`` = g_q - g_s, ``grad_a`` zero off it)."""
        dg = (_shape_weighted(n, w) + np.einsum("sq,sqbj->sbj", gap_dev, grad_a)) / area[:, None, None]
        return -self.eps_n * dg

    def _friction(self, f: NDArray, xq: NDArray, n: NDArray, r: NDArray, p: NDArray,
                  active: NDArray, proj_t: NDArray,
                  q_circ: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Regularised Coulomb return mapping on faces ``f``: ``t_T``, ``d t_T / d x`` at fixed
        pressure (f, q, 3, 3), ``d t_T / d p`` (f, q, 3) and the stick mask.

        Trial ``t_tr = P v``, ``v = t_T^n - eps_t (x - x^n)``; ``d t_tr/dx = -eps_t P
        - (n.v/r) Q - (1/r) n (Q v)^T`` (``dn/dx = Q/r``). Slip: ``t_T = mu p m`` with
        ``m = t_tr/|t_tr|``, ``d t_T/dx = (mu p/|t_tr|)(I - m m) d t_tr/dx`` and
        ``d t_T/dp = mu m``; the pressure's own derivative is the caller's (face mean gap).
        """
        shape = p.shape
        if self.mu == 0.0:
            return (np.zeros(shape + (3,)), np.zeros(shape + (3, 3)), np.zeros(shape + (3,)),
                    np.zeros(shape, bool))
        v = self.t_old[f] - self.eps_t * (xq - self.x_old[f])
        nv = np.einsum("sqi,sqi->sq", n, v)
        t_tr = v - nv[..., None] * n
        qv = np.einsum("sqij,sqj->sqi", q_circ, v)
        d_tr = (-self.eps_t * proj_t - (nv / r)[..., None, None] * q_circ
                - n[..., :, None] * qv[..., None, :] / r[..., None, None])
        norm_tr = np.linalg.norm(t_tr, axis=2)
        stick = active & (norm_tr <= self.mu * p)
        slip = active & ~stick
        safe = np.where(slip, norm_tr, 1.0)
        m = t_tr / safe[..., None]
        mm = m[..., :, None] * m[..., None, :]
        d_slip = (self.mu * p / safe)[..., None, None] * np.einsum("sqij,sqjk->sqik",
                                                                    np.eye(3) - mm, d_tr)
        t_t = np.where(stick[..., None], t_tr, np.where(slip[..., None],
                                                         self.mu * p[..., None] * m, 0.0))
        d_t = np.where(stick[..., None, None], d_tr, np.where(slip[..., None, None], d_slip, 0.0))
        return t_t, d_t, np.where(slip[..., None], self.mu * m, 0.0), stick

    def _tangent_blocks(self, dA: NDArray, d_trac: NDArray, traction: NDArray,
                        grad_a: NDArray) -> NDArray[np.float64]:
        """Face blocks (f, 18, 18) of ``d force/du`` = sum_q N_a N_b dA (d t/dx) + N_a t (d dA/du_b)."""
        blocks = (np.einsum("qab,sqij->saibj", _NN, dA[..., None, None] * d_trac, optimize=True)
                  + np.einsum("sqai,sqbj->saibj", _N[None, :, :, None] * traction[:, :, None, :],
                              grad_a, optimize=True))
        return blocks.reshape(-1, 18, 18)

    def _group_force_gradient(self, f: NDArray, grad: NDArray) -> sp.csr_matrix:
        """d(sum p_s A_s per group)/du (n_groups, 3n) from the faces' ``d(p_s A_s)/du_b`` (f, 6, 3)."""
        g = grad.reshape(len(f), 18)
        rows = np.broadcast_to(self.face_group[f][:, None], g.shape)
        return sp.coo_matrix((g.ravel(), (rows.ravel(), self.dofs[f].ravel())),
                             shape=(self.n_groups, self.ndof)).tocsr()

    # ------------------------------------------------------------------------------- state
    def commit(self, result: ContactResult) -> None:
        """Accept ``result`` as the converged state: friction traction and point positions."""
        self.t_old = result.tangential_traction_pa.copy()
        self.x_old = result.qp_points_m.copy()

    def multiplier_change(self, result: ContactResult) -> float:
        """Largest change (Pa) the next Uzawa update would make to a multiplier at ``result``:
        zero where the constraint is met exactly (no penetration where the handle presses)."""
        return float(np.max(np.abs(result.face_pressure_pa - self.multipliers), initial=0.0))

    def augment(self, result: ContactResult) -> float:
        """Uzawa update ``lambda_s <- max(0, lambda_s - eps_n g_s)``; returns max change (Pa)."""
        change = self.multiplier_change(result)
        self.multipliers = result.face_pressure_pa.copy()
        return change

    def reset_multipliers(self) -> None:
        """Set every augmented-Lagrangian multiplier back to zero (pure penalty)."""
        self.multipliers = np.zeros_like(self.multipliers)

    # ------------------------------------------------------------------------ post-process
    def nodal_pressure(self, result: ContactResult) -> NDArray[np.float64]:
        """Pressure at the nodes (n,), Pa: average of the quadrature-point pressures weighted by
        ``dA`` times the flat sub-triangle hat function of the node; zero off the skin."""
        w = _HATS.T[None, :, :] * result.qp_area_m2[:, None, :]          # (s, 6, q)
        wp = (w * result.pressure_pa[:, None, :]).sum(2)
        num = np.bincount(self.faces.ravel(), weights=wp.ravel(), minlength=len(self.nodes))
        den = np.bincount(self.faces.ravel(), weights=w.sum(2).ravel(), minlength=len(self.nodes))
        return np.divide(num, den, out=np.zeros_like(num), where=den > 0)

    def face_mean(self, result: ContactResult, nodal: NDArray[np.float64]) -> NDArray[np.float64]:
        """Mean over each face (s,) of a nodal field ``nodal`` (n,) interpolated with the faces'
        shape functions, ``sum_q N_a v_a dA / sum_q dA`` on the current areas of ``result``:
        another solver's nodal contact pressure read as this one's face pressures."""
        w = np.einsum("qa,sq->sa", _N, result.qp_area_m2)
        return (w * np.asarray(nodal, float)[self.faces]).sum(axis=1) / result.qp_area_m2.sum(axis=1)

    def _face_samples(self, result: ContactResult, faces: NDArray[np.int64], spacing_m: float,
                      size_quantile: float = 1.0) -> tuple[NDArray, NDArray, NDArray]:
        """Sample the pressure of ``faces`` at the centroids of an m x m subdivision of each, m set
        so samples lie about ``spacing_m`` apart on the faces up to the ``size_quantile`` of their
        longest edges (2 <= m <= 16): the face's pressure ``p_s`` where the sample lies within the
        handle's length (0 beyond its ends), and each sample's current area. ``faces`` (f,) index
        the result's faces. Returns points (f, m*m, 3) m, pressure (f, m*m) Pa, area (f, m*m) m^2."""
        xe = np.einsum("ab,sbi->sai", _N_INV, result.qp_points_m[faces])
        edges = np.linalg.norm(xe[:, [1, 2, 0]] - xe[:, [0, 1, 2]], axis=2).max(axis=1)
        diam = float(np.quantile(edges, size_quantile)) if len(faces) else 0.0
        m = int(np.clip(np.ceil(diam / spacing_m), 2, 16))
        ns, dxi, deta = _triangle6_shape(_subdivision_centroids(m))
        xs = np.einsum("ka,sai->ski", ns, xe)
        on_handle = np.abs((xs - self.centre) @ self.axis) <= 0.5 * self.handle.length_m
        ps = result.face_pressure_pa[faces][:, None] * on_handle
        da = (0.5 / m**2) * np.linalg.norm(np.cross(np.einsum("ka,sai->ski", dxi, xe),
                                                    np.einsum("ka,sai->ski", deta, xe)), axis=2)
        return xs, ps, da

    def handle_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unit vectors ``e1, e2`` normal to the axis: ``e1`` is global +x projected off the axis
        (+z if the axis is along x), ``e2 = e1 x axis`` (= +z for the axis along +y)."""
        ref = np.array([1.0, 0, 0]) if abs(self.axis[0]) < 0.9 else np.array([0, 0, 1.0])
        e1 = ref - (ref @ self.axis) * self.axis
        e1 /= np.linalg.norm(e1)
        return e1, np.cross(e1, self.axis)

    def pressure_map(self, result: ContactResult, n_theta: int, n_y: int,
                     statistic: str = "mean") -> tuple[NDArray, NDArray, NDArray]:
        """Pressure on the unrolled handle surface: per cell, the mean over the part of it that
        skin in contact covers (``"mean"``), not the force over the whole cell that a pressure mat
        reads, so a cell the patch's edge crosses reads the pressure under the skin and the map
        integrates to more than the contact force (coarse 30 N grip, 72 x 60 cells: 68.7 N against
        45.9 N on all groups; docs/contact.md).

        ``theta`` (degrees, cell centres over [-180, 180)) is measured about the axis from ``e1``
        towards ``e2`` (``handle_frame``: from +x towards +z for the default handle along +y);
        ``y`` (mm, cell centres over [-L/2, L/2]) along the axis from the handle centre.
        Each face in contact is sampled at the centroids of an m x m subdivision (m chosen so the
        samples are three times finer than the cells), the pressure there being the face's
        ``p_s`` (0 beyond the handle's ends), and the weight the current area. ``statistic="mean"``: area-weighted average of the
        sampled pressure in the cell (cells no contacting face reaches read 0); ``"max"``: the
        largest sampled pressure in the cell. Cells smaller than the faces are thus filled by
        the faces under them instead of by isolated quadrature points.
        Returns ``theta_deg (n_theta,)``, ``y_mm (n_y,)``, ``pressure_kpa (n_y, n_theta)``.
        """
        if statistic not in ("mean", "max"):
            raise InvalidModelError(f"pressure_map statistic {statistic!r} is not 'mean' or 'max'",
                                    stage="post")
        half = 0.5 * self.handle.length_m
        cell_dims = (self.handle.radius_m * 2 * np.pi / n_theta, 2 * half / n_y)
        theta_c = -180.0 + (np.arange(n_theta) + 0.5) * 360.0 / n_theta
        y_c = 1e3 * (-half + (np.arange(n_y) + 0.5) * 2 * half / n_y)
        f = np.flatnonzero(result.active.any(axis=1))
        if len(f) == 0:
            return theta_c, y_c, np.zeros((n_y, n_theta))
        xs, ps, da = self._face_samples(result, f, min(cell_dims) / 3)
        ps = ps.ravel()
        e1, e2 = self.handle_frame()
        rel = xs - self.centre
        theta = np.degrees(np.arctan2(rel @ e2, rel @ e1)).ravel()
        it = np.clip(((theta + 180.0) / 360.0 * n_theta).astype(int), 0, n_theta - 1)
        iy = np.clip((((rel @ self.axis).ravel() + half) / (2 * half) * n_y).astype(int),
                     0, n_y - 1)
        cell = iy * n_theta + it
        if statistic == "mean":
            force = np.bincount(cell, weights=ps * da.ravel(), minlength=n_y * n_theta)
            area = np.bincount(cell, weights=da.ravel(), minlength=n_y * n_theta)
            vals = np.divide(force, area, out=np.zeros_like(force), where=area > 0)
        else:
            vals = np.zeros(n_y * n_theta)
            np.maximum.at(vals, cell, ps)
        return theta_c, y_c, 1e-3 * vals.reshape(n_y, n_theta)

    def group_force(self, result: ContactResult) -> NDArray[np.float64]:
        """Per skin group (n_groups, 3), N: the resultant ``sum_q (p n + t_T) dA`` of the
        tractions the handle exerts on the group's skin, pressure and friction.

        Where a patch wraps round the handle its normals spread, so ``|F|`` is less than the
        scalar ``group_normal_force_n``. ``F`` is what ccx's ``*CONTACT PRINT ... CF`` prints as
        a slave surface's total force, the like-for-like quantity of the cross-check
        (docs/calculix.md).
        """
        traction = result.pressure_pa[..., None] * result.normal + result.tangential_traction_pa
        out = np.zeros((self.n_groups, 3))
        np.add.at(out, self.face_group, np.einsum("sqi,sq->si", traction, result.qp_area_m2))
        return out

    def sensor_peak_pressure(self, result: ContactResult, diameter_m: float) -> NDArray[np.float64]:
        """Per skin group (n_groups,), Pa: the largest mean pressure over a disc of ``diameter_m``
        on that group's skin, as a pressure sensor of that size reads it.

        The point maximum (``group_max_pressure_pa``) follows the mesh where the pressure peaks
        sharply (docs/grip.md: -22 to +23 % between the two finest meshes); the mean over a disc
        converges. Faces of the group within reach of its contact are sampled as in
        ``pressure_map`` (each face's pressure, samples at most
        about ``diameter_m / 8`` apart but on the largest 10 % of faces); every sample with
        pressure is a candidate centre, and the mean is area-weighted over the group's samples
        within ``diameter_m / 2`` of it (in 3-D: on a skin curved less than the disc this is the
        disc). A group whose sampled field is zero everywhere reads 0. The disc covers the
        group's own skin only: at a group's edge it is cut off there (the mean of what the group
        presses), and a disc centred between two patches of one group is not tried.
        """
        if not diameter_m > 0.0:
            raise InvalidModelError(f"sensor diameter must be > 0, got {diameter_m} m", stage="post")
        radius = 0.5 * diameter_m
        peak = np.zeros(self.n_groups)
        hot = result.active.any(axis=1)
        if not hot.any():
            return peak
        centroid = result.qp_points_m.mean(axis=1)
        # a disc round a sample of a contact face reaches faces whose centroid lies within the
        # radius plus both faces' centroid-to-vertex distances (< 1.4 x centroid-to-point)
        reach = radius + 3.0 * np.linalg.norm(result.qp_points_m - centroid[:, None], axis=2).max()
        near = cKDTree(centroid[hot]).query(centroid, distance_upper_bound=reach)[0] < np.inf
        for g in np.unique(self.face_group[hot]):
            faces = np.flatnonzero(near & (self.face_group == g))
            xs, ps, da = (a.reshape(-1, *a.shape[2:]) for a in self._face_samples(result, faces, radius / 4, 0.9))
            centres = np.flatnonzero(ps > 0.0)
            if centres.size == 0:            # contact at isolated points only: the field reads 0
                continue
            pairs = cKDTree(xs[centres]).sparse_distance_matrix(cKDTree(xs), radius, output_type="ndarray")
            rows, cols = pairs["i"], pairs["j"]
            force = np.bincount(rows, weights=(ps * da)[cols], minlength=len(centres))
            area = np.bincount(rows, weights=da[cols], minlength=len(centres))
            peak[g] = np.max(force / area)
        return peak

    # --------------------------------------------------------------------------- harmonic
    def harmonic_stiffness(self, result: ContactResult, penalty_pa_per_m: float) -> sp.csr_matrix:
        """Contact stiffness ``K_c`` (3n, 3n) about ``result`` for the harmonic step.

        Every face in contact, in stick, held by one penalty ``eps = penalty_pa_per_m``: on its
        mean gap, ``(eps / A_s) D_a D_b^T`` with ``D_a = sum_q N_a n dA`` (Eq. (C1) linearised),
        and tangentially at its points, ``sum_q N_a N_b dA eps (I - n n^T)``; the geometry, area
        and normal of ``result`` frozen (the prestress terms ``p/r`` and ``d dA/du`` of
        ``tangent`` are left out); symmetric positive semi-definite (a stiffness: add it to K).
        """
        eps = float(penalty_pa_per_m)
        f = np.flatnonzero(result.face_pressure_pa > 0.0)
        n, dA = result.normal[f], (result.qp_area_m2 * result.active)[f]
        d = _shape_weighted(n, dA)
        normal = (eps / dA.sum(axis=1))[:, None, None, None, None] * np.einsum("sai,sbj->saibj", d, d)
        tangential = np.einsum("qab,sqij->saibj", _NN, eps * dA[..., None, None]
                               * (np.eye(3) - n[..., :, None] * n[..., None, :]), optimize=True)
        return _assemble_blocks(self.dofs[f], (normal + tangential).reshape(-1, 18, 18), self.ndof)

    def base_motion_load(self, result: ContactResult, penalty_pa_per_m: float) -> NDArray[np.float64]:
        """Load on the skin (3n, 3) per unit translation of the handle along x, y, z (N/m):
        ``K_c T`` with ``T`` the rigid translation of every node (``harmonic_stiffness``)."""
        k_c = self.harmonic_stiffness(result, penalty_pa_per_m)
        return np.asarray(k_c @ _rigid_translation(len(self.nodes)))


def _skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cross-product matrices (c, 3, 3) of vectors a (c, 3): ``skew(a) b = a x b``."""
    z = np.zeros(len(a))
    return np.stack([np.stack([z, -a[:, 2], a[:, 1]], 1), np.stack([a[:, 2], z, -a[:, 0]], 1),
                     np.stack([-a[:, 1], a[:, 0], z], 1)], axis=1)


def _gap_hessian(xt: NDArray, n: NDArray, m2: NDArray, gap: NDArray, bary: NDArray,
                 coef: NDArray) -> NDArray[np.float64]:
    """Hessian (c, 12, 12) of the signed distance ``g = (x_s - x_1) . n`` of a slave point to the
    plane of a flat triangle, w.r.t. (x_s, x_1, x_2, x_3).

    ``grad g = coef_i n`` with ``coef = (1, -xi_1, -xi_2, -xi_3)``, so
    ``hess = n (d coef_i/dx_j) + coef_i dn/dx_j``; ``dn/dx_2 = -P skew(e_2)/|m|``,
    ``dn/dx_3 = P skew(e_1)/|m|``, ``dn/dx_1 = -(dn/dx_2 + dn/dx_3)``; the barycentrics solve
    ``(E^T E) xi_23 = E^T (x_s - x_1)``, giving ``d xi_23 = A^-1 (g dE^T n + E^T (coef . dx))``.
    """
    c = len(gap)
    e1, e2 = xt[:, 1] - xt[:, 0], xt[:, 2] - xt[:, 0]
    proj = np.eye(3) - n[:, :, None] * n[:, None, :]
    dn = np.zeros((c, 4, 3, 3))
    dn[:, 2] = -proj @ _skew(e2) / m2[:, None, None]
    dn[:, 3] = proj @ _skew(e1) / m2[:, None, None]
    dn[:, 1] = -(dn[:, 2] + dn[:, 3])
    emat = np.stack([e1, e2], axis=1)                                   # (c, 2, 3) = E^T
    a_inv = np.linalg.inv(emat @ emat.transpose(0, 2, 1))               # (c, 2, 2)
    dual = a_inv @ emat                                                 # (c, 2, 3)
    sel = np.array([[0.0, -1.0, 1.0, 0.0], [0.0, -1.0, 0.0, 1.0]])      # dE^T n per node
    dxi23 = (gap[:, None, None, None] * np.einsum("cab,bj,ck->cajk", a_inv, sel, n)
             + np.einsum("cak,cj->cajk", dual, coef))                   # (c, 2, 4, 3)
    dxi = np.concatenate([-dxi23.sum(axis=1, keepdims=True), dxi23], axis=1)
    dcoef = np.concatenate([np.zeros((c, 1, 4, 3)), -dxi], axis=1)      # (c, 4, 4, 3)
    hess = (n[:, None, :, None, None] * dcoef[:, :, None, :, :]
            + coef[:, :, None, None, None] * dn[:, None, :, :, :].transpose(0, 1, 3, 2, 4))
    return hess.reshape(c, 12, 12)


class SelfContact:
    """Frictionless node-to-surface penalty between skin groups (fingers, thumb, palm).

    For each pair ``(A, B)`` both ways with half the penalty each (no master/slave bias): every
    node of group A's faces (slave) is tested against the flat sub-triangles of group B's faces
    (master) and vice versa. The closest point is the normal projection onto a sub-triangle
    plane with barycentrics in [0, 1] (tolerance 1e-9); a slave is active if its signed distance
    ``g = (x_s - x_1) . n_m`` (``n_m`` the master's outward normal) is in ``(-search_radius, 0)``
    and its own (area-averaged) normal opposes ``n_m``; of several candidates the one with the
    smallest ``|g|`` is taken. Candidates come from a ``cKDTree`` of the master sub-triangle
    centroids rebuilt at each ``evaluate``. Energy ``(eps/2) A_s g^2`` with ``A_s`` the slave's
    tributary area (a third of its flat sub-triangles' reference areas), so the force is
    ``eps A_s |g|`` along ``n_m`` on the slave and its opposite on the master vertices by the
    barycentric coordinates (exactly ``-dg/dx``: action = reaction, moments balance).
    Tangent: consistent, ``-eps A_s (grad g grad g^T + g hess g)`` (``_gap_hessian``), symmetric.
    """

    n_candidates = 12

    def __init__(self, nodes: NDArray[np.float64], faces: NDArray[np.int64],
                 face_group: NDArray[np.int64], pairs: Sequence[tuple[int, int]],
                 penalty_pa_per_m: float, search_radius_m: float) -> None:
        self.nodes = np.asarray(nodes, float)
        faces = np.asarray(faces, np.int64)
        face_group = np.asarray(face_group, np.int64)
        if penalty_pa_per_m <= 0 or search_radius_m <= 0:
            raise InvalidModelError("self-contact penalty and search radius must be > 0",
                                    stage="contact")
        self.eps = float(penalty_pa_per_m)
        self.radius = float(search_radius_m)
        self.ndof = 3 * len(self.nodes)
        self.tris = faces[:, _SUB_TRIANGLES].reshape(-1, 3)
        self.tri_group = np.repeat(face_group, 4)
        x = self.nodes[self.tris]
        area = 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
        self.groups = sorted({int(g) for pair in pairs for g in pair})
        self.slaves: dict[int, tuple[NDArray, NDArray]] = {}
        for grp in self.groups:
            sel = self.tri_group == grp
            trib = np.bincount(self.tris[sel].ravel(), weights=np.repeat(area[sel] / 3, 3),
                               minlength=len(self.nodes))
            idx = np.flatnonzero(trib > 0)
            self.slaves[grp] = (idx, trib[idx])
        self.directions = [(a, b) for a, b in pairs] + [(b, a) for a, b in pairs]

    def evaluate(self, u: NDArray[np.float64]) -> tuple[NDArray, sp.csr_matrix, int]:
        """Force ON the nodes (3n,), ``d force/du`` (3n, 3n) and the number of active slaves."""
        x = self.nodes + np.asarray(u, float).reshape(-1, 3)
        xt = x[self.tris]
        m = np.cross(xt[:, 1] - xt[:, 0], xt[:, 2] - xt[:, 0])
        m2 = np.linalg.norm(m, axis=1)
        nt = m / m2[:, None]
        cent = xt.mean(axis=1)
        size = np.linalg.norm(xt - cent[:, None], axis=2).max(axis=1)
        node_n = np.stack([np.bincount(self.tris.ravel(), weights=np.repeat(m[:, i], 3), minlength=len(x))
                           for i in range(3)], axis=1)
        node_n /= np.maximum(np.linalg.norm(node_n, axis=1), 1e-300)[:, None]
        trees = {g: cKDTree(cent[self.tri_group == g]) for g in self.groups
                 if np.any(self.tri_group == g)}
        found = [self._pair(x, xt, nt, m2, size, node_n, trees.get(b), a, b)
                 for a, b in self.directions]
        s_idx = np.concatenate([f[0] for f in found])
        t_idx = np.concatenate([f[1] for f in found])
        gap = np.concatenate([f[2] for f in found])
        bary = np.concatenate([f[3] for f in found])
        k_s = np.concatenate([f[4] for f in found])
        nodes4 = np.column_stack([s_idx, self.tris[t_idx]])                      # (c, 4)
        coef = np.column_stack([np.ones(len(s_idx)), -bary])                      # dg/dx = coef n
        n = nt[t_idx]
        grad = (coef[:, :, None] * n[:, None, :]).reshape(-1, 12)
        dofs = (3 * nodes4[:, :, None] + np.arange(3)).reshape(-1, 12)
        force = np.bincount(dofs.ravel(), weights=(-(k_s * gap)[:, None] * grad).ravel(),
                            minlength=self.ndof)
        hess = _gap_hessian(xt[t_idx], n, m2[t_idx], gap, bary, coef)
        blocks = -k_s[:, None, None] * (grad[:, :, None] * grad[:, None, :]
                                         + gap[:, None, None] * hess)
        return force, _assemble_blocks(dofs, blocks, self.ndof), int(len(s_idx))

    def _pair(self, x: NDArray, xt: NDArray, nt: NDArray, m2: NDArray, size: NDArray,
              node_n: NDArray, tree: cKDTree | None, slave_group: int,
              master_group: int) -> tuple[NDArray, ...]:
        """Active slaves of ``slave_group`` on master sub-triangles of ``master_group``
        (``tree``: the master's sub-triangle centroids, None if it has no faces).

        Returns slave node ids, sub-triangle ids, gaps (< 0), barycentrics (c, 3) and the
        penalty times tributary area ``eps/2 A_s`` of each active slave.
        """
        s_nodes, s_area = self.slaves[slave_group]
        m_tris = np.flatnonzero(self.tri_group == master_group)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)),
                 np.zeros(0))
        if len(s_nodes) == 0 or tree is None:
            return empty
        k = min(self.n_candidates, len(m_tris))
        _, cand = tree.query(x[s_nodes], k=k, distance_upper_bound=self.radius + size[m_tris].max())
        cand = cand.reshape(len(s_nodes), k)
        near = (cand < len(m_tris)).any(axis=1)                                  # most slaves have none
        s_nodes, s_area, cand = s_nodes[near], s_area[near], cand[near]
        ok = cand < len(m_tris)
        xs = x[s_nodes]
        tri = m_tris[np.where(ok, cand, 0)]                                      # (ns, k)
        x1, n = xt[tri, 0], nt[tri]
        d = xs[:, None, :] - x1
        gap = np.einsum("ski,ski->sk", d, n)
        foot = d - gap[..., None] * n
        e1, e2 = xt[tri, 1] - x1, xt[tri, 2] - x1
        b2 = np.einsum("ski,ski->sk", np.cross(foot, e2), n) / m2[tri]
        b3 = np.einsum("ski,ski->sk", np.cross(e1, foot), n) / m2[tri]
        bary = np.stack([1 - b2 - b3, b2, b3], axis=-1)
        shared = (self.tris[tri] == s_nodes[:, None, None]).any(axis=2)
        opposed = np.einsum("si,ski->sk", node_n[s_nodes], n) < 0
        valid = (ok & ~shared & opposed & (bary >= -1e-9).all(axis=2)
                 & (gap < 0) & (gap > -self.radius))
        score = np.where(valid, -gap, np.inf)
        best = np.argmin(score, axis=1)
        hit = np.isfinite(score[np.arange(len(s_nodes)), best])
        rows = np.flatnonzero(hit)
        sel = best[rows]
        return (s_nodes[rows], tri[rows, sel], gap[rows, sel], bary[rows, sel],
                0.5 * self.eps * s_area[rows])
