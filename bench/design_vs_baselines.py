"""Design optimizer against the thesis's grid search and scipy SLSQP (finite differences).

Prints, from one run on this machine, for the pre-calibration of the thesis lab
(worst-case bound, weighted sum of squares, 3" theodolites, 0.1 mm ruler):

* the objective of the multistart optimum against a 7^6 grid search over the same box
  (the thesis's approach) and against SLSQP with finite-difference gradients from the same
  starts, as ratios (>= 1 means caldoe is no worse);
* time ratios: the grid search and an SLSQP start over one Ipopt start (goals: >= 20 and
  >= 5), and the median time of one Ipopt start with the solver already built (goal < 5 ms).

Run: ``python bench/design_vs_baselines.py [--starts N] [--grid K] [--jit]``.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from caldoe.optim.analysis import analyze, resolve_lab, setup_vector
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.design.ipopt import get_solver
from caldoe.optim.design.optimize import design_problem
from caldoe.optim.design.problem import feasible_minimum, objective_value, rule_values
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import PRECALIBRATION as STUDY

INITIAL = {"L": 1610, "R": 1850, "r1": 900, "X1": 100, "Y1": 1500, "Y2": 1500}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--grid", type=int, default=7, help="points per axis of the grid search")
    ap.add_argument("--jit", action="store_true", help="also time CasADi's JIT (needs gcc)")
    args = ap.parse_args()

    inst = Instrument()
    nlp, p, _, _ = design_problem(
        STUDY,
        analyze(STUDY, setup=INITIAL, instrument=inst),
        instrument=inst,
        inputs=None,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(STUDY, None),
        weights=np.ones(3),
    )

    # every planned start runs (agree=0), so that the median start is over all of them and
    # SLSQP starts from each; the whole design is timed with the default early stop
    settings = DesignSettings(starts=args.starts, seed=0, agree=0)
    t0 = time.perf_counter()
    optimize(STUDY, setup=INITIAL, instrument=inst, settings=settings)
    first = time.perf_counter() - t0
    res = optimize(STUDY, setup=INITIAL, instrument=inst, settings=settings)
    t0 = time.perf_counter()
    optimize(STUDY, setup=INITIAL, instrument=inst, settings=replace(settings, agree=3))
    total = time.perf_counter() - t0
    start_ms = [s.time_ms for s in res.starts if s.status == "optimal"]
    ours = float(res.objective_value)
    single = statistics.median(start_ms) / 1000.0

    # Grid search over the same box, every point checked against the same constraints.
    axes = [np.linspace(*v.bounds, args.grid) for v in STUDY.setup]
    t0 = time.perf_counter()
    grid = np.array(list(itertools.product(*axes)))
    grid_best, feasible = feasible_minimum(nlp, grid, p)
    grid_time = time.perf_counter() - t0

    # SLSQP with finite-difference gradients from the same starts, in the same scaling.
    lo = np.array([v.bounds[0] for v in STUDY.setup]) / nlp.scale
    hi = np.array([v.bounds[1] for v in STUDY.setup]) / nlp.scale

    def f(z: np.ndarray) -> float:
        return objective_value(nlp, z * nlp.scale, p)

    def g(z: np.ndarray) -> np.ndarray:
        return rule_values(nlp, (z * nlp.scale)[None, :], p)[0]

    slsqp = []
    for s in res.starts:
        z0 = setup_vector(STUDY, s.start) / nlp.scale
        t0 = time.perf_counter()
        r = minimize(
            f,
            z0,
            method="SLSQP",
            bounds=list(zip(lo, hi)),
            constraints=[{"type": "ineq", "fun": g}],
            options={"maxiter": 500, "ftol": 1e-12},
        )
        dt = time.perf_counter() - t0
        violation = float(max(0.0, -g(r.x).min()) * 1e3)  # mm
        slsqp.append((r.fun if violation <= 1e-3 else np.inf, dt, r.nit, violation))
    best_run = min(slsqp, key=lambda x: x[0])
    slsqp_best = best_run[0]
    worst_violation = max(x[3] for x in slsqp)
    slsqp_time = statistics.median(x[1] for x in slsqp)

    timings = {"interpreted": single}
    cset = DesignSettings(starts=args.starts, seed=0, agree=0, compiled=True)
    t0 = time.perf_counter()
    optimize(STUDY, setup=INITIAL, instrument=inst, settings=cset)
    build = time.perf_counter() - t0
    rc = optimize(STUDY, setup=INITIAL, instrument=inst, settings=cset)
    if get_solver(nlp, cset).compiled:
        timings["compiled"] = statistics.median(x.time_ms for x in rc.starts) / 1000.0

    print(
        f"pre-calibration design, {args.starts} starts (interpreted solver built in "
        f"{first:.2f} s with the first design, compiled one in {build:.1f} s incl. cache; a "
        f"whole design with the default early stop {1000 * total:.0f} ms)"
    )
    print(
        f"  caldoe multistart optimum      {ours:.6f}  ({res.successful_starts}/"
        f"{len(res.starts)} starts converged; compiled: {rc.objective_value:.6f})"
    )
    print(
        f"  grid search {args.grid}^6 optimum       {grid_best:.6f}  "
        f"({feasible} feasible points, {grid_time:.2f} s)"
    )
    print(
        f"  SLSQP (finite differences)     {slsqp_best:.6f}  (median {1000 * slsqp_time:.1f}"
        f" ms, {statistics.median(x[2] for x in slsqp):.0f} iterations a start; starts that "
        f"end more than 1 um outside the lab are discarded, worst {worst_violation:.1e} mm)"
    )
    print("ratios (goal)")
    print(f"  objective grid / caldoe        {grid_best / ours:10.7f}  (>= 1)")
    print(
        f"  objective SLSQP / caldoe       {slsqp_best / ours:10.7f}  (>= 1; SLSQP's best "
        f"point lies {1e3 * best_run[3]:.2g} um outside the lab)"
    )
    for label, t in timings.items():
        print(f"  {label:12s} time grid / one Ipopt start  {grid_time / t:8.1f}  (>= 20)")
        print(f"  {label:12s} time SLSQP / one Ipopt start {slsqp_time / t:8.1f}  (>= 5)")
        print(f"  {label:12s} median Ipopt start           {1000 * t:8.2f} ms (< 5 ms)")


if __name__ == "__main__":
    main()
