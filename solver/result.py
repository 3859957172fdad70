"""The result document: the pydantic model the solver returns and the service stores and serves.

Public fields carry their units. Arrays are plain lists so the document is JSON as it stands.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from solver.request import SimulationRequest

FINGERS = ("index", "middle", "ring", "little")
CONTACT_GROUPS = ("thumb", "index", "middle", "ring", "little", "palm")


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class JointMoments(_Doc):
    """Flexion moments that force control applied at one finger's joints (MODEL.md 4.1)."""

    dip: float
    pip: float
    mcp: float


class FingerContact(_Doc):
    contact_force_n: float = Field(description="Total normal contact force on the handle")
    max_pressure_kpa: float = Field(description="Largest contact pressure of a skin face (the "
                                                "pressure is constant over each face, from its mean gap)")
    sensor_peak_pressure_kpa: float = Field(
        description="Largest mean contact pressure over a disc of pressure_sensor_diameter_mm on the "
                    "skin: what a pressure sensor of that size reads; converges with the mesh")
    contact_area_mm2: float
    joint_moments_n_m: JointMoments | None = Field(None, description="Four fingers only")


class PressureMap(_Doc):
    """Contact pressure on the unrolled handle surface: rows are y_mm, columns theta_deg."""

    theta_deg: list[float]
    y_mm: list[float]
    pressure_kpa: list[list[float]]


class StepLog(_Doc):
    load_factor: float
    iterations: int = Field(description="Newton iterations of the step's accepted attempt")
    residual_norm: float = Field(description="Largest residual entry at the accepted state: N on force dofs, "
                                 "N m on bone rotations")
    cutbacks: int = 0


class GripResult(_Doc):
    converged: bool
    grip_force_n: float = Field(description="Achieved total normal contact force of the four fingers")
    requested_grip_force_n: float
    fingers: dict[str, FingerContact] = Field(description="thumb, index, middle, ring, little, palm")
    pressure_map: PressureMap
    pressure_sensor_diameter_mm: float = Field(description="Disc of every sensor_peak_pressure_kpa")
    peak_log_strain: dict[str, float] = Field(description="Peak principal logarithmic strain per region")
    newton_iterations: int = Field(description="Every Newton iteration of the grip, those of attempts that "
                                   "were cut back included (load_steps count the accepted attempts)")
    load_steps: list[StepLog]
    convergence_criteria: dict[str, float]
    contact_converged: bool = Field(description="The contact constraint met convergence_criteria."
                                    "augment_tol_relative; when false, the pressures are not converged "
                                    "(docs/grip.md)")
    augmentation_change_relative: float = Field(description="Largest change the next augmented-Lagrangian "
                                                "update would make to a contact pressure, over the peak pressure")
    contact_penetration_um: float = Field(description="Largest mean penetration of a skin face into the handle at "
                                          "the reported state (what the contact penalty leaves)")


class PointTransmissibility(_Doc):
    x: list[float]
    y: list[float]
    z: list[float]
    rss: list[float]


class HarmonicPoint(_Doc):
    landmark: str
    position_mm: list[float]
    transmissibility: PointTransmissibility = Field(description="Same-axis magnitudes |A_i|/|A_h| (Eq. 3) and rss")
    phase_deg: PointTransmissibility = Field(description="Same-axis phases; rss entry is 0")
    transfer_real: list[list[list[float]]] = Field(description="[frequency][response axis][excitation axis]")
    transfer_imag: list[list[list[float]]]


class MeasuredResponse(_Doc):
    """Response to a measured handle spectrum (in model axes, Eq. (4)), per point."""

    frequencies_hz: list[float]
    excitation_m_s2: dict[str, list[float]]
    response_m_s2: dict[str, dict[str, list[float]]] = Field(
        description="Acceleration amplitude at each output point, m/s^2: point -> x, y, z, rss")


class SweepAccuracy(_Doc):
    method: Literal["reduced", "direct"]
    basis_size: int
    check_frequencies_hz: list[float]
    max_relative_error: float
    tolerance: float
    fell_back_to_direct: bool


class HarmonicResult(_Doc):
    frequencies_hz: list[float]
    acceleration_m_s2: float
    points: dict[str, HarmonicPoint]
    accuracy: SweepAccuracy
    measured: MeasuredResponse | None = None


class Provenance(_Doc):
    model_version: str
    parameter_set: str
    parameter_set_version: str
    parameters: dict[str, float]
    mesh_resolution: str
    node_count: int
    element_count: int = Field(description="Quadratic tetrahedra of the soft tissue (the skin's triangles, "
                               "which the VTU and the deck also hold, not counted)")
    dof_count: int
    timings_s: dict[str, float]


class SimulationResult(_Doc):
    request: SimulationRequest
    provenance: Provenance
    grip: GripResult | None = None
    harmonic: HarmonicResult | None = None
