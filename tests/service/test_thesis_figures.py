"""The thesis's chapter-5 figures: the requests run, show the stated trends, and draw."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caldoe.service.report import thesis_figures as tf
from tests.texts import texts_overlap

FIGURES = {f.name: f for f in tf.FIGURES}
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "figures"


@pytest.fixture(scope="module")
def answers() -> dict:  # type: ignore[type-arg]
    return {name: tf.run(f) for name, f in FIGURES.items()}


SWEEPS = [name for name, f in FIGURES.items() if f.kind == "sweep"]


def _curve(answer, estimate: str, key: str = "worst_case", **fixed: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    pts = [p for p in answer.points if all(p.values[k] == v for k, v in fixed.items())]
    return np.array([getattr(p.estimates[estimate], key) if p.estimates else np.nan for p in pts])


def test_the_example_files_are_the_catalogues_requests() -> None:
    files = {p.stem: json.loads(p.read_text()) for p in EXAMPLES.glob("*.json")}
    assert files == {name: f.request for name, f in FIGURES.items()}


def test_every_point_is_computed_and_the_thesis_measure_bounds_the_exact(answers) -> None:  # type: ignore[no-untyped-def]
    for answer in (answers[n] for n in SWEEPS):
        for p in answer.points:
            assert p.status in ("ok", "lab")
            for e in p.estimates.values():
                if e.thesis_intermediate is None:  # Appendix B's sums singular (B.3.3)
                    assert answer.study == "link_parameters"
                    continue
                assert e.thesis_intermediate >= e.worst_case * (1 - 1e-9)


def test_fig_5_1_gamma_errors_fall_with_r_and_have_a_minimum_in_l(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["fig_5_1"]
    at_1600 = [_curve(a, "gamma1", R=r)[a.axes[0].values.index(1600)] for r in (800, 1800, 2800)]
    assert at_1600[0] > at_1600[1] > at_1600[2]
    for r in (1800, 2800):
        y = _curve(a, "gamma1", R=r)
        assert 0 < int(np.argmin(y)) < y.size - 1  # falls to a minimum, rises again


def test_fig_5_2_every_error_falls_as_y_shrinks(answers) -> None:  # type: ignore[no-untyped-def]
    for r in (800, 1800):
        for name in ("L", "gamma1", "gamma2"):
            assert np.all(np.diff(_curve(answers["fig_5_2"], name, R=r)) > 0)


def test_fig_5_3_gamma_errors_have_a_minimum_near_x1_of_100(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["fig_5_3"]
    x = np.array(a.axes[0].values)
    for r in (800, 1600, 2500):
        for name in ("gamma1", "gamma2"):
            y = _curve(a, name, R=r)
            assert -800 <= x[int(np.argmin(y))] <= 800
            assert y[0] > 1.5 * y.min() and y[-1] > 1.5 * y.min()  # falls, then rises


@pytest.mark.parametrize(("name", "family"), [("fig_5_5", "X_c"), ("fig_5_7", "Z_c")])
def test_orientation_error_falls_fast_then_slowly(answers, name: str, family: str) -> None:  # type: ignore[no-untyped-def]
    a = answers[name]
    for v in a.axes[1].values:
        y = _curve(a, "theta_z", **{family: v})
        assert y[0] - y[6] > 5 * (y[14] - y[20]) > 0


def test_fig_5_6_orientation_errors_grow_with_y_c(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["fig_5_6"]
    for name in ("theta_y", "theta_z"):
        near, far = (_curve(a, name, Y_c=v)[8] for v in (1800, 3200))
        assert far > near


def test_fig_5_8_d1_falls_to_a_minimum_then_rises_in_the_thesis_measure(answers) -> None:  # type: ignore[no-untyped-def]
    """With B.3.3 nested as printed (Y through X, Z through X and Y), the thesis's measure of
    d1 falls by half to a minimum near 600 mm radii, then rises by half again (56, 26, 41
    mm): it does not flatten as the thesis's Fig. 5.8 does.  The one-level sum did."""
    a = answers["fig_5_8"]
    x = np.array(a.axes[0].values)
    y = _curve(a, "d1", "thesis_intermediate")
    lowest = int(np.argmin(y))
    assert y[0] > 2 * y[lowest] and 400 <= x[lowest] <= 800
    assert y[-1] > 1.4 * y[lowest]


def test_fig_5_11_falls_with_r_d_and_grows_with_y(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["fig_5_11"]
    curves = [_curve(a, "theta", Y_t=v) for v in (1600, 2500, 3400)]
    for y in curves:
        assert y[0] - y[4] > 5 * (y[14] - y[28]) > 0
    assert np.all(curves[0] < curves[1]) and np.all(curves[1] < curves[2])


def test_fig_5_9_the_link_errors_depend_on_where_the_robot_stands(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["fig_5_9"]
    for r in (300, 600, 1000):
        a2 = _curve(a, "a2", R_1=r)
        assert a2[0] > a2[-1]  # a2 least at one end of the X_c1 range (the thesis: one end)
    d2 = _curve(a, "d2", R_1=1000)
    assert 0 < int(np.argmin(d2)) < d2.size - 1  # d2 has a minimum inside the range


def test_seed_002_2r_regions_are_the_papers(answers) -> None:  # type: ignore[no-untyped-def]
    a = answers["seed_002_2r"]
    np.testing.assert_allclose(a.ellipsoid.radii, [24.32, 9.29], atol=0.01)
    np.testing.assert_allclose(a.zonotope_ellipsoid.radii, [26.41, 10.09], atol=0.01)
    b = answers["seed_002_3r"]
    assert all(z >= e for z, e in zip(b.zonotope_ellipsoid.radii, b.ellipsoid.radii, strict=True))
    # seed 002 eq. (37) at theta = (0, 0, pi/2): 30.27, 18.71, 11.56 mm with its rounded
    # chi2 quantile 3.50; the exact 3.5287 scales them by sqrt(3.5287 / 3.50) = 1.0041
    np.testing.assert_allclose(
        b.ellipsoid.radii, np.array([30.27, 18.71, 11.56]) * 1.0041, rtol=2e-3
    )
    assert b.covariance.names == ["x", "y", "z"]  # the hand moves in 3-D: three planes


def test_seed_003_path_has_every_sample_solved(answers) -> None:  # type: ignore[no-untyped-def]
    path = answers["seed_003_path"].path
    assert path.unsolved == 0 and len(path.samples) == 21
    assert all(x.position_error_norm > 0 for x in path.samples)


def test_caldoe_figures_writes_every_figure(tmp_path: Path) -> None:
    from caldoe.service.cli import main

    assert main(["figures", "--out", str(tmp_path)]) == 0
    for name in FIGURES:
        svg = (tmp_path / f"{name}.svg").read_text()
        assert "<svg" in svg and svg.count("<path") > 5
        assert json.loads((tmp_path / f"{name}.json").read_text()) == FIGURES[name].request


@pytest.mark.parametrize("name", SWEEPS)
def test_a_figure_fits_a_page_its_texts_do_not_overlap_and_its_legend_is_readable(
    answers, name: str
) -> None:  # type: ignore[no-untyped-def]
    from caldoe.service.report import plots

    fig = plots.sweep_figure(answers[name], FIGURES[name].printed)
    width, height = fig.get_size_inches()
    assert width <= 8.27 + 1e-9 and height <= 11.69 + 1e-9  # A4 portrait
    assert not texts_overlap(fig), texts_overlap(fig)[:5]
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for legend in legends:
        for text in legend.get_texts():
            assert text.get_fontsize() >= 7
    labels = {t.get_text() for legend in legends for t in legend.get_texts()}
    if FIGURES[name].printed:  # every mark has its entry
        assert "printed in the thesis" in labels
    x_label = fig.axes[0].get_xlabel()
    assert ", " in x_label, x_label  # the swept variable's unit
