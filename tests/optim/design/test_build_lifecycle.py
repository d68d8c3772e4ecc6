"""A background NLP build owns nothing of its starter's, runs once per library, and ends
with its owner or at its limit, compiler and all (issues 24 and 28: builds and ``cc1``
processes outlived ``caldoe serve`` by half an hour and held a batch's pipe open)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import casadi as ca
import pytest

from caldoe.optim.design import compiled
from tests.procs import marked, slow_compiler, wait_until


def _tiny_nlp(k: float = 1.0) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    return x, p, ca.sumsqr(x) * k + p, x[0] - x[1]


@pytest.fixture
def slow_cc(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A cache of its own and a compiler that never finishes; yields the grandchild's
    marker.  Whatever a failed test left running is killed at the end."""
    cc, marker = slow_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("CALDOE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled, "_STARTED", {})
    yield marker
    for proc in marked(marker):
        proc.kill()


def _build_dirs(cache: Path) -> list[Path]:
    return list(cache.glob(".build-*"))


def test_a_build_ends_with_its_owner_and_leaves_no_folder(
    slow_cc: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    owner = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    monkeypatch.setenv(compiled.OWNER_ENV, str(owner.pid))
    target = compiled.start_build(*_tiny_nlp())
    build = compiled._STARTED[target]
    assert wait_until(lambda: marked(slow_cc), 60), "the compiler never started"
    assert _build_dirs(tmp_path / "cache")
    owner.kill()
    owner.wait()
    assert wait_until(lambda: build.poll() is not None, 10), "the build outlived its owner"
    assert wait_until(lambda: not marked(slow_cc), 5), "the compiler outlived its build"
    assert not _build_dirs(tmp_path / "cache")
    assert not target.exists()


def test_sigterm_to_a_build_removes_its_half_written_folder(slow_cc: str, tmp_path: Path) -> None:
    target = compiled.start_build(*_tiny_nlp())
    build = compiled._STARTED[target]
    assert wait_until(lambda: marked(slow_cc), 60)
    build.terminate()
    assert build.wait(10) != 0
    assert wait_until(lambda: not marked(slow_cc), 5)
    assert not _build_dirs(tmp_path / "cache")


def test_a_second_build_of_the_same_library_does_not_run(slow_cc: str) -> None:
    nlp = _tiny_nlp()
    target = compiled.start_build(*nlp)
    first = compiled._STARTED.pop(target)  # as if another process had started it
    assert wait_until(lambda: marked(slow_cc), 60)
    assert compiled._lock_held(target)
    assert compiled.start_build(*nlp) == target
    assert target not in compiled._STARTED  # adopted: nothing started
    second = compiled._spawn_build(compiled._oracle_text(*nlp), target, os.environ["CC"])
    assert second.wait(60) == compiled.BUSY
    assert len(marked(slow_cc)) == 1
    first.terminate()
    first.wait(10)


def test_the_compiler_is_stopped_whole_at_its_limit(
    slow_cc: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(compiled, "COMPILE_LIMIT_S", 3)
    target = compiled.start_build(*_tiny_nlp())
    build = compiled._STARTED[target]
    assert wait_until(lambda: marked(slow_cc), 60)
    assert build.wait(30) != 0
    assert not marked(slow_cc), "the compiler's child outlived the limit"
    assert "past 3 s" in compiled.log_path(target).read_text()
    assert not _build_dirs(tmp_path / "cache")


def test_a_build_holds_no_descriptor_of_its_starter(slow_cc: str) -> None:
    read_end, write_end = os.pipe()
    os.set_inheritable(write_end, True)  # as multiprocessing's resource tracker pipe is
    try:
        target = compiled.start_build(*_tiny_nlp())
        build = compiled._STARTED[target]
        assert wait_until(lambda: marked(slow_cc), 60)
        names = {
            int(fd): os.readlink(f"/proc/{build.pid}/fd/{fd}")
            for fd in os.listdir(f"/proc/{build.pid}/fd")
        }
        build.terminate()
        build.wait(10)
    finally:
        os.close(read_end)
        os.close(write_end)
    assert names[0] == os.devnull
    assert names[1].endswith(".log") and names[2] == names[1]
    # beyond its own lock and oracle files (and Python's), no pipe or socket of ours
    assert not [n for n in names.values() if n.startswith(("pipe:", "socket:"))], names


def test_a_real_build_still_lands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if compiled.compiler() is None:
        pytest.skip("no C compiler on this machine")
    monkeypatch.setenv("CALDOE_CACHE_DIR", str(tmp_path))
    path = compiled.compiled_nlp(*_tiny_nlp(2.0))
    assert path.exists() and not _build_dirs(tmp_path)
    solver = ca.nlpsol("s", "ipopt", str(path), {"ipopt.print_level": 0, "print_time": False})
    out = solver(x0=[1.0, 2.0], p=[0.5], lbg=0.0, ubg=0.0)
    assert float(out["f"]) == pytest.approx(0.5, abs=1e-6)
