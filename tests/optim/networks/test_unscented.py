"""The unscented pre-analysis beside the linear one and the Monte Carlo check (issue 41
item 7): all three agree where linearisation holds; where it does not (two theodolites
100 mm apart intersecting a point 2 m away, steep and short of baseline, read to 2000"),
the unscented and the Monte Carlo ones both see the depth error the linear one misses."""

from __future__ import annotations

import pytest

from caldoe.optim.networks.study import run
from caldoe.schemas.network import NetworkRequest, NetworkResponse


def _pair(arcsec: float) -> dict:
    theodolite = {
        "kind": "theodolite",
        "hz_arcsec": arcsec,
        "v_arcsec": arcsec,
        "distribution": "normal",
    }
    return {
        "mode": "pre_analysis",
        "instruments": {"T": theodolite},
        "stations": [
            {"name": "A", "instrument": "T", "X": 0, "Y": 0, "Z": 0, "fixed": True},
            {"name": "B", "instrument": "T", "X": 100, "Y": 0, "Z": 0, "fixed": True},
        ],
        "targets": [{"name": "P", "X": 50, "Y": 2000, "Z": 300}],
        "unscented": True,
        "monte_carlo": {"samples": 600, "seed": 3},
    }


def test_the_three_agree_where_the_model_is_linear_enough() -> None:
    request = NetworkRequest.model_validate(_pair(1.0)).model_dump()
    out = run(request)
    NetworkResponse.model_validate(out)  # the answer is what the wire contract says
    ut, mc = out["unscented"]["targets"][0], out["monte_carlo"]["targets"][0]
    assert out["unscented"]["planned"] == 2 * 4 + 1 == out["unscented"]["sigma_points"]
    assert ut["sigma_mm"] == pytest.approx(ut["predicted_mm"], rel=1e-4)
    assert mc["sigma_mm"] == pytest.approx(ut["predicted_mm"], rel=0.1)


def test_where_it_bends_the_unscented_and_monte_carlo_see_more_than_the_linear() -> None:
    out = run(_pair(2000.0))
    ut, mc = out["unscented"]["targets"][0], out["monte_carlo"]["targets"][0]
    linear_depth = ut["predicted_mm"][1]  # Y: the intersection's depth
    assert ut["sigma_mm"][1] > 1.15 * linear_depth
    assert mc["sigma_mm"][1] > 1.15 * linear_depth
    assert abs(ut["bias_mm"][1]) > 10.0  # the bending model's mean moves too
