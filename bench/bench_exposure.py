"""Time the exposure assessment of a one-minute, three-axis, 10 kHz time history.

Prints the median of several runs of (a) ``assess()`` on a validated request and (b) the whole
path a JSON request takes: ``ExposureRequest.model_validate_json`` + ``assess`` +
``model_dump_json``. Run: ``.venv/bin/python bench/bench_exposure.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

from solver.exposure import ExposureRequest, assess

FS_HZ = 10_000.0
SECONDS = 60.0


def _payload() -> str:
    """Grinder-like signal: 125 Hz tone with harmonics, broadband noise, a gravity offset."""
    rng = np.random.default_rng(0)
    t = np.arange(int(FS_HZ * SECONDS)) / FS_HZ
    axes = [a * np.sin(2 * np.pi * 125.0 * t + p) + 0.3 * a * np.sin(2 * np.pi * 250.0 * t)
            + rng.standard_normal(t.size) + g for a, p, g in ((8.0, 0.0, 0.0), (5.0, 1.0, 0.0),
                                                               (6.0, 2.0, 9.81))]
    history = {"sampling_rate_hz": FS_HZ, **{f"{k}_m_s2": a.round(5).tolist()
                                           for k, a in zip("xyz", axes)}}
    return json.dumps({"tasks": [{"name": "grinding", "duration_h": 2.0, "time_history": history}]})


def _median_s(run, repeat: int) -> tuple[float, float]:
    """Median wall-clock and median CPU time of the process (the machine is shared: CPU time
    is what the code costs, wall time what a caller waits under the current load)."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    repeat = parser.parse_args().repeat
    text = _payload()
    request = ExposureRequest.model_validate_json(text)
    assess(request)  # warm-up: imports, filter design (cached per sampling rate)
    t_assess = _median_s(lambda: assess(request), repeat)
    t_validate = _median_s(lambda: ExposureRequest.model_validate_json(text), repeat)
    t_total = _median_s(lambda: assess(ExposureRequest.model_validate_json(text)).model_dump_json(),
                        repeat)
    print(f"one-minute 3-axis 10 kHz time history ({len(text) / 1e6:.1f} MB JSON), "
          f"median of {repeat}, load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    for label, (wall, cpu) in (("assess(request)", t_assess),
                               ("ExposureRequest.model_validate_json", t_validate),
                               ("validate + assess + dump (end to end)", t_total)):
        print(f"  {label:40s} wall {1e3 * wall:6.0f} ms   cpu {1e3 * cpu:6.0f} ms")


if __name__ == "__main__":
    main()
