"""Newton-Euler dynamics against Pinocchio's RNEA, energy conservation, AD sensitivities."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.dynamics import Body, Dynamics, Friction
from caldoe.optim.kinematics import preset
from caldoe.optim.kinematics.presets import KERMACK_INERTIA
from caldoe.optim.robot import Link, Robot

pin = pytest.importorskip("pinocchio")


def kermack() -> Dynamics:
    bodies = tuple((Body(li.mass, li.com, li.inertia),) for li in KERMACK_INERTIA)
    return Dynamics(preset("kermack_3dof"), bodies)


def six_joint(convention: str = "dh", gamma: float = 0.0) -> Dynamics:
    """A 6-joint arm (PUMA-like lengths) with full inertia tensors, one prismatic joint."""
    h = np.pi / 2
    links = (
        Link(convention=convention, d=671.8, alpha=h),
        Link(convention=convention, a=431.8, gamma=gamma),
        Link(convention=convention, d=150.0, a=20.3, alpha=-h),
        Link(type="prismatic", convention=convention, d=431.8, alpha=h),
        Link(convention=convention, alpha=-h, theta=0.3),
        Link(convention=convention, d=56.5),
    )
    rng = np.random.default_rng(4)
    bodies = []
    for _ in links:
        a = rng.normal(size=(3, 3))
        bodies.append(
            (Body(float(rng.uniform(0.5, 15.0)), tuple(rng.uniform(-150, 150, 3)), a @ a.T * 0.05),)
        )
    base = np.eye(4)
    base[:3, 3] = [100.0, -50.0, 300.0]
    return Dynamics(Robot(links, base=base), tuple(bodies))


def _frames(dyn: Dynamics) -> tuple[list[np.ndarray], list[np.ndarray]]:
    n = dyn.robot.dof
    q, p = ca.SX.sym("q", n), ca.SX.sym("p", 5 * n)
    axes, frames = dyn._axis_frames(q, p)  # noqa: SLF001 - the reference needs the geometry
    f = ca.Function("f", [q, p], [*axes, *frames])
    out = [np.asarray(x) for x in f(np.zeros(n), dyn.robot.nominal_parameters)]
    return out[:n], out[n:]


def pinocchio_model(dyn: Dynamics):  # type: ignore[no-untyped-def]
    """The same chain built independently in Pinocchio from its frames at q = 0."""
    axes, frames = _frames(dyn)
    model = pin.Model()
    model.gravity.linear = np.array(dyn.gravity)
    parent, previous = 0, np.eye(4)
    for j, link in enumerate(dyn.robot.links):
        placement = np.linalg.inv(previous) @ axes[j]
        se3 = pin.SE3(placement[:3, :3], placement[:3, 3] * 1e-3)
        joint = pin.JointModelRZ() if link.type == "revolute" else pin.JointModelPZ()
        jid = model.addJoint(parent, joint, se3, f"j{j}")
        to_link = np.linalg.inv(axes[j]) @ frames[j]
        y = pin.SE3(to_link[:3, :3], to_link[:3, 3] * 1e-3)
        for body in dyn.bodies[j]:
            inertia = pin.Inertia(body.mass, np.array(body.com_mm) * 1e-3, body.inertia)
            model.appendBodyToJoint(jid, y.act(inertia), pin.SE3.Identity())
        parent, previous = jid, axes[j]
    return model


@pytest.mark.parametrize(
    "make",
    [kermack, six_joint, lambda: six_joint("skew", 0.02), lambda: six_joint("craig")],
    ids=["kermack", "dh6", "skew6", "craig6"],
)
def test_torques_equal_pinocchio_at_a_thousand_states(make) -> None:  # type: ignore[no-untyped-def]
    dyn = make()
    model = pinocchio_model(dyn)
    data = model.createData()
    n = dyn.robot.dof
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-np.pi, np.pi, (1000, n)) for _ in range(3))
    ours = dyn.torques(q, qd, qdd)
    theirs = np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(1000)])
    scale = np.abs(theirs).max(axis=0)
    assert np.max(np.abs(ours - theirs) / scale) < 1e-9


def test_mass_matrix_and_bias_equal_pinocchio() -> None:
    dyn = six_joint("skew", 0.01)
    model = pinocchio_model(dyn)
    data = model.createData()
    q = np.random.default_rng(1).uniform(-2, 2, dyn.robot.dof)
    qd = np.random.default_rng(2).uniform(-2, 2, dyn.robot.dof)
    p = dyn.robot.nominal_parameters
    m_ours = np.asarray(dyn.functions["mass"](q, p))
    m_pin = pin.crba(model, data, q)
    m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
    assert np.allclose(m_ours, m_pin, rtol=1e-10, atol=1e-12 * np.abs(m_pin).max())
    h_pin = pin.nonLinearEffects(model, data, q, qd)
    assert np.allclose(np.asarray(dyn.functions["bias"](q, qd, p)).ravel(), h_pin, rtol=1e-10)


def test_free_motion_keeps_its_energy_over_two_seconds() -> None:
    dyn = kermack()
    p = dyn.robot.nominal_parameters
    q0, qd0 = np.array([0.3, -0.4, 1.1]), np.array([0.5, -1.0, 0.8])
    times = np.linspace(0.0, 2.0, 21)
    qs, qds = dyn.simulate(q0, qd0, times, tol=1e-12)
    energy = [sum(float(e) for e in dyn.functions["energy"](qs[k], qds[k], p)) for k in range(21)]
    drift = np.max(np.abs(np.array(energy) - energy[0])) / abs(energy[0])
    assert drift < 1e-6, drift
    assert np.ptp(qs[:, 1]) > 0.5  # it does move: gravity swings the arm


def test_torque_sensitivities_to_misalignments_match_finite_differences() -> None:
    dyn = six_joint("skew")
    n = dyn.robot.dof
    q, qd, qdd, p = (ca.SX.sym(s, k) for s, k in (("q", n), ("qd", n), ("qdd", n), ("p", 5 * n)))
    tau = dyn.torque_expression(q, qd, qdd, p)
    jac = ca.Function("j", [q, qd, qdd, p], [ca.jacobian(tau, p)])
    f = ca.Function("t", [q, qd, qdd, p], [tau])
    rng = np.random.default_rng(3)
    x = [rng.uniform(-1, 1, n) for _ in range(3)]
    p0 = dyn.robot.nominal_parameters
    ad = np.asarray(jac(*x, p0))
    step = 1e-6
    for k in range(5 * n):
        e = np.zeros(5 * n)
        e[k] = step * max(1.0, abs(p0[k]))
        fd = (np.asarray(f(*x, p0 + e)) - np.asarray(f(*x, p0 - e))).ravel() / (2 * e[k])
        assert np.allclose(ad[:, k], fd, rtol=1e-5, atol=1e-7 * max(1.0, np.abs(ad).max()))


def test_friction_and_payload_add_what_they_should() -> None:
    base = kermack()
    n = base.robot.dof
    fric = Dynamics(base.robot, base.bodies, friction=Friction((0.5, 0.4, 0.3), (1.0, 2.0, 3.0)))
    q, qd, qdd = np.array([[0.1, 0.2, 0.3]]), np.array([[1.0, -2.0, 0.0]]), np.zeros((1, n))
    diff = fric.torques(q, qd, qdd) - base.torques(q, qd, qdd)
    assert np.allclose(diff, [[0.5 + 1.0, -0.8 - 2.0, 0.0]])
    # A payload 100 mm beyond the last link's end weighs on joints 2 and 3 at rest with
    # m g times its horizontal lever: at zero joints the arm lies along x, and the twist of
    # link 1 makes joints 2 and 3 turn about horizontal axes, so the levers are the lengths.
    loaded = base.with_payload(Body(2.0, (100.0, 0.0, 0.0)))
    q0 = np.zeros((1, n))
    extra = loaded.torques(q0, q0, q0) - base.torques(q0, q0, q0)
    weight = 2.0 * 9.80665
    assert abs(extra[0, 2]) == pytest.approx(weight * (0.4318 + 0.1), rel=1e-12)
    assert abs(extra[0, 1]) == pytest.approx(weight * (0.4572 + 0.4318 + 0.1), rel=1e-12)
    assert abs(extra[0, 0]) < 1e-12  # the waist turns about the vertical: no lever
