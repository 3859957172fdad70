"""havsim's job queue, job store and worker (Celery); imports ``solver``, never ``api``."""
