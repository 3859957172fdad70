"""Harmonic step on the coarse 30 N hand-arm model (MODEL.md 4.2; issue 3 'done when')."""

from __future__ import annotations

import numpy as np
import pytest

from solver import excitation
from solver.excitation import TABLE3_EULER_DEG
from solver.grip import GripSolver
from solver.harmonic import frequency_response
from solver.linearise import harmonic_result, linearise, output_selector, rigid_translation
from solver.mesh import build_mesh
from solver.request import Harmonic, SimulationRequest
from solver.system import HandArmSystem

ARM = ["shoulder", "upper_arm", "forearm", "wrist"]
GRID = np.arange(1.0, 501.0, 1.0)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model():
    req = SimulationRequest.model_validate({"grip_force_n": 30, "mesh": {"resolution": "coarse"},
                                            "analyses": ["grip", "harmonic"]})
    system = HandArmSystem(build_mesh(req.hand, req.handle, req.posture, "coarse"), req.parameters())
    state = GripSolver(system, 30.0).run()
    lin = linearise(system, state)
    selector, _ = output_selector(system, ARM)
    reduced = frequency_response(lin.K, lin.C, lin.M, lin.F, selector, GRID, method="reduced")
    return system, state, lin, selector, reduced


def test_linearised_system_is_symmetric(model):
    _, _, lin, _, _ = model
    for A in (lin.K, lin.C, lin.M):
        assert abs(A - A.T).max() <= 1e-10 * abs(A).max()


def test_high_frequency_isolation(model):
    *_, reduced = model
    rss = excitation.rss_transmissibility(reduced.transfer)
    assert np.all(rss[GRID >= 200].max(axis=0) < 0.5)


@pytest.mark.xfail(strict=True, reason="the coarse model's lowest mode, the elbow swinging sideways about "
                   "the shoulder-hand line on the soft shoulder and wrist joints, lies at 1.6 Hz and "
                   "amplifies the 1 Hz response of upper arm and forearm to about 1.3 (docs/harmonic.md)")
def test_low_frequency_limit(model):
    *_, reduced = model
    T = excitation.transmissibility(reduced.transfer)
    rss = excitation.rss_transmissibility(reduced.transfer)
    assert np.all((0.9 <= rss[0]) & (rss[0] <= 1.15)), rss[0]
    assert np.all((0.9 <= T[0]) & (T[0] <= 1.15)), T[0]


def test_principal_arm_resonance_in_a_plausible_band(model):
    _, _, _, _, reduced = model
    T = excitation.transmissibility(reduced.transfer)
    band = (GRID >= 5) & (GRID <= 100)
    for e in range(3):
        peak = GRID[band][np.argmax(T[band][:, :, e].mean(axis=1))]
        assert 5.0 < peak < 60.0, (e, peak)


@pytest.mark.xfail(strict=True, reason="the rigid-arm estimate (48 Hz per axis) overstates the peak: the "
                   "coarse model's arm is not rigid between handle and shoulder (modes at 7.5-14 Hz in the "
                   "thumb and palm, the x peak near 10 Hz); docs/harmonic.md")
def test_principal_arm_resonance_where_mass_and_stiffness_put_it(model):
    """Rayleigh quotient of the rigid translation of the whole model along each axis (the
    arm's mass on the supports' stiffness: contact in stick plus the shoulder springs) against
    the peak of the same-axis transmissibility at the arm points."""
    _, _, lin, _, reduced = model
    T = excitation.transmissibility(reduced.transfer)
    L = rigid_translation(model[0].bodies)
    k = np.einsum("ie,ie->e", L, lin.K @ L)
    m = np.einsum("ie,ie->e", L, lin.M @ L)
    estimate_hz = np.sqrt(k / m) / (2 * np.pi)
    band = (GRID >= 5) & (GRID <= 100)
    for e in range(3):
        peak = GRID[band][np.argmax(T[band][:, :, e].mean(axis=1))]
        assert 10.0 <= peak <= 50.0
        assert peak == pytest.approx(estimate_hz[e], rel=0.2), (e, peak, estimate_hz)


def test_reduced_sweep_matches_direct_within_one_percent(model):
    _, _, lin, selector, reduced = model
    sample = GRID[::25]
    direct = frequency_response(lin.K, lin.C, lin.M, lin.F, selector, sample, method="direct")
    T_red = excitation.transmissibility(reduced.transfer)[::25]
    T_dir = excitation.transmissibility(direct.transfer)
    np.testing.assert_allclose(T_red, T_dir, rtol=0.01, atol=1e-3 * T_dir.max())
    assert reduced.max_relative_error <= reduced.tolerance


def test_measured_spectrum_with_table3_angles_end_to_end(model):
    system, state, *_ = model
    angles = dict(zip(("alpha", "beta", "gamma"), TABLE3_EULER_DEG["steering_wheel"]))
    spec = Harmonic.model_validate({
        "frequencies_hz": [float(f) for f in range(5, 201, 5)], "output_points": ["wrist", "hand_dorsum"],
        "measured_spectrum": {"frequencies_hz": [20.0, 87.0, 174.0], "x_m_s2": [0.5, 2.0, 0.8],
                              "y_m_s2": [0.3, 1.5, 0.6], "z_m_s2": [0.4, 2.5, 1.0],
                              "sensor_euler_deg": angles}})
    out = harmonic_result(system, state, spec)
    m = out.measured
    R = excitation.euler_rotation(angles["alpha"], angles["beta"], angles["gamma"])
    assert m is not None and set(m.points) == {"wrist", "hand_dorsum"}
    # the excitation in model axes keeps the sensor's total magnitude (a rotation)
    sensor = np.array([[0.5, 0.3, 0.4], [2.0, 1.5, 2.5], [0.8, 0.6, 1.0]])
    model_axes = np.column_stack([m.excitation_m_s2[a] for a in "xyz"])
    np.testing.assert_allclose(np.linalg.norm(model_axes, axis=1), np.linalg.norm(sensor, axis=1), rtol=1e-9)
    assert not np.allclose(model_axes, sensor)
    assert np.allclose(R @ R.T, np.eye(3))
    for p in m.points.values():
        assert all(v >= 0 for v in p["rss"])
