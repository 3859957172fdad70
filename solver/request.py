"""The simulation request: one pydantic model shared by the API, the worker and the solver.

Every field has a documented default, so the smallest request is
``{"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip"]}``. Public fields
carry their units in their names; the solver converts to SI. Floats must be finite: NaN or
infinity is rejected here, so it can never reach the solver or the store.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from solver import parameters
from solver.handarm import BONES

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]

OUTPUT_POINTS = ("shoulder", "upper_arm", "forearm", "wrist", "hand_dorsum",
                 "finger_proximal", "finger_middle", "finger_distal")
"""The eight output points of MODEL.md 4.2 (Fig. 2 of the paper)."""

LANDMARKS = OUTPUT_POINTS + tuple(f"{bone}_dorsal" for bone in BONES)
"""Every point a request may name: the eight of MODEL.md 4.2 and the dorsal skin point of each
bone (``solver.geometry``; the mesh carries exactly these)."""

MAX_FREQUENCIES = 2000
"""Upper bound on the number of frequencies one request may ask for."""


class _Strict(BaseModel):
    """Unknown fields, NaN and infinity refused, and no type coercion: ``true`` or ``"30"`` for a
    number is an error (lax mode ran them as 1 N and 30 N); an integer is a number."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class Handle(_Strict):
    """Cylindrical handle, both ends fixed (rigid analytic cylinder, MODEL.md 1)."""

    diameter_mm: float = Field(
        40.0, ge=25.0, le=60.0,
        description="Handle diameter (ISO 10819: 40 mm). Long hands do not fit the thinnest handles (their "
                    "fingertips would reach the thumb or the palm; e.g. a 225 x 88.3 mm hand needs more than 30 mm): "
                    "refused naming this field")
    length_mm: float = Field(
        150.0, ge=100.0, le=300.0,
        description="Handle length (ISO 10819: 150 mm). It must be at least the hand's extent along the handle, "
                    "which grows with the hand breadth (105.4 mm for the default hand, 84 to 125 mm over the "
                    "accepted hands); a shorter handle is refused naming this field and the length needed")


class HandSize(_Strict):
    """Hand anthropometry; defaults are the ANSUR II (2012) adult male means (MODEL.md appendix)."""

    hand_length_mm: float = Field(193.3, ge=160.0, le=225.0)
    hand_breadth_mm: float = Field(
        88.3, ge=70.0, le=105.0,
        description="Hand breadth. Broad, short hands (e.g. 160 x 100 or 105 mm) whose thumb metacarpal cannot "
                    "reach the handle are refused naming this field")


class Posture(_Strict):
    """Arm posture. ``iso10819``: elbow 90 deg, forearm perpendicular to the handle, wrist
    neutral, upper arm hanging. The finger joint angles follow from wrapping the handle."""

    preset: Literal["iso10819"] = "iso10819"
    elbow_flexion_deg: float = Field(90.0, ge=60.0, le=120.0)
    wrist_flexion_deg: float = Field(0.0, ge=-30.0, le=30.0, description="+ = palmar flexion")
    wrist_deviation_deg: float = Field(0.0, ge=-20.0, le=20.0, description="+ = ulnar deviation")
    shoulder_abduction_deg: float = Field(0.0, ge=0.0, le=45.0)


class Materials(_Strict):
    """A named parameter set (Table 2) with per-parameter overrides in the set's own units."""

    parameter_set: str = Field(parameters.DEFAULT_SET, description="Name of a shipped parameter set")
    overrides: dict[str, FiniteFloat] = Field(
        default_factory=dict,
        description="Parameter values replacing the set's, each named with its unit (e.g. skin_e_mpa) and within "
                    "its physical range; a value outside it (often one in another unit) is refused naming the "
                    "parameter and the bound")

    @field_validator("parameter_set")
    @classmethod
    def _known_set(cls, name: str) -> str:
        if name not in parameters.available_sets():
            raise ValueError(f"unknown parameter set {name!r}; available: {parameters.available_sets()}")
        return name

    @field_validator("overrides")
    @classmethod
    def _valid_overrides(cls, overrides: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        if "parameter_set" in info.data:
            try:
                parameters.resolve(info.data["parameter_set"], overrides)
            except KeyError as exc:
                raise ValueError(str(exc.args[0])) from None
        return overrides


class MeshSpec(_Strict):
    resolution: Literal["coarse", "default", "fine"] = "default"


class EulerAnglesDeg(_Strict):
    """Sensor orientation, Eq. (4): R = Rx(alpha) Ry(beta) Rz(gamma), degrees."""

    alpha: float = Field(0.0, ge=-180.0, le=180.0)
    beta: float = Field(0.0, ge=-180.0, le=180.0)
    gamma: float = Field(0.0, ge=-180.0, le=180.0)


MAX_SPECTRUM_M_S2 = 1.0e4
"""Largest measured amplitude accepted (about 1000 g, beyond any handle's steady vibration)."""

SpectrumAmplitude = Annotated[float, Field(ge=-MAX_SPECTRUM_M_S2, le=MAX_SPECTRUM_M_S2, allow_inf_nan=False)]
"""One axis's amplitude at one frequency, m/s^2; the sign is a phase of 0 or 180 degrees."""


class MeasuredSpectrum(_Strict):
    """Handle acceleration spectrum as measured by a tri-axial sensor, in sensor axes."""

    frequencies_hz: list[FiniteFloat] = Field(min_length=1, max_length=MAX_FREQUENCIES)
    x_m_s2: list[SpectrumAmplitude]
    y_m_s2: list[SpectrumAmplitude]
    z_m_s2: list[SpectrumAmplitude]
    sensor_euler_deg: EulerAnglesDeg = Field(default_factory=EulerAnglesDeg)

    @model_validator(mode="after")
    def _consistent(self) -> "MeasuredSpectrum":
        n = len(self.frequencies_hz)
        for axis in ("x_m_s2", "y_m_s2", "z_m_s2"):
            if len(getattr(self, axis)) != n:
                raise ValueError(f"{axis} has {len(getattr(self, axis))} values, frequencies_hz has {n}")
        f = self.frequencies_hz
        if any(b <= a for a, b in zip(f, f[1:])) or f[0] <= 0 or f[-1] > 1000:
            raise ValueError("frequencies_hz must be strictly increasing, in (0, 1000] Hz")
        return self


def harmonic_frequencies(f: list[float]) -> list[float]:
    """``f`` if the harmonic step can be asked for it (strictly increasing, within [0.5, 1000]
    Hz); ValueError otherwise."""
    if any(b <= a for a, b in zip(f, f[1:])) or f[0] < 0.5 or f[-1] > 1000:
        raise ValueError("frequencies_hz must be strictly increasing, within [0.5, 1000] Hz")
    return f


class Harmonic(_Strict):
    """Steady-state harmonic step about the gripped state (MODEL.md 4.2)."""

    acceleration_m_s2: float = Field(16.0, gt=0.0, le=500.0, description="Base acceleration per axis")
    frequencies_hz: list[FiniteFloat] | None = Field(
        None, min_length=1, max_length=MAX_FREQUENCIES,
        description="Default: 1 to 500 Hz in 1 Hz steps")
    method: Literal["reduced", "direct"] = "reduced"
    measured_spectrum: MeasuredSpectrum | None = None
    output_points: list[str] = Field(default_factory=lambda: list(OUTPUT_POINTS))

    @field_validator("frequencies_hz")
    @classmethod
    def _frequency_bounds(cls, f: list[float] | None) -> list[float] | None:
        return f if f is None else harmonic_frequencies(f)

    @field_validator("measured_spectrum")
    @classmethod
    def _spectrum_in_the_sweep(cls, spectrum: MeasuredSpectrum | None,
                               info: ValidationInfo) -> MeasuredSpectrum | None:
        """The sweep must cover the spectrum's band: the measured frequencies are solved with the
        swept ones, and the reduced model's error is checked over the swept band."""
        if spectrum is None or "frequencies_hz" not in info.data:
            return spectrum
        grid = _frequency_grid_hz(info.data["frequencies_hz"])
        f = spectrum.frequencies_hz
        if f[0] < grid[0] or f[-1] > grid[-1]:
            raise ValueError(f"the measured frequencies_hz, {f[0]:g} to {f[-1]:g} Hz, fall outside the swept band "
                             f"{grid[0]:g} to {grid[-1]:g} Hz; widen harmonic.frequencies_hz")
        return spectrum

    @field_validator("output_points")
    @classmethod
    def _known_points(cls, names: list[str]) -> list[str]:
        if not names:
            raise ValueError("name at least one output point")
        unknown = sorted(set(names) - set(LANDMARKS))
        if unknown:
            raise ValueError(f"unknown output point(s) {unknown}; known: {list(LANDMARKS)}")
        if len(set(names)) != len(names):
            raise ValueError("each output point may be named once")
        return names

    def frequency_grid_hz(self) -> list[float]:
        return _frequency_grid_hz(self.frequencies_hz)


def _frequency_grid_hz(frequencies_hz: list[float] | None) -> list[float]:
    """The request's frequencies, or 1 to 500 Hz in 1 Hz steps (MODEL.md 4.2)."""
    return frequencies_hz if frequencies_hz is not None else [float(f) for f in range(1, 501)]


class SimulationRequest(_Strict):
    """Everything that defines one simulation."""

    grip_force_n: float = Field(gt=0.0, le=200.0, description="Requested total finger grip force")
    handle: Handle = Field(default_factory=Handle)
    hand: HandSize = Field(default_factory=HandSize)
    posture: Posture = Field(default_factory=Posture)
    materials: Materials = Field(default_factory=Materials)
    mesh: MeshSpec = Field(default_factory=MeshSpec)
    pressure_sensor_diameter_mm: float = Field(
        6.0, ge=1.0, le=20.0,
        description="Diameter of the disc over which sensor_peak_pressure_kpa averages the contact "
                    "pressure, as a pressure sensor of that size reads it (docs/grip.md)")
    analyses: list[Literal["grip", "harmonic"]] = Field(default_factory=lambda: ["grip"], min_length=1)
    harmonic: Harmonic = Field(default_factory=Harmonic)

    @field_validator("analyses")
    @classmethod
    def _grip_first(cls, analyses: list[str]) -> list[str]:
        if "harmonic" in analyses and "grip" not in analyses:
            raise ValueError("'harmonic' is linearised about the gripped state and needs 'grip'")
        return sorted(set(analyses), key=["grip", "harmonic"].index)

    @field_validator("harmonic")
    @classmethod
    def _asked_for(cls, harmonic: Harmonic, info: ValidationInfo) -> Harmonic:
        """Harmonic settings without the harmonic analysis would be ignored: say so instead."""
        if "harmonic" not in info.data.get("analyses", ["harmonic"]) and harmonic != Harmonic():
            raise ValueError("harmonic settings are given but 'harmonic' is not in analyses; "
                             'add it ("analyses": ["grip", "harmonic"]) or leave the settings out')
        return harmonic

    @model_validator(mode="after")
    def _hand_fits_the_handle(self) -> "SimulationRequest":
        """Refuse a hand and handle the model cannot lay out, naming the field to change.

        Each field's range alone lets through combinations the geometry cannot build (a 100 mm
        handle is shorter than the default hand's 105 mm extent along it; a long hand's
        fingertips reach its thumb round a 25 mm handle; a 160 x 105 mm hand's thumb cannot reach
        any handle): those would be queued, then fail in the solver's geometry stage.
        ``solver.geometry.handle_misfit``
        runs the same layout checks (cached; the posture plays no part), docs/geometry.md,
        "Which hands fit which handles".
        """
        from solver.geometry import handle_misfit  # solver.geometry imports this module

        misfit = handle_misfit(self.hand, self.handle)
        if misfit is None:
            return self
        loc = tuple(misfit.field.split("."))
        value: object = self
        for part in loc:
            value = getattr(value, part)
        error = PydanticCustomError("hand_does_not_fit", misfit.message.replace("{", "(").replace("}", ")"),
                                    dict(misfit.bound) or None)
        raise ValidationError.from_exception_data(type(self).__name__,
                                                  [InitErrorDetails(type=error, loc=loc, input=value)])

    def parameters(self) -> parameters.Parameters:
        return parameters.resolve(self.materials.parameter_set, self.materials.overrides)
