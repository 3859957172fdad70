"""The Celery application's configuration, shared by the API (which sends) and the worker.

Only the job id travels on the wire; the job store holds everything else, so Celery keeps no
results (``task_ignore_result``, no result backend). Late acks and a prefetch of one, so a
message is acknowledged only after its task ran and a worker holds at most the job it runs.
Redis broker: ``visibility_timeout`` above the hard time limit (checked in ``Settings.check``),
so Redis does not redeliver a task that may still be running. Embedded default: the filesystem
transport under ``HAVSIM_DATA_DIR/broker``; it loses a message whose worker dies after fetching
it, which is why the lease reaper (``worker.reaper``) requeues such jobs from the store.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from worker.config import Settings

TASK_NAME = "havsim.simulate"


def broker_options(settings: Settings) -> tuple[str, dict[str, Any]]:
    """Broker URL and transport options for the configured back end."""
    if settings.embedded:
        queue_dir, control_dir = settings.broker_dir / "queue", settings.broker_dir / "control"
        queue_dir.mkdir(parents=True, exist_ok=True)
        control_dir.mkdir(parents=True, exist_ok=True)
        return "filesystem://", {"data_folder_in": str(queue_dir), "data_folder_out": str(queue_dir),
                                 "control_folder": str(control_dir), "store_processed": False}
    return settings.redis_url or "", {"visibility_timeout": settings.visibility_timeout_s,
                                      "global_keyprefix": f"{settings.key_prefix}:celery:"}


def make_celery(settings: Settings) -> Celery:
    """A Celery app configured from the settings (no tasks registered: the API only sends)."""
    settings.check()
    url, options = broker_options(settings)
    app = Celery("havsim", set_as_current=False)
    app.conf.update(
        broker_url=url,
        broker_transport_options=options,
        broker_connection_retry_on_startup=True,
        result_backend=None,
        task_ignore_result=True,
        task_serializer="json",
        accept_content=["json"],
        task_default_queue=settings.queue,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        worker_concurrency=settings.worker_concurrency,
        task_soft_time_limit=settings.soft_time_limit_s,
        task_time_limit=settings.hard_time_limit_s,
        worker_hijack_root_logger=False,
    )
    return app


def enqueue(app: Celery, settings: Settings, job_id: str) -> None:
    """Hand a job to the broker: the job id is the task id and the only argument."""
    app.send_task(TASK_NAME, args=[job_id], task_id=job_id, queue=settings.queue, retry=True,
                  retry_policy={"max_retries": 2, "interval_start": 0.2, "interval_step": 0.5})
