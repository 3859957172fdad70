"""``havsim exposure REQUEST.json [-o RESULT.json] [--csv BANDS.csv]``.

Reads an :class:`ExposureRequest` as JSON, runs :func:`assess`, writes the result JSON to
``-o`` (or stdout) and, with ``--csv``, the band tables of all tasks as one CSV. Prints a short
summary to stderr. Exit status: 0 done; 2 unreadable or invalid request (the message names
the field and the bound) or an output that cannot be written; 1 the assessment could not be
computed.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

from pydantic import ValidationError

from solver.errors import SolverError
from solver.exposure.assessment import assess
from solver.exposure.models import ExposureRequest, ExposureResult

CSV_COLUMNS = ("task", "nominal_hz", "exact_centre_hz", "wh_factor",
               "unweighted_x_m_s2", "unweighted_y_m_s2", "unweighted_z_m_s2",
               "weighted_x_m_s2", "weighted_y_m_s2", "weighted_z_m_s2")


def band_table_csv(result: ExposureResult) -> str:
    """The band tables of all tasks, one row per task and band, columns :data:`CSV_COLUMNS`."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for task in result.tasks:
        columns = [getattr(task.bands, c) for c in CSV_COLUMNS[1:]]
        writer.writerows([task.name, *(f"{v:.6g}" for v in row)] for row in zip(*columns))
    return out.getvalue()


def _summary(result: ExposureResult) -> str:
    lines = [f"{t.name}: a_hv = {t.a_hv_m_s2:.3g} m/s^2 for {t.duration_h:g} h, "
             f"partial A(8) = {t.partial_a8_m_s2:.3g} m/s^2" for t in result.tasks]
    lines.append(f"A(8) = {result.a8_m_s2:.3g} m/s^2 ({result.assessment}; action value "
                 f"{result.action_value_m_s2:g}, limit value {result.limit_value_m_s2:g} m/s^2)")
    return "\n".join(lines)


def _validation_message(error: ValidationError) -> str:
    return "\n".join(f"  {'.'.join(str(p) for p in e['loc']) or 'request'}: {e['msg']}"
                     for e in error.errors(include_url=False))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="havsim exposure",
                                     description="Daily hand-arm vibration exposure A(8), ISO 5349-1")
    parser.add_argument("request", type=Path, help="ExposureRequest as JSON")
    parser.add_argument("-o", "--output", type=Path, help="write the result JSON here (default stdout)")
    parser.add_argument("--csv", type=Path, help="write the band tables as CSV here")
    args = parser.parse_args(argv)
    try:
        request = ExposureRequest.model_validate_json(args.request.read_bytes())
    except OSError as exc:
        print(f"havsim exposure: cannot read {args.request}: {exc.strerror}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"havsim exposure: invalid request {args.request}:\n{_validation_message(exc)}",
              file=sys.stderr)
        return 2
    try:
        result = assess(request)
    except SolverError as exc:
        print(f"havsim exposure: {exc.message}", file=sys.stderr)
        return 1
    text = result.model_dump_json(indent=1)
    try:
        if args.output is not None:
            args.output.write_text(text + "\n")
        if args.csv is not None:
            args.csv.write_text(band_table_csv(result))
    except OSError as exc:
        print(f"havsim exposure: cannot write {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    if args.output is None:
        print(text)
    print(_summary(result), file=sys.stderr)
    return 0
