"""Forward kinematics and Jacobians per second for the thesis's PUMA 560, in one run.

caldoe's CasADi functions evaluated on many poses at once (``Robot.fk_many`` and the mapped
Jacobian) against a plain numpy loop over poses that multiplies the six DH matrices.

Run: ``python bench/kinematics.py [--poses N]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from optim.fastcall import evaluate_rows
from optim.kinematics import preset


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=100_000)
    args = ap.parse_args()
    puma = preset("puma560_thesis")
    rng = np.random.default_rng(0)
    qs = rng.uniform(-math.pi, math.pi, (args.poses, 6))
    p = puma.nominal_parameters
    puma.fk_many(qs[:10])  # build the maps once
    t0 = time.perf_counter()
    ours = puma.fk_many(qs)
    t_fk = time.perf_counter() - t0
    jac = puma.functions["jacobian"]
    evaluate_rows(jac, qs[:10], np.tile(p, (10, 1)))
    t0 = time.perf_counter()
    evaluate_rows(jac, qs, np.tile(p, (qs.shape[0], 1)))
    t_jac = time.perf_counter() - t0
    n_loop = min(args.poses, 20_000)
    t0 = time.perf_counter()
    loop = np.empty((n_loop, 3))
    for i in range(n_loop):
        t = puma.base.copy()
        for j, link in enumerate(puma.links):
            t = t @ _dh(link.theta + qs[i, j], link.d, link.a, link.alpha)
        loop[i] = (t @ puma.tool)[:3, 3]
    t_loop = (time.perf_counter() - t0) * args.poses / n_loop
    assert np.allclose(loop, ours[:n_loop], atol=1e-9)
    print(f"PUMA 560 (thesis), {args.poses} random poses")
    print(f"  forward kinematics, CasADi vectorized  {args.poses / t_fk:12.0f} poses/s")
    print(f"  Jacobians, CasADi vectorized           {args.poses / t_jac:12.0f} poses/s")
    print(f"  forward kinematics, numpy loop         {args.poses / t_loop:12.0f} poses/s")
    print(f"  ratio vectorized / loop                {t_loop / t_fk:12.1f}")


if __name__ == "__main__":
    main()
