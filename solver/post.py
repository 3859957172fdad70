"""Post-processing: turn converged solver states into the result document (solver/result.py)."""

from __future__ import annotations

import numpy as np

from solver.export.vtu import write_vtu
from solver.grip import GripState
from solver.handarm import SKIN_GROUPS, TISSUE_REGIONS
from solver.request import SimulationRequest
from solver.result import CONTACT_GROUPS, FINGERS, FingerContact, GripResult, JointMoments, PressureMap, StepLog
from solver.system import HandArmSystem

PRESSURE_MAP_SHAPE = (72, 60)
"""Cells of the unrolled handle pressure map: (theta, y)."""


def grip_result(system: HandArmSystem, state: GripState, request: SimulationRequest) -> GripResult:
    """The ``grip`` block: per-digit contact, the handle pressure map, strains, convergence."""
    c = state.contact
    sensor_pa = system.contact.sensor_peak_pressure(c, 1e-3 * request.pressure_sensor_diameter_mm)
    settings = state.settings
    fingers: dict[str, FingerContact] = {}
    for name in CONTACT_GROUPS:
        gid = SKIN_GROUPS.index(name)
        moments = None
        if name in FINGERS:
            s = state.scales[FINGERS.index(name)]
            dip, pip, mcp = s * system.moment_ratio
            moments = JointMoments(dip=dip, pip=pip, mcp=mcp)
        fingers[name] = FingerContact(
            contact_force_n=float(c.group_normal_force_n[gid]),
            max_pressure_kpa=float(c.group_max_pressure_pa[gid]) / 1e3,
            sensor_peak_pressure_kpa=float(sensor_pa[gid]) / 1e3,
            contact_area_mm2=float(c.group_area_m2[gid]) * 1e6,
            joint_moments_n_m=moments)
    theta, y, p = system.contact.pressure_map(c, *PRESSURE_MAP_SHAPE)
    strain = system.solid.log_strain(state.u)
    peak = {r: float(np.max(strain[system.mesh.tet_region == i], initial=0.0)) for i, r in enumerate(TISSUE_REGIONS)}
    achieved = float(sum(c.group_normal_force_n[SKIN_GROUPS.index(f)] for f in FINGERS))
    return GripResult(
        converged=True,
        grip_force_n=achieved,
        requested_grip_force_n=request.grip_force_n,
        fingers=fingers,
        pressure_map=PressureMap(theta_deg=np.round(theta, 4).tolist(), y_mm=np.round(y, 4).tolist(),
                                 pressure_kpa=np.round(p, 4).tolist()),
        pressure_sensor_diameter_mm=request.pressure_sensor_diameter_mm,
        peak_log_strain=peak,
        newton_iterations=state.iterations,
        load_steps=[StepLog(load_factor=s.load_factor, iterations=s.iterations, residual_norm=s.residual_norm,
                            cutbacks=s.cutbacks) for s in state.steps],
        convergence_criteria={"force_tol_n": settings.force_tol_n, "grip_tol_relative": settings.grip_tol,
                              "disp_tol_m": settings.disp_tol_m, "augment_tol_relative": settings.augment_tol_relative},
        contact_converged=state.augmentation_change_relative <= settings.augment_tol_relative,
        augmentation_change_relative=state.augmentation_change_relative,
        contact_penetration_um=1e6 * max(0.0, -float(np.min(c.face_gap_m[c.face_pressure_pa > 0], initial=0.0))),
    )


def model_vtu(system: HandArmSystem, state: GripState) -> bytes:
    """The gripped model for ParaView: displacement (m), nodal contact pressure (kPa), the peak
    absolute principal log strain per tetrahedron and its region (docs/calculix.md, VTU)."""
    mesh = system.mesh
    return write_vtu(mesh, state.u,
                     point_data={"contact_pressure_kpa": system.contact.nodal_pressure(state.contact) / 1e3},
                     cell_data={"log_strain": system.solid.log_strain(state.u),
                                "region": mesh.tet_region.astype(np.int32)})
