"""The application layer: a validated request in, a response out (no HTTP here).

The REST routes, the CLI and the batch runner all call :func:`parse`, :func:`analyze`
and :func:`optimize`.  Bad input raises :class:`RequestError` with one entry per offending
field (``loc`` as a list of path parts, ``msg`` the rule).

CasADi Functions and Ipopt solvers are cached per structure and must never be used by two
threads at once, so the three entry points take one process-wide lock (:data:`ENGINE`).
The service runs heavy work in single-threaded worker processes, where the lock is never
contended; it makes a threaded caller (a Dask worker with several threads, a user's own
thread pool) safe rather than fast.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from caldoe.optim import analysis as core_analysis
from caldoe.optim import budget
from caldoe.optim.catalogue import ANALYSIS_STUDIES, get_study
from caldoe.optim.chain import InputSource
from caldoe.optim.design import optimize as core_optimize
from caldoe.optim.errors import InvalidInput
from caldoe.optim.sweep import sweep as core_sweep
from caldoe.schemas import REQUEST_MODELS, RESPONSE_MODELS
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service import convert
from caldoe.service.http.refusal import from_pydantic
from caldoe.service.problems import RequestError

ENGINE = threading.RLock()

#: Progress of a multistart: (starts done, starts planned, best objective or None, seconds).
Progress = Callable[[int, int, float | None, float], None]
_F = TypeVar("_F", bound=Callable[..., Any])


#: The part of a request's time limit kept for its answer once the work has stopped: the
#: statistics of what was drawn, the conversion and JSON of a large answer, and its way
#: back to the HTTP process and the client all come after the core's last deadline check,
#: and on a busy machine they slow down as the work does.  A tenth of the limit, at most
#: :data:`ANSWER_RESERVE_S`.
ANSWER_SHARE = 0.1
ANSWER_RESERVE_S = 1.0


def work_time(time_limit_s: float) -> float:
    """What the work may take of a request's time limit (the rest is the answer's)."""
    return time_limit_s - min(ANSWER_SHARE * time_limit_s, ANSWER_RESERVE_S)


def _engine(fn: _F) -> _F:
    """Run ``fn(req, work time, ...)`` holding :data:`ENGINE`, inside its time budget and
    its work limit ``max_work`` (:mod:`optim.budget`: the core's long loops stop at the one
    and its sized loops refuse to start past the other).  The work time is
    :func:`work_time` of ``time_limit_s``: the answer keeps the rest."""

    @functools.wraps(fn)
    def locked(
        req: BaseModel,
        time_limit_s: float | None = None,
        *,
        max_work: float | None = None,
        **kwargs: Any,
    ) -> Any:
        work_s = None if time_limit_s is None else work_time(time_limit_s)
        with ENGINE, budget.time_limit(work_s), budget.work_limit(max_work):
            return fn(req, work_s, **kwargs)

    return locked  # type: ignore[return-value]


def parse(data: Any) -> BaseModel:
    """Validate a decoded JSON request against its study's model."""
    if not isinstance(data, dict):
        raise RequestError(
            [{"loc": [], "msg": "the request must be a JSON object", "type": "type_error"}]
        )
    study = data.get("study")
    model = REQUEST_MODELS.get(study) if isinstance(study, str) else None
    if model is None:
        raise RequestError(
            [
                {
                    "loc": ["study"],
                    "msg": f"unknown study {study!r}; known: {sorted(REQUEST_MODELS)}",
                    "type": "unknown_study",
                }
            ]
        )
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise RequestError(from_pydantic(exc.errors())) from exc


def _inputs(req: Any) -> tuple[InputSource | None, AnalyzeResponse | None]:
    study = get_study(req.study)
    if not study.inputs:
        return None, None
    if getattr(req, "baseline", None) is not None:
        return convert.baseline(study, req.baseline), None
    pre = req.precalibration
    try:
        a = core_analysis.upstream_analysis(get_study(pre.study), "precalibration", **_kwargs(pre))
    except InvalidInput as exc:
        raise RequestError.from_invalid(exc) from exc
    return a.source, convert.analysis_response(a)


def _kwargs(req: Any) -> dict[str, Any]:
    kw: dict[str, Any] = dict(
        setup=convert.given_values(req.setup),
        instrument=convert.instrument(req.instrument),
        estimator=req.estimator,
        coverage=req.coverage,
        lab=convert.given_values(req.lab),
    )
    if req.monte_carlo is not None:
        kw["monte_carlo"] = (req.monte_carlo.samples, req.monte_carlo.seed)
    names = get_study(req.study).request_options
    if names:
        kw["options"] = {n: getattr(req, n) for n in names}
    return kw


#: The share of a sweep's time limit that its points may take.
SWEEP_SHARE = 0.75


def _deadline(time_limit_s: float | None) -> float | None:
    return None if time_limit_s is None else time.monotonic() + time_limit_s


def _extras(req: Any) -> dict[str, Any]:
    return {
        k: getattr(req, k) for k in ("chi2_quantile", "kappa") if getattr(req, k, None) is not None
    }


@_engine
def analyze(req: BaseModel, time_limit_s: float | None = None) -> AnalyzeResponse:
    """Analyze the request's set-up; a Monte Carlo check stops at ``time_limit_s``."""
    r: Any = req
    try:
        inputs, precal = _inputs(r)
        a = core_analysis.analyze(
            get_study(r.study),
            inputs=inputs,
            **_kwargs(r),
            **_extras(r),
            deadline=_deadline(time_limit_s),
        )
    except InvalidInput as exc:
        raise RequestError.from_invalid(exc) from exc
    return convert.analysis_response(a, precal)


@_engine
def optimize(
    req: BaseModel,
    time_limit_s: float | None = None,
    *,
    compiled: bool = False,
    compile_wait: bool = False,
    on_start: Progress | None = None,
) -> OptimizeResponse:
    """Optimize the request's free set-up variables.

    The multistart stops at ``time_limit_s`` (or the request's own ``solver.time_limit_s``,
    whichever is smaller); an answer with no converged start then has status ``time_limit``.
    """
    r: Any = req
    try:
        inputs, precal = _inputs(r)
        result = core_optimize(
            get_study(r.study),
            inputs=inputs,
            free=r.free,
            bounds=r.bounds,
            objective=convert.objective(r.objective),
            settings=convert.settings(
                r.solver,
                time_limit_s,
                compiled=compiled,
                compile_wait=compile_wait,
                on_start=on_start,
            ),
            **_kwargs(r),
        )
    except InvalidInput as exc:
        raise RequestError.from_invalid(exc) from exc
    return convert.design_response(result, precal)


@_engine
def sweep(
    req: BaseModel, time_limit_s: float | None = None, *, compiled: bool = False
) -> SweepResponse:
    """Sweep the request's ``sweep.axes``; with ``optimize_rest`` each point is a design,
    and the sweep stops at ``time_limit_s`` (the answer then says it is not complete)."""
    r: Any = req
    if getattr(r, "sweep", None) is None:
        raise RequestError(
            [{"loc": ["sweep"], "msg": "give sweep.axes: what to vary", "type": "missing"}]
        )
    try:
        inputs, _ = _inputs(r)
        kw = _kwargs(r)
        kw.pop("coverage", None)
        kw.pop("monte_carlo", None)
        result = core_sweep(
            get_study(r.study),
            [(a.name, a.points(), a.tied, a.tied_ratio) for a in r.sweep.axes],
            inputs=inputs,
            optimize_rest=r.sweep.optimize_rest,
            free=r.free,
            bounds=r.bounds,
            objective=convert.objective(r.objective),
            settings=convert.settings(r.solver, time_limit_s, compiled=compiled),
            # the points get 75% of the limit, the answer the rest: building, encoding and
            # sending it costs about a fifth of the points' time (a 100 x 100 grid of
            # link_parameters: 8.5 s of points, then 1.5 s to convert and encode, and the
            # 37 MB to send), and on a busy machine both slow down alike
            deadline=_deadline(None if time_limit_s is None else SWEEP_SHARE * time_limit_s),
            **kw,
        )
    except InvalidInput as exc:
        raise RequestError.from_invalid(exc) from exc
    return convert.sweep_response(result)


ACTIONS = ("analyze", "optimize", "sweep")


def run(
    data: Any,
    action: str,
    time_limit_s: float | None = None,
    *,
    compiled: bool = False,
    max_work: float | None = None,
    on_start: Progress | None = None,
) -> BaseModel:
    """Parse and run ``action`` (``"analyze"``, ``"optimize"`` or ``"sweep"``) on a
    decoded request."""
    if action not in ACTIONS:
        raise RequestError(
            [
                {
                    "loc": ["action"],
                    "msg": "must be 'analyze', 'optimize' or 'sweep'",
                    "type": "value_error",
                }
            ]
        )
    req = parse(data)
    study = getattr(req, "study", None)
    if study in ANALYSIS_STUDIES:
        if action != "analyze":
            raise RequestError(
                [{"loc": ["action"], "msg": f"{study} only analyzes", "type": "value_error"}]
            )
        return run_analysis_study(req, time_limit_s, max_work=max_work)
    if action == "analyze":
        return analyze(req, time_limit_s, max_work=max_work)
    if action == "sweep":
        return sweep(req, time_limit_s, compiled=compiled, max_work=max_work)
    return optimize(req, time_limit_s, compiled=compiled, max_work=max_work, on_start=on_start)


@_engine
def run_analysis_study(req: BaseModel, time_limit_s: float | None = None) -> BaseModel:
    """An analysis-only study: plain data to the core and its answer into the response.

    A study whose request has ``time_limit_s`` gets it capped by the server's limit.
    """
    name = getattr(req, "study")  # noqa: B009 - every request model has one
    data = req.model_dump(mode="python")
    if time_limit_s is not None and "time_limit_s" in data:
        data["time_limit_s"] = min(data["time_limit_s"], time_limit_s)
    try:
        answer = ANALYSIS_STUDIES[name].run(data)
    except InvalidInput as exc:
        raise RequestError.from_invalid(exc) from exc
    return RESPONSE_MODELS[name].model_validate(answer)
