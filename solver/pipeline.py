"""The one way through the solver: request -> mesh -> grip -> (linearise -> harmonic) -> result.

``run`` calls ``progress(stage, fraction)`` between and within stages; the caller may raise
``solver.errors.Cancelled`` from it to stop the run cooperatively.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, TypeVar

from solver import MODEL_VERSION, parameters
from solver.errors import SolverError
from solver.export.inp import write_inp
from solver.grip import GripSettings, GripSolver, GripState
from solver.linearise import harmonic_result
from solver.mesh import request_mesh
from solver.post import grip_result, model_vtu
from solver.request import SimulationRequest
from solver.result import FINGERS, GripResult, Provenance, SimulationResult
from solver.system import HandArmSystem, contact_penalty_pa_per_m

STAGES = ("mesh", "grip", "post", "harmonic", "export")

Progress = Callable[[str, float], None]
T = TypeVar("T")


@dataclass
class Outcome:
    result: SimulationResult
    artifacts: dict[str, bytes] = field(default_factory=dict)


@dataclass
class _Run:
    """Stage runner: reports progress, times each stage, tags solver errors with the stage."""

    progress: Progress
    timings: dict[str, float] = field(default_factory=dict)

    def __call__(self, stage: str, fn: Callable[[], T]) -> T:
        self.progress(stage, 0.0)
        t0 = time.perf_counter()
        try:
            value = fn()
        except SolverError as exc:
            if exc.stage == "unknown":
                exc.stage = stage
            raise
        self.timings[stage] = round(time.perf_counter() - t0, 3)
        self.progress(stage, 1.0)
        return value


def _noop(stage: str, fraction: float) -> None:
    return None


def _grip(request: SimulationRequest, stage: _Run,
          settings: GripSettings = GripSettings()) -> tuple[HandArmSystem, GripState]:
    mesh = stage("mesh", lambda: request_mesh(request))
    system = HandArmSystem(mesh, request.parameters())
    solver = GripSolver(system, request.grip_force_n, settings, lambda f: stage.progress("grip", f))
    return system, stage("grip", solver.run)


def run(request: SimulationRequest, progress: Progress | None = None,
        settings: GripSettings = GripSettings()) -> Outcome:
    """Run every analysis the request asks for and return the result document and artifacts
    (``settings``: the grip's numerics, for studies of them; the service uses the defaults)."""
    stage = _Run(progress or _noop)
    system, state = _grip(request, stage, settings)
    grip = stage("post", lambda: grip_result(system, state, request))
    harmonic = None
    if "harmonic" in request.analyses:
        harmonic = stage("harmonic", lambda: harmonic_result(system, state, request.harmonic,
                                                             lambda f: stage.progress("harmonic", f)))
    vtu = stage("export", lambda: model_vtu(system, state))
    pset = parameters.load_set(request.materials.parameter_set)
    provenance = Provenance(
        model_version=MODEL_VERSION, parameter_set=pset.name, parameter_set_version=pset.version,
        parameters=system.params.model_dump(), mesh_resolution=system.mesh.resolution,
        node_count=len(system.mesh.nodes), element_count=len(system.mesh.tets), dof_count=system.n_dof,
        timings_s=stage.timings)
    result = SimulationResult(request=request, provenance=provenance, grip=grip, harmonic=harmonic)
    return Outcome(result, {"model.vtu": vtu})


def gripped_vtu(request: SimulationRequest, progress: Progress | None = None) -> bytes:
    """The ``model.vtu`` artifact of ``run`` from the grip alone: the harmonic step a request may
    also ask for adds nothing to it, so it is not run (its time and its failures are not the
    VTU's)."""
    stage = _Run(progress or _noop)
    system, state = _grip(request, stage)
    return stage("export", lambda: model_vtu(system, state))


def joint_moments(grip: GripResult) -> dict[str, float]:
    """Flexion moment per finger joint name (``index_dip`` ...) from a grip result."""
    return {f"{f}_{j}": getattr(grip.fingers[f].joint_moments_n_m, j) for f in FINGERS for j in ("dip", "pip", "mcp")}


def export_deck(request: SimulationRequest, grip: GripResult | None, progress: Progress | None = None,
                shell_normals: bool = False) -> str:
    """The CalculiX deck of the request's model, loaded by the grip moments of ``grip``
    (solved here when not given); ``shell_normals`` as for ``write_inp``."""
    stage = _Run(progress or _noop)
    if grip is None:
        system, state = _grip(request, stage)
        grip = grip_result(system, state, request)
        mesh, params, penalty = system.mesh, system.params, system.penalty_pa_per_m
    else:
        mesh = stage("mesh", lambda: request_mesh(request))
        params = request.parameters()
        penalty = contact_penalty_pa_per_m(params)
    return write_inp(mesh, params, joint_moments(grip), contact_penalty_pa_per_m=penalty,
                     stick_penalty_pa_per_m=0.1 * penalty, shell_normals=shell_normals)
