"""Inverse and forward dynamics of any chain caldoe describes, in CasADi.

The recursive Newton-Euler algorithm (Luh, Walker and Paul 1980), written in the world
frame so that one recursion serves every link convention (``dh``, ``craig`` and seed
003's ``skew``, misalignments included):

* joint ``j`` turns (or slides) about the z axis of its *axis frame* ``A_j``: the previous
  link frame for ``dh``/``skew`` (``T_j = A_j Rot(z, theta) Trans(z, d) Trans(x, a)
  Rot(x, alpha) Rot(y, gamma)``), the previous link frame moved by ``Rot(x, alpha)
  Trans(x, a)`` for ``craig``;
* outward: angular velocity and acceleration of each link, the acceleration of its axis
  point ``p_j`` (a point of both links for a revolute joint; Coriolis ``2 w x z qd`` for a
  prismatic one) and of its centre of mass, with gravity as an upward acceleration of the
  base (``a_0 = -g``);
* inward: the force and moment each link receives from its parent at ``p_j``; the joint
  torque is their component along the axis, plus viscous and Coulomb friction.

Every link parameter (``theta, d, a, alpha, gamma`` per link, mm and rad) is a symbol of
the generated functions, so the torques' sensitivities to misalignments come by AD.  The
chain's lengths are in mm; the dynamics is in SI (m, kg, kg m^2, N m): a prismatic
joint's value, rate and acceleration are in m, m/s, m/s^2 and its generalized force in N.
Forward dynamics solves ``M(q) qdd = tau - h(q, qd)`` with ``M`` and ``h`` from the same
recursion and integrates it with CasADi's CVODES (seed 003 IV: the ideal robot's torques
driving the misaligned one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot, rot, trans

MM = 1e-3  # m per mm
GRAVITY = (0.0, 0.0, -9.80665)  # m/s^2, in the base's world frame


@dataclass(frozen=True)
class Body:
    """A rigid body fixed to a link: mass (kg), centre of mass in the link frame (mm),
    inertia about the centre of mass in the link frame's axes (3x3, kg m^2)."""

    mass: float
    com_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        object.__setattr__(self, "inertia", inertia)
        if not (np.isfinite(self.mass) and self.mass >= 0):
            raise InvalidInput("inertia.mass", "must be a finite mass >= 0 kg")
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise InvalidInput("inertia.inertia", "must be 3 principal moments or a 3x3 tensor")
        symmetric = np.allclose(inertia, inertia.T, atol=1e-12)
        if not symmetric or np.linalg.eigvalsh(inertia)[0] < -1e-12:
            raise InvalidInput("inertia.inertia", "must be symmetric positive semidefinite")


@dataclass(frozen=True)
class Friction:
    """Joint friction: ``tau_f = viscous qd + coulomb sign(qd)`` per joint (N m s, N m)."""

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class Dynamics:
    """A robot with one or more bodies per link (a payload is one more body on the last)."""

    robot: Robot
    bodies: tuple[tuple[Body, ...], ...]
    gravity: tuple[float, float, float] = GRAVITY
    friction: Friction | None = None

    def __post_init__(self) -> None:
        if len(self.bodies) != self.robot.dof:
            raise InvalidInput("inertia", f"needs the bodies of {self.robot.dof} links")
        if self.friction is not None:
            n = self.robot.dof
            if len(self.friction.viscous) != n or len(self.friction.coulomb) != n:
                raise InvalidInput("friction", f"needs {n} viscous and {n} Coulomb values")

    @property
    def chain_to_si(self) -> FloatArray:
        """Per joint, the dynamics' unit per the chain's: 1 for a revolute joint (rad), 1e-3
        for a prismatic one (the chain's mm, the dynamics' m)."""
        return np.array([1.0 if link.type == "revolute" else MM for link in self.robot.links])

    def with_payload(self, payload: Body) -> Dynamics:
        """The same robot carrying ``payload`` (in the last link's frame)."""
        bodies = (*self.bodies[:-1], (*self.bodies[-1], payload))
        return Dynamics(self.robot, bodies, self.gravity, self.friction)

    # -- the recursion ---------------------------------------------------------------------

    def _axis_frames(self, q: ca.SX, p: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:
        """Each joint's axis frame ``A_j`` and each link frame ``T_j`` (world, mm)."""
        links = self.robot.links
        t = ca.SX(self.robot.base)
        axes, frames = [], []
        for j, link in enumerate(links):
            theta, d, a, alpha, gamma = (p[5 * j + i] for i in range(5))
            if link.type == "revolute":
                theta = theta + q[j]
            else:
                d = d + q[j] / MM  # the dynamics' prismatic joints are in m, the chain's in mm
            if link.convention == "craig":
                axis = t @ rot("x", alpha) @ trans("x", a)
                t = axis @ rot("z", theta) @ trans("z", d) @ rot("y", gamma)
            else:
                axis = t
                t = axis @ rot("z", theta) @ trans("z", d) @ trans("x", a) @ rot("x", alpha)
                t = t @ rot("y", gamma)
            axes.append(axis)
            frames.append(t)
        return axes, frames

    def torque_expression(
        self, q: ca.SX, qd: ca.SX, qdd: ca.SX, p: ca.SX, gravity: bool = True
    ) -> ca.SX:
        """Joint torques (N m; N for a prismatic joint) by Newton-Euler (module docstring)."""
        n = self.robot.dof
        axes, frames = self._axis_frames(q, p)
        g = ca.DM(self.gravity) if gravity else ca.DM.zeros(3)
        w = ca.SX.zeros(3)
        dw = ca.SX.zeros(3)
        acc = -g  # of the previous axis point, as a point of the previous link
        prev = ca.SX(self.robot.base)[:3, 3] * MM
        kinds = [link.type for link in self.robot.links]
        state = []
        for j in range(n):
            z = axes[j][:3, 2]
            pj = axes[j][:3, 3] * MM
            r = pj - prev
            acc = acc + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r))
            if kinds[j] == "revolute":
                dw = dw + z * qdd[j] + ca.cross(w, z * qd[j])
                w = w + z * qd[j]
            else:
                acc = acc + z * qdd[j] + 2 * ca.cross(w, z * qd[j])
            rot_j = frames[j][:3, :3]
            origin = frames[j][:3, 3] * MM
            force, moment = ca.SX.zeros(3), ca.SX.zeros(3)  # about p_j
            for body in self.bodies[j]:
                c = origin + rot_j @ ca.DM(body.com_mm) * MM
                rc = c - pj
                a_c = acc + ca.cross(dw, rc) + ca.cross(w, ca.cross(w, rc))
                inertia = rot_j @ ca.DM(body.inertia) @ rot_j.T
                f_b = body.mass * a_c
                force += f_b
                moment += inertia @ dw + ca.cross(w, inertia @ w) + ca.cross(rc, f_b)
            state.append((z, pj, force, moment))
            prev = pj
        tau = [ca.SX(0)] * n
        f_out, n_out, p_out = ca.SX.zeros(3), ca.SX.zeros(3), None
        for j in reversed(range(n)):
            z, pj, force, moment = state[j]
            n_j = moment + n_out + (ca.cross(p_out - pj, f_out) if p_out is not None else 0)
            f_j = force + f_out
            tau[j] = ca.dot(z, n_j) if kinds[j] == "revolute" else ca.dot(z, f_j)
            f_out, n_out, p_out = f_j, n_j, pj
        out = ca.vertcat(*tau)
        if self.friction is not None:
            out += ca.DM(self.friction.viscous) * qd + ca.DM(self.friction.coulomb) * ca.sign(qd)
        return out

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """``tau(q, qd, qdd, p)``, its Jacobian ``dtau_dp`` (the misalignment sensitivities),
        ``mass(q, p)``, ``bias(q, qd, p)`` (gravity, Coriolis,
        centrifugal and friction torques), ``gravity(q, p)``, ``energy(q, qd, p)`` (kinetic,
        potential: J) and ``qdd(q, qd, tau, p)`` (forward dynamics)."""
        n = self.robot.dof
        q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        p = ca.SX.sym("p", 5 * n)
        tau_in = ca.SX.sym("tau", n)
        tau = self.torque_expression(q, qd, qdd, p)
        zero = ca.SX.zeros(n)
        mass = ca.jacobian(tau, qdd)  # tau is affine in qdd
        bias = ca.substitute(tau, qdd, zero)
        grav = ca.substitute(bias, qd, zero)  # friction vanishes at rest (sign(0) = 0)
        kinetic = 0.5 * ca.dot(qd, ca.substitute(mass, qdd, zero) @ qd)
        potential = self._potential(q, p)
        accel = ca.solve(ca.substitute(mass, qdd, zero), tau_in - bias)
        return {
            "tau": ca.Function("tau", [q, qd, qdd, p], [tau], ["q", "qd", "qdd", "p"], ["tau"]),
            "dtau_dp": ca.Function("dtau_dp", [q, qd, qdd, p], [ca.densify(ca.jacobian(tau, p))]),
            "mass": ca.Function("mass", [q, p], [ca.densify(ca.substitute(mass, qdd, zero))]),
            "bias": ca.Function("bias", [q, qd, p], [bias]),
            "gravity": ca.Function("gravity", [q, p], [grav]),
            "energy": ca.Function("energy", [q, qd, p], [kinetic, potential]),
            "qdd": ca.Function("qdd", [q, qd, tau_in, p], [accel]),
        }

    def _potential(self, q: ca.SX, p: ca.SX) -> ca.SX:
        _, frames = self._axis_frames(q, p)
        g = ca.DM(self.gravity)
        v = ca.SX(0)
        for j, bodies in enumerate(self.bodies):
            for body in bodies:
                c = (frames[j][:3, 3] + frames[j][:3, :3] @ ca.DM(body.com_mm)) * MM
                v -= body.mass * ca.dot(g, c)
        return v

    # -- numeric conveniences --------------------------------------------------------------

    def torques(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        p: FloatArray | None = None,
    ) -> FloatArray:
        """Torques (N, n) at N states (rows), with the nominal parameters by default."""
        qs, qds, qdds = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        params = self.robot.nominal_parameters if p is None else np.asarray(p, dtype=float)
        f = self.functions["tau"].map(qs.shape[0])
        out = f(qs.T, qds.T, qdds.T, np.tile(params[:, None], (1, qs.shape[0])))
        return np.asarray(out).T

    def simulate(
        self,
        q0: Sequence[float],
        qd0: Sequence[float],
        times: FloatArray,
        tau: FloatArray | None = None,
        p: FloatArray | None = None,
        tol: float = 1e-10,
    ) -> tuple[FloatArray, FloatArray]:
        """Joint positions and rates at ``times`` (s) from ``q0, qd0`` under the torques
        ``tau`` (one row per interval, held over it; zero when None), by CVODES."""
        n = self.robot.dof
        times = np.asarray(times, dtype=float)
        params = self.robot.nominal_parameters if p is None else np.asarray(p, dtype=float)
        x = ca.SX.sym("x", 2 * n)
        u = ca.SX.sym("u", n)
        ps = ca.SX.sym("p", 5 * n)
        ode = ca.vertcat(x[n:], self.functions["qdd"](x[:n], x[n:], u, ps))
        taus = np.zeros((times.size - 1, n)) if tau is None else np.asarray(tau, dtype=float)
        dae = {"x": x, "p": ca.vertcat(u, ps), "ode": ode}
        x0 = np.concatenate([q0, qd0]).astype(float)
        out = _march(dae, x0, times, lambda k, _: np.concatenate([taus[k], params]), tol)
        return out[:, :n], out[:, n:]

    def drive(
        self,
        times: FloatArray,
        tau_ff: FloatArray,
        q_ref: FloatArray,
        qd_ref: FloatArray,
        kp: FloatArray,
        kd: FloatArray,
        p: FloatArray | None = None,
        tol: float = 1e-9,
    ) -> tuple[FloatArray, FloatArray]:
        """The robot driven along a planned motion: joint positions and rates at ``times``.

        The torque is the feedforward ``tau_ff`` plus a joint PD law,
        ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``, with ``tau_ff``, ``q_ref`` and
        ``qd_ref`` (one row per sample, SI) interpolated linearly between the samples
        (first-order hold) and ``Kp, Kd`` per joint (N m/rad, N m s/rad; N/m, N s/m); zero
        gains drive open loop.  The motion starts on the plan (``q_ref[0], qd_ref[0]``) and
        is integrated by CVODES interval by interval.
        """
        n = self.robot.dof
        times = np.asarray(times, dtype=float)
        params = self.robot.nominal_parameters if p is None else np.asarray(p, dtype=float)
        x = ca.SX.sym("x", 2 * n)
        t = ca.SX.sym("t")
        dt = ca.SX.sym("dt")
        ends = [ca.SX.sym(name, n, 2) for name in ("u", "qr", "qdr")]  # (start, end) columns
        gains = ca.SX.sym("k", 2 * n)
        ps = ca.SX.sym("p", 5 * n)
        w = t / dt
        u, qr, qdr = ((1 - w) * e[:, 0] + w * e[:, 1] for e in ends)
        tau = u + gains[:n] * (qr - x[:n]) + gains[n:] * (qdr - x[n:])
        ode = ca.vertcat(x[n:], self.functions["qdd"](x[:n], x[n:], tau, ps))
        pvec = ca.vertcat(dt, *(ca.vec(e) for e in ends), gains, ps)
        k_all = np.concatenate([np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)])
        tau_ff, q_ref, qd_ref = (np.asarray(a, dtype=float) for a in (tau_ff, q_ref, qd_ref))

        def interval(k: int, h: float) -> FloatArray:
            ends_k = [np.column_stack([a[k], a[k + 1]]).ravel(order="F") for a in plan]
            return np.concatenate([[h], *ends_k, k_all, params])

        plan = (tau_ff, q_ref, qd_ref)
        dae = {"x": x, "t": t, "p": pvec, "ode": ode}
        out = _march(dae, np.concatenate([q_ref[0], qd_ref[0]]), times, interval, tol)
        return out[:, :n], out[:, n:]


def _march(
    dae: dict[str, ca.SX],
    x0: FloatArray,
    times: FloatArray,
    params: Callable[[int, float], FloatArray],
    tol: float,
) -> FloatArray:
    """Integrate ``dae`` by CVODES from ``x0`` interval by interval over ``times``, with the
    parameters ``params(k, h)`` on interval ``k`` of length ``h``: the states at ``times``."""
    states = [np.asarray(x0, dtype=float)]
    steps: dict[float, ca.Function] = {}  # one integrator per interval length
    for k in range(times.size - 1):
        # equal steps differ in their last bits (linspace): one integrator serves them all
        h = round(float(times[k + 1] - times[k]), 12)
        if h not in steps:
            steps[h] = ca.integrator("march", "cvodes", dae, 0.0, h, {"abstol": tol, "reltol": tol})
        r = steps[h](x0=states[-1], p=params(k, h))
        states.append(np.asarray(r["xf"]).ravel())
    return np.array(states)
