"""Request and response models of the REST API (JobCreate / JobPublic family, problems)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from core.methods import METHODS
from core.spec import VariantSpec

JobKind = Literal["execute", "eval", "sweep", "draft"]
Method = Literal[METHODS]  # the tuple spreads into the Literal's values
StatusName = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class JobOptions(_In):
    """Per-kind options: trials (eval), a parameter grid (sweep)."""

    trials: int = Field(1, ge=1, le=1000, description="trials drawn from the trial family [-]")
    grid: (
        dict[
            Annotated[str, Field(min_length=1, max_length=100)],
            Annotated[
                list[Annotated[float, Field(allow_inf_nan=False)]],
                Field(min_length=1, max_length=100),
            ],
        ]
        | None
    ) = Field(
        None,
        max_length=4,
        description="sweep grid: spec field path (e.g. 'object.mass_kg') -> values",
    )

    def grid_cells(self) -> int:
        n = 1
        for values in (self.grid or {}).values():
            n *= len(values)
        return n


class JobCreate(_In):
    """A planning job: what to run, on which variant spec, with which method."""

    kind: JobKind = "execute"
    method: Method = "exechoi"
    spec: VariantSpec
    options: JobOptions = Field(default_factory=JobOptions)


class JobEnvelope(_In):
    """JobCreate with the spec left raw, so the spec's own parser reports its errors."""

    kind: JobKind = "execute"
    method: Method = "exechoi"
    spec: dict[str, Any]
    options: JobOptions = Field(default_factory=JobOptions)


class JobPublic(BaseModel):
    id: uuid.UUID
    kind: JobKind
    method: Method
    status: StatusName
    spec_name: str
    spec_hash: str
    cost: int = Field(description="H x max(R,1) x trials x grid cells")
    progress: dict[str, Any] | None
    progress_fraction: float
    attempts: int
    max_attempts: int
    cancel_requested: bool
    error: str | None
    failure_class: str | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    links: dict[str, str]


class JobList(BaseModel):
    items: list[JobPublic]
    total: int
    limit: int
    offset: int
    next: str | None = Field(None, description="URL of the next page, if any")


class ArtifactPublic(BaseModel):
    name: str
    media_type: str
    sha256: str
    size_bytes: int


class ResultPublic(BaseModel):
    job_id: uuid.UUID
    attempt: int
    metrics: dict[str, Any]
    ergonomics: dict[str, Any]
    settings: dict[str, Any]
    summary: dict[str, Any]
    artifacts: list[ArtifactPublic]


class EnvelopePublic(BaseModel):
    job_id: uuid.UUID
    grid: dict[str, Any]


class ProblemField(BaseModel):
    field: str
    message: str


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[ProblemField] | None = None


class ComparisonCreate(_In):
    job_ids: list[uuid.UUID] = Field(min_length=1, max_length=50)
    rank_by: list[Annotated[str, Field(min_length=1, max_length=100)]] | None = Field(
        None, max_length=20, description="ergo/... keys, lower is better (default: a standard set)"
    )


class ComparisonRow(BaseModel):
    job_id: uuid.UUID
    spec_name: str
    method: str
    executable: bool
    rank: int
    metrics: dict[str, Any]


class ComparisonPublic(BaseModel):
    columns: list[str]
    rows: list[ComparisonRow]
    ranking: list[uuid.UUID]
    rank_by: list[str]
    gate: str


class Health(BaseModel):
    status: str
    checks: dict[str, Any] = Field(default_factory=dict)
