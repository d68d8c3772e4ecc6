"""The caldoe command line: analyze and optimize request files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from caldoe.service.cli import main
from caldoe.service.report import display

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(
    capsys: pytest.CaptureFixture[str],
    *args: str,
    stdin: str | None = None,
    monkeypatch: pytest.MonkeyPatch | None = None,
) -> tuple[int, str, str]:
    if stdin is not None and monkeypatch is not None:
        monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_optimize_the_thesis_example(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "optimize", str(EXAMPLES / "precalibration.json"))
    assert code == 0
    r = json.loads(out)
    assert r["status"] == "optimal" and r["solver"]["status"] == "optimal"
    assert r["objective_value"] <= r["initial_objective_value"]
    for name, (lo, hi) in r["bounds"].items():
        assert lo - 1e-6 <= r["setup"][name] <= hi + 1e-6
    est = r["estimates"]["gamma1"]
    assert est["unit"] == "deg" and est["contributions"]
    assert {"initial", "active_constraints", "solver", "covariance"} <= set(r)
    assert r["solver"]["successful_starts"] == len(r["solver"]["starts"])


def test_analyze_point_with_nested_precalibration(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point.json"))
    assert code == 0
    r = json.loads(out)
    assert set(r["estimates"]) == {"X", "Y", "Z"}
    assert r["ellipsoid"]["coverage"] == 0.95 and len(r["ellipsoid"]["radii"]) == 3
    assert len(r["zonotope_ellipsoid"]["axes"]) == 3
    assert r["monte_carlo"]["samples"] == 20000
    assert r["precalibration"]["study"] == "precalibration"
    assert r["inputs_origin"] == "precalibration"


def test_analyze_point_with_a_given_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point_baseline.json"))
    assert code == 0
    assert json.loads(out)["inputs_origin"] == "baseline"


def test_table_format(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "optimize", str(EXAMPLES / "precalibration.json"), "--format", "table"
    )
    assert code == 0
    assert "design status optimal" in out and "gamma1" in out and "active constraint" in out
    # rounded to the uncertainty, angles' uncertainties in arc-seconds (degrees beside),
    # zero as zero to the uncertainty's places
    answer = json.loads(run(capsys, "optimize", str(EXAMPLES / "precalibration.json"))[1])
    g1 = answer["estimates"]["gamma1"]
    assert abs(g1["value"]) < 1e-9  # zero by geometry: A's offset is the frame's origin
    row = next(x.split() for x in out.splitlines() if x.startswith("gamma1 "))
    worst_arcsec = float(f"{g1['worst_case'] * 3600:.2g}")
    places = display.significant(g1["standard_uncertainty"])[1]
    assert places >= 3 and row[1] == "0." + "0" * places
    assert row[2:5] == ["deg", f"{worst_arcsec:g}", "arcsec"]
    assert row[5] == f"({display.significant(g1['worst_case'])[0]}"
    assert "e-1" not in out.split("best set-up")[1].split("active constraint")[0]
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point.json"), "--format", "table")
    assert code == 0 and "ellipsoid" in out


def test_standard_input(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, out, _ = run(
        capsys, "analyze", "-", stdin='{"study": "precalibration"}', monkeypatch=monkeypatch
    )
    assert code == 0
    assert json.loads(out)["setup"]["L"] == 1610.0  # the thesis lab's default


def test_infeasible_lab_is_an_answer(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    req = {"study": "precalibration", "lab": {"min_focus_distance_mm": 4500}}
    code, out, _ = run(capsys, "optimize", "-", stdin=json.dumps(req), monkeypatch=monkeypatch)
    assert code == 0
    r = json.loads(out)
    assert r["status"] == "infeasible"
    assert {v["name"] for v in r["violated_constraints"]} == {"focus_Y1", "focus_Y2"}


BAD = [
    ('{"study": "precalibration", "setup": {"L": NaN}}', "setup.L", "finite"),
    ('{"study": "precalibration", "setup": {"L": Infinity}}', "setup.L", "finite"),
    (
        '{"study": "precalibration", "instrument": {"azimuth_resolution_arcsec": -3}}',
        "instrument.azimuth_resolution_arcsec",
        "must be >= 0, got -3",
    ),
    ('{"study": "precalibration", "bounds": {"L": [3000, 500]}}', "bounds", "must not exceed"),
    ('{"study": "precalibration", "setup": {"r1": 2000}}', "setup.r1", "smaller than R"),
    (
        '{"study": "precalibration", "setup": {"L": 600, "Y1": 1500, "Y2": 2500}}',
        "setup.L",
        "|Y1 - Y2|",
    ),
    (
        '{"study": "point", "setup": {"Y": -100}, "baseline": {"L": 1600, "covariance": '
        "[[1,0,0],[0,1,0],[0,0,1]]}}",
        "setup.Y",
        "in front",
    ),
    (
        '{"study": "point", "precalibration": {"study": "precalibration", "setup": {"r1": 5000}}}',
        "precalibration.setup.r1",
        "smaller than R",
    ),
    ('{"study": "precalibration", "colour": "red"}', "colour", "is not a field here"),
    ('{"study": "triangulate"}', "study", "unknown study"),
    ('{"study": "precalibration", "setup": {"L": "long"}}', "setup.L", "number"),
    (
        '{"study": "precalibration", "objective": {"weights": {"X": 1}}}',
        "objective",
        "must be one of the study's estimates",
    ),
    ('{"study": "point"}', "baseline", "exactly one of 'baseline' or 'precalibration'"),
    ("[1, 2]", "request", "JSON object"),
    ('{"study": ', "body", "malformed JSON"),
]


@pytest.mark.parametrize(("body", "field", "words"), BAD)
@pytest.mark.parametrize("command", ["analyze", "optimize"])
def test_bad_input_exits_2_naming_the_field(
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    command: str,
    body: str,
    field: str,
    words: str,
) -> None:
    code, out, err = run(capsys, command, "-", stdin=body, monkeypatch=monkeypatch)
    assert code == 2
    assert out == ""
    assert f"caldoe: {field}" in err
    assert words in err


def test_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "analyze", str(tmp_path / "none.json"))
    assert code == 2 and "cannot read" in err


def test_a_binary_file_is_refused_without_a_traceback(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    f = tmp_path / "x.bin"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff")
    code, _, err = run(capsys, "analyze", str(f))
    assert code == 2 and "not a UTF-8 JSON text file" in err and "Traceback" not in err


def test_an_oversized_file_is_refused_before_it_is_read_whole(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("caldoe.service.cli.MAX_FILE_BYTES", 100)
    f = tmp_path / "big.json"
    f.write_text(json.dumps({"study": "precalibration", "pad": "x" * 500}))
    code, _, err = run(capsys, "analyze", str(f))
    assert code == 2 and "larger than 100 bytes" in err


def test_batch_out_into_a_missing_folder_names_the_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "no" / "such" / "dir.jsonl"
    code, _, err = run(capsys, "batch", str(EXAMPLES / "batch.json"), "--out", str(out))
    assert code == 2 and "--out" in err and "Traceback" not in err


def test_resume_runs_only_the_missing_items(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    batch = tmp_path / "b.json"
    batch.write_text(
        json.dumps({"requests": [{"id": f"r{i}", "study": "precalibration"} for i in range(4)]})
    )
    out = tmp_path / "out.jsonl"
    code, _, _ = run(capsys, "batch", str(batch), "--out", str(out), "--no-progress")
    assert code == 0
    lines = out.read_text().splitlines()
    # as an interruption leaves it: two whole lines and one cut short
    out.write_text(lines[0] + "\n" + lines[2] + "\n" + lines[3][:20])
    code, _, _ = run(capsys, "batch", str(batch), "--resume", str(out), "--no-progress")
    assert code == 0
    again = [json.loads(x) for x in out.read_text().splitlines()]
    assert sorted(x["index"] for x in again) == [0, 1, 2, 3]  # each once, none redone
    assert {x["id"] for x in again} == {"r0", "r1", "r2", "r3"}


def _as_from_a_terminal() -> None:
    """SIGINT as a shell leaves it for the command it starts: default and unblocked,
    whatever the test process (or the pytest worker running it) had."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@pytest.mark.parametrize("when", ["while the workers load", "after the first line"])
def test_ctrl_c_leaves_only_true_lines(tmp_path: Path, when: str) -> None:
    """SIGINT to the whole process group, as a terminal sends it: while the worker
    processes still import the engine (once, a traceback from each), or mid-batch."""
    import os
    import signal
    import subprocess
    import sys
    import time

    batch = tmp_path / "b.json"
    items = [
        {  # every start run, by Ipopt, so SIGINT finds work left
            "id": f"r{i}",
            "study": "precalibration",
            "action": "optimize",
            "solver": {"starts": 60, "agree": 0, "method": "ipopt"},
        }
        for i in range(40)
    ]
    batch.write_text(json.dumps({"requests": items}))
    out = tmp_path / "out.jsonl"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "caldoe.service.cli",
            "batch",
            str(batch),
            "--out",
            str(out),
            "--workers",
            "2",
            "--no-progress",
        ],
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_from_a_terminal,
    )
    import psutil

    t_end = time.monotonic() + 120
    if when == "while the workers load":  # both worker processes exist, neither is ready
        while time.monotonic() < t_end and len(psutil.Process(proc.pid).children()) < 2:
            time.sleep(0.02)
        # past the few milliseconds in which the parent starts a child with SIGINT ignored
        # (a signal that lands exactly then is lost, as executors._Worker._start says); the
        # children import the engine for seconds more
        time.sleep(0.3)
    else:
        while time.monotonic() < t_end and (not out.exists() or not out.read_text()):
            time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(lines) < 40 and (lines or when == "while the workers load")
    assert all(x["status"] == "done" for x in lines)  # no false worker_crash line
    # the resume finishes what is missing, each index once; its items need not be the
    # interrupted run's 60 starts (--resume goes by index), and 4 cost a fifteenth
    for item in items:
        item["solver"]["starts"] = 4
    batch.write_text(json.dumps({"requests": items}))
    code = subprocess.run(
        [
            sys.executable,
            "-m",
            "caldoe.service.cli",
            "batch",
            str(batch),
            "--resume",
            str(out),
            "--workers",
            "2",
            "--no-progress",
        ],
        capture_output=True,
        timeout=600,
    ).returncode
    assert code == 0
    final = [json.loads(x) for x in out.read_text().splitlines()]
    assert sorted(x["index"] for x in final) == list(range(40))


def test_optimize_prints_one_progress_line_per_start_on_a_terminal(tmp_path: Path) -> None:
    import os
    import pty
    import sys

    request = tmp_path / "r.json"
    request.write_text(json.dumps({"study": "precalibration", "solver": {"starts": 4, "agree": 0}}))
    pid, fd = pty.fork()
    if pid == 0:  # the child: standard error is the terminal, standard output a file
        out = os.open(str(tmp_path / "out.json"), os.O_WRONLY | os.O_CREAT)
        os.dup2(out, 1)
        os.execv(
            sys.executable, [sys.executable, "-m", "caldoe.service.cli", "optimize", str(request)]
        )
    seen = b""
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
    _, status = os.waitpid(pid, 0)
    lines = [x for x in seen.decode().splitlines() if x.startswith("caldoe: start")]
    assert os.waitstatus_to_exitcode(status) == 0
    assert [x.split(",")[0] for x in lines] == [f"caldoe: start {k} of 4" for k in (1, 2, 3, 4)]
    assert "best objective" in lines[-1]
    assert "caldoe: solver ready, 4 starts planned" in seen.decode()
    assert json.loads((tmp_path / "out.json").read_text())["status"] == "optimal"


def test_optimize_prints_no_progress_when_standard_error_is_not_a_terminal(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = run(capsys, "optimize", str(EXAMPLES / "precalibration.json"))
    assert code == 0 and "caldoe: start" not in err


def test_sweep_prints_a_table_and_runs_as_a_batch_item(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    body = {
        "study": "precalibration",
        "sweep": {"axes": [{"name": "L", "start": 1000, "stop": 2000, "num": 3}]},
    }
    request = tmp_path / "s.json"
    request.write_text(json.dumps(body))
    code, out, _ = run(capsys, "sweep", str(request), "--format", "table")
    assert code == 0 and "precalibration sweep" in out and "L worst" in out
    assert out.count(" ok") == 3
    code, out, _ = run(capsys, "sweep", str(request))
    assert code == 0 and len(json.loads(out)["points"]) == 3
    batch = tmp_path / "b.json"
    batch.write_text(json.dumps({"requests": [{**body, "id": "s", "action": "sweep"}]}))
    lines = tmp_path / "out.jsonl"
    code, _, _ = run(capsys, "batch", str(batch), "--out", str(lines), "--no-progress")
    (line,) = [json.loads(x) for x in lines.read_text().splitlines()]
    assert code == 0 and line["status"] == "done" and line["action"] == "sweep"
    assert [p["values"]["L"] for p in line["result"]["points"]] == [1000, 1500, 2000]
    # without a sweep block, a sweep is refused on that field
    request.write_text(json.dumps({"study": "precalibration"}))
    code, _, err = run(capsys, "sweep", str(request))
    assert code != 0 and "sweep" in err and "Traceback" not in err


def test_an_adjustment_that_does_not_converge_exits_4_and_its_table_says_so_first(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from caldoe.optim.networks import adjustment
    from caldoe.optim.networks import study as network_study

    # one Gauss-Newton step from the rough approximate layout cannot converge
    monkeypatch.setattr(
        network_study, "solve", lambda net, **kw: adjustment.solve(net, max_iterations=1)
    )
    body = json.loads((EXAMPLES / "network_adjust.json").read_text())
    body["snooping"] = False
    req = tmp_path / "net.json"
    req.write_text(json.dumps(body))
    code, out, err = run(
        capsys,
        "analyze",
        str(req),
        "--csv",
        str(EXAMPLES / "network_adjust.csv"),
        "--format",
        "table",
    )
    assert code == 4, err
    assert out.splitlines()[0].startswith("NOT CONVERGED")
    assert "did not converge" in err
    code, out, _ = run(capsys, "analyze", str(req), "--csv", str(EXAMPLES / "network_adjust.csv"))
    assert code == 4 and json.loads(out)["status"] == "not_converged"
