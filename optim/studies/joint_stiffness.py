"""Stiffness of a joint from the deflection a known load causes (thesis 4.5, 5.5).

A load ``N`` hangs at the lever ``L_j`` from the joint centre with the joint at
``theta_i``; the joint gives by ``theta_n`` and the thesis's stiffness is

    K = N L_j cos(theta_i) / theta_n.

The deflection is measured as joint_angle measures an angle: the two points ``A_1, A_2``
of an extended tool are triangulated without the load and with it, and ``theta_n`` is the
difference of the two angles (the theodolites' offsets cancel in it).  Errors come from
the twelve theodolite readings, the load's calibration (``instrument.load_accuracy_N``)
and the lever (``instrument.lever_accuracy_mm``: the joint centre's error).  The lab
bounds the torque ``N L_j cos(theta_i)`` by the joint's maximum static torque.  API units:
newtons, mm, degrees, N*m/deg.

Appendix B's measure (``thesis_intermediate``): the intermediates are the four tool
points' X, Y, Z (B.3.3, B.7.3), the load and the lever.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import casadi as ca

from caldoe.optim.instruments.theodolite_pair import sight_readings
from caldoe.optim.studies.base import (
    LabParameter,
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
)
from caldoe.optim.studies.joint_angle import (
    TOOL_SETUP,
    TOOL_UNKNOWNS,
    options_from_request,
    points,
    tool_line,
)
from caldoe.optim.studies.point import INPUTS, sight_rules
from caldoe.optim.studies.point import LAB as SIGHT_LAB

_LBF_IN_IN_N_M = 0.0254 * 4.4482216152605  # 1 lbf*in in N*m
#: The thesis's measured stiffness of PUMA joint 4 below 45 lb*in (5.5.2: 2.275e5 lb*in/rad),
#: in N*m/deg: about 448.6.  Above 45 lb*in it measured 1.698e5 (334.8 N*m/deg).
PUMA_JOINT4_STIFFNESS = 2.275e5 * _LBF_IN_IN_N_M * math.pi / 180.0

SETUP = (
    SetupVariable("load_N", "N", "The load N", 100.0, (1.0, 2000.0), 100.0),
    SetupVariable("L_j", "mm", "Lever of the load about the joint centre", 500.0, (100.0, 1500.0)),
    SetupVariable(
        "theta_i", "deg", "Joint angle when loaded (arm from horizontal)", 0.0, (-80.0, 80.0), 100.0
    ),
    *TOOL_SETUP,
    SetupVariable(
        "K",
        "N*m/deg",
        "The joint's true stiffness (not chosen; default: PUMA joint 4 as the thesis measured "
        "it below 45 lb*in, 2.275e5 lb*in/rad, 5.5.2)",
        round(PUMA_JOINT4_STIFFNESS, 1),
        (1.0, 1e6),
        1000.0,
        False,
    ),
)
ESTIMATES = (Quantity("K", "N*m/deg", "Joint stiffness N L_j cos(theta_i) / theta_n (4.5)"),)
UNKNOWNS = (
    *ESTIMATES,
    Quantity("theta_i", "deg", "Joint angle unloaded"),
    *TOOL_UNKNOWNS,
    Quantity("load_N", "N", "Load"),
    Quantity("L_j", "mm", "Lever"),
)
LAB = (
    *SIGHT_LAB,
    LabParameter("max_torque_Nm", "N*m", "The joint's maximum static torque", 100.0),
)
_N_MM_PER_N_M = 1000.0


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    obs = [
        ObservationSpec(f"{k}_A{i}_{state}", "deg", kind, f"{what} of A{i} {state}")
        for state in ("unloaded", "loaded")
        for i in (1, 2)
        for k, kind, what in (
            ("alpha", "azimuth", "Azimuth at A"),
            ("beta", "azimuth", "Azimuth at B"),
            ("phi", "elevation", "Elevation at A"),
        )
    ]
    return (
        *obs,
        ObservationSpec("load", "N", "load", "The calibrated load N"),
        ObservationSpec("lever", "mm", "lever", "The lever L_j"),
    )


def _deflection(u: ca.SX) -> ca.SX:
    """theta_n = N L cos(theta_i) / K (internal: N, mm, rad, N*mm/rad)."""
    return u[6] * u[7] * ca.cos(u[1]) / u[0]


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    tool = u[[2, 3, 4, 5]]
    unloaded = points(ca.vertcat(u[1], tool), opts)
    loaded = points(ca.vertcat(u[1] - _deflection(u), tool), opts)
    return ca.vertcat(*[sight_readings(p, b) for p in (*unloaded, *loaded)], u[6], u[7])


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    # setup: load_N, L_j, theta_i, X_t, Y_t, Z_t, R_d, K
    return ca.vertcat(s[7], s[2], s[6], s[3], s[4], s[5], s[0], s[1])


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def _angle(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    d = tool_line(m, b, opts)
    return ca.atan2(d[1], d[0])


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    theta_u, theta_l = _angle(m[0:6], b, opts), _angle(m[6:12], b, opts)
    return m[12] * m[13] * ca.cos(theta_u) / (theta_u - theta_l)


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    u = _truth(s, b, opts)
    rules = [
        Rule("load_positive", "setup.load_N", "the load must be positive", s[0], 1e-3),
        Rule("stiffness_positive", "setup.K", "the stiffness must be positive", s[7], 1e-9),
        Rule(
            "deflection_visible",
            "setup",
            "the load must turn the joint (N L_j cos(theta_i) > 0)",
            _deflection(u) * 1e6,
            1e-6,
        ),
    ]
    for p in (*points(ca.vertcat(u[1], u[2:6]), opts),):
        rules.append(Rule("in_front", "setup.Y_t", "the tool must lie in front of AB", p[1], 10.0))
    return rules


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    u = _truth(s, b, opts)
    rules: list[Rule] = []
    for state, theta in (("unloaded", u[1]), ("loaded", u[1] - _deflection(u))):
        a1, a2 = points(ca.vertcat(theta, u[2:6]), opts)
        rules += sight_rules(a1, b, lab, f"_A1_{state}") + sight_rules(a2, b, lab, f"_A2_{state}")
    torque = s[0] * s[1] * ca.cos(s[2]) / _N_MM_PER_N_M
    rules.append(
        Rule(
            "max_torque",
            "setup",
            "N L_j cos(theta_i) <= max_torque_Nm",
            lab["max_torque_Nm"] - torque,
        )
    )
    return rules


JOINT_STIFFNESS = Study(
    name="joint_stiffness",
    title="Joint stiffness from the deflection under a known load",
    reference="Rajagopalan 1986, sections 4.5, 5.5",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=INPUTS,
    unknowns=UNKNOWNS,
    estimate_index=(0,),
    region=(),
    lab_parameters=LAB,
    observations=_observations,
    readings=_readings,
    closed_form=_closed_form,
    truth=_truth,
    forward=_forward,
    domain=_domain,
    lab=_lab,
    options_from=options_from_request,
    request_options=("axis",),
)
