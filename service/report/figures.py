"""A figure of a request or of a saved answer: what ``caldoe plot`` and
``POST /v1/studies/{study}/figure`` share (the drawing itself is :mod:`service.report.plots`)."""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ValidationError

from caldoe.schemas.network import NetworkResponse
from caldoe.schemas.network_design import NetworkDesignResponse
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.robot_calibration import RobotCalibrationResponse
from caldoe.schemas.robots import MisalignmentResponse, PositioningAccuracyResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service import actions
from caldoe.service.http.refusal import from_pydantic
from caldoe.service.report import plots

#: The action a request runs for a figure of each kind when none is named.
DEFAULT_ACTION = {
    "plan": "analyze",
    "budget": "analyze",
    "ellipses": "analyze",
    "sweep": "sweep",
    "path": "analyze",
    "reliability": "analyze",
    "validation": "analyze",
    "report": "analyze",
}


def refused(loc: str, msg: str) -> actions.RequestError:
    """A refusal of one field of a figure's request (422 over REST, exit 2 in the CLI)."""
    return actions.RequestError([{"loc": [loc], "msg": msg, "type": "value_error"}])


def media_type(fmt: str) -> str:
    """The HTTP media type of a figure drawn as ``fmt`` (svg, png, or html: a report)."""
    return {"svg": "image/svg+xml", "html": "text/html; charset=utf-8"}.get(fmt, "image/png")


def report(answer: BaseModel, fmt: str) -> bytes:
    """A calibration answer's report (kind ``report``): the HTML of
    :mod:`.calibration_report`."""
    from caldoe.service.report import calibration_report

    if not isinstance(answer, RobotCalibrationResponse):
        raise refused("kind", "a report is of a robot_calibration answer")
    if fmt != "html":
        raise refused("format", "a report is format html")
    return calibration_report.report_html(answer.model_dump(mode="json")).encode()


def _non_finite(data: Any, path: tuple[str, ...] = ()) -> tuple[tuple[str, ...], float] | None:
    """The path of the first NaN or infinity in ``data`` (decoded JSON), if any."""
    if isinstance(data, float):
        return None if math.isfinite(data) else (path, data)
    if isinstance(data, dict):
        items: Any = data.items()
    elif isinstance(data, list):
        items = enumerate(data)
    else:
        return None
    for key, value in items:
        found = _non_finite(value, (*path, str(key)))
        if found is not None:
            return found
    return None


def saved_answer(data: Any) -> BaseModel | None:
    """The answer ``data`` is, if it is one (a sweep's, an optimize's or an analyze's).
    An answer holding a NaN or an infinity is refused at that field: caldoe never gives
    one, and nothing can be drawn from it."""
    if not isinstance(data, dict):
        return None
    found = _non_finite(data)
    if found is not None:
        path, value = found
        raise actions.RequestError(
            [
                {
                    "loc": list(path),
                    "msg": f"must be a finite number, got {value}: not an answer caldoe gave",
                    "type": "finite_number",
                }
            ]
        )
    if "points" in data:
        model: type[BaseModel] = SweepResponse
    elif "solver" in data and "estimates" in data:
        model = OptimizeResponse
    elif "estimates" in data:
        model = AnalyzeResponse
    elif "error_matrix" in data:
        model = MisalignmentResponse
    elif "zonotope_ellipsoid" in data and "position" in data:
        model = PositioningAccuracyResponse
    elif data.get("study") == "robot_calibration" and "dh_table" in data:
        model = RobotCalibrationResponse
    elif data.get("study") == "network_design" and "sight_lines_clear" in data:
        model = NetworkDesignResponse
    elif data.get("study") == "network" and "global_test" in data and "unknowns" in data:
        model = NetworkResponse
    else:
        return None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise actions.RequestError(from_pydantic(exc.errors())) from exc


def answer_for(
    data: Any,
    kind: str,
    action: str | None = None,
    time_limit_s: float | None = None,
    max_work: float | None = None,
) -> BaseModel:
    """The answer to draw: ``data`` itself when it is a saved answer, else the answer of
    running the request (``action``, by default the kind's own: analyze, or sweep)."""
    if kind not in plots.KINDS:
        raise refused("kind", f"must be one of {list(plots.KINDS)}")
    saved = saved_answer(data)
    if saved is not None:
        return saved
    return actions.run(
        data, action or DEFAULT_ACTION[kind], time_limit_s, compiled=True, max_work=max_work
    )


def draw(answer: BaseModel, kind: str, fmt: str = "svg") -> bytes:
    """SVG or PNG bytes of the figure; a figure the answer cannot give is refused."""
    if fmt not in plots.FORMATS:
        raise refused("format", f"must be one of {list(plots.FORMATS)}")
    try:
        fig = plots.figure(answer, kind)
    except ValueError as exc:
        raise refused("kind", str(exc)) from exc
    try:
        return plots.render(fig, fmt)
    except (ValueError, OverflowError) as exc:  # e.g. a PNG of more pixels than Agg draws
        raise refused("format", f"the figure cannot be drawn as {fmt}: {exc}") from exc
