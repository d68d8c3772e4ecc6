"""Calibration pose design against the methods a user would reach for, in one run.

The problem of issue 11's comparison with FIGAROH: the thesis's PUMA 560 2.5 m in front of
the theodolites (Fig. 5.4 baseline, 3" circles), tool position only, every identifiable
parameter of the full model (the 27 of the base set a pivoted QR of the pool's Jacobian
finds), a pool of random joint vectors.  Prints, as values and ratios measured in this run:

1. 1,000 candidates, 20 poses, D, equal and triangulation weighting, refinement off:
   caldoe (first-order relaxation with a certified bound, greedy, best-swap exchange)
   against the previous chain (cvxpy relaxation in Clarabel, rounding, modified Fedorov),
   plain greedy with rank-one updates, greedy plus best-swap exchange, and the best of 100
   random designs.  Goals: at most 2 s; log det at least greedy plus best swap; a gap to
   the certified bound no larger than the previous chain's.
2. 10,000 candidates, D, with the Ipopt refinement: goal at most 10 s in all.
3. A and E on the same 1,000-candidate pools: criterion ratios against the previous chain
   and against greedy (goal: none worse); E in at most 2 s with a bound at least as tight
   as the previous chain's (issue 27): that chain's number is Clarabel's objective, which
   can sit below the optimum, so caldoe's certified bound also counts as tight when it is
   within 1e-6 of a feasible relaxed lambda_min.

Run: ``python bench/pose_design.py [--candidates K] [--large K] [--poses N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from caldoe.optim.chain import given
from caldoe.optim.identification import CalibrationModel, TheodolitePair, identifiability
from caldoe.optim.identification.design import design_poses, pool, value
from caldoe.optim.identification.exchange import best_swap, fedorov_e, greedy, greedy_e
from caldoe.optim.identification.relaxation import relax_conic
from caldoe.optim.instruments import Instrument
from caldoe.optim.kinematics import preset

PLACEMENT = (800.0, 2500.0, -300.0, 0.0, 0.0, 0.0)
TOOL = (700.0, 50.0, 0.0)


def problem(candidates: int, seed: int = 0):
    """The model with every identifiable parameter, the theodolite pair, the pool."""
    puma = preset("puma560_thesis")
    everything = CalibrationModel(puma, PLACEMENT, TOOL, identify=("d2",))
    full = CalibrationModel(puma, PLACEMENT, TOOL, identify=tuple(everything.names))
    baseline = given(
        ["L", "gamma1", "gamma2"],
        ["mm", "deg", "deg"],
        [1609.9, -1.489, 1.356],
        np.diag([0.3, 0.013, 0.010]) ** 2,
    )
    pair = TheodolitePair(Instrument(), baseline)
    cand = np.random.default_rng(seed).uniform(-np.pi, np.pi, (candidates, puma.dof))
    seen = pair.visibility(full.positions(cand))
    jac = full.jacobians(cand[seen]).reshape(-1, len(full.names))
    base = identifiability(jac, full.names).base
    return CalibrationModel(puma, PLACEMENT, TOOL, identify=base), pair, cand


def previous_chain(info: np.ndarray, n: int, criterion: str) -> tuple[float, float, float]:
    """The chain before issue 11: cvxpy relaxation (Clarabel, then SCS), the n largest
    weights, modified Fedorov exchange.  Returns (value, bound, seconds)."""
    t0 = time.perf_counter()
    rel = relax_conic(info, n, criterion)
    start = np.argsort(-rel.weights, kind="stable")[:n]
    chosen, _ = fedorov_e(info, start, lambda m: value(m, criterion))
    return float(value(info[chosen].sum(0), criterion)), rel.bound, time.perf_counter() - t0


def greedy_designs(pl, n: int, criterion: str) -> tuple[float, float, float, float]:
    """Plain greedy and greedy + best swap: (greedy value, its seconds, exchanged value, the
    exchange's seconds)."""
    info = pl.information
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        if criterion == "E":
            start, _ = greedy_e(info, n, lambda m: value(m, "E"))
        else:
            d = 1.0 / np.sqrt(np.einsum("kii->i", info) / len(info))
            factors, weight = pl.factors * d[None, :, None], d**2
            start, _ = greedy(factors, n, criterion, weight)
        t_greedy = time.perf_counter() - t0
        t0 = time.perf_counter()
        if criterion == "E":
            swapped, _ = fedorov_e(info, start, lambda m: value(m, "E"))
        else:
            swapped, _, _ = best_swap(factors, start, criterion, weight)
        t_swap = time.perf_counter() - t0
    return (
        float(value(info[start].sum(0), criterion)),
        t_greedy,
        float(value(info[swapped].sum(0), criterion)),
        t_swap,
    )


def best_random(info: np.ndarray, n: int, criterion: str, rng: np.random.Generator) -> float:
    return max(
        float(value(info[rng.choice(len(info), n, replace=False)].sum(0), criterion))
        for _ in range(100)
    )


def ratio(ours: float, theirs: float, criterion: str, k: int) -> float:
    """> 1 when caldoe is better: det(cov)^(1/k), trace(cov) or max eig(cov), theirs/ours."""
    if criterion == "D":
        return float(np.exp((ours - theirs) / k))
    if criterion == "A":
        return theirs / ours  # both -trace(cov)
    return ours / theirs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--candidates", type=int, default=1_000)
    ap.add_argument("--large", type=int, default=10_000)
    ap.add_argument("--poses", type=int, default=20)
    args = ap.parse_args()
    n = args.poses
    model, pair, cand = problem(args.candidates)
    k = len(model.identify)
    print(
        f"PUMA 560 (thesis), {k} identifiable parameters, tool position only, "
        f"{args.candidates} candidates, {n}-pose designs, refinement off"
    )
    rows = []
    for weighting in ("equal", "triangulation"):
        pl = pool(model, pair, cand, weighting)
        info = pl.information
        for criterion in ("D", "A", "E"):
            t0 = time.perf_counter()
            d = design_poses(
                model, pair, cand, n, criterion, refine_joints=False, weighting=weighting
            )
            t_ours = time.perf_counter() - t0
            ours = d.steps["exchanged"]
            prev, prev_bound, t_prev = previous_chain(info, n, criterion)
            g, t_g, gs, t_gs = greedy_designs(pl, n, criterion)
            rand = best_random(info, n, criterion, np.random.default_rng(2))
            rows.append(
                (
                    weighting,
                    criterion,
                    ours,
                    d,
                    t_ours,
                    prev,
                    prev_bound,
                    t_prev,
                    g,
                    t_g,
                    gs,
                    t_gs,
                    rand,
                )
            )
    print(
        f"{'weighting':>13} {'':1} {'caldoe':>10} {'bound':>10} {'gap':>8} {'time':>6} | "
        f"{'previous':>10} {'gap':>8} {'time':>6} | {'greedy':>10} {'time':>6} | "
        f"{'greedy+swap':>11} {'time':>6} | {'random100':>10}"
    )
    for w, c, ours, d, t_ours, prev, pb, t_prev, g, t_g, gs, t_gs, rand in rows:
        print(
            f"{w:>13} {c:1} {ours:10.5g} {d.relaxation.bound:10.5g} {d.gap:8.3g} {t_ours:5.2f}s | "
            f"{prev:10.5g} {pb - prev:8.3g} {t_prev:5.2f}s | {g:10.5g} {t_g:5.2f}s | "
            f"{gs:11.5g} {t_gs:5.2f}s | {rand:10.5g}"
        )
    print("ratios (> 1: caldoe better; D det(cov)^(1/k), A trace(cov), E max eig(cov))")
    for w, c, ours, d, t_ours, prev, pb, t_prev, g, _, gs, _, rand in rows:
        line = (
            f"  {w:>13} {c}: vs previous {ratio(ours, prev, c, k):.4f} "
            f"(time x{t_prev / t_ours:.1f}), vs greedy {ratio(ours, g, c, k):.4f}, "
            f"vs greedy+swap {ratio(ours, gs, c, k):.4f}, vs random {ratio(ours, rand, c, k):.3f}"
        )
        if c == "D":
            ok = t_ours <= 2.0 and ours >= gs - 1e-9 * abs(gs) and d.gap <= pb - prev + 1e-9
            line += (
                f"; gap {d.gap:.4f} vs previous {pb - prev:.4f}; goals {'met' if ok else 'MISSED'}"
            )
        if c == "E":
            # caldoe's bound is certified (e_bound, from a dual matrix) and exceeds a
            # feasible relaxed lambda_min by `slack`, so no valid bound is tighter than it
            # by more; the previous chain's number is Clarabel's objective, a primal value
            # that may sit below the optimum
            rel = d.relaxation
            slack = rel.bound - rel.value
            tight = rel.bound <= pb * (1 + 1e-7) or slack <= 1e-6 * abs(rel.value)
            ok = t_ours <= 2.0 and tight
            line += (
                f"; bound {rel.bound:.7g} (certified, {slack:.1e} above a feasible relaxed "
                f"value) vs previous {pb:.7g}; goals (<= 2 s, a bound as tight) "
                f"{'met' if ok else 'MISSED'}"
            )
        print(line)
    model_l, pair_l, cand_l = problem(args.large, seed=1)
    t0 = time.perf_counter()
    d = design_poses(model_l, pair_l, cand_l, n, "D")
    total = time.perf_counter() - t0
    steps = ", ".join(f"{key} {v:.2f} s" for key, v in d.timings_s.items())
    print(
        f"{args.large} candidates, D with refinement: {total:.1f} s ({steps}); status "
        f"{d.status}; log det rounded {d.steps['rounded']:.3f}, greedy {d.steps['greedy']:.3f}, "
        f"exchanged {d.steps['exchanged']:.3f}, refined {d.steps['refined']:.3f}, bound "
        f"{d.relaxation.bound:.3f} (gap of the pool design {d.gap:.3f}); goal <= 10 s "
        f"{'met' if total <= 10 else 'MISSED'}"
    )


if __name__ == "__main__":
    main()
