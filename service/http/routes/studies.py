"""The study catalogue and the synchronous analyze/optimize/sweep routes.

Routes are made for every study that both the core's catalogue and the schemas know, so a
new study appears here without touching this file.
"""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Body, HTTPException, Request
from fastapi.responses import Response
from pydantic import BaseModel

from caldoe import examples
from caldoe.optim.catalogue import ANALYSIS_STUDIES, STUDIES, AnalysisStudy, Study
from caldoe.schemas import REQUEST_MODELS, RESPONSE_MODELS
from caldoe.schemas.catalogue import LabInfo, QuantityInfo, StudiesPublic, StudyInfo, VariableInfo
from caldoe.schemas.common import READING_FIELDS, READING_RULES
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service import actions
from caldoe.service.http.deps import OwnerDep
from caldoe.service.http.routes.pooled import run_figure, run_heavy, run_light
from caldoe.service.report import figures

#: The 422 of a study's route: which rules the schema states and which it cannot.
REFUSAL_DOC = (
    "Refused input: every bad field at once, each error naming its field (loc), the rule "
    "and the value given. Rules on one field are in the request's JSON Schema; rules "
    "between fields, which JSON Schema cannot state, are listed in the request schema's "
    "x-rules (and its description), and a refusal for one has type value_error. Rules of "
    "the study's model (a geometry its estimator cannot solve, a robot's number of "
    "joints, a matrix that must be symmetric) depend on the model the request names; "
    "they are refused with type invalid_input at the field they concern."
)


def reading_kinds(study: Study) -> list[str]:
    """The kinds of reading ``study``'s observations are (with its default options)."""
    kinds = {o.kind for o in study.observations(study.options_from({}))}
    return [kind for kind in READING_FIELDS if kind in kinds]


def instrument_fields(study: Study) -> list[str]:
    """The instrument fields ``study`` reads: one per kind of reading it makes, then how
    readings are read."""
    return [READING_FIELDS[kind] for kind in reading_kinds(study)] + list(READING_RULES)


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
            QuantityInfo(
                name=q.name, unit=q.unit, description=q.description, default_weight=q.weight
            )
            for q in study.estimates
        ],
        inputs=[
            QuantityInfo(name=q.name, unit=q.unit, description=q.description) for q in study.inputs
        ],
        lab=[
            LabInfo(name=p.name, unit=p.unit, description=p.description, default=p.default)
            for p in study.lab_parameters
        ],
        instrument_fields=instrument_fields(study),
        reading_kinds=reading_kinds(study),
        example=examples.request(study.name),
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
        example=examples.request(study.name),
        request_schema=REQUEST_MODELS[study.name].model_json_schema(),
    )


def make_router() -> APIRouter:
    """The catalogue and one analyze (and optimize) route per study.

    Nothing runs in this process: plain analyses, batched sweeps and figures go to the
    light pool, designs and the searching or sampling work to the solve pool
    (:mod:`service.http.routes.pooled`).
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
                422: {"description": REFUSAL_DOC},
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
            "sweep's curves, a path's errors, or a network's plan and side views and its "
            "readings' reliability (r and MDB), a robot calibration's validation errors, as "
            "SVG (or PNG), or a robot calibration's report (kind=report, HTML): the request "
            "runs ``action`` (analyze, or sweep for kind=sweep) and the answer is drawn.",
            responses={
                200: {
                    "content": {"image/svg+xml": {}, "image/png": {}, "text/html": {}},
                    "description": "The figure",
                },
                422: {"description": REFUSAL_DOC},
            },
            response_class=Response,
            name=f"figure_{name}",
        )

    def add(study: Study) -> None:
        model = REQUEST_MODELS[study.name]

        async def analyze(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            if request.monte_carlo is not None:  # type: ignore[attr-defined]
                return await run_heavy(http, "analyze", request)
            return await run_light(http, "analyze", request)

        async def optimize(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            return await run_heavy(http, "optimize", request)

        async def sweep(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            spec = request.sweep  # type: ignore[attr-defined]
            if spec is not None and spec.optimize_rest:  # a design per point
                return await run_heavy(http, "sweep", request)
            return await run_light(http, "sweep", request)  # one batched evaluation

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
            if not heavy:  # run and drawn in one light item
                body = request.model_dump_json()  # type: ignore[attr-defined]
                return await run_figure(http, body, kind, format, chosen)
            answer = await run_heavy(http, chosen, request)
            if answer.status_code != 200:
                return answer
            return await run_figure(http, answer.body, kind, format, saved=True)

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

        async def drawn(http: Request, request: Any, kind: str, fmt: str) -> Response:
            """The request analyzed in the solve pool, its answer drawn in the light one."""
            answer = await run_heavy(http, "analyze", request)
            if answer.status_code != 200:
                return answer
            return await run_figure(http, answer.body, kind, fmt, saved=True)

        # one route function per set of kinds: the OpenAPI document lists each one's own
        async def figure(  # type: ignore[valid-type]
            request: model,
            http: Request,
            kind: Literal["ellipses", "path"] = "ellipses",
            format: Literal["svg", "png"] = "svg",  # noqa: A002 - the query's name
        ) -> Response:
            return await drawn(http, request, kind, format)

        async def network_figure(  # type: ignore[valid-type]
            request: model,
            http: Request,
            kind: Literal["plan", "reliability"] = "plan",
            format: Literal["svg", "png"] = "svg",  # noqa: A002 - the query's name
        ) -> Response:
            return await drawn(http, request, kind, format)

        async def calibration_figure(  # type: ignore[valid-type]
            request: model,
            http: Request,
            kind: Literal["validation", "report"] = "validation",
            format: Literal["svg", "png", "html"] = "svg",  # noqa: A002 - the query's name
        ) -> Response:
            return await drawn(http, request, kind, "html" if kind == "report" else format)

        for fn in (analyze, figure, network_figure, calibration_figure):
            fn.__annotations__["request"] = model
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
        if study.name in ("network", "network_design"):  # plan and side views, reliability
            register_figure(study.name, network_figure)
        if study.name == "robot_calibration":  # validation figure, the whole report (html)
            register_figure(study.name, calibration_figure)
        if study.name == "network":  # measured data: the analyze route with mode adjustment
            add_adjust(study, model)

    def add_adjust(study: AnalysisStudy, model: Any) -> None:
        async def adjust(request: model, http: Request) -> Response:  # type: ignore[valid-type]
            measured = request.model_copy(update={"mode": "adjustment"})  # type: ignore[attr-defined]
            return await run_heavy(http, "analyze", measured)

        adjust.__annotations__["request"] = model
        register(
            study.name,
            "adjust",
            adjust,
            f"{study.title}: the adjustment of measured readings (mode adjustment)",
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
            also = f" (or /v1/studies/{study}/adjust)" if study == "network" else ""
            detail = f"{study} only analyzes: POST /v1/studies/{study}/analyze{also}"
        else:
            detail = f"unknown action {action!r}; use {list(actions.ACTIONS)}"
        raise HTTPException(status_code=404, detail=detail)

    return router
