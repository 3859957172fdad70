"""Fixtures that start the real thing: Redis on 127.0.0.1:6379, Celery worker processes, uvicorn.

Back ends: ``sqlite`` (the embedded default: SQLite store and filesystem broker in a tmp dir) and
``redis`` (store and broker on the local Redis server, every key under a prefix unique to the
test session, deleted at the end). The API runs in a uvicorn server on a free port in a thread of
the test process and is called over HTTP with httpx; workers are ``havsim worker`` subprocesses
in their own process group, so a test can SIGKILL a whole worker (main process and pool).

One solver fixture: ``coarse_grip_30n``, the coarse 30 N grip with the default set, solved once
per session for the modules that read it (grip, harmonic, cli).

Background work: a test module that defines ``start_in_background(workdir)`` and names the
fixture that takes its outcome in ``BACKGROUND_FIXTURE`` has it started in a thread as soon as
collection ends, if a selected test uses that fixture, and those tests moved to the end of the
session, so the work overlaps the rest of the suite; the fixture takes the outcome with
``background_result(request)``, which waits for it and re-raises what it raised. The ccx
cross-check (about seven minutes, mostly ccx's SPOOLES on one core) and the grip's mesh study
(the fine and the default mesh at 20 N, the default mesh at 40 N, the coarse mesh at Table 4's
forces: about 12 minutes of one core on a fast host, split over two processes) run so, each in
processes of their own through ``in_subprocess``.

Threads: the session runs three to five CPU-bound processes at once on a machine of a few
cores (this one, the background work's, ccx, workers), so every BLAS, MKL and OpenMP pool is set
to one thread here, before numpy loads, unless the environment already sets it; children
inherit it. Three coarse grips at once on the 2-core machine took 85 s each with two threads per
process and 51 s with one, two at once 57 and 33 s (``bench/bench_threads.py``,
docs/benchmarks.md): idle pool threads spin for the cores the others need. Fresh-clone runs of
the whole suite with its set-up (2 cores, 2026-12-21): 27:01 with the mesh study in line, 24:17
with it in one background process; later, one after the other, 26:37 so and 21:30 with one
thread per process and the study in two processes. On a slower host (2026-12-22) pytest took
30:14 with the study's force sweep on the default mesh; with the sweep on the coarse mesh and the
default mesh's 20 and 40 N grips kept, 11:46 (16:12 with set-up) on a quiet machine.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import multiprocessing
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import uuid
from concurrent.futures import Future
from dataclasses import dataclass, fields, replace
from pathlib import Path
from multiprocessing.connection import Connection
from typing import Any, Callable, Iterator, TypeVar

import httpx
import pytest
import redis
import uvicorn

from solver.grip import GripSolver, GripState
from solver.request import SimulationRequest
from solver.system import HandArmSystem
from worker.config import Settings
from worker.store import Store, open_store

REPO = Path(__file__).resolve().parents[1]
REDIS_URL = os.environ.get("HAVSIM_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
SESSION_PREFIX = f"havsim-test-{uuid.uuid4().hex[:8]}"
KEYS = ("key-alice", "key-bob")
COARSE = {"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip"]}
_ENV_NAMES = {"redis_url": "HAVSIM_REDIS_URL", "data_dir": "HAVSIM_DATA_DIR", "key_prefix": "HAVSIM_KEY_PREFIX",
              "lease_s": "HAVSIM_LEASE_S", "max_attempts": "HAVSIM_MAX_ATTEMPTS",
              "soft_time_limit_s": "HAVSIM_SOFT_TIME_LIMIT_S", "hard_time_limit_s": "HAVSIM_HARD_TIME_LIMIT_S",
              "visibility_timeout_s": "HAVSIM_VISIBILITY_TIMEOUT_S", "reaper_interval_s": "HAVSIM_REAPER_INTERVAL_S",
              "queued_resend_s": "HAVSIM_QUEUED_RESEND_S", "heartbeat_ttl_s": "HAVSIM_HEARTBEAT_TTL_S",
              "retry_backoff_s": "HAVSIM_RETRY_BACKOFF_S", "max_body_bytes": "HAVSIM_MAX_BODY_BYTES",
              "worker_concurrency": "HAVSIM_WORKER_CONCURRENCY"}


_BACKGROUND = pytest.StashKey[dict]()
T = TypeVar("T")


def _background_modules(items: list[pytest.Item]) -> dict[Any, list[pytest.Item]]:
    """Modules with background work that a selected test needs, and those tests."""
    modules: dict[Any, list[pytest.Item]] = {}
    for item in items:
        module = getattr(item, "module", None)
        name = getattr(module, "BACKGROUND_FIXTURE", None)
        if name is not None and name in getattr(item, "fixturenames", ()):
            modules.setdefault(module, []).append(item)
    return modules


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Move the tests that wait for background work to the end of the session."""
    late = [item for group in _background_modules(items).values() for item in group]
    items[:] = [item for item in items if item not in late] + late


def _in_thread(work: Callable[[], Any]) -> Future:
    """Run ``work`` in a daemon thread (an aborted session does not wait for it)."""
    future: Future = Future()

    def run() -> None:
        try:
            future.set_result(work())
        except BaseException as exc:  # handed to the test that waits for it
            future.set_exception(exc)

    threading.Thread(target=run, name="background", daemon=True).start()
    return future


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start each selected module's ``start_in_background`` in a thread of its own."""
    modules = _background_modules(session.items)
    if not modules or session.config.option.collectonly:
        return
    tmp = session.config._tmp_path_factory                 # the tmp_path_factory fixture's own
    workdirs = {module: tmp.mktemp(module.__name__.rpartition(".")[2]) for module in modules}   # not in threads:
    session.config.stash[_BACKGROUND] = {                  # the base directory is made on first use
        module.__name__: _in_thread(lambda m=module: m.start_in_background(workdirs[m])) for module in modules}


def background_result(request: pytest.FixtureRequest) -> Any:
    """The outcome of the requesting module's background work (waits for it to end)."""
    future: Future = request.config.stash[_BACKGROUND][request.module.__name__]
    return future.result()


def in_subprocess(work: Callable[[], T], niceness: int = 0) -> T:
    """``work()`` in a fresh Python process (spawned, daemonic), its return value pickled back.

    Solver work there runs beside the session's own without sharing its interpreter lock; an
    aborted session does not wait for it. ``niceness`` (os.nice) lets work that is needed late
    yield the cores to what is needed early or has a time limit (ccx's run).
    ``work`` must be importable by name (a module-level function). A failure is re-raised
    as a ``RuntimeError`` carrying the child's traceback."""
    context = multiprocessing.get_context("spawn")
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_send_outcome, args=(sender, work, niceness), daemon=True, name="background")
    child.start()
    sender.close()
    try:
        ok, outcome = receiver.recv()
    except EOFError:
        child.join()
        raise RuntimeError(f"the background process ended without a result (exit code {child.exitcode})") from None
    child.join()
    if not ok:
        raise RuntimeError(f"background work failed:\n{outcome}")
    return outcome


def _send_outcome(sender: Connection, work: Callable[[], Any], niceness: int) -> None:
    os.nice(niceness)
    try:
        outcome = (True, work())
    except BaseException:
        outcome = (False, traceback.format_exc())
    sender.send(outcome)
    sender.close()


@pytest.fixture(scope="session")
def coarse_grip_30n() -> tuple[SimulationRequest, HandArmSystem, GripState]:
    """The coarse 30 N grip with the default parameter set: (request, system, converged state).
    Shared read-only: a test that needs another grip builds its own system."""
    req = SimulationRequest.model_validate({**COARSE, "analyses": ["grip", "harmonic"]})
    system = HandArmSystem.from_request(req)
    return req, system, GripSolver(system, req.grip_force_n).run()


def settings_env(settings: Settings) -> dict[str, str]:
    """The HAVSIM_* variables that make ``load_settings`` return these settings."""
    env = {_ENV_NAMES[f.name]: str(getattr(settings, f.name)) for f in fields(settings)
           if f.name in _ENV_NAMES and getattr(settings, f.name) is not None}
    env["HAVSIM_API_KEYS"] = ",".join(settings.api_keys)
    return env


@pytest.fixture(scope="session")
def redis_client() -> Iterator[redis.Redis]:
    client = redis.Redis.from_url(REDIS_URL)
    try:
        client.ping()
    except redis.ConnectionError as exc:
        pytest.fail(f"Redis is not reachable at {REDIS_URL} ({exc}); scripts/test.sh starts one")
    yield client
    for key in client.scan_iter(match=f"{SESSION_PREFIX}*", count=1000):
        client.delete(key)
    client.close()


def make_settings(backend: str, tmp: Path, **changes: Any) -> Settings:
    """Test settings: short lease and reaper period; a fresh key prefix or data dir per call."""
    base = Settings(data_dir=tmp / "data", api_keys=KEYS, lease_s=5.0, reaper_interval_s=1.0,
                    heartbeat_ttl_s=5.0, soft_time_limit_s=900.0, hard_time_limit_s=960.0,
                    visibility_timeout_s=1200.0, retry_backoff_s=1.0)
    if backend == "redis":
        base = replace(base, redis_url=REDIS_URL, key_prefix=f"{SESSION_PREFIX}-{uuid.uuid4().hex[:6]}")
    return replace(base, **changes).check()


@pytest.fixture(params=["sqlite", "redis"])
def backend(request: pytest.FixtureRequest) -> str:
    if request.param == "redis":
        request.getfixturevalue("redis_client")
    return str(request.param)


@pytest.fixture
def settings(backend: str, tmp_path: Path) -> Settings:
    return make_settings(backend, tmp_path)


@pytest.fixture
def store(settings: Settings) -> Iterator[Store]:
    s = open_store(settings)
    yield s
    s.close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Api:
    """A running API: an httpx client per tenant and the app's own store."""

    url: str
    alice: httpx.Client
    bob: httpx.Client
    anonymous: httpx.Client
    store: Store
    settings: Settings


@pytest.fixture
def start_api() -> Iterator[Callable[[Settings], Api]]:
    running: list[tuple[uvicorn.Server, threading.Thread, Api]] = []

    def start(settings: Settings) -> Api:
        from api.app import create_app  # imported here so the solver's own tests collect without the API

        app = create_app(settings)
        port = free_port()
        server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                                               lifespan="on"))
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        deadline = time.time() + 20
        while not server.started:
            if time.time() > deadline or not thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.05)
        url = f"http://127.0.0.1:{port}"
        api = Api(url, *(httpx.Client(base_url=url, timeout=60, headers=h) for h in
                         ({"Authorization": f"Bearer {KEYS[0]}"}, {"Authorization": f"Bearer {KEYS[1]}"}, {})),
                  app.state.store, settings)
        running.append((server, thread, api))
        return api

    yield start
    for server, thread, api in running:
        for c in (api.alice, api.bob, api.anonymous):
            c.close()
        server.should_exit = True
        thread.join(timeout=15)


@pytest.fixture
def api(settings: Settings, start_api: Callable[[Settings], Api]) -> Api:
    return start_api(settings)


class WorkerProcess:
    """A ``havsim worker`` subprocess in its own session (process group)."""

    def __init__(self, settings: Settings, log: Path, name: str) -> None:
        env = {**os.environ, **settings_env(settings), "PYTHONPATH": os.pathsep.join(
            [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
        self.log_path = log
        self._log = open(log, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "api.cli", "worker", "--name", f"{name}@%h",
                                      "--log-level", "info"], cwd=REPO, env=env, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def wait_ready(self, store: Store, since: float, timeout: float = 90.0) -> None:
        """Until the worker's reaper has written a heartbeat after ``since``."""
        deadline = time.time() + timeout
        while store.live_workers(since) == 0:
            if self.proc.poll() is not None or time.time() > deadline:
                raise RuntimeError(f"worker did not start:\n{self.log()}")
            time.sleep(0.2)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")[-6000:]

    def kill(self) -> None:
        """SIGKILL the whole process group, as if the machine died."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self) -> None:
        """Warm shutdown (SIGTERM to the main process), SIGKILL of the group if it hangs."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()
        self._log.close()


@pytest.fixture
def start_worker(tmp_path: Path) -> Iterator[Callable[..., WorkerProcess]]:
    workers: list[WorkerProcess] = []

    def start(settings: Settings, store: Store, name: str = "w") -> WorkerProcess:
        t0 = time.time()
        w = WorkerProcess(settings, tmp_path / f"worker-{name}-{len(workers)}.log", f"{name}-{uuid.uuid4().hex[:6]}")
        workers.append(w)
        w.wait_ready(store, t0)
        return w

    yield start
    for w in workers:
        w.stop()


def wait_for(client: httpx.Client, job_id: str, done: Callable[[dict[str, Any]], bool],
             timeout: float = 600.0, why: Callable[[], str] = lambda: "") -> dict[str, Any]:
    """Poll a job until ``done(job)``; fail with the last state (and a worker log) on timeout."""
    deadline = time.time() + timeout
    job: dict[str, Any] = {}
    while time.time() < deadline:
        job = client.get(f"/v1/simulations/{job_id}").json()
        if done(job):
            return job
        time.sleep(0.5)
    pytest.fail(f"job {job_id} stuck at {job}\n{why()}")
