"""The OpenAPI document is one standard tooling can use: it validates, and a client
generated from it by openapi-python-client reads the real answers and errors."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app
from tests.service.conftest import example, make_settings

pytest.importorskip("openapi_python_client")
openapi_spec_validator = pytest.importorskip("openapi_spec_validator")

BIN = Path(sys.executable).parent
KEY = "generated-client-key"


def _generate(schema: dict[str, Any], where: Path) -> None:
    spec = where / "openapi.json"
    spec.write_text(json.dumps(schema))
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run(
        [
            str(BIN / "openapi-python-client"),
            "generate",
            "--path",
            str(spec),
            "--output-path",
            str(where / "caldoe_api"),
            "--meta",
            "none",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ModuleType, TestClient]]:
    """The generated package (imported) and a served app with the API key set."""
    app = create_app(make_settings(tmp_path_factory.mktemp("gen-svc"), api_keys=[KEY]))
    where = tmp_path_factory.mktemp("gen")
    _generate(app.openapi(), where)
    sys.path.insert(0, str(where))
    try:
        with TestClient(app) as http:
            yield importlib.import_module("caldoe_api"), http
    finally:
        sys.path.remove(str(where))
        for name in [m for m in sys.modules if m == "caldoe_api" or m.startswith("caldoe_api.")]:
            del sys.modules[name]


def _client(api: ModuleType, http: TestClient, key: str | None = KEY) -> Any:
    if key is None:
        c = api.Client(base_url="http://testserver")
    else:
        c = api.AuthenticatedClient(
            base_url="http://testserver", token=key, prefix="", auth_header_name="X-API-Key"
        )
    c.set_httpx_client(http)
    http.headers.pop("X-API-Key", None)
    if key is not None:
        http.headers["X-API-Key"] = key
    return c


def _op(name: str) -> ModuleType:
    group = "health" if name == "health" else "jobs" if "job" in name else "studies"
    return importlib.import_module(f"caldoe_api.api.{group}.{name}")


def test_the_document_validates() -> None:
    app = create_app(make_settings(Path(os.environ.get("TMPDIR", "/tmp")) / "spec-check"))
    openapi_spec_validator.validate(app.openapi())
    keyed = create_app(
        make_settings(Path(os.environ.get("TMPDIR", "/tmp")) / "spec-check-k", api_keys=[KEY])
    )
    openapi_spec_validator.validate(keyed.openapi())
    # without keys no operation asks for one; with keys every one but health does
    plain = app.openapi()["paths"].values()
    assert all("security" not in op for ops in plain for op in ops.values())
    for path, ops in keyed.openapi()["paths"].items():
        for op in ops.values():
            assert ("security" in op) == (path != "/v1/health")
            assert (path == "/v1/health") or "401" in op["responses"]


def test_a_generated_client_reads_the_real_answers(generated) -> None:  # type: ignore[no-untyped-def]
    api, http = generated
    c = _client(api, http)
    health = _op("health").sync(client=c)
    assert health.status == "ok" and health.auth is True
    catalogue = _op("list_studies").sync(client=c)
    assert catalogue is not None
    models = importlib.import_module("caldoe_api.models")
    pre = _op("analyze_precalibration").sync(
        client=c, body=models.PrecalibrationRequest.from_dict(example("precalibration.json"))
    )
    assert pre.study == "precalibration" and pre.estimates
    opt = _op("optimize_precalibration").sync(
        client=c, body=models.PrecalibrationRequest.from_dict(example("precalibration.json"))
    )
    assert opt.status in ("optimal", "feasible") and opt.setup
    body = {**example("pose_design.json"), "candidates": {"count": 200}, "refine": False}
    design = _op("analyze_pose_design").sync(
        client=c, body=models.PoseDesignRequest.from_dict(body)
    )
    assert design.design.values.d_log_det is not None and design.gap is not None
    ik = _op("analyze_inverse_kinematics").sync(
        client=c,
        body=models.InverseKinematicsRequest.from_dict(example("inverse_kinematics_dh.json")),
    )
    assert ik.study == "inverse_kinematics"


def test_a_generated_client_runs_a_job_and_reads_its_lines(generated) -> None:  # type: ignore[no-untyped-def]
    api, http = generated
    c = _client(api, http)
    models = importlib.import_module("caldoe_api.models")
    job = _op("submit_job").sync(client=c, body=models.JobCreate.from_dict(example("batch.json")))
    end = time.monotonic() + 120
    while time.monotonic() < end:
        got = _op("get_job").sync(client=c, job_id=job.id)
        if got.status == "done":
            break
        time.sleep(0.2)
    assert got.status == "done"
    raw = _op("get_job_results").sync_detailed(client=c, job_id=job.id)
    lines = [models.ResultLine.from_dict(json.loads(x)) for x in raw.content.decode().splitlines()]
    assert [x.index for x in lines] == list(range(got.progress.total))
    # each line's result is read as the study's answer model, not a bare dict
    done = [x for x in lines if x.status == "done"]
    assert done and all(type(x.result).__name__.endswith("Response") for x in done)


def test_a_generated_client_reads_the_documented_errors(generated) -> None:  # type: ignore[no-untyped-def]
    api, http = generated
    c = _client(api, http)
    models = importlib.import_module("caldoe_api.models")
    refused = _op("analyze_precalibration").sync_detailed(
        client=c,
        body=models.PrecalibrationRequest.from_dict(
            {**example("precalibration.json"), "setup": {"r1": 5000.0}}
        ),
    )
    assert refused.status_code == 422
    assert isinstance(refused.parsed, models.ErrorBody)
    assert refused.parsed.detail.startswith("refused: ")
    assert refused.parsed.errors and refused.parsed.errors[0].loc
    missing = _op("get_job").sync_detailed(client=c, job_id="no-such-job")
    assert missing.status_code == 404 and isinstance(missing.parsed, models.ErrorBody)
    assert missing.parsed.errors == []
    stranger = _client(api, http, key="not-the-key")
    denied = _op("list_jobs").sync_detailed(client=stranger)
    assert denied.status_code == 401 and isinstance(denied.parsed, models.ErrorBody)
    assert denied.parsed.detail


def _model_name(study: str) -> str:
    return "".join(w.capitalize() for w in study.split("_")) + "Request"


def test_a_generated_client_parses_every_example_answer(generated) -> None:  # type: ignore[no-untyped-def]
    """Every example request of an analysis study (and the set-up studies' analyze) sent
    through the generated client: each answer parses as the model its route declares."""
    api, http = generated
    c = _client(api, http)
    models = importlib.import_module("caldoe_api.models")
    from caldoe.schemas import RESPONSE_MODELS

    examples_dir = Path(__file__).resolve().parents[2] / "examples"
    seen = set()
    for path in sorted(examples_dir.glob("*.json")):
        body = json.loads(path.read_text())
        study = body.get("study")
        if study is None:
            continue
        if path.name == "network_adjust.json":
            body["observations_csv"] = (examples_dir / "network_adjust.csv").read_text()
            op = "adjust_network"
        else:
            op = f"analyze_{study}"
        request = getattr(models, _model_name(study)).from_dict(body)
        answer = _op(op).sync_detailed(client=c, body=request)
        assert answer.status_code == 200, (path.name, answer.content[:300])
        want = RESPONSE_MODELS[study].__name__ if study in RESPONSE_MODELS else "AnalyzeResponse"
        assert type(answer.parsed).__name__ == want, path.name
        assert answer.parsed.study == study
        seen.add(study)
    assert set(RESPONSE_MODELS) <= seen
