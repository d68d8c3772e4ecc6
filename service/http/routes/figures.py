"""``POST /v1/figures/{kind}``: a figure of a saved answer (what ``caldoe plot ANSWER``
draws), and the lab plan as geometry for the lab designer page (``format=json``)."""

from __future__ import annotations

import json
from typing import Any, Literal

from fastapi import APIRouter, Body, Request
from fastapi.responses import Response

from caldoe.service.http.deps import OwnerDep
from caldoe.service.http.routes.pooled import run_figure

router = APIRouter(prefix="/v1/figures", tags=["figures"])


@router.post(
    "/{kind}",
    summary="A figure of a saved answer",
    description="The body is an answer as a study route gave it (analyze, optimize or "
    "sweep). kind plan, budget, ellipses, sweep, path, reliability (a network's), "
    "validation (a robot calibration's errors before and after) or report (a robot "
    "calibration's whole report, format html); format svg or png, or json for the plan: "
    "its points, segments and circles in mm "
    "(R_f seen from above), one layer for an analysis and two (initial, optimal) for an "
    "optimize answer.",
    responses={
        200: {
            "content": {
                "image/svg+xml": {},
                "image/png": {},
                "application/json": {},
                "text/html": {},
            },
            "description": "The figure, or the plan's geometry",
        },
    },
    response_class=Response,
    name="figure_of_answer",
)
async def figure_of_answer(
    http: Request,
    owner: OwnerDep,
    kind: Literal[
        "plan", "budget", "ellipses", "sweep", "path", "reliability", "validation", "report"
    ],
    answer: dict[str, Any] = Body(  # noqa: B008 - FastAPI's way to declare a body
        description="An answer of a study route, as it came."
    ),
    format: Literal["svg", "png", "json", "html"] = "svg",  # noqa: A002 - the query's name
) -> Response:
    # checked and drawn in a light worker: a saved answer may be large
    return await run_figure(http, json.dumps(answer), kind, format, saved=True)
