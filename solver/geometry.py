"""Parametric hand-arm geometry in the gripping posture (MODEL.md 1), built with gmsh OCC.

Two layers: ``layout`` places every segment axis, radius, bone, joint and landmark target in the
model frame of ``solver.handarm`` (numpy only, millimetres), and ``build_occ`` turns a layout
into OCC solids (hand tissue, arm tissue, bones) in the current gmsh model. The posture choices
(handle vertical, thumb up, upper arm hanging in +y, the wrap of the fingers) are documented in
``docs/geometry.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import gmsh
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from solver.anthropometry import FINGERS, Anthropometry, anthropometry
from solver.errors import InvalidModelError, MeshingError
from solver.handarm import BONES, SKIN_GROUPS
from solver.request import Handle, HandSize, Posture

HAND, ARM = 0, 1
"""Region indices into ``solver.handarm.TISSUE_REGIONS``."""

FINGER_GAP_MM = 1.5
"""Clear gap between the tissue surfaces of neighbouring fingers (and finger-thumb)."""
BONE_FRACTION_HAND = 0.40
BONE_FRACTION_ARM = 0.35
"""Bone radius / tissue radius of a segment."""
BONE_END_FRACTION = 0.12
"""Tissue left between a phalanx bone end and its joint centre, fraction of the phalanx length."""
THUMB_CMC_PALMAR = 0.25
"""Palmar offset of the thumb CMC from the palm mid-plane, fraction of the wrist thickness."""
DIAMETER, LENGTH, BREADTH = "handle.diameter_mm", "handle.length_mm", "hand.hand_breadth_mm"
"""Request fields a layout misfit names (``InvalidModelError.details["field"]``)."""

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class Segment:
    """A segment axis from ``start`` to ``end`` (mm) with tissue radii at its ends."""

    name: str
    start: Vec
    end: Vec
    r_start: float
    r_end: float
    region: int
    group: int


@dataclass(frozen=True)
class CylinderBone:
    start: Vec
    end: Vec
    radius: float


@dataclass(frozen=True)
class SlabBone:
    """A prism: the polygon ``outline`` (k, 3) in the plane x = x0, extruded by ``thickness`` in +x."""

    outline: NDArray[np.float64]
    thickness: float


@dataclass(frozen=True)
class JointSpec:
    name: str
    kind: str
    type: str
    parent: int
    child: int
    centre: Vec
    axes: NDArray[np.float64]               # (3, 3) rows: flexion axis, child direction, a0 x a1


@dataclass(frozen=True)
class Palm:
    """Elliptic loft: sections (semi-axis along y, semi-axis along x) at the wrist and knuckles."""

    wrist_centre: Vec
    wrist_semi_axes: tuple[float, float]
    knuckle_centre: Vec
    knuckle_semi_axes: tuple[float, float]


@dataclass(frozen=True)
class Arm:
    """Forearm loft (wrist ellipse to elbow circle), elbow sphere, upper-arm + shoulder cone."""

    forearm_dir: Vec                         # unit, wrist -> elbow
    elbow: Vec
    elbow_radius: float
    upper_dir: Vec                           # unit, elbow -> shoulder
    shoulder: Vec                            # shoulder joint centre
    top: Vec                                 # centre of the shoulder end cut face
    top_radius: float


@dataclass(frozen=True)
class Layout:
    segments: tuple[Segment, ...]            # BONES order
    bones: tuple[CylinderBone | SlabBone, ...]
    joints: tuple[JointSpec, ...]
    palm: Palm
    arm: Arm
    handle_radius: float
    handle_length: float
    interference: float
    landmark_targets: dict[str, tuple[Vec, int]]
    info: dict[str, object]


def rotation(axis: Vec, angle: float) -> NDArray[np.float64]:
    """Rodrigues rotation matrix (3, 3) about the unit ``axis`` by ``angle`` (rad)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _unit(v: Vec) -> Vec:
    return np.asarray(v, float) / np.linalg.norm(v)


def _xz(p2: Vec, y: float) -> Vec:
    """3-D point from (x, z) in the plane of constant y."""
    return np.array([p2[0], y, p2[1]])


def wrap_chain(p0: Vec, lengths: tuple[float, ...], radii: tuple[float, ...], R: float,
               delta: float, sense: int) -> NDArray[np.float64]:
    """Joint points (n+1, 2) in the (x, z) plane of a chain wrapped around the handle axis.

    Each straight segment i leaves the previous joint so that its closest approach to the axis
    is R + r_i - delta (the skin overlaps the cylinder by ``delta`` there): tangent to that
    circle, or, if the tangent point lies beyond the segment, ending on it. ``sense`` +1 wraps
    with increasing angle atan2(z, x) (fingers), -1 the other way (thumb).
    """
    pts = [np.asarray(p0, float)]
    for L, r in zip(lengths, radii):
        p = pts[-1]
        d, rho = R + r - delta, float(np.hypot(*p))
        if rho < d:
            raise InvalidModelError(f"a finger joint lies {d - rho:.1f} mm inside its contact circle: "
                                    "the hand does not fit this handle", stage="geometry", field=DIAMETER)
        phi, tstar = np.arctan2(p[1], p[0]), np.sqrt(rho ** 2 - d ** 2)
        if tstar <= L:
            phit = phi + sense * np.arccos(d / rho)
            tang = d * np.array([np.cos(phit), np.sin(phit)])
            u = (tang - p) / tstar if tstar > 1e-9 else sense * np.array([-np.sin(phi), np.cos(phi)])
            pts.append(p + L * u)
        else:
            g = np.arccos(np.clip((rho ** 2 + d ** 2 - L ** 2) / (2 * rho * d), -1.0, 1.0))
            pts.append(d * np.array([np.cos(phi + sense * g), np.sin(phi + sense * g)]))
    return np.array(pts)


def _palm_placement(R: float, delta: float, b_w: float, b_k: float, dist_k: float,
                    dist_mid: float, rho_mid: float) -> tuple[float, float]:
    """Palm mid-plane x_p and wrist z_w.

    The palmar surface (half thickness b(s) from b_w at the wrist to b_k at the knuckles)
    comes within R - delta of the handle axis, and the middle finger's MCP (x_p, z_w -
    dist_mid) lies at rho_mid from the axis, so its proximal phalanx touches at its middle
    (at z = 0 if the palm is too thick for that).
    """
    s = np.linspace(0.0, 1.0, 2001)
    b = b_w + s * (b_k - b_w)

    def gap(x_p: float, z_w: float) -> float:
        return float(np.min(np.hypot(x_p + b, z_w - s * dist_k))) - (R - delta)

    def wrist_z(x_p: float) -> float:
        return dist_mid - float(np.sqrt(max(rho_mid ** 2 - x_p ** 2, 0.0)))

    def palm_x(z_w: float) -> float:
        s0 = float(np.clip(z_w / dist_k, 0.0, 1.0))
        hi, lo = -(b_w + s0 * (b_k - b_w)), -(R + 3.0 * max(b_w, b_k))
        if gap(hi, z_w) >= 0.0:
            raise InvalidModelError("the palm does not reach the handle", stage="geometry", field=DIAMETER)
        return brentq(gap, lo, hi, args=(z_w,), xtol=1e-10)

    # fixed point x_p = palm_x(wrist_z(x_p)), bracketed between a palm far off and one on the axis
    x_p = brentq(lambda x: palm_x(wrist_z(x)) - x, -(R + 3.0 * max(b_w, b_k)), -(R - delta), xtol=1e-10)
    z_w = wrist_z(x_p)
    return x_p, z_w


def _thumb_chain(cmc: Vec, y_t: float, lengths: tuple[float, float, float], radii: tuple[float, float, float],
                 R: float, delta: float) -> tuple[Vec, NDArray[np.float64]]:
    """Thumb MCP (3,) and the (x, z) joints (3, 2) of its proximal and distal phalanges."""
    rho = np.hypot(R + radii[1] - delta, 0.5 * lengths[1])
    phis = np.radians(np.arange(0.0, 180.05, 0.1))
    mcp = np.stack([rho * np.cos(phis), np.full_like(phis, y_t), rho * np.sin(phis)], 1)
    mis = np.abs(np.linalg.norm(mcp - cmc, axis=1) - lengths[0])
    fits = np.flatnonzero(mis < 0.5)
    if fits.size == 0:
        raise InvalidModelError(f"the thumb metacarpal ({lengths[0]:.0f} mm) cannot reach the handle: the hand is "
                                "too broad for its length on this handle", stage="geometry", field=BREADTH)
    best, best_bend = fits[0], np.inf
    for i in fits:
        chain = wrap_chain(mcp[i, [0, 2]], lengths[1:], radii[1:], R, delta, -1)
        d_meta = _unit(mcp[i] - cmc)
        d_prox = _unit(_xz(chain[1], y_t) - mcp[i])
        bend = np.arccos(np.clip(np.dot(d_meta, d_prox), -1.0, 1.0))
        if bend < best_bend:
            best, best_bend = i, bend
    return mcp[best], wrap_chain(mcp[best, [0, 2]], lengths[1:], radii[1:], R, delta, -1)


def _finger_y(an: Anthropometry) -> dict[str, float]:
    """MCP y offsets (mm, from the middle-finger line), spread so neighbours keep FINGER_GAP_MM."""
    y = {f: an.mcp_radial[f] for f in FINGERS}
    rmax = {f: max(an.phalanx_radius[f]) for f in FINGERS}
    y["index"] = max(y["index"], y["middle"] + rmax["middle"] + rmax["index"] + FINGER_GAP_MM)
    y["ring"] = min(y["ring"], y["middle"] - rmax["middle"] - rmax["ring"] - FINGER_GAP_MM)
    y["little"] = min(y["little"], y["ring"] - rmax["ring"] - rmax["little"] - FINGER_GAP_MM)
    return y


def _frame(a0: Vec, child_dir: Vec) -> NDArray[np.float64]:
    """Right-handed orthonormal rows (a0, child direction made normal to a0, a0 x a1)."""
    a0 = _unit(a0)
    a1 = _unit(child_dir - np.dot(child_dir, a0) * a0)
    return np.array([a0, a1, np.cross(a0, a1)])


def layout(an: Anthropometry, handle: Handle, posture: Posture, interference_mm: float) -> Layout:
    """Place all segments, bones, joints and landmark targets (mm, model frame)."""
    R, delta = 0.5 * handle.diameter_mm, interference_mm
    if not 0.0 <= delta < 3.0:
        raise InvalidModelError(f"interference {delta} mm outside [0, 3) mm", stage="geometry")
    L, r = an.phalanx_length, an.phalanx_radius
    a_w, b_w = an.wrist_semi_axes
    b_k = 0.5 * an.palm_thickness
    dist_k = max(an.mcp_distal[f] for f in FINGERS)
    rho_mid = np.hypot(R + r["middle"][0] - delta, 0.5 * L["middle"][0])
    x_p, z_w = _palm_placement(R, delta, b_w, b_k, dist_k, an.mcp_distal["middle"], rho_mid)
    if z_w - dist_k > 0.0:
        raise InvalidModelError("the palm does not reach the handle axis", stage="geometry", field=DIAMETER)
    fy = _finger_y(an)
    chains = {f: wrap_chain(np.array([x_p, z_w - an.mcp_distal[f]]), L[f], r[f], R, delta, +1)
              for f in FINGERS}

    # Thumb: phalanges in the plane y_t beyond the index finger; MCP on the circle where its
    # proximal phalanx touches at its middle, at an angle that gives the metacarpal its length
    # (of the two such angles, the one with the smaller bend at the thumb MCP).
    y_t = fy["index"] + max(r["index"]) + FINGER_GAP_MM + max(r["thumb"][1:])
    cmc = np.array([x_p + THUMB_CMC_PALMAR * 2 * b_w, an.mcp_radial["thumb"], z_w - an.mcp_distal["thumb"]])
    t_mcp, t_chain = _thumb_chain(cmc, y_t, L["thumb"], r["thumb"], R, delta)

    # Centre the hand's y extent on the handle.
    y_c = 0.5 * (fy["little"] - max(r["little"]) + fy["index"] + max(r["index"]))
    a_k = max(0.5 * an.hand_breadth, 0.5 * (fy["index"] + max(r["index"]) - fy["little"] + max(r["little"])))
    y_lo = min(fy["little"] - max(r["little"]), y_c - a_k, -a_w)
    y_hi = max(y_t + max(r["thumb"][1:]), cmc[1] + r["thumb"][0], y_c + a_k, a_w)
    if y_hi - y_lo > handle.length_mm:
        raise InvalidModelError(f"the hand spans {y_hi - y_lo:.0f} mm along the handle, longer than the "
                                f"{handle.length_mm:.0f} mm handle", stage="geometry", field=LENGTH,
                                bound={"ge": float(np.ceil(10.0 * (y_hi - y_lo)) / 10.0)})
    off = -0.5 * (y_lo + y_hi)
    wrist = np.array([x_p, off, z_w])
    knuckle = np.array([x_p, y_c + off, z_w - dist_k])
    cmc = cmc + [0.0, off, 0.0]
    t_mcp = t_mcp + [0.0, off, 0.0]

    segs: dict[str, Segment] = {}
    for f in FINGERS:
        pts = [_xz(p, fy[f] + off) for p in chains[f]]
        for i, part in enumerate(("proximal", "middle", "distal")):
            segs[f"{f}_{part}"] = Segment(f"{f}_{part}", pts[i], pts[i + 1], r[f][i], r[f][i], HAND,
                                          SKIN_GROUPS.index(f))
    tp = [_xz(p, y_t + off) for p in t_chain]
    g_t = SKIN_GROUPS.index("thumb")
    segs["thumb_metacarpal"] = Segment("thumb_metacarpal", cmc, t_mcp, r["thumb"][0], r["thumb"][1], HAND, g_t)
    segs["thumb_proximal"] = Segment("thumb_proximal", tp[0], tp[1], r["thumb"][1], r["thumb"][1], HAND, g_t)
    segs["thumb_distal"] = Segment("thumb_distal", tp[1], tp[2], r["thumb"][2], r["thumb"][2], HAND, g_t)
    segs["palm"] = Segment("palm", wrist, np.array([x_p, off, knuckle[2]]), b_w, b_k, HAND,
                           SKIN_GROUPS.index("palm"))

    arm = _arm(an, wrist, posture)
    g_a = SKIN_GROUPS.index("arm")
    r_e, r_top = arm.elbow_radius, arm.top_radius
    r_s = r_e + (r_top - r_e) * an.upper_arm_length / (an.upper_arm_length + an.shoulder_length)
    segs["forearm"] = Segment("forearm", wrist, arm.elbow, 0.5 * (a_w + b_w), r_e, ARM, g_a)
    segs["upper_arm"] = Segment("upper_arm", arm.elbow, arm.shoulder, r_e, r_s, ARM, g_a)
    segs["shoulder"] = Segment("shoulder", arm.shoulder, arm.top, r_s, r_top, ARM, g_a)
    segments = tuple(segs[b] for b in BONES)

    palm = Palm(wrist, (a_w, b_w), knuckle, (a_k, b_k))
    bones = _bones(segments, palm, arm, fy, off)
    joints = _joints(segments, arm)
    _check_clearance(segments, R, delta)
    _check_self_overlap(segments, palm)
    info = {"palm_midplane_x_mm": x_p, "wrist_z_mm": z_w, "thumb_plane_y_mm": y_t + off,
            "finger_y_mm": {f: fy[f] + off for f in FINGERS}, "hand_y_extent_mm": (y_lo + off, y_hi + off)}
    return Layout(segments, bones, joints, palm, arm, R, handle.length_mm, delta,
                  _landmark_targets(segments, palm, arm), info)


@dataclass(frozen=True)
class Misfit:
    """Why a hand cannot be laid out round a handle: the request field to change (dotted, as in
    a validation error), the layout's message and the bound the field must meet, if one is known."""

    field: str
    message: str
    bound: tuple[tuple[str, float], ...] = ()


def handle_misfit(hand: HandSize, handle: Handle) -> Misfit | None:
    """What ``layout`` would refuse for this hand on this handle, or None if it lays out.

    Only the hand and the handle decide: the hand is built round the handle and the posture
    moves the arm alone, which no layout check looks at. The request validator calls this for
    every request, so the answer is cached (one layout takes some 25 ms).
    """
    return _misfit(hand.hand_length_mm, hand.hand_breadth_mm, handle.diameter_mm, handle.length_mm)


@lru_cache(maxsize=1024)
def _misfit(hand_length_mm: float, hand_breadth_mm: float, diameter_mm: float, length_mm: float) -> Misfit | None:
    hand = HandSize(hand_length_mm=hand_length_mm, hand_breadth_mm=hand_breadth_mm)
    try:
        layout(anthropometry(hand), Handle(diameter_mm=diameter_mm, length_mm=length_mm), Posture(), 0.5)
    except InvalidModelError as exc:
        bound = exc.details.get("bound", {})
        return Misfit(str(exc.details.get("field", "handle")), exc.message, tuple(bound.items()))
    return None


def _arm(an: Anthropometry, wrist: Vec, posture: Posture) -> Arm:
    """Arm axes: built for a neutral wrist, then rotated about the wrist centre by the inverse
    of the hand's wrist rotation (the hand stays on the handle).

    Palmar flexion turns the hand about -y, ulnar deviation about -x (docs/geometry.md); the
    elbow flexion angle is between the forearm and the upper arm's extension; abduction turns
    the upper arm about the forearm axis so the shoulder moves medially (+x).
    """
    r_hand = rotation([0, -1, 0], np.radians(posture.wrist_flexion_deg)) @ \
        rotation([-1, 0, 0], np.radians(posture.wrist_deviation_deg))
    r_arm = r_hand.T
    fe = np.radians(posture.elbow_flexion_deg)
    up = np.array([0.0, np.sin(fe), np.cos(fe)])
    up = rotation([0, 0, -1], np.radians(posture.shoulder_abduction_deg)) @ up
    fdir = r_arm @ np.array([0.0, 0.0, 1.0])
    udir = r_arm @ up
    elbow = wrist + an.forearm_length * fdir
    shoulder = elbow + an.upper_arm_length * udir
    top = shoulder + an.shoulder_length * udir
    return Arm(fdir, elbow, an.elbow_radius, udir, shoulder, top, an.upper_arm_top_radius)


def _bend(a: Segment, b: Segment) -> float:
    """Angle (rad) between the directions of consecutive segments a -> b."""
    da, db = _unit(a.end - a.start), _unit(b.end - b.start)
    return float(np.arccos(np.clip(np.dot(da, db), -1.0, 1.0)))


def _end_clearance(seg: Segment, radius: float, fraction: float, bend: float) -> float:
    """Bone end distance from a joint centre: a fraction of the segment, and enough that the
    end discs of two bones meeting at ``bend`` stay 1.5 mm apart."""
    return max(fraction * float(np.linalg.norm(seg.end - seg.start)), radius * np.tan(0.5 * bend) + 1.5)


def _chain_bones(chain: list[Segment], r_bone: list[float], first: float) -> list[CylinderBone]:
    """Bones of a chain of segments; ``first``: fraction of the first segment left at its start."""
    out = []
    for i, (s, rb) in enumerate(zip(chain, r_bone)):
        u = _unit(s.end - s.start)
        bend0 = _bend(chain[i - 1], s) if i > 0 else 0.0
        c0 = first * float(np.linalg.norm(s.end - s.start)) if i == 0 else \
            _end_clearance(s, max(rb, r_bone[i - 1]), BONE_END_FRACTION, bend0)
        if i + 1 < len(chain):
            c1 = _end_clearance(s, max(rb, r_bone[i + 1]), BONE_END_FRACTION, _bend(s, chain[i + 1]))
        else:
            c1 = 1.5 * BONE_END_FRACTION * float(np.linalg.norm(s.end - s.start))
        out.append(CylinderBone(s.start + c0 * u, s.end - c1 * u, rb))
    return out


def _bones(segs: tuple[Segment, ...], palm: Palm, arm: Arm, fy: dict[str, float],
           off: float) -> tuple[CylinderBone | SlabBone, ...]:
    """One bone per segment (BONES order), shorter than its segment (tissue bridges joints)."""
    seg = {s.name: s for s in segs}
    out: dict[str, CylinderBone | SlabBone] = {}
    for digit in FINGERS + ("thumb",):
        names = [n for n in BONES if n.startswith(digit + "_")]
        chain = [seg[n] for n in names]
        r_bone = [BONE_FRACTION_HAND * min(c.r_start, c.r_end) for c in chain]
        first = 0.35 if digit == "thumb" else BONE_END_FRACTION
        out.update(zip(names, _chain_bones(chain, r_bone, first)))
    # Palm bone: a slab (the metacarpals) from the wrist towards the MCP row, radially tapered
    # so it stays clear of the thumb metacarpal bone.
    w, k = palm.wrist_centre, palm.knuckle_centre
    plen = w[2] - k[2]
    a_w, b_w = palm.wrist_semi_axes
    th = 2 * BONE_FRACTION_HAND * min(b_w, palm.knuckle_semi_axes[1])
    x0 = w[0] - 0.5 * th
    mcp_z = {f: seg[f"{f}_proximal"].start[2] for f in FINGERS}
    c = 0.08 * plen
    outline = np.array([[x0, off - 0.5 * a_w, w[2] - 0.12 * plen],
                        [x0, off + 0.3 * a_w, w[2] - 0.12 * plen],
                        [x0, off + fy["index"], mcp_z["index"] + c],
                        [x0, off + fy["middle"], mcp_z["middle"] + c],
                        [x0, off + fy["ring"], mcp_z["ring"] + c],
                        [x0, off + fy["little"], mcp_z["little"] + c]])
    out["palm"] = SlabBone(outline, th)
    fa, ua, sh = seg["forearm"], seg["upper_arm"], seg["shoulder"]
    ce = 0.7 * arm.elbow_radius
    out["forearm"] = CylinderBone(fa.start + 12.0 * arm.forearm_dir, fa.end - ce * arm.forearm_dir,
                                  BONE_FRACTION_ARM * fa.r_start)
    out["upper_arm"] = CylinderBone(ua.start + ce * arm.upper_dir, ua.end - 8.0 * arm.upper_dir,
                                    BONE_FRACTION_ARM * ua.r_start)
    out["shoulder"] = CylinderBone(sh.start + 8.0 * arm.upper_dir, sh.end - 10.0 * arm.upper_dir,
                                   BONE_FRACTION_ARM * sh.r_start)
    return tuple(out[b] for b in BONES)


def _joints(segs: tuple[Segment, ...], arm: Arm) -> tuple[JointSpec, ...]:
    """Joints of MODEL.md 3 with flexion axes by the right-hand rule (handarm.Joint)."""
    bid = {b: i for i, b in enumerate(BONES)}
    seg = {s.name: s for s in segs}

    def direction(name: str) -> Vec:
        return _unit(seg[name].end - seg[name].start)

    out: list[JointSpec] = []
    for f in FINGERS:
        chain = ("palm", f"{f}_proximal", f"{f}_middle", f"{f}_distal")
        for kind, p, c in zip(("mcp", "pip", "dip"), chain[:-1], chain[1:]):
            out.append(JointSpec(f"{f}_{kind}", kind, "hinge", bid[p], bid[c], seg[c].start,
                                 _frame(np.array([0.0, -1.0, 0.0]), direction(c))))
    for kind, p, c, typ in (("thumb_cmc", "palm", "thumb_metacarpal", "universal"),
                            ("thumb_mcp", "thumb_metacarpal", "thumb_proximal", "hinge"),
                            ("thumb_ip", "thumb_proximal", "thumb_distal", "hinge")):
        out.append(JointSpec(kind, kind, typ, bid[p], bid[c], seg[c].start,
                             _frame(np.array([0.0, 1.0, 0.0]), direction(c))))
    hand_dir = np.array([0.0, 0.0, -1.0])
    out.append(JointSpec("wrist", "wrist", "universal", bid["forearm"], bid["palm"], seg["palm"].start,
                         _frame(np.array([0.0, -1.0, 0.0]), hand_dir)))
    u_fa = -arm.forearm_dir
    out.append(JointSpec("elbow", "elbow", "hinge", bid["upper_arm"], bid["forearm"], arm.elbow,
                         _frame(np.cross(u_fa, arm.upper_dir), u_fa)))
    d = -arm.upper_dir
    out.append(JointSpec("shoulder", "shoulder", "universal", bid["shoulder"], bid["upper_arm"],
                         arm.shoulder, _frame(np.cross(d, [0.0, 0.0, -1.0]), d)))
    return tuple(out)


def _check_clearance(segs: tuple[Segment, ...], R: float, delta: float) -> None:
    """Raise if a segment would overlap the handle cylinder by more than ``delta``.

    Samples each (possibly tapered) capsule along its axis: overlap = R + r(s) - |x_perp(s)|.
    """
    for s in segs:
        if s.name == "palm" or s.region == ARM:
            continue
        t = np.linspace(0.0, 1.0, 201)[:, None]
        p = s.start + t * (s.end - s.start)
        over = R + (s.r_start + t[:, 0] * (s.r_end - s.r_start)) - np.hypot(p[:, 0], p[:, 2])
        if over.max() > delta + 1e-6:
            raise InvalidModelError(f"segment {s.name} would overlap the handle by {over.max():.2f} mm "
                                    f"(allowed {delta} mm)", stage="geometry", field=DIAMETER)


def palm_sdf(p: NDArray[np.float64], palm: Palm) -> NDArray[np.float64]:
    """Approximate signed distance (n,) of points p (n, 3) to the elliptic palm loft: the
    radial excess over the local section, scaled by its half thickness, plus the distance
    beyond the end planes."""
    w, k = palm.wrist_centre, palm.knuckle_centre
    s = np.clip((w[2] - p[:, 2]) / (w[2] - k[2]), 0.0, 1.0)
    c = w + s[:, None] * (k - w)
    a = palm.wrist_semi_axes[0] + s * (palm.knuckle_semi_axes[0] - palm.wrist_semi_axes[0])
    b = palm.wrist_semi_axes[1] + s * (palm.knuckle_semi_axes[1] - palm.wrist_semi_axes[1])
    rho = np.hypot((p[:, 1] - c[:, 1]) / a, (p[:, 0] - c[:, 0]) / b)
    beyond = np.maximum(p[:, 2] - w[2], 0.0) + np.maximum(k[2] - p[:, 2], 0.0)
    return (rho - 1.0) * b + beyond


def _check_self_overlap(segs: tuple[Segment, ...], palm: Palm) -> None:
    """Raise if a middle or distal phalanx (or a thumb phalanx) would run into the palm or into
    another digit (e.g. fingertips reaching the palm round a thin handle): sampled capsule
    surfaces must keep FINGER_GAP_MM from other digits' capsules and stay outside the palm."""
    t = np.linspace(0.0, 1.0, 41)[:, None]
    digit = [s.name.split("_")[0] for s in segs]
    for i, s in enumerate(segs):
        finger_base = s.name.endswith("_proximal") and digit[i] != "thumb"
        if s.region == ARM or s.name in ("palm", "thumb_metacarpal") or finger_base:
            continue
        p = s.start + t * (s.end - s.start)
        r = s.r_start + t[:, 0] * (s.r_end - s.r_start)
        if np.min(palm_sdf(p, palm) - r) < 0.0:
            raise InvalidModelError(f"{s.name} would run into the palm: the handle is too thin for this hand",
                                    stage="geometry", field=DIAMETER)
        for j, o in enumerate(segs):
            if o.region == ARM or o.name == "palm" or digit[j] == digit[i]:
                continue
            q = o.start + t * (o.end - o.start)
            rq = o.r_start + t[:, 0] * (o.r_end - o.r_start)
            d = np.linalg.norm(p[:, None] - q[None], axis=2) - r[:, None] - rq[None]
            if d.min() < FINGER_GAP_MM - 1e-6:
                raise InvalidModelError(f"{s.name} and {o.name} would overlap: this hand does not fit "
                                        "this handle", stage="geometry", field=DIAMETER)


def _landmark_targets(segs: tuple[Segment, ...], palm: Palm, arm: Arm) -> dict[str, tuple[Vec, int]]:
    """Intended surface points (mm) of the output points of MODEL.md 4.2 and '<bone>_dorsal'.

    Hand segments: the side away from the handle axis at mid-length; palm: the dorsum over
    the third metacarpal; arm: the dorsal (-x, lateral for the upper arm) side.
    """
    bid = {b: i for i, b in enumerate(BONES)}
    seg = {s.name: s for s in segs}

    def away(name: str, t: float) -> Vec:
        s = seg[name]
        p = s.start + t * (s.end - s.start)
        n = np.array([p[0], 0.0, p[2]])
        return p + (s.r_start + t * (s.r_end - s.r_start)) * _unit(n)

    def dorsal(name: str, t: float, axis: Vec) -> Vec:
        s = seg[name]
        p = s.start + t * (s.end - s.start)
        n = np.array([-1.0, 0.0, 0.0])
        n = _unit(n - np.dot(n, axis) * axis)
        return p + (s.r_start + t * (s.r_end - s.r_start)) * n

    w, k = palm.wrist_centre, palm.knuckle_centre
    b_mid = 0.5 * (palm.wrist_semi_axes[1] + palm.knuckle_semi_axes[1])
    dorsum = np.array([w[0] - b_mid, w[1], 0.5 * (w[2] + k[2])])
    t: dict[str, tuple[Vec, int]] = {}
    for name, s in seg.items():
        if s.region == HAND and name != "palm":
            t[f"{name}_dorsal"] = (away(name, 0.5), bid[name])
    t["palm_dorsal"] = (dorsum, bid["palm"])
    t["forearm_dorsal"] = (dorsal("forearm", 0.5, arm.forearm_dir), bid["forearm"])
    t["upper_arm_dorsal"] = (dorsal("upper_arm", 0.5, arm.upper_dir), bid["upper_arm"])
    t["shoulder_dorsal"] = (dorsal("shoulder", 0.5, arm.upper_dir), bid["shoulder"])
    t["shoulder"] = t["shoulder_dorsal"]
    t["upper_arm"] = (dorsal("upper_arm", 0.2, arm.upper_dir), bid["upper_arm"])
    t["forearm"] = (dorsal("forearm", 0.75, arm.forearm_dir), bid["forearm"])
    t["wrist"] = (dorsal("forearm", 0.03, arm.forearm_dir), bid["forearm"])
    t["hand_dorsum"] = t["palm_dorsal"]
    for part in ("proximal", "middle", "distal"):
        t[f"finger_{part}"] = t[f"middle_{part}_dorsal"]
    return t


@dataclass(frozen=True)
class BoneSolid:
    """Mass properties of a bone solid (mm units): volume, centroid, int (|r|^2 I - r r^T) dV."""

    volume: float
    centroid: Vec
    inertia: NDArray[np.float64]


@dataclass(frozen=True)
class OccModel:
    hand_volume: int
    arm_volume: int
    bones: tuple[BoneSolid, ...]


def _occ_bone(b: CylinderBone | SlabBone) -> int:
    occ = gmsh.model.occ
    if isinstance(b, CylinderBone):
        d = b.end - b.start
        return occ.addCylinder(*b.start, *d, b.radius)
    pts = [occ.addPoint(*p) for p in b.outline]
    lines = [occ.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
    face = occ.addPlaneSurface([occ.addCurveLoop(lines)])
    ext = occ.extrude([(2, face)], b.thickness, 0.0, 0.0)
    return next(t for d, t in ext if d == 3)


def bone_mass_properties(tag: int) -> BoneSolid:
    """Volume, centroid and second moment of volume about the centroid of an OCC solid.

    OCC's matrix of inertia (unit density) is taken about the centre of mass and already is
    int (|r|^2 I - r r^T) dV (checked against a cylinder's closed form in tests/test_mesh.py).
    """
    occ = gmsh.model.occ
    return BoneSolid(occ.getMass(3, tag), np.array(occ.getCenterOfMass(3, tag)),
                     np.array(occ.getMatrixOfInertia(3, tag)).reshape(3, 3))


def _capsule_parts(s: Segment, start_sphere: bool) -> list[tuple[int, int]]:
    occ = gmsh.model.occ
    d = s.end - s.start
    if s.r_start == s.r_end:
        body = occ.addCylinder(*s.start, *d, s.r_start)
    else:
        body = occ.addCone(*s.start, *d, s.r_start, s.r_end)
    parts = [(3, body), (3, occ.addSphere(*s.end, s.r_end))]
    if start_sphere:
        parts.append((3, occ.addSphere(*s.start, s.r_start)))
    return parts


def _ellipse_wire(centre: Vec, semi: tuple[float, float], normal: Vec) -> int:
    occ = gmsh.model.occ
    return occ.addCurveLoop([occ.addEllipse(*centre, semi[0], semi[1], zAxis=list(normal), xAxis=[0, 1, 0])])


def _fuse_hand(lay: Layout, capsules_first: bool) -> list[tuple[int, int]]:
    """Fuse the palm loft and the digit capsules into the hand tissue (before clipping).

    With ``capsules_first`` each capsule's cylinder (or cone) and spheres are fused into one
    solid before the hand fuse: the same solid, reached by another sequence of booleans.
    """
    occ = gmsh.model.occ
    palm = lay.palm
    z = [0.0, 0.0, 1.0]
    w1 = _ellipse_wire(palm.wrist_centre, palm.wrist_semi_axes, z)
    w2 = _ellipse_wire(palm.knuckle_centre, palm.knuckle_semi_axes, z)
    hand_parts = list(occ.addThruSections([w1, w2], makeSolid=True, makeRuled=False))
    for s in lay.segments:
        if s.region == HAND and s.name != "palm":
            parts = _capsule_parts(s, s.name.endswith("proximal") or s.name == "thumb_metacarpal")
            if capsules_first:
                parts, _ = occ.fuse(parts[:1], parts[1:])
            hand_parts += parts
    hand, _ = occ.fuse(hand_parts[:1], hand_parts[1:])
    return hand


def _outside(solids: list[tuple[int, int]], probes: dict[str, Vec]) -> list[str]:
    """Names of the probe points that lie inside none of ``solids``."""
    gmsh.model.occ.synchronize()
    return [name for name, p in probes.items()
            if not any(gmsh.model.isInside(d, t, list(p)) for d, t in solids if d == 3)]


def _lost_tissue(hand: list[tuple[int, int]], lay: Layout) -> list[str]:
    """Hand segments whose tissue is missing from the fused ``hand``: the midpoint of each
    segment axis (palm: of the wrist and knuckle centres) must lie inside one of its solids."""
    probes = {"palm": 0.5 * (lay.palm.wrist_centre + lay.palm.knuckle_centre)}
    probes.update({s.name: 0.5 * (s.start + s.end) for s in lay.segments if s.region == HAND and s.name != "palm"})
    return _outside(hand, probes)


def _fuse_arm(lay: Layout, elbow_first: bool) -> list[tuple[int, int]]:
    """Fuse the arm tissue: the forearm loft (wrist ellipse to elbow circle), the elbow sphere
    and the cone from the elbow to the shoulder cut.

    With ``elbow_first`` the sphere and the cone are fused into one solid before the loft is
    added: the same solid, reached by another sequence of booleans.
    """
    occ = gmsh.model.occ
    arm, w = lay.arm, lay.palm.wrist_centre
    w3 = _ellipse_wire(w, lay.palm.wrist_semi_axes, [0.0, 0.0, 1.0])
    start_dir = _unit(np.array([0, 1.0, 0]) - arm.forearm_dir[1] * arm.forearm_dir)   # matches the ellipse's
    w4 = occ.addCurveLoop([occ.addCircle(*arm.elbow, arm.elbow_radius, zAxis=list(arm.forearm_dir),
                                         xAxis=list(start_dir))])
    fore = list(occ.addThruSections([w3, w4], makeSolid=True, makeRuled=False))
    rest = [(3, occ.addSphere(*arm.elbow, arm.elbow_radius)),
            (3, occ.addCone(*arm.elbow, *(arm.top - arm.elbow), arm.elbow_radius, arm.top_radius))]
    if elbow_first:
        rest, _ = occ.fuse(rest[:1], rest[1:])
    arm_v, _ = occ.fuse(fore, rest)
    return arm_v


def _lost_arm_tissue(arm_v: list[tuple[int, int]], lay: Layout) -> list[str]:
    """Arm segments (forearm, upper arm, shoulder) whose axis midpoint is outside ``arm_v``."""
    return _outside(arm_v, {s.name: 0.5 * (s.start + s.end) for s in lay.segments if s.region == ARM})


def _fuse_checked(fuse: Callable[[bool], list[tuple[int, int]]],
                  lost_in: Callable[[list[tuple[int, int]]], list[str]], tissue: str) -> list[tuple[int, int]]:
    """``fuse(False)``, or ``fuse(True)`` when ``lost_in`` finds parts missing from its solids.

    OCC's one-shot fuse can drop a part without an error: a digit when the palm's knuckle face
    cuts the circle where a proximal phalanx's MCP sphere meets its cylinder just short of its
    distal-most point (docs/geometry.md, "Fusing the hand"), the upper-arm cone at some postures
    (shoulder abduction 20 or 45 deg; "Fusing the arm"). ``fuse(True)`` reaches the same solid by
    another sequence of booleans; if it too loses a part, meshing fails naming it.
    """
    solids = fuse(False)
    if lost_in(solids):
        gmsh.model.occ.remove(solids, recursive=True)
        solids = fuse(True)
        lost = lost_in(solids)
        if lost:
            raise MeshingError(f"fusing the {tissue} tissue lost {', '.join(lost)}", stage="mesh")
    return solids


def build_occ(lay: Layout) -> OccModel:
    """Create hand tissue, arm tissue (sharing the wrist face) with the bones cut out."""
    occ = gmsh.model.occ
    bone_tags = [_occ_bone(b) for b in lay.bones]
    occ.synchronize()
    props = tuple(bone_mass_properties(t) for t in bone_tags)
    _check_bones_disjoint(bone_tags)

    palm = lay.palm
    hand = _fuse_checked(lambda other: _fuse_hand(lay, capsules_first=other), lambda v: _lost_tissue(v, lay),
                         "hand")
    w = palm.wrist_centre
    half = occ.addBox(w[0] - 500, w[1] - 500, w[2] - 1000, 1000, 1000, 1000)
    hand, _ = occ.intersect(hand, [(3, half)])
    if len(hand) != 1:
        raise InvalidModelError(f"hand tissue is {len(hand)} disconnected bodies", stage="geometry")

    arm_v = _fuse_checked(lambda other: _fuse_arm(lay, elbow_first=other), lambda v: _lost_arm_tissue(v, lay),
                          "arm")
    if len(arm_v) != 1:
        raise InvalidModelError(f"arm tissue is {len(arm_v)} bodies", stage="geometry")

    hand_bones = [(3, t) for t, s in zip(bone_tags, lay.segments) if s.region == HAND]
    arm_bones = [(3, t) for t, s in zip(bone_tags, lay.segments) if s.region == ARM]
    hand, _ = occ.cut(hand, hand_bones)
    arm_v, _ = occ.cut(arm_v, arm_bones)
    out, out_map = occ.fragment(hand, arm_v)
    occ.synchronize()
    if len(out_map[0]) != 1 or len(out_map[1]) != 1 or len(out) != 2:
        raise MeshingError(f"fragmenting hand and arm at the wrist gave {len(out)} volumes", stage="mesh")
    return OccModel(out_map[0][0][1], out_map[1][0][1], props)


def _check_bones_disjoint(tags: list[int]) -> None:
    """Raise InvalidModelError if two bone solids overlap (bounding-box pre-filter, OCC intersect)."""
    occ = gmsh.model.occ
    boxes = np.array([occ.getBoundingBox(3, t) for t in tags])
    for i in range(len(tags)):
        for j in range(i + 1, len(tags)):
            if np.all(boxes[i, :3] < boxes[j, 3:]) and np.all(boxes[j, :3] < boxes[i, 3:]):
                common, _ = occ.intersect([(3, tags[i])], [(3, tags[j])], removeObject=False, removeTool=False)
                vol = sum(occ.getMass(d, t) for d, t in common if d == 3)
                occ.remove(common, recursive=True)
                if vol > 1e-6:
                    raise InvalidModelError(f"bones {BONES[i]} and {BONES[j]} overlap by {vol:.1f} mm^3",
                                            stage="geometry")
