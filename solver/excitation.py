"""Transmissibility, root-sum-square and measured-spectrum responses from the transfer H (MODEL.md 4.2).

``transfer`` arrays are (nf, n_out, 3, 3) complex, ``[frequency, output, response axis r,
excitation axis e] = H_re = A_r / A_h,e`` (solver.harmonic.SweepResult). Axes are the model
frame (ISO 5349-1 basicentric at the handle, solver/handarm.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.errors import InvalidModelError
from solver.request import MeasuredSpectrum

STAGE = "harmonic"

TABLE3_EULER_DEG: dict[str, tuple[float, float, float]] = {
    "steering_wheel": (1.2, 29.8, -2.3),
    "hand_dorsum": (-5.5, 19.5, 42.1),
    "wrist": (-4.0, 4.2, -9.8),
    "forearm": (10.2, -4.5, -2.0),
    "upper_arm": (-3.1, 3.4, -13.6),
}
"""Table 3: Euler angles (alpha, beta, gamma) in degrees of the forklift test's accelerometers."""


def euler_rotation(alpha_deg: float, beta_deg: float, gamma_deg: float) -> NDArray[np.float64]:
    """Eq. (4): R = Rx(alpha) Ry(beta) Rz(gamma), (3, 3).

    Maps a vector's sensor-axis components (x, y, z) to model-frame components
    (X, Y, Z) = R (x, y, z). Each factor is the right-handed (active) rotation about the named
    axis, Rx(a) = [[1, 0, 0], [0, cos a, -sin a], [0, sin a, cos a]], as printed in Eq. (4):
    the sensor frame is the model frame turned by gamma about z, then beta about y, then alpha
    about x, all about the fixed model axes (equivalently x-y'-z'' intrinsic angles).
    """
    a, b, g = np.radians([alpha_deg, beta_deg, gamma_deg])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0.0, np.sin(b)], [0.0, 1.0, 0.0], [-np.sin(b), 0.0, np.cos(b)]])
    rz = np.array([[np.cos(g), -np.sin(g), 0.0], [np.sin(g), np.cos(g), 0.0], [0.0, 0.0, 1.0]])
    return rx @ ry @ rz


def _same_axis(transfer: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Diagonal H_ee of each 3x3 transfer, (nf, n_out, 3)."""
    return np.einsum("fnee->fne", np.asarray(transfer))


def transmissibility(transfer: ArrayLike) -> NDArray[np.float64]:
    """Eq. (3) per axis: T_e = |A_e| / |A_h,e| = |H_ee|, (nf, n_out, 3)."""
    return np.abs(_same_axis(transfer))


def phase_deg(transfer: ArrayLike) -> NDArray[np.float64]:
    """Phase of the same-axis response relative to the handle, degrees in (-180, 180], (nf, n_out, 3)."""
    return np.degrees(np.angle(_same_axis(transfer)))


def rss_transmissibility(transfer: ArrayLike,
                         amplitudes_m_s2: ArrayLike = (16.0, 16.0, 16.0)) -> NDArray[np.float64]:
    """Root-sum-square transmissibility (MODEL.md 4.2), (nf, n_out).

    The three axes are excited together but uncorrelated, axis e at amplitude a_e:
    rss = sqrt(sum_e sum_r |H_re|^2 a_e^2) / sqrt(sum_e a_e^2). It is 1 when H is the identity
    (the whole body moves with the handle) and for equal a_e equals ||H||_F / sqrt(3).
    """
    a2 = np.asarray(amplitudes_m_s2, dtype=np.float64) ** 2
    if a2.shape != (3,) or not np.all(np.isfinite(a2)) or a2.sum() <= 0:
        raise InvalidModelError(f"amplitudes_m_s2 must be three finite values, not all zero; got "
                                f"{amplitudes_m_s2}", stage=STAGE)
    power = np.einsum("fnre,e->fn", np.abs(np.asarray(transfer)) ** 2, a2)
    return np.sqrt(power / a2.sum())


def measured_response(transfer: ArrayLike, spectrum: MeasuredSpectrum
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Body-point acceleration spectra for a measured handle spectrum (MODEL.md 4.2, Eq. (4)).

    ``transfer`` (nfm, n_out, 3, 3) is solved at the spectrum's own frequencies: interpolated
    from a sweep it would miss every resonance between two swept frequencies.

    The spectrum's x, y, z values are the sensor-axis acceleration amplitudes at each measured
    frequency, read as one in-phase (real) vector per frequency: a_model = R a_sensor with R of
    Eq. (4) from ``spectrum.sensor_euler_deg``. A component's sign then carries a phase of 0
    or 180 degrees; the paper gives no cross-axis phase, and in-phase is what rotating
    magnitudes as a vector means. The response on axis r is |sum_e H_re a_e| and the rss is the
    magnitude of the response vector, sqrt(sum_r |sum_e H_re a_e|^2) (the axes are coherent here).

    Returns excitation_model (nfm, 3) m/s^2, response (nfm, n_out, 3) m/s^2, rss (nfm, n_out).
    """
    angles = spectrum.sensor_euler_deg
    R = euler_rotation(angles.alpha, angles.beta, angles.gamma)
    a_sensor = np.column_stack([spectrum.x_m_s2, spectrum.y_m_s2, spectrum.z_m_s2])
    a_model = a_sensor @ R.T
    H = np.asarray(transfer)
    if H.shape[0] != a_model.shape[0]:
        raise InvalidModelError(f"transfer at {H.shape[0]} frequencies for a spectrum of {a_model.shape[0]}",
                                stage=STAGE)
    vector = np.abs(np.einsum("fnre,fe->fnr", H, a_model))
    return a_model, vector, np.sqrt(np.sum(vector ** 2, axis=2))


def principal_resonance_hz(frequencies_hz: ArrayLike, magnitude: ArrayLike,
                           band_hz: tuple[float, float] = (3.0, 100.0)) -> float:
    """Frequency of the largest local maximum of a spectrum inside ``band_hz`` (MODEL.md 6).

    ``frequencies_hz`` (nf,) uniformly spaced, ``magnitude`` (nf,). The peak is refined by a
    parabola through the log-magnitudes of the grid maximum and its two neighbours, so it moves
    continuously with the model's parameters (what a calibration's finite differences need)
    instead of in steps of the grid. A spectrum without an interior local maximum in the band
    has no resonance there: InvalidModelError.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    y = np.log(np.maximum(np.asarray(magnitude, dtype=float), 1e-300))
    if f.ndim != 1 or y.shape != f.shape or f.size < 3 or np.ptp(np.diff(f)) > 1e-9 * f[-1]:
        raise InvalidModelError("principal resonance needs a uniform frequency grid of at least 3 points")
    interior = np.arange(1, f.size - 1)
    local_max = interior[(y[interior] > y[interior - 1]) & (y[interior] >= y[interior + 1])
                         & (f[interior] >= band_hz[0]) & (f[interior] <= band_hz[1])]
    if local_max.size == 0:
        raise InvalidModelError(f"no resonance peak between {band_hz[0]} and {band_hz[1]} Hz")
    j = local_max[np.argmax(y[local_max])]
    curvature = y[j - 1] - 2.0 * y[j] + y[j + 1]
    shift = 0.5 * (y[j - 1] - y[j + 1]) / curvature if curvature < 0 else 0.0
    return float(f[j] + shift * (f[j + 1] - f[j]))
