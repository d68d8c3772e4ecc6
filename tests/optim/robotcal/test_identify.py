"""Identification on a simulated UR5 with known geometric and compliance errors: recovery
within 3 sigma, the global test with the true and a wrong sigma, a blunder pose named, the
Jacobian against finite differences, and priors on dependent parameters."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.robotcal import identify
from caldoe.optim.robotcal.study import model_from

SIGMA = 0.01  # mm
N = 120


def _model(**extra):
    req = {"robot": {"preset": "ur5"}, "tools": {"SMR": [0.0, 0.0, 50.0]}, **extra}
    return model_from(req, ["SMR"])


def _truth(model, rng):
    """True errors on the identifiable parameters (chosen by the QR at the nominal values)."""
    q = rng.uniform(-np.pi, np.pi, (N, model.dof))
    cov = np.tile(np.eye(3) * SIGMA**2, (N, 1, 1))
    jw = identify._whiten(
        identify.whiteners(cov), model.jacobian(q, np.zeros(N, int), model.nominal)
    )
    kept = identify.choose_identifiable(jw, model.names, list(model.names), 1e-4).kept
    p = model.nominal.copy()
    for name in kept:
        kind = model.parameters[model.index[name]].kind
        size = {"angle": 2e-3, "length": 0.5, "compliance": 2e-5}.get(kind, 0.0)
        p[model.index[name]] += rng.normal(0, size)
    return q, cov, p


def _data(model, q, cov, p, rng, sigma=SIGMA):
    xyz = model.points(q, np.zeros(len(q), int), p) + rng.normal(0, sigma, (len(q), 3))
    return identify.Data(q, np.zeros(len(q), int), xyz, cov, tuple(f"P{i}" for i in range(len(q))))


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(7)
    model = _model(compliance="diagonal")
    q, cov, p = _truth(model, rng)
    return model, q, cov, p, _data(model, q, cov, p, rng)


def test_the_jacobian_is_the_finite_difference_of_the_points(case) -> None:
    model, q, _, _, _ = case
    p0 = model.nominal
    jac = model.jacobian(q[:3], np.zeros(3, int), p0)
    for name in ("theta2", "a3", "alpha4", "beta3", "base_rz", "tool_z", "c2"):
        k = model.index[name]
        h = 1e-6 if model.parameters[k].kind != "compliance" else 1e-8
        up, down = p0.copy(), p0.copy()
        up[k] += h
        down[k] -= h
        fd = (model.points(q[:3], [0, 0, 0], up) - model.points(q[:3], [0, 0, 0], down)) / (2 * h)
        assert np.allclose(jac[:, k], fd.ravel(), rtol=1e-6, atol=1e-6), name


def test_geometric_and_compliance_errors_are_recovered_within_3_sigma(case) -> None:
    model, _, _, p_true, data = case
    fit = identify.fit(model, data, list(model.names))
    assert fit.test_passed and not fit.scaled
    std = fit.std()
    assert any(n.startswith("c") for n in std)  # compliance identified with the geometry
    z = {n: (fit.p[model.index[n]] - p_true[model.index[n]]) / s for n, s in std.items()}
    assert max(abs(v) for v in z.values()) < 3.0, sorted(z.items(), key=lambda kv: -abs(kv[1]))[:3]
    assert fit.identifiability.condition_number > 1 and np.isfinite(
        fit.identifiability.condition_number
    )


def test_the_global_test_passes_with_the_true_sigma_and_fails_with_a_third(case) -> None:
    model, q, cov, p_true, data = case
    assert identify.fit(model, data, list(model.names)).test_passed
    wrong = identify.Data(data.q, data.target, data.xyz, cov / 9.0, data.pose)
    fit = identify.fit(model, wrong, list(model.names))
    assert not fit.test_passed and fit.scaled
    assert fit.variance_factor == pytest.approx(9.0, rel=0.25)


def test_a_blunder_pose_is_named_and_removed(case) -> None:
    model, q, cov, p_true, data = case
    xyz = data.xyz.copy()
    xyz[17] += [0.0, 0.3, -0.2]  # 0.36 mm: 36 sigma
    bad = identify.Data(data.q, data.target, xyz, cov, data.pose)
    fit = identify.fit_with_snooping(model, bad, list(model.names))
    assert [r["pose"] for r in fit.rejected] == ["P17"]
    assert fit.test_passed and len(fit.rows) == N - 1


def test_dependent_parameters_are_named_and_a_prior_on_one_is_an_answer(case) -> None:
    model, _, _, _, data = case
    fit = identify.fit(model, data, list(model.names))
    names = {d.name for d in fit.identifiability.dependent}
    assert "c1" in names  # joint 1's axis is vertical: no gravity torque, no compliance seen
    dep = next(d for d in fit.identifiability.dependent if d.combination)
    with_prior = identify.fit(model, data, list(model.names), prior={dep.name: 1e-3})
    assert dep.name in with_prior.identifiability.kept
    assert np.isfinite(with_prior.std()[dep.name])


def test_a_payload_adds_its_weight_to_the_gravity_torques() -> None:
    bare = _model(compliance="diagonal")
    loaded = _model(compliance="diagonal", payload={"mass_kg": 2.0, "com_mm": [0, 0, 0.0]})
    q = np.array([[0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0], [0.3, -0.5, 1.0, 0.2, 0.4, 0.0]])
    extra = loaded.gravity_torques(q) - bare.gravity_torques(q)
    # 2 kg at the flange: the shoulder carries 2 g times the flange's horizontal reach
    # from its axis
    assert np.all(np.abs(extra[:, 0]) < 1e-9)  # joint 1 is vertical: no gravity torque
    assert np.all(np.abs(extra[:, 1]) > 0.5)
    assert abs(extra[0, 1]) == pytest.approx(2 * 9.80665 * _reach(bare, q[0]), rel=1e-9)


def _reach(model, q) -> float:
    """The flange's horizontal distance from joint 2's axis, m (the UR5 at q[0])."""
    p = model.nominal.copy()
    for a in "xyz":
        p[model.index[f"tool_{a}"]] = 0.0
    x = model.points(q[None], [0], p)[0]
    # joint 2's axis: horizontal, through (0, 0, d1), along the base y axis at q1 = 0
    return abs(x[0]) / 1000.0
