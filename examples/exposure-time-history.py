"""Write ``examples/exposure-time-history.csv``: 2.8 s of a synthetic three-axis handle signal.

A 4 kHz record (the shortest rate and length the ISO 5349-1 band table allows: fs > 2825 Hz,
at least 2.75 s for the 6.3 Hz band), exported as a vibration meter would: a time column in
seconds, then x, y, z in m/s^2 at 0.01 m/s^2 resolution, comma-delimited. Signal per axis: a
63 Hz tone (amplitudes 6, 4, 5 m/s^2) with its second harmonic at a third of that, unit
broadband noise, gravity on z. Illustrative, not a measurement. Deterministic (seed 0).

Run: ``.venv/bin/python examples/exposure-time-history.py``
"""

from pathlib import Path

import numpy as np

FS_HZ, SECONDS, TONE_HZ = 4000.0, 2.8, 63.0


def signal() -> tuple[np.ndarray, np.ndarray]:
    """Time (n,) in s and acceleration (3, n) in m/s^2."""
    rng = np.random.default_rng(0)
    t = np.arange(round(FS_HZ * SECONDS)) / FS_HZ
    axes = [a * np.sin(2 * np.pi * TONE_HZ * t + p) + a / 3 * np.sin(4 * np.pi * TONE_HZ * t)
            + rng.standard_normal(t.size) + g
            for a, p, g in ((6.0, 0.0, 0.0), (4.0, 1.0, 0.0), (5.0, 2.0, 9.81))]
    return t, np.array(axes)


def main() -> None:
    t, a = signal()
    rows = "\n".join(f"{ti:.5f},{x:.2f},{y:.2f},{z:.2f}" for ti, x, y, z in zip(t, *a))
    path = Path(__file__).with_suffix(".csv")
    path.write_text("time [s],x [m/s^2],y [m/s^2],z [m/s^2]\n" + rows + "\n")


if __name__ == "__main__":
    main()
