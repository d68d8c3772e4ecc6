"""The SQP (BFGS, DAQP active-set QPs) against Ipopt on the small design NLPs, and the
per-structure choice between them."""

from __future__ import annotations

import pytest

from caldoe.optim.analysis import analyze
from caldoe.optim.design import DesignSettings, ipopt, optimize
from caldoe.optim.errors import InvalidInput
from caldoe.optim.studies import JOINT_ANGLE, LINK_PARAMETERS, POINT, PRECALIBRATION


@pytest.fixture(scope="module")
def source():  # type: ignore[no-untyped-def]
    return analyze(PRECALIBRATION).source


@pytest.mark.parametrize("study", [POINT, JOINT_ANGLE], ids=lambda s: s.name)
def test_sqp_reaches_ipopts_optimum_from_the_same_starts(source, study) -> None:  # type: ignore[no-untyped-def]
    by_ipopt = optimize(study, inputs=source, settings=DesignSettings(method="ipopt", agree=0))
    by_sqp = optimize(study, inputs=source, settings=DesignSettings(method="sqp", agree=0))
    assert by_sqp.method == "sqp" and by_sqp.hessian == "bfgs" and by_ipopt.method == "ipopt"
    assert [s.start for s in by_sqp.starts] == [s.start for s in by_ipopt.starts]
    assert by_sqp.status == "optimal"
    assert by_sqp.objective_value <= by_ipopt.objective_value * (1 + 1e-7)
    assert by_sqp.objective_value == pytest.approx(by_ipopt.objective_value, rel=1e-6)
    # (the set-ups may differ: both studies' optima come in mirror pairs, Z -> -Z)


def test_sqp_reports_the_same_active_constraints_and_multipliers_as_ipopt(source) -> None:  # type: ignore[no-untyped-def]
    # the point study's optimum sits on the focus sphere and a bound of X: the multipliers
    # (what a larger room would buy) must not depend on the method that found it
    by_ipopt = optimize(POINT, inputs=source, settings=DesignSettings(method="ipopt", agree=0))
    by_sqp = optimize(POINT, inputs=source, settings=DesignSettings(method="sqp", agree=0))
    a = {c.name: c.multiplier for c in by_ipopt.active_constraints}
    b = {c.name: c.multiplier for c in by_sqp.active_constraints}
    assert a.keys() == b.keys() and a
    for name, m in a.items():
        assert b[name] == pytest.approx(m, rel=1e-3, abs=1e-9 * max(abs(v) for v in a.values()))


def test_auto_measures_once_and_the_first_request_answers_as_the_later_ones(
    source,  # type: ignore[no-untyped-def]
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(ipopt, "_METHOD_CHOICE", type(ipopt._METHOD_CHOICE)())
    first = optimize(JOINT_ANGLE, inputs=source)
    assert len(ipopt._METHOD_CHOICE) == 1
    again = optimize(JOINT_ANGLE, inputs=source)
    assert first.method == again.method
    assert [s.objective_value for s in first.starts] == [s.objective_value for s in again.starts]
    assert first.setup == again.setup


def test_auto_keeps_ipopt_for_a_large_nlp(source) -> None:  # type: ignore[no-untyped-def]
    r = optimize(LINK_PARAMETERS, inputs=source, settings=DesignSettings(starts=1))
    assert r.method == "ipopt"


def test_sqp_refuses_a_large_nlp_and_a_hessian_it_does_not_use(source) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInput) as err:
        optimize(LINK_PARAMETERS, inputs=source, settings=DesignSettings(method="sqp"))
    assert err.value.field == "solver.method" and "at most 100 variables" in str(err.value)
    with pytest.raises(InvalidInput) as err:
        DesignSettings(method="sqp", hessian="exact")
    assert err.value.field == "solver.hessian"
    with pytest.raises(InvalidInput) as err:
        DesignSettings(method="newton")
    assert err.value.field == "solver.method"
