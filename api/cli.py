"""The ``havsim`` command: ``serve``, ``worker``, ``openapi``, and the solver's own commands.

``havsim serve [--host H] [--port P]`` runs the API with uvicorn; when ``HAVSIM_API_KEYS`` is
unset it uses the key kept in ``HAVSIM_DATA_DIR/api_key`` (making one the first time) and
prints it. ``havsim worker [--concurrency N] [--name NAME]`` runs a Celery worker on the
configured broker. ``havsim openapi [--output FILE]`` writes the app's OpenAPI spec as YAML.
``havsim simulate|export-inp|export-vtu ...`` run the solver locally (``solver.cli``) and
``havsim exposure ...`` the ISO 5349-1 exposure assessment (``solver.exposure.cli``), ``havsim
calibrate CONFIG`` a parameter fit with the FE model as forward model (``solver.calibration``).
"""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import uuid
from pathlib import Path
from typing import Callable

SOLVER_COMMANDS = ("simulate", "export-inp", "export-vtu")


def _solver(argv: list[str]) -> int:
    from solver.cli import main as solver_main
    return int(solver_main(argv) or 0)


def _exposure(argv: list[str]) -> int:
    from solver.exposure.cli import main as exposure_main
    return int(exposure_main(argv[1:]) or 0)


def _calibrate(argv: list[str]) -> int:
    from solver.calibration import main as calibrate_main
    return int(calibrate_main(argv[1:]) or 0)


def ensure_api_key(data_dir: Path) -> str | None:
    """With HAVSIM_API_KEYS unset, the persistent key of this data dir (made on first use)."""
    if os.environ.get("HAVSIM_API_KEYS", "").strip():
        return None
    path = data_dir / "api_key"
    if not path.is_file():
        data_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(secrets.token_urlsafe(24) + "\n")
        path.chmod(0o600)
    key = path.read_text().strip()
    os.environ["HAVSIM_API_KEYS"] = key
    return key


def serve(args: argparse.Namespace) -> int:
    import uvicorn

    from api.app import create_app
    from worker.config import load_settings

    data_dir = Path(os.environ.get("HAVSIM_DATA_DIR") or ".havsim").expanduser().absolute()
    key = ensure_api_key(data_dir)
    settings = load_settings()
    app = create_app(settings)
    base = f"http://{args.host}:{args.port}"
    backend = "embedded (SQLite + filesystem broker in " + str(settings.data_dir) + ")" if settings.embedded \
        else f"Redis {settings.redis_url}"
    print(f"havsim API   {base}/v1\nAPI docs     {base}/docs\nback end     {backend}", flush=True)
    if key is not None:
        print(f"API key      {key}   (HAVSIM_API_KEYS was unset; kept in {data_dir / 'api_key'})", flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
    return 0


def run_worker(args: argparse.Namespace) -> int:
    concurrency = args.concurrency or int(os.environ.get("HAVSIM_WORKER_CONCURRENCY", "1"))
    os.environ["HAVSIM_WORKER_CONCURRENCY"] = str(concurrency)
    threads = str(max(1, (os.cpu_count() or 1) // concurrency))
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, threads)  # BLAS threads per pool process: no oversubscription
    from worker.celery_app import app

    name = args.name or f"havsim-{uuid.uuid4().hex[:8]}@%h"
    argv = ["worker", "--loglevel", args.log_level, "--concurrency", str(concurrency), "--pool", "prefork",
            "--queues", app.conf.task_default_queue, "--hostname", name, "--without-gossip",
            "--without-mingle"]
    app.worker_main(argv)
    return 0


def write_openapi(args: argparse.Namespace) -> int:
    from api.openapi import openapi_yaml

    text = openapi_yaml()
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        print(f"error: cannot write {args.output}: {exc.strerror}", file=sys.stderr)
        return 2
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="havsim", description="Hand-arm vibration simulation service",
                                epilog="Also: havsim simulate|export-inp|export-vtu ... (the solver, locally) and "
                                       "havsim exposure ... (ISO 5349-1 daily exposure) and havsim calibrate CONFIG "
                                       "(parameter fit); each takes --help.")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("serve", help="run the HTTP API")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--log-level", default="info")
    s.set_defaults(func=serve)
    w = sub.add_parser("worker", help="run a Celery worker that runs simulations")
    w.add_argument("--concurrency", type=int, default=0, help="pool processes (default HAVSIM_WORKER_CONCURRENCY or 1)")
    w.add_argument("--name", default="", help="worker node name (default havsim-<random>@<host>)")
    w.add_argument("--log-level", default="info")
    w.set_defaults(func=run_worker)
    o = sub.add_parser("openapi", help="write the API's OpenAPI spec as YAML")
    o.add_argument("--output", default="openapi.yaml", help="file, or - for stdout")
    o.set_defaults(func=write_openapi)
    return p


DISPATCH: dict[str, Callable[[list[str]], int]] = {**{c: _solver for c in SOLVER_COMMANDS}, "exposure": _exposure,
                                                   "calibrate": _calibrate}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DISPATCH:
        return DISPATCH[argv[0]](argv)
    args = parser().parse_args(argv)
    from worker.config import ConfigError

    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"havsim {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
