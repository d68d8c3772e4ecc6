"""``GET /v1/studies``: what each study takes and estimates."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class VariableInfo(BaseModel):
    name: str
    unit: str
    description: str
    default: float
    bounds: tuple[float, float] = Field(description="Default bounds (the thesis lab).")


class LabInfo(BaseModel):
    name: str
    unit: str
    description: str
    default: float


class QuantityInfo(BaseModel):
    name: str
    unit: str
    description: str
    default_weight: float | None = Field(
        None,
        description="An estimate's weight in the design objective when the request's "
        "objective.weights leaves it out (estimates only).",
    )


class StudyInfo(BaseModel):
    name: str
    title: str
    reference: str = Field(description="Where in the thesis the model comes from.")
    actions: list[str] = Field(description="'analyze', and 'optimize' for set-up studies.")
    setup: list[VariableInfo] = Field(default_factory=list)
    estimates: list[QuantityInfo] = Field(default_factory=list)
    inputs: list[QuantityInfo] = Field(
        default_factory=list, description="Quantities carried in from another study."
    )
    lab: list[LabInfo] = Field(
        default_factory=list, description="Lab parameters with their defaults."
    )
    instrument_fields: list[str] = Field(
        default_factory=list,
        description="The fields of the request's instrument that the study reads: the "
        "resolution of each kind of reading it makes, and how they are read. Others are "
        "accepted and ignored.",
    )
    reading_kinds: list[str] = Field(
        default_factory=list,
        description="The kinds of reading the study makes (azimuth, elevation, length, "
        "encoder, load, lever, deflection): the keys of instrument.degrees_of_freedom it "
        "reads.",
    )
    example: dict[str, Any] | None = Field(
        None,
        description="A request that analyzes as it stands (the study's examples/*.json, "
        "without its study key).",
    )
    request_schema: dict[str, Any] = Field(description="JSON Schema of the study's request.")


class StudiesPublic(BaseModel):
    data: list[StudyInfo]
    count: int
