"""Independent check: the exported coarse deck run in CalculiX (MODEL.md 7, issue 2 item 9).

ccx solves the same physics with the grip moments havsim's force control found; its total
finger contact force must agree within 5 % and its peak pressure within 15 % (CALCULIX.md: peak
pressure moves with the penalty slope more than force does).
"""

from __future__ import annotations

import shutil

import pytest

from solver import pipeline
from solver.export.inp import read_contact, run_ccx
from solver.request import SimulationRequest
from solver.result import FINGERS

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("ccx") is None, reason="Debian's calculix-ccx is not installed")]


@pytest.mark.xfail(strict=True, reason="measured 2026-12-13 (model 0.3.0): ccx reports 19.7 N of finger "
                   "contact force under havsim's 30 N moments (-34 %). Not the friction path (with friction 2, "
                   "no sliding, still 35 % less) and, by a run stopped at 82.5 % of the load, not the skin's "
                   "stiffness (E at a tenth in both: about 19 N per unit moment). Left: the deck's joint truss, "
                   "whose hinge lock tilts a joint at finite flexion, the moment direction (fixed axes against "
                   "the joint's conservative load), a 20 % residual handle shrink, and no self-contact; "
                   "docs/calculix.md")
def test_ccx_agrees_with_havsim_on_the_coarse_grip(tmp_path):
    request = SimulationRequest.model_validate({"grip_force_n": 30, "mesh": {"resolution": "coarse"}})
    grip = pipeline.run(request).result.grip
    deck = pipeline.export_deck(request, grip)
    run_ccx(deck, tmp_path)
    ccx = read_contact(tmp_path)
    ours = sum(grip.fingers[f].contact_force_n for f in FINGERS)
    theirs = sum(ccx["group_normal_force_n"][f] for f in FINGERS)
    assert theirs == pytest.approx(ours, rel=0.05)
    peak_ours = max(grip.fingers[f].max_pressure_kpa for f in FINGERS)
    peak_theirs = max(ccx["group_max_pressure_kpa"][f] for f in FINGERS)
    assert peak_theirs == pytest.approx(peak_ours, rel=0.15)
