"""RFC 9457 problem details: every error the API answers is ``application/problem+json``.

Problem types are URNs ``urn:havsim:problem:<slug>``. Validation problems (422, and 413 for a
body over the size limit) carry ``errors``: one entry per offending field with its dotted path
(``field``), the raw location (``loc``), the message, pydantic's error type and the bound that
was violated (``bound``, e.g. ``{"gt": 0.0}`` or ``{"max_length": 2000}``). A job that failed
carries the solver's problem object (type, stage, message) in the same shape.
"""

from __future__ import annotations

import json
import logging
import math
import sqlite3
from typing import Any, Sequence

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
import redis
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM_JSON = "application/problem+json"
log = logging.getLogger("havsim.api")

TITLES = {
    "validation-error": "The request is not valid",
    "body-too-large": "The request body is too large",
    "unauthorized": "Missing or unknown API key",
    "not-found": "No such resource",
    "method-not-allowed": "Method not allowed",
    "not-acceptable": "Not acceptable",
    "unsupported-media-type": "Unsupported Content-Type",
    "result-not-ready": "The job has no result (yet)",
    "not-computed": "The job's request did not ask for this analysis",
    "idempotency-key-reused": "Idempotency-Key reused with a different request",
    "not-ready": "The service is not ready",
    "store-unavailable": "The job store is unavailable",
    "internal-error": "Internal error",
    "http-error": "HTTP error",
    "invalid-model": "The request describes a model that cannot be built",
    "meshing-failed": "Meshing failed",
    "not-converged": "A solve did not converge",
    "accuracy-not-met": "The reduced model could not meet its error bound",
    "cancelled": "The job was cancelled",
    "solver-error": "The solver could not compute a result",
    "worker-lost": "The worker running the job stopped",
    "attempts-exhausted": "The job failed on every attempt",
    "time-limit-exceeded": "The job ran longer than its time limit",
    "invalid-request": "The stored request is no longer valid",
}
_STATUS_SLUGS = {401: "unauthorized", 404: "not-found", 405: "method-not-allowed", 406: "not-acceptable",
                 413: "body-too-large", 422: "validation-error"}


def problem_type(slug: str) -> str:
    return f"urn:havsim:problem:{slug}"


class FieldError(BaseModel):
    field: str = Field(description="Dotted path of the offending field, e.g. harmonic.frequencies_hz")
    loc: list[str | int]
    message: str
    error_type: str
    bound: dict[str, Any] | None = Field(None, description="The violated constraint, e.g. {'gt': 0.0}")


class Problem(BaseModel):
    """RFC 9457 problem details; extension members allowed."""

    model_config = ConfigDict(extra="allow")

    type: str
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[FieldError] | None = None


class ProblemError(Exception):
    """Raise from a route to answer with a problem."""

    def __init__(self, status: int, slug: str, detail: str, headers: dict[str, str] | None = None,
                 **extensions: Any) -> None:
        super().__init__(detail)
        self.status, self.slug, self.detail, self.headers, self.extensions = status, slug, detail, headers, extensions


def problem_body(status: int, slug: str, detail: str | None, instance: str | None = None,
                 **extensions: Any) -> dict[str, Any]:
    body = {"type": problem_type(slug), "title": TITLES.get(slug, slug), "status": status,
            "detail": detail, "instance": instance}
    body.update({k: v for k, v in extensions.items() if v is not None})
    return body


def problem_response(status: int, slug: str, detail: str | None, instance: str | None = None,
                     headers: dict[str, str] | None = None, **extensions: Any) -> JSONResponse:
    return JSONResponse(problem_body(status, slug, detail, instance, **extensions), status_code=status,
                        media_type=PROBLEM_JSON, headers=headers)


def job_problem(error: dict[str, Any]) -> dict[str, Any]:
    """A job's stored error ({type, stage, message, ...}) as an RFC 9457 problem object; the
    error of the last attempt that ``attempts-exhausted`` carries (``last_error``) likewise."""
    slug = str(error.get("type", "solver-error"))
    extra = {k: job_problem(v) if k == "last_error" and isinstance(v, dict) else v
             for k, v in error.items() if k not in ("type", "message")}
    return {"type": problem_type(slug), "title": TITLES.get(slug, slug), "detail": error.get("message"), **extra}


def _jsonable(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (str, int, bool)) or value is None:
        return True
    if isinstance(value, (list, tuple)):
        return len(value) <= 20 and all(_jsonable(v) for v in value)
    return False


def field_errors(errors: Sequence[Any]) -> list[FieldError]:
    """Pydantic/FastAPI errors as FieldError entries, with the bound taken from the error context."""
    out = []
    for e in errors:
        loc = [x if isinstance(x, int) else str(x) for x in e.get("loc", ())]
        path = loc[1:] if loc and loc[0] in ("body", "query", "header", "path") else loc
        if e.get("type") == "json_invalid":  # loc is ("body", character offset): the body is at fault
            path = []
        ctx = {k: v for k, v in (e.get("ctx") or {}).items() if _jsonable(v)}
        out.append(FieldError(field=".".join(str(p) for p in path) or (str(loc[0]) if loc else "body"),
                              loc=loc, message=str(e.get("msg", "")), error_type=str(e.get("type", "")),
                              bound=ctx or None))
    return out


def unreadable_body(cause: Exception) -> FieldError:
    """The body FastAPI could not read as JSON though it parses (a number of more than 4300 digits,
    bytes that are not UTF-8, nesting deeper than the recursion limit): FastAPI answers 400; it is
    the same client error as malformed JSON, a 422 on the body."""
    return FieldError(field="body", loc=["body"], message=f"the body cannot be read as JSON: {type(cause).__name__}",
                      error_type="json_invalid")


def validation_response(errors: list[FieldError], instance: str | None, status: int = 422,
                        slug: str = "validation-error") -> JSONResponse:
    detail = "; ".join(f"{e.field}: {e.message}" for e in errors)
    return problem_response(status, slug, detail, instance, errors=[e.model_dump() for e in errors])


def body_too_large(limit: int, size: int | None) -> bytes:
    """The 413 problem as bytes (sent by the ASGI middleware, outside FastAPI)."""
    got = f"{size} bytes" if size is not None else f"more than {limit} bytes"
    err = FieldError(field="body", loc=["body"], message=f"the request body has {got}; the limit is {limit} bytes",
                     error_type="too_large", bound={"max_bytes": limit})
    body = problem_body(413, "body-too-large", err.message, errors=[err.model_dump()])
    return json.dumps(body).encode()


STORE_UNAVAILABLE: tuple[type[Exception], ...] = (
    redis.exceptions.ConnectionError, redis.exceptions.TimeoutError,  # BusyLoadingError: a ConnectionError
    redis.exceptions.ReadOnlyError, redis.exceptions.OutOfMemoryError,  # a replica; noeviction at maxmemory
    redis.exceptions.TryAgainError, redis.exceptions.ClusterDownError,  # MasterDownError: a ClusterDownError
    sqlite3.OperationalError)
"""Store errors that say the store cannot serve now (503 with Retry-After), not that a request or
the code is wrong: a full Redis (docker-compose.yml's ``noeviction``) and a replica left behind by a
failover refuse writes with OOM and READONLY replies."""


async def _store_down(request: Request, exc: Exception) -> JSONResponse:
    log.error("store unavailable on %s: %s", request.url.path, exc)
    return problem_response(503, "store-unavailable", f"the job store did not answer: {type(exc).__name__}",
                            request.url.path, {"Retry-After": "5"})


def install(app: FastAPI) -> None:
    """Register the handlers that turn every error into problem+json."""

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        return validation_response(field_errors(exc.errors()), request.url.path)

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(exc.status, exc.slug, exc.detail, request.url.path, exc.headers, **exc.extensions)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400 and isinstance(exc.__cause__, (ValueError, RecursionError)):
            return validation_response([unreadable_body(exc.__cause__)], request.url.path)
        slug = _STATUS_SLUGS.get(exc.status_code, "internal-error" if exc.status_code >= 500 else "http-error")
        return problem_response(exc.status_code, slug, str(exc.detail), request.url.path,
                                dict(exc.headers or {}))

    for unavailable in STORE_UNAVAILABLE:
        app.add_exception_handler(unavailable, _store_down)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s", request.url.path)
        return problem_response(500, "internal-error", f"{type(exc).__name__}", request.url.path)
