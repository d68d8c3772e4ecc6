"""The study catalogue and the synchronous analyze/optimize/sweep routes.

Routes are made for every study that both the core's catalogue and the schemas know, so a
new study appears here without touching this file.
"""

from __future__ import annotations

import json
from typing import Any, Literal

from fastapi import APIRouter, Body, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel

from caldoe.optim.studies import ANALYSIS_STUDIES, STUDIES, AnalysisStudy, Study
from caldoe.schemas import REQUEST_MODELS, RESPONSE_MODELS
from caldoe.schemas.catalogue import LabInfo, QuantityInfo, StudiesPublic, StudyInfo, VariableInfo
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service import actions, figures
from caldoe.service.deps import OwnerDep
from caldoe.service.executors import SolvePool
from caldoe.service.refusal import error_body, refused

#: HTTP status of the failures a worker reports (``service.worker``) other than a refused
#: request, or work that outgrew the time limit at a loop sized by a field (both 422, naming
#: the field): one over the memory cap is 413, one whose solver would not stop and had to be
#: stopped 504.
#: A worker's error type as an HTTP status; ``cancelled``: the solve pool was closed under
#: the item (the service is stopping), so the client should retry, not report a fault.
_WORKER_STATUS = {"time_limit": 504, "memory_limit": 413, "cancelled": 503}


def study_info(study: Study) -> StudyInfo:
    return StudyInfo(
        name=study.name,
        actions=["analyze", "optimize", "sweep"],
        title=study.title,
        reference=study.reference,
        setup=[
            VariableInfo(
                name=v.name,
                unit=v.unit,
                description=v.description,
                default=v.default,
                bounds=v.bounds,
            )
            for v in study.setup
        ],
        estimates=[
            QuantityInfo(name=q.name, unit=q.unit, description=q.description)
            for q in study.estimates
        ],
        inputs=[
            QuantityInfo(name=q.name, unit=q.unit, description=q.description) for q in study.inputs
        ],
        lab=[
            LabInfo(name=p.name, unit=p.unit, description=p.description, default=p.default)
            for p in study.lab_parameters
        ],
        request_schema=REQUEST_MODELS[study.name].model_json_schema(),
    )


def served_studies() -> list[Study]:
    return [s for name, s in STUDIES.items() if name in REQUEST_MODELS]


def served_analysis_studies() -> list[AnalysisStudy]:
    return [s for name, s in ANALYSIS_STUDIES.items() if name in REQUEST_MODELS]


def analysis_study_info(study: AnalysisStudy) -> StudyInfo:
    return StudyInfo(
        name=study.name,
        title=study.title,
        reference=study.reference,
        actions=["analyze"],
        request_schema=REQUEST_MODELS[study.name].model_json_schema(),
    )


def worker_answer(ok: bool, payload: str) -> Response:
    """A worker's ``(ok, JSON text)`` as an HTTP answer (errors in the API's error shape)."""
    if ok:
        return Response(content=payload, media_type="application/json")
    err = json.loads(payload)
    kind = err.get("type")
    if kind == "invalid_request" or (kind == "time_limit" and err.get("errors")):
        return refused(err.get("errors", []))
    code = _WORKER_STATUS.get(kind, 500)
    content: dict[str, Any] = error_body(err.get("message", "the request failed"))
    if code == 500:
        content["error_id"] = err.get("error_id")
    headers = {"Retry-After": "1"} if code == 503 else None
    return JSONResponse(status_code=code, content=content, headers=headers)


async def run_heavy(http: Request, action: str, request: BaseModel) -> Response:
    """Run ``action`` in a worker process of the solve pool, or answer 429 when all are busy.

    The worker stops the work at the time limit (the answer then says ``time_limit``) and
    is itself stopped a few seconds later if a solver call does not return.
    """
    pool: SolvePool = http.app.state.solve_pool
    slot = pool.try_acquire()
    if slot is None:
        raise HTTPException(
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"{pool.slots} heavy requests are being served "
            "(CALDOE_MAX_CONCURRENT_SOLVES); retry shortly or submit a batch job",
            headers={"Retry-After": "1"},
        )
    try:
        ok, payload = await run_in_threadpool(pool.run, slot, action, request.model_dump_json())
    finally:
        pool.release(slot)
    return worker_answer(ok, payload)


async def _picture(data: Any, kind: str, fmt: str) -> Response:
    """An answer drawn as SVG or PNG (in a thread: matplotlib holds no global state here)."""
    picture = figures.answer_for(data, kind)
    body = await run_in_threadpool(figures.draw, picture, kind, fmt)
    return Response(content=body, media_type=figures.media_type(fmt))


def make_router() -> APIRouter:
    """The catalogue and one analyze (and optimize) route per study.

    A plain analysis costs about a millisecond and runs on the event loop, the one thread
    of this process that uses CasADi; everything heavier runs in the solve pool's worker
    processes (:func:`run_heavy`).
    """
    # the key is checked before the body by the app's RequireKey middleware
    router = APIRouter(prefix="/v1/studies", tags=["studies"])
    infos = [study_info(s) for s in served_studies()] + [
        analysis_study_info(s) for s in served_analysis_studies()
    ]
    catalogue = StudiesPublic(data=infos, count=len(infos))

    @router.get(
        "", response_model=StudiesPublic, summary="The study catalogue", name="list_studies"
    )
    def studies(owner: OwnerDep) -> StudiesPublic:
        return catalogue

    def register(
        name: str, action: str, fn: Any, title: str, reference: str, model_out: type[BaseModel]
    ) -> None:
        router.add_api_route(
            f"/{name}/{action}",
            fn,
            methods=["POST"],
            summary=f"{action.capitalize()} a {name} request",
            description=f"{title} ({reference}).",
            responses={
                200: {"model": model_out},
                422: {"description": "Refused input, with the field paths and rules"},
            },
            response_class=Response,
            name=f"{action}_{name}",
        )

    def register_figure(name: str, fn: Any) -> None:
        router.add_api_route(
            f"/{name}/figure",
            fn,
            methods=["POST"],
            summary=f"A figure of a {name} request",
            description="The lab plan, the uncertainty budget, the confidence ellipses, a "
            "sweep's curves or a path's errors, as SVG (or PNG): the request runs ``action`` "
            "(analyze, or sweep for kind=sweep) and the answer is drawn.",
            responses={
                200: {
                    "content": {"image/svg+xml": {}, "image/png": {}},
                    "description": "The figure",
                },
                422: {"description": "Refused input, with the field paths and rules"},
            },
            response_class=Response,
            name=f"figure_{name}",
        )

    def _json(resp: BaseModel) -> Response:
        return Response(content=resp.model_dump_json(), media_type="application/json")

    def add(study: Study) -> None:
        model = REQUEST_MODELS[study.name]

        async def analyze(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            if request.monte_carlo is not None:  # type: ignore[attr-defined]
                return await run_heavy(http, "analyze", request)
            settings = http.app.state.settings
            return _json(
                actions.analyze(request, settings.request_time_limit_s, max_work=settings.max_work)
            )

        async def optimize(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            return await run_heavy(http, "optimize", request)

        async def sweep(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            spec = request.sweep  # type: ignore[attr-defined]
            if spec is not None and spec.optimize_rest:  # a design per point
                return await run_heavy(http, "sweep", request)
            settings = http.app.state.settings  # one batched evaluation: milliseconds
            return _json(
                actions.sweep(request, settings.request_time_limit_s, max_work=settings.max_work)
            )

        async def figure(  # type: ignore[valid-type]
            request: model,
            http: Request,
            kind: Literal["plan", "budget", "ellipses", "sweep"] = "plan",
            action: Literal["analyze", "optimize", "sweep"] | None = None,
            format: Literal["svg", "png"] = "svg",  # noqa: A002 - the query's name
        ) -> Response:
            chosen = action or figures.DEFAULT_ACTION[kind]
            spec = getattr(request, "sweep", None)
            heavy = chosen == "optimize" or (chosen == "sweep" and spec and spec.optimize_rest)
            if heavy:
                answer = await run_heavy(http, chosen, request)
                if answer.status_code != 200:
                    return answer
                data = json.loads(answer.body)
            else:
                settings = http.app.state.settings
                data = actions.run(
                    request.model_dump(mode="json"),  # type: ignore[attr-defined]
                    chosen,
                    settings.request_time_limit_s,
                    max_work=settings.max_work,
                ).model_dump(mode="json")
            return await _picture(data, kind, format)

        # the annotations are strings (PEP 563); the body model is local, so set it here
        for fn in (analyze, optimize, sweep, figure):
            fn.__annotations__["request"] = model
        for fn, action, model_out in (
            (analyze, "analyze", AnalyzeResponse),
            (optimize, "optimize", OptimizeResponse),
            (sweep, "sweep", SweepResponse),
        ):
            register(study.name, action, fn, study.title, study.reference, model_out)
        register_figure(study.name, figure)

    def add_analysis(study: AnalysisStudy) -> None:
        model = REQUEST_MODELS[study.name]

        async def analyze(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            # may search or sample at length (workspace maximum, Monte Carlo)
            return await run_heavy(http, "analyze", request)

        async def figure(  # type: ignore[valid-type]
            request: model,
            http: Request,
            kind: Literal["ellipses", "path"] = "ellipses",
            format: Literal["svg", "png"] = "svg",  # noqa: A002 - the query's name
        ) -> Response:
            answer = await run_heavy(http, "analyze", request)
            if answer.status_code != 200:
                return answer
            return await _picture(json.loads(answer.body), kind, format)

        analyze.__annotations__["request"] = figure.__annotations__["request"] = model
        register(
            study.name,
            "analyze",
            analyze,
            study.title,
            study.reference,
            RESPONSE_MODELS[study.name],
        )
        if study.name in ("positioning_accuracy", "misalignment"):  # seed 002's, seed 003's
            register_figure(study.name, figure)

    for s in served_studies():
        add(s)
    for a in served_analysis_studies():
        add_analysis(a)

    @router.post("/{study}/{action}", include_in_schema=False)
    def unknown(study: str, action: str, owner: OwnerDep, body: Any = Body(None)) -> Response:  # noqa: B008
        known = sorted(REQUEST_MODELS)
        if study not in REQUEST_MODELS:
            detail = f"unknown study {study!r}; known: {known}"
        elif study in ANALYSIS_STUDIES:
            detail = f"{study} only analyzes: POST /v1/studies/{study}/analyze"
        else:
            detail = f"unknown action {action!r}; use {list(actions.ACTIONS)}"
        raise HTTPException(status_code=404, detail=detail)

    return router
