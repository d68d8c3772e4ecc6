"""The calibration model: tool positions in R_f as functions of the joints and parameters.

Thesis 6.2: the robot's world frame sits in R_f at ``T_w = Trans(X_c1, Y_c1, Z_c1)
Rot(X, dtheta_x) Rot(Y, dtheta_y) Rot(Z, dtheta_z)`` (6.1 before linearisation), the chain is
the robot's Denavit-Hartenberg links (6.3, with seed 003's skew where it has one) and the
tool point sits at ``(X_t, Y_t, Z_t)`` along the tool frame's axes (6.4; for the thesis's
tool E, whose axes are reversed, that is ``-(X_t, Y_t, Z_t)`` in the flange frame).  For
known joint angles and twists the position is linear in the lengths and offsets, the
placement and the tool (6.6): the Jacobian below is then exactly the thesis's coefficient
table ``A_k, B_k, C_k``.

Parameters are named as the chain names them (``d2``, ``a3``, ``alpha3``, ...) plus
``X_c1, Y_c1, Z_c1, dtheta_x, dtheta_y, dtheta_z`` and ``X_t, Y_t, Z_t``.  Inside, mm and rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot, rot, trans

PLACEMENT = ("X_c1", "Y_c1", "Z_c1", "dtheta_x", "dtheta_y", "dtheta_z")
TOOL = ("X_t", "Y_t", "Z_t")
ANGULAR = ("theta", "alpha", "gamma", "dtheta_")


def is_angle(name: str) -> bool:
    return name.startswith(ANGULAR)


@dataclass(frozen=True, eq=False)
class CalibrationModel:
    """A robot placed in R_f with a tool point; ``identify`` picks the parameters to find."""

    robot: Robot
    placement: tuple[float, float, float, float, float, float] = (0.0,) * 6
    tool_point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    identify: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.identify:
            raise InvalidInput("parameters", "name at least one parameter to identify")
        names = self.names
        for p in self.identify:
            if p not in names:
                raise InvalidInput(f"parameters.{p}", f"unknown parameter; known: {names}")
        if len(set(self.identify)) != len(self.identify):
            raise InvalidInput("parameters", "each parameter once")

    def moved(self, position: FloatArray, tool_point: FloatArray) -> CalibrationModel:
        """The same model with the robot at ``position`` (X_c1, Y_c1, Z_c1; its turns kept)
        and the tool point at ``tool_point``."""
        return CalibrationModel(
            self.robot,
            placement=(*(float(x) for x in position), *self.placement[3:]),  # type: ignore[arg-type]
            tool_point=tuple(float(x) for x in tool_point),  # type: ignore[arg-type]
            identify=self.identify,
        )

    @property
    def names(self) -> list[str]:
        """Every parameter of the model, in the order of :attr:`full_nominal`."""
        return [*self.robot.parameter_names(), *PLACEMENT, *TOOL]

    @property
    def full_nominal(self) -> FloatArray:
        return np.concatenate(
            [self.robot.nominal_parameters, np.asarray(self.placement), np.asarray(self.tool_point)]
        )

    @property
    def index(self) -> list[int]:
        """Positions of the identified parameters in the full vector."""
        names = self.names
        return [names.index(p) for p in self.identify]

    @property
    def nominal(self) -> FloatArray:
        return self.full_nominal[self.index]

    def full(self, theta: FloatArray) -> FloatArray:
        """The full parameter vector with the identified ones set to ``theta``."""
        v = self.full_nominal.copy()
        v[self.index] = theta
        return v

    def symbolic_position(self, q: ca.SX, full: ca.SX) -> ca.SX:
        """The tool point in R_f (thesis 6.4)."""
        n = 5 * self.robot.dof
        pl = full[n : n + 6]
        t_w = (
            trans("x", pl[0])
            @ trans("y", pl[1])
            @ trans("z", pl[2])
            @ rot("x", pl[3])
            @ rot("y", pl[4])
            @ rot("z", pl[5])
        )
        chain = self.robot.link_frames(q, full[:n])[-1]
        tool = ca.DM(self.robot.tool)
        point = tool[:3, 3] + tool[:3, :3] @ full[n + 6 : n + 9]
        return (t_w @ chain @ ca.vertcat(point, 1))[:3]

    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        """``position(q, full) -> (3,)`` and ``jacobian(q, full) -> (3, k)`` over the
        identified parameters."""
        q = ca.SX.sym("q", self.robot.dof)
        full = ca.SX.sym("full", len(self.names))
        pos = self.symbolic_position(q, full)
        jac = ca.jacobian(pos, full)[:, self.index]
        return {
            "position": ca.Function("position", [q, full], [ca.densify(pos)]),
            "jacobian": ca.Function("jacobian", [q, full], [ca.densify(jac)]),
        }

    def positions(self, joints: FloatArray, theta: FloatArray | None = None) -> FloatArray:
        """Tool points (N, 3) in R_f at joints (N, dof)."""
        qs = _joints(self.robot, joints)
        full = self.full(self.nominal if theta is None else theta)
        (pos,) = evaluate_rows(self.functions["position"], qs, np.tile(full, (qs.shape[0], 1)))
        return pos

    def jacobians(self, joints: FloatArray, theta: FloatArray | None = None) -> FloatArray:
        """d(tool point)/d(identified parameters) at each pose, (N, 3, k)."""
        qs = _joints(self.robot, joints)
        full = self.full(self.nominal if theta is None else theta)
        (jac,) = evaluate_rows(self.functions["jacobian"], qs, np.tile(full, (qs.shape[0], 1)))
        return np.swapaxes(jac, 1, 2)


def _joints(robot: Robot, joints: FloatArray | Sequence[Sequence[float]]) -> FloatArray:
    qs = np.atleast_2d(np.asarray(joints, dtype=float))
    if qs.shape[1] != robot.dof or not np.all(np.isfinite(qs)):
        raise InvalidInput("poses", f"each pose needs {robot.dof} finite joint values")
    return qs
