"""How much a finger's point peak moves between meshes of like resolution (issue 2)?

    .venv/bin/python scripts/peak_mesh_variants.py [--grip-force-n 20] [--variant NAME ...]
                                                   [--out docs/data/peak_mesh_variants_20n.json]

Grips the model (default set) on variants of the shipped meshes and reads each finger's peak
as ``scripts/peak_measures.py`` does. A variant changes one of ``solver.mesh.Sizes``' fields
(registered here under its own name in ``solver.mesh.RESOLUTIONS``), or refines round the
fingers' phalanges: within ``PAD_REACH_MM`` of the named segments' axes the element size is at
most ``pad`` mm (times the gmsh attempt's size factor), growing by ``PAD_GROWTH`` per mm
beyond (a gmsh Distance and Threshold field, taken with the resolution's own size field by Min;
the script wraps
``gmsh.model.mesh.field.setAsBackgroundMesh`` for it). Prints a Markdown table of the face and
6 mm sensor peaks (docs/grip.md quotes it) and writes every reading as JSON. Each variant is a
grip of 3 to 14 minutes on one core.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import gmsh
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from peak_measures import peak_measures  # noqa: E402

from solver import MODEL_VERSION  # noqa: E402
from solver import mesh as meshing  # noqa: E402
from solver.grip import GripSolver  # noqa: E402
from solver.parameters import DEFAULT_SET  # noqa: E402
from solver.request import SimulationRequest  # noqa: E402
from solver.result import FINGERS  # noqa: E402
from solver.system import HandArmSystem  # noqa: E402

PAD_REACH_MM = 12.0
PAD_GROWTH = 0.3
DISTAL = ("_distal",)
WHOLE_FINGER = ("_proximal", "_middle", "_distal")


@dataclasses.dataclass(frozen=True)
class Variant:
    """A mesh: a shipped resolution with ``changes`` to its Sizes, refined to ``pad`` mm round
    the four fingers' segments whose names end in one of ``parts`` (no refinement if None)."""

    base: str
    changes: dict[str, float] = dataclasses.field(default_factory=dict)
    pad: float | None = None
    parts: tuple[str, ...] = DISTAL


VARIANTS = {
    "default": Variant("default"),
    "default, distal pads 2.4 mm": Variant("default", pad=2.4),
    "default, fingers 2.4 mm": Variant("default", pad=2.4, parts=WHOLE_FINGER),
    "default, curvature 8": Variant("default", {"curvature_points": 8}),
    "default, growth 0.16": Variant("default", {"growth": 0.16}),
    "fine": Variant("fine"),
    "fine, distal pads 1.7 mm": Variant("fine", pad=1.7),
    "fine, curvature 9": Variant("fine", {"curvature_points": 9}),
}


@contextmanager
def _refined(variant: Variant) -> Iterator[None]:
    """While meshing, take the resolution's size field together with the variant's pad field."""
    if variant.pad is None:
        yield
        return
    field = gmsh.model.mesh.field
    plain = field.setAsBackgroundMesh
    meshing_args: list = []            # the attempt's layout and size factor

    def with_pads(base_tag: int) -> None:
        refined = [s for s in meshing_args[0].segments
                   if s.name.endswith(variant.parts) and not s.name.startswith("thumb")]
        points = [gmsh.model.occ.addPoint(*(s.start + t * (s.end - s.start)))
                  for s in refined for t in np.linspace(0.0, 1.0, 25)]
        gmsh.model.occ.synchronize()
        distance = field.add("Distance")
        field.setNumbers(distance, "PointsList", points)
        threshold = field.add("Threshold")
        field.setNumber(threshold, "InField", distance)
        field.setNumber(threshold, "SizeMin", meshing_args[1] * variant.pad)
        field.setNumber(threshold, "SizeMax", 1e3)
        field.setNumber(threshold, "DistMin", PAD_REACH_MM)
        field.setNumber(threshold, "DistMax", PAD_REACH_MM + (1e3 - variant.pad) / PAD_GROWTH)
        both = field.add("Min")
        field.setNumbers(both, "FieldsList", [base_tag, threshold])
        plain(both)

    generate = meshing._generate

    def generate_noting_args(lay, sizes, algorithm, factor, volumes):
        meshing_args[:] = [lay, factor]
        return generate(lay, sizes, algorithm, factor, volumes)

    field.setAsBackgroundMesh, meshing._generate = with_pads, generate_noting_args
    try:
        yield
    finally:
        field.setAsBackgroundMesh, meshing._generate = plain, generate


def _run(name: str, variant: Variant, force: float) -> dict:
    req = SimulationRequest.model_validate({"grip_force_n": force})
    meshing.RESOLUTIONS[name] = dataclasses.replace(meshing.RESOLUTIONS[variant.base], **variant.changes)
    with _refined(variant):
        mesh = meshing.build_mesh(req.hand, req.handle, req.posture, name)
    system = HandArmSystem(mesh, req.parameters())
    t0 = time.perf_counter()
    state = GripSolver(system, force).run()
    seconds = time.perf_counter() - t0
    print(f"{name}: {len(mesh.nodes)} nodes, {seconds:.0f} s, {state.iterations} iterations", file=sys.stderr)
    return {"nodes": len(mesh.nodes), "iterations": state.iterations, "grip_seconds": round(seconds, 1),
            "variant": dataclasses.asdict(variant), "peaks_kpa": peak_measures(system, state.contact)}


def _row(name: str, run: dict) -> str:
    face = " / ".join(f"{run['peaks_kpa'][f]['face']:.0f}" for f in FINGERS)
    sensor = " / ".join(f"{run['peaks_kpa'][f]['sensor 6 mm']:.0f}" for f in FINGERS)
    return f"| {name} | {run['nodes']:,} | {face} | {sensor} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grip-force-n", type=float, default=20.0)
    ap.add_argument("--variant", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    runs = {name: _run(name, VARIANTS[name], args.grip_force_n) for name in args.variant}
    print(f"{args.grip_force_n:g} N, `{DEFAULT_SET}`, model {MODEL_VERSION}; I / M / R / L, kPa\n")
    print("| mesh | nodes | face peak | 6 mm sensor peak |\n|---|---|---|---|")
    print("\n".join(_row(name, run) for name, run in runs.items()))
    if args.out:
        args.out.write_text(json.dumps({"model_version": MODEL_VERSION, "parameter_set": DEFAULT_SET,
                                        "grip_force_n": args.grip_force_n, "date": time.strftime("%Y-%m-%d"),
                                        "runs": runs}, indent=1) + "\n")


if __name__ == "__main__":
    main()
