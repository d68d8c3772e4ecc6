"""The link-parameters design (six joints of the PUMA 560) against a grid and SLSQP, one run.

The thesis lab (3" theodolites, the default pre-calibration, Fig. 5.10's misalignments),
the five link parameters' worst-case bounds as a sum of squares, free: the robot's
placement Y_c1, the six radii R_1..R_6 and the sweep.  Prints the objective and the time
of caldoe's multistart against

* a grid search over the same box (``--grid`` points on each of Y_c1, one common radius R
  and the sweep: a 9-D grid is out of reach, which is the point), every point checked
  against the same lab rules;
* scipy SLSQP with finite-difference gradients from the same starts, in the same scaling,

as ratios (>= 1: caldoe is no worse).

Run: ``python bench/link_parameters.py [--starts N] [--grid K]``.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
from scipy.optimize import minimize

from caldoe.optim.analysis import analyze, resolve_lab, resolve_setup, setup_vector
from caldoe.optim.design import DesignSettings, Objective, optimize
from caldoe.optim.design.optimize import design_problem
from caldoe.optim.design.problem import feasible_minimum, objective_value, rule_values
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import LINK_PARAMETERS as STUDY
from caldoe.optim.studies import PRECALIBRATION

MIS = {"a2": -1.0, "a3": -9.4, "d2": 5.4, "d4": 0.2, "d6": -0.7, "alpha2": 0.143}
LINKS = ("a1", "a2", "d1", "d2", "d3")
FREE = ("Y_c1", "R_1", "R_2", "R_3", "R_4", "R_5", "R_6", "sweep")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--grid", type=int, default=12)
    args = ap.parse_args()
    inst = Instrument()
    pre = analyze(PRECALIBRATION)
    opts = {"misalignments": MIS}
    weights = {n: (1.0 if n in LINKS else 0.0) for n in STUDY.estimate_names}

    def design(agree: int = 3):  # noqa: ANN202 - a DesignResult
        return optimize(
            STUDY,
            inputs=pre.source,
            free=FREE,
            objective=Objective(weights=weights),
            settings=DesignSettings(starts=args.starts, seed=0, agree=agree),
            options=opts,
        )

    t0 = time.perf_counter()
    design()  # builds the NLP and the solver
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = design()
    t_ours = time.perf_counter() - t0
    ours = float(res.objective_value)

    nlp, p, _, _ = design_problem(
        STUDY,
        analyze(STUDY, inputs=pre.source, options=opts),
        instrument=inst,
        inputs=pre.source,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(STUDY, None),
        weights=np.array([weights[n] for n in STUDY.estimate_names]),
        options=opts,
    )
    s0 = setup_vector(STUDY, resolve_setup(STUDY, None))
    names = STUDY.setup_names
    box = {v.name: v.bounds for v in STUDY.setup}
    t0 = time.perf_counter()
    axes = [np.linspace(*box[n], args.grid) for n in ("Y_c1", "R_1", "sweep")]
    rows = []
    for y, r, sw in itertools.product(*axes):
        s = s0.copy()
        s[names.index("Y_c1")] = y
        for j in range(1, 7):
            s[names.index(f"R_{j}")] = r
        s[names.index("sweep")] = np.radians(sw)
        rows.append(s)
    grid = np.array(rows)
    grid_best, feasible = feasible_minimum(nlp, grid, p)
    t_grid = time.perf_counter() - t0

    free_idx = [names.index(n) for n in FREE]
    lo = np.array([box[n][0] for n in FREE]) * np.where(np.array(FREE) == "sweep", np.pi / 180, 1.0)
    hi = np.array([box[n][1] for n in FREE]) * np.where(np.array(FREE) == "sweep", np.pi / 180, 1.0)
    scale = nlp.scale[free_idx]

    def full(z: np.ndarray) -> np.ndarray:
        s = s0.copy()
        s[free_idx] = z * scale
        return s

    def f(z: np.ndarray) -> float:
        return objective_value(nlp, full(z), p)

    def g(z: np.ndarray) -> np.ndarray:
        return rule_values(nlp, full(z)[None, :], p)[0]

    # SLSQP from every planned start (caldoe's multistart may stop before the last), as in
    # bench/design_table.py
    planned = design(agree=0).starts
    runs = []
    for start in planned:
        z0 = setup_vector(STUDY, resolve_setup(STUDY, start.start))[free_idx] / scale
        t0 = time.perf_counter()
        r = minimize(
            f,
            z0,
            method="SLSQP",
            bounds=list(zip(lo / scale, hi / scale, strict=True)),
            constraints=[{"type": "ineq", "fun": g}],
            options={"maxiter": 500, "ftol": 1e-12},
        )
        violation = float(max(0.0, -g(r.x).min()))
        runs.append((r.fun if violation <= 1e-6 else np.inf, time.perf_counter() - t0))
    slsqp_best = min(x[0] for x in runs)
    t_slsqp = sum(x[1] for x in runs)

    print(f"link-parameters design, PUMA 560 (6 joints, {len(FREE)} free), {args.starts} starts")
    print(
        f"  caldoe multistart   {ours:.6f} mm^2  ({res.successful_starts}/{len(res.starts)} "
        f"converged, {t_ours:.1f} s with the solver built; first build {t_first:.1f} s)"
    )
    print(
        f"  grid {args.grid}^3 (one R)   {grid_best:.6f} mm^2  "
        f"({feasible} feasible, {t_grid:.1f} s)"
    )
    print(
        f"  SLSQP (FD)          {slsqp_best:.6f} mm^2  ({t_slsqp:.1f} s for the "
        f"{len(planned)} planned starts)"
    )
    print("ratios")
    print(f"  objective grid / caldoe    {grid_best / ours:8.4f}")
    print(f"  objective SLSQP / caldoe   {slsqp_best / ours:8.4f}")
    print(f"  time SLSQP / caldoe        {t_slsqp / t_ours:8.2f}")
    print(f"  time grid / caldoe         {t_grid / t_ours:8.2f}")
    _example()


def _example() -> None:
    """examples/link_parameters.json as `caldoe optimize` runs it, its free variables the
    default (all ten designable): the whole default multistart and the median single start
    (every start run), with the solver built."""
    import json
    import statistics
    from pathlib import Path

    from caldoe.service import actions

    body = json.loads((Path(__file__).parents[1] / "examples" / "link_parameters.json").read_text())
    body["solver"] = {}  # the default multistart (8 starts), not the example's 4
    actions.run(body, "optimize", compiled=True)  # builds the NLP and the solver
    t0 = time.perf_counter()
    r = actions.run(body, "optimize", compiled=True)
    whole = time.perf_counter() - t0
    every = actions.run({**body, "solver": {"agree": 0}}, "optimize", compiled=True)
    median = statistics.median(s.time_ms for s in every.solver.starts)
    print(
        f"examples/link_parameters.json ({len(r.free)} free): whole multistart {whole:.2f} s "
        f"({len(r.solver.starts)} of {r.solver.starts_planned} starts, {r.solver.method}; goal "
        f"<= 1 s), median start {median:.0f} ms (goal <= 100 ms)"
    )


if __name__ == "__main__":
    main()
