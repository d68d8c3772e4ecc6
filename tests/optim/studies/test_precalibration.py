"""The pre-calibration study (thesis 4.2, 5.2): round trips, derivatives, thesis numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, linearize, setup_vector, structure
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import PRECALIBRATION
from tests.optim.studies.conftest import random_precal_unknowns

FIG_5_4 = {"L": 1610, "R": 1850, "r1": 900, "X1": 100, "Y1": 1500, "Y2": 1500}


def _wrap(x: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * x))


def test_round_trip_closed_form_1000_geometries(precal_built) -> None:  # type: ignore[no-untyped-def]
    u = random_precal_unknowns(precal_built, 1000, seed=0)
    m = evaluate_rows(precal_built.forward, u, np.zeros((1000, 0)))[0]
    q = evaluate_rows(precal_built.closed_form, m, np.zeros((1000, 0)))[0]
    np.testing.assert_allclose(q[:, 0], u[:, 0], rtol=1e-9)
    assert np.max(np.abs(_wrap(q[:, 1:] - u[:, 1:3]))) < 1e-9  # radians, |gamma| <= pi


def test_round_trip_least_squares_1000_geometries(precal_built) -> None:  # type: ignore[no-untyped-def]
    u = random_precal_unknowns(precal_built, 1000, seed=1)
    b = np.zeros((1000, 0))
    m = evaluate_rows(precal_built.forward, u, b)[0]
    rng = np.random.default_rng(2)
    start = u * (1 + rng.uniform(-0.02, 0.02, u.shape))  # a geometry known to 2 %
    start[:, 1:3] = u[:, 1:3] + rng.uniform(-0.01, 0.01, (1000, 2))
    weight = np.diag(1 / np.array([1.5e-5] * 6 + [0.06] * 2) ** 2)  # 3", 0.1 mm
    res = solve_batch(
        precal_built.forward,
        precal_built.forward_jacobian,
        m,
        b,
        start,
        weight,
        np.array(precal_built.angular_observations),
    )
    assert res.converged.all()
    np.testing.assert_allclose(res.u[:, [0, 3, 4, 5, 6, 7]], u[:, [0, 3, 4, 5, 6, 7]], rtol=1e-9)
    assert np.max(np.abs(_wrap(res.u[:, 1:3] - u[:, 1:3]))) < 1e-9


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
@pytest.mark.parametrize("r2_observed", [False, True])
def test_sensitivities_match_central_differences(estimator: str, r2_observed: bool) -> None:
    instrument = Instrument(length_mm={"R": 0.1, "r1": 0.1, "r2": 0.1} if r2_observed else 0.1)
    built = structure(PRECALIBRATION, instrument)
    s = setup_vector(PRECALIBRATION, FIG_5_4)
    lin = linearize(built, s, instrument, None, estimator)
    m0 = lin.own.values
    steps = np.array([1e-6 if a else 1e-4 for a in built.angular_observations])
    rows = np.vstack([m0 + np.diag(steps), m0 - np.diag(steps)])
    b = np.zeros((rows.shape[0], 0))
    if estimator == "closed_form":
        q = evaluate_rows(built.closed_form, rows, b)[0]
    else:
        u0 = np.asarray(built.truth(s, np.zeros(0)).full()).ravel()
        w = np.diag(1 / lin.own.standard_uncertainties**2)
        res = solve_batch(
            built.forward,
            built.forward_jacobian,
            rows,
            b,
            np.tile(u0, (rows.shape[0], 1)),
            w,
            np.array(built.angular_observations),
            tol=1e-12,
        )
        assert res.converged.all()
        q = res.u[:, :3]
    n = m0.size
    fd = ((q[:n] - q[n:]) / (2 * steps[:, None])).T
    scale = np.abs(lin.jacobian).max(axis=1, keepdims=True)
    np.testing.assert_allclose(lin.jacobian / scale, fd / scale, atol=1e-6)


def test_closed_form_and_least_squares_agree_when_exactly_determined() -> None:
    a = analyze(PRECALIBRATION, setup=FIG_5_4, estimator="closed_form")
    b = analyze(PRECALIBRATION, setup=FIG_5_4, estimator="least_squares")
    for ea, eb in zip(a.estimates, b.estimates):
        assert eb.value == pytest.approx(ea.value, abs=1e-9)
        assert eb.worst_case == pytest.approx(ea.worst_case, rel=1e-9)
        assert eb.standard_uncertainty == pytest.approx(ea.standard_uncertainty, rel=1e-9)


def test_least_squares_uses_the_redundant_length() -> None:
    """With DE certified on its own the set-up is redundant: both estimators return the
    geometry, and weighted least squares (the best linear unbiased estimator) is at least as
    precise as the closed form."""
    inst = Instrument(length_mm={"R": 0.1, "r1": 0.1, "r2": 0.1})
    a = analyze(PRECALIBRATION, setup=FIG_5_4, instrument=inst, estimator="closed_form")
    b = analyze(PRECALIBRATION, setup=FIG_5_4, instrument=inst, estimator="least_squares")
    assert len(a.observations) == 9
    for ea, eb in zip(a.estimates, b.estimates):
        assert eb.value == pytest.approx(ea.value, abs=1e-9)
        assert eb.standard_uncertainty <= ea.standard_uncertainty * (1 + 1e-12)
    assert b.estimate("L").standard_uncertainty < 0.99 * a.estimate("L").standard_uncertainty


def test_thesis_fig_5_4_order_of_magnitude() -> None:
    """Fig. 5.4 (3" theodolites, 2 m ruler): errors 0.3 mm, 0.013 deg, 0.010 deg."""
    a = analyze(PRECALIBRATION, setup=FIG_5_4)
    assert 0.1 <= a.estimate("L").worst_case <= 1.0
    for g in ("gamma1", "gamma2"):
        assert 0.005 <= a.estimate(g).worst_case <= 0.05
    assert a.estimate("L").value == pytest.approx(1610.0, rel=1e-12)


def _wc(**setup: float) -> list[float]:
    return [e.worst_case for e in analyze(PRECALIBRATION, setup=setup).estimates]


@pytest.mark.parametrize("L", [800.0, 1600.0])
def test_fig_5_1_gamma_errors_fall_as_R_grows(L: float) -> None:
    rs = [500.0, 800.0, 1100.0, 1400.0, 1800.0]
    errs = np.array([_wc(L=L, R=R, r1=R / 2, X1=100, Y1=1500, Y2=1500) for R in rs])
    assert np.all(np.diff(errs[:, 1]) < 0) and np.all(np.diff(errs[:, 2]) < 0)
    assert errs[-1, 1] < 0.2 * errs[0, 1]  # thesis: 85-97 % less from 500 to 1800 mm


@pytest.mark.parametrize("R", [800.0, 1800.0])
def test_fig_5_2_all_errors_fall_as_Y_shrinks(R: float) -> None:
    ys = [4000.0, 3000.0, 2000.0, 1400.0]
    errs = np.array([_wc(L=1600, R=R, r1=R / 2, X1=100, Y1=y, Y2=y) for y in ys])
    assert np.all(np.diff(errs, axis=0) < 0)


@pytest.mark.parametrize("L", [800.0, 1600.0])
def test_fig_5_3_gamma_errors_smallest_near_x1_100(L: float) -> None:
    """With the ruler as long as the baseline (A and B straddling it), the gamma errors are
    smallest for X1 near 100 mm and grow on both sides."""
    xs = np.arange(-1800.0, 1801.0, 100.0)
    total = np.array([sum(_wc(L=L, R=L, r1=L / 2, X1=x, Y1=1500, Y2=1500)[1:]) for x in xs])
    best = xs[np.argmin(total)]
    assert abs(best - 100.0) <= 200.0
    assert total[0] > 2 * total.min() and total[-1] > 2 * total.min()


def test_monte_carlo_agrees_with_first_order_closed_form() -> None:
    a = analyze(PRECALIBRATION, setup=FIG_5_4, monte_carlo=(100_000, 0))
    assert a.monte_carlo is not None
    for name, ratio in a.monte_carlo.std_ratio.items():
        assert ratio == pytest.approx(1.0, abs=0.02), name
    assert a.monte_carlo.linearization_adequate


def test_monte_carlo_agrees_with_first_order_least_squares() -> None:
    a = analyze(PRECALIBRATION, setup=FIG_5_4, estimator="least_squares", monte_carlo=(100_000, 1))
    assert a.monte_carlo is not None and a.monte_carlo.valid_samples == 100_000
    for name, ratio in a.monte_carlo.std_ratio.items():
        assert ratio == pytest.approx(1.0, abs=0.02), name


def test_monte_carlo_flags_a_linearisation_that_breaks_down() -> None:
    """A ruler so poorly known that the geometry moves: the check must say so."""
    a = analyze(
        PRECALIBRATION,
        setup={**FIG_5_4, "R": 520, "r1": 500},
        instrument=Instrument(azimuth_arcsec=300, length_mm=5.0),
        monte_carlo=(20_000, 0),
    )
    assert a.monte_carlo is not None
    assert not a.monte_carlo.linearization_adequate


def test_errors_scale_with_the_resolutions() -> None:
    a = analyze(PRECALIBRATION, setup=FIG_5_4, instrument=Instrument(3, 3, 0.1))
    b = analyze(PRECALIBRATION, setup=FIG_5_4, instrument=Instrument(6, 6, 0.2))
    for ea, eb in zip(a.estimates, b.estimates):
        assert eb.worst_case == pytest.approx(2 * ea.worst_case, rel=1e-12)
        assert eb.standard_uncertainty == pytest.approx(2 * ea.standard_uncertainty, rel=1e-12)


def test_each_distribution_has_its_own_bound() -> None:
    """Issue 16 defect 8: a quantized reading (step Delta) errs by at most Delta/2, so its
    worst case is half the rectangular one (alpha_C's part: |sensitivity| x 1.5", not 3");
    a normal reading has no bound and its worst case is taken at 3 sigma (Delta is sigma);
    the Monte Carlo draws each law within the bound the worst case sums."""
    res = {
        d: analyze(PRECALIBRATION, setup=FIG_5_4, instrument=Instrument(distribution=d))
        for d in ("rectangular", "quantization", "normal")
    }
    for er, eq, en in zip(*(res[d].estimates for d in res), strict=True):
        assert eq.worst_case == pytest.approx(er.worst_case / 2, rel=1e-12)
        assert eq.standard_uncertainty == pytest.approx(er.standard_uncertainty / 2, rel=1e-12)
        assert en.worst_case == pytest.approx(3 * er.worst_case, rel=1e-12)
        assert en.standard_uncertainty == pytest.approx(
            np.sqrt(3) * er.standard_uncertainty, rel=1e-12
        )
        part = next(c for c in eq.contributions if c.observation == "alpha_C")
        assert part.worst_case == pytest.approx(abs(part.sensitivity) * 1.5, rel=1e-12)
    for d, bound in (("rectangular", 3.0), ("quantization", 1.5), ("normal", 9.0)):
        obs = next(o for o in res[d].observations if o.name == "alpha_C")
        assert (obs.resolution, obs.bound, obs.distribution) == (
            pytest.approx(3.0),
            pytest.approx(bound),
            d,
        )
    own = res["quantization"].source.blocks[-1]
    draws = own.sample(np.random.default_rng(0), 20_000) - own.values
    assert np.all(np.abs(draws) <= own.half_widths)
    assert np.all(np.abs(draws).max(axis=0) > 0.99 * own.half_widths)


def test_type_a_readings_give_welch_satterthwaite_dof_and_a_t_factor() -> None:
    """Issue 16 defect 9: theodolite readings that are means of 5 sightings (nu = 4) and
    lengths from 10 (nu = 9): each estimate's nu_eff is GUM G.2b over its budget's parts,
    its factor Student's t at the truncated nu_eff (scipy.stats.t, not the code's own
    quantile); with every input type B nothing changes."""
    from scipy import stats

    dof = {"azimuth": 4, "elevation": 4, "length": 9}
    typed = analyze(PRECALIBRATION, setup=FIG_5_4, instrument=Instrument(degrees_of_freedom=dof))
    plain = analyze(PRECALIBRATION, setup=FIG_5_4)
    kinds = {o.name: o.kind for o in typed.observations}
    for et, ep in zip(typed.estimates, plain.estimates, strict=True):
        denom = sum(c.standard_uncertainty**4 / dof[kinds[c.observation]] for c in et.contributions)
        nu = et.standard_uncertainty**4 / denom
        assert et.degrees_of_freedom == pytest.approx(nu, rel=1e-9)
        assert 4 <= nu < 100
        k = stats.t.ppf(0.975, math.floor(nu))
        assert et.coverage_factor == pytest.approx(k, rel=1e-9)
        assert et.expanded_uncertainty == pytest.approx(k * et.standard_uncertainty, rel=1e-9)
        assert et.standard_uncertainty == ep.standard_uncertainty
        assert ep.degrees_of_freedom is None
        assert ep.coverage_factor == pytest.approx(stats.norm.ppf(0.975), rel=1e-12)
    with pytest.raises(InvalidInput) as info:
        Instrument(degrees_of_freedom={"azimuth": 0.5})
    assert info.value.field == "instrument.degrees_of_freedom.azimuth"
    with pytest.raises(InvalidInput) as info:
        Instrument(degrees_of_freedom={"colour": 3})
    assert info.value.field == "instrument.degrees_of_freedom.colour"


def test_budget_names_every_primitive_and_sums() -> None:
    a = analyze(PRECALIBRATION, setup=FIG_5_4)
    names = [o.name for o in a.observations]
    assert names == ["alpha_C", "alpha_D", "alpha_E", "beta_C", "beta_D", "beta_E", "R", "r1"]
    for e in a.estimates:
        assert sum(c.worst_case for c in e.contributions) == pytest.approx(e.worst_case)
        assert sum(c.variance_share for c in e.contributions) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("setup", "field", "words"),
    [
        ({"r1": 1850}, "setup.r1", "smaller than R"),
        ({"r1": 2000}, "setup.r1", "smaller than R"),
        ({"r1": -5}, "setup.r1", "positive"),
        ({"Y1": 500, "Y2": 2500, "L": 1500}, "setup.L", "|Y1 - Y2|"),
        ({"Y1": -10}, "setup.Y1", "positive"),
        ({"L": 2000, "Y1": 1500, "Y2": 3400, "X1": 1800}, "setup.X1", "in front"),
        ({"Q": 3}, "setup.Q", "unknown setup variable"),
        ({"L": float("nan")}, "setup.L", "finite"),
    ],
)
def test_bad_setups_are_refused_by_name(setup: dict, field: str, words: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as info:
        analyze(PRECALIBRATION, setup={**FIG_5_4, **setup})
    assert info.value.field == field
    assert words in info.value.rule


def test_negative_resolution_is_refused() -> None:
    with pytest.raises(InvalidInput, match="instrument.azimuth_arcsec"):
        Instrument(azimuth_arcsec=-1)


@pytest.mark.parametrize("n", [1, 16, 17, 512, 513, 1300])
def test_rows_in_padded_blocks_are_the_rows_of_one_map(precal_built, n: int) -> None:  # type: ignore[no-untyped-def]
    """evaluate_rows goes through blocks of a few map widths (each width's map built once);
    the rows come out exactly as one map of all N gives them."""
    from caldoe.optim.fastcall import evaluate, mapped

    u = random_precal_unknowns(precal_built, n, seed=3)
    b = np.zeros((n, 0))
    fn = precal_built.forward_jacobian
    blocks = evaluate_rows(fn, u, b)
    flat = evaluate(mapped(fn, n), u, b)
    assert len(blocks) == len(flat) == fn.n_out()
    for one, other in zip(blocks, flat, strict=True):
        assert one.shape[0] == n
        np.testing.assert_array_equal(one.reshape(-1), other)


def test_least_squares_rows_are_solved_as_if_alone(precal_built) -> None:  # type: ignore[no-untyped-def]
    """Rows that converge leave the batch; the others' iterations go on unchanged: each
    row's answer is the one it gets solved on its own, a correlated weight included."""
    n = 40
    u = random_precal_unknowns(precal_built, n, seed=4)
    b = np.zeros((n, 0))
    m = evaluate_rows(precal_built.forward, u, b)[0]
    rng = np.random.default_rng(5)
    m = m + rng.normal(0, 1e-5, m.shape)  # some rows take more iterations than others
    start = u * (1 + rng.uniform(-0.05, 0.05, u.shape))
    angular = np.array(precal_built.angular_observations)
    diag = np.diag(1 / np.array([1.5e-5] * 6 + [0.06] * 2) ** 2)
    corr = diag.copy()
    corr[0, 1] = corr[1, 0] = 0.3 * np.sqrt(diag[0, 0] * diag[1, 1])
    for weight in (diag, corr):
        args = (precal_built.forward, precal_built.forward_jacobian)
        batch = solve_batch(*args, m, b, start, weight, angular)
        alone = [
            solve_batch(*args, m[i : i + 1], b[:1], start[i : i + 1], weight, angular)
            for i in range(n)
        ]
        assert batch.converged.all()
        assert len({a.iterations for a in alone}) > 1
        np.testing.assert_allclose(batch.u, np.vstack([a.u for a in alone]), rtol=1e-12, atol=1e-12)
