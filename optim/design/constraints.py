"""The active-constraint report of a design: which lab rules bind the optimum, with their
multipliers (what relaxing each would buy), and which it breaks."""

from __future__ import annotations

import math

import numpy as np

from caldoe.optim.design.problem import (
    DesignNLP,
    rule_values,
)
from caldoe.optim.design.results import ActiveConstraint, ViolatedConstraint
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.studies.base import Study
from caldoe.optim.units import to_internal

ACTIVE_TOL = 1e-6


FEAS_TOL = 1e-6


def is_feasible(
    nlp: DesignNLP, s: FloatArray, p: FloatArray, z: FloatArray, lbz: FloatArray, ubz: FloatArray
) -> bool:
    if not np.all(np.isfinite(s)):
        return False
    rules = rule_values(nlp, s[None, :], p)[0]
    inside = np.all(z >= lbz - FEAS_TOL) and np.all(z <= ubz + FEAS_TOL)
    return bool(inside and np.all(rules >= -FEAS_TOL))


def constraint_rows(nlp: DesignNLP) -> list[int]:
    return [i for i, k in enumerate(nlp.g_kinds) if k in ("domain", "lab")]


def violation(nlp: DesignNLP, sol) -> float:  # type: ignore[no-untyped-def]
    rows = constraint_rows(nlp)
    g = sol.g[rows]
    return (
        float(np.sum(np.clip(nlp.g_lower[rows] - g, 0, None)))
        if np.all(np.isfinite(g))
        else math.inf
    )


def violated_constraints(nlp: DesignNLP, sol) -> tuple[ViolatedConstraint, ...]:  # type: ignore[no-untyped-def]
    out = []
    for i in constraint_rows(nlp):
        v = nlp.g_lower[i] - sol.g[i]
        if np.isfinite(v) and v > FEAS_TOL:
            out.append(
                ViolatedConstraint(
                    nlp.g_names[i], nlp.g_fields[i], nlp.g_texts[i], float(v * 1e3), "mm"
                )
            )
    return tuple(out)


def active_constraints(
    study: Study,
    nlp: DesignNLP,
    sol,
    p: FloatArray,
    lbz: FloatArray,  # type: ignore[no-untyped-def]
    ubz: FloatArray,
    fixed: FloatArray,
    obj_scale: float,
    to_z: FloatArray,
) -> tuple[ActiveConstraint, ...]:
    out = []
    z = sol.x[: nlp.n_z]
    for i, v in enumerate(study.setup):
        if fixed[i]:
            continue
        for kind, bound in (("lower_bound", lbz[i]), ("upper_bound", ubz[i])):
            if abs(z[i] - bound) <= ACTIVE_TOL * max(1.0, abs(bound)):
                mult = -sol.lam_x[i] * to_z[i] / obj_scale
                out.append(
                    ActiveConstraint(
                        f"{v.name}_{kind}",
                        kind,
                        f"bounds.{v.name}",
                        f"{v.name} {'>=' if kind == 'lower_bound' else '<='} its bound",
                        float(z[i] / to_z[i]),
                        float(bound / to_z[i]),
                        v.unit,
                        float(mult),
                    )
                )
    lab_jac = np.asarray(nlp.lab_jacobian(sol.x, p).full(), dtype=float)
    lab_names = [lp.name for lp in study.lab_parameters]
    lab_units = [lp.unit for lp in study.lab_parameters]
    lab_vals = p[nlp.param_layout["lab"]]
    for i in constraint_rows(nlp):
        slack = sol.g[i] - nlp.g_lower[i]
        if abs(slack) > 1e-7:
            continue
        j = int(np.argmax(np.abs(lab_jac[i]))) if lab_jac.shape[1] else -1
        if nlp.g_kinds[i] == "lab" and j >= 0 and lab_jac[i, j] != 0:
            mult = sol.lam_g[i] * lab_jac[i, j] / obj_scale
            f = to_internal(lab_units[j]) if lab_units[j] == "deg" else 1.0
            out.append(
                ActiveConstraint(
                    nlp.g_names[i],
                    "lab",
                    f"lab.{lab_names[j]}",
                    nlp.g_texts[i],
                    float(lab_vals[j] / f),
                    float(lab_vals[j] / f),
                    lab_units[j],
                    float(mult * f),
                )
            )
        else:
            out.append(
                ActiveConstraint(
                    nlp.g_names[i],
                    nlp.g_kinds[i],
                    nlp.g_fields[i],
                    nlp.g_texts[i],
                    float(sol.g[i] * 1e3),
                    float(nlp.g_lower[i] * 1e3),
                    "mm",
                    float(-sol.lam_g[i] * 1e-3 / obj_scale),
                )
            )
    return tuple(out)
