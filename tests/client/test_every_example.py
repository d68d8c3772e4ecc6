"""Every example in ``examples/`` through both clients against a real server: each answer
is parsed as the response model its route declares in the OpenAPI document, and a few of
its fields are checked (before, the client read every answer as the set-up studies'
``AnalyzeResponse`` and failed on 13 of the 20 studies)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from caldoe.client import AsyncClient, Client
from caldoe.client._base import answer_model
from caldoe.schemas import RESPONSE_MODELS
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse
from tests.service.test_e2e import Server, _free_port

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CSV = (EXAMPLES / "network_adjust.csv").read_text()
REQUESTS = {
    p.name: json.loads(p.read_text())
    for p in sorted(EXAMPLES.glob("*.json"))
    if "study" in json.loads(p.read_text())
}


def _estimates(a: Any) -> None:
    assert isinstance(a, AnalyzeResponse)
    assert a.estimates and all(e.worst_case > 0 for e in a.estimates.values())


#: A check of a few fields per study, each one an answer of that study can fail.
CHECKS: dict[str, Callable[[Any], object]] = {
    "backlash": lambda a: a.dead_zone_deg > 0 and a.loading,
    "cross_coupling": lambda a: a.couplings,
    "dynamics": lambda a: a.samples and a.peak_torque,
    "identification": lambda a: a.status == "identified" and a.parameters,
    "inverse_kinematics": lambda a: a.solutions,
    "joint_correction": lambda a: a.corrected and a.std,
    "joint_misalignment": lambda a: a.relative and a.relative_std,
    "misalignment": lambda a: a.error_matrix and a.position_error_norm is not None,
    "network": lambda a: a.status == "converged" and a.targets and a.observations,
    "network_design": lambda a: a.status == "optimal" and a.stations and a.objective.value > 0,
    "pose_design": lambda a: a.status == "optimal" and a.poses,
    "robot_calibration": lambda a: (
        a.status == "converged"
        and a.validation["holdout"]["after"]["mean_mm"] < 3.0
        and a.urdf.startswith("<?xml")
    ),
    "positioning_accuracy": lambda a: a.ellipsoid is not None and a.covariance,
    "transmission_error": lambda a: a.amplitude_deg is not None and a.chi2 is not None,
}


def _check(name: str, answer: Any) -> None:
    study = REQUESTS[name]["study"]
    assert type(answer) is answer_model(
        study, "adjust" if name == "network_adjust.json" else "analyze"
    )
    if study in RESPONSE_MODELS:
        assert type(answer) is RESPONSE_MODELS[study]
        assert answer.study == study
        assert CHECKS[study](answer), f"{name}: {CHECKS[study]}"
    else:
        _estimates(answer)


def _call(c: Any, name: str) -> Any:
    """The client call a user makes for this example."""
    body = REQUESTS[name]
    if name == "network_adjust.json":  # the request, and its readings in a CSV file
        return c.adjust(body, csv=CSV)
    if body["study"] == "network_design":
        return c.design_network(body)
    return c.analyze(body)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("every") / "jobs.sqlite", _free_port())
    s.start()
    s.wait_workers()
    yield s
    s.stop()


def test_the_examples_cover_every_study() -> None:
    studies = {b["study"] for b in REQUESTS.values()}
    assert set(RESPONSE_MODELS) <= studies
    assert set(CHECKS) == set(RESPONSE_MODELS)


def test_every_example_through_the_sync_client(server: Server) -> None:
    with Client(server.url, timeout=180) as c:
        for name in REQUESTS:
            _check(name, _call(c, name))
        opt = c.optimize(REQUESTS["precalibration.json"])
        assert isinstance(opt, OptimizeResponse) and opt.status == "optimal" and opt.setup
        fig = json.loads((EXAMPLES / "figures" / "fig_5_2.json").read_text())
        sweep = c.sweep(fig)
        assert isinstance(sweep, SweepResponse) and len(sweep.points) > 2
        job = c.submit(json.loads((EXAMPLES / "batch.json").read_text())["requests"])
        assert job.wait(poll_s=0.1).progress.done == job.state.progress.total


def test_every_example_through_the_async_client(server: Server) -> None:
    async def go() -> None:
        async with AsyncClient(server.url, timeout=180) as c:
            names = list(REQUESTS)
            # as many at once as the server solves (CALDOE_MAX_CONCURRENT_SOLVES, 2): a
            # third heavy request would be answered 429, retry shortly
            gate = asyncio.Semaphore(2)

            async def one(name: str) -> Any:
                async with gate:
                    return await _call(c, name)

            answers = await asyncio.gather(*(one(n) for n in names))
            for name, answer in zip(names, answers):
                _check(name, answer)
            sweep = await c.sweep(json.loads((EXAMPLES / "figures" / "fig_5_2.json").read_text()))
            assert isinstance(sweep, SweepResponse) and sweep.points

    asyncio.run(go())


def test_figures_come_as_bytes_with_their_media_type(server: Server) -> None:
    with Client(server.url, timeout=180) as c:
        svg = c.figure(REQUESTS["precalibration.json"], kind="plan")
        assert svg.media_type == "image/svg+xml" and svg.content.lstrip().startswith(b"<")
        png = c.figure(REQUESTS["precalibration.json"], kind="budget", format="png")
        assert png.media_type == "image/png" and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        answer = c.analyze(REQUESTS["network_tracker.json"])
        plan = c.figure_of(answer, kind="plan")
        assert plan.media_type == "image/svg+xml" and b"<svg" in plan.content
        net = c.figure(REQUESTS["network_tracker.json"], kind="reliability")
        assert net.media_type == "image/svg+xml"
        cal = c.analyze(REQUESTS["robot_calibration.json"])
        report = c.figure_of(cal, kind="report", format="html")
        assert report.format == "html" and b"Conformity" in report.content
        errors = c.figure_of(cal, kind="validation")
        assert errors.media_type == "image/svg+xml" and b"<svg" in errors.content


def test_the_page_example_of_the_calibration_is_the_wam_files() -> None:
    """examples/robot_calibration.json (the page's and the clients' example) carries
    examples/wam's CSVs, the CLI's, unchanged."""
    body = REQUESTS["robot_calibration.json"]
    assert body["poses_csv"] == (EXAMPLES / "wam" / "grid.csv").read_text()
    assert body["holdout_csv"] == (EXAMPLES / "wam" / "holdout.csv").read_text()
    cli = json.loads((EXAMPLES / "wam" / "robot.json").read_text())
    assert {k: v for k, v in body.items() if not k.endswith("_csv") and k != "validation"} == {
        k: v for k, v in cli.items() if k != "validation"
    }


def test_a_call_for_a_route_that_does_not_exist_is_refused_before_sending() -> None:
    with pytest.raises(ValueError, match="network only analyzes"):
        answer_model("network", "optimize")
    with Client("http://127.0.0.1:9", retries=0) as c:  # nothing is sent
        with pytest.raises(ValueError, match="adjust takes a network request"):
            c.adjust({"study": "point"})
        with pytest.raises(ValueError, match="design_network takes a network_design"):
            c.design_network({"study": "network"})
