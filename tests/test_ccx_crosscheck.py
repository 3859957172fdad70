"""Independent check: the exported coarse deck run in CalculiX (MODEL.md 7, issue 2 item 9).

ccx solves the deck with the grip moments havsim's force control found; the fingers' contact
forces must agree within 5 % and the peak pressure within 15 % (CALCULIX.md: peak pressure
moves with the penalty slope more than force does). Like for like:

* the model: havsim's skin here carries compression (``skin_wrinkles=False``), as the deck's
  S6 shells do; with the shipped tension-field skin havsim's fingers press 11 % more than
  ccx's under the same moments, with this skin 6 % (docs/calculix.md);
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


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="measured 2026-12-13 (model 0.3.0): under havsim's 30 N moments the four fingers' "
                   "resultant contact forces sum to 27.1 N in ccx against 28.8 N in havsim (-5.8 %; index / "
                   "middle / ring / little -4.5 / -9.9 / -5.8 / +1.5 %), with peaks of 268 / 342 / 204 / 224 kPa "
                   "against 160 / 165 / 112 / 156 (havsim's contact constraint is not converged, docs/grip.md). "
                   "Ruled out: friction and sliding, the hinge lock's tilt, self-contact, the skin's bending. Left: "
                   "the contact enforcement (ccx's plain penalty against havsim's augmented one; a havsim grip "
                   "without augmentation gave moments under which ccx diverged at 67.5 % of the load); "
                   "docs/calculix.md")
def test_ccx_agrees_with_havsim_on_the_coarse_grip(tmp_path):
    request = SimulationRequest.model_validate({"grip_force_n": 30, "mesh": {"resolution": "coarse"}})
    system = HandArmSystem(build_mesh(request.hand, request.handle, request.posture, "coarse"),
                           request.parameters(), skin_wrinkles=False)
    state = GripSolver(system, request.grip_force_n).run()
    grip = grip_result(system, state, request)
    run_ccx(pipeline.export_deck(request, grip), tmp_path)
    ccx = read_contact(tmp_path)
    ours = np.linalg.norm(system.contact.group_force(state.contact)[[SKIN_GROUPS.index(f) for f in FINGERS]], axis=1)
    theirs = np.linalg.norm([ccx["group_force_n"][f] for f in FINGERS], axis=1)
    assert theirs.sum() == pytest.approx(ours.sum(), rel=0.05)
    peak_ours = max(grip.fingers[f].max_pressure_kpa for f in FINGERS)
    peak_theirs = max(ccx["group_max_pressure_kpa"][f] for f in FINGERS)
    assert peak_theirs == pytest.approx(peak_ours, rel=0.15)
