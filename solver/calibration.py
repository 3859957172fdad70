"""Calibration as a tool (MODEL.md 5): fit chosen parameters, within bounds, to reference data,
with the FE model itself as the forward model.

A configuration (JSON, ``CalibrationConfig``) names a base parameter set, the variables to fit,
the mesh resolution and the targets: per-finger peak contact pressure against grip force
(Table 4 style), the principal arm resonance at a grip force, and measured transmissibility
spectra per output point and axis (CSV files beside the configuration,
``CalibrationConfig.from_file``). Each variable is a factor on
one or more base parameters (``arm_tissue_c10_kpa`` and ``arm_tissue_c01_kpa`` together keep
their ratio), bounded in a physically reasonable range the configuration states and justifies.

The fit is bounded nonlinear least squares (``scipy.optimize.least_squares``, dogbox: unlike
trust-region reflective it moves off a bound it starts on) on relative residuals ``(model - data) / data``
for pressures and resonances, and ``ln(model / data)`` at each frequency of a spectrum, scaled by
``sqrt(weight / n)`` so that a spectrum of n frequencies weighs as one target (its rms log error);
each factor is optimised as
``log(factor)`` mapped onto [0, 1] between its bounds, so finite-difference steps are relative
and comparable across variables. A forward evaluation that fails (a grip that does not
converge) is recorded in the report and costs the optimiser a residual of ``FAILED_RESIDUAL``
per target, steering it away; it is never reported as a fit.

The result is a fit report (data, start, result, residuals, evaluations, time; JSON and
Markdown) and a named, versioned parameter set file that the solver loads by name.

    havsim calibrate CONFIG.json [--out-dir solver/parameter_sets] [--report-dir docs/calibration] [--overwrite]

Every forward request the fit can make is validated with the configuration, before the fit
(``CalibrationConfig``), and the output folders are checked writable and free of the files the
fit would write (``--overwrite`` replaces them), so a fit neither dies on its request nor is
lost to its outputs. Exit status: 2 for a problem found before the fit, 3 for one after it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from scipy.optimize import least_squares

from solver import excitation, parameters, pipeline
from solver.errors import SolverError
from solver.request import MAX_FREQUENCIES, OUTPUT_POINTS, FiniteFloat, SimulationRequest, harmonic_frequencies
from solver.result import FINGERS, SimulationResult

ARM_POINTS = ("shoulder", "upper_arm", "forearm", "wrist")
REPORT_DIR = Path(__file__).resolve().parent.parent / "docs" / "calibration"
FAILED_RESIDUAL = 10.0
"""Relative residual charged per target when a forward evaluation fails."""
DIFF_STEP = 0.02
"""Finite-difference step of the Jacobian, as a fraction of each variable's log range."""


Resolution = Literal["coarse", "default", "fine"]
"""The mesh resolutions ``solver.mesh.RESOLUTIONS`` knows (a test checks they agree)."""


class _Strict(BaseModel):
    """Unknown fields, NaN and infinity refused (an infinite bound made the first Jacobian step inf)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Variable(_Strict):
    """A factor on base parameters, fitted within ``bounds`` (the base values are factor 1)."""

    parameters: list[str] = Field(min_length=1)
    bounds: tuple[float, float] = Field(description="lower and upper factor, 0 < lower <= 1 <= upper")
    rationale: str = Field(min_length=1, description="why these bounds are physically reasonable")
    start: float = Field(1.0, description="factor the fit starts from (within the bounds; "
                                          "a local optimiser ends near where it starts)")

    @model_validator(mode="after")
    def _bounds(self) -> "Variable":
        lo, hi = self.bounds
        if not 0 < lo <= 1 <= hi or lo == hi:
            raise ValueError(f"bounds {list(self.bounds)} must satisfy 0 < lower <= 1 <= upper, lower < upper")
        if not lo <= self.start <= hi:
            raise ValueError(f"start {self.start} must lie within the bounds {list(self.bounds)}")
        return self


class BaseOverride(_Strict):
    """A base-set parameter replaced before the fit (the set's units), and why: e.g. a non-zero
    C20 for a variable to scale, which a factor on the base set's 0 could not."""

    value: float
    rationale: str = Field(min_length=1)


class PressureTarget(_Strict):
    """Measured peak contact pressure per finger at one grip force, kPa (Table 4)."""

    grip_force_n: float = Field(gt=0)
    peak_pressure_kpa: dict[str, float] = Field(min_length=1)

    @model_validator(mode="after")
    def _fingers(self) -> "PressureTarget":
        unknown = sorted(set(self.peak_pressure_kpa) - set(FINGERS))
        if unknown:
            raise ValueError(f"unknown finger(s) {unknown}; known: {list(FINGERS)}")
        if min(self.peak_pressure_kpa.values()) <= 0:
            raise ValueError("peak pressures must be positive")
        return self


class ResonanceTarget(_Strict):
    """Principal resonance (peak of the rss transmissibility in ``band_hz``) at each point."""

    grip_force_n: float = Field(gt=0)
    frequency_hz: float = Field(gt=0)
    points: list[str] = Field(default_factory=lambda: list(ARM_POINTS), min_length=1)
    band_hz: tuple[float, float] = (3.0, 60.0)
    frequency_step_hz: float = Field(0.5, gt=0, le=5)
    weight: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _points(self) -> "ResonanceTarget":
        unknown = sorted(set(self.points) - set(OUTPUT_POINTS))
        if unknown:
            raise ValueError(f"unknown output point(s) {unknown}")
        if not 0 < self.band_hz[0] < self.frequency_hz < self.band_hz[1] <= 500:
            raise ValueError("band_hz must bracket frequency_hz within (0, 500] Hz")
        n = len(self.frequencies_hz())
        if n > MAX_FREQUENCIES:
            raise ValueError(f"band_hz {list(self.band_hz)} at frequency_step_hz {self.frequency_step_hz:g} is {n} "
                             f"frequencies, over the {MAX_FREQUENCIES} a request may ask for: "
                             "narrow the band or take a larger step")
        return self

    def frequencies_hz(self) -> list[float]:
        lo, hi = self.band_hz
        return np.arange(max(1.0, lo - self.frequency_step_hz), hi + 1.5 * self.frequency_step_hz,
                         self.frequency_step_hz).round(6).tolist()


class SpectrumTarget(_Strict):
    """A measured transmissibility spectrum at one output point: the same-axis magnitude
    |A_i| / |A_h| of Eq. (3) along ``axis``, or the rss of MODEL.md 4.2, at each frequency.
    ``source`` says where the data come from; in a configuration file the data are a ``csv``
    file instead (``read_spectrum_csv``), which ``CalibrationConfig.from_file`` reads."""

    grip_force_n: float = Field(gt=0)
    point: str
    axis: Literal["x", "y", "z", "rss"] = "rss"
    frequencies_hz: list[FiniteFloat] = Field(min_length=2, max_length=MAX_FREQUENCIES)
    transmissibility: list[FiniteFloat] = Field(min_length=2, max_length=MAX_FREQUENCIES)
    source: str = Field(min_length=1)
    weight: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _data(self) -> "SpectrumTarget":
        if self.point not in OUTPUT_POINTS:
            raise ValueError(f"unknown output point {self.point!r}; known: {list(OUTPUT_POINTS)}")
        f = harmonic_frequencies(self.frequencies_hz)
        if len(self.transmissibility) != len(f):
            raise ValueError(f"{len(self.transmissibility)} transmissibility values for {len(f)} frequencies")
        if min(self.transmissibility) <= 0:
            raise ValueError("transmissibility values must be positive")
        return self

    def grid_hz(self) -> list[float]:
        """The frequencies as the harmonic request asks for them (rounded like the resonance grids)."""
        return np.round(self.frequencies_hz, 6).tolist()


SPECTRUM_COLUMNS = ("frequency_hz", "transmissibility")


def read_spectrum_csv(path: Path) -> tuple[list[float], list[float]]:
    """Frequencies and transmissibility from a CSV file: ``#`` comment lines, a header naming
    ``frequency_hz`` and ``transmissibility`` (other columns are ignored), one row per
    frequency. ValueError naming the file and line for anything else."""
    with open(path, newline="") as fh:
        rows = [(n, row) for n, row in enumerate(csv.reader(fh), start=1)
                if row and not row[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: no header line")
    (_, header), data = rows[0], rows[1:]
    names = [h.strip() for h in header]
    missing = [c for c in SPECTRUM_COLUMNS if c not in names]
    if missing:
        raise ValueError(f"{path}: the header {names} lacks {missing}")
    cols = [names.index(c) for c in SPECTRUM_COLUMNS]
    values: list[list[float]] = [[], []]
    for n, row in data:
        try:
            for out, c in zip(values, cols):
                out.append(float(row[c]))
        except (IndexError, ValueError):
            raise ValueError(f"{path}, line {n}: {row} is not two numbers in the columns "
                             f"{list(SPECTRUM_COLUMNS)}") from None
    return values[0], values[1]


def _read_csv_into(target: dict, folder: Path, where: str) -> None:
    """Replace a spectrum target's ``csv`` (a path relative to ``folder``) by its data, with the
    path as its ``source`` unless one is given; ValueError starting with ``where`` otherwise."""
    name = target.pop("csv")
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}: give the CSV file's path as a string, not {_json_kind(name)}")
    try:
        target["frequencies_hz"], target["transmissibility"] = read_spectrum_csv(folder / name)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    target.setdefault("source", name)


def _json_kind(value: object) -> str:
    """What a JSON value is, for a message: 'an array [1, 2]', 'the number 5'."""
    kinds = {list: "an array", dict: "an object", str: "the string", bool: "", int: "the number",
             float: "the number", type(None): ""}
    return f"{kinds.get(type(value), type(value).__name__)} {json.dumps(value)[:40]}".strip()


class CalibrationConfig(_Strict):
    name: str = Field(pattern=r"^[a-z0-9_]+$")
    version: str = Field("1", min_length=1)
    description: str = ""
    base_set: str = "wang2022"
    base_overrides: dict[str, BaseOverride] = Field(default_factory=dict)
    resolution: Resolution = "coarse"
    variables: dict[str, Variable] = Field(min_length=1)
    pressure_targets: list[PressureTarget] = Field(default_factory=list)
    resonance_targets: list[ResonanceTarget] = Field(default_factory=list)
    spectrum_targets: list[SpectrumTarget] = Field(default_factory=list)
    max_evaluations: int = Field(40, ge=1, le=1000)

    @classmethod
    def from_file(cls, path: Path) -> "CalibrationConfig":
        """A configuration from its JSON file, each spectrum target's ``csv`` (a path relative
        to the file's folder) read into its data, with the path as its ``source`` unless one is
        given. ValueError (pydantic's ValidationError included) naming what is wrong, also for
        a file that is not a JSON object or a ``csv`` that is not a path."""
        body = json.loads(Path(path).read_text())
        if not isinstance(body, dict):
            raise ValueError(f"the configuration must be a JSON object {{...}}, not {_json_kind(body)}")
        targets = body.get("spectrum_targets")
        for i, target in enumerate(targets if isinstance(targets, list) else []):
            if isinstance(target, dict) and "csv" in target:
                _read_csv_into(target, Path(path).parent, f"spectrum_targets.{i}.csv")
        return cls.model_validate(body)

    @model_validator(mode="after")
    def _check(self) -> "CalibrationConfig":
        if self.base_set not in parameters.available_sets():
            raise ValueError(f"base_set: unknown parameter set {self.base_set!r}; "
                             f"available: {parameters.available_sets()}")
        try:
            known = self.base_values()
        except KeyError as exc:
            raise ValueError(f"base_overrides: {exc.args[0]}") from None
        for name, var in self.variables.items():
            unknown = sorted(set(var.parameters) - set(known))
            if unknown:
                raise ValueError(f"variables.{name}: unknown parameter(s) {unknown}")
            zero = sorted(p for p in var.parameters if known[p] == 0)
            if zero:
                raise ValueError(f"variables.{name}: {zero} is 0 in {self.base_set}, and a factor cannot move it "
                                 "(give it a value in base_overrides)")
        fitted = [p for v in self.variables.values() for p in v.parameters]
        if len(fitted) != len(set(fitted)):
            raise ValueError("a parameter appears in more than one variable")
        if not (self.pressure_targets or self.resonance_targets or self.spectrum_targets):
            raise ValueError("give pressure_targets, resonance_targets and/or spectrum_targets")
        self._check_requests()
        return self

    def _check_requests(self) -> None:
        """Every forward request the fit can make validates, so that no evaluation dies on its
        request: at each grip force with every variable at its start, then with each variable in
        turn at its lower and upper bound (the others at their start). A parameter's limits are
        an interval of its own and no parameter is in two variables, so these probes cover every
        factor within the bounds. ValueError naming the configuration field otherwise."""
        starts = {name: var.start for name, var in self.variables.items()}
        probes: list[tuple[dict[str, float], str]] = [(starts, "start")]
        for name, var in self.variables.items():
            probes += [({**starts, name: var.bounds[0]}, "lower"), ({**starts, name: var.bounds[1]}, "upper")]
        for force in self.grip_forces():
            for factors, role in probes:
                try:
                    forward_request(self, force, self.overrides(factors))
                except ValidationError as exc:
                    raise ValueError(self._request_error(exc, force, factors, role)) from None

    def _request_error(self, exc: ValidationError, force: float, factors: dict[str, float], role: str) -> str:
        """A forward request's first error, named by the configuration field that caused it."""
        err = exc.errors()[0]
        loc, msg = tuple(str(p) for p in err["loc"]), err["msg"]
        if loc[:2] == ("materials", "overrides") and len(loc) > 2:
            p, value = loc[2], self.overrides(factors).get(loc[2], float("nan"))
            owner = [n for n, v in self.variables.items() if p in v.parameters]
            if not owner:
                return f"base_overrides.{p}: {value:g} is refused by a forward request: {msg}"
            name = owner[0]
            field_ = f"variables.{name}.start" if role == "start" else f"variables.{name}.bounds ({role} bound)"
            return f"{field_}: factor {factors[name]:g} gives {p} = {value:g}, which a forward request refuses: {msg}"
        if loc[:1] == ("grip_force_n",):
            return f"{self._fields_at(force, 'grip_force_n')}: {force:g} N is refused by a forward request: {msg}"
        if loc[:1] == ("harmonic",):
            return (f"{self._fields_at(force, harmonic=True)}: their harmonic step at {force:g} N is refused "
                    f"by a forward request: {'.'.join(loc)}: {msg}")
        return f"the forward request at {force:g} N is refused: {'.'.join(loc) or 'request'}: {msg}"

    def _fields_at(self, force: float, attr: str = "", harmonic: bool = False) -> str:
        """The targets (``kind.i`` or ``kind.i.attr``) at ``force``; only harmonic ones if asked."""
        kinds = {"resonance_targets": self.resonance_targets, "spectrum_targets": self.spectrum_targets}
        if not harmonic:
            kinds = {"pressure_targets": self.pressure_targets, **kinds}
        return ", ".join(f"{kind}.{i}" + (f".{attr}" if attr else "")
                         for kind, ts in kinds.items() for i, t in enumerate(ts) if t.grip_force_n == force)

    def grip_forces(self) -> list[float]:
        """The distinct grip forces of the targets: one grip each per forward evaluation."""
        targets = [*self.pressure_targets, *self.resonance_targets, *self.spectrum_targets]
        return sorted({t.grip_force_n for t in targets})

    def base_values(self) -> dict[str, float]:
        """The base set's parameters with ``base_overrides`` applied (the factors' 1)."""
        return parameters.resolve(self.base_set, {p: o.value for p, o in self.base_overrides.items()}).model_dump()

    def overrides(self, factors: dict[str, float]) -> dict[str, float]:
        """Parameter values that differ from the base set for the given factor of each variable."""
        base = self.base_values()
        fitted = {p: base[p] * factors[name] for name, var in self.variables.items() for p in var.parameters}
        return {**{p: o.value for p, o in self.base_overrides.items()}, **fitted}


@dataclass
class Predictions:
    """What the forward model says for the targets: ``pressure_kpa[i][finger]`` per pressure
    target, ``resonance_hz[i][point]`` per resonance target, ``transmissibility[i]`` (at the
    target's frequencies) per spectrum target."""

    pressure_kpa: list[dict[str, float]]
    resonance_hz: list[dict[str, float]]
    transmissibility: list[list[float]] = field(default_factory=list)


class ForwardModel(Protocol):
    def __call__(self, overrides: dict[str, float]) -> Predictions: ...


@dataclass
class FEForwardModel:
    """The FE model (``solver.pipeline.run``) at the configuration's resolution: one grip per
    distinct grip force, with the harmonic step where a resonance or spectrum target needs it
    (at the union of their frequencies and points)."""

    config: CalibrationConfig

    def request(self, force: float, overrides: dict[str, float]) -> SimulationRequest:
        return forward_request(self.config, force, overrides)

    def __call__(self, overrides: dict[str, float]) -> Predictions:
        results = {f: pipeline.run(self.request(f, overrides)).result for f in self.config.grip_forces()}
        return predictions_of(self.config, results)


def forward_request(config: CalibrationConfig, force: float, overrides: dict[str, float]) -> SimulationRequest:
    """The request of the FE forward model's grip at ``force`` (ValidationError if refused):
    the harmonic step where a resonance or spectrum target at that force needs it."""
    resonance = [t for t in config.resonance_targets if t.grip_force_n == force]
    spectra = [t for t in config.spectrum_targets if t.grip_force_n == force]
    body: dict = {"grip_force_n": force, "mesh": {"resolution": config.resolution},
                  "materials": {"parameter_set": config.base_set, "overrides": overrides},
                  "analyses": ["grip", "harmonic"] if resonance or spectra else ["grip"]}
    if resonance or spectra:
        points = sorted({p for t in resonance for p in t.points} | {t.point for t in spectra})
        freqs = sorted({f for t in resonance for f in t.frequencies_hz()} | {f for t in spectra for f in t.grid_hz()})
        body["harmonic"] = {"frequencies_hz": freqs, "output_points": points}
    return SimulationRequest.model_validate(body)


def predictions_of(config: CalibrationConfig, results: dict[float, SimulationResult]) -> Predictions:
    """Read the targets' quantities off simulation results keyed by grip force."""
    pressures = [{f: results[t.grip_force_n].grip.fingers[f].max_pressure_kpa for f in t.peak_pressure_kpa}
                 for t in config.pressure_targets]
    resonances = []
    for t in config.resonance_targets:
        h = results[t.grip_force_n].harmonic
        resonances.append({p: excitation.principal_resonance_hz(h.frequencies_hz, h.points[p].transmissibility.rss,
                                                                t.band_hz) for p in t.points})
    spectra = []
    for t in config.spectrum_targets:
        h = results[t.grip_force_n].harmonic
        at = np.searchsorted(np.round(h.frequencies_hz, 6), t.grid_hz())
        spectra.append(np.asarray(getattr(h.points[t.point].transmissibility, t.axis))[at].tolist())
    return Predictions(pressures, resonances, spectra)


class CalibrationFailed(RuntimeError):
    """No forward evaluation of the fit succeeded: there is no result to report."""


class _BudgetSpent(Exception):
    """The configuration's ``max_evaluations`` forward evaluations are spent."""


@dataclass
class Calibration:
    """Residuals of one configuration and the bounded least-squares fit of its variables."""

    config: CalibrationConfig
    forward: ForwardModel
    log: Callable[[str], None] = print
    evaluations: list[dict] = field(default_factory=list)
    _memo: dict[bytes, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def names(self) -> list[str]:
        return list(self.config.variables)

    def factors(self, x01: np.ndarray) -> dict[str, float]:
        """[0, 1] per variable -> factor, log-uniform between the bounds (clipped to them, so
        that rounding never steps past a bound the configuration's validation probed)."""
        out = {}
        for name, x in zip(self.names, np.asarray(x01, dtype=float)):
            lo, hi = self.config.variables[name].bounds
            out[name] = float(np.clip(lo * (hi / lo) ** np.clip(x, 0.0, 1.0), lo, hi))
        return out

    def start(self) -> np.ndarray:
        """Each variable's ``start`` factor (1, the base set, unless given) in [0, 1] coordinates."""
        return np.array([np.log(v.start / v.bounds[0]) / np.log(v.bounds[1] / v.bounds[0])
                         for v in self.config.variables.values()])

    def residual_vector(self, pred: Predictions) -> np.ndarray:
        """Relative residuals: pressures per target and finger, resonances per target and point,
        then each spectrum's log ratios, scaled by sqrt(weight / n) (module docstring)."""
        r = [(pred.pressure_kpa[i][f] - v) / v
             for i, t in enumerate(self.config.pressure_targets) for f, v in t.peak_pressure_kpa.items()]
        r += [t.weight * (pred.resonance_hz[i][p] - t.frequency_hz) / t.frequency_hz
              for i, t in enumerate(self.config.resonance_targets) for p in t.points]
        for i, t in enumerate(self.config.spectrum_targets):
            log_ratio = np.log(np.asarray(pred.transmissibility[i]) / np.asarray(t.transmissibility))
            r += (np.sqrt(t.weight / log_ratio.size) * log_ratio).tolist()
        return np.asarray(r)

    def n_residuals(self) -> int:
        return (sum(len(t.peak_pressure_kpa) for t in self.config.pressure_targets)
                + sum(len(t.points) for t in self.config.resonance_targets)
                + sum(len(t.frequencies_hz) for t in self.config.spectrum_targets))

    def rms_error(self, r: np.ndarray) -> float:
        """Root mean square of the residuals per target value: a pressure cell, a resonance at
        one point, or a whole spectrum (whose scaled residuals sum to its weighted mean square)."""
        c = self.config
        terms = (sum(len(t.peak_pressure_kpa) for t in c.pressure_targets)
                 + sum(len(t.points) for t in c.resonance_targets) + len(c.spectrum_targets))
        return float(np.sqrt(np.sum(np.square(r)) / terms))

    def residuals(self, x01: np.ndarray) -> np.ndarray:
        factors = self.factors(x01)
        t0 = time.perf_counter()
        record: dict = {"factors": factors}
        try:
            pred = self.forward(self.config.overrides(factors))
            r = self.residual_vector(pred)
            record.update(predictions={"pressure_kpa": pred.pressure_kpa, "resonance_hz": pred.resonance_hz,
                                       "transmissibility": pred.transmissibility},
                          residuals=r.tolist(), rms_relative_error=self.rms_error(r))
        except SolverError as exc:
            r = np.full(self.n_residuals(), FAILED_RESIDUAL)
            record.update(failed=f"{type(exc).__name__} at stage {exc.stage}: {exc.message}")
        except ValidationError as exc:
            r = np.full(self.n_residuals(), FAILED_RESIDUAL)
            record.update(failed=self._refused(exc, factors))
        record["elapsed_s"] = round(time.perf_counter() - t0, 2)
        self.evaluations.append(record)
        status = record.get("failed") or f"rms relative error {record['rms_relative_error']:.4f}"
        self.log(f"calibrate: evaluation {len(self.evaluations)}: {status} at "
                 + ", ".join(f"{k}={v:.4g}" for k, v in factors.items()))
        return r

    def _refused(self, exc: ValidationError, factors: dict[str, float]) -> str:
        """A forward request refused (the configuration's validation should make this
        unreachable): failed like a grip that does not converge, naming the parameter values."""
        values = {p: v for p, v in self.config.overrides(factors).items()
                  if any(p in var.parameters for var in self.config.variables.values())}
        errors = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors())
        return ("ValidationError: the forward request was refused at "
                + ", ".join(f"{p} = {v:.6g}" for p, v in values.items()) + f": {errors}")

    def jacobian(self, x01: np.ndarray) -> np.ndarray:
        """Forward differences with an absolute step ``DIFF_STEP`` in [0, 1] coordinates, taken
        inwards at an upper bound. (scipy's relative steps vanish at a variable whose start lies
        on its lower bound, x = 0.) The residual at ``x01`` itself is the optimiser's last call."""
        r0 = self._cached(x01)
        jac = np.empty((r0.size, x01.size))
        for j in range(x01.size):
            h = DIFF_STEP if x01[j] + DIFF_STEP <= 1.0 else -DIFF_STEP
            x = x01.copy()
            x[j] += h
            jac[:, j] = (self._cached(x) - r0) / h
        return jac

    def _cached(self, x01: np.ndarray) -> np.ndarray:
        key = np.asarray(x01, dtype=float).tobytes()
        if key not in self._memo:
            if len(self.evaluations) >= self.config.max_evaluations:
                raise _BudgetSpent
            self._memo[key] = self.residuals(x01)
        return self._memo[key]

    def run(self) -> dict:
        """Fit, and return the report (a JSON-ready dict)."""
        t0 = time.perf_counter()
        try:
            fit = least_squares(self._cached, self.start(), jac=self.jacobian, bounds=(0.0, 1.0), method="dogbox")
            status, message = int(fit.status), str(fit.message)
        except _BudgetSpent:
            status, message = 0, f"stopped after max_evaluations = {self.config.max_evaluations} forward evaluations"
        done = [e for e in self.evaluations if "failed" not in e]
        if not done:
            raise CalibrationFailed("calibration: every forward evaluation failed; see the log")
        best = min(done, key=lambda e: e["rms_relative_error"])
        start = self.evaluations[0]
        return {"config": self.config.model_dump(mode="json"),
                "start": {"factors": start["factors"], "rms_relative_error": start.get("rms_relative_error"),
                          "predictions": start.get("predictions")},
                "result": {"factors": best["factors"], "parameters": self.config.overrides(best["factors"]),
                           "rms_relative_error": best["rms_relative_error"],
                           "predictions": best["predictions"], "residuals": best["residuals"]},
                "optimizer": {"method": "scipy.optimize.least_squares (dogbox)", "status": status,
                              "message": message, "evaluations": len(self.evaluations)},
                "evaluations": self.evaluations, "elapsed_s": round(time.perf_counter() - t0, 1)}


def parameter_set_from_report(report: dict) -> parameters.ParameterSet:
    """The fitted parameter set, with a source line per fitted parameter."""
    cfg = CalibrationConfig.model_validate(report["config"])
    base = parameters.load_set(cfg.base_set)
    fitted = report["result"]["parameters"]
    merged = parameters.Parameters.model_validate({**base.parameters.model_dump(), **fitted})
    sources = dict(base.sources)
    for p, o in cfg.base_overrides.items():
        sources[p] = f"havsim calibrate {cfg.name} v{cfg.version}: {o.value:g} in place of {cfg.base_set}'s: {o.rationale}"
    for name, var in cfg.variables.items():
        factor = report["result"]["factors"][name]
        for p in var.parameters:
            of = f"{cfg.base_overrides[p].value:g}" if p in cfg.base_overrides else cfg.base_set
            sources[p] = (f"havsim calibrate {cfg.name} v{cfg.version}: {of} x {factor:.4g}, "
                          f"fitted within x{list(var.bounds)}: {var.rationale}"
                          + (f" (base value: {cfg.base_overrides[p].rationale})" if p in cfg.base_overrides else ""))
    return parameters.ParameterSet(name=cfg.name, version=cfg.version,
                                   description=cfg.description or f"calibrated from {cfg.base_set}",
                                   sources=sources, parameters=merged)


def _rms_log(model: list[float], data: list[float]) -> float:
    return float(np.sqrt(np.mean(np.log(np.asarray(model) / np.asarray(data)) ** 2)))


def report_markdown(report: dict) -> str:
    """A readable fit report: data, start, result, residuals, evaluations, time."""
    cfg = CalibrationConfig.model_validate(report["config"])
    lines = [f"# Calibration `{cfg.name}` v{cfg.version}", "", cfg.description, "",
             f"Base set `{cfg.base_set}`, mesh `{cfg.resolution}`, {report['optimizer']['evaluations']} "
             f"forward evaluations in {report['elapsed_s']:.0f} s; optimiser: {report['optimizer']['message']}", ""]
    lines += [f"Base override: `{p}` = {o.value:g} ({o.rationale})" for p, o in cfg.base_overrides.items()]
    lines += [""] if cfg.base_overrides else []
    lines += ["| variable | parameters | bounds (factor) | start | result | why these bounds |", "|---|---|---|---|---|---|"]
    for name, var in cfg.variables.items():
        lines.append(f"| {name} | {', '.join(var.parameters)} | {var.bounds[0]:g} to {var.bounds[1]:g} | {var.start:g} | "
                     f"{report['result']['factors'][name]:.4g} | {var.rationale} |")
    lines += ["", "| target | data | start | result |", "|---|---|---|---|"]
    start, result = report["start"]["predictions"] or {}, report["result"]["predictions"]
    for i, t in enumerate(cfg.pressure_targets):
        for f, v in t.peak_pressure_kpa.items():
            s = start["pressure_kpa"][i][f] if start else float("nan")
            lines.append(f"| peak pressure {f}, {t.grip_force_n:g} N, kPa | {v:g} | {s:.1f} | "
                         f"{result['pressure_kpa'][i][f]:.1f} |")
    for i, t in enumerate(cfg.resonance_targets):
        for p in t.points:
            s = start["resonance_hz"][i][p] if start else float("nan")
            lines.append(f"| principal resonance {p}, {t.grip_force_n:g} N, Hz | {t.frequency_hz:g} | {s:.2f} | "
                         f"{result['resonance_hz'][i][p]:.2f} |")
    for i, t in enumerate(cfg.spectrum_targets):
        s = _rms_log(start["transmissibility"][i], t.transmissibility) if start else float("nan")
        lines.append(f"| transmissibility {t.axis} at {t.point}, {t.grip_force_n:g} N: rms of ln(model / data) over "
                     f"{len(t.frequencies_hz)} frequencies | {t.source} | {s:.3f} | "
                     f"{_rms_log(result['transmissibility'][i], t.transmissibility):.3f} |")
    lines += ["", f"rms relative error: start {report['start']['rms_relative_error']}, result "
                  f"{report['result']['rms_relative_error']:.4f}", ""]
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="havsim calibrate", description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("config", help="calibration configuration JSON (see solver/calibration.py, docs/calibration.md)")
    ap.add_argument("--out-dir", default=str(parameters.PARAMETER_SET_DIR),
                    help="where the parameter set NAME.json goes (default: %(default)s, the shipped sets)")
    ap.add_argument("--report-dir", default=str(REPORT_DIR),
                    help="where NAME.fit.json and NAME.md go (default: %(default)s)")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace a parameter set or report of the configuration's name that exists "
                         "(refused otherwise: a shipped set of that name would be lost)")
    return ap


def _message(exc: Exception) -> str:
    """An exception as a message: a pydantic error as one line per field."""
    if not isinstance(exc, ValidationError):
        return str(exc)
    lines = ["  " + "".join(f"{'.'.join(str(p) for p in e['loc'])}: " if e["loc"] else "")
             + e["msg"].removeprefix("Value error, ") for e in exc.errors()]
    return "invalid configuration:\n" + "\n".join(lines)


def check_outputs(paths: list[Path], overwrite: bool) -> None:
    """Before the fit: no output replaces an existing file unless ``overwrite``, and every
    output's folder exists (made if need be) and takes a file, so that a finished fit is not
    lost to its outputs. OSError (FileExistsError for the first) naming the path otherwise."""
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{', '.join(existing)} {'exists' if len(existing) == 1 else 'exist'} already; give "
                              "--overwrite to replace, or choose another name, --out-dir or --report-dir")
    for folder in dict.fromkeys(p.parent for p in paths):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=folder).close()
        except OSError as exc:
            raise OSError(f"cannot write to {folder}: {exc.strerror or exc}") from None
    unwritable = [str(p) for p in paths if p.exists() and (p.is_dir() or not os.access(p, os.W_OK))]
    if unwritable:
        raise OSError(f"cannot replace {', '.join(unwritable)}")


def write_outputs(report: dict, pset: parameters.ParameterSet, out: Path, report_dir: Path) -> None:
    """The report first (NAME.fit.json, then NAME.md), then the parameter set: a set is never
    written without the report it came from. OSError naming the file otherwise."""
    files = [(report_dir / f"{pset.name}.fit.json", json.dumps(report, indent=1) + "\n"),
             (report_dir / f"{pset.name}.md", report_markdown(report)),
             (out, pset.model_dump_json(indent=2) + "\n")]
    for path, text in files:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        except OSError as exc:
            raise OSError(f"cannot write {path}: {exc.strerror or exc}") from None


def main(argv: list[str]) -> int:
    """``havsim calibrate``: exit 0 with the set and report written, 2 for a problem found
    before the fit (configuration, outputs), 3 for one after it (no evaluation succeeded, an
    output could not be written)."""
    args = _parser().parse_args(argv)
    try:
        config = CalibrationConfig.from_file(Path(args.config))
    except (OSError, ValueError) as exc:
        print(f"havsim calibrate: {args.config}: {_message(exc)}", file=sys.stderr)
        return 2
    out, report_dir = Path(args.out_dir) / f"{config.name}.json", Path(args.report_dir)
    try:
        check_outputs([out, report_dir / f"{config.name}.fit.json", report_dir / f"{config.name}.md"],
                      args.overwrite)
    except OSError as exc:
        print(f"havsim calibrate: {exc}", file=sys.stderr)
        return 2
    try:
        report = Calibration(config, FEForwardModel(config), lambda s: print(s, file=sys.stderr, flush=True)).run()
    except CalibrationFailed as exc:
        print(f"havsim calibrate: {exc}", file=sys.stderr)
        return 3
    pset = parameter_set_from_report(report)
    try:
        write_outputs(report, pset, out, report_dir)
    except OSError as exc:
        print(f"havsim calibrate: {exc}", file=sys.stderr)
        return 3
    print(f"parameter set {pset.name} v{pset.version} written to {out}; report in {report_dir}", file=sys.stderr)
    return 0
