"""Instrument and target heights (issue 41 item 4): a levelled total station over a
monument, its readings of prisms on poles, adjusted exactly from perfect readings computed
here by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.networks.study import run
from tests.optim.networks.nets import TOTAL_STATION

MARKS = {"M1": (0.0, 0.0, 100.0), "M2": (5000.0, 0.0, 160.0)}  # the two monuments
HI = {"M1": 1550.0, "M2": 1480.0}  # instrument heights above them
TARGETS = {
    "P1": (2500.0, 3000.0, 40.0),
    "P2": (1200.0, -2500.0, 250.0),
    "P3": (4000.0, 2000.0, 0.0),
}
HT = {"P1": 1300.0, "P2": 2000.0, "P3": 1500.0}  # prism-pole heights
KAPPA = {"M1": 10.0, "M2": 200.0}  # degrees: each circle's zero, counter-clockwise from +X


def _readings(station: str, target: str) -> dict[str, float]:
    """Hz (clockwise from the circle's zero), V (zenith angle), D, by hand."""
    sx, sy, sz = MARKS[station]
    px, py, pz = TARGETS[target]
    dx, dy, dz = px - sx, py - sy, (pz + HT[target]) - (sz + HI[station])
    k = math.radians(KAPPA[station])
    ex, ey = math.cos(k) * dx + math.sin(k) * dy, -math.sin(k) * dx + math.cos(k) * dy
    return {
        "hz": math.degrees(math.atan2(-ey, ex)) % 360.0,
        "v": math.degrees(math.atan2(math.hypot(dx, dy), dz)),
        "d": math.sqrt(dx * dx + dy * dy + dz * dz),
    }


def _request(approximate: dict[str, tuple[float, float, float]]) -> dict:
    observations = []
    for s in MARKS:
        for t in TARGETS:
            for kind, value in _readings(s, t).items():
                observations.append(
                    {
                        "station": s,
                        "target": t,
                        "kind": kind,
                        "value": value,
                        "target_height_mm": HT[t],
                    }
                )
    return {
        "mode": "adjustment",
        "instruments": {"TS": TOTAL_STATION},
        "stations": [
            {
                "name": s,
                "instrument": "TS",
                "X": x,
                "Y": y,
                "Z": z,
                "kappa": KAPPA[s],
                "fixed": True,
                "instrument_height_mm": HI[s],
            }
            for s, (x, y, z) in MARKS.items()
        ],
        "targets": [{"name": t, "X": p[0], "Y": p[1], "Z": p[2]} for t, p in approximate.items()],
        "observations": observations,
        "snooping": False,
    }


def test_perfect_readings_over_monuments_give_the_marks_back() -> None:
    rough = {t: (x + 40.0, y - 25.0, z + 300.0) for t, (x, y, z) in TARGETS.items()}
    out = run(_request(rough))
    assert out["status"] == "converged"
    got = {t["name"]: (t["X"], t["Y"], t["Z"]) for t in out["targets"]}
    for name, mark in TARGETS.items():
        assert got[name] == pytest.approx(mark, abs=1e-6), name
    stations = {s["name"]: s for s in out["stations"]}
    assert stations["M1"]["Z"] == pytest.approx(100.0 + 1550.0)  # the centre, hi above
    assert max(abs(o["residual"]) for o in out["observations"]) < 1e-6


def test_a_forgotten_target_height_shows_as_a_height_error() -> None:
    """Without its pole height the adjustment puts each mark where its prism is."""
    req = _request(TARGETS)
    for o in req["observations"]:
        o.pop("target_height_mm")
    out = run(req)
    got = {t["name"]: t["Z"] for t in out["targets"]}
    for name, (_, _, z) in TARGETS.items():
        assert got[name] == pytest.approx(z + HT[name], abs=1e-6)
    assert np.isfinite(out["global_test"]["omega"])
