"""Pose design with a laser tracker measuring the tool: its point covariance against
simulation, the refinement's symbolic covariance against the numeric one, a pose the
tracker cannot see never chosen, and the tracker's weighting against equal weights."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import linprog

from caldoe.examples import FOLDER as EXAMPLES
from caldoe.optim.calibration.inputs import model_from, tracker_from
from caldoe.optim.calibration.pose_design import run


def _request() -> dict:
    return json.loads((EXAMPLES / "pose_design_tracker.json").read_text())


def test_the_trackers_point_covariance_is_its_simulated_spread() -> None:
    """20,000 simulated readings of three points (each reading normal with its standard
    uncertainty, turned back into a point exactly): the sample covariance within 3 % of
    J^-1 diag(sigma^2) J^-T on every axis's variance."""
    tracker = tracker_from(_request())
    pts = np.array([[1500.0, 2000.0, 300.0], [300.0, 3000.0, -400.0], [2500.0, 1200.0, 800.0]])
    sim = tracker.simulate(pts, np.random.default_rng(2), 20_000)
    predicted = tracker.covariances(pts)
    for i in range(len(pts)):
        sample = np.cov(sim[:, i, :].T)
        np.testing.assert_allclose(np.diag(sample), np.diag(predicted[i]), rtol=0.03)
        assert np.all(np.abs(sim[:, i, :].mean(axis=0) - pts[i]) < 5e-4)  # unbiased, mm


def test_the_refinements_symbolic_covariance_is_the_numeric_one() -> None:
    tracker = tracker_from(_request())
    p = ca.SX.sym("p", 3)
    f = ca.Function("cov", [p], [tracker.symbolic_covariance(p)])
    for point in ([1500.0, 2000.0, 300.0], [300.0, 3000.0, -400.0]):
        np.testing.assert_allclose(
            np.array(f(point)), tracker.covariances(np.array([point]))[0], rtol=1e-10
        )


def _meets(s: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    d = p - s
    res = linprog(
        [0.0],
        A_ub=np.concatenate([d, -d])[:, None],
        b_ub=np.concatenate([hi - s, s - lo]),
        bounds=[(0.0, 1.0)],
        method="highs",
    )
    return res.status == 0


@pytest.fixture(scope="module")
def designs() -> tuple[dict, dict, dict]:
    req = _request()
    tracked = run(req)
    equal = run({**req, "weighting": "equal"})
    return req, tracked, equal


def test_a_pose_the_tracker_cannot_see_is_never_chosen(designs: tuple[dict, dict, dict]) -> None:
    """The fixture hides part of the pool from the tracker; every chosen pose's tool point
    is within the tracker's range and elevation limits, outside the fixture, and its line
    of sight misses the fixture (a feasibility LP, not the code's slab test)."""
    req, tracked, _ = designs
    assert tracked["candidates"]["not_visible"] > 0
    spec = req["tracker"]
    s = np.array([spec["X"], spec["Y"], spec["Z"]])
    inst = spec["instrument"]
    model = model_from(req)
    joints = np.radians([p["joints"] for p in tracked["poses"]])
    points = model.positions(joints)
    np.testing.assert_allclose(points, [p["point"] for p in tracked["poses"]], atol=1e-6)
    for box in spec["obstacles"]:
        lo, hi = np.array(box["min"]), np.array(box["max"])
        for p in points:
            assert not np.all((p >= lo) & (p <= hi))  # no tool point in the fixture
            assert not _meets(s, p, lo, hi)
    dist = np.linalg.norm(points - s, axis=1)
    assert np.all(dist >= inst["min_range_mm"]) and np.all(dist <= inst["max_range_mm"])
    elevation = np.degrees(np.arcsin((points[:, 2] - s[2]) / dist))
    assert np.all(elevation >= inst["elevation_min_deg"] - 1e-9)
    assert np.all(elevation <= inst["elevation_max_deg"] + 1e-9)


def test_the_trackers_weighting_beats_equal_weights_over_the_work_envelope(
    designs: tuple[dict, dict, dict],
) -> None:
    """The same pool, the poses chosen with each pose's tracker covariance or with equal
    weights, both judged with the tracker's covariance: the calibrated robot's predicted
    position uncertainty over the task space is smaller, at its largest and in RMS."""
    _, tracked, equal = designs
    assert tracked["instrument"] == "tracker" and tracked["weighting"] == "instrument"
    mine, theirs = tracked["design"]["task_space"], equal["design"]["task_space"]
    assert mine["poses"] == theirs["poses"] == 40
    assert mine["max_mm"] < theirs["max_mm"]
    assert mine["rms_mm"] < theirs["rms_mm"]


def test_triangulation_weighting_is_refused_for_a_tracker() -> None:
    from caldoe.optim.errors import InvalidInput

    with pytest.raises(InvalidInput) as err:
        run({**_request(), "weighting": "triangulation"})
    assert err.value.field == "weighting"


def test_tracker_data_identify_the_base_to_tracker_transform_and_the_smr_offset() -> None:
    """Points a tracker measured (simulated from a robot whose base stands 4 mm and 0.05 deg
    off in the tracker's frame and whose SMR sits 0.3 mm off its nominal offset), identified
    with those nine parameters unknown, each point weighted by the tracker's covariance:
    each recovered within 4 of its predicted sigmas."""
    from caldoe.optim.calibration.identification import run as identify

    req = _request()
    tracker = tracker_from(req)
    names = ["X_c1", "Y_c1", "Z_c1", "dtheta_x", "dtheta_y", "dtheta_z", "X_t", "Y_t", "Z_t"]
    base = {k: req[k] for k in ("robot", "placement", "tool")} | {
        "parameters": names,
        "tracker": req["tracker"],
    }
    model = model_from(base)
    truth = model.nominal.copy()
    shift = np.array([4.0, -3.0, 2.0, np.radians(0.05), np.radians(-0.03), np.radians(0.05)])
    truth[:6] += shift
    truth[6:] += [0.3, -0.2, 0.25]
    rng = np.random.default_rng(9)
    cand = np.radians(rng.uniform(-150, 150, (400, 6)))
    seen = tracker.visibility(model.positions(cand, truth))
    poses = cand[seen][:30]
    points = model.positions(poses, truth)
    measured = tracker.simulate(points, rng, 1)[0]
    body = base | {"poses": np.degrees(poses).tolist(), "measured": measured.tolist()}
    out = identify(body)
    assert out["status"] == "identified"
    est = {p["name"]: p for p in out["parameters"]}
    want = dict(zip(names, truth, strict=True))
    for name in names:
        value = want[name] if not name.startswith("dtheta") else np.degrees(want[name])
        assert abs(est[name]["value"] - value) <= 4 * est[name]["std"], name


def test_the_validation_poses_stand_for_iso_9283s_points_and_are_not_calibration_poses(
    designs: tuple[dict, dict, dict],
) -> None:
    """Five poses, none a calibration pose, each seen by the tracker; P1 at the cube's centre
    and P2 .. P5 at 10 % of the diagonal plane's diagonals from its corners (checked from
    the cube's centre and side alone), each pose the nearest free candidate to its point."""
    req, tracked, _ = designs
    v = tracked["validation"]
    assert [p["name"] for p in v["points"]] == ["P1", "P2", "P3", "P4", "P5"]
    chosen = {tuple(np.round(p["joints"], 9)) for p in tracked["poses"]}
    assert not chosen & {tuple(np.round(p["joints"], 9)) for p in v["points"]}
    c, h = np.array(v["cube_centre"]), v["cube_side_mm"] / 2
    targets = np.array([p["target"] for p in v["points"]])
    np.testing.assert_allclose(targets[0], c)
    corners = c + np.array([[-h, -h, -h], [h, -h, -h], [h, h, h], [-h, h, h]])
    diagonal = np.linalg.norm(corners[2] - corners[0])
    for t in targets[1:]:
        assert min(np.linalg.norm(corners - t, axis=1)) == pytest.approx(0.1 * diagonal)
    tracker = tracker_from(req)
    points = np.array([p["point"] for p in v["points"]])
    assert tracker.visibility(points).all()
    model = model_from(req)
    np.testing.assert_allclose(
        model.positions(np.radians([p["joints"] for p in v["points"]])), points, atol=1e-6
    )


def test_the_station_and_the_poses_designed_together_never_lose_ground() -> None:
    """With a region for the tracker: the D criterion after every step is no lower than the
    step before, the last is above the first (the station moved for the better), the final
    station stands in its region and sees every chosen pose (the LP once more), and the
    task-space criterion is no worse than with the station where the request put it."""
    req = _request() | {"refine": False}
    fixed = run(req)
    req["tracker"] = req["tracker"] | {
        "region": {"min": [-500, -1500, -300], "max": [2000, 0, 300]}
    }
    out = run(req)
    sd = out["station_design"]
    values = [r["value"] for r in sd["rounds"]]
    assert sd["monotone"] and all(b >= a for a, b in zip(values, values[1:]))
    assert values[-1] > values[0]
    s = np.array(sd["station"])
    assert np.all(s >= [-500, -1500, -300]) and np.all(s <= [2000, 0, 300])
    tracker = tracker_from({"tracker": req["tracker"] | dict(zip("XYZ", s))})
    points = np.array([p["point"] for p in out["poses"]])
    assert tracker.visibility(points).all()
    for box in req["tracker"]["obstacles"]:
        lo, hi = np.array(box["min"]), np.array(box["max"])
        assert not any(_meets(s, p, lo, hi) for p in points)
    assert out["design"]["task_space"]["max_mm"] <= fixed["design"]["task_space"]["max_mm"]
