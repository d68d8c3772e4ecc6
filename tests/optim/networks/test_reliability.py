"""Reliability and the instruments' uncertainty against simulation and hand computation."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from caldoe.optim import budget
from caldoe.optim.instruments.polar import PolarInstrument
from caldoe.optim.instruments.spec_sheet import LengthTerm
from caldoe.optim.networks.adjustment import solve
from caldoe.optim.networks.model import Station
from caldoe.optim.networks.reliability import SignificanceLevels, reliability
from caldoe.optim.networks.simulation import error_laws
from caldoe.optim.networks.snooping import snoop, variance_components
from caldoe.optim.networks.study import network_from, run
from tests.optim.networks.nets import exact_readings, measured, tracker_network

SAMPLES = 2000  # simulated networks per Monte Carlo check
EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def test_baardas_lambda0_for_the_usual_levels() -> None:
    levels = SignificanceLevels()
    assert levels.k == pytest.approx(3.2905, abs=1e-4)
    assert levels.lambda0 == pytest.approx(17.07, abs=0.01)


@pytest.mark.parametrize(
    ("reading", "factor"), [("mpe_95", 1 / 1.959963984540054), ("typical_half", 0.5)]
)
def test_an_at960s_mpe_as_standard_uncertainties_by_hand(reading: str, factor: float) -> None:
    """AT960: transverse 15 um + 6 um/m, ADM 10 um + 0.3 um/m.  At 2 m: transverse MPE
    27 um, ADM 10.6 um; at 10 m: 75 um and 13 um.  The zenith angle's u is the transverse
    u over the range; the horizontal direction's over the horizontal distance."""
    at960 = PolarInstrument(
        "laser_tracker",
        transverse=LengthTerm(0.015, 0.006),
        distance=LengthTerm(0.010, 0.0003),
        mpe_reading=reading,
        distance_reading=reading,
    )
    ranges = np.array([2000.0, 10000.0])
    zenith = np.array([math.pi / 2, math.pi / 3])
    transverse_mpe = np.array([0.027, 0.075])
    adm_mpe = np.array([0.0106, 0.013])
    np.testing.assert_allclose(at960.standard("d", ranges, zenith), factor * adm_mpe, rtol=1e-12)
    u_v = factor * transverse_mpe / ranges
    np.testing.assert_allclose(at960.standard("v", ranges, zenith), u_v, rtol=1e-12)
    u_hz = u_v / np.sin(zenith)
    np.testing.assert_allclose(at960.standard("hz", ranges, zenith), u_hz, rtol=1e-12)
    # in arc-seconds at 10 m, typical: 37.5 um / 10 m = 0.77"
    if reading == "typical_half":
        assert at960.standard("v", ranges, zenith)[1] * 206264.806 == pytest.approx(0.7735, 1e-3)


def _simulate(net, seed: int, bias: tuple[int, float] | None = None):  # noqa: ANN001, ANN202
    """``SAMPLES`` adjustments of ``net`` from readings with its own errors (and a bias on
    one observation): the targets' estimates and every w-test statistic."""
    base = solve(net)
    exact = exact_readings(net)
    rng = np.random.default_rng(seed)
    points, ws = [], []
    for _ in range(SAMPLES):
        values = exact + rng.standard_normal(exact.size) * base.std
        if bias is not None:
            values[bias[0]] += bias[1]
        sol = solve(measured(net, values))
        points.append(sol.points)
        ws.append(reliability(sol, SignificanceLevels(), chunk=4096).w)
    return base, np.array(points), np.array(ws)


def _small_network():  # noqa: ANN202
    return tracker_network(n_targets=5, seed=4)


@pytest.mark.slow
def test_monte_carlo_sigma_and_the_false_alarm_rate() -> None:
    """No blunder: each target's predicted position sigma (sqrt of the trace) is within 3 %
    of the sample's, and the w-tests reject at alpha0 = 0.1 % (binomial 99.9 % interval)."""
    net = _small_network()
    base, points, ws = _simulate(net, seed=11)
    predicted = np.sqrt(np.einsum("nii->n", base.factored.target_covariances()))
    truth = net.target_positions()
    sample = np.sqrt(np.mean(np.sum((points - truth) ** 2, axis=2), axis=0))
    on_bars = base.layout.target_cols >= 0  # the bar's targets sit with the small unknowns
    assert on_bars.sum() == 2
    cov_small = base.factored.S_inv
    for t in np.flatnonzero(on_bars):
        c = base.layout.target_cols[t]
        predicted_t = math.sqrt(np.trace(cov_small[c : c + 3, c : c + 3]))
        assert abs(sample[t] / predicted_t - 1) < 0.03
    blocks = np.flatnonzero(~on_bars)
    ratio = sample[blocks] / predicted[base.layout.block[blocks]]
    assert np.all(np.abs(ratio - 1) < 0.03), ratio
    tests = ws.size
    rejected = int(np.sum(np.abs(ws) > SignificanceLevels().k))
    lo, hi = stats.binom.interval(0.999, tests, 0.001)
    assert lo <= rejected <= hi, (rejected, tests)


@pytest.mark.slow
def test_a_bias_of_one_mdb_is_found_with_the_power_beta() -> None:
    """A bias of exactly MDB_i on observation i: the w-test of i rejects with power 0.80."""
    net = _small_network()
    rel = reliability(solve(net), SignificanceLevels())
    i = 4  # S1's distance to T1
    _, _, ws = _simulate(net, seed=12, bias=(i, float(rel.mdb[i])))
    power = float(np.mean(np.abs(ws[:, i]) > SignificanceLevels().k))
    assert abs(power - 0.80) <= 0.03, power


def test_data_snooping_names_the_blunder_and_the_rest_passes() -> None:
    net = tracker_network(n_targets=10, seed=2)
    exact = exact_readings(net)
    std = solve(net).std
    rng = np.random.default_rng(5)
    values = exact + rng.standard_normal(exact.size) * std
    blunder = 13  # a horizontal direction
    values[blunder] += 20 * std[blunder]
    sol, rel, rejected, kept = snoop(measured(net, values), SignificanceLevels())
    assert [r.index for r in rejected] == [blunder]
    assert abs(rejected[0].w) > SignificanceLevels().k
    assert blunder not in kept and len(kept) == len(net.observations) - 1
    assert np.all(np.abs(rel.w) <= SignificanceLevels().k)


def test_variance_components_find_a_group_stated_too_optimistically() -> None:
    """The distances are really twice as noisy as stated: Foerstner's factor for the
    tracker's distances comes out near 4, the angles' near 1."""
    net = tracker_network(n_targets=150, seed=6)
    exact = exact_readings(net)
    std = solve(net).std
    kinds = np.array([o.kind for o in net.observations] + ["bar"] * len(net.scale_bars))
    true_std = np.where(kinds == "d", 2.0 * std, std)
    values = exact + np.random.default_rng(8).standard_normal(exact.size) * true_std
    _, comps = variance_components(measured(net, values), SignificanceLevels())
    factors = {c.group: c.factor for c in comps}
    # about 250-340 redundancy per group: a factor's standard error is 8-9 %
    assert factors["laser_tracker.d"] == pytest.approx(4.0, rel=0.2)
    assert factors["laser_tracker.hz"] == pytest.approx(1.0, rel=0.2)
    assert factors["laser_tracker.v"] == pytest.approx(1.0, rel=0.2)


def test_an_undetected_mdb_moves_the_targets_as_the_external_reliability_says() -> None:
    """External reliability against a re-adjustment: exact readings plus MDB_i on one
    observation move the targets by exactly the predicted shift (first order)."""
    net = tracker_network(n_targets=6, seed=9)
    base = solve(net)
    rel = reliability(base, SignificanceLevels())
    exact = exact_readings(net)
    for i in (2, 7, len(exact) - 1):  # a distance, an angle, the scale bar
        values = exact.copy()
        values[i] += rel.mdb[i]
        moved = solve(measured(net, values)).points - net.target_positions()
        shifts = np.linalg.norm(moved, axis=1)
        assert shifts.max() == pytest.approx(rel.shift_mm[i], rel=1e-3)
        assert int(np.argmax(shifts)) == rel.shift_target[i]


def test_a_free_stations_network_has_six_datum_motions_with_scale_fixed() -> None:
    net = tracker_network(free=True)
    stations = tuple(replace(s, fixed=frozenset()) for s in net.stations)
    net = replace(net, stations=stations, datum=replace(net.datum, kind="free"))
    sol = solve(net)
    assert sol.constraints == 6  # 3 translations, 3 rotations; distances fix the scale
    rel = reliability(sol, SignificanceLevels())
    assert abs(rel.redundancy.sum() - sol.dof) < 1e-9
    assert isinstance(stations[0], Station)


@pytest.mark.slow
def test_the_studys_monte_carlo_draws_rectangular_angles_and_agrees_with_first_order() -> None:
    """The thesis pair's 3" resolutions, read as rectangular: 2,000 samples drawn uniform
    and each triangulated; the target's position sigma is the first-order one within 3 %."""
    body = json.loads((EXAMPLES / "network_theodolites.json").read_text())
    body["monte_carlo"] = {"samples": SAMPLES, "seed": 3}
    mc = run(body)["monte_carlo"]
    assert mc["samples"] == SAMPLES and not mc["stopped_early"]
    (t,) = mc["targets"]
    sample = math.sqrt(sum(s**2 for s in t["sigma_mm"]))
    predicted = math.sqrt(sum(s**2 for s in t["predicted_mm"]))
    assert abs(sample / predicted - 1) < 0.03


def test_the_monte_carlo_stops_at_the_time_limit_and_says_so() -> None:
    body = json.loads((EXAMPLES / "network_tracker.json").read_text())
    body["monte_carlo"] = {"samples": 100_000, "seed": 1}
    with budget.time_limit(1.0):
        answer = run(body)
    mc = answer["monte_carlo"]
    assert mc["stopped_early"] and 0 < mc["samples"] < 100_000
    assert any("stopped the Monte Carlo" in w for w in answer["warnings"])


def test_error_laws_keep_the_resolution_semantics() -> None:
    """A 3" rectangular theodolite's angles are drawn uniform in +-3"; a tracker's MPE-based
    angles and every distance are normal with their standard deviation."""
    theo = solve(network_from(json.loads((EXAMPLES / "network_theodolites.json").read_text())))
    delta, dists = error_laws(theo)
    assert dists == ["rectangular"] * 3
    np.testing.assert_allclose(delta, 3 * math.pi / 648000)
    np.testing.assert_allclose(theo.std, delta / math.sqrt(3))
    trk = solve(tracker_network(n_targets=3))
    delta, dists = error_laws(trk)
    assert set(dists) == {"normal"} and np.array_equal(delta, trk.std)


def _one_station_target_network() -> dict:  # type: ignore[type-arg]
    """The tracker example's three stations and 12 of its targets, each read by all three,
    and target LONE read by S1 alone (its three readings just determine it: r = 0)."""
    ex = json.loads(
        (Path(__file__).resolve().parents[3] / "examples" / "network_tracker.json").read_text()
    )
    targets = ex["targets"][:12] + [{"name": "LONE", "X": 1500.0, "Y": 900.0, "Z": 300.0}]
    obs = [
        {"station": s["name"], "target": t["name"], "kind": k}
        for s in ex["stations"]
        for t in targets
        if t["name"] != "LONE" or s["name"] == "S1"
        for k in ("hz", "v", "d")
    ]
    return {
        "study": "network",
        "mode": "pre_analysis",
        "instruments": ex["instruments"],
        "stations": ex["stations"],
        "targets": targets,
        "observations": obs,
    }


def test_a_reading_with_no_check_is_flagged_and_never_shown_as_reliable() -> None:
    from caldoe.optim.networks import study
    from caldoe.optim.networks.reliability import NO_CHECK_R, charamza_f

    out = study.run(_one_station_target_network())
    lone = [o for o in out["observations"] if o["target"] == "LONE"]
    assert len(lone) == 3
    for o in lone:
        assert o["redundancy"] < NO_CHECK_R
        assert o["controlled"] is False
        assert o["mdb"] is None and o["external_mm"] is None and o["lambda_bar"] is None
    others = [o for o in out["observations"] if o["target"] != "LONE"]
    assert all(o["controlled"] and o["mdb"] > 0 and o["external_mm"] > 0 for o in others)
    target = next(t for t in out["targets"] if t["name"] == "LONE")
    assert target["external_mm"] is None and target["unchecked_readings"] == 3
    assert all(t["external_mm"] > 0 for t in out["targets"] if t["name"] != "LONE")
    (warning,) = [w for w in out["warnings"] if "no check" in w]
    assert "LONE (3)" in warning and "P01" not in warning
    # the threshold is Gama's: f = 100 (1 - sqrt(1 - r)) = 0.1 % exactly at NO_CHECK_R
    assert float(charamza_f(np.array(NO_CHECK_R))) == pytest.approx(0.1, rel=1e-12)


def test_the_table_and_the_wire_say_no_check() -> None:
    from caldoe.optim.networks import study
    from caldoe.schemas.network import NetworkResponse
    from caldoe.service.report.tables import network_table

    answer = NetworkResponse.model_validate(study.run(_one_station_target_network()))
    text = network_table(answer)
    lone_row = next(line for line in text.splitlines() if line.lstrip().startswith("LONE"))
    assert "no check" in lone_row and " 0.0" not in lone_row
