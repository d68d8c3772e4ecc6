"""Link compliance from dial-gauge deflections under known loads (thesis 4.6, eq. 4.6.1).

A load ``P_k`` hangs at the distance ``L`` from the joint centre; dial gauges at the
distances ``x_i`` (``x_i <= L``) read the link's deflection ``Y_ik``.  The link is the
thesis's cantilever: integrating ``E I d^2Y/dX^2 = M`` twice gives (eq. 4.6.1, the printed
powers of ``X`` are garbled; re-derived here, with ``X = L - x`` the distance from the load
as the thesis measures it)

    Y = (1 / E I) [-P X^3 / 6 + P L^2 X / 2 - P L^3 / 3] = -P x^2 (3 L - x) / (6 E I),

zero and flat at the joint (``X = L``) and ``-P L^3 / 3 E I`` under the load.  The joint
itself gives under the moment ``P L`` (thesis 4.5: joint compliance, which the thesis found
far larger than the link's, 7.1), so a gauge also sees the link turn as a rigid body by
``P L / K``.  The deflection downwards is therefore

    y_ik = P_k [x_i^2 (3 L - x_i) / (6 E I) + L x_i / K]

and the estimator is the least-squares fit of the two compliances ``1 / E I`` and
``1 / K`` to the ``n m`` readings (the closed form: the 2x2 normal equations of the
unweighted fit; with a rigid joint it reduces to the average of 4.6.1 the thesis takes).
Two gauges at least, apart, tell the cubic bending from the linear turn.

Errors come from the gauges' resolution (``instrument.dial_gauge_resolution_mm``), the
loads' calibration (``instrument.load_accuracy_N``) and the distances from the joint centre
(``instrument.lever_accuracy_mm``).  ``E`` of a section of second moment ``I`` (exact) is
``E I / I`` with the same relative uncertainty.  API units: mm, newtons, N*m^2, N*m/deg.

Appendix B's measure (``thesis_intermediate``) has no intermediates here (no
triangulated point, no carried-in input): it equals the exact worst case.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca

from caldoe.optim.errors import InvalidInput
from caldoe.optim.studies.base import (
    LabParameter,
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
)
from caldoe.optim.studies.joint_stiffness import PUMA_JOINT4_STIFFNESS

MAX_GAUGES = 6
MAX_LOADS = 4
DEFAULT_GAUGES = 3
DEFAULT_LOADS = 2
_N_MM_PER_N_M = 1000.0

#: Flexural rigidity of an aluminium tube (E = 70 GPa, 100 mm outside and 80 mm inside
#: diameter: I = pi (100^4 - 80^4) / 64 = 2.90e6 mm^4), N*m^2: a stiff robot link.
ALUMINIUM_TUBE_EI = 70e3 * 2.8981e6 / 1e6

_GAUGE_DEFAULTS = (150.0, 300.0, 450.0, 600.0, 700.0, 800.0)
_LOAD_DEFAULTS = (50.0, 100.0, 75.0, 25.0)

SETUP = (
    SetupVariable("L", "mm", "Distance of the load from the joint centre", 800.0, (200.0, 1500.0)),
    *(
        SetupVariable(
            f"x_{i + 1}",
            "mm",
            f"Distance of dial gauge {i + 1} from the joint centre",
            d,
            (20.0, 1500.0),
        )
        for i, d in enumerate(_GAUGE_DEFAULTS)
    ),
    *(
        SetupVariable(f"P_{k + 1}", "N", f"Load {k + 1}", p, (1.0, 2000.0), 100.0)
        for k, p in enumerate(_LOAD_DEFAULTS)
    ),
    SetupVariable(
        "EI",
        "N*m^2",
        "The link's true flexural rigidity (not chosen; default an aluminium tube of 100/80 mm "
        "diameter, 2.03e5 N*m^2)",
        round(ALUMINIUM_TUBE_EI, 1),
        (1.0, 1e9),
        1e5,
        False,
    ),
    SetupVariable(
        "K",
        "N*m/deg",
        "The joint's true stiffness (not chosen; default PUMA joint 4 as the thesis measured "
        "it, 5.5.2)",
        round(PUMA_JOINT4_STIFFNESS, 1),
        (1.0, 1e6),
        1000.0,
        False,
    ),
)
_IDX = {v.name: i for i, v in enumerate(SETUP)}

ESTIMATES = (
    Quantity("EI", "N*m^2", "Flexural rigidity of the link (4.6.1)"),
    Quantity("K", "N*m/deg", "Stiffness of the joint the link turns about (4.5)", 0.0),
)
LAB = (
    LabParameter("link_length_mm", "mm", "Length of the link: the load hangs on it", 900.0),
    LabParameter("min_gauge_spacing_mm", "mm", "Smallest distance between two dial gauges", 50.0),
    LabParameter("max_torque_Nm", "N*m", "The joint's maximum static torque", 100.0),
)


def _counts(opts: Options) -> tuple[int, int]:
    o = dict(opts)
    return int(o.get("gauges", DEFAULT_GAUGES)), int(o.get("loads", DEFAULT_LOADS))


def options_from_request(values: Mapping[str, Any]) -> Options:
    """``gauges`` (2-6) and ``loads`` (1-4): how many of each the set-up uses."""
    gauges = values.get("gauges", DEFAULT_GAUGES)
    loads = values.get("loads", DEFAULT_LOADS)
    gauges = DEFAULT_GAUGES if gauges is None else gauges
    loads = DEFAULT_LOADS if loads is None else loads
    if not isinstance(gauges, int) or not 2 <= gauges <= MAX_GAUGES:
        raise InvalidInput(
            "gauges", f"must be a whole number from 2 to {MAX_GAUGES}: two unknowns need two"
        )
    if not isinstance(loads, int) or not 1 <= loads <= MAX_LOADS:
        raise InvalidInput("loads", f"must be a whole number from 1 to {MAX_LOADS}")
    return (("gauges", gauges), ("loads", loads))


def _used(opts: Options) -> tuple[str, ...]:
    n, m = _counts(opts)
    return (
        "L",
        *(f"x_{i + 1}" for i in range(n)),
        *(f"P_{k + 1}" for k in range(m)),
        "EI",
        "K",
    )


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    n, m = _counts(opts)
    return (
        *(
            ObservationSpec(
                f"Y_{i + 1}_{k + 1}",
                "mm",
                "deflection",
                f"Deflection at gauge {i + 1} under load {k + 1}",
            )
            for k in range(m)
            for i in range(n)
        ),
        *(
            ObservationSpec(f"P_{k + 1}", "N", "load", f"The calibrated load {k + 1}")
            for k in range(m)
        ),
        *(
            ObservationSpec(f"x_{i + 1}", "mm", "lever", f"Distance of gauge {i + 1}")
            for i in range(n)
        ),
        ObservationSpec("L", "mm", "lever", "Distance of the load"),
    )


def _unknowns(opts: Options) -> tuple[Quantity, ...]:
    n, m = _counts(opts)
    return (
        *ESTIMATES,
        *(Quantity(f"x_{i + 1}", "mm", f"Distance of gauge {i + 1}") for i in range(n)),
        *(Quantity(f"P_{k + 1}", "N", f"Load {k + 1}") for k in range(m)),
        Quantity("L", "mm", "Distance of the load"),
    )


def bending(x: ca.SX, L: ca.SX) -> ca.SX:
    """Deflection per unit load and unit compliance 1/EI at ``x`` (eq. 4.6.1, x <= L)."""
    return x**2 * (3 * L - x) / 6


def rigid_turn(x: ca.SX, L: ca.SX) -> ca.SX:
    """Deflection per unit load and unit joint compliance 1/K at ``x``: the turn P L / K."""
    return L * x


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    n, m = _counts(opts)
    ei, k = u[0], u[1]
    x = [u[2 + i] for i in range(n)]
    loads = [u[2 + n + j] for j in range(m)]
    L = u[2 + n + m]
    y = [p * (bending(xi, L) / ei + rigid_turn(xi, L) / k) for p in loads for xi in x]
    return ca.vertcat(*y, *loads, *x, L)


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    n, m = _counts(opts)
    return ca.vertcat(
        s[_IDX["EI"]],
        s[_IDX["K"]],
        *(s[_IDX[f"x_{i + 1}"]] for i in range(n)),
        *(s[_IDX[f"P_{j + 1}"]] for j in range(m)),
        s[_IDX["L"]],
    )


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def _closed_form(mv: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    """The unweighted least-squares fit of (1/EI, 1/K) to the readings, explicit (two
    regressors: the bending ``P x^2 (3L - x) / 6`` and the turn ``P L x``); returns
    (EI, K)."""
    n, m = _counts(opts)
    y = [mv[j * n + i] for j in range(m) for i in range(n)]
    loads = [mv[n * m + j] for j in range(m)]
    x = [mv[n * m + m + i] for i in range(n)]
    L = mv[n * m + m + n]
    a = [p * bending(xi, L) for p in loads for xi in x]
    c = [p * rigid_turn(xi, L) for p in loads for xi in x]
    # Gram-Schmidt rather than the determinant of the normal equations: the two regressors
    # are close to parallel when the gauges stand close, and the determinant cancels
    saa = sum(ai * ai for ai in a)
    proj = sum(ai * ci for ai, ci in zip(a, c, strict=True)) / saa
    r = [ci - proj * ai for ai, ci in zip(a, c, strict=True)]  # the turn, orthogonal to a
    turn = sum(ri * yi for ri, yi in zip(r, y, strict=True)) / sum(ri * ri for ri in r)
    bend = sum(ai * (yi - turn * ci) for ai, ci, yi in zip(a, c, y, strict=True)) / saa
    return ca.vertcat(1 / bend, 1 / turn)


def _spread(s: ca.SX, opts: Options) -> ca.SX:
    """Mean squared distance between the gauges, mm^2 (zero: bending and turn alike)."""
    n, _ = _counts(opts)
    x = [s[_IDX[f"x_{i + 1}"]] for i in range(n)]
    return sum((x[i] - x[j]) ** 2 for i in range(n) for j in range(i + 1, n)) / (n * n)


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    n, m = _counts(opts)
    rules = [
        Rule(
            "rigidity_positive",
            "setup.EI",
            "the flexural rigidity must be positive",
            s[_IDX["EI"]],
            1e-9,
        ),
        Rule(
            "stiffness_positive",
            "setup.K",
            "the joint stiffness must be positive",
            s[_IDX["K"]],
            1e-9,
        ),
        Rule(
            "load_distance_positive",
            "setup.L",
            "the load must hang off the joint centre",
            s[_IDX["L"]],
            1.0,
        ),
        Rule(
            "gauges_apart",
            "setup",
            "the dial gauges must stand at different distances: two at one place cannot "
            "tell the link's bending from the joint's turn",
            _spread(s, opts),
            1.0,
        ),
    ]
    rules += [
        Rule(
            f"gauge_{i + 1}_positive",
            f"setup.x_{i + 1}",
            "a gauge must stand off the joint centre",
            s[_IDX[f"x_{i + 1}"]],
            1.0,
        )
        for i in range(n)
    ]
    rules += [
        Rule(
            f"load_{j + 1}_positive",
            f"setup.P_{j + 1}",
            "the load must be positive",
            s[_IDX[f"P_{j + 1}"]],
            1e-3,
        )
        for j in range(m)
    ]
    return rules


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    n, m = _counts(opts)
    L = s[_IDX["L"]]
    x = [s[_IDX[f"x_{i + 1}"]] for i in range(n)]
    rules = [
        Rule("load_on_link", "setup.L", "L <= link_length_mm", lab["link_length_mm"] - L),
    ]
    rules += [
        Rule(
            f"gauge_{i + 1}_inside",
            f"setup.x_{i + 1}",
            f"x_{i + 1} <= L: the gauges stand between the joint and the load (eq. 4.6.1)",
            L - x[i],
        )
        for i in range(n)
    ]
    rules += [
        Rule(
            f"gauge_spacing_{i + 1}",
            f"setup.x_{i + 2}",
            f"x_{i + 2} - x_{i + 1} >= min_gauge_spacing_mm (the gauges in order along the link)",
            x[i + 1] - x[i] - lab["min_gauge_spacing_mm"],
        )
        for i in range(n - 1)
    ]
    rules += [
        Rule(
            f"max_torque_{j + 1}",
            f"setup.P_{j + 1}",
            f"P_{j + 1} L <= max_torque_Nm",
            lab["max_torque_Nm"] - s[_IDX[f"P_{j + 1}"]] * L / _N_MM_PER_N_M,
        )
        for j in range(m)
    ]
    return rules


LINK_COMPLIANCE = Study(
    name="link_compliance",
    title="Link compliance from dial-gauge deflections under known loads",
    reference="Rajagopalan 1986, section 4.6, eq. 4.6.1",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=(),
    unknowns=_unknowns(()),
    estimate_index=(0, 1),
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
    used_setup_names=_used,
    request_options=("gauges", "loads"),
    unknowns_for=_unknowns,
)
