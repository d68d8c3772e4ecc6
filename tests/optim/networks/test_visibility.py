"""Lines of sight against an independent check, and the planned layout reading only what
each station can see."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.study import run
from caldoe.optim.networks.visibility import Box, Sight, hidden_reasons, segments_through_box

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def _brute_force(start: np.ndarray, end: np.ndarray, box: Box) -> bool:
    """Sample the segment densely: does a point strictly inside the box lie on it?"""
    lo, hi = np.array(box.lower), np.array(box.upper)
    if np.all((start >= lo) & (start <= hi)) or np.all((end >= lo) & (end <= hi)):
        return False
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    pts = start + t * (end - start)
    return bool(np.any(np.all((pts > lo) & (pts < hi), axis=1)))


def test_the_slab_method_agrees_with_dense_sampling() -> None:
    rng = np.random.default_rng(0)
    box = Box("robot", (-300.0, -200.0, -500.0), (400.0, 300.0, 800.0))
    starts = rng.uniform(-3000, 3000, (400, 3))
    ends = rng.uniform(-3000, 3000, (400, 3))
    ends[:50] = rng.uniform(-250, 350, (50, 3))  # some ends inside the box
    ends[50:60] = starts[50:60] + np.array([1.0, 0.0, 0.0]) * 500  # axis-parallel
    fast = segments_through_box(starts, ends, box)
    slow = np.array([_brute_force(s, e, box) for s, e in zip(starts, ends)])
    # dense sampling can only miss a segment grazing a corner: both ways must agree here
    assert fast.sum() > 20
    np.testing.assert_array_equal(fast, slow)


def test_range_and_the_smrs_acceptance_angle() -> None:
    station = np.zeros(3)
    points = np.array([[500.0, 0, 0], [3000.0, 0, 0], [20000.0, 0, 0], [3000.0, 0, 0]])
    normals = [None, (-1.0, 0.0, 0.0), None, (0.0, 1.0, 0.0)]  # the last faces sideways
    reasons = hidden_reasons(station, points, normals, Sight(1000.0, 10000.0, 30.0), ())
    assert "minimum range" in reasons[0]
    assert reasons[1] is None
    assert "maximum range" in reasons[2]
    assert "90 deg off its nest's axis" in reasons[3]


def test_a_planned_layout_reads_only_what_each_station_can_see() -> None:
    """An obstacle between S1 and the cell: S1 reads none of the targets behind it, the
    hidden pairs are listed with the obstacle's name, and the network still solves."""
    body = json.loads((EXAMPLES / "network_tracker.json").read_text())
    open_answer = run(body)
    body["obstacles"] = [{"name": "cabinet", "min": [800, 1400, -1000], "max": [1200, 4000, 3000]}]
    answer = run(body)
    hidden = [h for h in answer["hidden"] if h["station"] == "S1"]
    assert hidden and all("cabinet" in h["reason"] for h in hidden)
    read = {(o["station"], o["target"]) for o in answer["observations"]}
    assert not read & {(h["station"], h["target"]) for h in hidden}
    box = Box("cabinet", (800, 1400, -1000), (1200, 4000, 3000))
    s1 = np.zeros(3)
    for o in answer["observations"]:
        if o["station"] == "S1":
            t = next(x for x in answer["targets"] if x["name"] == o["target"])
            end = np.array([[t["X"], t["Y"], t["Z"]]])
            assert not segments_through_box(s1[None, :], end, box)[0]
    assert len(answer["observations"]) < len(open_answer["observations"])


def test_a_measured_reading_through_an_obstacle_is_warned_of_and_a_bad_box_refused() -> None:
    body = json.loads((EXAMPLES / "network_theodolites.json").read_text())
    body["obstacles"] = [{"name": "pillar", "min": [300, 600, -100], "max": [500, 800, 500]}]
    answer = run(body)
    assert any("pillar" in w for w in answer["warnings"])
    body["obstacles"] = [{"name": "flat", "min": [0, 0, 0], "max": [1, 1, 0]}]
    with pytest.raises(InvalidInput) as info:
        run(body)
    assert info.value.field == "obstacles.0.max"
