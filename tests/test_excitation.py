"""Eq. (3) transmissibility, rss (MODEL.md 4.2) and the Eq. (4) Euler rotation of measured spectra."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from solver.errors import InvalidModelError
from solver.excitation import (TABLE3_EULER_DEG, euler_rotation, measured_response,
                               phase_deg, rss_transmissibility, transmissibility)
from solver.request import EulerAnglesDeg, MeasuredSpectrum


@pytest.mark.parametrize("name", sorted(TABLE3_EULER_DEG))
def test_rotation_is_proper_orthonormal(name):
    R = euler_rotation(*TABLE3_EULER_DEG[name])
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def test_pure_alpha_turns_y_and_z_about_x():
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    R = euler_rotation(30.0, 0.0, 0.0)
    assert np.allclose(R @ [1, 0, 0], [1, 0, 0])
    assert np.allclose(R @ [0, 1, 0], [0, c, s])
    assert np.allclose(R @ [0, 0, 1], [0, -s, c])


def test_pure_beta_and_gamma_are_right_handed():
    assert np.allclose(euler_rotation(0.0, 90.0, 0.0) @ [1, 0, 0], [0, 0, -1])
    assert np.allclose(euler_rotation(0.0, 0.0, 90.0) @ [1, 0, 0], [0, 1, 0])


def test_factor_order_is_x_then_y_then_z():
    """Rx(90) Ry(90) sends x to y; the reverse order Ry Rx would send it to -z."""
    assert np.allclose(euler_rotation(90.0, 90.0, 0.0) @ [1, 0, 0], [0, 1, 0])


def test_rotation_matches_intrinsic_xyz_of_scipy():
    a, b, g = TABLE3_EULER_DEG["steering_wheel"]
    assert np.allclose(euler_rotation(a, b, g), Rotation.from_euler("XYZ", [a, b, g], degrees=True).as_matrix(),
                       atol=1e-14)


def _diagonal_transfer(values: np.ndarray) -> np.ndarray:
    """(nf, 3) same-axis values -> (nf, 1, 3, 3) diagonal transfer of one output."""
    return (values[:, :, None] * np.eye(3))[:, None]


def test_transmissibility_and_phase_of_known_values():
    H = _diagonal_transfer(np.array([[2j, -3.0, 1 + 1j]]))
    H[0, 0, 0, 1] = 100.0                                 # cross-axis terms do not enter T_e
    assert np.allclose(transmissibility(H), [[[2.0, 3.0, np.sqrt(2.0)]]])
    assert np.allclose(phase_deg(H), [[[90.0, 180.0, 45.0]]])


def test_rss_closed_forms():
    assert np.allclose(rss_transmissibility(_diagonal_transfer(np.ones((4, 3)))), 1.0)
    H = np.zeros((1, 1, 3, 3), dtype=complex)
    H[0, 0, 0, 0], H[0, 0, 1, 0], H[0, 0, 2, 2] = 3.0, 4j, 2.0   # |column x| = 5, |column z| = 2
    amplitudes = np.array([1.0, 2.0, 2.0])
    expected = np.sqrt(25 * 1 + 0 * 4 + 4 * 4) / 3.0
    assert rss_transmissibility(H, amplitudes)[0, 0] == pytest.approx(expected, rel=1e-14)
    with pytest.raises(InvalidModelError):
        rss_transmissibility(H, [0.0, 0.0, 0.0])


def _sdof_transfer(f: np.ndarray, fn: np.ndarray, zeta: float) -> np.ndarray:
    """Base-excited damped oscillators per axis: (1 + 2 i zeta r) / (1 - r^2 + 2 i zeta r), r = f / fn."""
    r = f[:, None] / fn
    return (1 + 2j * zeta * r) / (1 - r ** 2 + 2j * zeta * r)


def test_measured_spectrum_end_to_end_with_steering_wheel_angles():
    """Sensor-axis spectrum, Table 3's steering-wheel angles: the model-frame excitation is
    R a (rotation by scipy, independently), the response |H_ee a_e| on a diagonal closed-form H."""
    fn, zeta = np.array([25.0, 40.0, 90.0]), 0.2
    a, b, g = TABLE3_EULER_DEG["steering_wheel"]
    fm = [10.0, 25.0, 87.0, 174.0, 261.5]
    H = _diagonal_transfer(_sdof_transfer(np.array(fm), fn, zeta))
    ax, ay, az = [1.0, 0.5, 2.0, 0.3, 0.1], [0.2, 1.5, 3.0, 0.4, 0.05], [0.7, 0.1, 4.0, 1.1, 0.2]
    spectrum = MeasuredSpectrum(frequencies_hz=fm, x_m_s2=ax, y_m_s2=ay, z_m_s2=az,
                                sensor_euler_deg=EulerAnglesDeg(alpha=a, beta=b, gamma=g))
    excitation, response, rss = measured_response(H, spectrum)
    a_model = Rotation.from_euler("XYZ", [a, b, g], degrees=True).apply(np.column_stack([ax, ay, az]))
    expected = np.abs(_sdof_transfer(np.array(fm), fn, zeta)) * np.abs(a_model)
    assert np.allclose(excitation, a_model, atol=1e-12)
    assert np.allclose(np.linalg.norm(excitation, axis=1), np.linalg.norm(np.column_stack([ax, ay, az]), axis=1))
    assert np.allclose(response[:, 0], expected, rtol=1e-12)
    assert np.allclose(rss[:, 0], np.linalg.norm(expected, axis=1), rtol=1e-12)
    assert np.linalg.norm(excitation[2] - [ax[2], ay[2], az[2]]) > 1.0   # the rotation did mix the axes


def test_measured_response_sums_cross_axis_terms_in_phase():
    """Sensor axes = model axes, a = (1, 1, 5), H with cross-axis terms: H_xx = 3, H_xy = 4
    (x response to x and y excitation), H_zy = 2i. By hand (``measured_response``'s docstring,
    one in-phase vector a): |A_x| = |3 + 4| = 7, |A_y| = 0, |A_z| = |2i| = 2, rss = sqrt(53);
    an uncorrelated sum would give |A_x| = 5, rss = sqrt(29)."""
    H = np.zeros((1, 1, 3, 3), dtype=complex)
    H[0, 0, 0, 0], H[0, 0, 0, 1], H[0, 0, 2, 1] = 3.0, 4.0, 2j
    spectrum = MeasuredSpectrum(frequencies_hz=[50.0], x_m_s2=[1.0], y_m_s2=[1.0], z_m_s2=[5.0])
    _, response, rss = measured_response(H, spectrum)
    assert np.allclose(response[0, 0], [7.0, 0.0, 2.0], rtol=1e-14, atol=1e-14)
    assert rss[0, 0] == pytest.approx(np.sqrt(53.0), rel=1e-14)


def test_measured_response_needs_the_transfer_at_the_spectrums_frequencies():
    spectrum = MeasuredSpectrum(frequencies_hz=[5.0, 600.0], x_m_s2=[1, 1], y_m_s2=[1, 1], z_m_s2=[1, 1])
    with pytest.raises(InvalidModelError):
        measured_response(_diagonal_transfer(np.ones((10, 3))), spectrum)


@pytest.mark.parametrize("value", [1.0e4 + 1.0, -2.0e4, 1.0e200])
def test_measured_amplitudes_are_bounded(value: float):
    """An amplitude the harmonic step cannot carry to a finite response is a request error."""
    with pytest.raises(ValueError, match="z_m_s2.1"):
        MeasuredSpectrum(frequencies_hz=[5.0, 6.0], x_m_s2=[1, 1], y_m_s2=[1, 1], z_m_s2=[1, value])
