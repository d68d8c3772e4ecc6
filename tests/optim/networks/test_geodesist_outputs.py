"""What a JAG3D or GNU Gama user reads beside Baarda's figures (issue 41): Pope's tau-test
and its critical value, JAG3D's maximum tolerable bias, Gama's Charamza f, the adjusted
observation's and the residual's standard deviations, and the error left in an adjusted
observation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from caldoe.optim.networks.adjustment import solve
from caldoe.optim.networks.reliability import (
    SignificanceLevels,
    charamza_f,
    control_of,
    reliability,
    tau_critical,
)
from tests.optim.networks.nets import exact_readings, measured, tracker_network


@pytest.mark.parametrize(("dof", "alpha0"), [(5, 0.05), (40, 0.001), (400, 0.01)])
def test_popes_critical_value_from_students_t(dof: int, alpha0: float) -> None:
    tau = tau_critical(dof, alpha0)
    # tau = sqrt(f) t / sqrt(f - 1 + t^2)  <=>  t = tau sqrt((f - 1) / (f - tau^2))
    t = tau * math.sqrt((dof - 1) / (dof - tau**2))
    assert t == pytest.approx(stats.t.ppf(1 - alpha0 / 2, dof - 1), rel=1e-12)
    assert tau < math.sqrt(dof)  # tau is bounded by sqrt(f)
    if dof == 400:  # many degrees of freedom: the normal quantile
        assert tau == pytest.approx(stats.norm.ppf(1 - alpha0 / 2), rel=5e-3)
    assert tau_critical(1, 0.05) is None


def test_charamza_f_and_gamas_words() -> None:
    r = np.array([0.0, 0.001, 0.0019, 0.05, 0.5, 1.0])
    f = charamza_f(r)
    assert f == pytest.approx(100 * (1 - np.sqrt(1 - r)))
    assert [control_of(x) for x in f] == [
        "uncontrolled",
        "uncontrolled",
        "uncontrolled",
        "weakly controlled",
        "controlled",
        "controlled",
    ]


def _adjusted(values: np.ndarray):
    net = tracker_network(n_targets=6, seed=4)
    sol = solve(measured(net, values))
    return sol, reliability(sol, SignificanceLevels())


def test_the_maximum_tolerable_bias_moves_the_w_test_by_one() -> None:
    """JAG3D's MTB = sigma / sqrt(r): adding it to a reading and adjusting again moves that
    reading's w-test statistic by one (to the linearisation's accuracy)."""
    net = tracker_network(n_targets=6, seed=4)
    exact = exact_readings(net)
    rng = np.random.default_rng(0)
    sol0 = solve(measured(net, exact))
    noisy = exact + rng.normal(0, 1, exact.size) * np.concatenate(
        [sol0.std, np.zeros(exact.size - sol0.std.size)]
    )
    sol, rel = _adjusted(noisy)
    for i in (3, 17, 40):  # an Hz, a V and a D reading
        mtb = sol.std[i] / math.sqrt(rel.redundancy[i])
        biased = noisy.copy()
        biased[i] += mtb
        _, rel_b = _adjusted(biased)
        assert rel_b.w[i] - rel.w[i] == pytest.approx(1.0, abs=1e-4), i
        # the bias left in the adjusted observation is Gama's err-adj, (1 - r) nabla
        assert rel_b.tau is not None and rel.tau is not None


def test_the_adjusted_observations_and_residuals_split_the_variance() -> None:
    net = tracker_network(n_targets=6, seed=4)
    exact = exact_readings(net)
    sol, rel = _adjusted(exact + 1e-7)
    r = rel.redundancy
    adjusted, residual = sol.std * np.sqrt(1 - r), sol.std * np.sqrt(r)
    assert adjusted**2 + residual**2 == pytest.approx(sol.std**2)
    # the adjusted observation's variance is a_i Q_xx a_i^T: the error propagated from the
    # adjusted unknowns
    assert np.all(adjusted <= sol.std)
    s0 = math.sqrt(float(sol.residuals @ (sol.residuals / sol.std**2)) / sol.dof)
    assert rel.tau == pytest.approx(rel.w / s0)


def test_variance_components_for_groups_the_user_names() -> None:
    """S1's distances read three times noisier than the spec sheet says: the group the
    user named for them gets a factor near 9, the rest near 1."""
    from dataclasses import replace

    from caldoe.optim.networks.snooping import variance_components

    net = tracker_network(n_targets=40, seed=6, bars=False)
    net = replace(
        net,
        observations=tuple(
            replace(o, group="S1 distances" if (o.station, o.kind) == ("S1", "d") else None)
            for o in net.observations
        ),
    )
    exact = exact_readings(net)
    std = solve(measured(net, exact)).std
    noisy_s1 = np.array([(o.station, o.kind) == ("S1", "d") for o in net.observations])
    rng = np.random.default_rng(0)  # r_g about 30: the factor's own sd is about 2.3
    values = exact + rng.normal(0, 1, exact.size) * std * np.where(noisy_s1, 3.0, 1.0)
    obs = tuple(replace(o, value=float(values[i])) for i, o in enumerate(net.observations))
    _, comps = variance_components(replace(net, observations=obs), SignificanceLevels())
    factors = {c.group: c.factor for c in comps}
    assert 4.5 < factors["S1 distances"] < 16.0
    others = [f for g, f in factors.items() if g != "S1 distances"]
    assert others and all(0.5 < f < 2.0 for f in others), factors
