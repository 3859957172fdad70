"""Response and request bodies of the API (the simulation request itself is ``solver.request``)."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from api.problems import job_problem
from solver.request import SimulationRequest
from solver.result import PointTransmissibility
from worker.store import BatchRecord, JobRecord, JobStatus

MAX_BATCH_SIZE = 100
"""Most requests one batch may carry."""


def _time(t: float | None) -> datetime | None:
    return None if t is None else datetime.fromtimestamp(t, tz=timezone.utc)


class Job(BaseModel):
    """A simulation job: its state, progress while running, and where its results are."""

    id: str
    status: JobStatus
    stage: str | None = Field(description="Solver stage while running: mesh, grip, post, harmonic, export")
    fraction: float | None = Field(description="Fraction of the current stage done, 0..1")
    attempts: int
    cancel_requested: bool
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: dict[str, Any] | None = Field(description="RFC 9457 problem object when failed or cancelled")
    model_version: str
    batch_id: str | None
    deduplicated: bool = Field(False, description="True when an identical earlier request's stored result answers this one")
    request: SimulationRequest | dict[str, Any] = Field(
        description="The request as submitted; the stored document as it is when it no longer validates "
                    "against this version of the service (a parameter set since retired, say)")
    links: dict[str, str]

    @classmethod
    def of(cls, job: JobRecord, deduplicated: bool = False) -> "Job":
        base = f"/v1/simulations/{job.id}"
        links = {"self": base}
        if job.status == "succeeded":
            links.update(result=f"{base}/result", pressure_map=f"{base}/pressure-map", model_vtu=f"{base}/model.vtu")
            if "harmonic" in job.request.get("analyses", ()):
                links["transmissibility"] = f"{base}/transmissibility"
        return cls(id=job.id, status=job.status, stage=job.stage, fraction=job.fraction, attempts=job.attempts,
                   cancel_requested=job.cancel_requested, created_at=_time(job.created_at),
                   updated_at=_time(job.updated_at), started_at=_time(job.started_at),
                   finished_at=_time(job.finished_at), error=None if job.error is None else job_problem(job.error),
                   model_version=job.model_version, batch_id=job.batch_id, deduplicated=deduplicated,
                   request=_stored_request(job.request), links=links)


def _stored_request(doc: dict[str, Any]) -> SimulationRequest | dict[str, Any]:
    """A stored request as this version reads it, or as stored if it no longer validates: a job's
    record must stay readable (and deletable) after the service changes under it."""
    try:
        return SimulationRequest.model_validate(doc)
    except ValidationError:
        return doc


class JobPage(BaseModel):
    items: list[Job]
    next_cursor: str | None = Field(description="Pass as ?cursor= for the next (older) page; null on the last")


class BatchCreate(BaseModel):
    """Many simulation requests submitted together (a grip-force sweep, say)."""

    model_config = ConfigDict(extra="forbid")

    requests: list[SimulationRequest] = Field(min_length=1, max_length=MAX_BATCH_SIZE)


class Batch(BaseModel):
    id: str
    created_at: datetime
    status: Literal["in_progress", "completed"] = Field(description="completed when every job has finished")
    counts: dict[str, int] = Field(description="Jobs per status; 'deleted' counts jobs removed since")
    jobs: list[Job]

    @classmethod
    def of(cls, batch: BatchRecord, jobs: list[JobRecord | None]) -> "Batch":
        """The batch with its jobs still stored; a job another submission created (an identical
        request's, reused) is marked ``deduplicated``."""
        counts = {s: 0 for s in ("queued", "running", "succeeded", "failed", "cancelled", "deleted")}
        for job in jobs:
            counts["deleted" if job is None else job.status] += 1
        done = counts["queued"] == 0 and counts["running"] == 0
        return cls(id=batch.id, created_at=_time(batch.created_at), status="completed" if done else "in_progress",
                   counts=counts, jobs=[Job.of(j, j.batch_id != batch.id) for j in jobs if j is not None])


class Transmissibility(BaseModel):
    """The harmonic step's transmissibility per output point: what ``/transmissibility`` serves as JSON."""

    frequencies_hz: list[float]
    acceleration_m_s2: float = Field(description="The handle's base acceleration per axis, m/s^2")
    points: dict[str, PointTransmissibility] = Field(description="Same-axis magnitudes |A_i|/|A_h| and rss, "
                                                                 "per output point")
    phase_deg: dict[str, PointTransmissibility] = Field(description="Same-axis phases per output point; rss is 0")

    @classmethod
    def of(cls, harmonic: dict[str, Any]) -> "Transmissibility":
        """From a stored result's ``harmonic`` section."""
        points = harmonic["points"]
        return cls(frequencies_hz=harmonic["frequencies_hz"], acceleration_m_s2=harmonic["acceleration_m_s2"],
                   points={p: v["transmissibility"] for p, v in points.items()},
                   phase_deg={p: v["phase_deg"] for p, v in points.items()})


class ParameterSetInfo(BaseModel):
    name: str
    version: str
    description: str


class ParameterSetDetail(ParameterSetInfo):
    """A shipped parameter set whole: what ``materials.overrides`` may change, and within what."""

    sources: dict[str, str] = Field(description="Where the values come from, by parameter or group")
    parameters: dict[str, float] = Field(description="Every parameter's value, in the unit its name states")
    ranges: dict[str, dict[str, float]] = Field(
        description="Each parameter's physical range as bounds by kind (ge, gt, le, lt); an override outside "
                    "it is refused")


class Presets(BaseModel):
    model_version: str
    postures: list[str]
    parameter_sets: list[ParameterSetInfo]
    output_points: list[str] = Field(description="The eight points a harmonic step reports by default")
    landmarks: list[str] = Field(description="Every point harmonic.output_points may name")
    mesh_resolutions: list[str]
    analyses: list[str]
    max_frequencies: int
    max_batch_size: int


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    status: Literal["ready"]
    store: str
    broker: str
    workers: int = Field(description="Workers whose heartbeat is recent")
