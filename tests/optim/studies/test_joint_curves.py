"""Transmission error (5.4.2) and backlash (4.5) fits."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput

TRANSMISSION = ANALYSIS_STUDIES["transmission_error"].run
BACKLASH = ANALYSIS_STUDIES["backlash"].run


@pytest.mark.parametrize(("a", "k"), [(0.050, 0.9), (0.047, 1.8)])  # the thesis's joints 4, 6
def test_the_thesis_curves_are_recovered_exactly(a: float, k: float) -> None:
    th = np.linspace(-150, 150, 41)
    err = a * np.sin(k * np.radians(th))
    fitted = TRANSMISSION({"controller_deg": th, "error_deg": err, "error_std_deg": 0.005})
    assert fitted["amplitude_deg"] == pytest.approx(a, rel=1e-9)
    assert fitted["k"] == pytest.approx(k, rel=1e-9) and fitted["k_fitted"]
    measured = TRANSMISSION({"controller_deg": th, "measured_deg": th + err, "k": k})
    assert measured["amplitude_deg"] == pytest.approx(a, rel=1e-9)


def test_amplitude_uncertainty_matches_monte_carlo() -> None:
    rng = np.random.default_rng(1)
    th = np.linspace(0, 300, 31)
    u = 0.01
    draws = []
    for _ in range(2000):
        err = 0.05 * np.sin(0.9 * np.radians(th)) + rng.normal(0, u, th.size)
        draws.append(TRANSMISSION({"controller_deg": th, "error_deg": err, "error_std_deg": u}))
    a = np.array([d["amplitude_deg"] for d in draws])
    k = np.array([d["k"] for d in draws])
    assert a.std() == pytest.approx(draws[0]["amplitude_std_deg"], rel=0.06)
    assert k.std() == pytest.approx(draws[0]["k_std"], rel=0.06)
    chi2 = np.array([d["chi2"] for d in draws])
    assert chi2.mean() == pytest.approx(29, rel=0.05)  # 31 readings, 2 parameters


def test_backlash_gives_both_stiffnesses_and_the_dead_zone() -> None:
    loads = np.array([0.0, 50, 100, 150, 200])
    lever, k_up, k_down, gap = 400.0, 2450.0, 2900.0, 0.004
    r = BACKLASH(
        {
            "lever_mm": lever,
            "theta_i_deg": 30.0,
            "loading": {
                "load_N": loads,
                "deflection_deg": loads * 0.4 * np.cos(np.radians(30)) / k_up,
            },
            "unloading": {
                "load_N": loads,
                "deflection_deg": gap + loads * 0.4 * np.cos(np.radians(30)) / k_down,
            },
        }
    )
    assert r["loading"]["stiffness_Nm_per_deg"] == pytest.approx(k_up, rel=1e-9)
    assert r["unloading"]["stiffness_Nm_per_deg"] == pytest.approx(k_down, rel=1e-9)
    assert r["dead_zone_deg"] == pytest.approx(gap, abs=1e-12)
    assert r["slope_change"] == pytest.approx(k_up / k_down)
    one = BACKLASH({"lever_mm": lever, "loading": {"load_N": loads, "deflection_deg": loads}})
    assert one["unloading"] is None and one["dead_zone_deg"] is None


@pytest.mark.parametrize(
    ("run", "request_", "field"),
    [
        (TRANSMISSION, {"controller_deg": [1, 2], "error_deg": [0.1]}, "error_deg"),
        (TRANSMISSION, {"controller_deg": [1, 2]}, "measured_deg"),
        (
            TRANSMISSION,
            {"controller_deg": [1, 2], "error_deg": [0, 0], "error_std_deg": 0},
            "error_std_deg",
        ),
        (
            BACKLASH,
            {"lever_mm": 1, "loading": {"load_N": [1, 1], "deflection_deg": [0, 1]}},
            "loading.load_N",
        ),
        (BACKLASH, {"lever_mm": 1}, "loading"),
        # the fuzzer's case: a denormal lever made every torque 0 and the fit singular
        (
            BACKLASH,
            {"lever_mm": 5e-324, "loading": {"load_N": [0, 1], "deflection_deg": [0, 0]}},
            "lever_mm",
        ),
        # loads too close for their torques to differ in floating point
        (
            BACKLASH,
            {"lever_mm": 1, "loading": {"load_N": [1e-320, 2e-320], "deflection_deg": [0, 1]}},
            "loading.load_N",
        ),
        (
            BACKLASH,
            {"lever_mm": 1, "loading": {"load_N": [0, 1], "deflection_deg": [0, 0]}},
            "loading.deflection_deg",
        ),
    ],
)
def test_bad_requests_name_the_field(run, request_: dict, field: str) -> None:  # type: ignore[no-untyped-def, type-arg]
    with pytest.raises(InvalidInput) as e:
        run(request_)
    assert e.value.field == field


def test_backlash_stiffness_uncertainty_matches_numpy_polyfit() -> None:
    """The centred fit gives the slope covariance numpy's own polyfit gives (n - 2 scaling)."""
    rng = np.random.default_rng(0)
    loads = np.linspace(0, 200, 9)
    lever, cos_t = 0.4, np.cos(np.radians(20))
    angle = 0.001 + loads * lever * cos_t / 2450.0 + rng.normal(0, 2e-4, loads.size)
    r = BACKLASH(
        {
            "lever_mm": 400.0,
            "theta_i_deg": 20.0,
            "loading": {"load_N": loads, "deflection_deg": angle},
        }
    )["loading"]
    (slope, intercept), cov = np.polyfit(loads * lever * cos_t, angle, 1, cov=True)
    assert r["slope_deg_per_Nm"] == pytest.approx(slope, rel=1e-10)
    assert r["intercept_deg"] == pytest.approx(intercept, rel=1e-8)
    assert r["stiffness_std"] == pytest.approx(np.sqrt(cov[0, 0]) / slope**2, rel=1e-8)


LB_IN = 0.1129848290276167  # N m per lb in


@pytest.mark.parametrize("offset_deg", [0.0, 0.004])
def test_two_slopes_and_the_threshold_of_5_5_2_come_back_from_exact_deflections(
    offset_deg: float,
) -> None:
    """Thesis 5.5.2, joint 3: 1.156e5 lb in/rad below 100 lb in, 1.223e5 above."""
    k1 = 1.156e5 * LB_IN * np.pi / 180  # N m per degree
    k2 = 1.223e5 * LB_IN * np.pi / 180
    tau0 = 100 * LB_IN
    lever_mm = 500.0
    loads = np.linspace(0.0, 45.0, 19)  # up to about 200 lb in at the 500 mm lever
    torque = loads * lever_mm / 1000
    theta = np.where(torque <= tau0, torque / k1, tau0 / k1 + offset_deg + (torque - tau0) / k2)
    r = ANALYSIS_STUDIES["backlash"].run(
        {
            "study": "backlash",
            "lever_mm": lever_mm,
            "loading": {"load_N": loads.tolist(), "deflection_deg": theta.tolist()},
            "two_slope": True,
        }
    )
    fit = r["loading_two_slope"]
    assert fit["below"]["stiffness_Nm_per_deg"] == pytest.approx(k1, rel=1e-9)
    assert fit["above"]["stiffness_Nm_per_deg"] == pytest.approx(k2, rel=1e-9)
    lo, hi = fit["threshold_interval_Nm"]
    assert lo <= tau0 <= hi
    if offset_deg == 0.0:  # continuous: the two lines meet at the threshold itself
        assert fit["threshold_Nm"] == pytest.approx(tau0, rel=1e-9)
        assert abs(fit["offset_deg"]) < 1e-12
    else:
        assert fit["offset_deg"] == pytest.approx(
            offset_deg + (fit["threshold_Nm"] - tau0) * (1 / k2 - 1 / k1), rel=1e-9
        )
    assert fit["residual_rms_deg"] < 1e-12
    # one straight line through a bent curve fits worse
    assert r["loading"]["residual_rms_deg"] > 1e-6
