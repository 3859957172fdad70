"""Command line of the solver: runs in-process, no server.

    havsim simulate REQUEST.json -o RESULT.json [--vtu MODEL.vtu]
    havsim simulate --example            print a ready request
    havsim export-inp REQUEST.json -o MODEL.inp [--result RESULT.json] [--shell-normals]
    havsim export-vtu REQUEST.json -o MODEL.vtu

Request and result files are JSON in UTF-8 (a byte-order mark is fine) or UTF-16 with its mark
(what PowerShell's ``>`` writes). Exit status: 0 done; 2 unreadable or invalid input, or an
output that cannot be written (outputs are checked before the solve, so a run is not lost to a
mistyped path); 3 the solver could not compute a result (the message names the stage).
"""

from __future__ import annotations

import argparse
import codecs
import json
import os
import sys
import time
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from solver import MODEL_VERSION
from solver.errors import SolverError
from solver.request import SimulationRequest
from solver.result import GripResult, SimulationResult

EXAMPLE = {"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip"]}
BAD_INPUT, SOLVE_FAILED = 2, 3
EXIT_STATUS = "exit status: 0 done; 2 bad input or unwritable output; 3 the solve failed (the stage is named)"
DECK_FIELDS = ("grip_force_n", "handle", "hand", "posture", "materials", "mesh")
"""The request fields a deck's model and grip moments depend on."""

M = TypeVar("M", bound=BaseModel)


class UsageError(Exception):
    """Bad input or an unwritable output: the message is printed and the exit status is 2."""


def _progress():
    t0 = time.perf_counter()
    last: dict[str, float] = {}

    def report(stage: str, fraction: float) -> None:
        if fraction == last.get(stage):
            return
        if fraction in (0.0, 1.0) or fraction - last.get(stage, 0.0) >= 0.1:
            last[stage] = fraction
            print(f"[{time.perf_counter() - t0:7.1f} s] {stage:<10} {100 * fraction:5.1f} %", file=sys.stderr)
    return report


def _read_text(path: str) -> str:
    """A file's text: UTF-8 (with or without a byte-order mark) or UTF-16 with its mark."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    codec = "utf-16" if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)) else "utf-8-sig"
    try:
        return data.decode(codec)
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path} is not UTF-8 (or UTF-16 with a byte-order mark) text: byte {exc.start}, "
                         f"{exc.reason}") from None


def _load(model: type[M], path: str, what: str) -> M:
    try:
        return model.model_validate_json(_read_text(path))
    except ValidationError as exc:
        lines = [f"  {'.'.join(str(p) for p in e['loc']) or '(body)'}: {e['msg']}" for e in exc.errors()]
        raise UsageError(f"invalid {what} {path}:\n" + "\n".join(lines)) from None


def _check_writable(path: str | None) -> None:
    """Refuse an output path that cannot be written, before any work is done."""
    if path is None:
        return
    target = Path(path)
    folder = target.parent
    if target.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory")
    if not folder.is_dir():
        raise UsageError(f"cannot write {path}: no directory {folder}")
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise UsageError(f"cannot write {path}: permission denied")


def _write(path: str, data: str | bytes) -> None:
    try:
        if isinstance(data, str):
            Path(path).write_text(data)
        else:
            Path(path).write_bytes(data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None


def _grip_of(result_path: str, request: SimulationRequest) -> GripResult:
    """The grip of a result file computed for this request's model, by this model version, with
    the parameter values the request resolves to (otherwise its moments belong to another model)."""
    result = _load(SimulationResult, result_path, "result")
    if result.grip is None:
        raise UsageError(f"{result_path} has no grip result")
    ours, theirs = (r.model_dump(mode="json", include=set(DECK_FIELDS)) for r in (request, result.request))
    differ = [f for f in DECK_FIELDS if ours[f] != theirs[f]]
    if result.provenance.parameters != request.parameters().model_dump():
        differ.append("resolved parameter values")
    if result.provenance.model_version != MODEL_VERSION:
        differ.append(f"model version ({result.provenance.model_version}, now {MODEL_VERSION})")
    if differ:
        raise UsageError(f"{result_path} was computed for another model: {', '.join(differ)} differ; "
                         "leave out --result to solve the grip, or give the request the result was made from")
    return result.grip


def _simulate(args: argparse.Namespace) -> int:
    from solver import pipeline

    if args.example:
        print(json.dumps(EXAMPLE, indent=2))
        return 0
    if not args.request:
        raise UsageError("give a REQUEST.json (or --example)")
    request = _load(SimulationRequest, args.request, "request")
    _check_writable(args.output)
    _check_writable(args.vtu)
    outcome = pipeline.run(request, _progress())
    text = outcome.result.model_dump_json(indent=1)
    if args.output:
        _write(args.output, text)
        print(f"result written to {args.output}", file=sys.stderr)
    else:
        print(text)
    if args.vtu:
        _write(args.vtu, outcome.artifacts["model.vtu"])
    return 0


def _export_inp(args: argparse.Namespace) -> int:
    from solver import pipeline

    request = _load(SimulationRequest, args.request, "request")
    grip = _grip_of(args.result, request) if args.result else None
    _check_writable(args.output)
    _write(args.output, pipeline.export_deck(request, grip, _progress(), shell_normals=args.shell_normals))
    print(f"CalculiX deck written to {args.output}", file=sys.stderr)
    return 0


def _export_vtu(args: argparse.Namespace) -> int:
    from solver import pipeline

    request = _load(SimulationRequest, args.request, "request")
    _check_writable(args.output)
    _write(args.output, pipeline.gripped_vtu(request, _progress()))
    print(f"VTU written to {args.output}", file=sys.stderr)
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="havsim", description="havsim solver commands", epilog=EXIT_STATUS)
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a simulation in-process", epilog=EXIT_STATUS,
                         description="Solve a request in this process; progress by stage on stderr.")
    sim.add_argument("request", nargs="?", help="the request, JSON (see --example)")
    sim.add_argument("-o", "--output", help="write the result JSON here (default: stdout)")
    sim.add_argument("--vtu", help="also write the gripped model as VTU")
    sim.add_argument("--example", action="store_true", help="print a ready request and exit")
    sim.set_defaults(func=_simulate)
    inp = sub.add_parser("export-inp", help="write the model as a CalculiX/Abaqus deck", epilog=EXIT_STATUS,
                         description="The request's model with the grip moments that give its grip force.")
    inp.add_argument("request", help="the request, JSON")
    inp.add_argument("-o", "--output", required=True, help="the deck to write (.inp)")
    inp.add_argument("--result", help="take the grip moments from this result of the same request instead of "
                                      "solving the grip")
    inp.add_argument("--shell-normals", action="store_true",
                     help="write averaged *NORMAL cards for the skin shells: ccx 2.20 needs them to get "
                          "through the coarse deck of the default parameter set; they break the default "
                          "mesh's deck (docs/calculix.md)")
    inp.set_defaults(func=_export_inp)
    vtu = sub.add_parser("export-vtu", help="solve and write the gripped model as VTU", epilog=EXIT_STATUS)
    vtu.add_argument("request", help="the request, JSON")
    vtu.add_argument("-o", "--output", required=True, help="the VTU file to write")
    vtu.set_defaults(func=_export_vtu)
    return ap


def main(argv: list[str]) -> int:
    """Entry point for ``havsim simulate | export-inp | export-vtu`` (argv includes the command)."""
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return BAD_INPUT
    except SolverError as exc:
        print(f"error in stage {exc.stage!r} ({exc.problem_type}): {exc.message}", file=sys.stderr)
        return SOLVE_FAILED


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
