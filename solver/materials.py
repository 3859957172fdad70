"""Constitutive laws of the soft tissue and the skin (MODEL.md 2, the paper's Table 2).

Both laws work in the total-Lagrangian form the assembly needs: from the right Cauchy-Green
tensor C they return the second Piola-Kirchhoff stress S = 2 dW/dC and the material tangent
CC = dS/dE = 2 dS/dC (E the Green strain), in closed form, batched over leading axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

_I3 = np.eye(3)


def _sym_product(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(a (.) b)_ijkl = (a_ik b_jl + a_il b_jk) / 2 for (..., d, d) tensors: (..., d, d, d, d)."""
    x = np.einsum("...ik,...jl->...ijkl", a, b)
    return 0.5 * (x + np.swapaxes(x, -1, -2))


def _outer(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(a x b)_ijkl = a_ij b_kl for (..., d, d) tensors: (..., d, d, d, d)."""
    return np.einsum("...ij,...kl->...ijkl", a, b)


def _as_fourth_order(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """A scalar field (...) broadcastable against (..., d, d, d, d)."""
    return x[..., None, None, None, None]


_SYM_IDENTITY = _sym_product(_I3, _I3)
"""II_ijkl = (delta_ik delta_jl + delta_il delta_jk) / 2."""


@dataclass(frozen=True)
class InvariantTangent:
    """Material tangent CC = 4 (sum_pq M_pq V_p x V_q - w2 II - w3_i3 C^-1 (.) C^-1) as its terms.

    ``coef`` M (..., 3, 3) symmetric, ``basis`` V_p = (1, C, C^-1) stacked (..., 3, 3, 3),
    ``w2`` and ``w3_i3`` (...), ``c_inv`` C^-1 (..., 3, 3) (``MooneyRivlin.pk2_and_tangent_terms``).
    """

    coef: NDArray[np.float64]
    basis: NDArray[np.float64]
    w2: NDArray[np.float64]
    w3_i3: NDArray[np.float64]
    c_inv: NDArray[np.float64]


@dataclass(frozen=True)
class MooneyRivlin:
    """Compressible Mooney-Rivlin solid in the Abaqus form of Eq. (1), SI units, with optional
    strain-stiffening terms C20 and C30 in I1bar (Abaqus ``POLYNOMIAL, N=2`` or ``N=3`` with the
    mixed and I2bar terms of higher order zero; with C01 = 0 it is Yeoh's law).

    W = C10 (I1bar - 3) + C20 (I1bar - 3)^2 + C30 (I1bar - 3)^3 + C01 (I2bar - 3) + (J - 1)^2 / D1,
    with I1bar = J^(-2/3) I1, I2bar = J^(-4/3) I2, J = det F. Small-strain limits:
    mu0 = 2 (C10 + C01), K0 = 2 / D1 (C20 and C30 only stiffen at finite strain, C30 later and
    more steeply). C20 = C30 = 0 is Eq. (1).
    """

    c10_pa: float
    c01_pa: float
    d1_per_pa: float
    c20_pa: float = 0.0
    c30_pa: float = 0.0

    @classmethod
    def from_parameters(cls, c10_kpa: float, c01_kpa: float, d1_per_mpa: float,
                        c20_kpa: float = 0.0, c30_kpa: float = 0.0) -> MooneyRivlin:
        """From Table 2 units: C10, C01, C20, C30 in kPa, D1 in 1/MPa (MODEL.md 2)."""
        return cls(c10_pa=1e3 * c10_kpa, c01_pa=1e3 * c01_kpa, d1_per_pa=1e-6 * d1_per_mpa,
                   c20_pa=1e3 * c20_kpa, c30_pa=1e3 * c30_kpa)

    @property
    def mu0_pa(self) -> float:
        """Initial shear modulus 2 (C10 + C01)."""
        return 2.0 * (self.c10_pa + self.c01_pa)

    @property
    def k0_pa(self) -> float:
        """Initial bulk modulus 2 / D1."""
        return 2.0 / self.d1_per_pa

    @property
    def nu0(self) -> float:
        """Initial Poisson ratio (3 K0 - 2 mu0) / (2 (3 K0 + mu0))."""
        return (3.0 * self.k0_pa - 2.0 * self.mu0_pa) / (2.0 * (3.0 * self.k0_pa + self.mu0_pa))

    def strain_energy_density(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """W (...) in J/m^3 per reference volume from C (..., 3, 3); needs det C > 0."""
        return self.isochoric_energy_density(c) + self.volumetric_energy(np.sqrt(det3(c)))

    def isochoric_energy_density(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """W_iso = C10 (I1bar - 3) + C20 (I1bar - 3)^2 + C30 (I1bar - 3)^3 + C01 (I2bar - 3) (...),
        the part of Eq. (1) that does not change with volume."""
        i1, i2, i3 = _invariants(c)
        f1 = i1 * i3 ** (-1.0 / 3.0) - 3.0
        return ((self.c10_pa + (self.c20_pa + self.c30_pa * f1) * f1) * f1
                + self.c01_pa * (i2 * i3 ** (-2.0 / 3.0) - 3.0))

    def volumetric_energy(self, j: NDArray[np.float64]) -> NDArray[np.float64]:
        """U(J) = (J - 1)^2 / D1, the volumetric part of Eq. (1)."""
        return (j - 1.0) ** 2 / self.d1_per_pa

    def volumetric_pressure(self, j: NDArray[np.float64]) -> NDArray[np.float64]:
        """p = U'(J) = 2 (J - 1) / D1 (tension positive), Pa."""
        return 2.0 * (j - 1.0) / self.d1_per_pa

    def volumetric_modulus(self, j: NDArray[np.float64]) -> NDArray[np.float64]:
        """U''(J) = 2 / D1, Pa (the bulk modulus K0 at every J)."""
        return np.full_like(np.asarray(j, dtype=float), 2.0 / self.d1_per_pa)

    def _g1(self, i1: NDArray[np.float64], i3: NDArray[np.float64]) -> NDArray[np.float64]:
        """dW/dI1bar = C10 + 2 C20 (I1bar - 3) + 3 C30 (I1bar - 3)^2 (...): the C10 of a
        Mooney-Rivlin solid at this strain."""
        f1 = i1 * i3 ** (-1.0 / 3.0) - 3.0
        return self.c10_pa + (2.0 * self.c20_pa + 3.0 * self.c30_pa * f1) * f1

    def _g11(self, i1: NDArray[np.float64], i3: NDArray[np.float64]) -> NDArray[np.float64]:
        """d2W/dI1bar2 = 2 C20 + 6 C30 (I1bar - 3) (...)."""
        return 2.0 * self.c20_pa + 6.0 * self.c30_pa * (i1 * i3 ** (-1.0 / 3.0) - 3.0)

    def _w3(self, i1: NDArray[np.float64], i2: NDArray[np.float64], i3: NDArray[np.float64],
            pressure: NDArray[np.float64]) -> NDArray[np.float64]:
        """dW/dI3 (...) with the volumetric part p dJ/dI3 = p / (2 J) (see ``pk2_and_tangent``)."""
        return (-self._g1(i1, i3) * i1 * i3 ** (-4.0 / 3.0) / 3.0
                - 2.0 * self.c01_pa * i2 * i3 ** (-5.0 / 3.0) / 3.0
                + 0.5 * pressure / np.sqrt(i3))

    def pk2(self, c: NDArray[np.float64], pressure: NDArray[np.float64] | None = None
            ) -> NDArray[np.float64]:
        """S = 2 (W_1 1 + W_2 (I1 1 - C) + W_3 I3 C^-1) (..., 3, 3) from C (..., 3, 3).

        ``pressure`` (...), if given, replaces U'(J) in the volumetric stress p J C^-1 (the
        mean-dilatation element, ``solver.assembly``)."""
        i1, i2, i3 = _invariants(c)
        p = self.volumetric_pressure(np.sqrt(i3)) if pressure is None else pressure
        return self._pk2(c, i1, i2, i3, inv3(c), p)

    def _pk2(self, c: NDArray[np.float64], i1: NDArray[np.float64], i2: NDArray[np.float64],
             i3: NDArray[np.float64], c_inv: NDArray[np.float64], pressure: NDArray[np.float64]
             ) -> NDArray[np.float64]:
        """S from C, its invariants, its inverse and the volumetric pressure (see ``pk2``)."""
        w1 = self._g1(i1, i3) * i3 ** (-1.0 / 3.0)
        w2 = self.c01_pa * i3 ** (-2.0 / 3.0)
        w3 = self._w3(i1, i2, i3, pressure)
        eye = np.broadcast_to(_I3, c.shape)
        return 2.0 * (w1[..., None, None] * eye
                      + w2[..., None, None] * (i1[..., None, None] * eye - c)
                      + (w3 * i3)[..., None, None] * c_inv)

    def pk2_and_tangent(self, c: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """S (..., 3, 3) and CC = dS/dE (..., 3, 3, 3, 3) from C (..., 3, 3); needs det C > 0.

        CC is expanded from ``pk2_and_tangent_terms``:
        CC = 4 (sum_pq M_pq V_p x V_q - W_2 II - W_3 I3 C^-1 (.) C^-1).
        """
        s, t = self.pk2_and_tangent_terms(c)
        basis = t.basis.reshape(c.shape[:-2] + (3, 9))
        rank_one = np.matmul(np.swapaxes(basis, -1, -2), np.matmul(t.coef, basis))
        tangent = rank_one.reshape(c.shape + (3, 3)) - _as_fourth_order(t.w2) * _SYM_IDENTITY
        tangent -= _as_fourth_order(t.w3_i3) * _sym_product(t.c_inv, t.c_inv)
        tangent *= 4.0
        return s, tangent

    def pk2_and_tangent_terms(self, c: NDArray[np.float64], pressure: NDArray[np.float64] | None = None
                              ) -> tuple[NDArray[np.float64], InvariantTangent]:
        """S (..., 3, 3) and the terms of CC = dS/dE from C (..., 3, 3); needs det C > 0.

        ``pressure`` (...), if given, is the volumetric pressure held fixed (the mean-dilatation
        element, ``solver.assembly``): U'(J) becomes p and U''(J) becomes 0 in W_3 and W_33, whose
        volumetric parts are p / (2 J) and (U'' - p / J) / (4 J^2).

        W is written in the invariants (I1, I2, I3) of C with partials W_a, W_ab; with
        g1 = C10 + 2 C20 (I1bar - 3) + 3 C30 (I1bar - 3)^2 and g11 = 2 C20 + 6 C30 (I1bar - 3)
        (the first two derivatives in I1bar):
        W_1 = g1 I3^(-1/3), W_2 = C01 I3^(-2/3), W_11 = g11 I3^(-2/3),
        W_3 = -g1 I1 I3^(-4/3)/3 - 2 C01 I2 I3^(-5/3)/3 + (J - 1)/(D1 J),
        W_13 = -g1 I3^(-4/3)/3 - g11 I1 I3^(-5/3)/3, W_23 = -2 C01 I3^(-5/3)/3,
        W_33 = 4 g1 I1 I3^(-7/3)/9 + g11 I1^2 I3^(-8/3)/9 + 10 C01 I2 I3^(-8/3)/9 + 1/(2 D1 J^3),
        the others zero.
        With dI1/dC = 1, dI2/dC = I1 1 - C, dI3/dC = I3 C^-1:
        S = 2 (W_1 dI1 + W_2 dI2 + W_3 dI3), and
        CC = 4 (sum_ab W_ab dIa x dIb + W_2 (1 x 1 - II) + W_3 I3 (C^-1 x C^-1 - C^-1 (.) C^-1)),
        written as 4 (sum_pq M_pq V_p x V_q - W_2 II - W_3 I3 C^-1 (.) C^-1) with V = (1, C,
        C^-1), M_11 = W_11 + W_2, M_13 = I3 (W_13 + I1 W_23), M_23 = -I3 W_23,
        M_33 = I3^2 W_33 + I3 W_3 (M symmetric, the others zero). The assembly pulls these terms
        back to the element without forming the 81 components of CC (``solver.assembly``).
        """
        i1, i2, i3 = _invariants(c)
        j = np.sqrt(i3)
        if pressure is None:
            p, k = self.volumetric_pressure(j), self.volumetric_modulus(j)
        else:
            p, k = pressure, 0.0
        g1, g11, c01 = self._g1(i1, i3), self._g11(i1, i3), self.c01_pa
        w2 = c01 * i3 ** (-2.0 / 3.0)
        w3 = self._w3(i1, i2, i3, p)
        w11 = g11 * i3 ** (-2.0 / 3.0)
        w13 = -g1 * i3 ** (-4.0 / 3.0) / 3.0 - g11 * i1 * i3 ** (-5.0 / 3.0) / 3.0
        w23 = -2.0 * c01 * i3 ** (-5.0 / 3.0) / 3.0
        w33 = (4.0 * g1 * i1 * i3 ** (-7.0 / 3.0) / 9.0 + g11 * i1 ** 2 * i3 ** (-8.0 / 3.0) / 9.0
               + 10.0 * c01 * i2 * i3 ** (-8.0 / 3.0) / 9.0 + 0.25 * (k - p / j) / i3)
        c_inv = inv3(c)
        basis = np.stack([np.broadcast_to(_I3, c.shape), c, c_inv], axis=-3)
        coef = np.zeros(c.shape[:-2] + (3, 3))
        coef[..., 0, 0] = w11 + w2
        coef[..., 0, 2] = coef[..., 2, 0] = i3 * (w13 + w23 * i1)
        coef[..., 1, 2] = coef[..., 2, 1] = -w23 * i3
        coef[..., 2, 2] = w33 * i3 ** 2 + w3 * i3
        return self._pk2(c, i1, i2, i3, c_inv, p), InvariantTangent(coef, basis, w2, w3 * i3, c_inv)


def _invariants(c: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """I1 = tr C, I2 = (I1^2 - tr C^2)/2, I3 = det C, each (...), from C (..., 3, 3)."""
    i1 = np.trace(c, axis1=-2, axis2=-1)
    i2 = 0.5 * (i1 ** 2 - np.einsum("...ij,...ji->...", c, c))
    return i1, i2, det3(c)


def cofactor3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cofactor matrix cof(A) (..., 3, 3) = det(A) A^-T, elementwise (no LAPACK call)."""
    r0, r1, r2 = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    return np.stack([np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)], axis=-2)


def det3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """det A (...) of (..., 3, 3) by the triple product."""
    return np.einsum("...i,...i->...", a[..., 0, :], np.cross(a[..., 1, :], a[..., 2, :]))


def inv3(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """A^-1 (..., 3, 3) = cof(A)^T / det A."""
    return np.swapaxes(cofactor3(a), -1, -2) / det3(a)[..., None, None]


@dataclass(frozen=True)
class LinearElasticMembrane:
    """Skin (Table 2, linear elastic) as a St Venant-Kirchhoff plane-stress membrane, SI units.

    Linear in the surface Green strain E (2 x 2, local in-plane basis): the large-rotation
    correct reading of "linear elastic". S = E_Y/(1 - nu^2) ((1 - nu) E + nu tr(E) 1) is the
    PK2 stress; the force per reference area is thickness * S. Thickness change is not tracked
    (plane stress, membrane resultants only; no bending stiffness).
    """

    e_pa: float
    nu: float
    thickness_m: float

    @classmethod
    def from_parameters(cls, e_mpa: float, nu: float, thickness_mm: float) -> LinearElasticMembrane:
        """From Table 2 / parameter-set units: E in MPa, thickness in mm."""
        return cls(e_pa=1e6 * e_mpa, nu=nu, thickness_m=1e-3 * thickness_mm)

    def plane_stress_tensor(self) -> NDArray[np.float64]:
        """CC (2, 2, 2, 2): E_Y/(1 - nu^2) ((1 - nu) II + nu 1 x 1), constant."""
        eye = np.eye(2)
        return self.e_pa / (1.0 - self.nu ** 2) * (
            (1.0 - self.nu) * _sym_product(eye, eye) + self.nu * _outer(eye, eye))

    def strain_energy_density(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """W = E : CC : E / 2 (...) in J/m^3 from the surface C (..., 2, 2)."""
        e = 0.5 * (c - np.eye(2))
        return 0.5 * np.einsum("...ij,ijkl,...kl->...", e, self.plane_stress_tensor(), e)

    def pk2(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        """S (..., 2, 2) from the surface C (..., 2, 2)."""
        return np.einsum("ijkl,...kl->...ij", self.plane_stress_tensor(), 0.5 * (c - np.eye(2)))

    def pk2_and_tangent(self, c: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """S (..., 2, 2) and CC (..., 2, 2, 2, 2) from the surface C (..., 2, 2)."""
        return self.pk2(c), np.broadcast_to(self.plane_stress_tensor(), c.shape + (2, 2))


@dataclass(frozen=True)
class WrinklingMembrane(LinearElasticMembrane):
    """Skin as a tension-field membrane: the St Venant-Kirchhoff membrane above, relaxed so that
    it carries no compression (it wrinkles instead), after Pipkin (1986), *The relaxed energy
    density for isotropic elastic membranes*, IMA J. Appl. Math. 36, 85-99.

    With the principal Green strains e1 >= e2 (directions v1, v2; P_a = v_a v_a^T) and
    E_Y = ``e_pa``, the relaxed energy is the least SVK energy over the wrinkled (longer) metrics
    the surface allows:

    - taut, e2 > -nu e1 (both principal stresses positive): the SVK membrane;
    - wrinkled, e1 > 0 >= e2 + nu e1: uniaxial tension along v1, W = E_Y e1^2 / 2,
      S = E_Y e1 P1, CC = E_Y (P1 x P1 + e1/(e1 - e2) (P1 (.) P2 + P2 (.) P1));
    - slack, e1 <= 0: W = 0, S = 0, CC = 0.

    W is C1 across the three states (S continuous), convex, and its geometric stiffness is never
    negative, where the bare SVK membrane, with no bending stiffness, buckles in compression on
    the soft tissue beneath (docs/grip.md, "Skin in compression").
    """

    def _principal(self, c: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """e1, e2 (...) and P1, P2 (..., 2, 2) of E = (C - 1)/2 (P1 = 1, P2 = 0 where e1 = e2)."""
        e = 0.5 * (c - np.eye(2))
        mean = 0.5 * (e[..., 0, 0] + e[..., 1, 1])
        half = 0.5 * (e[..., 0, 0] - e[..., 1, 1])
        radius = np.hypot(half, e[..., 0, 1])
        safe = np.where(radius > 0, radius, 1.0)
        cos2, sin2 = np.where(radius > 0, half / safe, 1.0), e[..., 0, 1] / safe
        p1 = 0.5 * np.stack([np.stack([1 + cos2, sin2], -1), np.stack([sin2, 1 - cos2], -1)], -2)
        return mean + radius, mean - radius, p1, np.eye(2) - p1

    def states(self, c: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Boolean (...) masks of the surface C (..., 2, 2): taut, wrinkled (slack is neither)."""
        e1, e2, _, _ = self._principal(c)
        return self._masks(e1, e2)

    def _masks(self, e1: NDArray, e2: NDArray) -> tuple[NDArray, NDArray]:
        taut = e2 > -self.nu * e1
        return taut, ~taut & (e1 > 0)

    def strain_energy_density(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        e1, e2, _, _ = self._principal(c)
        taut, wrinkled = self._masks(e1, e2)
        return np.where(taut, super().strain_energy_density(c), np.where(wrinkled, 0.5 * self.e_pa * e1 ** 2, 0.0))

    def pk2(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        e1, e2, p1, _ = self._principal(c)
        taut, wrinkled = self._masks(e1, e2)
        s_wr = (self.e_pa * np.where(wrinkled, e1, 0.0))[..., None, None] * p1
        return np.where(taut[..., None, None], super().pk2(c), s_wr)

    def pk2_and_tangent(self, c: NDArray[np.float64]
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        e1, e2, p1, p2 = self._principal(c)
        taut, wrinkled = self._masks(e1, e2)
        ratio = np.where(wrinkled, e1 / np.where(wrinkled, e1 - e2, 1.0), 0.0)
        cc_wr = self.e_pa * (_outer(p1, p1) * _as_fourth_order(wrinkled.astype(float))
                             + _as_fourth_order(ratio) * (_sym_product(p1, p2) + _sym_product(p2, p1)))
        return self.pk2(c), np.where(_as_fourth_order(taut), self.plane_stress_tensor(), cc_wr)
