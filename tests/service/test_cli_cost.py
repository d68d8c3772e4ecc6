"""The command line answers at once: ``--help``, ``--version`` and an argument error load
none of the engine (issue 24: ``caldoe --help`` had cost 5.5 s of CPU)."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
HEAVY = ("casadi", "scipy", "numpy", "matplotlib", "cvxpy", "distributed", "pydantic", "uvicorn")


def test_importing_the_cli_loads_no_heavy_package() -> None:
    probe = (
        "import json, sys, caldoe.service.cli; "
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    assert json.loads(out.stdout) == []


def _cpu_seconds(argv: list[str]) -> tuple[float, subprocess.CompletedProcess[str]]:
    """CPU seconds (user + system) the command took: CPU time, not wall time, so a busy
    machine does not change it."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, done


@pytest.mark.parametrize(
    ("argv", "code", "says"),
    [
        (["--help"], 0, "usage: caldoe"),
        (["--version"], 0, "caldoe "),
        (["optimize"], 2, "the following arguments are required: file"),
        (["serve", "--port", "nine"], 2, "invalid int value"),
    ],
)
def test_help_version_and_argument_errors_cost_under_a_second_of_cpu(
    argv: list[str], code: int, says: str
) -> None:
    cpu, done = _cpu_seconds([str(BIN / "caldoe"), *argv])
    assert done.returncode == code, done.stderr
    assert says in done.stdout + done.stderr
    assert cpu <= 1.0, f"caldoe {' '.join(argv)} took {cpu:.2f} s of CPU"
