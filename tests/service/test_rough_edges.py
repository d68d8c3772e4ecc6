"""What a new user met on the way (issue 13's rough edges), tried as they met it: the
CLI as a command, REST over HTTP, the README as written, the install as pip makes it."""

from __future__ import annotations

import json
import logging
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.cli import main

from .conftest import EXAMPLES, example

ROOT = Path(__file__).resolve().parents[2]


def caldoe(*args: str, **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "caldoe", *args], capture_output=True, text=True, timeout=120, **kw
    )


# -- the command line --------------------------------------------------------------------


def test_version() -> None:
    from importlib.metadata import version

    done = caldoe("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"caldoe {version('caldoe')}"


def test_a_closed_pipe_ends_quietly() -> None:
    """``caldoe schema request | head``: the reader goes after a few bytes."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "caldoe", "schema", "request"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(200)
    proc.stdout.close()
    with proc.stderr:
        err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err and err == ""


def test_dask_without_the_extra_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    code = main(["batch", str(EXAMPLES / "batch.json"), "--dask", "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("caldoe: Dask needs the dask extra")
    assert err[0].endswith(f"{sys.executable} -m pip install 'caldoe[dask]'")


def test_serve_with_a_dask_scheduler_but_no_extra_says_so(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setenv("CALDOE_DASK_SCHEDULER", "tcp://127.0.0.1:1")
    assert main(["serve", "--no-warm"]) == 2
    assert "pip install 'caldoe[dask]'" in capsys.readouterr().err


def test_analyze_given_a_batch_file_says_run_batch(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(EXAMPLES / "batch.json")
    assert main(["analyze", path]) == 2
    assert f"run caldoe batch {path}" in capsys.readouterr().err


def test_batch_given_a_request_says_run_analyze(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(EXAMPLES / "precalibration.json")
    assert main(["batch", path]) == 2
    err = capsys.readouterr().err
    assert f"run caldoe analyze {path}" in err and f"caldoe optimize {path}" in err


def test_a_batch_item_without_its_study_is_named(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO('{"requests": [{"study": "point"}, {}]}'))
    assert main(["batch", "-"]) == 2
    err = capsys.readouterr().err
    assert "requests.1.study: name the item's study" in err
    assert "discriminator" not in err and "tag" not in err


# -- REST ---------------------------------------------------------------------------------

URL = "/v1/studies/precalibration/analyze"


def _only_error(r: Any) -> dict[str, Any]:
    assert r.status_code == 422, r.text
    body = r.json()
    assert len(body["errors"]) == 1, body
    e = body["errors"][0]
    assert e["loc"], "no empty loc"
    for internal in ("dictionary", "model_attributes", "Field required", "Input should"):
        assert internal not in e["msg"]
    return e  # type: ignore[no-any-return]


def test_a_top_level_array_is_explained(client: TestClient) -> None:
    e = _only_error(client.post(URL, content="[{}]", headers={"content-type": "application/json"}))
    assert e["loc"] == ["body"] and "JSON array" in e["msg"] and "POST /v1/jobs" in e["msg"]
    e = _only_error(
        client.post("/v1/jobs", content="[]", headers={"content-type": "application/json"})
    )
    assert '{"requests": [...]}' in e["msg"]


def test_an_empty_body_is_explained(client: TestClient) -> None:
    e = _only_error(client.post(URL, content="", headers={"content-type": "application/json"}))
    assert e["loc"] == ["body"] and "empty" in e["msg"]


@pytest.mark.parametrize("ctype", [None, "text/plain"])
def test_a_missing_content_type_is_explained(client: TestClient, ctype: str | None) -> None:
    headers = {"content-type": ctype} if ctype else {}
    r = client.post(URL, content=json.dumps({"study": "precalibration"}), headers=headers)
    e = _only_error(r)
    assert "Content-Type: application/json" in e["msg"]
    assert ("missing" if ctype is None else "text/plain") in e["msg"]


def test_the_study_in_the_url_is_enough(client: TestClient) -> None:
    r = client.post(URL, json={"setup": {"L": 1700}})
    assert r.status_code == 200, r.text
    assert r.json()["study"] == "precalibration" and r.json()["setup"]["L"] == 1700


def test_a_study_that_contradicts_the_url_is_refused(client: TestClient) -> None:
    e = _only_error(client.post(URL, json={"study": "point"}))
    assert e["loc"] == ["study"] and "precalibration study's route" in e["msg"]


def test_a_point_request_without_its_baseline_names_both_fields(client: TestClient) -> None:
    r = client.post("/v1/studies/point/analyze", json={})
    assert r.status_code == 422
    locs = [e["loc"] for e in r.json()["errors"]]
    assert locs == [["baseline"], ["precalibration"]]
    assert all(not e["msg"].startswith("Value error") for e in r.json()["errors"])


def test_every_request_is_logged(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="caldoe.access"):
        client.get("/v1/health")
        job = client.post("/v1/jobs", json={"requests": [{"study": "precalibration"}]})
        client.get(f"/v1/jobs/{job.json()['id']}")
        client.post(URL, json=[])
    lines = [r.getMessage() for r in caplog.records if r.name == "caldoe.access"]
    pattern = r"^(GET|POST) (\S+) (\d{3}) \d+\.\d ms( job=[0-9a-f]+)?$"
    assert all(re.match(pattern, x) for x in lines), lines
    assert lines[0].startswith("GET /v1/health 200 ")
    assert lines[1].startswith("POST /v1/jobs 202 ") and f"job={job.json()['id']}" in lines[1]
    assert lines[2].endswith(f"job={job.json()['id']}")
    assert lines[3].startswith(f"POST {URL} 422 ")
    assert job.headers["location"] == f"/v1/jobs/{job.json()['id']}"


# -- the README and the install -------------------------------------------------------------


def test_the_readme_says_how_to_reach_caldoe_before_its_first_bare_command() -> None:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    first_bare = next(
        i for i, b in enumerate(blocks) if re.search(r"^(echo .*\| )?caldoe ", b, flags=re.M)
    )
    before = "".join(blocks[: first_bare + 1])
    assert "source .venv/bin/activate" in before
    assert ".venv/bin/caldoe" in text


def test_the_install_claims_only_the_caldoe_name(tmp_path: Path) -> None:
    """``pip install .`` as a user runs it (a wheel built from the tree, installed into a
    folder of its own): caldoe is its only top-level package."""
    import shutil

    pip = [sys.executable, "-m", "pip"]
    tree = tmp_path / "tree"  # a copy: the build leaves build/ and *.egg-info where it runs
    shutil.copytree(
        ROOT,
        tree,
        ignore=shutil.ignore_patterns(
            ".venv",
            ".git",
            "build",
            "dist",
            "*.egg-info",
            "test-artifacts",
            "caldoe-data",
            "__pycache__",
            ".ruff_cache",
            ".hypothesis",
        ),
    )
    build = subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(tree)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = tmp_path.glob("caldoe-*.whl")
    with zipfile.ZipFile(wheel) as z:
        tops = {n.split("/")[0] for n in z.namelist()}
        assert "caldoe/service/http/static/index.html" in z.namelist()
    assert {t for t in tops if not t.endswith(".dist-info")} == {"caldoe"}
    target = tmp_path / "site"
    done = subprocess.run(
        [*pip, "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    # bin/ holds the caldoe command; every importable name is a folder or module here
    installed = {
        p.name for p in target.iterdir() if not p.name.endswith(".dist-info") and p.name != "bin"
    }
    assert installed == {"caldoe"}
    assert [p.name for p in (target / "bin").iterdir()] == ["caldoe"]
    assert not {"client", "service", "schemas", "optim"} & installed
    assert (target / "caldoe" / "optim" / "studies" / "precalibration.py").is_file()


def test_ci_runs_the_readmes_test_command() -> None:
    """The README's second command is what CI runs, the browser install included."""
    blocks = re.findall(r"```bash\n(.*?)\n```", (ROOT / "README.md").read_text(), flags=re.S)
    tests = [b for b in blocks if "python -m pytest" in b]
    assert len(tests) == 1 and "apt-get install" in tests[0] and "chromium" in tests[0]
    assert tests[0].strip() in (ROOT / ".ci" / "run").read_text()


# -- every bad field at once, in the user's words (issue 24) ------------------------------

#: pydantic's own words and type names, which never reach a user.
_PYDANTIC = ("constrained-float", "dict[", "Input should", "literal[", "Value error", "model_")


def test_three_bad_fields_get_three_errors_each_naming_its_field(client: TestClient) -> None:
    body = {
        "study": "precalibration",
        "instrument": {"length_accuracy_mm": -0.1, "azimuth_resolution_arcsec": "three"},
        "coverage": 1.5,
    }
    r = client.post(URL, json=body)
    assert r.status_code == 422, r.text
    errors = {".".join(map(str, e["loc"])): e["msg"] for e in r.json()["errors"]}
    assert errors == {
        "instrument.length_accuracy_mm": "must be >= 0, got -0.1",
        "instrument.azimuth_resolution_arcsec": "must be a number, got 'three'",
        "coverage": "must be < 1, got 1.5",
    }
    detail = r.json()["detail"]
    assert "instrument.length_accuracy_mm must be >= 0, got -0.1" in detail
    for word in _PYDANTIC:
        assert word not in r.text


@pytest.mark.parametrize(
    ("value", "loc", "msg"),
    [
        ("abc", ["instrument", "length_accuracy_mm"], "must be a number or an object, got 'abc'"),
        ({"R": -1}, ["instrument", "length_accuracy_mm", "R"], "must be >= 0, got -1"),
        ({"Q": 1}, ["instrument", "length_accuracy_mm", "Q"], "must be one of 'R', 'r1' or"),
    ],
)
def test_a_field_of_two_forms_gets_one_error_in_the_form_given(
    client: TestClient, value: Any, loc: list[str], msg: str
) -> None:
    """``length_accuracy_mm`` is a number or a map of them: pydantic's error for the form
    that was not given is dropped, and its type names are not the user's."""
    r = client.post(
        URL, json={"study": "precalibration", "instrument": {"length_accuracy_mm": value}}
    )
    assert r.status_code == 422, r.text
    (e,) = r.json()["errors"]
    assert e["loc"] == loc and e["msg"].startswith(msg), e
    for word in _PYDANTIC:
        assert word not in r.text


def test_a_body_of_many_unknown_keys_is_refused_small_and_at_once(client: TestClient) -> None:
    import time

    body = json.dumps({"study": "precalibration", **{f"k{i}": i for i in range(200_000)}})
    t0 = time.perf_counter()
    r = client.post(URL, content=body, headers={"content-type": "application/json"})
    took = time.perf_counter() - t0
    assert r.status_code == 422
    assert len(r.content) < 2_000
    assert r.json()["errors"][0]["type"] == "too_many_keys" and "200001 fields" in r.text
    assert took < 1.0, f"{took:.2f} s"


def test_many_bad_fields_are_listed_up_to_the_cap_and_counted(client: TestClient) -> None:
    from caldoe.service.http.refusal import MAX_LISTED

    body = {"study": "precalibration", **{f"k{i}": i for i in range(300)}}
    r = client.post(URL, json=body)
    errors = r.json()["errors"]
    assert len(errors) == MAX_LISTED + 1
    assert errors[-1]["msg"] == f"and {300 - MAX_LISTED} more errors not listed"


# -- the objective is what it says (issue 24) ----------------------------------------------


def _recomputed(answer: dict[str, Any]) -> float:
    """sum(w e^2) of the answer's own worst cases, in the objective's units."""
    total = 0.0
    for name, w in answer["objective_weights"].items():
        e = answer["estimates"][name]["worst_case"]
        e *= 3600.0 if answer["objective_units"][name] == "arcsec" else 1.0  # deg -> arcsec
        total += w * e * e
    return total


def test_the_objective_lists_exactly_what_it_sums_with_the_weights(client: TestClient) -> None:
    body = example("link_parameters.json")
    body["solver"] = {"starts": 2}
    r = client.post("/v1/studies/link_parameters/optimize", json=body)
    assert r.status_code == 200, r.text
    a = r.json()
    assert a["objective_weights"] == body["objective"]["weights"]  # the five asked for
    assert set(a["objective_units"]) == set(a["objective_weights"])
    assert len(a["estimates"]) == 23  # the others are estimated, not optimized for
    assert a["objective_value"] == pytest.approx(_recomputed(a), rel=1e-9)


def test_an_estimate_left_out_of_the_weights_keeps_its_default(client: TestClient) -> None:
    catalogue = {s["name"]: s for s in client.get("/v1/studies").json()["data"]}
    defaults = {q["name"]: q["default_weight"] for q in catalogue["precalibration"]["estimates"]}
    assert defaults == {"L": 1.0, "gamma1": 1.0, "gamma2": 1.0}
    body = {"study": "precalibration", "objective": {"weights": {"L": 2}}, "solver": {"starts": 2}}
    a = client.post("/v1/studies/precalibration/optimize", json=body).json()
    assert a["objective_weights"] == {"L": 2.0, "gamma1": 1.0, "gamma2": 1.0}
    assert a["objective_value"] == pytest.approx(_recomputed(a), rel=1e-9)
    jo = {q["name"]: q["default_weight"] for q in catalogue["joint_orientation"]["estimates"]}
    assert jo["theta_x"] == 1.0 and jo["X_c"] == 0.0  # a by-product weighs nothing


def test_the_optimize_table_names_the_objectives_terms(capsys: pytest.CaptureFixture[str]) -> None:
    from caldoe.service.actions import run
    from caldoe.service.report import tables

    body = example("link_parameters.json")
    body["solver"] = {"starts": 1}
    body["objective"]["weights"]["a1"] = 4
    text = tables.optimize_table(run(body, "optimize"))
    line = next(x for x in text.splitlines() if x.startswith("objective"))
    assert "a1 in mm x 4, a2 in mm, d1 in mm, d2 in mm, d3 in mm)" in line
    assert "X_c1" not in line
    header = next(x for x in text.splitlines() if x.startswith("setup "))
    assert header.split()[:4] == ["setup", "initial", "best", "unit"]
    r1 = next(x for x in text.splitlines() if x.startswith("R_1 "))
    assert r1.split()[3] == "mm"  # each set-up row says its unit
