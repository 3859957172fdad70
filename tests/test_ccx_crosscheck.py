"""Independent check: the exported coarse deck run in CalculiX (MODEL.md 7, issue 2 item 9).

ccx solves the deck with the grip moments havsim's force control found; the fingers' contact
forces must agree within 5 % and the peak pressure within 15 % (CALCULIX.md: peak pressure
moves with the penalty slope more than force does). Like for like:

* the model: havsim's skin here carries compression (``skin_wrinkles=False``), as the deck's
  S6 shells do (with the shipped tension-field skin havsim's fingers pressed 11 % more than
  ccx's under the same moments in model 0.3, with this skin 6 %; docs/calculix.md), and its
  tissue is the plain displacement tetra10 (``mean_dilatation=False``), as the deck's C3D10 is;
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
    """The coarse 30 N grip in havsim (compression-carrying skin, plain tetra10) and its deck run
    in ccx under havsim's moments: (havsim's system, its grip state, its per-finger resultant contact forces
    (4,) N, ccx's (4,) N, ccx's contact read-out)."""
    request = SimulationRequest.model_validate({"grip_force_n": 30, "mesh": {"resolution": "coarse"}})
    system = HandArmSystem(build_mesh(request.hand, request.handle, request.posture, "coarse"),
                           request.parameters(), skin_wrinkles=False, mean_dilatation=False)
    state = GripSolver(system, request.grip_force_n).run()
    out = tmp_path_factory.mktemp("ccx")
    run_ccx(pipeline.export_deck(request, grip_result(system, state, request)), out)
    ccx = read_contact(out)
    ours = np.linalg.norm(system.contact.group_force(state.contact)[[SKIN_GROUPS.index(f) for f in FINGERS]], axis=1)
    theirs = np.linalg.norm([ccx["group_force_n"][f] for f in FINGERS], axis=1)
    return system, state, ours, theirs, ccx


def test_ccx_agrees_with_havsim_on_the_fingers_contact_force(crosscheck):
    """Measured 2026-12-14 (model 0.4.0): ccx 27.98 N against havsim 29.19 N, -4.2 % (index /
    middle / ring / little -3.0 / -9.2 / -2.6 / +3.8 %); model 0.3's collocated contact gave
    -5.8 %."""
    _, _, ours, theirs, _ = crosscheck
    assert theirs.sum() == pytest.approx(ours.sum(), rel=0.05)


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="measured 2026-12-14 (model 0.4.0): ccx's nodal contact pressures averaged over "
                   "havsim's skin faces peak at 205 / 293 / 203 / 119 kPa (index / middle / ring / little; "
                   "its nodal peaks 273 / 332 / 268 / 248) against havsim's face pressures' 140 / 95 / 89 / 67: "
                   "the forces agree, but ccx presses them onto patches about half as large "
                   "(docs/calculix.md)")
def test_ccx_agrees_with_havsim_on_the_peak_pressure(crosscheck):
    """Like for like: each solver's pressure as a face mean on havsim's skin faces (ccx's nodal
    CPRESS interpolated with the faces' shape functions, ``CylinderContact.face_mean``); the
    largest over the four fingers within 15 %."""
    system, state, _, _, ccx = crosscheck
    n = len(system.mesh.nodes)
    fingers = np.isin(system.contact.face_group, [SKIN_GROUPS.index(f) for f in FINGERS])
    theirs = system.contact.face_mean(state.contact, ccx["node_pressure_pa"][1:n + 1])[fingers].max()
    ours = state.contact.face_pressure_pa[fingers].max()
    assert theirs == pytest.approx(ours, rel=0.15)
