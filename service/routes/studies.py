"""The study catalogue and the synchronous analyze/optimize routes.

Routes are made for every study that both the core's catalogue and the schemas know, so a
new study appears here without touching this file.
"""

from __future__ import annotations

import threading
from typing import Any

from fastapi import APIRouter, Body, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import BaseModel

from optim.studies import ANALYSIS_STUDIES, STUDIES, AnalysisStudy, Study
from schemas import REQUEST_MODELS, RESPONSE_MODELS
from schemas.catalogue import LabInfo, QuantityInfo, StudiesPublic, StudyInfo, VariableInfo
from schemas.responses import AnalyzeResponse, OptimizeResponse
from service import actions
from service.deps import OwnerDep, owner_of_request


def study_info(study: Study) -> StudyInfo:
    return StudyInfo(
        name=study.name,
        actions=["analyze", "optimize"],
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


def make_router(solves: threading.BoundedSemaphore, max_concurrent_solves: int) -> APIRouter:
    """The routes; ``solves`` bounds the optimize requests served at once."""
    router = APIRouter(prefix="/v1/studies", tags=["studies"])
    infos = [study_info(s) for s in served_studies()] + [
        analysis_study_info(s) for s in served_analysis_studies()
    ]
    catalogue = StudiesPublic(data=infos, count=len(infos))

    @router.get("", response_model=StudiesPublic, summary="The study catalogue")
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
            name=f"{name}_{action}",
        )

    def _json(resp: BaseModel) -> Response:
        return Response(content=resp.model_dump_json(), media_type="application/json")

    def add(study: Study) -> None:
        model = REQUEST_MODELS[study.name]

        async def analyze(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            owner_of_request(http)
            limit = http.app.state.settings.request_time_limit_s
            if request.monte_carlo is None:  # type: ignore[attr-defined]
                # about a millisecond of CPU: on the loop, as a thread hop costs more
                return _json(actions.analyze(request, limit))
            return _json(await run_in_threadpool(actions.analyze, request, limit))

        def optimize(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            owner_of_request(http)
            settings = http.app.state.settings
            if not solves.acquire(blocking=False):
                raise HTTPException(
                    status_code=status.HTTP_429_TOO_MANY_REQUESTS,
                    detail=f"{max_concurrent_solves} optimize requests are being served "
                    "(CALDOE_MAX_CONCURRENT_SOLVES); retry shortly or submit a batch job",
                    headers={"Retry-After": "1"},
                )
            try:
                return _json(
                    actions.optimize(
                        request, settings.request_time_limit_s, compiled=settings.compile_nlp
                    )
                )
            finally:
                solves.release()

        # the annotations are strings (PEP 563); the body model is local, so set it here
        analyze.__annotations__["request"] = optimize.__annotations__["request"] = model
        for fn, action, model_out in (
            (analyze, "analyze", AnalyzeResponse),
            (optimize, "optimize", OptimizeResponse),
        ):
            register(study.name, action, fn, study.title, study.reference, model_out)

    def add_analysis(study: AnalysisStudy) -> None:
        model = REQUEST_MODELS[study.name]

        async def analyze(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            owner_of_request(http)
            # may search or sample at length (workspace maximum, Monte Carlo): off the loop
            limit = http.app.state.settings.request_time_limit_s
            return _json(await run_in_threadpool(actions.run_analysis_study, request, limit))

        analyze.__annotations__["request"] = model
        register(
            study.name,
            "analyze",
            analyze,
            study.title,
            study.reference,
            RESPONSE_MODELS[study.name],
        )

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
