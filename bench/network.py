"""Network adjustment and pre-analysis at lab scale, against a dense normal-equation baseline.

6 levelled tracker stations around 1,000 targets, every station seeing every target
(Hz, V, D): 18,000 observations and 3,000 + 24 unknowns, plus 2 scale bars.  caldoe solves
the normal equations by blocks (:mod:`optim.networks.normals`); the baseline forms the
dense design matrix, ``N = A^T W A`` and ``N^-1`` with numpy, as a straightforward
implementation would.  Printed: both times, the ratio, and the peak memory of caldoe's runs.

    .venv/bin/python bench/network.py [--targets 1000] [--stations 6]
"""

from __future__ import annotations

import argparse
import resource
import time
from dataclasses import replace

import numpy as np

from caldoe.optim.instruments.polar import at960
from caldoe.optim.networks.adjustment import solve
from caldoe.optim.networks.layout import bounds, layout_of, linearize
from caldoe.optim.networks.model import Network, Observation, ScaleBar, Station, Target
from caldoe.optim.networks.reliability import SignificanceLevels, reliability, worst_cases

TRACKER = at960("typical_half")


def network(n_targets: int, n_stations: int, seed: int = 0) -> Network:
    rng = np.random.default_rng(seed)
    stations = []
    for k in range(n_stations):
        a = 2 * np.pi * k / n_stations
        fixed = frozenset({"X", "Y", "Z", "omega", "phi", "kappa"}) if k == 0 else None
        pose = (6000 * np.cos(a), 6000 * np.sin(a), 200.0 * (k % 2), 0.0, 0.0, a + 2.5)
        stations.append(Station(f"S{k + 1}", TRACKER, pose, *([fixed] if fixed else [])))
    pts = rng.uniform([-3000, -3000, -800], [3000, 3000, 1500], (n_targets, 3))
    targets = tuple(Target(f"T{i}", tuple(p)) for i, p in enumerate(pts))
    obs = tuple(
        Observation(s.name, t.name, kind)
        for s in stations
        for t in targets
        for kind in ("hz", "v", "d")
    )
    bars = (ScaleBar("B1", "T0", "T1", 0.003), ScaleBar("B2", "T2", "T3", 0.003))
    return Network(tuple(stations), targets, obs, bars)


def measured(net: Network, rng: np.random.Generator) -> Network:
    base = solve(net)
    lay = layout_of(net)
    exact = linearize(net, lay, net.station_poses(), net.target_positions()).computed
    values = exact + rng.standard_normal(exact.size) * base.std
    n = len(net.observations)
    obs = tuple(replace(o, value=float(values[i])) for i, o in enumerate(net.observations))
    bars = tuple(replace(b, length_mm=float(values[n + j])) for j, b in enumerate(net.scale_bars))
    targets = tuple(
        replace(t, position=tuple(np.array(t.position) + rng.normal(0, 1.0, 3)))
        for t in net.targets
    )
    return replace(net, observations=obs, scale_bars=bars, targets=targets)


def dense_baseline(net: Network) -> float:
    """Seconds to form the dense ``A``, ``N = A^T W A``, invert it and read every
    observation's ``a_i Q a_i^T`` (the redundancy numbers), at the planned layout."""
    t0 = time.perf_counter()
    sol = solve(net)  # the linearization; its block solve is not what is timed below
    t_lin = time.perf_counter() - t0
    rows, lay = sol.rows, sol.layout
    t0 = time.perf_counter()
    nb = 3 * lay.n_blocks
    a = np.zeros((rows.computed.size, lay.n_unknowns))
    a[:, nb:] = rows.a_small
    has = np.flatnonzero(rows.block >= 0)
    for c in range(3):
        a[has, 3 * rows.block[has] + c] = rows.a_block[has, c]
    aw = a / sol.std[:, None]
    q = np.linalg.inv(aw.T @ aw)
    r = 1.0 - np.sum((aw @ q) * aw, axis=1)  # BLAS: the fair dense way
    assert r.min() > -1e-6
    return time.perf_counter() - t0 + t_lin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--stations", type=int, default=6)
    args = ap.parse_args()
    net = network(args.targets, args.stations)
    solve(net)  # build the CasADi function once
    meas = measured(net, np.random.default_rng(1))
    n_obs = len(net.observations) + len(net.scale_bars)
    print(f"{args.stations} stations, {args.targets} targets: {n_obs} observations")

    t0 = time.perf_counter()
    sol = solve(meas)
    t_adjust = time.perf_counter() - t0
    print(
        f"adjustment: {t_adjust:.3f} s, {sol.iterations} iterations, {sol.layout.n_unknowns} "
        f"unknowns (goal <= 1 s)"
    )

    t0 = time.perf_counter()
    pre = solve(net)
    rel = reliability(pre, SignificanceLevels())
    cov = pre.factored.target_covariances()
    worst = worst_cases(pre, bounds(pre.net, pre.rows, pre.std))
    t_pre = time.perf_counter() - t0
    print(
        "pre-analysis (covariances, redundancy, MDB, external reliability, worst cases): "
        f"{t_pre:.3f} s "
        f"(goal <= 2 s); sum r = {rel.redundancy.sum():.6f} = n - u = {pre.dof}; "
        f"{cov.shape[0]} 3x3 covariances, {worst.shape[0]} targets' worst cases"
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory so far: {peak:.0f} MB (goal < 1024 MB)")

    t_dense = dense_baseline(net)
    print(f"dense numpy baseline (A, N, N^-1, redundancy): {t_dense:.3f} s")
    print(f"ratio dense / caldoe pre-analysis: {t_dense / t_pre:.1f}")
    print(
        f"ratio dense / caldoe adjustment (one dense solve vs the whole adjustment): "
        f"{t_dense / t_adjust:.1f}"
    )


if __name__ == "__main__":
    main()
