"""``dynamics``: what link misalignments do to the joint torques along a path (seed 003 IV.B).

Plain data in and out (degrees, mm; torques in N m, forces in N).  The ideal robot moves
along a path; the misaligned robot makes the same joint motion (the controller commands the
ideal joints), and the answer compares the torques each needs at every sample:

* the path: a Cartesian straight line from the request's pose to ``path.end_joints`` with
  seed 003's shifted-cosine time history over ``path.duration_s`` (Fig. III.5-III.6), for
  3-joint robots (joint rates from the Jacobian: ``qd = J^-1 v``, ``qdd = J^-1 (a - Jd qd)``);
  or ``path.joint_samples`` at equal times, differentiated numerically;
* the torques of the ideal and the misaligned robot (recursive Newton-Euler,
  :mod:`optim.dynamics`), their deviation in N m and in percent of each joint's peak ideal
  torque on the path (seed 003's measure, Fig. IV.6 and Table IV.1);
* each misalignment alone: its largest deviation per joint, the rows of Table IV.1;
* with ``misalignment_covariance`` (e.g. from an identification), the torque's standard
  uncertainty at each sample, to first order (``J_p Sigma J_p^T``, ``J_p`` by AD);
* with ``drive``, the other way round: the ideal robot's torques drive the misaligned robot
  (forward dynamics ``M(q) q'' = tau - h(q, q')``, CVODES), open loop or with a joint PD
  law on the planned motion, and the answer gives the path deviation that follows: the
  joints' deviation from the ideal robot driven alike, and the tool's from the planned
  path, with the part the misaligned kinematics alone would cause.  The ideal robot's own
  deviation from its plan under the same drive is the floor of the comparison (the torques
  are interpolated linearly between the samples).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.dynamics import GRAVITY, Body, Dynamics, Friction
from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.path import straight_line
from caldoe.optim.kinematics.presets import KERMACK_INERTIA
from caldoe.optim.robot import Robot
from caldoe.optim.studies.robot_input import (
    joint_units,
    joints_of,
    misalignment_vector,
    required_misalignments,
    robot_from,
)

NAME = "dynamics"
TITLE = "Joint torques of a misaligned robot along a path (Newton-Euler)"
REFERENCE = "Kermack 1986, sections III and IV.B"
_MM = 1e-3


def _bodies(request: Mapping[str, Any], robot: Robot) -> tuple[tuple[Body, ...], ...]:
    given = request.get("inertia")
    if given is None:
        if request.get("robot") == "kermack_3dof":
            return tuple((Body(x.mass, x.com, x.inertia),) for x in KERMACK_INERTIA)
        raise InvalidInput(
            "inertia",
            "give each link's mass_kg, com_mm and inertia_kgm2 (only kermack_3dof "
            "has them built in: seed 003 Table B.1)",
        )
    if len(given) != robot.dof:
        raise InvalidInput("inertia", f"the robot has {robot.dof} links; got {len(given)}")
    return tuple((_body(link, f"inertia.{j}"),) for j, link in enumerate(given))


def _body(spec: Mapping[str, Any], field: str) -> Body:
    try:
        return Body(
            float(spec["mass_kg"]),
            tuple(float(x) for x in spec.get("com_mm", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
            _matrix(spec.get("inertia_kgm2", (0.0, 0.0, 0.0)), f"{field}.inertia_kgm2"),
        )
    except InvalidInput as exc:
        if exc.field.startswith(field):
            raise
        api = {"inertia": "inertia_kgm2", "mass": "mass_kg"}
        name = exc.field.split(".")[-1]
        raise InvalidInput(f"{field}.{api.get(name, name)}", exc.rule) from exc


_MODEL_KEYS = ("robot", "link_length_mm", "inertia", "payload", "friction", "gravity")


def _dynamics(request: Mapping[str, Any], robot: Robot) -> Dynamics:
    """The robot's dynamics, built once per model (its CasADi functions take a while)."""
    model = {k: request[k] for k in _MODEL_KEYS if request.get(k) is not None}
    key = json.dumps(model, sort_keys=True, default=str)
    return _cached_dynamics(key)


@lru_cache(maxsize=32)  # models come from requests: bounded
def _cached_dynamics(key: str) -> Dynamics:
    request = json.loads(key)
    robot = robot_from(request.get("robot"), request.get("link_length_mm"))
    return _build_dynamics(request, robot)


def _build_dynamics(request: Mapping[str, Any], robot: Robot) -> Dynamics:
    bodies = _bodies(request, robot)
    if request.get("payload"):  # carried by the last link, in its frame
        bodies = (*bodies[:-1], (*bodies[-1], _body(request["payload"], "payload")))
    fr = request.get("friction")
    friction = None
    if fr:
        friction = Friction(
            tuple(float(x) for x in fr.get("viscous", [0.0] * robot.dof)),
            tuple(float(x) for x in fr.get("coulomb", [0.0] * robot.dof)),
        )
    gravity = (0.0, 0.0, 0.0) if request.get("gravity") is False else GRAVITY
    return Dynamics(robot, bodies, gravity, friction)


def _motion(  # type: ignore[no-untyped-def]
    robot: Robot, start: np.ndarray, spec: Mapping[str, Any], units: np.ndarray, si: np.ndarray
):
    """Times (s), joint positions (chain units) and rates, accelerations (rad or m; ``si``
    converts the chain's units to them) along the path."""
    duration = float(spec.get("duration_s", 2.0))
    if not (math.isfinite(duration) and 0 < duration <= 1e4):
        raise InvalidInput("path.duration_s", "must be a duration in seconds, 0 < T <= 10000")
    if spec.get("joint_samples") is not None:
        qs = _matrix(spec["joint_samples"], "path.joint_samples")
        if qs.ndim != 2 or qs.shape[1] != robot.dof or qs.shape[0] < 3:
            raise InvalidInput(
                "path.joint_samples", f"needs at least 3 rows of {robot.dof} joint values"
            )
        q = qs * units
        times = np.linspace(0.0, duration, q.shape[0])
        qd = np.gradient(q, times, axis=0, edge_order=2)
        qdd = np.gradient(qd, times, axis=0, edge_order=2)
        return times, q, qd, qdd
    if robot.dof != 3:
        raise InvalidInput(
            "path.end_joints",
            f"a Cartesian line needs a 3-joint robot (this one has {robot.dof}); give "
            "path.joint_samples instead",
        )
    end = joints_of(robot, spec.get("end_joints"), "path.end_joints")
    line = straight_line(robot, start, end, int(spec.get("samples", 41)))
    unsolved = [i for i, ok in enumerate(line.ik.found) if not ok]
    if unsolved:
        raise InvalidInput(
            "path.end_joints", f"the line leaves the workspace at samples {unsolved[:5]}"
        )
    q = line.ik.joints
    delta = (line.targets[-1, :3, 3] - line.targets[0, :3, 3]) * _MM  # m
    tau = line.time
    sd = 0.5 * math.pi * np.sin(math.pi * tau) / duration
    sdd = 0.5 * math.pi**2 * np.cos(math.pi * tau) / duration**2
    jac, jdot = _jacobians(robot)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    p = robot.nominal_parameters
    for i in range(q.shape[0]):
        j = np.asarray(jac(q[i], p)) * _MM / si[None, :]  # m per (rad or m)
        if abs(np.linalg.det(j)) < 1e-12 * max(np.abs(j).max() ** 3, 1e-300):
            raise InvalidInput("path.end_joints", f"the line passes a singular pose at sample {i}")
        qd[i] = np.linalg.solve(j, delta * sd[i])
        bias = np.asarray(jdot(q[i], qd[i] / si, p)).ravel() * _MM
        qdd[i] = np.linalg.solve(j, delta * sdd[i] - bias)
    return tau * duration, q, qd, qdd


def _matrix(rows: Any, field: str) -> np.ndarray:
    """Rows of numbers as a 2-D array; ragged rows are refused on ``field``."""
    try:
        return np.asarray(rows, dtype=float)
    except ValueError as exc:
        raise InvalidInput(field, "every row needs the same number of values") from exc


def _jacobians(robot: Robot) -> tuple[ca.Function, ca.Function]:
    """d position/dq and the Jacobian's rate times qd (``Jd qd``), chain units (mm)."""
    q = ca.SX.sym("q", robot.dof)
    qd = ca.SX.sym("qd", robot.dof)
    p = ca.SX.sym("p", 5 * robot.dof)
    pos = robot.symbolic(q, p)[:3, 3]
    jac = ca.jacobian(pos, q)
    jdot = ca.jacobian(jac @ qd, q) @ qd
    return ca.Function("J", [q, p], [jac]), ca.Function("Jd_qd", [q, qd, p], [jdot])


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    robot = robot_from(request.get("robot"), request.get("link_length_mm"))
    names = robot.parameter_names()
    dp = required_misalignments(robot, request, "{'alpha2': 1.0}")
    dyn = _dynamics(request, robot)
    units = joint_units(robot)
    start = joints_of(robot, request.get("joints"))
    if not request.get("path"):
        raise InvalidInput("path", "give the path: end_joints (a straight line) or joint_samples")
    times, q, qd, qdd = _motion(robot, start, request["path"], units, dyn.chain_to_si)
    q_dyn = q * dyn.chain_to_si
    p0 = robot.nominal_parameters
    ideal = dyn.torques(q_dyn, qd, qdd, p0)
    bent = dyn.torques(q_dyn, qd, qdd, p0 + dp)
    peak = np.max(np.abs(ideal), axis=0)
    scale = np.where(peak > 0, peak, 1.0)
    dev = bent - ideal
    shares = []
    for i in np.flatnonzero(dp):
        alone = np.zeros_like(dp)
        alone[i] = dp[i]
        d_alone = dyn.torques(q_dyn, qd, qdd, p0 + alone) - ideal
        shares.append(
            {
                "parameter": names[i],
                "max_deviation": [float(x) for x in np.max(np.abs(d_alone), axis=0)],
                "max_deviation_percent": [
                    float(x) for x in 100 * np.max(np.abs(d_alone), axis=0) / scale
                ],
            }
        )
    shares.sort(key=lambda s: -max(s["max_deviation_percent"]))
    std = _torque_std(request, dyn, robot, q_dyn, qd, qdd, names)
    drive = None
    if request.get("drive") is not None:
        drive = _drive(request["drive"], dyn, robot, times, q, q_dyn, qd, ideal, dp, units)
    samples = [
        {
            "time_s": float(times[k]),
            "joints": [float(x) for x in q[k] / units],
            "torque_ideal": [float(x) for x in ideal[k]],
            "torque_misaligned": [float(x) for x in bent[k]],
            "deviation": [float(x) for x in dev[k]],
            "deviation_percent": [float(x) for x in 100 * dev[k] / scale],
            "torque_std": None if std is None else [float(x) for x in std[k]],
        }
        for k in range(times.size)
    ]
    return {
        "study": NAME,
        "robot": robot.name if isinstance(request.get("robot"), str) else "custom",
        "peak_torque": [float(x) for x in peak],
        "max_deviation": [float(x) for x in np.max(np.abs(dev), axis=0)],
        "max_deviation_percent": [float(x) for x in 100 * np.max(np.abs(dev), axis=0) / scale],
        "shares": shares,
        "samples": samples,
        "drive": drive,
        "units": ["N m" if link.type == "revolute" else "N" for link in robot.links],
    }


def _torque_std(request, dyn, robot, q, qd, qdd, names):  # type: ignore[no-untyped-def]
    spec = request.get("misalignment_covariance")
    if not spec:
        return None
    which = list(spec.get("names") or [])
    cov = _matrix(spec.get("matrix") or [], "misalignment_covariance.matrix")
    for n in which:
        if n not in names:
            raise InvalidInput("misalignment_covariance.names", f"unknown parameter {n!r}")
    if cov.shape != (len(which), len(which)) or not np.allclose(cov, cov.T):
        raise InvalidInput(
            "misalignment_covariance.matrix", f"needs a symmetric {len(which)}x{len(which)} matrix"
        )
    if len(which) and np.linalg.eigvalsh(cov)[0] < -1e-12 * max(np.abs(cov).max(), 1e-300):
        raise InvalidInput("misalignment_covariance.matrix", "must be positive semidefinite")
    idx = [names.index(n) for n in which]
    # API units (degrees, mm) to internal ones, as the misalignments themselves
    unit = misalignment_vector(robot, dict.fromkeys(which, 1.0), "misalignment_covariance")[idx]
    jp = dyn.functions["dtau_dp"]
    sigma = cov * np.outer(unit, unit)
    out = np.zeros((q.shape[0], robot.dof))
    p0 = robot.nominal_parameters
    for k in range(q.shape[0]):
        j = np.asarray(jp(q[k], qd[k], qdd[k], p0))[:, idx]
        out[k] = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", j, sigma, j), 0.0))
    return out


def _gains(spec: Mapping[str, Any], key: str, n: int) -> np.ndarray:
    values = spec.get(key)
    if values is None:
        return np.zeros(n)
    arr = _matrix(values, f"drive.{key}").ravel()
    if arr.size != n or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InvalidInput(f"drive.{key}", f"needs {n} finite gains >= 0, one per joint")
    return arr


def _drive(  # type: ignore[no-untyped-def]
    spec: Mapping[str, Any], dyn: Dynamics, robot: Robot, times, q, q_dyn, qd, ideal, dp, units
) -> dict[str, Any]:
    """The ideal torques driving the misaligned robot (and the ideal one, for the floor)."""
    n = robot.dof
    per_api = units * dyn.chain_to_si  # SI joint units per API unit (rad/deg, m/mm)
    kp = _gains(spec, "kp", n) / per_api  # N m/deg -> N m/rad, N/mm -> N/m
    kd = _gains(spec, "kd", n) / per_api
    p0 = robot.nominal_parameters
    q_ideal, _ = dyn.drive(times, ideal, q_dyn, qd, kp, kd, p0)
    q_bent, _ = dyn.drive(times, ideal, q_dyn, qd, kp, kd, p0 + dp)
    to_api = 1.0 / per_api
    joint_dev = (q_bent - q_ideal) * to_api
    floor = (q_ideal - q_dyn) * to_api
    si_to_chain = 1.0 / dyn.chain_to_si
    planned = robot.fk_many(q, p0)
    tool = robot.fk_many(q_bent * si_to_chain, p0 + dp)
    kinematic = robot.fk_many(q, p0 + dp)
    tool_dev = np.linalg.norm(tool - planned, axis=1)
    kin_dev = np.linalg.norm(kinematic - planned, axis=1)
    if not (np.all(np.isfinite(joint_dev)) and np.all(np.isfinite(tool_dev))):
        raise InvalidInput("drive", "the driven motion did not stay finite: add feedback gains")
    return {
        "kp": [float(x) for x in _gains(spec, "kp", n)],
        "kd": [float(x) for x in _gains(spec, "kd", n)],
        "max_joint_deviation": [float(x) for x in np.max(np.abs(joint_dev), axis=0)],
        "max_tool_deviation_mm": float(tool_dev.max()),
        "max_kinematic_tool_deviation_mm": float(kin_dev.max()),
        "max_ideal_tracking_error": [float(x) for x in np.max(np.abs(floor), axis=0)],
        "samples": [
            {
                "time_s": float(times[k]),
                "joint_deviation": [float(x) for x in joint_dev[k]],
                "tool_deviation_mm": float(tool_dev[k]),
                "kinematic_tool_deviation_mm": float(kin_dev[k]),
            }
            for k in range(times.size)
        ],
    }
