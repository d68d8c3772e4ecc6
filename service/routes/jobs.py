"""Batch jobs: submit, follow, stream results, list, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, status
from fastapi.responses import StreamingResponse

from schemas.jobs import JobCreate, JobPublic, JobsPublic, Progress, ResultLine
from service.batch import request_of
from service.deps import OwnerDep, SettingsDep, StoreDep
from service.store import ItemIn, JobRow

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

_NOT_FOUND = "no such job"


def _public(row: JobRow, results: list[ResultLine] | None = None) -> JobPublic:
    return JobPublic(
        id=row.id,
        status=row.status,  # type: ignore[arg-type]
        progress=Progress(done=row.done, failed=row.failed, total=row.total),
        created=row.created,
        results=results,
    )


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobPublic,
    summary="Submit a batch of analyze/optimize requests",
    responses={413: {"description": "More items than CALDOE_MAX_BATCH_ITEMS"}},
)
def submit(
    job: JobCreate,
    owner: OwnerDep,
    store: StoreDep,
    settings: SettingsDep,
    idempotency_key: Annotated[
        str | None,
        Header(max_length=200, description="Retrying with the same key returns the same job"),
    ] = None,
) -> JobPublic:
    if len(job.requests) > settings.max_batch_items:
        raise HTTPException(
            status_code=413,
            detail=f"requests: {len(job.requests)} items; at most "
            f"{settings.max_batch_items} in one job (CALDOE_MAX_BATCH_ITEMS)",
        )
    items = [
        ItemIn(client_id=r.id, action=r.action, request=request_of(r))  # type: ignore[attr-defined]
        for r in job.requests
    ]
    job_id, _ = store.create_job(owner=owner, items=items, idempotency_key=idempotency_key)
    row = store.get_job(owner=owner, job_id=job_id)
    assert row is not None
    return _public(row)


@router.get("", response_model=JobsPublic, summary="The caller's jobs, newest first")
def list_jobs(
    owner: OwnerDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> JobsPublic:
    rows, count = store.list_jobs(owner=owner, limit=limit, offset=offset)
    return JobsPublic(data=[_public(r) for r in rows], count=count)


@router.get(
    "/{job_id}",
    response_model=JobPublic,
    summary="Status, progress and the results finished so far",
)
def get_job(
    job_id: str,
    owner: OwnerDep,
    store: StoreDep,
    offset: Annotated[int, Query(ge=0)] = 0,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 1000,
) -> JobPublic:
    row = store.get_job(owner=owner, job_id=job_id)
    if row is None:
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    lines = [
        ResultLine.model_validate_json(x)
        for x in store.results(job_id=job_id, offset=offset, limit=limit)
    ]
    return _public(row, lines)


@router.get(
    "/{job_id}/results",
    summary="Finished results as JSON lines",
    response_class=StreamingResponse,
    responses={
        200: {"content": {"application/x-ndjson": {}}, "description": "One ResultLine per line"}
    },
)
def stream_results(job_id: str, owner: OwnerDep, store: StoreDep) -> StreamingResponse:
    if store.get_job(owner=owner, job_id=job_id) is None:
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    return StreamingResponse(
        (line + "\n" for line in store.results(job_id=job_id)), media_type="application/x-ndjson"
    )


@router.delete("/{job_id}", response_model=JobPublic, summary="Cancel a job")
def cancel(job_id: str, owner: OwnerDep, store: StoreDep) -> JobPublic:
    if not store.cancel_job(owner=owner, job_id=job_id):
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    row = store.get_job(owner=owner, job_id=job_id)
    assert row is not None
    return _public(row)


__all__ = ["router"]
