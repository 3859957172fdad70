"""Command line of the solver: runs in-process, no server.

    havsim simulate REQUEST.json -o RESULT.json [--vtu MODEL.vtu]
    havsim simulate --example            print a ready request
    havsim export-inp REQUEST.json -o MODEL.inp [--result RESULT.json]
    havsim export-vtu REQUEST.json -o MODEL.vtu
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pydantic import ValidationError

from solver.errors import SolverError
from solver.request import SimulationRequest

EXAMPLE_DIR = Path(__file__).resolve().parent.parent / "examples"
EXAMPLE = {"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip"]}


def _progress():
    t0 = time.perf_counter()
    last: dict[str, float] = {}

    def report(stage: str, fraction: float) -> None:
        if fraction in (0.0, 1.0) or fraction - last.get(stage, 0.0) >= 0.1:
            last[stage] = fraction
            print(f"[{time.perf_counter() - t0:7.1f} s] {stage:<10} {100 * fraction:5.1f} %", file=sys.stderr)
    return report


def _load_request(path: str) -> SimulationRequest:
    try:
        return SimulationRequest.model_validate_json(Path(path).read_text())
    except OSError as exc:
        raise SystemExit(f"error: cannot read {path}: {exc.strerror}") from None
    except ValidationError as exc:
        lines = [f"  {'.'.join(str(p) for p in e['loc']) or '(body)'}: {e['msg']}" for e in exc.errors()]
        raise SystemExit("error: invalid request:\n" + "\n".join(lines)) from None


def _simulate(args: argparse.Namespace) -> int:
    from solver import pipeline

    if args.example:
        print(json.dumps(EXAMPLE, indent=2))
        return 0
    if not args.request:
        raise SystemExit("error: give a REQUEST.json (or --example)")
    request = _load_request(args.request)
    outcome = pipeline.run(request, _progress())
    text = outcome.result.model_dump_json(indent=1)
    if args.output:
        Path(args.output).write_text(text)
        print(f"result written to {args.output}", file=sys.stderr)
    else:
        print(text)
    if args.vtu:
        Path(args.vtu).write_bytes(outcome.artifacts["model.vtu"])
    return 0


def _export_inp(args: argparse.Namespace) -> int:
    from solver import pipeline
    from solver.result import SimulationResult

    request = _load_request(args.request)
    grip = SimulationResult.model_validate_json(Path(args.result).read_text()).grip if args.result else None
    Path(args.output).write_text(pipeline.export_deck(request, grip, _progress()))
    print(f"CalculiX deck written to {args.output}", file=sys.stderr)
    return 0


def _export_vtu(args: argparse.Namespace) -> int:
    from solver import pipeline

    outcome = pipeline.run(_load_request(args.request), _progress())
    Path(args.output).write_bytes(outcome.artifacts["model.vtu"])
    print(f"VTU written to {args.output}", file=sys.stderr)
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="havsim", description="havsim solver commands")
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a simulation in-process")
    sim.add_argument("request", nargs="?")
    sim.add_argument("-o", "--output")
    sim.add_argument("--vtu", help="also write the gripped model as VTU")
    sim.add_argument("--example", action="store_true", help="print a ready request and exit")
    sim.set_defaults(func=_simulate)
    inp = sub.add_parser("export-inp", help="write the model as a CalculiX/Abaqus deck")
    inp.add_argument("request")
    inp.add_argument("-o", "--output", required=True)
    inp.add_argument("--result", help="take the grip moments from this result instead of solving")
    inp.set_defaults(func=_export_inp)
    vtu = sub.add_parser("export-vtu", help="solve and write the gripped model as VTU")
    vtu.add_argument("request")
    vtu.add_argument("-o", "--output", required=True)
    vtu.set_defaults(func=_export_vtu)
    return ap


def main(argv: list[str]) -> int:
    """Entry point for ``havsim simulate | export-inp | export-vtu`` (argv includes the command)."""
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except SolverError as exc:
        print(f"error in stage {exc.stage!r} ({exc.problem_type}): {exc.message}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
