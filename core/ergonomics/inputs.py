"""Validated calculator inputs for multi-task NIOSH jobs (the composite lifting index)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.ergonomics import niosh


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False, allow_inf_nan=False, frozen=True)


class NioshTaskInput(_In):
    """One lifting task of a job (cm, deg, lifts/min); destination optional."""

    load_kg: float = Field(gt=0, le=100)
    h_cm: float = Field(ge=0, le=200)
    v_cm: float = Field(ge=0, le=300)
    d_cm: float | None = Field(None, ge=0, le=300)
    a_deg: float = Field(0.0, ge=0, le=180)
    freq_per_min: float = Field(ge=0, le=60)
    coupling: Literal["good", "fair", "poor"] = "fair"
    v_dest_cm: float | None = Field(None, ge=0, le=300)
    h_dest_cm: float | None = Field(None, ge=0, le=200)
    a_dest_deg: float | None = Field(None, ge=0, le=180)

    @model_validator(mode="after")
    def _travel(self) -> NioshTaskInput:
        if self.d_cm is None and self.v_dest_cm is None:
            raise ValueError("d_cm: required unless v_dest_cm is given")
        return self

    def evaluate(self, duration_h: float) -> niosh.TaskResult:
        """The task evaluated at origin (and destination when v_dest_cm is given)."""
        d = self.d_cm if self.d_cm is not None else abs(float(self.v_dest_cm) - self.v_cm)
        origin = niosh.Location(self.h_cm, self.v_cm, self.a_deg)
        dest = None
        if self.v_dest_cm is not None:
            dest = niosh.Location(
                self.h_dest_cm if self.h_dest_cm is not None else self.h_cm,
                self.v_dest_cm,
                self.a_dest_deg if self.a_dest_deg is not None else self.a_deg,
            )
        return niosh.evaluate_task(
            self.load_kg, origin, dest, d, self.freq_per_min, duration_h, self.coupling
        )


class NioshJobInput(_In):
    """A multi-task job: the shared work duration and its tasks."""

    duration_h: float = Field(ge=0, le=8)
    tasks: list[NioshTaskInput] = Field(min_length=1, max_length=32)

    def composite(self) -> tuple[list[niosh.TaskResult], niosh.CompositeResult]:
        results = [t.evaluate(self.duration_h) for t in self.tasks]
        return results, niosh.composite_li(results)
