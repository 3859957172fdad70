"""The installed package carries what the solver reads at run time.

The image (Dockerfile) copies ``pyproject.toml``, ``solver``, ``worker`` and ``api`` and runs
``pip install .``; a data file missing from the wheel shows only there (every request then
names an unknown parameter set). This test builds the wheel from the same copy, installs it
into a directory of its own and loads every shipped parameter set from a process that cannot
see the source tree.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from solver.parameters import PARAMETER_SET_DIR, available_sets

ROOT = Path(__file__).resolve().parent.parent


def _install_as_the_image_does(tmp_path: Path) -> Path:
    src, target = tmp_path / "src", tmp_path / "site"
    src.mkdir()
    shutil.copy(ROOT / "pyproject.toml", src)
    for package in ("solver", "worker", "api"):
        shutil.copytree(ROOT / package, src / package, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(src)],
                   check=True, cwd=tmp_path)
    return target


def test_installed_package_loads_every_shipped_parameter_set(tmp_path: Path) -> None:
    target = _install_as_the_image_does(tmp_path)
    probe = ("import json, solver.parameters as p; "
             "print(json.dumps({'dir': str(p.PARAMETER_SET_DIR), "
             "'sets': {n: p.load_set(n).version for n in p.available_sets()}}))")
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True,
                         cwd=tmp_path, env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"})
    installed = json.loads(out.stdout)
    assert Path(installed["dir"]).is_relative_to(target)
    assert sorted(installed["sets"]) == available_sets() == sorted(p.stem for p in PARAMETER_SET_DIR.glob("*.json"))


def _compose_seconds(text: str) -> float:
    """Seconds of a compose duration such as '66m', '90s' or '1h30m'."""
    units = {"h": 3600.0, "m": 60.0, "s": 1.0}
    parts = re.fullmatch(r"((\d+)h)?((\d+)m)?((\d+)s)?", text)
    assert parts and text, text
    return sum(float(n) * units[u] for n, u in ((parts[2], "h"), (parts[4], "m"), (parts[6], "s")) if n)


def test_compose_lets_a_stopping_worker_finish_its_job() -> None:
    """A worker stopped by a redeploy gets as long as a job may run before it is killed; a kill
    requeues the job at the cost of one of its attempts."""
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    hard_limit_s = float(compose["x-havsim"]["environment"]["HAVSIM_HARD_TIME_LIMIT_S"])
    assert _compose_seconds(compose["services"]["worker"]["stop_grace_period"]) > hard_limit_s
