"""Calibration pose design on a large pool, and against a greedy DetMax exchange, in one run.

The thesis's PUMA 560 2.5 m in front of the theodolites (Fig. 5.4 baseline, 3" circles),
the ten parameters of eq. 6.6, a pool of random poses.  Prints:

1. the time of each step for a 10,000-candidate pool, 20-pose D-optimal design (goal: the
   whole design under 60 s on this machine);
2. for D, A and E: caldoe (relaxation, rounding, exchange) against DetMax (Mitchell 1974:
   random start, add the best candidate, drop the worst, until no excursion improves)
   and against the best of 100 random designs, as criterion values and ratios of the
   parameter covariance's determinant / trace / largest eigenvalue.

Run: ``python bench/pose_design.py [--candidates K] [--poses N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from optim.chain import given
from optim.identification import CalibrationModel, TheodolitePair
from optim.identification.design import design_poses, pool, value
from optim.instruments import Instrument
from optim.kinematics import preset


def detmax(info: np.ndarray, n: int, criterion: str, rng: np.random.Generator) -> np.ndarray:
    """Mitchell's DETMAX with excursions of one point: add the best, remove the worst."""
    chosen = list(rng.choice(info.shape[0], n, replace=False))
    m = info[chosen].sum(0)
    best = float(value(m, criterion))
    for _ in range(10 * n):
        trial = value(m + info, criterion)
        trial[chosen] = -np.inf
        add = int(np.argmax(trial))
        m_add = m + info[add]
        drop_vals = value(m_add - info[[*chosen, add]], criterion)
        drop = int(np.argmax(drop_vals))
        if drop == n:  # dropping the new point again: no excursion improves
            break
        new = float(drop_vals[drop])
        if new <= best + 1e-12 * max(1.0, abs(best)):
            break
        m = m_add - info[chosen[drop]]
        chosen[drop] = add
        best = new
    return np.array(chosen)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--candidates", type=int, default=10_000)
    ap.add_argument("--poses", type=int, default=20)
    args = ap.parse_args()
    puma = preset("puma560_thesis")
    model = CalibrationModel(
        puma,
        placement=(800.0, 2500.0, -300.0, 0.0, 0.0, 0.0),
        tool_point=(700.0, 50.0, 0.0),
        identify=("d2", "d4", "d6", "a2", "a3", "X_t", "Y_t", "X_c1", "Y_c1", "Z_c1"),
    )
    baseline = given(
        ["L", "gamma1", "gamma2"],
        ["mm", "deg", "deg"],
        [1609.9, -1.489, 1.356],
        np.diag([0.3, 0.013, 0.010]) ** 2,
    )
    pair = TheodolitePair(Instrument(), baseline)
    rng = np.random.default_rng(0)
    cand = rng.uniform(-np.pi, np.pi, (args.candidates, puma.dof))
    print(f"PUMA 560 (thesis), {args.candidates} candidate poses, {args.poses}-pose designs")
    t0 = time.perf_counter()
    d = design_poses(model, pair, cand, args.poses, "D")
    total = time.perf_counter() - t0
    steps = ", ".join(f"{k} {v:.2f} s" for k, v in d.timings_s.items())
    print(f"  D-optimal with Ipopt refinement: {total:.1f} s ({steps}); status {d.status}")
    print(
        f"  log det: relaxation bound {d.relaxation.bound:.3f}, exchanged "
        f"{d.steps['exchanged']:.3f} (gap {d.gap:.3f}), refined {d.steps['refined']:.3f}"
    )
    info = pool(model, pair, cand).information
    k = info.shape[1]
    for criterion in ("D", "A", "E"):
        t0 = time.perf_counter()
        ours = design_poses(model, pair, cand, args.poses, criterion, refine_joints=False)
        t_ours = time.perf_counter() - t0
        t0 = time.perf_counter()
        dm = detmax(info, args.poses, criterion, np.random.default_rng(1))
        t_dm = time.perf_counter() - t0
        v_dm = float(value(info[dm].sum(0), criterion))
        r = np.random.default_rng(2)
        v_rand = max(
            float(value(info[r.choice(info.shape[0], args.poses, replace=False)].sum(0), criterion))
            for _ in range(100)
        )
        v = ours.steps["exchanged"]
        if criterion == "D":  # ratio of covariance volumes per parameter: det^(1/k)
            ratio_dm, ratio_r = np.exp((v - v_dm) / k), np.exp((v - v_rand) / k)
            what = "det(cov)^(1/k) DetMax / caldoe"
        elif criterion == "A":
            ratio_dm, ratio_r = v_dm / v, v_rand / v  # both negative: trace ratio
            what = "trace(cov) DetMax / caldoe"
        else:
            ratio_dm, ratio_r = v / v_dm, v / v_rand
            what = "max eig(cov) DetMax / caldoe"
        print(
            f"  {criterion}: caldoe {v:.5g} ({t_ours:.1f} s, bound {ours.relaxation.bound:.5g}), "
            f"DetMax {v_dm:.5g} ({t_dm:.1f} s), best of 100 random {v_rand:.5g}"
        )
        print(f"     {what}: {ratio_dm:.4f}; random / caldoe: {ratio_r:.3f}")


if __name__ == "__main__":
    main()
