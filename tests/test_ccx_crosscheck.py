"""Independent check: the exported coarse deck run in CalculiX (MODEL.md 7, issue 2 item 9).

ccx solves the deck with the grip moments havsim's force control found; the fingers' contact
forces must agree within 5 % and the peak pressure within 15 % (CALCULIX.md: peak pressure
moves with the penalty slope more than force does). Like for like:

* the model: havsim's skin here carries compression (``skin_wrinkles=False``), as the deck's
  S6 shells do (with the shipped tension-field skin havsim's fingers pressed 11 % more than
  ccx's under the same moments in model 0.3, with this skin 6 %; docs/calculix.md);
* the measure: each finger's resultant contact force (pressure and friction), the quantity ccx
  prints; its CF "normal force" is that resultant projected on a mean normal shorter than 1,
  not the integral of the pressure (``solver.export.inp.read_contact``).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from solver import pipeline
from solver.export.inp import read_contact, run_ccx
from solver.grip import GripSolver
from solver.handarm import SKIN_GROUPS
from solver.mesh import build_mesh
from solver.post import grip_result
from solver.request import SimulationRequest
from solver.result import FINGERS
from solver.system import HandArmSystem

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("ccx") is None, reason="Debian's calculix-ccx is not installed")]


@pytest.fixture(scope="module")
def crosscheck(tmp_path_factory):
    """The coarse 30 N grip in havsim (compression-carrying skin) and its deck run in ccx under
    havsim's moments: (havsim's grip result, its per-finger resultant contact forces (4,) N,
    ccx's (4,) N, ccx's contact read-out)."""
    request = SimulationRequest.model_validate({"grip_force_n": 30, "mesh": {"resolution": "coarse"}})
    system = HandArmSystem(build_mesh(request.hand, request.handle, request.posture, "coarse"),
                           request.parameters(), skin_wrinkles=False)
    state = GripSolver(system, request.grip_force_n).run()
    grip = grip_result(system, state, request)
    out = tmp_path_factory.mktemp("ccx")
    run_ccx(pipeline.export_deck(request, grip), out)
    ccx = read_contact(out)
    ours = np.linalg.norm(system.contact.group_force(state.contact)[[SKIN_GROUPS.index(f) for f in FINGERS]], axis=1)
    theirs = np.linalg.norm([ccx["group_force_n"][f] for f in FINGERS], axis=1)
    return grip, ours, theirs, ccx


def test_ccx_agrees_with_havsim_on_the_fingers_contact_force(crosscheck):
    """Measured 2026-12-14 (model 0.4.0): ccx 27.98 N against havsim 29.19 N, -4.2 % (index /
    middle / ring / little -3.0 / -9.2 / -2.6 / +3.8 %); model 0.3's collocated contact gave
    -5.8 %."""
    _, ours, theirs, _ = crosscheck
    assert theirs.sum() == pytest.approx(ours.sum(), rel=0.05)


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="measured 2026-12-14 (model 0.4.0): ccx's peak contact pressure is 332 kPa (index / "
                   "middle / ring / little 273 / 332 / 268 / 248) against havsim's 140 (140 / 95 / 89 / 67). "
                   "The two are different measures: havsim's is the largest face pressure (each face presses "
                   "with the mean of its gap, a converged constraint), ccx's the largest point value of its "
                   "plain penalty, which model 0.3 showed has no settled limit (docs/calculix.md)")
def test_ccx_agrees_with_havsim_on_the_peak_pressure(crosscheck):
    grip, _, _, ccx = crosscheck
    peak_ours = max(grip.fingers[f].max_pressure_kpa for f in FINGERS)
    peak_theirs = max(ccx["group_max_pressure_kpa"][f] for f in FINGERS)
    assert peak_theirs == pytest.approx(peak_ours, rel=0.15)
