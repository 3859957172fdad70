"""The quasi-static grip on the coarse hand-arm model (MODEL.md 4.1, issue 2 'done when')."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from conftest import background_result, in_subprocess
from solver import pipeline
from solver.grip import ALPHA, GripSettings, GripSolver, _BorderedFactor
from solver.post import grip_result
from solver.handarm import SKIN_GROUPS
from solver.linalg import Refactorizer
from solver.request import SimulationRequest
from solver.result import FINGERS, GripResult
from solver.system import HandArmSystem


def _request(force: float, resolution: str = "coarse") -> SimulationRequest:
    return SimulationRequest.model_validate({"grip_force_n": force, "mesh": {"resolution": resolution}})


def _peaks(grips: dict[float, GripResult], measure: str = "max_pressure_kpa") -> dict[float, dict[str, float]]:
    """Per force, per finger: the point peak pressure (kPa), or another FingerContact measure."""
    out = {force: {f: getattr(g.fingers[f], measure) for f in FINGERS} for force, g in grips.items()}
    print(f"{measure}:", out)
    return out


@pytest.fixture(scope="module")
def gripped(coarse_grip_30n):
    _, system, state = coarse_grip_30n
    return system, state


def test_finger_forces_match_table1_shares(gripped):
    system, state = gripped
    forces = state.contact.group_normal_force_n[[SKIN_GROUPS.index(f) for f in FINGERS]]
    assert abs(forces.sum() - 30.0) <= 0.02 * 30.0
    np.testing.assert_allclose(forces, ALPHA * 30.0, rtol=0.05)


def _set_ratio() -> list[float]:
    """DIP : PIP : MCP of the default set (the paper's 1 : 3.46 : 5.52 in wang2022, refitted in
    havsim2026_pressure)."""
    p = _request(30.0).parameters()
    return [1.0, p.moment_ratio_pip / p.moment_ratio_dip, p.moment_ratio_mcp / p.moment_ratio_dip]


def test_moments_close_the_fingers_in_the_set_ratio(gripped):
    system, state = gripped
    assert np.all(state.scales > 0), "every finger needs a flexing moment to press on the handle"
    np.testing.assert_allclose(system.moment_ratio / system.moment_ratio[0], _set_ratio())


def test_gripped_hand_is_in_equilibrium(gripped):
    """Applied joint moments are internal pairs, so the contact forces on the skin (normal and
    friction) must balance the shoulder's ground-spring reactions, force and moment."""
    system, state = gripped
    u = state.u.reshape(-1)
    f_contact = state.contact.force.reshape(-1, 3)
    f_ground = -(system.ground @ u).reshape(-1, 3)
    x = system.mesh.nodes + state.u
    total = f_contact.sum(0) + f_ground.sum(0)
    moment = np.cross(x, f_contact).sum(0) + np.cross(x, f_ground).sum(0)
    scale = np.abs(f_contact).sum()
    assert np.linalg.norm(total) < 1e-3 * scale
    assert np.linalg.norm(moment) < 1e-3 * scale * 0.1


def test_contact_only_on_hand_and_pressure_positive(gripped):
    system, state = gripped
    c = state.contact
    assert np.all(c.pressure_pa >= 0.0)
    for f in FINGERS:
        assert c.group_max_pressure_pa[SKIN_GROUPS.index(f)] > 1e3
    assert c.group_normal_force_n[SKIN_GROUPS.index("arm")] == 0.0


def test_contact_converges_and_is_reported_as_found(gripped):
    """The Uzawa updates stop once the next would change no face pressure by more than
    ``augment_tol_relative`` of the peak, or at ``GripSettings.augmentations``; the state keeps
    that change and the result says whether it met the tolerance and how deep the skin still
    sinks into the handle, on the same face-mean gap as the pressure law p_s = lambda_s - eps_n g_s
    (docs/grip.md). With one pressure per face the constraint converges: the coarse 30 N grip
    meets the tolerance with tens of microns left, under 2 % of the skin's thickness (measured
    with havsim2026: 1.5 %, 6 um after 4 updates; with havsim2026_pressure, whose softer
    small-strain tissue halves eps_n, so the same multiplier change leaves twice the gap: 1.7 %,
    21 um after 6 with v2, 1.6 %, 25 um after 6 with v3)."""
    system, state = gripped
    c = state.contact
    assert state.augmentation_change_relative == pytest.approx(
        system.contact.multiplier_change(c) / c.group_max_pressure_pa.max(), rel=1e-12)
    g = grip_result(system, state, _request(30.0))
    assert g.contact_converged == (g.augmentation_change_relative <= g.convergence_criteria["augment_tol_relative"])
    assert g.contact_converged
    pressed = np.flatnonzero(c.face_pressure_pa > 0)
    deepest = pressed[np.argmin(c.face_gap_m[pressed])]
    assert g.contact_penetration_um == pytest.approx(-1e6 * c.face_gap_m[deepest])
    assert 0.0 < g.contact_penetration_um < 0.02 * 1e3 * system.params.skin_thickness_mm
    assert c.face_pressure_pa[deepest] == pytest.approx(system.contact.multipliers[deepest]
                                                        - system.contact.eps_n * c.face_gap_m[deepest], rel=1e-12)


def test_result_document_reports_the_grip(coarse_grip_30n):
    """The grip part of the result document (``pipeline.run`` end to end, provenance and the VTU
    artifact included, is run by the worker tests)."""
    request, system, state = coarse_grip_30n
    g = grip_result(system, state, request)
    assert g.converged and abs(g.grip_force_n - 30.0) < 0.6
    assert set(g.fingers) == {"thumb", "index", "middle", "ring", "little", "palm"}
    _, pip, mcp = _set_ratio()
    for f in FINGERS:
        m = g.fingers[f].joint_moments_n_m
        assert m.pip / m.dip == pytest.approx(pip) and m.mcp / m.dip == pytest.approx(mcp)
    p = np.array(g.pressure_map.pressure_kpa)
    assert p.shape == (len(g.pressure_map.y_mm), len(g.pressure_map.theta_deg))
    assert p.max() > 0


BACKGROUND_FIXTURE = "mesh_study"
"""The fixture that takes ``start_in_background``'s outcome (conftest)."""

TABLE4_FORCES_N = (5.0, 10.0, 20.0, 40.0)
MESH_STUDY = ((("fine", 20.0),),
              (("default", 20.0), ("default", 40.0)) + tuple(("coarse", f) for f in TABLE4_FORCES_N))
"""The mesh study's grips (resolution, force): the fine and the default mesh at 20 N, Table 4's
held-out force, the default mesh at 40 N (the grip whose first load step once failed) and the
coarse mesh at Table 4's forces, in two shares of about equal cost (with one thread each, on a
slower host, 2026-12-22: the fine grip about 670 s, a default one 260 to 300 s, a coarse one 35
s). Until 2026-12-22 the force sweep ran on the default mesh, 8 minutes of one core more, which
took the suite to 30 minutes on that host; the default mesh's Table 4 is the validation
report's (docs/validation.md)."""


MESH_STUDY_NICENESS = 10
"""The mesh study yields the cores to the session and to ccx's cross-check, whose run has a time
limit (30 min) and which, at an equal share of four processes on two cores, came within minutes of
it on a slower host (2026-12-21); the tests that read its results run last (conftest)."""


def _grips(runs: tuple[tuple[str, float], ...]) -> dict[tuple[str, float], GripResult]:
    """The grip result of each (resolution, force)."""
    return {(res, force): pipeline.run(_request(force, res)).result.grip for res, force in runs}


def start_in_background(workdir: Path) -> dict[tuple[str, float], GripResult]:
    """The mesh study's five grips, in two processes of their own (so that both cores work on it
    to its end), started by conftest as the session begins, beside the other tests."""
    with ThreadPoolExecutor(len(MESH_STUDY)) as pool:
        shares = list(pool.map(partial(in_subprocess, niceness=MESH_STUDY_NICENESS),
                               [partial(_grips, runs) for runs in MESH_STUDY]))
    return {run: grip for share in shares for run, grip in share.items()}


@pytest.fixture(scope="module")
def mesh_study(request) -> dict[tuple[str, float], GripResult]:
    return background_result(request)


@pytest.fixture(scope="module")
def force_sweep(mesh_study) -> dict[float, GripResult]:
    """The coarse grips at Table 4's forces."""
    return {force: mesh_study["coarse", force] for force in TABLE4_FORCES_N}


@pytest.fixture(scope="module")
def default_sweep(mesh_study) -> dict[float, GripResult]:
    """The default-mesh grips at 20 and 40 N."""
    return {force: mesh_study["default", force] for force in (20.0, 40.0)}


@pytest.mark.slow
def test_peaks_rise_with_force(force_sweep, default_sweep):
    """Issue 2: every finger's peak pressure rises with the grip force (coarse mesh: 5, 10, 20,
    40 N; default mesh: 20, 40 N) and is of Table 4's order, tens to hundreds of kPa. Measured
    2026-12-22 (model 0.6.1, havsim2026_pressure v3, coarse), index / middle / ring / little:
    59.5 / 25.6 / 31.6 / 17.6, 107 / 48.9 / 55.8 / 38.4, 161 / 77.6 / 87.1 / 70.6, 248 / 145 /
    155 / 129 kPa; the default mesh's are in docs/validation.md."""
    for sweep in (force_sweep, default_sweep):
        peaks = _peaks(sweep)
        for finger in FINGERS:
            series = [peaks[f][finger] for f in sorted(peaks)]
            assert all(b > a for a, b in zip(series, series[1:])), (finger, series)
        assert all(10.0 < v < 2000.0 for p in peaks.values() for v in p.values()), peaks


@pytest.mark.slow
def test_peaks_highest_under_index_and_middle(force_sweep, default_sweep):
    """Table 4's ordering in the paper's model: at every force the highest peak is under the
    index or the middle finger, on the coarse mesh at 5 to 40 N and on the default mesh at 20 and
    40 N. On the default mesh, measured 2026-12-14 (model 0.5.0, havsim2026), index / middle / ring /
    little: 31.9 / 33.2 / 32.9 / 21.0, 53.5 / 48.3 / 38.8 / 28.0, 78.7 / 63.1 / 50.9 / 43.3, 129.5
    / 108.9 / 78.9 / 67.7 kPa at 5, 10, 20, 40 N; 2026-12-20 with havsim2026_pressure v2: 68 / 50
    / 54 / 42, 113 / 95 / 83 / 64, 185 / 157 / 119 / 92, 315 / 281 / 200 / 177; with v3: 75 / 51 /
    54 / 40, 130 / 103 / 88 / 63, 221 / 187 / 130 / 108, 370 / 334 / 230 / 211 (docs/validation.md).
    With the plain tetra10 of model 0.4 the ring finger was highest at 10 N on the default mesh
    (66.7 against the index's 60.9 kPa)."""
    for sweep in (force_sweep, default_sweep):
        for force, p in _peaks(sweep).items():
            assert max(p, key=p.get) in ("index", "middle"), (force, p)


@pytest.mark.slow
def test_sensor_peaks_rise_with_force_highest_under_index_and_middle(force_sweep):
    """Read as a 6 mm pressure sensor reads it (``sensor_peak_pressure_kpa``, the measure that
    converges with the mesh, docs/grip.md): every finger's peak rises with the grip force and the
    index or middle finger's is the highest; the sensor reads less than the point peak (not a
    bound in general, the sampled quadratic field can exceed its quadrature-point values, but
    far below it here where the patches are several mm)."""
    sensor, point = _peaks(force_sweep, "sensor_peak_pressure_kpa"), _peaks(force_sweep)
    for finger in FINGERS:
        series = [sensor[f][finger] for f in sorted(sensor)]
        assert all(b > a for a, b in zip(series, series[1:])), (finger, series)
    for force, p in sensor.items():
        assert max(p, key=p.get) in ("index", "middle"), (force, p)
        assert all(0.0 < p[f] <= point[force][f] for f in FINGERS), (force, p, point[force])


@pytest.fixture(scope="module")
def fine_20n(mesh_study) -> GripResult:
    return mesh_study["fine", 20.0]


def _fine_to_default(fine: GripResult, default: GripResult, measure: str) -> dict[str, float]:
    ratios = {f: getattr(fine.fingers[f], measure) / getattr(default.fingers[f], measure) for f in FINGERS}
    print(f"fine / default {measure}:", ratios)
    return ratios


@pytest.mark.slow
def test_default_and_fine_meshes_agree_on_the_sensor_peaks(default_sweep, fine_20n):
    """Issue 2's mesh convergence at 20 N (the held-out row of Table 4), read as a 6 mm sensor
    reads it: every finger's ``sensor_peak_pressure_kpa`` on the fine mesh (108,747 dofs) within
    10 % of the default mesh's, both grips with the contact converged. Measured 2026-12-20
    (model 0.5.0), index / middle / ring / little: with havsim2026_pressure v2 default 113 / 96 /
    70 / 57 kPa, fine 120 / 95 / 69 / 54 (+6.4 / -1.0 / -2.1 / -5.1 %), the fine grip 67
    iterations; with v3 default 121 / 102 / 72 / 58, fine 131 / 100 / 70 / 55 (+8.3 / -1.2 / -2.4
    / -4.8 %). At 30 N v3's index finger misses by +11.7 % (docs/validation.md, docs/grip.md)."""
    default = default_sweep[20.0]
    assert fine_20n.contact_converged and default.contact_converged
    for finger, ratio in _fine_to_default(fine_20n, default, "sensor_peak_pressure_kpa").items():
        assert ratio == pytest.approx(1.0, abs=0.10), (finger, ratio)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="with havsim2026_pressure v3's strain-stiffening pads the index and little fingers' "
                   "point peaks at 20 N are 11.8 and 15.1 % lower on the fine mesh (default 221 / 187 / 130 / "
                   "108 kPa, fine 195 / 183 / 130 / 92: -11.8 / -2.2 / -0.8 / -15.1 %, 2026-12-20; v2: -7.5 / "
                   "-2.4 / -6.4 / -11.0 %); with havsim2026 all four were within 7 %. The default mesh "
                   "with its pads or whole fingers refined to the fine mesh's 2.4 mm gives the index finger "
                   "221 / 233 kPa, the fine mesh with its pads at 1.7 mm 226: over eight meshes the face peak scatters by 10 to 15 % either way "
                   "with no trend in the node count (docs/grip.md, scripts/peak_mesh_variants.py)")
def test_default_and_fine_meshes_agree_on_the_face_peaks(default_sweep, fine_20n):
    """Issue 2's criterion on the point peak (``max_pressure_kpa``, the measure of Table 4):
    every finger's within 10 % between the fine and the default mesh at 20 N. With the plain
    tetra10 of model 0.4 the 30 N peaks differed by up to 32 % (docs/grip.md)."""
    for finger, ratio in _fine_to_default(fine_20n, default_sweep[20.0], "max_pressure_kpa").items():
        assert ratio == pytest.approx(1.0, abs=0.10), (finger, ratio)


@pytest.mark.slow
def test_iteration_count_includes_the_attempts_that_were_cut_back(coarse_grip_30n):
    """A load step that does not converge in ``max_iterations`` is cut back; the state's
    iteration count (the result's ``newton_iterations``) includes the failed attempt's
    iterations, each step's record only its accepted attempt. The coarse 30 N grip's first
    step (0.25) takes 11 iterations, so with a cap of 10 it is cut back (3 times, 66 iterations,
    measured 2026-12-21; with a cap of 8, 5 times and 88 iterations)."""
    _, system, _ = coarse_grip_30n
    settings = GripSettings(max_iterations=10, max_cutbacks=12, load_steps=(0.25,), augmentations=0)
    state = GripSolver(HandArmSystem(system.mesh, system.params), 30.0, settings).run()
    cutbacks = sum(s.cutbacks for s in state.steps)
    assert cutbacks >= 1, state.steps
    assert state.iterations == sum(s.iterations for s in state.steps) + settings.max_iterations * cutbacks


def test_trust_region_grows_after_predicted_steps_and_shrinks_after_surprises():
    """``_adapt_radius``: the next correction after a step of fraction t along dz is predicted as
    (1 - t)|dz|; at least half that decrease doubles the radius (capped), growth halves it
    (never below the base caps), anything between keeps it."""
    s = GripSettings()
    solver = GripSolver(None, 30.0, s)
    assert solver._adapt_radius(4.0, 0.2, 10.0, 8.9) == 8.0            # 8.9 <= (1 - 0.1) 10
    assert solver._adapt_radius(s.trust_max_factor, 0.2, 10.0, 1.0) == s.trust_max_factor
    assert solver._adapt_radius(4.0, 0.2, 10.0, 9.5) == 4.0            # between: unchanged
    assert solver._adapt_radius(4.0, 0.2, 10.0, 10.5) == 2.0           # grew: halved
    assert solver._adapt_radius(1.0, 0.2, 10.0, 10.5) == 1.0           # not below the base caps


def test_first_load_step_is_halved_until_it_carries_at_most_its_force():
    """``_load_schedule``: the first of ``load_steps`` halved until it carries at most
    ``first_step_max_force_n`` of grip force, the schedule a cut-back of the first step leaves."""
    s = GripSettings()
    assert GripSolver(None, 30.0, s)._load_schedule() == list(s.load_steps)          # 7.5 N first
    assert GripSolver(None, 40.0, s)._load_schedule() == [0.125, *s.load_steps]      # 5 N first
    assert GripSolver(None, 100.0, s)._load_schedule() == [0.0625, 0.125, *s.load_steps]
    assert GripSolver(None, 5.0, GripSettings(first_step_max_force_n=0.5))._load_schedule()[0] == 0.0625


def test_grip_converges_in_few_newton_iterations(gripped):
    """The adaptive trust region and the simplified-Newton convergence test (docs/grip.md): the
    load steps take 48 to 51 iterations with havsim2026 (with the fixed 0.02 rad / 0.5 mm cap the
    grip of model 0.3 took 66 before its augmentations), each augmented-Lagrangian update 2 to 7
    more (measured, model 0.5: 18, 7-8, 9-10, 7-8, 7, then 5, 4, 3 in three runs); with
    havsim2026_pressure v2 12, 6, 5, 6, 6 = 35, then 7, 3, 3, 3, 3, 2, with v3 12, 8, 6, 9, 6 = 41,
    then 5, 3, 3, 3, 3, 3 (2026-12-20). PARDISO's threaded
    factorisation is not bitwise reproducible; with load steps 0.25, 0.5, 0.75, 1 the 0.5 step
    took 8, 16, 17 or 38 iterations or was cut back (six runs), hence the 0.375 step, and one
    cut-back is still allowed."""
    _, state = gripped
    last_load = next(i for i, s in enumerate(state.steps) if s.load_factor == 1.0)
    loads, updates = state.steps[:last_load + 1], state.steps[last_load + 1:]
    assert sum(s.iterations for s in loads) <= 55, [(s.load_factor, s.iterations) for s in state.steps]
    assert all(s.iterations <= 8 for s in updates), [s.iterations for s in updates]
    assert sum(s.cutbacks for s in state.steps) <= 1


@pytest.mark.slow
def test_mesh_study_grips_converge_without_wasted_attempts(mesh_study):
    """On the default mesh the compressed palmar skin once held the Newton in limit cycles (385
    iterations with cut-backs at 30 N with a bare St Venant-Kirchhoff membrane); with the
    tension-field skin (docs/elements.md) every grip of the mesh study (coarse 5 to 40 N, default
    20 and 40 N, fine 20 N) converges in about as many iterations as the coarse 30 N grip, every load step
    ending on its criteria, and the fingers on their Table 1 shares. Measured on the default mesh
    2026-12-14 (model 0.5.0, havsim2026): 63 / 59 / 66 / 79 iterations at 5 / 10 / 20 / 40 N, 4 to
    6 augmentation solves each, no cut-back (the coarse 30 N grip: 61 to 62); 2026-12-20 with
    havsim2026_pressure v2: 63 / 63 / 66 / 65; with v3: 66 / 66 / 73 / 126, the 40 N grip's first
    step (0.25, 10 N) failing after 40 iterations and cut back to 0.125. Since the first step
    carries at most 7.5 N (``GripSolver._load_schedule``, 2026-12-21) the default 40 N grip starts
    at 0.125: 83 iterations. 2026-12-22 (model 0.6.1, v3): coarse 48 / 65 / 61 / 67 at 5 / 10 / 20
    / 40 N. The bound is on every iteration done (``newton_iterations``), so a 40-iteration failed
    attempt breaks it."""
    tol = GripSettings().force_tol_n
    for (resolution, force), g in mesh_study.items():
        steps = [(s.load_factor, s.iterations, s.cutbacks) for s in g.load_steps]
        assert g.newton_iterations <= 95, (resolution, force, steps)
        assert all(s.residual_norm <= tol for s in g.load_steps), (resolution, force, g.load_steps)
        forces = [g.fingers[f].contact_force_n for f in FINGERS]
        np.testing.assert_allclose(forces, ALPHA * force, rtol=2e-3)


def test_bordered_solve_keeps_the_moment_of_a_finger_off_the_handle():
    """A finger with no face in contact (a zero row of G) gets ds_i = 0 and the rest of the
    bordered system is solved exactly: K dz - M ds = rhs, and G dz = -g on the touching rows."""
    rng = np.random.default_rng(4)
    n = 12
    a = rng.standard_normal((n, n))
    k = sp.csr_matrix(a @ a.T + n * np.eye(n))
    moments = rng.standard_normal((n, 4))
    grad = rng.standard_normal((4, n))
    grad[2] = 0.0
    rhs, g = rng.standard_normal(n), rng.standard_normal(4)
    dz, ds = _BorderedFactor.of(Refactorizer(), k, moments, grad).solve(rhs, g)
    assert ds[2] == 0.0
    np.testing.assert_allclose(k @ dz - moments @ ds, rhs, atol=1e-10)
    touching = [0, 1, 3]
    np.testing.assert_allclose(grad[touching] @ dz, -g[touching], atol=1e-10)
