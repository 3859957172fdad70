"""The worker's Celery app: ``celery -A worker.celery_app worker`` (``havsim worker`` wraps it).

Built from the environment at import (``worker.config.load_settings``), so a bad configuration
(a visibility timeout not above the hard time limit, say) stops the worker at start-up. Registers
the one task, ``havsim.simulate(job_id)``, and a worker bootstep that runs the lease reaper on
start and then on the worker's timer.
"""

from __future__ import annotations

import os
from typing import Any

from celery import Celery, bootsteps

from worker.config import Settings, load_settings
from worker.queue import TASK_NAME, enqueue, make_celery
from worker.reaper import Reaper
from worker.runner import run_job
from worker.store import Store, open_store

_stores: dict[int, Store] = {}


def process_store(settings: Settings) -> Store:
    """One store client per process (pool children are forked from the main process)."""
    pid = os.getpid()
    if pid not in _stores:
        _stores[pid] = open_store(settings)
    return _stores[pid]


def make_worker_app(settings: Settings) -> Celery:
    """The Celery app with the simulate task and the reaper bootstep."""
    app = make_celery(settings)

    @app.task(name=TASK_NAME, bind=True, acks_late=True, ignore_result=True, max_retries=None)
    def simulate(self: Any, job_id: str) -> None:
        """Run the job; retry when the runner asks to. The store's attempt budget bounds the
        retries, not Celery (whose default of 3 made a 4th retry raise and drop the message,
        leaving the job queued until the reaper's resend)."""
        countdown = run_job(job_id, settings, process_store(settings))
        if countdown is not None:
            raise self.retry(countdown=countdown)

    class ReaperStep(bootsteps.StartStopStep):
        """Runs ``Reaper.tick`` at worker start and every ``reaper_interval_s``."""

        requires = {"celery.worker.components:Timer", "celery.worker.components:Pool"}

        def __init__(self, worker: Any, **kwargs: Any) -> None:
            super().__init__(worker, **kwargs)
            self.tref: Any = None

        def start(self, worker: Any) -> None:
            reaper = Reaper(settings, process_store(settings), lambda job_id: enqueue(app, settings, job_id),
                            worker.hostname)
            reaper.tick()
            self.tref = worker.timer.call_repeatedly(settings.reaper_interval_s, reaper.tick, priority=10)

        def stop(self, worker: Any) -> None:
            if self.tref is not None:
                self.tref.cancel()

    app.steps["worker"].add(ReaperStep)
    return app


app = make_worker_app(load_settings())
