"""The compiled design NLP gives the interpreted one's answer and is cached on disk."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from caldoe.optim.analysis import structure
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.design.compiled import _STALE_S, _sweep_stale, compiler
from caldoe.optim.design.ipopt import get_solver
from caldoe.optim.design.problem import Structure, build_nlp
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import PRECALIBRATION

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(autouse=True)
def _no_solver_built_before(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fresh in-process solver cache: a test before this one in the same process (a
    pytest worker runs several files) may have built these solvers from another cache."""
    from collections import OrderedDict

    from caldoe.optim.design import ipopt

    monkeypatch.setattr(ipopt, "_SOLVERS", OrderedDict())


def _precalibration_nlp():  # type: ignore[no-untyped-def]
    """The NLP ``optimize`` builds for the default pre-calibration request."""
    return build_nlp(
        Structure(
            structure(PRECALIBRATION, Instrument()),
            "closed_form",
            "worst_case",
            "sum_of_squares",
            0,
            (True, True, True),
        )
    )


def test_compiled_matches_interpreted_and_is_cached(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CALDOE_CACHE_DIR", str(tmp_path))
    plain = optimize(PRECALIBRATION, settings=DesignSettings(starts=4, hessian="exact"))
    fast = optimize(
        PRECALIBRATION,
        settings=DesignSettings(starts=4, hessian="exact", compiled=True, compile_wait=True),
    )
    nlp = _precalibration_nlp()
    assert get_solver(nlp, DesignSettings(starts=4, compiled=True, compile_wait=True)).compiled
    assert fast.status == "optimal"
    assert fast.objective_value == pytest.approx(plain.objective_value, rel=1e-9)
    for k, v in plain.setup.items():
        assert fast.setup[k] == pytest.approx(v, rel=1e-6, abs=1e-6)
    assert len(list(tmp_path.glob("nlp-*.so"))) == 1


def test_without_a_compiler_the_interpreted_nlp_answers(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    r = optimize(PRECALIBRATION, settings=DesignSettings(starts=2, compiled=True, max_iter=299))
    assert r.status == "optimal"


def test_a_background_build_serves_interpreted_then_compiled(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import time

    monkeypatch.setenv("CALDOE_CACHE_DIR", str(tmp_path))
    # a solver of its own (max_iter), one Hessian for the comparison
    settings = DesignSettings(starts=4, compiled=True, max_iter=301, hessian="exact")
    nlp = _precalibration_nlp()
    first = get_solver(nlp, settings)
    assert not first.compiled and first.pending is not None  # answers at once, interpreted
    plain = optimize(PRECALIBRATION, settings=settings)
    t_end = time.monotonic() + 300
    while not first.pending.exists() and time.monotonic() < t_end:
        time.sleep(0.5)
    later = get_solver(nlp, settings)
    assert later.compiled and later.pending is None
    fast = optimize(PRECALIBRATION, settings=settings)
    assert fast.objective_value == pytest.approx(plain.objective_value, rel=1e-9)


def test_large_nlps_are_not_compiled(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CALDOE_CACHE_DIR", str(tmp_path))
    settings = DesignSettings(compiled=True, compile_max_instructions=10, max_iter=302)
    nlp = _precalibration_nlp()
    solver = get_solver(nlp, settings)
    assert not solver.compiled and solver.pending is None and not list(tmp_path.iterdir())


def test_an_unfinished_builds_leftovers_are_swept_and_a_live_ones_kept(tmp_path: Path) -> None:
    old_dir, old_oracle = tmp_path / ".build-dead", tmp_path / ".oracle-dead.casadi"
    live_dir = tmp_path / ".build-live"
    for d in (old_dir, live_dir):
        d.mkdir()
        (d / "caldoe_nlp.c").write_text("int x;")
    old_oracle.write_text("{}")
    long_ago = time.time() - 2 * _STALE_S
    for path in (old_dir, old_oracle):
        os.utime(path, (long_ago, long_ago))
    _sweep_stale(tmp_path)
    assert not old_dir.exists() and not old_oracle.exists()
    assert (live_dir / "caldoe_nlp.c").exists()
