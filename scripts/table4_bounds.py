"""What error against Table 4 a pressure model of a given shape can reach at best.

    .venv/bin/python scripts/table4_bounds.py [--parameter-set NAME]

The measured peaks (Table 4, Wu et al. 2014) are fitted, by least mean absolute percentage error
over the 16 cells, with curves of a few shapes: a power law p = a_f F^b_f per finger (free
amplitude and exponent), the same with one exponent b for all fingers, and the parameter set's
own default-mesh peaks (from ``docs/validation/results/``) multiplied by one factor c (F / 10 N)^d
or by a factor per finger times (F / 10 N)^d. Each line is the lowest MAPE that shape allows, so it
says how far a model whose pressures have that shape can get, whatever its parameters: the issue
asks for below 13 %.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from validate import FORCES_N, OUT, TABLE4_MEASURED_KPA, peaks_kpa  # noqa: E402

from solver import parameters  # noqa: E402
from solver.result import SimulationResult  # noqa: E402

F = np.array(FORCES_N, dtype=float)[:, None]
MEASURED = np.array([TABLE4_MEASURED_KPA[f] for f in FORCES_N], dtype=float)


def best_mape(shape, x0: list[float]) -> tuple[float, np.ndarray]:
    """Lowest 16-cell MAPE (percent) of ``shape(x)`` (4 forces x 4 fingers, kPa) and its x."""
    def mape(x: np.ndarray) -> float:
        return 100.0 * float(np.mean(np.abs(shape(x) - MEASURED) / MEASURED))
    x = np.asarray(x0, dtype=float)
    for _ in range(4):  # the MAPE is not smooth: alternate simplex and Powell restarts from the best
        for method in ("Nelder-Mead", "Powell"):
            x = minimize(mape, x, method=method, options={"maxiter": 20000, "xtol": 1e-9, "ftol": 1e-12}
                         if method == "Powell" else {"maxiter": 20000, "xatol": 1e-9, "fatol": 1e-12}).x
    return mape(x), x


def per_finger_power_laws() -> tuple[float, np.ndarray]:
    """The per-finger power laws fitted one finger at a time: with the other fingers' cells left
    at the measurements, each fit's 16-cell MAPE is that finger's share, and the shares add up.
    Returns the MAPE and (log a_f for the four fingers, then b_f)."""
    fits = []
    for k in range(4):
        def shape(x: np.ndarray, k: int = k) -> np.ndarray:
            out = MEASURED.copy()
            out[:, k:k + 1] = np.exp(x[0]) * F ** x[1]
            return out
        fits.append(best_mape(shape, [float(np.log(MEASURED[:, k].mean())) - 2.0, 0.8]))
    return sum(f[0] for f in fits), np.array([f[1][0] for f in fits] + [f[1][1] for f in fits])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parameter-set", default=parameters.DEFAULT_SET)
    args = ap.parse_args(argv)
    model = np.array([peaks_kpa(SimulationResult.model_validate_json(
        (OUT / "results" / f"grip-{args.parameter_set}-default-{f}N.json").read_text())) for f in FORCES_N])
    scaled = (F / 10.0)
    rows = [
        ("power law per finger (a_f F^b_f)", per_finger_power_laws()),
        ("power law, one exponent (a_f F^b)", best_mape(lambda x: np.exp(x[:4]) * F ** x[4], [4.0] * 4 + [0.8])),
        (f"`{args.parameter_set}` as computed", (100.0 * float(np.mean(np.abs(model - MEASURED) / MEASURED)), np.array([]))),
        (f"`{args.parameter_set}` x c (F/10)^d", best_mape(lambda x: model * np.exp(x[0]) * scaled ** x[1], [0.0, 0.0])),
        (f"`{args.parameter_set}` x c_f (F/10)^d", best_mape(lambda x: model * np.exp(x[:4]) * scaled ** x[4], [0.0] * 5)),
    ]
    print("| shape | lowest MAPE, 16 cells | fitted |\n|---|---|---|")
    for label, (mape, x) in rows:
        if "power law" in label:
            extra = "b " + " / ".join(f"{v:.2f}" for v in x[4:])
        elif len(x) == 5:
            extra = "c_f " + " / ".join(f"{v:.2f}" for v in np.exp(x[:4])) + f", d {x[4]:.2f}"
        else:
            extra = f"c {np.exp(x[0]):.2f}, d {x[1]:.2f}" if len(x) else ""
        print(f"| {label} | {mape:.1f} % | {extra} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
