"""The calibration model of a real arm: its geometry, base, SMRs and non-geometric terms.

The measured point of pose ``i`` (target ``k``) is (mm)::

    x_i = E(b) B0  A_1(q_1') ... A_n(q_n')  [t_k; 1]

* ``A_j`` is link ``j`` in its convention (:func:`optim.robot.link_transform`: standard DH,
  Craig's modified DH, or the skew link, whose ``Rot(y, beta)`` after the link is Hayati's
  parameter for nearly parallel axes); each link has the five parameters ``theta, d, a,
  alpha, beta``;
* ``B0`` is the nominal base (robot base in the measuring frame) and ``E(b) = Trans(x, y,
  z) Rot(z, rz) Rot(y, ry) Rot(x, rx)`` its identified error (six parameters);
* ``t_k`` is SMR ``k``'s offset in the last link's frame (three parameters each);
* ``q_j' = q_j + c_j tau_j(q) + s_j sin(h_j q_j) + k_j cos(h_j q_j)``: the joint reading
  plus joint compliance ``c_j`` (rad per N m) under the gravity torque ``tau_j`` of the
  nominal mass model and the payload (with a full compliance matrix, ``+ sum_k c_jk tau_k``
  over the coupled joints, ``c_jk = c_kj``; :class:`optim.dynamics.Dynamics`, in the
  robot's base frame, gravity along -z unless given), and a transmission error of
  harmonic ``h_j`` (the transmission_error study's ``K = A sin(k theta)``, with its
  cosine for the phase).

Every parameter is an error added to its nominal value; derivatives with respect to all
of them come from CasADi's automatic differentiation (checked against finite differences
in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from caldoe.optim.dynamics import Body, Dynamics
from caldoe.optim.errors import InvalidInput
from caldoe.optim.robot import Link, Robot, link_transform, rot, trans

LINK_PARAMETERS = ("theta", "d", "a", "alpha", "beta")
BASE_PARAMETERS = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")
GRAVITY = (0.0, 0.0, -9.80665)
#: Each parameter kind's unit inside (rad, mm, rad per N m) and at the API.
UNITS = {
    "angle": ("rad", "deg"),
    "length": ("mm", "mm"),
    "compliance": ("rad/(N m)", "arcsec/(N m)"),
    "transmission": ("rad", "arcsec"),
}
_ARCSEC = np.pi / 180.0 / 3600.0
TO_API = {
    "angle": 180.0 / np.pi,
    "length": 1.0,
    "compliance": 1 / _ARCSEC,
    "transmission": 1 / _ARCSEC,
}


def transmission_names(joint: int, harmonic: int) -> tuple[str, str]:
    """The sine and cosine amplitudes of joint ``joint``'s (from 0) transmission error of
    ``harmonic``: ``ts3``, ``tc3`` for the first, ``ts3_2``, ``tc3_2`` for the second."""
    tail = "" if harmonic == 1 else f"_{harmonic}"
    return f"ts{joint + 1}{tail}", f"tc{joint + 1}{tail}"


@dataclass(frozen=True)
class Parameter:
    """One model parameter: its name (``theta3``, ``base_rx``, ``tool_z``, ``c2``), kind
    (angle, length, compliance, transmission) and nominal value (internal units)."""

    name: str
    kind: str
    nominal: float

    @property
    def to_api(self) -> float:
        return TO_API[self.kind]


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A serial arm as calibrated: links, nominal base, SMR offsets and the switchable
    non-geometric terms (module docstring)."""

    links: tuple[Link, ...]
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tools: dict[str, tuple[float, float, float]] = field(default_factory=lambda: {"SMR": (0, 0, 0)})
    masses: tuple[float, ...] | None = None
    coms_mm: tuple[tuple[float, float, float], ...] | None = None
    gravity: tuple[float, float, float] = GRAVITY
    compliance: bool = False
    transmission: tuple[tuple[int, int], ...] = ()  # (joint index from 0, harmonic)
    coupled: tuple[tuple[int, int], ...] = ()  # joint pairs (from 0) with a shared compliance
    #: A payload on the last link (the SMR's nest, a tool): mass (kg) and centre of mass in
    #: the last link's frame (mm); its weight adds to the gravity torques.
    payload: tuple[float, tuple[float, float, float]] | None = None
    name: str = "arm"

    def __post_init__(self) -> None:
        if self.compliance and self.masses is None:
            raise InvalidInput(
                "compliance",
                "joint compliance needs the arm's mass model (robot.masses_kg and "
                "robot.coms_mm, or a preset that has one)",
            )
        for pair in self.coupled:
            if (
                not self.compliance
                or len(set(pair)) != 2
                or not all(0 <= j < self.dof for j in pair)
            ):
                raise InvalidInput(
                    "coupled_compliance", "needs compliance and pairs of two joints of the arm"
                )
        if len(set(self.transmission)) != len(self.transmission):
            raise InvalidInput("transmission", "a joint's harmonic is given twice")
        for j, h in self.transmission:
            if not 0 <= j < self.dof:
                raise InvalidInput(
                    "transmission.joints", f"joint {j + 1} is not one of 1..{self.dof}"
                )
            if h < 1:
                raise InvalidInput("transmission.harmonic", "must be a whole number >= 1")

    @property
    def dof(self) -> int:
        return len(self.links)

    @cached_property
    def target_names(self) -> tuple[str, ...]:
        return tuple(self.tools)

    @cached_property
    def parameters(self) -> tuple[Parameter, ...]:
        """Every parameter, in the model vector's order."""
        out = []
        for j, link in enumerate(self.links):
            for name, value in zip(LINK_PARAMETERS, link.values, strict=True):
                kind = "length" if name in ("d", "a") else "angle"
                out.append(Parameter(f"{name}{j + 1}", kind, float(value)))
        out += [
            Parameter(n, "length" if n[-1] in "xyz" and "_r" not in n else "angle", 0.0)
            for n in BASE_PARAMETERS
        ]
        single = len(self.tools) == 1
        for target, offset in self.tools.items():
            for axis, value in zip("xyz", offset, strict=True):
                name = f"tool_{axis}" if single else f"tool_{axis}[{target}]"
                out.append(Parameter(name, "length", float(value)))
        if self.compliance:
            out += [Parameter(f"c{j + 1}", "compliance", 0.0) for j in range(self.dof)]
            out += [Parameter(f"c{i + 1}_{j + 1}", "compliance", 0.0) for i, j in self.coupled]
        for j, h in self.transmission:
            out += [Parameter(n, "transmission", 0.0) for n in transmission_names(j, h)]
        return tuple(out)

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @cached_property
    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @property
    def nominal(self) -> np.ndarray:
        return np.array([p.nominal for p in self.parameters])

    @property
    def geometric(self) -> list[str]:
        """The link, base and SMR parameters (what a URDF carries)."""
        return [p.name for p in self.parameters if p.kind in ("angle", "length")]

    def robot(self) -> Robot:
        """The nominal chain (tool and base left out: they are parameters here)."""
        return Robot(self.links, name=self.name)

    # -- the symbolic model ------------------------------------------------------------------

    def _symbolic(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        n, n_t = self.dof, len(self.tools)
        q = ca.SX.sym("q", n)
        tau = ca.SX.sym("tau", n)
        sel = ca.SX.sym("sel", n_t)
        p = ca.SX.sym("p", len(self.parameters))
        idx = self.index
        b = [p[idx[name]] for name in BASE_PARAMETERS]
        t = trans("x", b[0]) @ trans("y", b[1]) @ trans("z", b[2])
        t = t @ rot("z", b[5]) @ rot("y", b[4]) @ rot("x", b[3]) @ ca.SX(self.base)
        for j, link in enumerate(self.links):
            theta, d, a, alpha, beta = (p[5 * j + i] for i in range(5))
            qj = q[j]
            if self.compliance:
                qj = qj + p[idx[f"c{j + 1}"]] * tau[j]
                for a_, b_ in self.coupled:  # a symmetric compliance between two joints
                    if j in (a_, b_):
                        qj = qj + p[idx[f"c{a_ + 1}_{b_ + 1}"]] * tau[b_ if j == a_ else a_]
            for jj, h in self.transmission:
                if jj == j:
                    s_name, c_name = transmission_names(j, h)
                    qj = qj + p[idx[s_name]] * ca.sin(h * q[j]) + p[idx[c_name]] * ca.cos(h * q[j])
            if link.type == "revolute":
                theta = theta + qj
            else:
                d = d + qj
            t = t @ link_transform(theta, d, a, alpha, beta, link.convention)
        single = len(self.tools) == 1
        tool = ca.SX.zeros(3)
        for k, target in enumerate(self.tools):
            cols = [idx[f"tool_{a}" if single else f"tool_{a}[{target}]"] for a in "xyz"]
            tool = tool + sel[k] * ca.vertcat(*(p[c] for c in cols))
        point = t[:3, :3] @ tool + t[:3, 3]
        return q, tau, sel, p, point

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """``point(q, tau, sel, p)`` (3) and ``jacobian(q, tau, sel, p)`` (3 x n_p), built
        once per model (a model belongs to one request, so to one thread)."""
        q, tau, sel, p, point = self._symbolic()
        return {
            "point": ca.Function("point", [q, tau, sel, p], [point]),
            "jacobian": ca.Function(
                "jacobian", [q, tau, sel, p], [ca.densify(ca.jacobian(point, p))]
            ),
        }

    @cached_property
    def _gravity(self) -> ca.Function:
        bodies = tuple((Body(m, c),) for m, c in zip(self.masses, self.coms_mm, strict=True))
        dyn = Dynamics(self.robot(), bodies, gravity=self.gravity)
        if self.payload is not None:
            dyn = dyn.with_payload(Body(self.payload[0], self.payload[1]))
        return dyn.functions["gravity"]

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """The nominal mass model's gravity torque at each joint (N m), poses (N, n); the
        last poses' torques are kept (identification asks for the same poses each step)."""
        q = np.atleast_2d(q)
        if self.masses is None:
            return np.zeros_like(q)
        key = q.tobytes()
        cached = self.__dict__.get("_tau_cache")
        if cached is not None and cached[0] == key:
            return cached[1]
        grav = self._gravity.map(q.shape[0])
        tau = np.asarray(grav(q.T, self.robot().nominal_parameters).full()).T
        self.__dict__["_tau_cache"] = (key, tau)
        return tau

    def _inputs(self, q: np.ndarray, targets: list[int] | np.ndarray) -> tuple[np.ndarray, ...]:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        sel = np.zeros((len(self.tools), q.shape[0]))
        sel[np.asarray(targets, dtype=int), np.arange(q.shape[0])] = 1.0
        tau = self.gravity_torques(q) if self.compliance else np.zeros_like(q)
        return q.T, tau.T, sel

    def _mapped(self, name: str, n: int) -> ca.Function:
        """``functions[name]`` mapped over ``n`` poses (kept: each step asks for the same)."""
        cache = self.__dict__.setdefault("_maps", {})
        if (name, n) not in cache:
            cache[(name, n)] = self.functions[name].map(n)
        return cache[(name, n)]

    def points(self, q: np.ndarray, targets: list[int] | np.ndarray, p: np.ndarray) -> np.ndarray:
        """The model's points (N, 3) at joint readings ``q`` (N, n) for parameters ``p``."""
        qt, tau, sel = self._inputs(q, targets)
        f = self._mapped("point", qt.shape[1])
        return np.asarray(f(qt, tau, sel, np.asarray(p, dtype=float)).full()).T

    def jacobian(self, q: np.ndarray, targets: list[int] | np.ndarray, p: np.ndarray) -> np.ndarray:
        """d point / d p, stacked (3N, n_p): pose 1's x, y, z rows first."""
        qt, tau, sel = self._inputs(q, targets)
        n = qt.shape[1]
        f = self._mapped("jacobian", n)
        j = np.asarray(f(qt, tau, sel, np.asarray(p, dtype=float)).full())  # (3, n * n_p)
        return j.reshape(3, n, -1).transpose(1, 0, 2).reshape(3 * n, -1)
