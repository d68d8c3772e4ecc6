"""A real robot calibrated end to end: the Barrett WAM's laser-tracker measurements
(``../shared/data/wam/``, MIT licence; the same files in caldoe's format in examples/wam).

Prints, each measured in this run:

* the hold-out mean error (20 random poses never identified from) before calibration, with
  the geometry only, with joint compliance (diagonal), with compliance and first-harmonic
  transmission errors, and with a full (symmetric) compliance matrix and transmission errors
  (the example's model; also without snooping, and weighted by the tracker's MPE); beside each,
  its 5-fold cross-validation error over the 215 grid poses (what to choose a model by:
  the hold-out is for judging, not choosing).  The dataset's authors: 17.77 mm
  uncalibrated, 2.92 mm with their kinematic + neural-network hybrid;
* 20, 30 and 50 poses chosen from the grid by each criterion (D, prediction, coverage),
  the geometry identified from those alone, against 100 random subsets of the same size:
  the hold-out error, the random subsets' median and 25th percentile, and the percentile rank;
* the time of the whole calibration of 215 poses, CSV text to report (goal <= 2 s).

Run: ``.venv/bin/python bench/real_robot.py`` (about two minutes).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from caldoe.optim.robotcal import study
from caldoe.service.report.calibration_report import report_html

WAM = Path(__file__).resolve().parents[1] / "examples" / "wam"
#: The dataset as published (x_t + x_dif is the measured point): examples/wam must be it.
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "wam"


def same_as_published() -> None:
    """examples/wam's CSVs are the published files' measured points and joint readings."""
    if not SHARED.is_dir():
        print(f"({SHARED} is not here: the examples are taken as they are)")
        return
    for published, ours in (("grid.csv", "grid.csv"), ("random.csv", "holdout.csv")):
        raw = np.genfromtxt(SHARED / published, delimiter=",", names=True)
        mine = study.read_poses((WAM / ours).read_text())
        xyz = np.column_stack([raw[f"{a}_t"] + raw[f"{a}_dif"] for a in "xyz"])
        q = np.radians(np.column_stack([raw[f"joint_{i}"] for i in range(1, 8)]))
        assert np.allclose(mine.xyz, xyz, atol=1e-9) and np.allclose(mine.q, q, atol=1e-12)
    print(f"examples/wam holds {SHARED}'s measurements (x_t + x_dif), unchanged")


def _request(**change: object) -> dict:
    req = json.loads((WAM / "robot.json").read_text())
    req["poses_csv"] = (WAM / "grid.csv").read_text()
    req["holdout_csv"] = (WAM / "holdout.csv").read_text()
    req.update(change)
    return req


def models() -> None:
    print("model                                   holdout mean mm   5-fold CV mean mm")
    variants = [
        ("geometry only", {"compliance": "none", "transmission": None}),
        ("+ joint compliance (diagonal)", {"compliance": "diagonal", "transmission": None}),
        ("+ diagonal compliance + transmission", {"compliance": "diagonal"}),
        ("+ full compliance matrix + transmission", {}),
        ("  the same without data snooping", {"snooping": False}),
        ("  the same, tracker MPE weighting", {"weighting": "instrument"}),
    ]
    before = None
    for label, change in variants:
        a = study.run(_request(validation={"kfold": 5}, **change))
        hold = a["validation"]["holdout"]
        before = hold["before"]["mean_mm"]
        cv = a["validation"]["kfold"]["after"]["mean_mm"]
        print(f"{label:40s} {hold['after']['mean_mm']:10.3f} {cv:18.3f}")
    print(f"{'before calibration (nominal model)':40s} {before:10.3f}")
    print("authors' hybrid (kinematic + neural network): 2.92 mm; uncalibrated 17.77 mm")


def _holdout_error(model, data, hold, candidates, rows, request) -> float:
    fit = study.calibrate(model, data.subset(np.asarray(rows)), candidates, request)
    return float(np.linalg.norm(hold.xyz - model.points(hold.q, hold.target, fit.p), axis=1).mean())


def designs(random_subsets: int = 100) -> None:
    # the geometry (29 identifiable parameters): 20 poses give 60 coordinates, too few for
    # the example's 60-parameter model with compliance and transmission terms
    req = _request(snooping=False, compliance="none", transmission=None)
    poses = study.read_poses(req["poses_csv"])
    model = study.model_from(req, ["SMR"])
    candidates = study.candidates_of(req, model)
    data, _ = study._data(req, poses, model, "poses_csv")
    hold, _ = study._data(req, study.read_poses(req["holdout_csv"]), model, "holdout_csv")
    rng = np.random.default_rng(0)
    print("\nposes chosen from the 216 grid poses, the geometry identified from them alone")
    print("count  criterion    holdout mm  random median  random 25th pct  percentile rank")
    for count in (20, 30, 50):
        rand = np.array(
            [
                _holdout_error(
                    model, data, hold, candidates, rng.choice(len(poses), count, replace=False), req
                )
                for _ in range(random_subsets)
            ]
        )
        for criterion in ("D", "prediction", "coverage"):
            sel = study._select(
                {"count": count, "criterion": criterion}, model, data, candidates, req
            )
            err = _holdout_error(model, data, hold, candidates, sel["rows"], req)
            rank = 100.0 * np.mean(rand < err)
            print(
                f"{count:5d}  {criterion:10s} {err:11.3f} {np.median(rand):14.3f} "
                f"{np.percentile(rand, 25):16.3f} {rank:15.0f}"
            )


def timing() -> None:
    req = _request(validation={"kfold": 0, "tolerance_mm": 5.0})
    t0 = time.perf_counter()
    answer = study.run(req)
    report = report_html(answer)
    elapsed = time.perf_counter() - t0
    print(
        f"\n215 poses, CSV text to report ({len(report) // 1024} kB HTML, URDF, DH table): "
        f"{elapsed:.2f} s (goal <= 2 s); with 5-fold cross-validation add about 1 s"
    )


if __name__ == "__main__":
    same_as_published()
    models()
    designs()
    timing()
