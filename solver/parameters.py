"""Model parameters: the paper's Table 2 and MODEL.md section 3, as named, versioned sets.

A parameter set is a JSON file in ``solver/parameter_sets/`` (``wang2022`` is the paper's
calibrated column, ``wu2017`` the Wu et al. (2017) column, ``havsim2026`` and
``havsim2026_pressure`` havsim's calibrations on its own geometry, the latter the default). Values are stored in
the units their field names state; ``si()`` accessors convert where the solver needs SI.
Calibration (MODEL.md section 5) writes new files of the same shape.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

PARAMETER_SET_DIR = Path(__file__).with_name("parameter_sets")
DEFAULT_SET = "havsim2026_pressure"
"""The set a request uses unless it names another (docs/calibration.md says why this one)."""


class Parameters(BaseModel):
    """Every physical parameter of the model. Field names carry their units.

    The bounds are physical envelopes, not calibration ranges: wide enough for every shipped set,
    every calibration configuration and the studies in the docs, narrow enough that a value in
    the wrong unit (Pa for kPa, g/cm^3 for kg/m^3, m for mm, ms for s) is refused by the request
    instead of running. D1 between 0.1 and 100 1/MPa keeps the bulk modulus 2/D1 between 20 kPa
    and 20 MPa, from compressible foam to 2000 times the tissue's shear modulus.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Soft tissue, Mooney-Rivlin in the Abaqus form of Eq. (1); D1 in 1/MPa (MODEL.md 2).
    # C20 (I1bar - 3)^2 and C30 (I1bar - 3)^3 stiffen it at finite strain
    # (solver.materials.MooneyRivlin); 0 is Eq. (1).
    hand_tissue_c10_kpa: float = Field(ge=0.01, le=1000)
    hand_tissue_c01_kpa: float = Field(ge=0, le=1000)
    hand_tissue_c20_kpa: float = Field(default=0.0, ge=0, le=10000)
    hand_tissue_c30_kpa: float = Field(default=0.0, ge=0, le=10000)
    hand_tissue_d1_per_mpa: float = Field(ge=0.1, le=100)
    hand_tissue_density_kg_m3: float = Field(ge=500, le=5000)
    arm_tissue_c10_kpa: float = Field(ge=0.01, le=1000)
    arm_tissue_c01_kpa: float = Field(ge=0, le=1000)
    arm_tissue_c20_kpa: float = Field(default=0.0, ge=0, le=10000)
    arm_tissue_c30_kpa: float = Field(default=0.0, ge=0, le=10000)
    arm_tissue_d1_per_mpa: float = Field(ge=0.1, le=100)
    arm_tissue_density_kg_m3: float = Field(ge=500, le=5000)
    # Skin: linear elastic membrane on the outer surface (Table 2).
    skin_e_mpa: float = Field(ge=0.01, le=100)
    skin_nu: float = Field(ge=0, lt=0.5)
    skin_density_kg_m3: float = Field(ge=500, le=5000)
    skin_thickness_mm: float = Field(ge=0.1, le=5)
    # Bones: rigid bodies with mass and inertia at this density (Table 2).
    bone_density_kg_m3: float = Field(ge=500, le=5000)
    # Joints (MODEL.md 3, Table 2): rotational stiffness N m/rad and damping N m s/rad.
    finger_joint_stiffness_n_m_per_rad: float = Field(gt=0, le=1000)
    finger_joint_damping_n_m_s_per_rad: float = Field(ge=0, le=100)
    wrist_joint_stiffness_n_m_per_rad: float = Field(gt=0, le=1000)
    wrist_joint_damping_n_m_s_per_rad: float = Field(ge=0, le=100)
    elbow_joint_stiffness_n_m_per_rad: float = Field(gt=0, le=1000)
    elbow_joint_damping_n_m_s_per_rad: float = Field(ge=0, le=100)
    shoulder_joint_stiffness_n_m_per_rad: float = Field(gt=0, le=1000)
    shoulder_joint_damping_n_m_s_per_rad: float = Field(ge=0, le=100)
    thumb_joint_stiffness_n_m_per_rad: float = Field(gt=0, le=1000)
    thumb_joint_damping_n_m_s_per_rad: float = Field(ge=0, le=100)
    shoulder_ground_stiffness_n_per_m: float = Field(gt=0, le=1e8)
    # Grip (MODEL.md 4.1): DIP : PIP : MCP moment ratio, Coulomb friction.
    moment_ratio_dip: float = Field(ge=0.01, le=100)
    moment_ratio_pip: float = Field(ge=0.01, le=100)
    moment_ratio_mcp: float = Field(ge=0.01, le=100)
    friction_coefficient: float = Field(ge=0, le=2)
    # Rayleigh damping alpha M + beta K per tissue (MODEL.md 2; calibration parameters).
    hand_tissue_rayleigh_alpha_per_s: float = Field(ge=0, le=1000)
    hand_tissue_rayleigh_beta_s: float = Field(ge=0, le=0.1)
    arm_tissue_rayleigh_alpha_per_s: float = Field(ge=0, le=1000)
    arm_tissue_rayleigh_beta_s: float = Field(ge=0, le=0.1)
    skin_rayleigh_alpha_per_s: float = Field(ge=0, le=1000)
    skin_rayleigh_beta_s: float = Field(ge=0, le=0.1)


class ParameterSet(BaseModel):
    """A named, versioned parameter set with a record of where its values come from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    version: str
    description: str
    sources: dict[str, str] = Field(default_factory=dict)
    parameters: Parameters


def available_sets() -> list[str]:
    """Names of the parameter sets shipped with the solver."""
    return sorted(p.stem for p in PARAMETER_SET_DIR.glob("*.json"))


@lru_cache(maxsize=None)
def load_set(name: str) -> ParameterSet:
    """Load a shipped parameter set by name; KeyError if there is none of that name."""
    path = PARAMETER_SET_DIR / f"{name}.json"
    if not path.is_file():
        raise KeyError(f"unknown parameter set {name!r}; available: {available_sets()}")
    return ParameterSet.model_validate(json.loads(path.read_text()))


def ranges() -> dict[str, dict[str, float]]:
    """Each parameter's range as its bounds by kind: ``{"skin_nu": {"ge": 0.0, "lt": 0.5}, ...}``
    (``ge``/``gt`` below, ``le``/``lt`` above; the field's own constraints, so never out of step)."""
    kinds = ("ge", "gt", "le", "lt")
    return {name: {k: float(getattr(c, k)) for c in field.metadata for k in kinds if hasattr(c, k)}
            for name, field in Parameters.model_fields.items()}


def resolve(name: str, overrides: dict[str, float]) -> Parameters:
    """The parameters of set ``name`` with ``overrides`` applied and re-validated."""
    base = load_set(name).parameters.model_dump()
    unknown = set(overrides) - set(base)
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(unknown)}")
    return Parameters.model_validate({**base, **overrides})
