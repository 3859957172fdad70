"""Acceleration time histories from CSV files as vibration meters export them.

A file is optional ``#`` comment lines, one header line, then one row per sample. The header
names the columns; the delimiter is whichever of ``;``, tab and ``,`` the header holds most
of. With ``;`` or tab a ``,`` in the numbers is a decimal comma. Recognised names (case,
spaces, ``_``, ``-`` and ``.`` ignored; a unit may follow in brackets, ``x [m/s^2]``):

* axis a in x, y, z: ``a``, ``aa`` (``ax``), ``acc_a``, ``accel_a``, ``acceleration_a``,
  ``a_axis``, ``ah_a``, each optionally with the suffix ``_m_s2`` (``x_m_s2``); unit, if
  given, m/s^2 (``m/s^2``, ``m/s2``, ``m/s²``, ``m s^-2``): any other unit (``g``, ``mm/s^2``)
  is an error rather than a silently wrong number;
* time: ``t``, ``time``, ``timestamp``, optionally ``_s`` or ``_ms`` or a unit ``[s]``/``[ms]``.

``columns`` maps roles (``x``, ``y``, ``z``, ``time``) to exact header names for files whose
names are not recognised (``{"x": "Ch1", ...}``). Other columns are allowed; every cell must
be a finite number. With a time column the sampling rate is (N - 1) / (t_last - t_first), and
every step must lie within :data:`MAX_STEP_DEVIATION` of the median step, or the column must be
an even spacing written to a resolution finer than half a step (a 4 kHz record with times to
0.1 ms has steps of 0.2 and 0.3 ms).

Parsing (measured in docs/exposure.md): the header and the row structure are checked on the
bytes (one ``bytes.translate`` leaves only the delimiters and line ends, which must read
``,,\\n`` row after row), the numbers are read by simdjson as one JSON array straight into
float64 (correctly rounded, as ``float()``). Cells that are not JSON numbers but are numbers
(``+1.5``, ``.5``, spaces) go through ``numpy.loadtxt``; a cell that is no number at all is
located by a scan that names its line and column. Errors are :class:`CsvInputError`, whose
``errors()`` are shaped like pydantic's (``loc``, ``msg``, ``type``).
"""

from __future__ import annotations

import io
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from solver.exposure.models import ExposureRequest, Task

try:
    import simdjson
except ImportError:  # optional: without it every file is read by numpy.loadtxt
    simdjson = None

AXES = ("x", "y", "z")
ROLES = (*AXES, "time")
MAX_STEP_DEVIATION = 0.01
"""Largest relative deviation of one time step from the median step (1 %)."""
RATE_AGREEMENT = 0.01
"""A given sampling_rate_hz must agree with the time column's within 1 %."""
DELIMITERS = (";", "\t", ",")
ACCELERATION_UNITS = frozenset({"m/s^2", "m/s2", "m/s²", "ms^-2", "ms-2", "m·s^-2", "m*s^-2",
                                "m.s^-2", "m.s-2", "m/s/s"})
TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3}
_AXIS_FORMS = ("{a}", "a{a}", "acc{a}", "accel{a}", "acceleration{a}", "{a}axis", "ah{a}")
_NAMES: dict[str, tuple[str, str | None]] = {
    **{form.format(a=a) + suffix: (a, unit) for a in AXES for form in _AXIS_FORMS
       for suffix, unit in (("", None), ("ms2", "m/s^2"))},
    **{base + suffix: ("time", unit) for base in ("t", "time", "timestamp")
       for suffix, unit in (("", None), ("s", "s"), ("ms", "ms"))}}
"""Normalised header name -> (role, unit implied by a suffix)."""
_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


class CsvInputError(ValueError):
    """A CSV time history that cannot be read; ``errors()`` like pydantic's, ``loc`` starting
    with ``"csv"`` for the file (``("csv", 17, "y")``: line 17, column y) or with the name of
    the parameter given alongside (``("sampling_rate_hz",)``)."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        super().__init__("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors))
        self._errors = errors

    def errors(self) -> list[dict[str, Any]]:
        return list(self._errors)


def _error(loc: tuple[str | int, ...], msg: str, kind: str) -> CsvInputError:
    return CsvInputError([{"loc": loc, "msg": msg, "type": kind}])


@dataclass(frozen=True)
class CsvTimeHistory:
    """What a CSV file holds: samples (3, n) in sensor axes x, y, z, m/s^2; the sampling rate
    from the time column (None without one); the header names used; the file line of the
    first sample (1-based)."""

    samples_m_s2: NDArray[np.float64]
    sampling_rate_hz: float | None
    columns: dict[str, str]
    first_line: int


def read_time_history_csv(data: bytes | str, columns: Mapping[str, str] | None = None
                          ) -> CsvTimeHistory:
    """Read a CSV time history (module docstring); raises :class:`CsvInputError`."""
    raw = data.encode() if isinstance(data, str) else bytes(data)
    raw = raw.removeprefix(b"\xef\xbb\xbf")
    if b"\r" in raw:
        raw = raw.replace(b"\r", b"")
    header_line, header, start = _split_header(raw)
    delimiter = max(DELIMITERS, key=header.count)
    if header.count(delimiter) == 0:
        raise _error(("csv", "header"), f"the header {header.strip()!r} has one column; the x, "
                     "y and z columns must be separated by ',', ';' or a tab", "csv_header")
    names = [n.strip().strip('"').strip() for n in header.split(delimiter)]
    roles = _roles(names, columns or {})
    first_line = header_line + 1
    stop = len(raw)
    while stop > start and raw[stop - 1] == ord("\n"):  # trailing empty lines, without a copy
        stop -= 1
    values = _numbers(raw, start, stop, delimiter, first_line, names)
    if values.shape[0] < 2:
        raise _error(("csv", first_line), f"the file holds {values.shape[0]} sample(s); a time "
                     "history needs at least 2", "too_short")
    index = {role: names.index(name) for role, name in roles.items()}
    samples = np.ascontiguousarray(values[:, [index[a] for a in AXES]].T)
    rate = None
    if "time" in roles:
        scale = TIME_UNITS[_unit_of(roles["time"], "time")]
        rate = _rate_from_time(values[:, index["time"]] * scale, first_line, roles["time"])
    return CsvTimeHistory(samples, rate, roles, first_line)


def csv_task(data: bytes | str, *, name: str, duration_h: float | None,
             sampling_rate_hz: float | None = None,
             sensor_euler_deg: Mapping[str, float] | None = None,
             lowest_band_hz: float = 6.3, highest_band_hz: float = 1250.0,
             columns: Mapping[str, str] | None = None) -> Task:
    """One validated :class:`Task` from a CSV time history and the task's parameters.

    ``sampling_rate_hz`` is needed without a time column; with one it must agree within
    :data:`RATE_AGREEMENT` and is the one used. ``duration_h=None`` (a parameter the caller
    did not get) is reported as the model reports a missing number. Raises :class:`CsvInputError`; a model rule a
    sample column breaks (too few samples for the lowest band) is reported at that column
    (``("csv", "x")``), a parameter's at its name (``("duration_h",)``).
    """
    history = read_time_history_csv(data, columns)
    rate = _sampling_rate(history, sampling_rate_hz)
    samples = history.samples_m_s2
    payload = {"name": name, "duration_h": duration_h, "sensor_euler_deg": sensor_euler_deg,
               "time_history": {"lowest_band_hz": lowest_band_hz, "highest_band_hz": highest_band_hz,
                                "sampling_rate_hz": rate, "x_m_s2": samples[0],
                                "y_m_s2": samples[1], "z_m_s2": samples[2]}}
    try:
        return Task.model_validate(payload)
    except ValidationError as exc:
        raise CsvInputError([_relocated(e, history, sampling_rate_hz is None)
                             for e in exc.errors(include_url=False, include_input=False)]) from None


def csv_request(data: bytes | str, **task: Any) -> ExposureRequest:
    """A one-task :class:`ExposureRequest` from a CSV time history (arguments of :func:`csv_task`)."""
    return ExposureRequest(tasks=[csv_task(data, **task)])


def _split_header(raw: bytes) -> tuple[int, str, int]:
    """(1-based line number of the header, header text, offset of the line after it)."""
    start, line = 0, 1
    while True:
        end = raw.find(b"\n", start)
        text = raw[start:] if end < 0 else raw[start:end]
        if text.strip() and not text.lstrip().startswith(b"#"):
            break
        if end < 0:
            raise _error(("csv", "header"), "the file has no header line (names of the x, y, z "
                         "columns)", "csv_header")
        start, line = end + 1, line + 1
    try:
        header = text.decode("utf-8")
    except UnicodeDecodeError:
        raise _error(("csv", "header"), "the header is not UTF-8 text", "csv_header") from None
    return line, header, len(raw) if end < 0 else end + 1


def _split_unit(name: str) -> tuple[str, str | None]:
    match = _UNIT.match(name)
    return (match.group(1), match.group(2).replace(" ", "").lower()) if match else (name, None)


def _key(name: str) -> str:
    return re.sub(r"[\s_\-.]", "", _split_unit(name)[0].lower())


def _unit_of(name: str, role: str) -> str:
    """Unit of a column: in brackets, implied by a suffix, or the default (m/s^2, s)."""
    bracket = _split_unit(name)[1]
    suffix = _NAMES.get(_key(name), (role, None))[1]
    return bracket or suffix or ("s" if role == "time" else "m/s^2")


def _roles(names: list[str], explicit: Mapping[str, str]) -> dict[str, str]:
    """Role -> header name, from ``explicit`` or the recognised names; units checked."""
    unknown = sorted(set(explicit) - set(ROLES))
    if unknown:
        raise _error((f"{unknown[0]}_column",), f"unknown role {unknown[0]!r}; roles are "
                     f"{', '.join(ROLES)}", "csv_column")
    roles: dict[str, str] = {}
    for role, name in explicit.items():
        if name not in names:
            raise _error((f"{role}_column",), f"no column named {name!r} in the header "
                         f"({', '.join(map(repr, names))})", "missing_column")
        roles[role] = name
    for name in names:
        role = _NAMES.get(_key(name), (None, None))[0]
        if role is None or role in explicit or name in roles.values():
            continue
        if role in roles:
            what = "the time" if role == "time" else f"the {role} axis"
            raise _error(("csv", "header"), f"columns {roles[role]!r} and {name!r} both name {what}",
                         "duplicate_column")
        roles[role] = name
    for axis in AXES:
        if axis not in roles:
            raise _error(("csv", "header"), f"no column for the {axis} axis among "
                         f"{', '.join(map(repr, names))}: name it {axis}, a{axis}, acc_{axis}, "
                         f"'{axis} [m/s^2]' or {axis}_m_s2, or give {axis}_column", "missing_column")
    for role, name in roles.items():
        unit = _unit_of(name, role)
        allowed = TIME_UNITS if role == "time" else ACCELERATION_UNITS
        if unit not in allowed:
            raise _error(("csv", name), f"column {name!r} is in {unit}; "
                         + ("time must be in s or ms" if role == "time" else
                            "acceleration must be in m/s^2 (convert it before uploading)"),
                         "csv_unit")
    return roles


def _numbers(raw: bytes, start: int, stop: int, delimiter: str, first_line: int,
             names: list[str]) -> NDArray[np.float64]:
    """Cells of ``raw[start:stop]`` as (n_rows, n_columns) float64; raises at the first bad
    row or cell.

    With ``;`` or tab as delimiter a ``,`` is a decimal comma. Two passes over the whole file
    (no slice copies of it): one ``translate`` keeps only the delimiters and line ends (the row
    structure, which must read ``,,\\n`` row after row), a second makes delimiters and line
    ends ``,`` and decimal commas ``.``: one JSON array body for :func:`_fast_numbers`.
    """
    n_columns = len(names)
    if start >= stop:
        return np.empty((0, n_columns))
    sep = delimiter.encode()
    others = bytes(b for b in range(256) if b not in sep + b"\n")
    separators = raw.translate(None, others)
    separators = separators[len(raw[:start].translate(None, others)):len(separators) - (len(raw) - stop)]
    rows = separators.count(b"\n") + 1
    if separators != (sep * (n_columns - 1) + b"\n") * (rows - 1) + sep * (n_columns - 1):
        _raise_ragged(separators, sep, n_columns, first_line)
    decimal = b"." if sep == b"," else b","
    values = _fast_numbers(raw.translate(bytes.maketrans(sep + b"\n" + decimal, b",,.")), start, stop)
    if values is None or values.size != rows * n_columns:
        body = raw[start:stop].translate(bytes.maketrans(sep + decimal, b",."))
        values = _loadtxt_numbers(body, first_line, names)
    values = values.reshape(rows, n_columns)
    finite = np.isfinite(values)
    if not finite.all():
        row, column = np.argwhere(~finite)[0]
        raise _error(("csv", first_line + int(row), names[column]),
                     f"line {first_line + row}, column {names[column]!r}: {values[row, column]} "
                     "is not a finite number", "finite_number")
    return values


def _raise_ragged(separators: bytes, sep: bytes, n_columns: int, first_line: int) -> None:
    s = np.frombuffer(separators, dtype=np.uint8)
    ends = np.flatnonzero(s == ord("\n"))
    starts = np.concatenate([[0], ends + 1])
    fields = np.concatenate([ends, [s.size]]) - starts + 1
    row = int(np.flatnonzero(fields != n_columns)[0])
    raise _error(("csv", first_line + row), f"line {first_line + row} has {fields[row]} fields "
                 f"separated by {sep.decode()!r}, the header {n_columns}", "csv_row_length")


def _fast_numbers(flat: bytes, start: int, stop: int) -> NDArray[np.float64] | None:
    """Cells ``flat[start:stop]`` (all separated by ``,``) as a float64 array if simdjson reads
    them as one JSON array of numbers, else None. A ``[`` would let a cell hold a nested list,
    which ``as_buffer`` flattens: such a body takes the exact path."""
    if simdjson is None or flat.find(b"[", start, stop) >= 0:
        return None
    document = bytearray(stop - start + 2)
    document[0], document[1:-1], document[-1] = ord("["), memoryview(flat)[start:stop], ord("]")
    try:
        return np.frombuffer(simdjson.Parser().parse(document).as_buffer(of_type="d"),
                             dtype=np.float64)
    except (ValueError, TypeError):
        return None


def _loadtxt_numbers(body: bytes, first_line: int, names: list[str]) -> NDArray[np.float64]:
    """Cells of a ``,``-delimited body by numpy.loadtxt (any number Python reads, spaces and
    quotes allowed), or an error at the first cell that is no number."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = first_line + body.count(b"\n", 0, exc.start)
        raise _error(("csv", line), f"line {line} is not UTF-8 text", "csv_cell") from None
    try:
        return np.loadtxt(io.StringIO(text), delimiter=",", dtype=float, ndmin=2, comments=None,
                          quotechar='"').ravel()
    except ValueError:
        _raise_bad_cell(text, first_line, names)
        raise _error(("csv",), "the cells cannot be read as numbers", "csv_cell") from None


def _raise_bad_cell(text: str, first_line: int, names: list[str]) -> None:
    """Raise at the first cell that is not a number (only run once numpy.loadtxt failed)."""
    for row, line in enumerate(text.split("\n")):
        for name, cell in zip(names, line.split(",")):
            try:
                float(cell.strip().strip('"'))
            except ValueError:
                raise _error(("csv", first_line + row, name),
                             f"line {first_line + row}, column {name!r}: {cell.strip()!r} is not "
                             "a number", "csv_cell") from None


def _rate_from_time(t: NDArray[np.float64], first_line: int, name: str) -> float:
    """fs = (N - 1) / (t_last - t_first). Every step must lie within MAX_STEP_DEVIATION of the
    median step (the median, so that one late sample is reported where it is, not as a shift
    of the mean that makes the first step look wrong), or the column be a rounded even spacing
    (``_rounded_even_spacing``)."""
    step = np.diff(t)
    typical = float(np.median(step))
    uneven = np.abs(step - typical) > MAX_STEP_DEVIATION * abs(typical)
    if not typical > 0.0 or (uneven.any() and not _rounded_even_spacing(t)):
        row = int(np.argmax(uneven)) if uneven.any() else 0
        raise _error(("csv", first_line + row + 1, name),
                     f"column {name!r}: the step from line {first_line + row} to "
                     f"{first_line + row + 1} is {step[row]:.6g} s, the typical (median) step "
                     f"{typical:.6g} s; samples must be evenly spaced in increasing time (within "
                     f"{100 * MAX_STEP_DEVIATION:g} %)", "csv_time_step")
    return float((t.size - 1) / (t[-1] - t[0]))


def _rounded_even_spacing(t: NDArray[np.float64]) -> bool:
    """Whether the times are t_first + k (t_last - t_first) / (N - 1) written to 10^-d s, a
    resolution finer than half a step: each then lies within 10^-d of that spacing (half of it
    from the rounding of its own, half from the two ends'). A missing or doubled sample moves
    the later times by a step, more than that."""
    spacing = (t[-1] - t[0]) / (t.size - 1)
    resolution = next((10.0 ** -d for d in range(10) if np.allclose(np.round(t, d), t, rtol=0.0,
                                                                       atol=1e-6 * 10.0 ** -d)), 0.0)
    off = np.abs(t - (t[0] + spacing * np.arange(t.size)))
    return 0.0 < resolution < spacing / 2 and bool(np.all(off <= resolution * (1.0 + 1e-6)))


def _sampling_rate(history: CsvTimeHistory, given: float | None) -> float:
    derived = history.sampling_rate_hz
    if given is None and derived is None:
        raise _error(("sampling_rate_hz",), "give sampling_rate_hz, or a time column in the file "
                     "from which it follows", "missing")
    if given is not None and derived is not None and abs(given / derived - 1.0) > RATE_AGREEMENT:
        raise _error(("sampling_rate_hz",), f"sampling_rate_hz = {given:g} Hz disagrees with "
                     f"the time column {history.columns['time']!r} ({derived:.6g} Hz)",
                     "rate_mismatch")
    return float(given if given is not None else derived)


def _relocated(error: dict[str, Any], history: CsvTimeHistory, rate_from_file: bool
               ) -> dict[str, Any]:
    """A Task validation error placed where the user gave the value: a sample column of the
    file, the time column (derived rate), or the parameter's name."""
    loc = tuple(error["loc"])
    if loc[:1] == ("time_history",) and len(loc) > 1:
        field = loc[1]
        if field in ("x_m_s2", "y_m_s2", "z_m_s2"):
            loc = ("csv", history.columns[field[0]], *loc[2:])
        elif field == "sampling_rate_hz" and rate_from_file:
            loc = ("csv", history.columns["time"])
        else:
            loc = loc[1:]
    return {**error, "loc": loc}
