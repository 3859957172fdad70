"""Table 4 for one parameter set under several overrides: how one parameter moves the pressures.

    .venv/bin/python scripts/table4_study.py --parameter-set havsim2026_pressure --resolution coarse \
        --variant '{}' --variant '{"hand_tissue_c20_kpa": 50}' [--augmentations N] [--out docs/data/NAME.json]

Each variant is a JSON object of parameter overrides. For each, the grips at Table 4's forces
(5, 10, 20, 40 N) run through ``solver.pipeline.run`` (as ``scripts/validate.py`` runs them) and
the script prints a Markdown table: the point peaks per finger at each force, the mean absolute
percentage error against the measurements over the 16 cells and over the held-out 20 N row, the
exponent b of a power law p ~ F^b through the 5 and 40 N peaks of each finger (measured: 0.8 for
the index finger), the peak log strain of the hand tissue at 40 N and the wall time of the four grips.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from validate import FORCES_N, HELD_OUT_N, grip_body, mape, peaks_kpa  # noqa: E402

from solver import MODEL_VERSION, parameters, pipeline  # noqa: E402
from solver.grip import GripSettings  # noqa: E402
from solver.request import SimulationRequest  # noqa: E402


def run_variant(pset: str, resolution: str, overrides: dict[str, float],
                settings: GripSettings = GripSettings()) -> dict:
    """Peaks (kPa, index/middle/ring/little) per Table 4 force, MAPEs, exponents, strain, time."""
    peaks, strain, start = {}, {}, time.perf_counter()
    for force in FORCES_N:
        request = SimulationRequest.model_validate(grip_body(force, pset, resolution, overrides))
        result = pipeline.run(request, settings=settings).result
        peaks[force] = peaks_kpa(result)
        strain[force] = result.grip.peak_log_strain["hand_tissue"]
    exponent = np.log(peaks[40] / peaks[5]) / np.log(40 / 5)
    return {"overrides": overrides, "peaks_kpa": {f: p.round(1).tolist() for f, p in peaks.items()},
            "mape_percent": mape(peaks, FORCES_N), "mape_held_out_percent": mape(peaks, [HELD_OUT_N]),
            "exponent": exponent.round(3).tolist(), "hand_tissue_log_strain_40n": strain[40],
            "seconds": time.perf_counter() - start}


def markdown(rows: list[dict]) -> str:
    fmt = lambda v: " / ".join(f"{x:.0f}" for x in v)  # noqa: E731
    lines = ["| overrides | " + " | ".join(f"{f} N I/M/R/L" for f in FORCES_N)
             + " | MAPE 16 | MAPE 20 N | exponent I/M/R/L | log strain 40 N | s |",
             "|" + "---|" * (len(FORCES_N) + 6)]
    for r in rows:
        lines.append(f"| `{json.dumps(r['overrides'])}` | " + " | ".join(fmt(r["peaks_kpa"][f]) for f in FORCES_N)
                     + f" | {r['mape_percent']:.1f} % | {r['mape_held_out_percent']:.1f} % | "
                     + " / ".join(f"{b:.2f}" for b in r["exponent"])
                     + f" | {r['hand_tissue_log_strain_40n']:.2f} | {r['seconds']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parameter-set", default=parameters.DEFAULT_SET)
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--variant", action="append", type=json.loads, required=True,
                    help="parameter overrides as a JSON object; repeat for each variant")
    ap.add_argument("--augmentations", type=int,
                    help="make exactly this many augmented-Lagrangian updates in every grip "
                         "(default: the grip's own, at most 12 to its tolerance; docs/grip.md)")
    ap.add_argument("--out", type=Path, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    settings = GripSettings() if args.augmentations is None else \
        GripSettings(augmentations=args.augmentations, augment_tol_relative=0.0)
    rows = []
    for overrides in args.variant:
        rows.append(run_variant(args.parameter_set, args.resolution, overrides, settings))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(f"Table 4 study: `{args.parameter_set}`, {args.resolution} mesh, model {MODEL_VERSION}, "
          f"{settings.augmentations} augmentations\n")
    print(markdown(rows))
    if args.out:
        args.out.write_text(json.dumps({"parameter_set": args.parameter_set, "resolution": args.resolution,
                                        "model_version": MODEL_VERSION, "augmentations": settings.augmentations,
                                        "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
