"""Errors the solver raises, each mapped by the service to an RFC 9457 problem type.

Hierarchy::

    SolverError                  base: a result could not be computed
    ├── InvalidModelError        the request is valid JSON but describes a model we cannot build
    │                            (e.g. a hand too large for the handle; a landmark that is unknown)
    ├── MeshingError             gmsh failed to mesh the geometry
    ├── ConvergenceError         a nonlinear or iterative solve did not converge
    │                            (carries the stage, step, iteration and residual)
    ├── AccuracyError            a reduced model could not meet its error bound
    └── Cancelled                the caller asked the run to stop (cooperative, between stages)

Every error carries ``stage`` (the pipeline stage it happened in) and a message that says what
failed and by how much; the service shows both to the user.
"""

from __future__ import annotations


class SolverError(Exception):
    """A result could not be computed; never replaced by a wrong number."""

    problem_type = "solver-error"

    def __init__(self, message: str, *, stage: str = "unknown", **details: object) -> None:
        super().__init__(message)
        self.message = message
        self.stage = stage
        self.details = details

    def to_dict(self) -> dict[str, object]:
        return {"type": self.problem_type, "stage": self.stage, "message": self.message,
                **{k: v for k, v in self.details.items()}}


class InvalidModelError(SolverError):
    problem_type = "invalid-model"


class MeshingError(SolverError):
    problem_type = "meshing-failed"


class ConvergenceError(SolverError):
    problem_type = "not-converged"


class AccuracyError(SolverError):
    problem_type = "accuracy-not-met"


class Cancelled(SolverError):
    problem_type = "cancelled"
