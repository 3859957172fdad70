"""Service settings, read from ``HAVSIM_*`` environment variables (docs/service.md has the table).

One frozen dataclass is shared by the API, the worker and the store. ``HAVSIM_REDIS_URL`` picks
the back end: set, Redis is store and broker; unset, the embedded default (an SQLite store and
Celery's filesystem transport under ``HAVSIM_DATA_DIR``). The time limits are checked against
each other when the settings are loaded, so a worker whose broker would redeliver a message
while the first delivery may still be running refuses to start.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping


class ConfigError(ValueError):
    """The environment describes a configuration the service must not run with."""


def _float(env: Mapping[str, str], name: str, default: float) -> float:
    raw = env.get(name)
    if raw is None or raw == "":
        return default
    try:
        value = float(raw)
    except ValueError:
        raise ConfigError(f"{name}={raw!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise ConfigError(f"{name}={raw!r} must be a positive finite number")
    return value


def _int(env: Mapping[str, str], name: str, default: int) -> int:
    value = _float(env, name, float(default))
    if value != int(value):
        raise ConfigError(f"{name} must be a whole number, got {value}")
    return int(value)


@dataclass(frozen=True)
class Settings:
    """Every knob of the service; times in seconds, sizes in bytes."""

    redis_url: str | None = None
    data_dir: Path = Path(".havsim")
    api_keys: tuple[str, ...] = ()
    key_prefix: str = "havsim"
    lease_s: float = 60.0
    max_attempts: int = 3
    soft_time_limit_s: float = 3600.0
    hard_time_limit_s: float = 3900.0
    visibility_timeout_s: float = 7200.0
    reaper_interval_s: float = 10.0
    queued_resend_s: float = 1800.0
    heartbeat_ttl_s: float = 30.0
    retry_backoff_s: float = 5.0
    max_body_bytes: int = 64 * 1024 * 1024
    worker_concurrency: int = 1

    @property
    def embedded(self) -> bool:
        """True on the embedded default: SQLite store, filesystem broker."""
        return not self.redis_url

    @property
    def queue(self) -> str:
        """Celery queue of the simulation tasks (a file-name-safe name for the filesystem broker)."""
        return f"{self.key_prefix}.simulations"

    @property
    def sqlite_path(self) -> Path:
        return self.data_dir / "havsim.sqlite3"

    @property
    def broker_dir(self) -> Path:
        return self.data_dir / "broker"

    def check(self) -> "Settings":
        """Raise ConfigError unless soft < hard < visibility timeout and the lease is renewable."""
        if not self.soft_time_limit_s < self.hard_time_limit_s:
            raise ConfigError(f"HAVSIM_SOFT_TIME_LIMIT_S ({self.soft_time_limit_s}) must be below "
                              f"HAVSIM_HARD_TIME_LIMIT_S ({self.hard_time_limit_s})")
        if not self.visibility_timeout_s > self.hard_time_limit_s:
            raise ConfigError(f"HAVSIM_VISIBILITY_TIMEOUT_S ({self.visibility_timeout_s}) must exceed "
                              f"HAVSIM_HARD_TIME_LIMIT_S ({self.hard_time_limit_s}), or the broker "
                              "redelivers a task that may still be running")
        if not self.heartbeat_ttl_s > self.reaper_interval_s:
            raise ConfigError(f"HAVSIM_HEARTBEAT_TTL_S ({self.heartbeat_ttl_s}) must exceed "
                              f"HAVSIM_REAPER_INTERVAL_S ({self.reaper_interval_s}), the heartbeat period")
        if self.lease_s < 1.0:
            raise ConfigError(f"HAVSIM_LEASE_S ({self.lease_s}) must be at least 1 s")
        if not self.key_prefix.replace("-", "").replace("_", "").isalnum():
            raise ConfigError(f"HAVSIM_KEY_PREFIX={self.key_prefix!r}: letters, digits, '-' and '_' only")
        return self

    def with_(self, **changes: object) -> "Settings":
        """A copy with some fields changed, checked again."""
        return replace(self, **changes).check()


def load_settings(env: Mapping[str, str] | None = None) -> Settings:
    """Settings from the environment (``os.environ`` by default), checked."""
    env = os.environ if env is None else env
    keys = tuple(k.strip() for k in env.get("HAVSIM_API_KEYS", "").split(",") if k.strip())
    soft = _float(env, "HAVSIM_SOFT_TIME_LIMIT_S", Settings.soft_time_limit_s)
    hard = _float(env, "HAVSIM_HARD_TIME_LIMIT_S", soft + 300.0)
    return Settings(
        redis_url=env.get("HAVSIM_REDIS_URL") or None,
        data_dir=Path(env.get("HAVSIM_DATA_DIR") or ".havsim").expanduser().absolute(),
        api_keys=keys,
        key_prefix=env.get("HAVSIM_KEY_PREFIX") or Settings.key_prefix,
        lease_s=_float(env, "HAVSIM_LEASE_S", Settings.lease_s),
        max_attempts=_int(env, "HAVSIM_MAX_ATTEMPTS", Settings.max_attempts),
        soft_time_limit_s=soft,
        hard_time_limit_s=hard,
        visibility_timeout_s=_float(env, "HAVSIM_VISIBILITY_TIMEOUT_S", max(2 * hard, hard + 600.0)),
        reaper_interval_s=_float(env, "HAVSIM_REAPER_INTERVAL_S", Settings.reaper_interval_s),
        queued_resend_s=_float(env, "HAVSIM_QUEUED_RESEND_S", Settings.queued_resend_s),
        heartbeat_ttl_s=_float(env, "HAVSIM_HEARTBEAT_TTL_S", Settings.heartbeat_ttl_s),
        retry_backoff_s=_float(env, "HAVSIM_RETRY_BACKOFF_S", Settings.retry_backoff_s),
        max_body_bytes=_int(env, "HAVSIM_MAX_BODY_BYTES", Settings.max_body_bytes),
        worker_concurrency=_int(env, "HAVSIM_WORKER_CONCURRENCY", Settings.worker_concurrency),
    ).check()
