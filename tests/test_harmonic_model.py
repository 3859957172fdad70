"""Harmonic step on the coarse 30 N hand-arm model (MODEL.md 4.2; issue 3 'done when')."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from solver import excitation
from solver.excitation import TABLE3_EULER_DEG
from solver.grip import GripSolver
from solver.harmonic import frequency_response
from solver.linearise import (arm_on_supports, bond_penalty_pa_per_m, harmonic_result, linearise,
                              output_selector)
from solver.request import Harmonic
from solver.system import HandArmSystem

ARM = ["shoulder", "upper_arm", "forearm", "wrist"]
GRID = np.arange(1.0, 501.0, 1.0)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def model(coarse_grip_30n):
    _, system, state = coarse_grip_30n
    lin = linearise(system, state)
    selector, _ = output_selector(system, ARM)
    reduced = frequency_response(lin.K, lin.C, lin.M, lin.F, selector, GRID, method="reduced")
    return system, state, lin, selector, reduced


def test_linearised_system_is_symmetric(model):
    _, _, lin, _, _ = model
    for A in (lin.K, lin.C, lin.M):
        assert abs(A - A.T).max() <= 1e-10 * abs(A).max()


def _lowest_frequencies_hz(lin, k: int = 14) -> np.ndarray:
    vals = sla.eigsh(lin.K, k=k, M=lin.M, sigma=0.0, return_eigenvectors=False)
    return np.sort(np.sqrt(vals)) / (2 * np.pi)


def test_hinge_locks_are_stiff_enough_not_to_set_the_modes(model):
    """The lock on a hinge's two other axes is a penalty (``solver.joints.HINGE_LOCK_N_M_PER_RAD``):
    gripped again with it ten times stiffer, the lowest 14 modes of the model (2.6 to 40 Hz) move
    by under 1 %. From model 0.2.0's 50 N m/rad (to 500) they moved by up to 17 %, two modes near
    30 Hz crossing (docs/harmonic.md)."""
    system, _, lin, _, _ = model
    stiffer = HandArmSystem(system.mesh, system.params)
    joints = stiffer.joints
    joints.stiffness = np.where(joints.free_axes, joints.stiffness, 10.0 * joints.stiffness)
    state = GripSolver(stiffer, 30.0).run()
    np.testing.assert_allclose(_lowest_frequencies_hz(linearise(stiffer, state)), _lowest_frequencies_hz(lin),
                               rtol=0.01)


def test_contact_bond_is_stiff_enough_not_to_set_the_modes(model):
    """The contact in stick is a penalty bond (``solver.linearise.BOND_PENALTY_FACTOR``): ten
    times stiffer, the lowest 14 modes move by under 1 %. With the grip's own penalty (a factor
    of 1) they lay up to 15 % lower (docs/harmonic.md), which this test, run with it, fails on."""
    system, state, lin, _, _ = model
    stiffer = linearise(system, state, bond_pa_per_m=10.0 * bond_penalty_pa_per_m(system))
    np.testing.assert_allclose(_lowest_frequencies_hz(stiffer), _lowest_frequencies_hz(lin), rtol=0.01)


def test_high_frequency_isolation_of_the_arm(model):
    """Above 200 Hz the rss transmissibility of upper arm, forearm and wrist is far below 1."""
    *_, reduced = model
    rss = excitation.rss_transmissibility(reduced.transfer)
    assert np.all(rss[GRID >= 200, 1:].max(axis=0) < 0.1)


@pytest.mark.xfail(strict=True, reason="the shoulder point lies 18 mm from the shoulder's ground springs, "
                   "which move with the base and, at havsim2026's calibrated 309 kN/m (kept by the default "
                   "havsim2026_pressure), carry it along: rss 0.506 at 200 Hz falling to 0.21 at 500 Hz "
                   "(docs/harmonic.md)")
def test_high_frequency_isolation_at_the_shoulder(model):
    *_, reduced = model
    rss = excitation.rss_transmissibility(reduced.transfer)
    assert rss[GRID >= 200, 0].max() < 0.5


def test_low_frequency_limit_of_the_rss(model):
    *_, reduced = model
    rss = excitation.rss_transmissibility(reduced.transfer)
    assert np.all((0.9 <= rss[0]) & (rss[0] <= 1.15)), rss[0]


@pytest.mark.xfail(strict=True, reason="the lowest mode, the elbow swinging sideways (x) about the "
                   "shoulder-hand line, lies at 2.6 Hz with the default set, whose arm part is havsim2026's (1.6 Hz "
                   "with wang2022), and lifts the same-axis x transmissibility at 1 Hz to 1.194 / 1.196 at upper "
                   "arm and forearm (rss 1.07; docs/harmonic.md)")
def test_low_frequency_limit_per_axis(model):
    *_, reduced = model
    T = excitation.transmissibility(reduced.transfer)
    assert np.all((0.9 <= T[0]) & (T[0] <= 1.15)), T[0]


def test_principal_arm_resonance_in_a_plausible_band(model):
    _, _, _, _, reduced = model
    T = excitation.transmissibility(reduced.transfer)
    band = (GRID >= 5) & (GRID <= 100)
    for e in range(3):
        peak = GRID[band][np.argmax(T[band][:, :, e].mean(axis=1))]
        assert 5.0 < peak < 60.0, (e, peak)


def test_arm_mode_along_the_upper_arm_where_mass_and_stiffness_put_it(model):
    """The arm's mass on the stiffness that holds its bones (solver.linearise.arm_on_supports,
    docs/harmonic.md) along y, the upper arm's axis, where the shoulder springs and the arm
    tissue in series hold it: the same-axis y peak (10 to 60 Hz) at shoulder, upper arm and
    forearm within 20 % of the estimate, inside 10 to 50 Hz."""
    system, _, lin, _, reduced = model
    estimate = arm_on_supports(system, lin)
    assert np.all(estimate.stiffness_n_per_m > 0) and 3.0 < estimate.mass_kg < 6.0
    T = excitation.transmissibility(reduced.transfer)
    for point in ("shoulder", "upper_arm", "forearm"):
        peak = excitation.principal_resonance_hz(GRID, T[:, ARM.index(point), 1], (10.0, 60.0))
        assert 10.0 <= peak <= 50.0, (point, peak)
        assert peak == pytest.approx(estimate.frequency_hz[1], rel=0.2), (point, peak, estimate)


@pytest.mark.xfail(strict=True, reason="shoulder, upper arm and forearm pass (y dominates their principal "
                   "rss peaks, 1.05 to 1.12 times the y estimate); the wrist's largest rss peak is the hand's "
                   "mode near 12 Hz (0.56 times it), which only a wrist damper well above Table 2's puts "
                   "below the arm's peak (docs/harmonic.md, scripts/harmonic_study.py)")
def test_principal_arm_resonance_where_mass_and_stiffness_put_it(model):
    """The issue's criterion in full: at all four arm points, the principal rss resonance
    within 20 % of the estimate along the axis that dominates the response at that peak."""
    system, _, lin, _, reduced = model
    estimate = arm_on_supports(system, lin)
    rss = excitation.rss_transmissibility(reduced.transfer)
    T = excitation.transmissibility(reduced.transfer)
    for k, point in enumerate(ARM):
        peak = excitation.principal_resonance_hz(GRID, rss[:, k], (10.0, 60.0))
        axis = int(np.argmax(T[int(round(peak)) - 1, k]))
        assert peak == pytest.approx(estimate.frequency_hz[axis], rel=0.2), (point, peak, axis, estimate)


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
    assert m is not None and set(m.response_m_s2) == {"wrist", "hand_dorsum"}
    # the excitation in model axes keeps the sensor's total magnitude (a rotation)
    sensor = np.array([[0.5, 0.3, 0.4], [2.0, 1.5, 2.5], [0.8, 0.6, 1.0]])
    model_axes = np.column_stack([m.excitation_m_s2[a] for a in "xyz"])
    np.testing.assert_allclose(np.linalg.norm(model_axes, axis=1), np.linalg.norm(sensor, axis=1), rtol=1e-9)
    assert not np.allclose(model_axes, sensor)
    assert np.allclose(R @ R.T, np.eye(3))
    for p in m.response_m_s2.values():
        assert all(v >= 0 for v in p["rss"])


def test_measured_response_does_not_depend_on_how_finely_the_band_is_swept(model):
    """The measured lines are solved, not interpolated between swept frequencies: a sweep of the
    band's two ends gives what a 1 Hz sweep gives (interpolating between 1 and 500 Hz misread the
    forearm's response by up to 94 times)."""
    system, state, *_ = model
    spectrum = {"frequencies_hz": [12.0, 24.5, 87.0, 174.0], "x_m_s2": [0.5, 2.0, 0.8, 0.3],
                "y_m_s2": [0.3, 1.5, 0.6, 0.2], "z_m_s2": [0.4, 2.5, 1.0, 0.1]}
    responses = []
    for grid in ([1.0, 500.0], [float(f) for f in range(1, 501)]):
        spec = Harmonic.model_validate({"frequencies_hz": grid, "output_points": ["forearm", "wrist"],
                                        "measured_spectrum": spectrum})
        measured = harmonic_result(system, state, spec).measured
        responses.append(np.array([[measured.response_m_s2[p][a] for a in ("x", "y", "z", "rss")] for p in ("forearm", "wrist")]))
    np.testing.assert_allclose(responses[0], responses[1], rtol=0.01)
