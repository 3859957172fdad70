"""``havsim exposure REQUEST.json|HISTORY.csv [task options] [-o RESULT.json] [--csv BANDS.csv]``.

Reads an :class:`ExposureRequest` as JSON, or one task's measured time history as CSV (a file
ending in ``.csv`` or ``.tsv``, read by :mod:`solver.exposure.csv_input`) with the task's
parameters as options (``--duration-h`` required; ``--name``, ``--sampling-rate-hz`` unless
the file has a time column, ``--sensor-euler-deg ALPHA BETA GAMMA``, ``--column x=Ch1``).
Runs :func:`assess`, writes the result JSON to ``-o`` (or stdout) and, with ``--csv``, the band
tables of all tasks as one CSV. Prints a short summary to stderr. Exit status: 0 done; 2
unreadable or invalid input (the message names the field, or the CSV line and column) or an
output that cannot be written; 1 the assessment could not be computed.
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
from solver.exposure.csv_input import ROLES, CsvInputError, csv_request
from solver.exposure.json_input import request_from_json
from solver.exposure.models import ExposureRequest, ExposureResult

CSV_SUFFIXES = (".csv", ".tsv")
TASK_OPTIONS = ("duration_h", "name", "sampling_rate_hz", "sensor_euler_deg", "lowest_band_hz",
                "highest_band_hz", "column")
"""Options that describe the task of a CSV time history (not allowed with a JSON request)."""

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


def _figure(value: float, thresholds: tuple[float, ...]) -> str:
    """``value`` to 3 significant digits, or as many more as keep it off a threshold it is not
    on (2.4996 printed "2.5", then "below action value" 2.5 read as a contradiction)."""
    for digits in range(3, 17):
        text = f"{value:.{digits}g}"
        if float(text) not in thresholds or value in thresholds:
            return text
    return repr(value)


def _summary(result: ExposureResult) -> str:
    lines = [f"{t.name}: a_hv = {t.a_hv_m_s2:.3g} m/s^2 for {t.duration_h:g} h, "
             f"partial A(8) = {t.partial_a8_m_s2:.3g} m/s^2" for t in result.tasks]
    a8 = _figure(result.a8_m_s2, (result.action_value_m_s2, result.limit_value_m_s2))
    lines.append(f"A(8) = {a8} m/s^2 ({result.assessment}; action value "
                 f"{result.action_value_m_s2:g}, limit value {result.limit_value_m_s2:g} m/s^2)")
    return "\n".join(lines)


def _validation_message(error: ValidationError | CsvInputError) -> str:
    return "\n".join(f"  {'.'.join(str(p) for p in e['loc']) or 'request'}: {e['msg']}"
                     for e in error.errors())


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="havsim exposure",
                                     description="Daily hand-arm vibration exposure A(8), ISO 5349-1")
    parser.add_argument("request", type=Path,
                        help="ExposureRequest as JSON, or one task's time history as .csv/.tsv")
    parser.add_argument("-o", "--output", type=Path, help="write the result JSON here (default stdout)")
    parser.add_argument("--csv", type=Path, help="write the band tables as CSV here")
    task = parser.add_argument_group("task of a CSV time history")
    task.add_argument("--duration-h", type=float, help="daily exposure time of the task (required)")
    task.add_argument("--name", help="task name (default: the file name without suffix)")
    task.add_argument("--sampling-rate-hz", type=float,
                      help="sampling rate (default: from the file's time column)")
    task.add_argument("--sensor-euler-deg", type=float, nargs=3, metavar=("ALPHA", "BETA", "GAMMA"),
                      help="sensor orientation, Eq. (4), degrees")
    task.add_argument("--lowest-band-hz", type=float, help="lowest band of the table (<= 6.3)")
    task.add_argument("--highest-band-hz", type=float, help="highest band of the table (>= 1250)")
    task.add_argument("--column", action="append", default=[], metavar="ROLE=NAME",
                      help=f"header name of a column, ROLE one of {', '.join(ROLES)} (repeatable)")
    return parser


def _csv_task_arguments(args: argparse.Namespace) -> dict[str, object]:
    """Keyword arguments of ``csv_request`` from the options; ValueError on a bad --column."""
    columns = dict(c.split("=", 1) for c in args.column if "=" in c)
    if len(columns) != len(args.column):
        raise ValueError("--column takes ROLE=NAME, e.g. --column x=Ch1")
    if args.duration_h is None:
        raise ValueError("a CSV time history needs --duration-h (the task's daily exposure time)")
    task: dict[str, object] = {"name": args.name or args.request.stem, "duration_h": args.duration_h,
                               "sampling_rate_hz": args.sampling_rate_hz, "columns": columns}
    if args.sensor_euler_deg is not None:
        task["sensor_euler_deg"] = dict(zip(("alpha", "beta", "gamma"), args.sensor_euler_deg))
    task.update({k: getattr(args, k) for k in ("lowest_band_hz", "highest_band_hz")
                 if getattr(args, k) is not None})
    return task


def _read_request(args: argparse.Namespace) -> ExposureRequest:
    """The request from a JSON or CSV file; raises OSError, ValueError (bad options),
    ValidationError or CsvInputError."""
    data = args.request.read_bytes()
    if args.request.suffix.lower() in CSV_SUFFIXES:
        return csv_request(data, **_csv_task_arguments(args))
    given = [o for o in TASK_OPTIONS if getattr(args, o) not in (None, [])]
    if given:
        raise ValueError(f"--{given[0].replace('_', '-')} describes the task of a CSV time history; "
                         "a JSON request carries its tasks' parameters itself")
    return request_from_json(data)


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        request = _read_request(args)
    except OSError as exc:
        print(f"havsim exposure: cannot read {args.request}: {exc.strerror}", file=sys.stderr)
        return 2
    except (ValidationError, CsvInputError) as exc:
        print(f"havsim exposure: invalid request {args.request}:\n{_validation_message(exc)}",
              file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"havsim exposure: {exc}", file=sys.stderr)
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
