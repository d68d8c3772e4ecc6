"""The work of a request stops before its time limit, so that the answer is in by it."""

from __future__ import annotations

import time

import pytest

from caldoe.optim import budget
from caldoe.service import actions


@pytest.mark.parametrize(("limit", "work"), [(4.0, 3.6), (60.0, 59.0), (0.5, 0.45)])
def test_the_work_gets_the_limit_less_the_answers_reserve(limit: float, work: float) -> None:
    """CI's busy step: work stopped at its 4 s limit and its statistics, JSON and way back
    then took the answer 2 s past it.  The core's deadline checks, the study's own limits
    and the solver's wall time all get the work time: a tenth less, at most 1 s less."""
    seen: dict[str, float] = {}

    @actions._engine
    def job(req: object, time_limit_s: float | None) -> None:
        seen["passed"] = time_limit_s  # type: ignore[assignment]
        seen["left"] = budget.remaining()  # type: ignore[assignment]

    t0 = time.monotonic()
    job(None, limit)
    assert seen["passed"] == pytest.approx(work)
    assert work - (time.monotonic() - t0) <= seen["left"] <= work
    job(None, None)
    assert seen["passed"] is None and seen["left"] is None
