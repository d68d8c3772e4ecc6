"""Station placement at lab scale, against random layouts and a grid at the same time.

4 levelled AT960 trackers, each in its own floor region round a robot cell, 200 SMR
positions, 3 obstacle boxes (the robot's base, a column, a fixture), the reliability floors
on (r >= 0.05, distance MDB <= 0.2 mm).  caldoe's multistart Ipopt (the ``network_design``
study's engine, every answer re-checked) against two baselines that use the network's own
pre-analysis to judge each layout:

* the best of 1,000 random layouts (uniform in the regions) that see every target from two
  stations and meet the floors;
* a grid over the stations' positions, one station at a time round the best random layout
  of the first seconds, for as long as caldoe took.

Printed: each one's time and worst-target semi-axis, and the objective ratios (baseline
over caldoe: above 1 means caldoe's layout is better).  Then how flat the problem is: the
random layouts' quantiles, and what moving every station a given distance from caldoe's
layout (random directions, kept in the regions) costs, as the median ratio to the optimum;
and the best layout a much longer search finds (``--deep`` starts from the best random
layouts and as many screened ones): how far below the best random layout any is.

    .venv/bin/python bench/network_design.py [--targets 200] [--random 1000] [--starts 4]
        [--deep 16]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.network_design.plan import placement
from caldoe.optim.network_design.sight import visible
from caldoe.optim.network_design.solve import check, design
from caldoe.optim.network_design.study import plan_from

AT960 = {
    "kind": "laser_tracker",
    "transverse_mpe": {"a_mm": 0.015, "b_ppm": 6.0},
    "distance": {"a_mm": 0.010, "b_ppm": 0.3},
    "mpe_reading": "typical_half",
    "distance_reading": "typical_half",
    "min_range_mm": 1500,
    "max_range_mm": 12000,
}


def request(n_targets: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    r = rng.uniform(500, 1600, n_targets)
    a = rng.uniform(0, 2 * np.pi, n_targets)
    z = rng.uniform(0, 1600, n_targets)
    pts = np.c_[2500 + r * np.cos(a), 2500 + r * np.sin(a), z]
    regions = [
        ("S1", (-2000, 0), (500, 5000)),
        ("S2", (4500, 0), (7000, 5000)),
        ("S3", (0, 4500), (5000, 7000)),
        ("S4", (0, -2000), (5000, 500)),
    ]
    return {
        "study": "network_design",
        "instruments": {"AT960": AT960},
        "stations": [
            {
                "name": name,
                "instrument": "AT960",
                "X": (lo[0] + hi[0]) / 2,
                "Y": (lo[1] + hi[1]) / 2,
                "Z": 0.0,
                "region": {"min": list(lo), "max": list(hi)},
            }
            for name, lo, hi in regions
        ],
        "targets": [
            {"name": f"P{i}", "X": float(p[0]), "Y": float(p[1]), "Z": float(p[2])}
            for i, p in enumerate(pts)
        ],
        "obstacles": [
            {"name": "robot base", "min": [2200, 2200, -700], "max": [2800, 2800, 600]},
            {"name": "column", "min": [-300, 4700, -700], "max": [100, 5100, 3000]},
            {"name": "fixture", "min": [3900, 900, -700], "max": [4500, 1500, 300]},
        ],
        "datum": {"kind": "free"},
        "floors": {"r_min": 0.05, "mdb_mm": 0.2},
    }


def judged(plan, pos: np.ndarray) -> float | None:  # type: ignore[no-untyped-def]
    """The layout's worst semi-axis (mm) by the network's own pre-analysis, or None when it
    is infeasible (a target seen by fewer than two stations, or a floor not met)."""
    on = visible(plan, pos)
    if on.sum(axis=0).min() < 2:
        return None
    try:
        c = check(plan, pos, on)
    except InvalidInput:
        return None
    return None if c.violations else c.objective


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--random", type=int, default=1000)
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--deep", type=int, default=16, help="0: no longer search")
    args = ap.parse_args()
    plan = plan_from(request(args.targets))
    pm = placement(plan)

    t0 = time.perf_counter()
    result = design(plan, {"starts": args.starts})
    t_caldoe = time.perf_counter() - t0
    if result.best is None:
        raise SystemExit(
            "caldoe found no feasible layout: " + str([r.message for r in result.runs])
        )
    ours = float(result.best.objective)  # type: ignore[arg-type]

    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    best_random, feasible = np.inf, 0
    first = None
    values, layouts = [], []
    for i in range(args.random):
        x = pm.lower + rng.random(pm.lower.size) * (pm.upper - pm.lower)
        v = judged(plan, pm.positions(x))
        if v is not None:
            feasible += 1
            values.append(v)
            layouts.append(x)
            if v < best_random:
                best_random, first = v, x
        if i == 49:
            seed_layout = first
    t_random = time.perf_counter() - t0

    # a grid search at caldoe's time: each station in turn over a 5 x 5 grid round where it
    # stands, the step halved after a sweep that finds nothing better
    t0 = time.perf_counter()
    x = (seed_layout if seed_layout is not None else first).copy()  # type: ignore[union-attr]
    best_grid = judged(plan, pm.positions(x)) or np.inf
    step = (pm.upper - pm.lower) / 4
    evaluated = 0
    while time.perf_counter() - t0 < t_caldoe:
        improved = False
        for s in range(0, pm.lower.size, 2):  # (X, Y) of one station
            for dx, dy in itertools.product((-2, -1, 0, 1, 2), repeat=2):
                if time.perf_counter() - t0 >= t_caldoe:
                    break
                y = x.copy()
                y[s] = np.clip(y[s] + dx * step[s] / 2, pm.lower[s], pm.upper[s])
                y[s + 1] = np.clip(
                    y[s + 1] + dy * step[s + 1] / 2, pm.lower[s + 1], pm.upper[s + 1]
                )
                v = judged(plan, pm.positions(y))
                evaluated += 1
                if v is not None and v < best_grid:
                    best_grid, x, improved = v, y, True
        if not improved:
            step = step / 2
    t_grid = time.perf_counter() - t0

    n_obs = int(visible(plan, result.best.positions).sum()) * 3  # type: ignore[arg-type]
    print(
        f"{len(plan.stations)} trackers, {len(plan.targets)} targets, {len(plan.boxes)} boxes, "
        f"floors r >= 0.05 and MDB_d <= 0.2 mm; {n_obs} readings at the optimum"
    )
    print(
        f"caldoe multistart Ipopt ({args.starts} starts):  {t_caldoe:7.2f} s   worst semi-axis "
        f"{1000 * ours:6.2f} um"
    )
    print(
        f"best of {args.random} random layouts ({feasible} feasible): {t_random:7.2f} s   "
        f"{1000 * best_random:6.2f} um   ratio {best_random / ours:5.2f}"
    )
    print(
        f"grid round the best early random layout ({evaluated} layouts): {t_grid:7.2f} s   "
        f"{1000 * best_grid:6.2f} um   ratio {best_grid / ours:5.2f}"
    )
    for r in result.runs:
        print(
            f"  start {r.start}: {r.status:13s} {r.iterations:4d} iterations "
            f"{r.time_s:6.2f} s  {'' if r.objective is None else f'{1000 * r.objective:.2f} um'}"
            f"  {r.message[:70]}"
        )
    q = np.quantile(values, [0.0, 0.1, 0.5]) / ours
    print(
        f"how flat: the random layouts' best, 10 % and median are {q[0]:.2f}, {q[1]:.2f} and "
        f"{q[2]:.2f} times the optimum"
    )
    x_best = pm.variables(result.best.positions)  # type: ignore[arg-type]
    moved = []
    for radius in (0.25, 0.5, 1.0):  # metres, every station at once
        ratios = []
        for _ in range(40):
            step = rng.normal(size=x_best.size)
            step *= radius / np.linalg.norm(step) * np.sqrt(len(plan.stations))
            v = judged(plan, pm.positions(np.clip(x_best + step, pm.lower, pm.upper)))
            if v is not None:
                ratios.append(v / ours)
        moved.append(f"{radius:g} m: {np.median(ratios):.2f} ({len(ratios)} of 40 feasible)")
    print("  every station moved " + "; ".join(moved))
    if args.deep:
        seeds = tuple(layouts[i] for i in np.argsort(values)[: args.deep])
        t0 = time.perf_counter()
        deep = design(plan, {"starts": args.deep, "seed": 5}, seeds=seeds)
        if deep.best is not None:
            print(
                f"  a longer search ({args.deep} starts from the best random layouts and "
                f"{args.deep} screened, {time.perf_counter() - t0:.0f} s): "
                f"{1000 * deep.best.objective:.2f} um, "  # type: ignore[operator]
                f"the best random layout {best_random / deep.best.objective:.2f} times it"  # type: ignore[operator]
            )


if __name__ == "__main__":
    main()
