"""Batch jobs: submit, follow, stream results, list, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Response, status
from fastapi.responses import StreamingResponse

from caldoe.schemas.jobs import ItemProgress, JobCreate, JobPublic, JobsPublic, Progress, ResultLine
from caldoe.service.http.deps import OwnerDep, SettingsDep, StoreDep
from caldoe.service.jobs.batch import request_of
from caldoe.service.jobs.store import IdempotencyConflict, ItemIn, JobRow, QuotaExceeded

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

_NOT_FOUND = "no such job"


def _public(row: JobRow) -> JobPublic:
    return JobPublic(
        id=row.id,
        status=row.status,  # type: ignore[arg-type]
        progress=Progress(done=row.done, failed=row.failed, total=row.total),
        created=row.created,
    )


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=JobPublic,
    summary="Submit a batch of analyze/optimize requests",
    name="submit_job",
    responses={
        202: {
            "description": "The job, stored and queued",
            "links": {
                "GetJob": {
                    "operationId": "get_job",
                    "parameters": {"job_id": "$response.body#/id"},
                },
                "GetJobResults": {
                    "operationId": "get_job_results",
                    "parameters": {"job_id": "$response.body#/id"},
                },
                "CancelJob": {
                    "operationId": "cancel_job",
                    "parameters": {"job_id": "$response.body#/id"},
                },
            },
        },
        413: {
            "description": "More items than CALDOE_MAX_BATCH_ITEMS, or the key's storage "
            "quota (CALDOE_MAX_STORED_BYTES) would be passed"
        },
        422: {"description": "Refused input, or an Idempotency-Key reused for another batch"},
        429: {"description": "The key has CALDOE_MAX_JOBS_IN_FLIGHT unfinished jobs"},
    },
)
def submit(
    job: JobCreate,
    response: Response,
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
    try:
        job_id, _ = store.create_job(
            owner=owner,
            items=items,
            idempotency_key=idempotency_key,
            max_in_flight=settings.max_jobs_in_flight,
            max_bytes=settings.max_stored_bytes,
        )
    except IdempotencyConflict as exc:
        raise HTTPException(
            status_code=422,
            detail=[{"loc": ["header", "Idempotency-Key"], "msg": str(exc), "type": "conflict"}],
        ) from exc
    except QuotaExceeded as exc:
        code = 429 if exc.kind == "jobs" else 413
        raise HTTPException(
            status_code=code, detail=str(exc), headers={"Retry-After": "5"} if code == 429 else None
        ) from exc
    row = store.get_job(owner=owner, job_id=job_id)
    assert row is not None
    response.headers["Location"] = f"/v1/jobs/{job_id}"
    return _public(row)


@router.get(
    "", response_model=JobsPublic, summary="The caller's jobs, newest first", name="list_jobs"
)
def list_jobs(
    owner: OwnerDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=2**53)] = 0,
) -> JobsPublic:
    rows, count = store.list_jobs(owner=owner, limit=limit, offset=offset)
    return JobsPublic(data=[_public(r) for r in rows], count=count)


@router.get(
    "/{job_id}",
    response_model=JobPublic,
    summary="Status and progress (the results are at /v1/jobs/{id}/results)",
    name="get_job",
)
def get_job(job_id: str, owner: OwnerDep, store: StoreDep) -> JobPublic:
    row = store.get_job(owner=owner, job_id=job_id)
    if row is None:
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    public = _public(row)
    if row.running:
        public.running = [
            ItemProgress.model_validate(p) for p in store.running_progress(job_id=job_id)
        ]
    return public


@router.get(
    "/{job_id}/results",
    summary="Finished results as JSON lines, all of them or a page after a cursor",
    name="get_job_results",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"application/x-ndjson": {}},
            "description": "One ResultLine per line, in item order. With `limit`, the header "
            "`X-Next-Cursor` gives the `after` of the next page when more may follow.",
        }
    },
)
def stream_results(
    job_id: str,
    owner: OwnerDep,
    store: StoreDep,
    after: Annotated[
        int, Query(ge=-1, le=2**53, description="Only items with a larger index.")
    ] = -1,
    limit: Annotated[
        int | None, Query(ge=1, le=10_000, description="At most this many lines (a page).")
    ] = None,
) -> StreamingResponse:
    if store.get_job(owner=owner, job_id=job_id) is None:
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    headers = {}
    if limit is not None:
        page = list(store.results(job_id=job_id, after=after, limit=limit))
        if len(page) == limit:
            headers["X-Next-Cursor"] = str(ResultLine.model_validate_json(page[-1]).index)
        lines = iter(page)
    else:
        lines = store.results(job_id=job_id, after=after)
    return StreamingResponse(
        (line + "\n" for line in lines), media_type="application/x-ndjson", headers=headers
    )


@router.delete(
    "/{job_id}",
    response_model=JobPublic,
    summary="Cancel a job; with purge=true, delete it and its results for good",
    description="Without purge the job is cancelled, not deleted: its items not yet run "
    "are dropped, and the job and the results of the items that had finished stay readable "
    "(GET /v1/jobs/{job_id} and its /results) until the retention period ends. With "
    "purge=true the job and every result are deleted at once, and both answer 404 after.",
    name="cancel_job",
)
def cancel(
    job_id: str,
    owner: OwnerDep,
    store: StoreDep,
    purge: Annotated[bool, Query(description="Delete the job and its results.")] = False,
) -> JobPublic:
    if purge:
        row = store.get_job(owner=owner, job_id=job_id)
        if row is None or not store.delete_job(owner=owner, job_id=job_id):
            raise HTTPException(status_code=404, detail=_NOT_FOUND)
        return _public(row)
    if not store.cancel_job(owner=owner, job_id=job_id):
        raise HTTPException(status_code=404, detail=_NOT_FOUND)
    row = store.get_job(owner=owner, job_id=job_id)
    assert row is not None
    return _public(row)


__all__ = ["router"]
