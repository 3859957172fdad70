"""Anthropometric dimensions of the parametric hand-arm (MODEL.md 1 and its appendix).

Every number is a fraction of hand length HL or hand breadth HB, or an ANSUR II (2012) adult
male mean scaled by HL / 193.3 mm; sources are listed in ``docs/geometry.md``. Lengths are in
millimetres here (the geometry is built in mm and converted to metres in ``solver.mesh``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from solver.request import HandSize

FINGERS = ("index", "middle", "ring", "little")
"""The four fingers, radial to ulnar (decreasing model y)."""

ANSUR_HL_MM = 193.3
"""ANSUR II male mean hand length; arm dimensions scale with HL / ANSUR_HL_MM."""

# Buchholz, Armstrong & Goldstein (1992): phalanx lengths / HL (proximal, middle, distal).
PHALANX_FRACTION_HL = {
    "index": (0.245, 0.143, 0.097),
    "middle": (0.266, 0.170, 0.108),
    "ring": (0.244, 0.165, 0.107),
    "little": (0.204, 0.117, 0.093),
    "thumb": (0.251, 0.196, 0.158),          # metacarpal, proximal, distal
}
# Buchholz et al. (1992): MCP joint centres (distal distance from the wrist / HL, radial offset / HB).
MCP_FRACTION = {
    "index": (0.447, 0.251),
    "middle": (0.446, 0.0),
    "ring": (0.409, -0.206),
    "little": (0.368, -0.402),
    "thumb": (0.073, 0.196),                 # thumb CMC
}
# Sancho-Bru et al.: phalanx diameters / HB (proximal, middle, distal; thumb: metacarpal, proximal, distal).
DIAMETER_FRACTION_HB = {
    "index": (0.229, 0.198, 0.176),
    "middle": (0.216, 0.197, 0.180),
    "ring": (0.203, 0.182, 0.168),
    "little": (0.183, 0.165, 0.149),
    "thumb": (0.438, 0.229, 0.212),
}
# ANSUR II (2012) male means, mm.
ANSUR_HAND_CIRCUMFERENCE_MM = 212.3
ANSUR_HAND_BREADTH_MM = 88.3
ANSUR_WRIST_CIRCUMFERENCE_MM = 175.9
ANSUR_FOREARM_CIRCUMFERENCE_FLEXED_MM = 310.1
ANSUR_BICEPS_CIRCUMFERENCE_FLEXED_MM = 358.1
ANSUR_FOREARM_LENGTH_MM = 267.9              # radiale-stylion
ANSUR_UPPER_ARM_LENGTH_MM = 335.2            # acromion-radiale
# Project choices (docs/geometry.md): relaxed girth = factor x flexed girth.
FOREARM_RELAXED_FACTOR = 0.90
BICEPS_RELAXED_FACTOR = 0.85
WRIST_ASPECT = 1.4                           # wrist section breadth / thickness (ellipse)
# de Leva (1996) male upper-arm segment (shoulder to elbow joint centre) 281.7 mm of our
# acromion-radiale 335.2 mm: the rest is the shoulder segment up to the acromion level.
UPPER_ARM_SEGMENT_FRACTION = 281.7 / 335.2


@dataclass(frozen=True)
class Anthropometry:
    """Dimensions in mm of one hand-arm; phalanx tuples are (proximal, middle, distal)."""

    hand_length: float
    hand_breadth: float
    phalanx_length: dict[str, tuple[float, float, float]]
    phalanx_radius: dict[str, tuple[float, float, float]]
    mcp_distal: dict[str, float]             # distal distance of MCP (thumb: CMC) from the wrist centre
    mcp_radial: dict[str, float]             # radial offset of MCP (thumb: CMC) from the middle-finger line
    palm_thickness: float                    # at the metacarpal heads
    wrist_semi_axes: tuple[float, float]     # (breadth/2, thickness/2) of the elliptic wrist section
    forearm_length: float
    elbow_radius: float                      # forearm relaxed girth / 2 pi, at the elbow end
    upper_arm_length: float                  # elbow to shoulder joint centre
    shoulder_length: float                   # shoulder joint centre to the acromion-level cut
    upper_arm_top_radius: float              # relaxed biceps girth / 2 pi

    def as_dict(self) -> dict[str, object]:
        """Plain-dict copy for ``HandArmMesh.info``."""
        return asdict(self)


def ellipse_perimeter(a: float, b: float) -> float:
    """Ramanujan's second approximation of the perimeter of an ellipse with semi-axes a, b."""
    h = ((a - b) / (a + b)) ** 2
    return float(np.pi * (a + b) * (1.0 + 3.0 * h / (10.0 + np.sqrt(4.0 - 3.0 * h))))


def anthropometry(hand: HandSize) -> Anthropometry:
    """Dimensions for a hand of length HL and breadth HB (mm); arm dimensions scale with HL."""
    hl, hb = hand.hand_length_mm, hand.hand_breadth_mm
    s = hl / ANSUR_HL_MM
    # Palm thickness from the hand circumference C around the metacarpals taken as a stadium
    # of breadth HB and thickness t: C = 2 HB + (pi - 2) t, ANSUR ratio C / HB kept.
    palm_t = hb * (ANSUR_HAND_CIRCUMFERENCE_MM / ANSUR_HAND_BREADTH_MM - 2.0) / (np.pi - 2.0)
    wrist_c = ANSUR_WRIST_CIRCUMFERENCE_MM * s
    b_w = wrist_c / ellipse_perimeter(WRIST_ASPECT, 1.0)
    arm_total = ANSUR_UPPER_ARM_LENGTH_MM * s
    return Anthropometry(
        hand_length=hl, hand_breadth=hb,
        phalanx_length={k: tuple(f * hl for f in v) for k, v in PHALANX_FRACTION_HL.items()},
        phalanx_radius={k: tuple(0.5 * f * hb for f in v) for k, v in DIAMETER_FRACTION_HB.items()},
        mcp_distal={k: v[0] * hl for k, v in MCP_FRACTION.items()},
        mcp_radial={k: v[1] * hb for k, v in MCP_FRACTION.items()},
        palm_thickness=float(palm_t),
        wrist_semi_axes=(WRIST_ASPECT * b_w, b_w),
        forearm_length=ANSUR_FOREARM_LENGTH_MM * s,
        elbow_radius=FOREARM_RELAXED_FACTOR * ANSUR_FOREARM_CIRCUMFERENCE_FLEXED_MM * s / (2 * np.pi),
        upper_arm_length=UPPER_ARM_SEGMENT_FRACTION * arm_total,
        shoulder_length=(1.0 - UPPER_ARM_SEGMENT_FRACTION) * arm_total,
        upper_arm_top_radius=BICEPS_RELAXED_FACTOR * ANSUR_BICEPS_CIRCUMFERENCE_FLEXED_MM * s / (2 * np.pi),
    )
