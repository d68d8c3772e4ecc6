"""Figures: the lab plan's geometry is the studies' own, and every kind draws."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.service import actions
from caldoe.service.report import figures, plots
from tests.service.conftest import example


def test_the_precalibration_marks_are_the_studys_geometry() -> None:
    setup = {"L": 1700, "R": 2100, "r1": 800, "X1": 150, "Y1": 1500, "Y2": 1650}
    p = plots.precalibration_marks(setup)
    assert np.linalg.norm(p["B"] - p["A"]) == pytest.approx(1700)
    assert p["B"][1] == pytest.approx(0, abs=1e-9)  # X along AB
    assert np.linalg.norm(p["E"] - p["C"]) == pytest.approx(2100)
    assert np.linalg.norm(p["D"] - p["C"]) == pytest.approx(800)
    ruler = (p["E"] - p["C"]) / 2100
    normal = np.array([-ruler[1], ruler[0]])
    assert abs(np.dot(p["A"] - p["C"], normal)) == pytest.approx(1500)  # Y1
    assert abs(np.dot(p["B"] - p["C"], normal)) == pytest.approx(1650)  # Y2


def test_the_plans_targets_are_the_triangulated_points() -> None:
    body = {
        "study": "point",
        "setup": {"X": 640, "Y": 2100, "Z": -250},
        "precalibration": {"study": "precalibration"},
    }
    answer = actions.run(body, "analyze")
    ((tag, point),) = plots.targets(answer)
    assert tag == "P"
    np.testing.assert_allclose(point, [640, 2100, -250], atol=1e-6)
    joint = actions.run(
        {"study": "joint_angle", "precalibration": {"study": "precalibration"}}, "analyze"
    )
    a1, a2 = (p for _, p in plots.targets(joint))
    assert np.linalg.norm(a1 - a2) == pytest.approx(joint.setup["R_d"], rel=1e-9)


@pytest.mark.parametrize("kind", ["plan", "budget", "ellipses"])
def test_every_kind_draws_an_svg(kind: str) -> None:
    answer = figures.answer_for(
        {"study": "point", "precalibration": {"study": "precalibration"}}, kind
    )
    svg = figures.draw(answer, kind, "svg").decode()
    assert "<svg" in svg and svg.count("<path") > 3


def test_a_saved_answer_draws_without_running_again() -> None:
    answer = actions.run({"study": "precalibration"}, "analyze")
    again = figures.answer_for(answer.model_dump(mode="json"), "plan")
    assert again == answer
    assert figures.draw(again, "plan", "png")[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_sweep_figure_draws_whatever_the_axes_shapes_and_holes() -> None:
    """The fuzzer's cases: one value on the first axis and many on the second (contours
    would need two each way: the long axis goes along x), and no defined point at all."""
    long_second = {
        "study": "link_compliance",
        "sweep": {"axes": [{"name": "x_1", "values": [100]}, _axis("L", 100, 2000, 10)]},
    }
    nothing = {"study": "link_compliance", "sweep": {"axes": [{"name": "x_1", "values": [-5]}]}}
    for body in (long_second, nothing):
        answer = figures.answer_for(body, "sweep")
        assert "<svg" in figures.draw(answer, "sweep", "svg").decode()


def _axis(name: str, start: float, stop: float, num: int) -> dict:  # type: ignore[type-arg]
    return {"name": name, "start": start, "stop": stop, "num": num}


def _example(name: str) -> dict:  # type: ignore[type-arg]
    """An example request without its Monte Carlo block (the figures need none of its
    draws)."""
    body = example(name)
    body.pop("monte_carlo", None)
    return body


#: One answer or more per figure kind, the crowded ones included: link_parameters' plan
#: holds 12 targets, its budget 23 estimates.
CASES = {
    "plan": [
        "precalibration.json",
        "point.json",
        "link_parameters.json",
        "joint_angle.json",
        "link_compliance.json",
        "network_tracker.json",
        "network_theodolites.json",
        "network_design_cell.json",
    ],
    "reliability": ["network_tracker.json", "network_theodolites.json"],
    "budget": ["precalibration.json", "joint_stiffness.json"],
    "ellipses": ["point.json", "positioning_accuracy.json"],
    "sweep": ["precalibration.json"],
    "path": ["misalignment.json"],
}


@pytest.mark.parametrize(("kind", "name"), [(k, n) for k, names in CASES.items() for n in names])
def test_no_two_texts_of_a_figure_overlap(kind: str, name: str) -> None:
    from tests.texts import texts_overlap

    body = _example(name)
    if name == "network_design_cell.json":
        body["starts"] = 2  # the figure, not the search, is under test
    if kind == "sweep":
        body["sweep"] = {
            "axes": [
                {"name": "L", "start": 1000, "stop": 2500, "num": 7},
                {"name": "R", "start": 1200, "stop": 2400, "num": 3},
            ]
        }
    answer = figures.answer_for(body, kind)
    fig = plots.figure(answer, kind)
    assert not texts_overlap(fig), texts_overlap(fig)[:5]
    if kind == "plan" and name == "link_parameters.json":
        assert sum(1 for t in fig.axes[0].texts if t.get_text().strip()) >= 12  # all labelled


def test_the_path_figure_draws_xi_with_its_sign_in_arcseconds() -> None:
    body = _example("misalignment.json")
    body.pop("workspace_maximum", None)
    body["misalignments"] = {k: -v for k, v in body["misalignments"].items()}  # xi < 0
    answer = figures.answer_for(body, "path")
    xi = np.array([x.xi_deg for x in answer.path.samples])
    assert (xi < 0).all()
    fig = plots.figure(answer, "path")
    (line,) = [ln for ln in fig.axes[1].get_lines() if ln.get_label().startswith("xi")]
    np.testing.assert_allclose(line.get_ydata(), 3600.0 * xi)  # signed, arc-seconds
    assert fig.axes[1].get_ylabel() == "orientation error, arcsec"


def test_angles_errors_are_shown_in_arcseconds_with_degrees_beside() -> None:
    """The display rule in a budget figure's titles and in the misalignment table."""
    from caldoe.service.report import display, tables

    answer = actions.run({"study": "precalibration"}, "analyze")
    fig = plots.figure(answer, "budget")
    g1 = answer.estimates["gamma1"]
    title = next(ax.get_title() for ax in fig.axes if ax.get_title().startswith("gamma1"))
    assert display.uncertainty(g1.worst_case, "deg") in title and "arcsec" in title
    body = _example("misalignment.json")
    body.pop("workspace_maximum", None)
    r = actions.run(body, "analyze")
    text = tables.misalignment_table(r)
    assert f"{r.rotation_error_deg * 3600:.4g} ({r.rotation_error_deg:.4g}) arcsec (deg)" in text
    assert "|w| arcsec (deg)" in text


def test_a_network_plan_shows_obstacles_ticks_a_scale_bar_and_the_ellipse_factor() -> None:
    body = {**_example("network_design_cell.json"), "starts": 2}
    answer = figures.answer_for(body, "plan")
    fig = plots.figure(answer, "plan")
    above, side = fig.axes[:2]
    assert len(above.patches) >= len(answer.obstacles) + len(answer.network.targets)
    assert any(t.get_text().endswith(" m") or t.get_text().endswith(" mm") for t in above.texts)
    assert above.get_xticks().size > 2 and side.get_yticks().size > 2
    assert "enlarged x" in fig._suptitle.get_text()
    names = {t.get_text() for t in above.texts}
    assert {o.name for o in answer.obstacles} <= names
    assert {s.name for s in answer.stations} <= names


def test_a_network_answer_saved_and_posted_draws_both_kinds() -> None:
    answer = figures.answer_for(_example("network_tracker.json"), "plan")
    saved = figures.saved_answer(answer.model_dump(mode="json"))
    assert type(saved) is type(answer)
    for kind in ("plan", "reliability"):
        assert figures.draw(saved, kind, "svg").lstrip().startswith(b"<")
