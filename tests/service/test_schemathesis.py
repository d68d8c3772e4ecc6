"""Fuzz the OpenAPI with schemathesis: no input may produce a server error (bounded)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

schemathesis = pytest.importorskip("schemathesis")
from schemathesis import GenerationMode  # noqa: E402

from caldoe.service.http.app import create_app  # noqa: E402
from tests.service.conftest import make_settings  # noqa: E402

_APP = create_app(
    make_settings(Path(tempfile.mkdtemp(prefix="caldoe-fuzz-")), request_time_limit_s=1.0),
    dispatch=False,
)
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)
_DERIVED = r"/(sweep|figure)$"  # a study's request with a sweep block or a figure's query


def _operations(chosen: Any) -> list[Any]:
    return [r.ok() for r in chosen.get_all_operations()]


def fuzz(
    operation: Any,
    examples: int,
    check: Callable[[Any], None],
    modes: tuple[Any, ...] = (GenerationMode.POSITIVE, GenerationMode.NEGATIVE),
) -> None:
    """``examples`` cases of one operation, valid and invalid ones (``modes``), through
    ``check``.

    Each operation is its own pytest item (schemathesis's ``parametrize`` runs them as
    sub-tests, which the pytest-xdist workers the suite runs on do not run).
    """
    cases = st.one_of(*(operation.as_strategy(generation_mode=mode) for mode in modes))

    @given(case=cases)
    @settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def run(case: Any) -> None:
        check(case)

    run()


def _no_server_error(case: Any) -> None:
    response = case.call()
    assert response.status_code < 500 or _timed_out(response), (
        case.method,
        case.path,
        response.text[:500],
    )


def _timed_out(response: Any) -> bool:
    """The documented 504: a synchronous request ran past the time limit (1 s here, where a
    large study's solver is still being built) with no partial answer to give; or the
    documented 503 with Retry-After: the worker free for it was still starting within that
    limit (one an earlier request's overrun stopped is being replaced)."""
    if response.status_code == 503:
        return "still starting" in response.text and "retry-after" in response.headers
    return response.status_code == 504 and "time limit" in response.text


@pytest.mark.parametrize(
    "operation", _operations(schema.exclude(path_regex=_DERIVED)), ids=lambda o: o.label
)
def test_no_server_errors(operation: Any) -> None:
    fuzz(operation, 14, _no_server_error)


#: The sweep and figure routes take the analyze route's body (fuzzed above, 14 draws a
#: study) plus a sweep block or a query: fewer draws each, for the suite's time.
@pytest.mark.parametrize(
    "operation", _operations(schema.include(path_regex=_DERIVED)), ids=lambda o: o.label
)
def test_no_server_errors_on_sweeps_and_figures(operation: Any) -> None:
    fuzz(operation, 8, _no_server_error)


# -- with the API key set, and statefully along the jobs' links --------------------------------

KEY = "fuzz-key"
_KEYED_APP = create_app(
    make_settings(
        Path(tempfile.mkdtemp(prefix="caldoe-fuzz-keyed-")),
        request_time_limit_s=1.0,
        api_keys=[KEY],
    ),
    dispatch=False,
)
#: With a key set, the job routes are fuzzed (a key scopes the jobs it sees); the study
#: routes and POST /v1/jobs are the same code with the key or without, which the fuzz above
#: covers, and building the strategy of POST /v1/jobs's union of every study's request takes
#: 50 s: their refusal of a wrong key is checked route by route below.
keyed_schema = (
    schemathesis.openapi.from_asgi("/openapi.json", _KEYED_APP, headers={"X-API-Key": KEY})
    .include(path_regex="^/v1/(jobs|health)")
    .exclude(method="POST", path="/v1/jobs")
)


def test_every_route_refuses_a_wrong_key() -> None:
    from fastapi.testclient import TestClient

    routes = [
        (method.upper(), path)
        for path, item in _KEYED_APP.openapi()["paths"].items()
        for method in item
        if path != "/v1/health"
    ]
    assert len(routes) > 25  # every study's routes and the jobs'
    with TestClient(_KEYED_APP) as client:
        for method, path in routes:
            url = path.replace("{job_id}", "some-job")
            for headers in ({}, {"X-API-Key": "not-the-key"}):
                r = client.request(method, url, json={}, headers=headers)
                assert r.status_code == 401, (method, path, r.status_code)


def _keyed_check(case: Any) -> None:
    response = case.call(headers={"X-API-Key": KEY})
    assert response.status_code < 500 or _timed_out(response), (
        case.method,
        case.path,
        response.text[:500],
    )
    unauthenticated = case.call(headers={"X-API-Key": "not-the-key"})
    if case.path != "/v1/health" and response.status_code != 405:  # a method it does not serve
        assert unauthenticated.status_code == 401, (case.method, case.path)


@pytest.mark.parametrize("operation", _operations(keyed_schema), ids=lambda o: o.label)
def test_no_server_errors_with_the_key_set(operation: Any) -> None:
    fuzz(operation, 5, _keyed_check)


_STATEFUL_APP = create_app(
    make_settings(
        Path(tempfile.mkdtemp(prefix="caldoe-fuzz-stateful-")),
        request_time_limit_s=1.0,
        max_jobs_in_flight=10**6,
    ),
    dispatch=False,
)
stateful_schema = schemathesis.openapi.from_asgi("/openapi.json", _STATEFUL_APP)


class _NoServerErrors(stateful_schema.as_state_machine()):  # type: ignore[misc]
    """Sequences along the OpenAPI links: submit a job, then read, page and cancel it.

    Each sequence starts from an empty store, so a replay meets the state it was drawn in.
    """

    def setup(self) -> None:
        with _STATEFUL_APP.state.store._connect() as db:
            db.executescript("DELETE FROM items; DELETE FROM jobs;")

    def validate_response(self, response, case, **kwargs):  # type: ignore[no-untyped-def]
        assert response.status_code < 500, (case.method, case.path, response.text[:500])


TestJobsStatefully = _NoServerErrors.TestCase
TestJobsStatefully.settings = settings(
    max_examples=15,
    stateful_step_count=6,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)


# -- ST202: a body valid by the schema is refused only for a rule the schema states --------


def _stated_rules(study: str) -> list[str]:
    """Every ``x-rules`` phrase of a study's request schema and of the models it holds."""
    from caldoe.schemas import REQUEST_MODELS

    found: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            found.extend(node.get("x-rules", []))
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(REQUEST_MODELS[study].model_json_schema())
    return found


def _refused_only_by_stated_rules(case: Any) -> None:
    response = case.call()
    assert response.status_code < 500 or _timed_out(response), response.text[:500]
    if response.status_code != 422:
        return
    rules = _stated_rules(case.path.split("/")[3])
    for error in response.json()["errors"]:
        assert error["loc"] and error["msg"], error  # a field and a sentence, always
        if error["type"] == "invalid_input":
            continue  # a rule of the study's model, documented as such in the 422
        if error["type"] == "time_limit":
            continue  # valid work that outgrew the 1 s limit here, stopped at the field
            # that sized it (a 20,000-candidate pool, say): the documented 422, no rule
        assert any(rule in error["msg"] for rule in rules), (case.path, error, rules)


@pytest.mark.parametrize(
    "operation",
    _operations(schema.include(path_regex=r"^/v1/studies/[a-z_]+/analyze$")),
    ids=lambda o: o.label,
)
def test_a_valid_body_is_refused_only_by_a_rule_its_schema_states(operation: Any) -> None:
    """Schemathesis's positive_data_acceptance (ST202): what the schema allows is
    accepted, or refused for a rule between fields that the schema's x-rules state."""
    fuzz(operation, 10, _refused_only_by_stated_rules, modes=(GenerationMode.POSITIVE,))
