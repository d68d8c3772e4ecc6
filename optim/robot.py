"""The robot as a serial chain: standard DH, Craig's modified DH, and seed 003's skew link.

The robot model that kinematics and dynamics both build on (its own module, below them,
so those two stay independent of each other).

Three link conventions (``convention``), inside in mm and radians:

* ``"dh"`` — standard Denavit-Hartenberg (seed 003 II.A):
  ``A = Rot(z, theta) Trans(z, d) Trans(x, a) Rot(x, alpha)``;
* ``"craig"`` — Craig's modified Denavit-Hartenberg (Craig, *Introduction to Robotics*,
  eq. 3.6): ``A = Rot(x, alpha) Trans(x, a) Rot(z, theta) Trans(z, d)``, where a link row
  holds ``alpha_{i-1}, a_{i-1}, theta_i, d_i`` as Craig's tables print them;
* ``"skew"`` — seed 003 II.C: ``D = A Rot(y, gamma)``, the standard link with a skew
  ``gamma`` about y, so that a frame can stay on the physical joint when consecutive axes
  are nearly parallel (where the standard offset ``d`` runs off to infinity).  With
  ``gamma = 0`` it is the standard link.

Only a skew link has a nominal ``gamma``.  A skew *misalignment* (an error of ``gamma``) is
the same rotation ``Rot(y, gamma)`` after the link's transform, whatever the convention:
one rule for every study, so an error of ``gamma`` moves a standard or a Craig link too.

A revolute joint adds its variable to ``theta``, a prismatic one to ``d``.  Every link
parameter is a symbol of the chain's parameter vector, so derivatives with respect to
misalignments come by automatic differentiation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray

PARAMETERS = ("theta", "d", "a", "alpha", "gamma")
JOINT_TYPES = ("revolute", "prismatic")
CONVENTIONS = ("dh", "craig", "skew")
#: What each convention is, for error messages and the schema.
CONVENTION_TEXT = {
    "dh": "standard DH: Rot(z, theta) Trans(z, d) Trans(x, a) Rot(x, alpha)",
    "craig": "Craig's modified DH: Rot(x, alpha) Trans(x, a) Rot(z, theta) Trans(z, d)",
    "skew": "seed 003's skew link: standard DH, then Rot(y, gamma)",
}


@dataclass(frozen=True)
class Link:
    """One link: its joint type, convention and five parameters (mm, rad).

    ``gamma`` is the skew of a ``"skew"`` link, or, on the other conventions, a skew
    misalignment (:meth:`Robot.with_parameters`); a robot's input refuses a nominal skew
    on them (:func:`optim.studies.robot_input.robot_from`)."""

    type: str = "revolute"
    convention: str = "skew"
    theta: float = 0.0
    d: float = 0.0
    a: float = 0.0
    alpha: float = 0.0
    gamma: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in JOINT_TYPES:
            raise InvalidInput("robot.links.type", f"must be one of {list(JOINT_TYPES)}")
        if self.convention not in CONVENTIONS:
            raise InvalidInput("robot.links.convention", f"must be one of {list(CONVENTIONS)}")
        for name in PARAMETERS:
            if not np.isfinite(getattr(self, name)):
                raise InvalidInput(f"robot.links.{name}", "must be a finite number")

    @property
    def values(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, n)) for n in PARAMETERS)


def rot(axis: str, angle: ca.SX) -> ca.SX:
    """Homogeneous rotation about a coordinate axis."""
    c, s = ca.cos(angle), ca.sin(angle)
    if axis == "x":
        m = [[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]]
    elif axis == "y":
        m = [[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]]
    else:
        m = [[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    return ca.vertcat(*[ca.horzcat(*row) for row in m])


def trans(axis: str, dist: ca.SX) -> ca.SX:
    """Homogeneous translation along a coordinate axis."""
    t = ca.SX.eye(4)
    t[{"x": 0, "y": 1, "z": 2}[axis], 3] = dist
    return t


def link_transform(
    theta: ca.SX, d: ca.SX, a: ca.SX, alpha: ca.SX, gamma: ca.SX, convention: str = "skew"
) -> ca.SX:
    """The link's transform in its convention, then ``Rot(y, gamma)``: seed 003 II.A
    (``dh``), II.C (``skew``, ``D = A Rot(y, gamma)``), Craig eq. 3.6 (``craig``)."""
    if convention == "craig":
        a_mat = rot("x", alpha) @ trans("x", a) @ rot("z", theta) @ trans("z", d)
    else:
        a_mat = rot("z", theta) @ trans("z", d) @ trans("x", a) @ rot("x", alpha)
    return a_mat @ rot("y", gamma)


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial chain with base and tool transforms (4x4, mm)."""

    links: tuple[Link, ...]
    base: FloatArray = field(default_factory=lambda: np.eye(4))
    tool: FloatArray = field(default_factory=lambda: np.eye(4))
    name: str = "robot"

    def __post_init__(self) -> None:
        if not self.links:
            raise InvalidInput("robot.links", "a robot needs at least one link")
        for label, m in (("base", self.base), ("tool", self.tool)):
            m = np.asarray(m, dtype=float)
            if m.shape != (4, 4) or not np.all(np.isfinite(m)):
                raise InvalidInput(f"robot.{label}", "must be a finite 4x4 homogeneous matrix")
            r = m[:3, :3]
            if not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or not np.allclose(
                m[3], [0, 0, 0, 1]
            ):
                raise InvalidInput(
                    f"robot.{label}",
                    "must be a rigid transform (orthonormal rotation, last row 0 0 0 1)",
                )

    @property
    def dof(self) -> int:
        return len(self.links)

    @property
    def nominal_parameters(self) -> FloatArray:
        """All link parameters, link by link in the order of :data:`PARAMETERS`."""
        return np.array([v for link in self.links for v in link.values])

    def with_parameters(self, p: FloatArray, name: str | None = None) -> Robot:
        """The same chain with the link parameters ``p`` (e.g. nominal + misalignments),
        each link in its own convention (a skew error is ``Rot(y, gamma)`` on any)."""
        p = np.asarray(p, dtype=float).ravel()
        if p.size != 5 * self.dof:
            raise InvalidInput("parameters", f"needs {5 * self.dof} values, got {p.size}")
        links = []
        for j, link in enumerate(self.links):
            vals = dict(zip(PARAMETERS, p[5 * j : 5 * j + 5], strict=True))
            links.append(Link(type=link.type, convention=link.convention, **vals))
        return Robot(tuple(links), self.base, self.tool, name or self.name)

    def parameter_names(self) -> list[str]:
        return [f"{p}{j + 1}" for j in range(self.dof) for p in PARAMETERS]

    def link_frames(self, q: ca.SX, p: ca.SX) -> list[ca.SX]:
        """World transforms of the base and of every link frame (``n + 1``, symbolic)."""
        t = ca.SX(self.base)
        frames = [t]
        for j, link in enumerate(self.links):
            theta, d, a, alpha, gamma = (p[5 * j + i] for i in range(5))
            if link.type == "revolute":
                theta = theta + q[j]
            else:
                d = d + q[j]
            t = t @ link_transform(theta, d, a, alpha, gamma, link.convention)
            frames.append(t)
        return frames

    def symbolic(self, q: ca.SX, p: ca.SX) -> ca.SX:
        """Base-to-tool transform for joint values ``q`` and parameters ``p`` (symbolic)."""
        return self.link_frames(q, p)[-1] @ ca.SX(self.tool)

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """``fk(q, p) -> T`` (4x4), ``position(q, p)``, ``jacobian(q, p)`` (d position / dq),
        ``dT_dp(q, p)`` (16 x n_p, column-major entries of T) — built once."""
        q = ca.SX.sym("q", self.dof)
        p = ca.SX.sym("p", 5 * self.dof)
        t = self.symbolic(q, p)
        pos = t[:3, 3]
        flat = ca.reshape(t, 16, 1)
        return {
            "fk": ca.Function("fk", [q, p], [ca.densify(t)]),
            "position": ca.Function("position", [q, p], [ca.densify(pos)]),
            "jacobian": ca.Function("jacobian", [q, p], [ca.densify(ca.jacobian(pos, q))]),
            "dT_dp": ca.Function("dT_dp", [q, p], [ca.densify(ca.jacobian(flat, p))]),
        }

    def fk(self, q: Sequence[float], p: FloatArray | None = None) -> FloatArray:
        """Base-to-tool transform at joint values ``q`` (rad or mm)."""
        p = self.nominal_parameters if p is None else p
        return np.asarray(self.functions["fk"](self._q(q), p).full(), dtype=float)

    def jacobian(self, q: Sequence[float], p: FloatArray | None = None) -> FloatArray:
        """d(tool position)/dq, shape (3, dof), mm per rad (or mm per mm)."""
        p = self.nominal_parameters if p is None else p
        return np.asarray(self.functions["jacobian"](self._q(q), p).full(), dtype=float)

    def fk_many(self, qs: FloatArray, p: FloatArray | None = None) -> FloatArray:
        """Tool positions at many poses at once, (N, dof) -> (N, 3)."""
        from caldoe.optim.fastcall import evaluate_rows

        p = self.nominal_parameters if p is None else p
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        return evaluate_rows(self.functions["position"], qs, np.tile(p, (qs.shape[0], 1)))[0]

    def fk_transforms(self, qs: FloatArray, p: FloatArray | None = None) -> FloatArray:
        """Base-to-tool transforms at many poses at once, (N, dof) -> (N, 4, 4): one
        mapped call (10,000 single calls of :meth:`fk` cost seconds before a request's
        work even starts)."""
        from caldoe.optim.fastcall import evaluate_rows

        p = self.nominal_parameters if p is None else p
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if qs.shape[1] != self.dof:
            raise InvalidInput("joints", f"needs {self.dof} joint values, got {qs.shape[1]}")
        if not np.all(np.isfinite(qs)):
            raise InvalidInput("joints", "must be finite numbers")
        t = evaluate_rows(self.functions["fk"], qs, np.tile(p, (qs.shape[0], 1)))[0]
        return np.swapaxes(t, 1, 2)  # evaluate_rows gives each sample's matrix transposed

    def _q(self, q: Sequence[float]) -> FloatArray:
        arr = np.asarray(q, dtype=float).ravel()
        if arr.size != self.dof:
            raise InvalidInput("joints", f"needs {self.dof} joint values, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise InvalidInput("joints", "must be finite numbers")
        return arr
