"""Every designable study's optimize against SLSQP with finite differences, one run.

For each study (the thesis lab's defaults; the chained studies take the default
pre-calibration as their input) the table gives:

* caldoe's multistart as a user gets it (8 planned starts, the first the user's set-up,
  stopping once three converged starts agree), with the solver already built;
* scipy SLSQP with finite-difference gradients from the same 8 planned starts, on the same
  objective (the worst-case bound as a weighted sum of squares, evaluated by the same
  CasADi function), in the same scaling and under the same lab and domain rules; a start
  that ends outside the rules by more than 1e-6 is discarded;
* the ratios: objective SLSQP / caldoe (>= 1: caldoe is no worse), the time of the whole
  multistart SLSQP / caldoe (goal >= 3), and the median time of one start (SLSQP /
  caldoe's method, which the last column names).

Run: ``python bench/design_table.py [--starts N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import minimize

from caldoe.optim.analysis import analyze, resolve_lab, resolve_setup, setup_vector
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.design.optimize import design_problem, resolve_weights
from caldoe.optim.design.problem import objective_value, rule_values
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import STUDIES
from caldoe.optim.units import to_internal

NAMES = (
    "precalibration",
    "point",
    "joint_orientation",
    "link_parameters",
    "joint_angle",
    "joint_stiffness",
    "link_compliance",
)


def _slsqp(
    study: Any,
    inputs: Any,
    planned: list[dict[str, float]],
    free: tuple[str, ...],
    box: dict[str, tuple[float, float]],
) -> tuple[float, float, list[float]]:
    """Best objective, total time and per-start times of SLSQP from ``planned``."""
    nlp, p, _, obj_scale = design_problem(
        study,
        analyze(study, inputs=inputs),
        instrument=Instrument(),
        inputs=inputs,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(study, None),
        weights=np.array(list(resolve_weights(study, None).values())),
    )
    names = study.setup_names
    idx = [names.index(n) for n in free]
    unit = np.array([to_internal(study.setup[i].unit) for i in idx])
    scale = nlp.scale[idx]
    lo = np.array([box[n][0] for n in free]) * unit / scale
    hi = np.array([box[n][1] for n in free]) * unit / scale

    best, total, times = np.inf, 0.0, []
    for start in planned:
        s0 = setup_vector(study, resolve_setup(study, start))

        def full(z: np.ndarray, s0: np.ndarray = s0) -> np.ndarray:
            s = s0.copy()
            s[idx] = z * scale
            return s

        def f(z: np.ndarray) -> float:  # near one at the user's set-up, as Ipopt sees it
            return obj_scale * objective_value(nlp, full(z), p)

        def g(z: np.ndarray) -> np.ndarray:
            return rule_values(nlp, full(z)[None, :], p)[0]

        t0 = time.perf_counter()
        with np.errstate(all="ignore"):
            r = minimize(
                f,
                np.clip(s0[idx] / scale, lo, hi),
                method="SLSQP",
                bounds=list(zip(lo, hi, strict=True)),
                constraints=[{"type": "ineq", "fun": g}],
                options={"maxiter": 500, "ftol": 1e-12},
            )
            ok = np.all(np.isfinite(g(r.x))) and float(-g(r.x).min()) <= 1e-6
        dt = time.perf_counter() - t0
        total += dt
        times.append(dt)
        if ok and np.isfinite(r.fun):
            best = min(best, float(r.fun) / obj_scale)
    return best, total, times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=8)
    args = ap.parse_args()
    pre = analyze(STUDIES["precalibration"])
    print(
        f"{'study':18s} {'caldoe':>12s} {'SLSQP':>12s} {'obj S/c':>8s} "
        f"{'starts':>7s} {'t caldoe':>9s} {'t SLSQP':>9s} {'time S/c':>9s} {'1 start S/c':>11s}"
    )
    for name in NAMES:
        study = STUDIES[name]
        inputs = pre.source if study.inputs else None
        # as `caldoe serve` and the CLI run it: compiled NLPs (built before timing)
        settings = DesignSettings(starts=args.starts, compiled=True, compile_wait=True)
        optimize(study, inputs=inputs, settings=settings)  # builds the NLP and the solver
        t0 = time.perf_counter()
        ours = optimize(study, inputs=inputs, settings=settings)
        t_ours = time.perf_counter() - t0
        every = optimize(study, inputs=inputs, settings=replace(settings, agree=0))
        planned = [s.start for s in every.starts]
        ipopt_start = statistics.median(s.time_ms for s in every.starts) / 1000.0
        theirs, t_theirs, per = _slsqp(study, inputs, planned, ours.free, ours.bounds)
        print(
            f"{name:18s} {ours.objective_value:12.6g} {theirs:12.6g} "
            f"{theirs / ours.objective_value:8.4f} {len(ours.starts):3d}/{len(planned):<3d} "
            f"{t_ours:8.3f}s {t_theirs:8.3f}s {t_theirs / t_ours:9.2f} "
            f"{statistics.median(per) / ipopt_start:11.2f}  {ours.method}, {ours.hessian}"
        )
    print(
        "goals: objective SLSQP / caldoe >= 1 on every row; time of the multistart "
        "SLSQP / caldoe >= 3"
    )


if __name__ == "__main__":
    main()
