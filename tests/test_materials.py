"""Closed-form checks of the constitutive laws (MODEL.md 2, Eq. (1), Table 2).

Cauchy stress of the Abaqus Mooney-Rivlin form (Eq. (1)), used as the reference below:
with W = C10 (I1bar - 3) + C01 (I2bar - 3) + (J - 1)^2 / D1 and Bbar = J^(-2/3) F F^T,
    sigma = (2/J) dev[(C10 + C01 I1bar) Bbar - C01 Bbar^2] + (2/D1)(J - 1) 1
(the push-forward of S = 2 dW/dC; e.g. Abaqus Theory Manual 4.6.1, Holzapfel 2000 6.5).
The implementation works in (I1, I2, I3) of C and returns S; these tests compare
sigma = F S F^T / J with the formula above, which shares no code with it.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from solver.materials import LinearElasticMembrane, MooneyRivlin, WrinklingMembrane

HAND = MooneyRivlin.from_parameters(c10_kpa=1.9, c01_kpa=3.4, d1_per_mpa=3.2)   # Table 2
STIFFENING = MooneyRivlin.from_parameters(c10_kpa=1.9, c01_kpa=3.4, d1_per_mpa=3.2, c20_kpa=5.0)
CUBIC = MooneyRivlin.from_parameters(c10_kpa=1.9, c01_kpa=3.4, d1_per_mpa=3.2, c20_kpa=5.0, c30_kpa=8.0)
ARM = MooneyRivlin.from_parameters(c10_kpa=1.5, c01_kpa=3.3, d1_per_mpa=3.6)


def cauchy(mat: MooneyRivlin, f: np.ndarray) -> np.ndarray:
    """sigma = F S F^T / J from the implementation."""
    s, _ = mat.pk2_and_tangent(f.T @ f)
    return f @ s @ f.T / np.linalg.det(f)


def test_table2_units_and_small_strain_moduli() -> None:
    """D1 is read in 1/MPa (MODEL.md 2): mu0 = 10.6 kPa, K0 = 0.625 MPa, nu0 about 0.49."""
    assert HAND.c10_pa == pytest.approx(1900.0) and HAND.d1_per_pa == pytest.approx(3.2e-6)
    assert HAND.mu0_pa == pytest.approx(2 * (1900.0 + 3400.0))
    assert HAND.k0_pa == pytest.approx(2 / 3.2e-6)
    assert HAND.mu0_pa == pytest.approx(10.6e3) and HAND.k0_pa == pytest.approx(0.625e6)
    assert HAND.nu0 == pytest.approx(0.49, abs=0.005)
    assert ARM.nu0 == pytest.approx(0.49, abs=0.005)


@pytest.mark.parametrize("mat", [HAND, ARM, STIFFENING, CUBIC])
def test_small_strain_limit_is_isotropic_linear_elasticity(mat: MooneyRivlin) -> None:
    """At C = 1 the tangent is K0 1x1 + 2 mu0 (II - 1x1/3), and S(small eps) = that : eps."""
    eye = np.eye(3)
    one_one = np.einsum("ij,kl->ijkl", eye, eye)
    sym = 0.5 * (np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye))
    expected = mat.k0_pa * one_one + 2 * mat.mu0_pa * (sym - one_one / 3)
    s0, tangent = mat.pk2_and_tangent(eye)
    assert np.abs(s0).max() < 1e-9 * mat.mu0_pa
    np.testing.assert_allclose(tangent, expected, atol=1e-9 * mat.k0_pa)
    rng = np.random.default_rng(3)
    eps = 1e-7 * rng.standard_normal((3, 3))
    eps = 0.5 * (eps + eps.T)
    s, _ = mat.pk2_and_tangent(eye + 2 * eps)
    linear = mat.k0_pa * np.trace(eps) * eye + 2 * mat.mu0_pa * (eps - np.trace(eps) * eye / 3)
    np.testing.assert_allclose(s, linear, atol=1e-5 * np.abs(linear).max())


def uniaxial_closed_form(mat: MooneyRivlin, stretch: float) -> tuple[float, float]:
    """Lateral stretch mu and axial Cauchy stress of compressible uniaxial stress.

    F = diag(l, m, m), J = l m^2, a = J^(-2/3) l^2, b = J^(-2/3) m^2 (Bbar = diag(a, b, b)).
    With g1 = C10 + 2 C20 (I1bar - 3) + 3 C30 (I1bar - 3)^2, I1bar = a + 2 b:
    T = (g1 + C01 I1bar) Bbar - C01 Bbar^2 = diag(t1, t2, t2) with t1 - t2 = (a - b)(g1 + C01 b),
    so sigma_11 = (4/3J)(a - b)(g1 + C01 b) + p and sigma_22 = -(2/3J)(a - b)(g1 + C01 b) + p,
    p = 2 (J - 1)/D1. The lateral stretch solves sigma_22 = 0; then
    sigma_11 = sigma_11 - sigma_22 = (2/J)(a - b)(g1 + C01 b).
    """
    def parts(m: float) -> tuple[float, float, float]:
        j = stretch * m * m
        a, b = j ** (-2 / 3) * stretch ** 2, j ** (-2 / 3) * m ** 2
        x = a + 2 * b - 3
        g1 = mat.c10_pa + 2 * mat.c20_pa * x + 3 * mat.c30_pa * x ** 2
        return j, (a - b) * (g1 + mat.c01_pa * b), 2 * (j - 1) / mat.d1_per_pa

    def lateral(m: float) -> float:
        j, dev, p = parts(m)
        return -2 / (3 * j) * dev + p

    m = brentq(lateral, 0.2, 3.0, xtol=1e-15)
    j, dev, _ = parts(m)
    return m, 2 / j * dev


@pytest.mark.parametrize("mat", [HAND, STIFFENING, CUBIC])
@pytest.mark.parametrize("stretch", [0.6, 0.85, 1.2, 1.8])
def test_uniaxial_tension_and_compression(mat: MooneyRivlin, stretch: float) -> None:
    m, sigma11 = uniaxial_closed_form(mat, stretch)
    sigma = cauchy(mat, np.diag([stretch, m, m]))
    assert sigma[0, 0] == pytest.approx(sigma11, rel=1e-9)
    assert np.abs(sigma[1:, 1:]).max() < 1e-8 * abs(sigma11)
    assert np.abs(sigma - np.diag(np.diag(sigma))).max() < 1e-10 * abs(sigma11)
    # The mean stress sigma_11 / 3 is the pressure 2 (J - 1) / D1: the volume changes by
    # sigma_11 / (3 K0), so the tissue is nearly incompressible while |sigma_11| << K0.
    j = stretch * m * m
    assert np.trace(sigma) / 3 == pytest.approx(2 * (j - 1) / mat.d1_per_pa, rel=1e-8)
    assert np.sign(sigma11) == np.sign(stretch - 1)


@pytest.mark.parametrize("mat", [HAND, STIFFENING, CUBIC])
@pytest.mark.parametrize("gamma", [0.1, 0.5, 1.0])
def test_simple_shear(mat: MooneyRivlin, gamma: float) -> None:
    """F = 1 + gamma e1 x e2, J = 1, Bbar = B, I1bar = 3 + gamma^2. From the formula above, with
    c10 = g1 = C10 + 2 C20 gamma^2 + 3 C30 gamma^4: sigma_12 = 2 (c10 + C01) gamma, N1 = sigma_11 - sigma_22 =
    2 (c10 + C01) gamma^2, N2 = sigma_22 - sigma_33 = -2 C01 gamma^2, sigma_33 = (2/3) gamma^2 (C01 - c10)."""
    f = np.eye(3)
    f[0, 1] = gamma
    sigma = cauchy(mat, f)
    c10, c01 = mat.c10_pa + 2 * mat.c20_pa * gamma ** 2 + 3 * mat.c30_pa * gamma ** 4, mat.c01_pa
    assert sigma[0, 1] == pytest.approx(2 * (c10 + c01) * gamma, rel=1e-10)
    assert sigma[0, 0] - sigma[1, 1] == pytest.approx(2 * (c10 + c01) * gamma ** 2, rel=1e-9)
    assert sigma[1, 1] - sigma[2, 2] == pytest.approx(-2 * c01 * gamma ** 2, rel=1e-9)
    assert sigma[2, 2] == pytest.approx(2 / 3 * gamma ** 2 * (c01 - c10), rel=1e-8)
    assert abs(sigma[0, 2]) + abs(sigma[1, 2]) < 1e-9 * c10


def random_c(rng: np.random.Generator, scale: float = 0.3) -> np.ndarray:
    f = np.eye(3) + scale * rng.standard_normal((3, 3))
    assert np.linalg.det(f) > 0.2
    return f.T @ f


@pytest.mark.parametrize("mat", [HAND, STIFFENING, CUBIC])
def test_pk2_is_derivative_of_energy_and_tangent_of_pk2(mat: MooneyRivlin) -> None:
    """S = 2 dW/dC and CC = 2 dS/dC by central differences (symmetric perturbations)."""
    rng = np.random.default_rng(11)
    c = random_c(rng)
    s, tangent = mat.pk2_and_tangent(c)
    np.testing.assert_allclose(mat.pk2(c), s, rtol=1e-13, atol=1e-9)
    h = 1e-6
    ds_num = np.zeros((3, 3, 3, 3))
    dw_num = np.zeros((3, 3))
    for k in range(3):
        for l in range(3):
            dc = np.zeros((3, 3))
            dc[k, l] += h / 2
            dc[l, k] += h / 2
            ds_num[:, :, k, l] = (mat.pk2(c + dc) - mat.pk2(c - dc)) / h
            dw_num[k, l] = (mat.strain_energy_density(c + dc)
                            - mat.strain_energy_density(c - dc)) / h
    assert np.abs(ds_num - tangent).max() < 1e-6 * np.abs(tangent).max()
    assert np.abs(dw_num - s).max() < 1e-6 * np.abs(s).max()


def test_tangent_symmetries_and_batching() -> None:
    rng = np.random.default_rng(5)
    c = np.stack([random_c(rng) for _ in range(6)]).reshape(2, 3, 3, 3)
    s, tangent = HAND.pk2_and_tangent(c)
    assert s.shape == (2, 3, 3, 3) and tangent.shape == (2, 3, 3, 3, 3, 3)
    np.testing.assert_allclose(tangent, np.swapaxes(tangent, -1, -2), atol=1e-9)
    np.testing.assert_allclose(tangent, np.swapaxes(tangent, -3, -4), atol=1e-9)
    np.testing.assert_allclose(tangent, tangent.transpose(0, 1, 4, 5, 2, 3), atol=1e-9)
    s1, t1 = HAND.pk2_and_tangent(c[1, 2])
    np.testing.assert_allclose(s[1, 2], s1, rtol=1e-13)
    np.testing.assert_allclose(tangent[1, 2], t1, rtol=1e-13)


def test_membrane_plane_stress_svk() -> None:
    """Uniaxial plane stress: E22 = -nu E11 gives S22 = 0 and S11 = E_Y E11; shear S12 = 2G E12.
    Tangent: CC_1111 = CC_2222 = E_Y/(1 - nu^2), CC_1122 = nu E_Y/(1 - nu^2), CC_1212 = G."""
    skin = LinearElasticMembrane.from_parameters(e_mpa=1.5, nu=0.46, thickness_mm=1.5)
    assert skin.e_pa == pytest.approx(1.5e6) and skin.thickness_m == pytest.approx(1.5e-3)
    e11 = 0.2
    c = np.eye(2) + 2 * np.diag([e11, -skin.nu * e11])
    s, tangent = skin.pk2_and_tangent(c)
    assert s[0, 0] == pytest.approx(skin.e_pa * e11, rel=1e-12)
    assert abs(s[1, 1]) < 1e-9 * skin.e_pa and abs(s[0, 1]) < 1e-9 * skin.e_pa
    e12 = 0.05
    s, _ = skin.pk2_and_tangent(np.array([[1.0, 2 * e12], [2 * e12, 1.0]]))
    assert s[0, 1] == pytest.approx(2 * skin.e_pa / (2 * (1 + skin.nu)) * e12, rel=1e-12)
    w = skin.strain_energy_density(np.eye(2) + 2 * np.diag([e11, -skin.nu * e11]))
    assert w == pytest.approx(0.5 * skin.e_pa * e11 ** 2, rel=1e-12)
    ey, nu = skin.e_pa, skin.nu
    expected = {(0, 0, 0, 0): ey / (1 - nu ** 2), (1, 1, 1, 1): ey / (1 - nu ** 2),
                (0, 0, 1, 1): nu * ey / (1 - nu ** 2), (0, 1, 0, 1): ey / (2 * (1 + nu))}
    assert tangent.shape == (2, 2, 2, 2)
    assert {k: tangent[k] for k in expected} == pytest.approx(expected, rel=1e-12)


# ------------------------------------------------------------- tension-field skin (wrinkling)
WRINKLING = WrinklingMembrane.from_parameters(e_mpa=1.5, nu=0.46, thickness_mm=1.5)


def rotated_c(e1: float, e2: float, angle: float) -> np.ndarray:
    """C = 1 + 2 E with principal Green strains e1, e2, the first along (cos a, sin a)."""
    r = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return np.eye(2) + 2 * r @ np.diag([e1, e2]) @ r.T


def test_wrinkling_membrane_states_against_closed_form() -> None:
    """Taut: the SVK membrane. Wrinkled (e2 <= -nu e1 < 0 < e1): uniaxial tension E_Y e1 along
    the major direction, nothing across it, W = E_Y e1^2 / 2 (SVK would put S22 < 0 there).
    Slack (e1 <= 0): no stress, no energy. Same under any in-plane rotation."""
    m, svk, ey = WRINKLING, LinearElasticMembrane(WRINKLING.e_pa, WRINKLING.nu, WRINKLING.thickness_m), WRINKLING.e_pa
    for angle in (0.0, 0.7, -2.1):
        taut = rotated_c(0.1, 0.02, angle)
        np.testing.assert_allclose(m.pk2(taut), svk.pk2(taut), rtol=1e-12)
        assert m.strain_energy_density(taut) == pytest.approx(svk.strain_energy_density(taut), rel=1e-12)
        v1 = np.array([np.cos(angle), np.sin(angle)])
        wrinkled = rotated_c(0.1, -2 * m.nu * 0.1, angle)
        assert (np.linalg.eigvalsh(svk.pk2(wrinkled)) < 0).any()
        np.testing.assert_allclose(m.pk2(wrinkled), ey * 0.1 * np.outer(v1, v1), atol=1e-9 * ey)
        assert m.strain_energy_density(wrinkled) == pytest.approx(0.5 * ey * 0.1 ** 2, rel=1e-12)
        slack = rotated_c(-0.01, -0.05, angle)
        assert np.abs(m.pk2(slack)).max() == 0.0 and m.strain_energy_density(slack) == 0.0
        assert np.abs(m.pk2_and_tangent(slack)[1]).max() == 0.0


def test_wrinkling_membrane_stress_continuous_across_states() -> None:
    """S is continuous where the state changes: at e2 = -nu e1 (taut | wrinkled) and e1 = 0
    (wrinkled | slack), from either side within O(delta)."""
    m, delta = WRINKLING, 1e-9
    for e1, e2 in ((0.1, -m.nu * 0.1), (0.0, -0.05)):
        a, b = m.pk2(rotated_c(e1 + delta, e2 + delta, 0.4)), m.pk2(rotated_c(e1 - delta, e2 - delta, 0.4))
        assert np.abs(a - b).max() < 10 * delta * m.e_pa


@pytest.mark.parametrize("e1, e2", [(0.12, 0.03), (0.12, -0.09), (0.05, -0.3), (-0.02, -0.04), (0.08, 0.08)])
def test_wrinkling_membrane_tangent_and_stress_derive_from_the_energy(e1: float, e2: float) -> None:
    """S = dW/dE and CC = dS/dE against central differences in every state."""
    m, h = WRINKLING, 1e-7
    c = rotated_c(e1, e2, 0.9)
    s, cc = m.pk2_and_tangent(c)
    for k, l in ((0, 0), (1, 1), (0, 1)):
        de = np.zeros((2, 2))
        de[k, l] = de[l, k] = 0.5 if k != l else 1.0
        ds = (m.pk2(c + 2 * h * de) - m.pk2(c - 2 * h * de)) / (2 * h)
        np.testing.assert_allclose(ds, np.einsum("ijkl,kl->ij", cc, de), atol=1e-7 * m.e_pa)
        dw = (m.strain_energy_density(c + 2 * h * de) - m.strain_energy_density(c - 2 * h * de)) / (2 * h)
        assert dw == pytest.approx(np.sum(s * de), abs=1e-7 * m.e_pa)
    np.testing.assert_allclose(cc, cc.transpose(2, 3, 0, 1), atol=1e-9 * m.e_pa)
    assert np.linalg.eigvalsh(cc.reshape(4, 4)).min() >= -1e-9 * m.e_pa
