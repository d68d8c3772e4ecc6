"""Batch jobs: the batch file / ``POST /v1/jobs`` body, job status and result lines.

A batch is ``{"requests": [...]}``; each item is a study request (as for ``analyze`` or
``optimize``) plus an optional client ``"id"``, repeated on its result line, and an
``"action"``: ``"analyze"`` (default), ``"optimize"`` or ``"sweep"`` (a request with a
``sweep`` block).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from caldoe.schemas.registry import REQUEST_MODELS

Action = Literal["analyze", "optimize", "sweep"]


def _item_model(name: str, base: type[BaseModel]) -> type[BaseModel]:
    return create_model(  # type: ignore[call-overload, no-any-return]
        base.__name__.replace("Request", "BatchItem"),
        __base__=base,
        __doc__=f"A {name} request in a batch, with its client id and action.",
        id=(
            str | None,
            Field(
                None,
                max_length=200,
                description="Client's id of the item, repeated on its result line.",
            ),
        ),
        action=(
            Action,
            Field("analyze", description="'analyze' (default), 'optimize' or 'sweep'."),
        ),
    )


#: One batch item model per study.
BATCH_ITEM_MODELS: dict[str, type[BaseModel]] = {
    name: _item_model(name, model) for name, model in REQUEST_MODELS.items()
}

BatchItem = Annotated[
    Union[tuple(BATCH_ITEM_MODELS.values())],  # type: ignore[valid-type]  # noqa: UP007
    Field(discriminator="study"),
]


class JobCreate(BaseModel):
    """A batch file, and the body of ``POST /v1/jobs``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    requests: list[BatchItem] = Field(
        min_length=1,
        description="The items, run in any order; results keep each item's index and id.",
    )


class Progress(BaseModel):
    done: int = Field(description="Items finished with a result.")
    failed: int = Field(description="Items finished with an error.")
    total: int


class ResultLine(BaseModel):
    """One finished item (a line of ``GET /v1/jobs/{id}/results``)."""

    id: str | None = Field(description="The item's client id.")
    index: int = Field(description="Position of the item in the submitted batch.")
    action: Action
    status: Literal["done", "failed", "cancelled"]
    result: dict[str, Any] | None = Field(description="The analyze, optimize or sweep response.")
    error: dict[str, Any] | None = Field(
        description="Why the item failed: type, message and, for refused requests, field errors."
    )


class ItemProgress(BaseModel):
    """How far a running optimize item's multistart has got."""

    index: int = Field(description="Position of the item in the submitted batch.")
    id: str | None = Field(description="The item's client id.")
    start: int = Field(
        description="Starts finished (0: the solver is built and the first start runs)."
    )
    starts: int = Field(description="Starts planned.")
    best_objective: float | None = Field(description="Best objective so far (None: none yet).")
    elapsed_s: float = Field(description="Seconds since the item started.")


class JobPublic(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "cancelled"]
    progress: Progress
    created: float = Field(description="Submission time, seconds since the epoch.")
    running: list[ItemProgress] = Field(
        default_factory=list, description="The running optimize items' progress."
    )


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int = Field(description="All jobs of the caller.")
