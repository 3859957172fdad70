"""The HTTP API (FastAPI, versioned under ``/v1``): ``create_app(settings)``.

Routes that touch the store or the broker are plain ``def`` (FastAPI runs them in its thread
pool), because the Redis, SQLite and Celery clients block. Every error is problem+json
(``api.problems``); a caller is a tenant (the hash of its API key) and sees only its own jobs:
another tenant's job id answers 404, exactly as an unknown one.
"""


import base64
import binascii
import csv
import hashlib
import inspect
import io
import json
import time
from contextlib import asynccontextmanager
from typing import Annotated, Any, AsyncIterator, Callable, Literal, get_args

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.routing import Match, Router
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api import problems
from api.problems import Problem, ProblemError
from api.schemas import (MAX_BATCH_SIZE, Batch, BatchCreate, Health, Job, JobPage, ParameterSetDetail, ParameterSetInfo,
                         Presets, Readiness, Transmissibility)
from solver import MODEL_VERSION, parameters
from solver.errors import SolverError
from solver.exposure.assessment import assess
from solver.exposure.cli import band_table_csv
from solver.exposure.csv_input import CsvInputError, csv_request
from solver.exposure.json_input import request_from_json
from solver.exposure.models import ExposureRequest, ExposureResult
from solver.request import LANDMARKS, MAX_FREQUENCIES, OUTPUT_POINTS, MeshSpec, Posture, SimulationRequest
from solver.result import PressureMap, SimulationResult
from worker.config import ConfigError, Settings, load_settings
from worker.queue import enqueue, make_celery
from worker.service import IdempotencyConflict, JobService
from worker.store import JobRecord, open_store

API_VERSION = "0.1.0"
IdempotencyKey = Annotated[str | None, Header(alias="Idempotency-Key", min_length=1, max_length=200,
                                              pattern=r"^[ -~]+$",
                                              description="Retries with the same key return the same job; "
                                                          "printable ASCII (a structured-field string, RFC 8941)")]


def _headers(**described: str) -> dict[str, Any]:
    """Response headers for the spec: ``Retry_After="..."`` declares ``Retry-After``."""
    return {name.replace("_", "-"): {"description": text, "schema": {"type": "string"}}
            for name, text in described.items()}


def _problem(description: str, headers: dict[str, Any] | None = None) -> dict[str, Any]:
    """An error response in the spec: a Problem (RFC 9457) served as application/problem+json."""
    return {"description": description, **({"headers": headers} if headers else {}),
            "content": {problems.PROBLEM_JSON: {"schema": {"$ref": "#/components/schemas/Problem"}}}}


_UNAUTHORIZED: dict[int | str, dict[str, Any]] = {
    401: _problem("No or an unknown API key", _headers(WWW_Authenticate="The scheme to authenticate with: Bearer"))}
"""What every /v1 route can answer (each authenticates the caller)."""
_COMMON: dict[int, dict[str, Any]] = {
    404: _problem("No such job or batch of the caller's"),
    409: _problem("The job has not succeeded (yet)"),
    422: _problem("The request does not validate; `errors` names each field"),
    503: _problem("The job store did not answer", _headers(Retry_After="Seconds to wait before sending again"))}
_ATTACHMENT = _headers(Content_Disposition="attachment; the file name to save it as")


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The common problems among those a route can answer (``_COMMON``, by status): the spec
    declares only what a route answers, 503 only where it reads the store, 422 where it validates."""
    return {code: _COMMON[code] for code in codes}


def _submitted(what: str) -> dict[str, Any]:
    """Headers of a submission's answer (202, and 200 for a replay or a stored twin)."""
    return _headers(Location=f"The {what}'s URL",
                    Idempotent_Replayed="'true' when this answers a retry with the same Idempotency-Key")


def tenant_of(api_key: str) -> str:
    """The tenant an API key stands for: a hash, so keys are never stored."""
    return hashlib.sha256(api_key.encode()).hexdigest()[:32]


class BodyLimit:
    """ASGI middleware: a request body over ``max_bytes`` is a 413 problem before any parsing.

    Before answering it reads and discards the rest of the body, up to ``max_bytes`` more (as nginx
    discards a rejected body): a server that closes with unread data on the socket resets the
    connection, and the client then sees a failed write or a reset instead of the 413. A body
    declared larger still, or sent with ``Expect: 100-continue`` (never sent, since the 413 answers
    before any 100), is rejected at once.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes
        self.drain_bytes = 2 * max_bytes          # the most of a rejected body read before the 413

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "DELETE", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            if int(declared) <= self.drain_bytes and headers.get(b"expect", b"").lower() != b"100-continue":
                await self._drain(receive, 0)
            await self._reject(send, int(declared))
            return
        chunks, total, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            total += len(chunk)
            more = message.get("more_body", False)
            if total > self.max_bytes:
                if more:
                    await self._drain(receive, total)
                await self._reject(send, None)
                return
            chunks.append(chunk)
        body, replayed = b"".join(chunks), False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)

    async def _drain(self, receive: Receive, total: int) -> None:
        """Read and drop the body's remaining messages while ``total`` stays within ``drain_bytes``."""
        while total <= self.drain_bytes:
            message = await receive()
            total += len(message.get("body", b""))
            if message["type"] == "http.disconnect" or not message.get("more_body", False):
                return

    async def _reject(self, send: Send, size: int | None) -> None:
        body = problems.body_too_large(self.max_bytes, size)
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", problems.PROBLEM_JSON.encode()),
                                (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})


class Authenticate:
    """ASGI middleware: a request under ``prefix`` is a 401 unless it carries a configured API key,
    before anything reads its body (a route dependency runs after FastAPI has parsed the body, so a
    caller without a key was told its body was malformed, 422, or not JSON, 415). The tenant
    goes in the request's state."""

    def __init__(self, app: ASGIApp, prefix: str, tenants: set[str], bearer: HTTPBearer) -> None:
        self.app, self.prefix, self.tenants, self.bearer = app, prefix, tenants, bearer

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(self.prefix):
            creds = await self.bearer(Request(scope))
            tenant = None if creds is None else tenant_of(creds.credentials)
            if tenant not in self.tenants:
                answer = problems.problem_response(401, "unauthorized", "send 'Authorization: Bearer <API key>' "
                                                   "with a configured key", scope["path"],
                                                   {"WWW-Authenticate": "Bearer"})
                await answer(scope, receive, send)
                return
            scope.setdefault("state", {})["tenant"] = tenant
        await self.app(scope, receive, send)


class Methods:
    """ASGI middleware for the methods FastAPI's routing leaves out (RFC 9110 9.3.2, 9.3.7, 15.5.6):
    HEAD is answered as GET without the body (a FastAPI route takes only the methods it names),
    OPTIONS with 204 and ``Allow``, and a method the path does not take with a 405 whose ``Allow``
    names every method of the path (Starlette's names the first route of the path it finds: GET
    for a job, which takes DELETE too)."""

    def __init__(self, app: ASGIApp, routers: tuple[Router, ...]) -> None:
        self.app, self.routers = app, routers

    def _methods(self, scope: Scope) -> set[str]:
        """The methods the routes of the request's path take (none for an unknown path). Each
        router's own routes: an included router is listed in the app's as one entry without methods."""
        routes = [r for router in self.routers for r in router.routes if getattr(r, "methods", None)]
        return {m for route in routes if route.matches(scope)[0] != Match.NONE for m in route.methods}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        methods = self._methods(scope) if scope["type"] == "http" else set()
        if not methods or scope["method"] in methods:
            await self.app(scope, receive, send)
        elif scope["method"] == "HEAD" and "GET" in methods:
            await self.app({**scope, "method": "GET"}, receive, _headers_only(send))
        else:
            allow = ", ".join(sorted(methods | {"OPTIONS"} | ({"HEAD"} if "GET" in methods else set())))
            answer = Response(status_code=204, headers={"Allow": allow}) if scope["method"] == "OPTIONS" else \
                problems.problem_response(405, "method-not-allowed", f"{scope['method']} is not a method of "
                                          f"{scope['path']}; it takes {allow}", scope["path"], {"Allow": allow})
            await answer(scope, receive, send)


def _headers_only(send: Send) -> Send:
    """``send`` with every body chunk emptied: a HEAD answer has the headers of its GET's."""

    async def headers_only(message: Message) -> None:
        await send({**message, "body": b""} if message["type"] == "http.response.body" else message)

    return headers_only


def _without_default_422(spec: dict[str, Any]) -> dict[str, Any]:
    """``spec`` without the 422 FastAPI declares for every route with a parameter: a job's or a
    set's id in the path never fails validation (an unknown one is a 404), and routes that do
    validate declare their 422 as a problem."""
    for operation in (op for ops in spec["paths"].values() for op in ops.values()):
        if "application/json" in operation["responses"].get("422", {}).get("content", {}):
            del operation["responses"]["422"]
    for name in ("HTTPValidationError", "ValidationError"):
        spec["components"]["schemas"].pop(name, None)
    return spec


def _encode_cursor(seq: int) -> str:
    return base64.urlsafe_b64encode(f"seq:{seq}".encode()).decode().rstrip("=")


def _decode_cursor(cursor: str) -> int:
    try:
        text = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode()
        kind, _, seq = text.partition(":")
        if kind != "seq" or not (seq.isascii() and seq.isdigit()) or int(seq) >= 2**63:
            raise ValueError(text)
        return int(seq)
    except (ValueError, binascii.Error, UnicodeDecodeError):
        raise ProblemError(422, "validation-error", "cursor: not a cursor this API returned",
                           errors=[{"field": "cursor", "loc": ["query", "cursor"], "message": "not a cursor this API returned",
                                    "error_type": "invalid_cursor", "bound": None}]) from None


def _transmissibility_csv(harmonic: dict[str, Any]) -> str:
    """One row per frequency: frequency_hz, then <point>_<x|y|z|rss> for every output point."""
    points = harmonic["points"]
    header = ["frequency_hz"] + [f"{p}_{a}" for p in points for a in ("x", "y", "z", "rss")]
    columns = [harmonic["frequencies_hz"]] + [points[p]["transmissibility"][a] for p in points
                                              for a in ("x", "y", "z", "rss")]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(zip(*columns))
    return out.getvalue()


CSV_MEDIA_TYPES = ("text/csv", "application/csv", "text/tab-separated-values", "text/plain")
"""Bodies of these types are one task's time history (``solver.exposure.csv_input``)."""
_EXPOSURE_BODY = {"required": True, "content": {
    "application/json": {"schema": {"$ref": "#/components/schemas/ExposureRequest"}},
    "text/csv": {"schema": {"type": "string"}, "example": "time [s],x [m/s^2],y [m/s^2],z [m/s^2]\n"
                 "0.00000,0.12,-0.40,9.87\n0.00025,0.98,-1.02,10.31\n"}}}


def _csv_only(description: str) -> Any:
    """A query parameter of a text/csv upload (the task's parameters; none with JSON)."""
    return Query(description=f"text/csv only: {description}")


def _component_schemas(*models: type[BaseModel]) -> dict[str, Any]:
    """Component schemas of models no route names to FastAPI, with the models they use: the
    exposure route reads its raw body, and problems are referred to by ``_problem``."""
    out: dict[str, Any] = {}
    for model in models:
        schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
        out.update(schema.pop("$defs", {}))
        out[model.__name__] = schema
    return out


def _quality(accept: str, media_type: str) -> float:
    """The q-value ``accept`` gives ``media_type`` (RFC 9110 12.5.1): its most specific match
    (``type/sub``, then ``type/*``, then ``*/*``); 1 when there is no header, 0 when nothing matches."""
    if not accept.strip():
        return 1.0
    kind = media_type.split("/")[0]
    best: tuple[int, float] = (-1, 0.0)
    for entry in accept.split(","):
        name, *params = (part.strip() for part in entry.split(";"))
        rank = {media_type: 2, f"{kind}/*": 1, "*/*": 0}.get(name.lower())
        if rank is None or rank < best[0]:
            continue
        q = next((p[2:] for p in params if p.lower().startswith("q=")), "1")
        try:
            best = (rank, min(max(float(q), 0.0), 1.0))
        except ValueError:
            continue
    return best[1]


def _wants_csv(request: Request) -> bool:
    """CSV if the client prefers text/csv to application/json, or ranks them alike and names
    text/csv (``*/*`` alone is JSON); 406 if it accepts neither."""
    accept = request.headers.get("accept", "")
    csv_q, json_q = _quality(accept, "text/csv"), _quality(accept, "application/json")
    if csv_q == json_q == 0.0:
        raise ProblemError(406, "not-acceptable", f"Accept {accept!r}: this resource is served as "
                                                  "application/json or text/csv")
    return csv_q > json_q or (csv_q == json_q and "text/csv" in accept.lower())


def _euler(text: str | None) -> dict[str, float] | None:
    """``sensor_euler_deg=ALPHA,BETA,GAMMA`` as the model's mapping."""
    if text is None:
        return None
    try:
        angles = [float(v) for v in text.split(",")]
    except ValueError:
        angles = []
    if len(angles) != 3:
        raise RequestValidationError([{"loc": ("query", "sensor_euler_deg"), "type": "euler_angles",
                                       "msg": "give three angles ALPHA,BETA,GAMMA in degrees, e.g. 0,0,90"}])
    return dict(zip(("alpha", "beta", "gamma"), angles))


def _csv_locations(error: CsvInputError) -> RequestValidationError:
    """CSV errors located in the body (``csv`` line and column) or in the query parameters."""
    return RequestValidationError([{**e, "loc": ("body", *e["loc"]) if e["loc"][:1] == ("csv",)
                                    else ("query", *e["loc"])} for e in error.errors()])


def _assess_exposure(read: Callable[[], ExposureRequest]) -> ExposureResult:
    """Read (and validate) the request, then assess it; errors as 422 problems."""
    try:
        body = read()
    except CsvInputError as exc:
        raise _csv_locations(exc) from None
    except ValidationError as exc:
        raise RequestValidationError([{**e, "loc": ("body", *e["loc"])}
                                      for e in exc.errors(include_url=False, include_input=False)]) from None
    try:
        return assess(body)
    except SolverError as exc:
        raise ProblemError(422, exc.problem_type, exc.message, stage=exc.stage) from None


def _media_type(request: Request, default: str = "") -> str:
    """The request's Content-Type without parameters, lower case."""
    return request.headers.get("content-type", default).split(";")[0].strip().lower()


def _is_json(media: str) -> bool:
    return media == "application/json" or media.endswith("+json")


def json_body(request: Request) -> None:
    """A route that takes a JSON body answers any other Content-Type, or none, with 415 (FastAPI
    would read such a body as bytes and report a 422 about a 'dictionary')."""
    media = _media_type(request)
    if not _is_json(media):
        raise ProblemError(415, "unsupported-media-type", f"Content-Type {media!r}: send the request as "
                                                          "application/json")


def broker_ping(app_celery: Any) -> None:
    """Raise unless the broker accepts a connection (Redis: the channel pings the server)."""
    with app_celery.connection_for_write() as conn:
        conn.ensure_connection(max_retries=1, timeout=2)
        conn.channel().close()


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API over the store and broker the settings choose; refuses to start without API keys."""
    settings = (settings or load_settings()).check()
    if not settings.api_keys:
        raise ConfigError("HAVSIM_API_KEYS is empty: set comma-separated bearer tokens "
                          "(`havsim serve` makes one when unset)")
    store = open_store(settings)
    celery = make_celery(settings)
    service = JobService(store, lambda job_id: enqueue(celery, settings, job_id))
    tenants = {tenant_of(k) for k in settings.api_keys}
    bearer = HTTPBearer(auto_error=False, description="An API key from HAVSIM_API_KEYS")

    def tenant(request: Request, _: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]) -> str:
        """The caller's tenant, which ``Authenticate`` found (``bearer`` declares the scheme in the spec)."""
        return str(request.state.tenant)

    Tenant = Annotated[str, Depends(tenant)]

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        store.close()

    app = FastAPI(title="havsim", version=API_VERSION, lifespan=lifespan,
                  description="Hand-arm vibration simulation service: submit a simulation request, poll the "
                              "job, fetch the result document, pressure map, transmissibility and VTU model.")
    problems.install(app)
    v1 = APIRouter(prefix="/v1", responses=_UNAUTHORIZED)
    app.add_middleware(Authenticate, prefix=f"{v1.prefix}/", tenants=tenants, bearer=bearer)
    app.add_middleware(Methods, routers=(app.router, v1))
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)

    def owned(tenant_id: str, job_id: str) -> JobRecord:
        job = store.get_owned(tenant_id, job_id)
        if job is None:
            raise ProblemError(404, "not-found", f"no simulation {job_id}")
        return job

    def result_of(tenant_id: str, job_id: str) -> str:
        job = owned(tenant_id, job_id)
        doc = store.result(job_id) if job.status == "succeeded" else None
        if doc is None:
            raise ProblemError(409, "result-not-ready", f"the job is {job.status}; a result exists once it succeeded",
                               job_status=job.status,
                               error=None if job.error is None else problems.job_problem(job.error))
        return doc

    def section(tenant_id: str, job_id: str, analysis: Literal["grip", "harmonic"]) -> dict[str, Any]:
        block = json.loads(result_of(tenant_id, job_id)).get(analysis)
        if block is None:
            raise ProblemError(404, "not-computed", f"the request of job {job_id} did not include the "
                                                    f"'{analysis}' analysis")
        return block

    @v1.post("/simulations", status_code=202, response_model=Job, summary="Submit a simulation",
             responses={**_errors(422, 503), 202: {"headers": _submitted("job")},
                        200: {"model": Job, "description": "Idempotent replay, or an identical request's stored result",
                              "headers": _submitted("job")},
                        409: _problem("The Idempotency-Key was used with another request"),
                        413: _problem("The body is larger than the service accepts"),
                        415: _problem("The body is not JSON")}, dependencies=[Depends(json_body)])
    def submit(body: SimulationRequest, response: Response, tenant_id: Tenant,
               idempotency_key: IdempotencyKey = None) -> Job:
        try:
            sub = service.submit(tenant_id, body, idempotency_key)
        except IdempotencyConflict as exc:
            raise ProblemError(409, "idempotency-key-reused", str(exc)) from None
        response.headers["Location"] = f"/v1/simulations/{sub.job.id}"
        if not sub.created:
            response.status_code = 200
        if sub.replayed:
            response.headers["Idempotent-Replayed"] = "true"
        return Job.of(sub.job, deduplicated=sub.deduplicated)

    @v1.get("/simulations", response_model=JobPage, summary="List the caller's jobs, newest first",
            responses=_errors(422, 503))
    def list_jobs(tenant_id: Tenant,
                  status: Annotated[Literal["queued", "running", "succeeded", "failed", "cancelled"] | None,
                                    Query(description="Only jobs in this status")] = None,
                  cursor: Annotated[str | None, Query(description="next_cursor of the previous page")] = None,
                  limit: Annotated[int, Query(ge=1, le=100)] = 20) -> JobPage:
        before = None if cursor is None else _decode_cursor(cursor)
        jobs = store.list_jobs(tenant_id, status, before, limit + 1)
        more = len(jobs) > limit
        jobs = jobs[:limit]
        return JobPage(items=[Job.of(j) for j in jobs], next_cursor=_encode_cursor(jobs[-1].seq) if more else None)

    @v1.get("/simulations/{job_id}", response_model=Job, summary="Job status, progress and timestamps",
            responses=_errors(404, 503))
    def get_job(job_id: str, tenant_id: Tenant) -> Job:
        return Job.of(owned(tenant_id, job_id))

    @v1.delete("/simulations/{job_id}", status_code=204, summary="Cancel a queued or running job, or delete a finished one",
               responses={**_errors(404, 503), 200: {"model": Job, "description": "Cancelled (queued job), or unchanged"},
                          202: {"model": Job, "description": "Running job flagged; the worker stops at its next check"}})
    def delete_job(job_id: str, tenant_id: Tenant) -> Response:
        outcome = service.cancel_or_delete(tenant_id, job_id)
        if outcome is None:
            raise ProblemError(404, "not-found", f"no simulation {job_id}")
        kind, job = outcome
        if kind == "deleted":
            return Response(status_code=204)
        return JSONResponse(Job.of(job).model_dump(mode="json"), status_code=202 if kind == "cancelling" else 200)

    @v1.get("/simulations/{job_id}/result", summary="The whole result document",
            responses={**_errors(404, 409, 503), 200: {"model": SimulationResult}})
    def get_result(job_id: str, tenant_id: Tenant) -> Response:
        return Response(result_of(tenant_id, job_id), media_type="application/json")

    @v1.get("/simulations/{job_id}/pressure-map", response_model=PressureMap,
            summary="Contact pressure on the unrolled handle",
            responses=_errors(404, 409, 503))
    def get_pressure_map(job_id: str, tenant_id: Tenant) -> dict[str, Any]:
        return section(tenant_id, job_id, "grip")["pressure_map"]

    @v1.get("/simulations/{job_id}/transmissibility", summary="Transmissibility per output point (JSON or CSV)",
            responses={**_errors(409, 503),
                       200: {"model": Transmissibility, "content": {"text/csv": {"schema": {"type": "string"}}},
                             "description": "JSON; with Accept: text/csv one row per frequency, an attachment",
                             "headers": _ATTACHMENT},
                       404: _problem("No such job, or its request had no harmonic step"),
                       406: _problem("Neither application/json nor text/csv is acceptable")})
    def get_transmissibility(job_id: str, tenant_id: Tenant, request: Request) -> Response:
        harmonic = section(tenant_id, job_id, "harmonic")
        if _wants_csv(request):
            return Response(_transmissibility_csv(harmonic), media_type="text/csv",
                            headers={"Content-Disposition": f'attachment; filename="{job_id}-transmissibility.csv"'})
        return Response(Transmissibility.of(harmonic).model_dump_json(), media_type="application/json")

    @v1.get("/simulations/{job_id}/model.vtu", summary="The deformed model for ParaView (VTK XML unstructured grid)",
            response_class=Response,
            responses={**_errors(404, 409, 503),
                       200: {"content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
                             "description": "The VTU file, an attachment", "headers": _ATTACHMENT}})
    def get_vtu(job_id: str, tenant_id: Tenant) -> Response:
        result_of(tenant_id, job_id)
        data = store.artifact(job_id, "model.vtu")
        if data is None:
            raise ProblemError(404, "not-found", f"job {job_id} has no model.vtu")
        return Response(data, media_type="application/octet-stream",
                        headers={"Content-Disposition": f'attachment; filename="{job_id}.vtu"'})

    @v1.post("/batches", status_code=202, response_model=Batch, summary="Submit many simulations at once",
             responses={**_errors(422, 503), 202: {"headers": _submitted("batch")},
                        200: {"model": Batch, "description": "Idempotent replay", "headers": _submitted("batch")},
                        409: _problem("The Idempotency-Key was used with another request"),
                        413: _problem("The body is larger than the service accepts"),
                        415: _problem("The body is not JSON")}, dependencies=[Depends(json_body)])
    def submit_batch(body: BatchCreate, response: Response, tenant_id: Tenant,
                     idempotency_key: IdempotencyKey = None) -> Batch:
        try:
            sub = service.submit_batch(tenant_id, body.requests, idempotency_key)
        except IdempotencyConflict as exc:
            raise ProblemError(409, "idempotency-key-reused", str(exc)) from None
        response.headers["Location"] = f"/v1/batches/{sub.batch.id}"
        if not sub.created:
            response.status_code = 200
            response.headers["Idempotent-Replayed"] = "true"
        return Batch.of(sub.batch, [store.get_owned(tenant_id, j) for j in sub.batch.job_ids])

    @v1.get("/batches/{batch_id}", response_model=Batch, summary="A batch's jobs, reported together",
            responses=_errors(404, 503))
    def get_batch(batch_id: str, tenant_id: Tenant) -> Batch:
        batch = store.get_batch(batch_id)
        if batch is None or batch.tenant != tenant_id:
            raise ProblemError(404, "not-found", f"no batch {batch_id}")
        return Batch.of(batch, [store.get_owned(tenant_id, j) for j in batch.job_ids])

    @v1.get("/presets", response_model=Presets, summary="Postures, parameter sets and output points")
    def presets(tenant_id: Tenant) -> Presets:
        sets = [parameters.load_set(n) for n in parameters.available_sets()]
        return Presets(model_version=MODEL_VERSION,
                       postures=list(get_args(Posture.model_fields["preset"].annotation)),
                       parameter_sets=[ParameterSetInfo(name=s.name, version=s.version, description=s.description)
                                       for s in sets],
                       output_points=list(OUTPUT_POINTS), landmarks=list(LANDMARKS),
                       mesh_resolutions=list(get_args(MeshSpec.model_fields["resolution"].annotation)),
                       analyses=["grip", "harmonic"], max_frequencies=MAX_FREQUENCIES,
                       max_batch_size=MAX_BATCH_SIZE)

    @v1.get("/parameter-sets/{name}", response_model=ParameterSetDetail,
            summary="A parameter set's values, sources and the range of each parameter",
            responses={404: _problem("No parameter set of that name")})
    def parameter_set(name: str, tenant_id: Tenant) -> ParameterSetDetail:
        if name not in parameters.available_sets():
            raise ProblemError(404, "not-found", f"no parameter set {name!r}; available: {parameters.available_sets()}")
        pset = parameters.load_set(name)
        return ParameterSetDetail(name=pset.name, version=pset.version, description=pset.description,
                                  sources=pset.sources, parameters=pset.parameters.model_dump(),
                                  ranges=parameters.ranges())

    @v1.post("/exposure", response_model=ExposureResult, summary="Daily exposure A(8) per ISO 5349-1 (synchronous)",
             description="Body: an ExposureRequest as JSON, or one task's measured time history as CSV "
                         "(Content-Type: text/csv) with the task's parameters as query parameters: duration_h "
                         "(required), name, sampling_rate_hz (unless the file has a time column), "
                         "sensor_euler_deg=ALPHA,BETA,GAMMA, lowest_band_hz, highest_band_hz, and x_column, "
                         "y_column, z_column, time_column for header names that are not recognised "
                         "(docs/exposure.md).",
             openapi_extra={"requestBody": _EXPOSURE_BODY},
             responses={**_errors(422),
                        200: {"content": {"application/json": {}, "text/csv": {"schema": {"type": "string"}}},
                              "description": "The assessment; with Accept: text/csv the band tables, an attachment",
                              "headers": _ATTACHMENT},
                        406: _problem("Neither application/json nor text/csv is acceptable"),
                        413: _problem("The body is larger than the service accepts"),
                        415: _problem("The body is neither JSON nor CSV")})
    async def exposure(
            request: Request, tenant_id: Tenant,
            name: Annotated[str | None, _csv_only("task name (default 'task')")] = None,
            duration_h: Annotated[float | None, _csv_only("the task's daily exposure time, h (required)")] = None,
            sampling_rate_hz: Annotated[float | None, _csv_only("Hz; default: from the file's time column")] = None,
            sensor_euler_deg: Annotated[str | None, _csv_only("sensor angles ALPHA,BETA,GAMMA, deg, Eq. (4)")] = None,
            lowest_band_hz: Annotated[float | None, _csv_only("lowest band, <= 6.3 (default)")] = None,
            highest_band_hz: Annotated[float | None, _csv_only("highest band, >= 1250 (default)")] = None,
            x_column: Annotated[str | None, _csv_only("header of the x column, if unrecognised")] = None,
            y_column: Annotated[str | None, _csv_only("header of the y column, if unrecognised")] = None,
            z_column: Annotated[str | None, _csv_only("header of the z column, if unrecognised")] = None,
            time_column: Annotated[str | None, _csv_only("header of the time column, if unrecognised")] = None,
    ) -> Response:
        as_csv = _wants_csv(request)  # a 406 before the body is read and assessed
        body = await request.body()
        media = _media_type(request, default="application/json")
        given = dict(request.query_params)
        if media in CSV_MEDIA_TYPES:
            declared = set(inspect.signature(exposure).parameters) - {"request", "tenant_id"}
            unknown = sorted(set(given) - declared)
            if unknown:
                raise RequestValidationError([{"loc": ("query", name), "type": "extra_forbidden",
                                               "msg": "not a parameter of a text/csv time history"}
                                              for name in unknown])
            columns = {r: c for r, c in (("x", x_column), ("y", y_column), ("z", z_column), ("time", time_column))
                       if c is not None}
            bands = {k: v for k, v in (("lowest_band_hz", lowest_band_hz), ("highest_band_hz", highest_band_hz))
                     if v is not None}
            task = {"name": name or "task", "duration_h": duration_h, "sampling_rate_hz": sampling_rate_hz,
                    "sensor_euler_deg": _euler(sensor_euler_deg), "columns": columns, **bands}
            result = await run_in_threadpool(_assess_exposure, lambda: csv_request(body, **task))
        elif _is_json(media):
            if given:
                raise RequestValidationError([{"loc": ("query", next(iter(given))), "type": "extra_forbidden",
                                               "msg": "query parameters describe the task of a text/csv time "
                                                      "history; a JSON request carries them in its tasks"}])
            result = await run_in_threadpool(_assess_exposure, lambda: request_from_json(body))
        else:
            raise ProblemError(415, "unsupported-media-type", f"Content-Type {media!r}: send application/json "
                                                              "(an ExposureRequest) or text/csv (a time history)")
        if as_csv:
            return Response(band_table_csv(result), media_type="text/csv",
                            headers={"Content-Disposition": 'attachment; filename="exposure-bands.csv"'})
        return Response(result.model_dump_json(), media_type="application/json")

    app.include_router(v1)
    generate_openapi = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            _without_default_422(generate_openapi())["components"]["schemas"].update(
                _component_schemas(ExposureRequest, Problem))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]

    @app.get("/healthz", response_model=Health, summary="The API process is up")
    def healthz() -> Health:
        return Health(status="ok")

    @app.get("/readyz", response_model=Readiness, summary="Store and broker reachable, a worker alive",
             responses={503: _problem("Store or broker unreachable, or no live worker")})
    def readyz() -> Readiness:
        checks: dict[str, str] = {}
        for name, probe in (("store", store.ping), ("broker", lambda: broker_ping(celery))):
            try:
                probe()
                checks[name] = "ok"
            except Exception as exc:
                checks[name] = f"unreachable: {type(exc).__name__}: {exc}"
        workers = store.live_workers(time.time() - settings.heartbeat_ttl_s) if checks["store"] == "ok" else 0
        if checks["store"] != "ok" or checks["broker"] != "ok" or workers == 0:
            raise ProblemError(503, "not-ready", f"store {checks['store']}; broker {checks['broker']}; "
                                                 f"{workers} live worker(s)", checks=checks, workers=workers)
        return Readiness(status="ready", store=checks["store"], broker=checks["broker"], workers=workers)

    app.state.settings, app.state.store = settings, store
    return app
