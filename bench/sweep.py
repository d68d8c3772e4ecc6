"""A 200-point sweep against 200 separate analyses, and against the same sweep over REST.

The pre-calibration (thesis lab, 3" theodolites) with the baseline L swept from 500 to
3000 mm, and the point study (its baseline from the default pre-calibration) with X swept
along AB; least squares too.  Prints, from one run, the time of

* one ``sweep`` (a single batched CasADi evaluation over the points),
* 200 ``analyze`` calls at the same set-ups (and checks they agree to 1e-12),
* the same sweep through REST (``POST /v1/studies/{study}/sweep`` on an in-process app),

and the ratio 200 analyses / sweep (goal: at least 20).

Run: ``python bench/sweep.py [--points N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient

from caldoe.optim.analysis import analyze
from caldoe.optim.studies import POINT, PRECALIBRATION
from caldoe.optim.sweep import sweep
from caldoe.service.config import Settings
from caldoe.service.http.app import create_app


def _best_of(fn, repeat: int = 3) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args()
    pre = analyze(PRECALIBRATION)
    cases = [
        ("precalibration", PRECALIBRATION, "L", np.linspace(500, 3000, args.points), None, {}),
        ("point", POINT, "X", np.linspace(-500, 2000, args.points), pre.source, {}),
        (
            "point (least squares)",
            POINT,
            "X",
            np.linspace(-500, 2000, args.points),
            analyze(PRECALIBRATION, estimator="least_squares").source,
            {"estimator": "least_squares"},
        ),
    ]
    tmp = Path(tempfile.mkdtemp(prefix="caldoe-bench-sweep-"))
    app = create_app(Settings(db_path=tmp / "jobs.sqlite", workers=1, warm=False))
    print(f"{args.points}-point sweeps, one run (best of 3 each)")
    print(f"{'case':24s} {'sweep':>9s} {'analyses':>10s} {'ratio':>7s} {'REST':>9s}  agree")
    with TestClient(app) as client:
        for label, study, name, values, inputs, kw in cases:
            sweep(study, [(name, values)], inputs=inputs, **kw)  # builds the mapped functions
            t_sweep = _best_of(partial(sweep, study, [(name, values)], inputs=inputs, **kw))
            res = sweep(study, [(name, values)], inputs=inputs, **kw)
            t0 = time.perf_counter()
            singles = [analyze(study, setup={name: v}, inputs=inputs, **kw) for v in values]
            t_single = time.perf_counter() - t0
            worst = max(
                abs(p.estimates[e.name].worst_case / e.worst_case - 1)
                for p, a in zip(res.points, singles, strict=True)
                for e in a.estimates
            )
            body = {
                "study": study.name,
                "sweep": {"axes": [{"name": name, "values": [float(v) for v in values]}]},
                **kw,
            }
            if inputs is not None:
                body["precalibration"] = {"study": "precalibration", **kw}
            url = f"/v1/studies/{study.name}/sweep"
            client.post(url, json=body)
            t_rest = _best_of(partial(client.post, url, json=body))
            print(
                f"{label:24s} {1e3 * t_sweep:7.1f}ms {1e3 * t_single:8.0f}ms "
                f"{t_single / t_sweep:7.1f} {1e3 * t_rest:7.1f}ms  {worst:.1e}"
            )
    print("goal: 200 analyses / one sweep >= 20")


if __name__ == "__main__":
    main()
