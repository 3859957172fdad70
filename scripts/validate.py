"""Validation report (MODEL.md 6 and 7): ``docs/validation.md`` and its figures, from solver runs.

Every number and figure in the report is read off a ``SimulationResult`` that this script
computes with ``solver.pipeline.run`` (the same path as ``havsim simulate`` and the service);
each result is kept in ``docs/validation/results/`` beside the request that made it, so a
reader can rerun any one of them with ``havsim simulate``.

    scripts/validate.sh [--resolution default] [--reuse] [--convergence coarse,default,fine]

``--reuse`` takes a stored result when its request, model version, parameter-set version and
mesh (node count on this machine) match (to regenerate the text after a change to this script, or to run only a new or refitted
parameter set's grips); without it every run is recomputed.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import meshio  # noqa: E402
import numpy as np  # noqa: E402
from pydantic import ValidationError  # noqa: E402

from solver import MODEL_VERSION, excitation, parameters, pipeline  # noqa: E402
from solver.errors import SolverError  # noqa: E402
from solver.handarm import TISSUE_REGIONS  # noqa: E402
from solver.mesh import request_mesh  # noqa: E402
from solver.request import OUTPUT_POINTS, SimulationRequest  # noqa: E402
from solver.result import SimulationResult  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
OUT = DOCS / "validation"
FINGERS4 = ("index", "middle", "ring", "little")
FORCES_N = (5, 10, 20, 40)
HELD_OUT_N = 20
TABLE4_MEASURED_KPA = {5: (75, 70, 75, 30), 10: (110, 100, 160, 50), 20: (250, 190, 215, 150), 40: (410, 390, 300, 250)}
"""Table 4 (Wang et al. 2022), measured maximum contact pressure I/M/R/L (Wu et al. 2014), kPa."""
TABLE4_PAPER_KPA = {5: (70, 70, 50, 25), 10: (110, 110, 60, 55), 20: (190, 180, 220, 130), 40: (400, 400, 260, 230)}
"""Table 4, the paper's model, kPa."""
PAPER_RESONANCE_HZ = 25.0
ARM_POINTS = ("shoulder", "upper_arm", "forearm", "wrist")
RESONANCE_BAND_HZ = (10.0, 60.0)
SENSITIVITY_STEP = 1.10
SENSITIVITY_GROUPS = {
    "hand tissue C10, C01": ("hand_tissue_c10_kpa", "hand_tissue_c01_kpa"),
    "hand tissue C20": ("hand_tissue_c20_kpa",),
    "hand tissue C30": ("hand_tissue_c30_kpa",),
    "arm tissue C10, C01": ("arm_tissue_c10_kpa", "arm_tissue_c01_kpa"),
    "wrist, elbow, shoulder stiffness": ("wrist_joint_stiffness_n_m_per_rad", "elbow_joint_stiffness_n_m_per_rad",
                                         "shoulder_joint_stiffness_n_m_per_rad"),
    "skin E": ("skin_e_mpa",),
    "moment ratio PIP": ("moment_ratio_pip",),
    "moment ratio MCP": ("moment_ratio_mcp",),
    "tissue densities": ("hand_tissue_density_kg_m3", "arm_tissue_density_kg_m3"),
}
"""Parameter groups of the sensitivity table: each group is scaled by 10 % together (a group the
default set holds at 0 is left out: 10 % of nothing moves nothing)."""


@dataclass
class Run:
    result: SimulationResult
    vtu: bytes | None


class Runner:
    """Runs requests through ``solver.pipeline.run`` and keeps each result under a name."""

    def __init__(self, reuse: bool) -> None:
        self.reuse = reuse
        self.names: list[str] = []
        self.done: dict[str, Run] = {}
        (OUT / "results").mkdir(parents=True, exist_ok=True)

    def __call__(self, name: str, body: dict, keep_vtu: bool = False) -> Run:
        request = SimulationRequest.model_validate(body)
        self.names.append(name)
        if name in self.done and (self.done[name].vtu is not None or not keep_vtu):
            return self.done[name]
        path = OUT / "results" / f"{name}.json"
        if self.reuse and path.is_file() and not keep_vtu:
            stored = _stored(path)
            if stored and _still_valid(stored, request):
                return Run(stored, None)
        t0 = time.perf_counter()
        print(f"validate: running {name} ...", file=sys.stderr, flush=True)
        outcome = pipeline.run(request)
        print(f"validate: {name} done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        path.write_text(outcome.result.model_dump_json())
        self.done[name] = Run(outcome.result, outcome.artifacts.get("model.vtu"))
        return self.done[name]


def _still_valid(stored: SimulationResult, request: SimulationRequest) -> bool:
    """Whether a stored result is what this machine would compute for ``request``: the same
    request, model version and parameter-set version, and the same mesh. gmsh's mesh of the same
    geometry can differ by a node between CPUs (the default mesh had 24,887 nodes on the machine
    of 2026-12-14 and 24,886 on that of 2026-12-20), so the mesh is built (cached, a few seconds)
    and its node count compared."""
    pset = parameters.load_set(request.materials.parameter_set)
    if not (stored.request == request and stored.provenance.model_version == MODEL_VERSION
            and stored.provenance.parameter_set_version == pset.version):
        return False
    mesh = request_mesh(request)
    if stored.provenance.node_count != len(mesh.nodes):
        print(f"validate: stored {request.mesh.resolution} mesh had {stored.provenance.node_count} nodes, "
              f"this machine's has {len(mesh.nodes)}: recomputing", file=sys.stderr, flush=True)
        return False
    return True


def _stored(path: Path) -> SimulationResult | None:
    """The stored result at ``path``, or None if it no longer fits the result document (written
    before a field was added): such a result is recomputed, not patched."""
    try:
        return SimulationResult.model_validate_json(path.read_text())
    except ValidationError as exc:
        print(f"validate: {path.name} no longer fits the result document ({exc.error_count()} "
              "errors, e.g. a field added since): recomputing it", file=sys.stderr, flush=True)
        return None


def grip_body(force: float, pset: str, resolution: str, overrides: dict | None = None) -> dict:
    return {"grip_force_n": force, "mesh": {"resolution": resolution},
            "materials": {"parameter_set": pset, "overrides": overrides or {}}, "analyses": ["grip"]}


def harmonic_body(force: float, pset: str, resolution: str, overrides: dict | None = None,
                  frequencies: list[float] | None = None) -> dict:
    body = grip_body(force, pset, resolution, overrides)
    body["analyses"] = ["grip", "harmonic"]
    body["harmonic"] = {"output_points": list(OUTPUT_POINTS)} | ({"frequencies_hz": frequencies} if frequencies else {})
    return body


RESONANCE_GRID_HZ = np.arange(5.0, 70.5, 0.5).tolist()


def peaks_kpa(result: SimulationResult, measure: str = "max_pressure_kpa") -> np.ndarray:
    """Per finger (index, middle, ring, little): the point peak, or ``sensor_peak_pressure_kpa``."""
    return np.array([getattr(result.grip.fingers[f], measure) for f in FINGERS4])


def resonances_hz(result: SimulationResult) -> dict[str, float]:
    """Principal resonance (largest rss peak in RESONANCE_BAND_HZ) per output point; NaN if none."""
    h = result.harmonic
    out = {}
    for p in h.points:
        try:
            out[p] = excitation.principal_resonance_hz(h.frequencies_hz, h.points[p].transmissibility.rss,
                                                       RESONANCE_BAND_HZ)
        except SolverError:
            out[p] = float("nan")
    return out


def mape(model: dict[int, np.ndarray], forces) -> float:
    err = [np.abs(model[f] - TABLE4_MEASURED_KPA[f]) / np.array(TABLE4_MEASURED_KPA[f]) for f in forces]
    return float(100 * np.mean(err))


def table4(sets: list[str], pressures: dict[str, dict[int, np.ndarray]]) -> list[str]:
    head = "| grip N | measured I/M/R/L | paper's model | " + " | ".join(f"havsim `{s}`" for s in sets) + " |"
    lines = [head, "|" + "---|" * (3 + len(sets))]
    fmt = lambda v: " / ".join(f"{x:.0f}" for x in v)  # noqa: E731
    for f in FORCES_N:
        held = " (held out)" if f == HELD_OUT_N else ""
        lines.append(f"| {f}{held} | {fmt(TABLE4_MEASURED_KPA[f])} | {fmt(TABLE4_PAPER_KPA[f])} | "
                     + " | ".join(fmt(pressures[s][f]) for s in sets) + " |")
    paper = {f: np.array(v, dtype=float) for f, v in TABLE4_PAPER_KPA.items()}
    lines.append(f"| MAPE, 16 cells | - | {mape(paper, FORCES_N):.1f} % | "
                 + " | ".join(f"{mape(pressures[s], FORCES_N):.1f} %" for s in sets) + " |")
    lines.append(f"| MAPE, {HELD_OUT_N} N row | - | {mape(paper, [HELD_OUT_N]):.1f} % | "
                 + " | ".join(f"{mape(pressures[s], [HELD_OUT_N]):.1f} %" for s in sets) + " |")
    return lines


def plot_pressure_maps(results: dict[int, SimulationResult], path: Path) -> None:
    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 4), sharey=True)
    vmax = max(np.max(r.grip.pressure_map.pressure_kpa) for r in results.values())
    for ax, (force, r) in zip(axes, results.items()):
        pm = r.grip.pressure_map
        im = ax.pcolormesh(pm.theta_deg, pm.y_mm, np.asarray(pm.pressure_kpa), vmin=0, vmax=vmax, cmap="jet",
                           shading="nearest")
        ax.set_title(f"{force} N grip")
        ax.set_xlabel("angle around the handle, deg")
    axes[0].set_ylabel("position along the handle y, mm")
    fig.colorbar(im, ax=axes, label="contact pressure, kPa")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_spectra(result: SimulationResult, path: Path) -> dict[str, float]:
    h = result.harmonic
    f = np.asarray(h.frequencies_hz)
    res = resonances_hz(result)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharex=True)
    for ax, p in zip(axes.ravel(), OUTPUT_POINTS):
        t = h.points[p].transmissibility
        for axis, style in (("x", "-"), ("y", "--"), ("z", ":")):
            ax.loglog(f, getattr(t, axis), style, lw=1, label=axis)
        ax.loglog(f, t.rss, "k", lw=1.6, label="rss")
        if np.isfinite(res[p]):
            ax.axvline(res[p], color="r", lw=0.8)
            ax.annotate(f"{res[p]:.1f} Hz", (res[p], ax.get_ylim()[1]), color="r", fontsize=8,
                        xytext=(3, -12), textcoords="offset points")
        ax.axvline(PAPER_RESONANCE_HZ, color="0.6", lw=0.6, ls="--")
        ax.set_title(p.replace("_", " "))
        ax.grid(True, which="both", lw=0.3)
    for ax in axes[1]:
        ax.set_xlabel("frequency, Hz")
    axes[0, 0].set_ylabel("transmissibility")
    axes[1, 0].set_ylabel("transmissibility")
    axes[0, 0].legend(fontsize=8)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return res


def plot_strain(vtu: bytes, result: SimulationResult, path: Path) -> None:
    """Log strain of the hand tissue near the handle, unrolled around the handle axis (like Fig. 7)."""
    with tempfile.NamedTemporaryFile(suffix=".vtu") as tmp:
        tmp.write(vtu)
        tmp.flush()
        mesh = meshio.read(tmp.name)
    cells = mesh.cells[0].data
    x = mesh.points + mesh.point_data["displacement"] if "displacement" in mesh.point_data else mesh.points
    centroid = x[cells[:, :4]].mean(axis=1)
    strain = mesh.cell_data["log_strain"][0]
    region = mesh.cell_data["region"][0]
    radius = np.hypot(centroid[:, 0], centroid[:, 2])
    handle_r = result.request.handle.diameter_mm / 2e3
    near = (region == TISSUE_REGIONS.index("hand_tissue")) & (radius < handle_r + 8e-3)
    theta = np.degrees(np.arctan2(centroid[near, 2], centroid[near, 0]))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    sc = ax.scatter(theta, centroid[near, 1] * 1e3, c=strain[near], s=6, cmap="jet")
    fig.colorbar(sc, label="peak principal log strain")
    ax.set_xlabel("angle around the handle, deg")
    ax.set_ylabel("y along the handle, mm")
    ax.set_title(f"hand tissue within 8 mm of the handle, {result.request.grip_force_n:g} N")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def scaled(pset: str, names: tuple[str, ...], factor: float) -> dict[str, float]:
    base = parameters.load_set(pset).parameters.model_dump()
    return {n: base[n] * factor for n in names}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="default", choices=("coarse", "default", "fine"))
    ap.add_argument("--reuse", action="store_true", help="take stored results whose request matches")
    ap.add_argument("--convergence", default="coarse,default,fine",
                    help="mesh resolutions of the convergence study, comma-separated ('' to skip)")
    args = ap.parse_args(argv)
    res = args.resolution
    run = Runner(args.reuse)
    t_start = time.perf_counter()
    default_set = parameters.DEFAULT_SET
    sets = [default_set] + [s for s in parameters.available_sets() if s != default_set]

    grips = {s: {f: run(f"grip-{s}-{res}-{f}N", grip_body(f, s, res), keep_vtu=(s == default_set and f == 40))
                 for f in FORCES_N} for s in sets}
    pressures = {s: {f: peaks_kpa(grips[s][f].result) for f in FORCES_N} for s in sets}
    plot_pressure_maps({f: grips[default_set][f].result for f in FORCES_N}, OUT / "pressure-maps.png")
    strain40 = grips[default_set][40]
    if strain40.vtu is not None:
        plot_strain(strain40.vtu, strain40.result, OUT / "strain-40N.png")

    spectra = run(f"harmonic-{default_set}-{res}-30N", harmonic_body(30, default_set, res))
    resonance = plot_spectra(spectra.result, OUT / "transmissibility-30N.png")

    base_probe = run(f"probe-{default_set}-{res}-30N", harmonic_body(30, default_set, res, frequencies=RESONANCE_GRID_HZ))
    sens = []
    for label, names in SENSITIVITY_GROUPS.items():
        if not any(scaled(default_set, names, 1.0).values()):
            continue
        probe = run(f"probe-{default_set}-{res}-30N-{names[0]}+10pct",
                    harmonic_body(30, default_set, res, scaled(default_set, names, SENSITIVITY_STEP),
                                  RESONANCE_GRID_HZ))
        dp = 100 * (peaks_kpa(probe.result) / peaks_kpa(base_probe.result) - 1)
        r0, r1 = resonances_hz(base_probe.result), resonances_hz(probe.result)
        df = [100 * (r1[p] / r0[p] - 1) for p in ARM_POINTS]
        sens.append((label, dp, df))

    convergence = {}
    for level in [c for c in args.convergence.split(",") if c]:
        convergence[level] = run(f"probe-{default_set}-{level}-30N",
                                 harmonic_body(30, default_set, level, frequencies=RESONANCE_GRID_HZ)).result
    write_report(args, run.names, sets, pressures, grips, spectra.result, resonance, sens, convergence,
                 time.perf_counter() - t_start)
    prune_results(run.names)
    return 0


def prune_results(names: list[str]) -> None:
    """Remove stored results this report did not use (a former default set's probes, say), so
    that ``docs/validation/results/`` holds exactly the runs behind the report."""
    for path in (OUT / "results").glob("*.json"):
        if path.stem not in names:
            print(f"validate: removing {path.name}, not part of this report", file=sys.stderr, flush=True)
            path.unlink()


def write_report(args, names, sets, pressures, grips, spectra, resonance, sens, convergence, elapsed) -> None:
    res = args.resolution
    default_set = sets[0]
    pset = parameters.load_set(default_set)
    L = ["# Validation against the paper (generated)", "",
         f"Generated by `scripts/validate.sh --resolution {res}{' --reuse' if args.reuse else ''}` on "
         f"{time.strftime('%Y-%m-%d')} ({platform.node()}, {os.cpu_count()} cores, Python "
         f"{platform.python_version()}), model {MODEL_VERSION}; {elapsed / 60:.0f} min in all"
         f"{' (stored results reused where request, model, parameter-set version and mesh matched)' if args.reuse else ''}. "
         "Do not edit by hand: rerun the command. Each result "
         "is in `docs/validation/results/` with the request that made it.", "",
         f"Default parameter set: `{pset.name}` v{pset.version} ({pset.description})", "",
         f"## Table 4: maximum contact pressure, kPa ({res} mesh)", "",
         "Index / middle / ring / little. The paper's model and the measurements (Wu et al. 2014) are "
         "Table 4 of Wang et al. (2022); havsim's are the solver's `max_pressure_kpa` per finger. "
         f"MAPE: mean absolute percentage error against the measurements; the {HELD_OUT_N} N row is "
         "kept out of every calibration.", ""]
    L += table4(sets, pressures)
    L += ["", "![pressure maps](validation/pressure-maps.png)", "",
          f"Contact pressure on the unrolled handle, `{default_set}`, at 5, 10, 20 and 40 N (like Fig. 5).", "",
          f"## Transmissibility at 30 N (`{default_set}`, {res} mesh)", "",
          "![spectra](validation/transmissibility-30N.png)", "",
          "Same-axis transmissibility (Eq. 3) and rss (MODEL.md 4.2) at the eight output points, 1 to 500 Hz; "
          f"red: principal resonance (largest rss peak between {RESONANCE_BAND_HZ[0]:g} and "
          f"{RESONANCE_BAND_HZ[1]:g} Hz, refined between grid points); grey dashed: the paper's 25 Hz.", "",
          "| point | principal resonance, Hz | rss at 1 Hz |", "|---|---|---|"]
    for p in OUTPUT_POINTS:
        rss = spectra.harmonic.points[p].transmissibility.rss
        L.append(f"| {p} | {resonance[p]:.1f} | {rss[0]:.3f} |")
    acc = spectra.harmonic.accuracy
    L += ["", f"Sweep: {acc.method}, basis {acc.basis_size}, checked against direct solves at "
              f"{len(acc.check_frequencies_hz)} frequencies, largest relative error {acc.max_relative_error:.2e} "
              f"(tolerance {acc.tolerance:g}).", ""]
    r40 = grips[default_set][40].result
    L += [f"## Strain at 40 N (`{default_set}`)", ""]
    if (OUT / "strain-40N.png").is_file():
        L += ["![strain](validation/strain-40N.png)", ""]
    L += ["| region | peak principal log strain |", "|---|---|"]
    L += [f"| {k} | {v:.3f} |" for k, v in r40.grip.peak_log_strain.items()]
    L += ["", f"## Sensitivity ({res} mesh, 30 N, `{default_set}`)", "",
          "Change in peak contact pressure per finger and in the principal resonance per arm point when "
          "each parameter group is raised by 10 % (percent).", "",
          "| parameters +10 % | peak I / M / R / L | resonance " + " / ".join(ARM_POINTS) + " |", "|---|---|---|"]
    for label, dp, df in sens:
        L.append(f"| {label} | {' / '.join(f'{v:+.1f}' for v in dp)} | {' / '.join(f'{v:+.1f}' for v in df)} |")
    if convergence:
        L += ["", f"## Mesh convergence (30 N, `{default_set}`)", "",
              "Peak: the largest face pressure (`max_pressure_kpa`; the pressure is constant over each skin "
              "face); sensor: the largest mean over a "
              "disc of the request's `pressure_sensor_diameter_mm` (`sensor_peak_pressure_kpa`, docs/grip.md).", "",
              "| mesh | nodes | dofs | peak I / M / R / L, kPa | sensor I / M / R / L, kPa | principal resonance "
              + " / ".join(ARM_POINTS) + ", Hz | grip s | harmonic s |", "|---|---|---|---|---|---|---|---|"]
        for level, r in convergence.items():
            rz = resonances_hz(r)
            L.append(f"| {level} | {r.provenance.node_count} | {r.provenance.dof_count} | "
                     f"{' / '.join(f'{v:.0f}' for v in peaks_kpa(r))} | "
                     f"{' / '.join(f'{v:.0f}' for v in peaks_kpa(r, 'sensor_peak_pressure_kpa'))} | "
                     f"{' / '.join(f'{rz[p]:.1f}' for p in ARM_POINTS)} | {r.provenance.timings_s.get('grip', 0):.0f} | "
                     f"{r.provenance.timings_s.get('harmonic', 0):.0f} |")
    L += ["", "## Run times", "", "| run | grip s | harmonic s | Newton iterations |", "|---|---|---|---|"]
    for name in dict.fromkeys(names):
        r = SimulationResult.model_validate_json((OUT / "results" / f"{name}.json").read_text())
        L.append(f"| {name} | {r.provenance.timings_s.get('grip', 0):.0f} | "
                 f"{r.provenance.timings_s.get('harmonic', 0):.0f} | {r.grip.newton_iterations} |")
    (DOCS / "validation.md").write_text("\n".join(L) + "\n")
    print(f"validate: wrote {DOCS / 'validation.md'}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
