"""The thesis's chapter-5 figures as sweep requests, with the values its text prints.

Each figure of Figs. 5.1-5.11 that plots an estimation error against the set-up is one
sweep request here (a variable along the x axis, a short second one as the family of
curves, as the thesis draws them), the values its text gives at named set-ups, and the
trend the text states.  ``caldoe figures --out DIR`` writes each as SVG beside its
request; ``examples/figures/`` holds the same requests (a test keeps them equal), and its
README says, figure by figure, which measure the printed values follow.

The thesis prints no r1 for these runs; its printed errors at R = 1600-1800 mm agree best
with the middle mark (r1 = R / 2), which the requests tie to R.  Orientation figures take
theta_y = theta_z = 1 degree, as the text states.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from caldoe.service import actions
from caldoe.service.report import plots

_PRE = {"precalibration": {"study": "precalibration"}}


@dataclass(frozen=True)
class ThesisFigure:
    name: str
    title: str
    request: dict[str, Any]
    trend: str
    printed: tuple[plots.Printed, ...] = field(default=())
    kind: str = "sweep"
    """The figure's kind (:data:`service.report.plots.KINDS`): a sweep's curves, or the robot
    studies' ellipses and path errors."""


def _axis(name: str, start: float, stop: float, num: int, **kw: Any) -> dict[str, Any]:
    return {"name": name, "start": start, "stop": stop, "num": num, **kw}


def _family(name: str, values: list[float], **kw: Any) -> dict[str, Any]:
    return {"name": name, "values": values, **kw}


def _pre(setup: dict[str, float], *axes: dict[str, Any]) -> dict[str, Any]:
    return {"study": "precalibration", "setup": setup, "sweep": {"axes": list(axes)}}


_R = {"tied": ["r1"], "tied_ratio": [0.5]}  # the ruler's middle mark


def _printed(where: dict[str, float], **values: float) -> tuple[plots.Printed, ...]:
    return tuple((where, name, v) for name, v in values.items())


FIGURES: tuple[ThesisFigure, ...] = (
    ThesisFigure(
        "fig_5_1",
        "Fig. 5.1: effect of L and R on the pre-calibration's errors",
        _pre({}, _axis("L", 600, 3000, 25), _family("R", [800, 1800, 2800], **_R)),
        "the gamma errors fall as R grows; for each R they fall with L to a minimum and rise "
        "again (5.2.1.a)",
        _printed({"L": 800, "R": 1800}, L=0.1, gamma1=0.05, gamma2=0.04)
        + _printed({"L": 1600, "R": 1800}, L=0.1, gamma1=0.02, gamma2=0.02),
    ),
    ThesisFigure(
        "fig_5_2",
        "Fig. 5.2: effect of the distance Y of both theodolites and of R",
        _pre({}, _axis("Y1", 1400, 4000, 27, tied=["Y2"]), _family("R", [800, 1800], **_R)),
        "every error falls as Y shrinks from 4000 to 1400 mm (5.2.1.b)",
        _printed({"Y1": 1400, "R": 800}, L=0.6, gamma1=0.04, gamma2=0.05)
        + _printed({"Y1": 1400, "R": 1800}, L=0.4, gamma1=0.02, gamma2=0.01),
    ),
    ThesisFigure(
        "fig_5_3",
        "Fig. 5.3: effect of X1 and R",
        _pre({}, _axis("X1", -1800, 1800, 37), _family("R", [800, 1600, 2500], **_R)),
        "the gamma errors fall and rise again with X1, least near X1 = 100 mm (5.2.1.c)",
        _printed({"X1": 100, "R": 800}, L=0.8, gamma1=0.04, gamma2=0.06)
        + _printed({"X1": 100, "R": 1600}, L=0.2, gamma1=0.01, gamma2=0.01),
    ),
    ThesisFigure(
        "fig_5_5",
        "Fig. 5.5: effect of X_c and R_p on the joint orientation's errors",
        {
            "study": "joint_orientation",
            **_PRE,
            "setup": {"theta_y": 1, "theta_z": 1},
            "sweep": {"axes": [_axis("R_p", 100, 1200, 23), _family("X_c", [-1000, -500, 0, 500])]},
        },
        "theta_z's error falls fast with R_p, then slowly (5.3.1.a)",
        _printed({"R_p": 700, "X_c": -500}, theta_y=0.05, theta_z=0.10),
    ),
    ThesisFigure(
        "fig_5_6",
        "Fig. 5.6: effect of Y_c and R_p",
        {
            "study": "joint_orientation",
            **_PRE,
            "setup": {"theta_y": 1, "theta_z": 1},
            "sweep": {"axes": [_axis("R_p", 100, 1200, 23), _family("Y_c", [1800, 2500, 3200])]},
        },
        "both errors grow with Y_c (5.3.1.b)",
    ),
    ThesisFigure(
        "fig_5_7",
        "Fig. 5.7: effect of Z_c and R_p",
        {
            "study": "joint_orientation",
            **_PRE,
            "setup": {"theta_y": 1, "theta_z": 1},
            "sweep": {
                "axes": [_axis("R_p", 100, 1200, 23), _family("Z_c", [-1000, -200, 0, 1000])]
            },
        },
        "theta_z's error falls fast with R_p, then slowly (5.3.1.c)",
        # the text's operating zone: "R_pj and Z_c1 be 700 mm, and -200 mm is 0.08 deg each"
        _printed({"R_p": 700, "Z_c": -200}, theta_y=0.08, theta_z=0.08),
    ),
    ThesisFigure(
        "fig_5_8",
        "Fig. 5.8: effect of the radii of rotation on the link parameters",
        {
            "study": "link_parameters",
            **_PRE,
            "sweep": {
                "axes": [_axis("R_1", 100, 1200, 23, tied=["R_2", "R_3", "R_4", "R_5", "R_6"])]
            },
        },
        "the errors fall fast with the radii and flatten beyond 500 mm (5.3.2)",
    ),
    ThesisFigure(
        "fig_5_9",
        "Fig. 5.9: effect of X_c1 and the radii on the link parameters",
        {
            "study": "link_parameters",
            **_PRE,
            "sweep": {
                "axes": [
                    _axis("X_c1", -1000, 1000, 21),
                    _family("R_1", [300, 600, 1000], tied=["R_2", "R_3", "R_4", "R_5", "R_6"]),
                ]
            },
        },
        "d1 and d2 are least near X_c1 = 0, a1 near -100 mm; a2 grows as X_c1 grows (5.3.2)",
    ),
    ThesisFigure(
        "fig_5_11",
        "Fig. 5.11: effect of R_d and Y on the joint angle's error",
        {
            "study": "joint_angle",
            **_PRE,
            "sweep": {"axes": [_axis("R_d", 100, 1500, 29), _family("Y_t", [1600, 2500, 3400])]},
        },
        "the error falls fast with R_d, then slowly; it grows with Y (5.4.1)",
    ),
    ThesisFigure(
        "seed_002_2r",
        "Seed 002: the planar 2R arm's ellipse and polygon (l = 1000 mm, 0.01 rad)",
        {
            "study": "positioning_accuracy",
            "robot": "planar_2r",
            "joints": [0, 90],
            "joint_std": [0.5729578, 0.5729578],
            "probability": 0.683,
            "chi2_quantile": 2.26,
            "kappa": 1.43,
        },
        "at theta2 = 90 deg: ellipse semi-axes 24.32 and 9.29 mm, polygon 26.41 and 10.09 mm",
        kind="ellipses",
    ),
    ThesisFigure(
        "seed_002_3r",
        "Seed 002: the spatial 3R arm's ellipsoid and polyhedron, by plane",
        {
            "study": "positioning_accuracy",
            "robot": "spatial_3r",
            # seed 002 eq. (34): theta = (0, 0, pi/2); (0, 45, 90) put the hand on the
            # waist axis, where it moves in one plane only
            "joints": [0, 0, 90],
            "joint_std": [0.5729578, 0.5729578, 0.5729578],
            "probability": 0.683,
        },
        "the polyhedron method's region encloses the ellipsoid's",
        kind="ellipses",
    ),
    ThesisFigure(
        "seed_003_path",
        "Seed 003: the misaligned Kermack arm's errors along a straight line",
        {
            "study": "misalignment",
            "robot": "kermack_3dof",
            "joints": [10, 20, 30],
            "misalignments": {"theta2": 0.01, "a2": 0.1, "alpha2": 0.01, "gamma3": 0.02},
            "path": {"end_joints": [60, 10, 60], "samples": 21},
        },
        "the position error changes smoothly along the line (Figs. IV.1-IV.4)",
        kind="path",
    ),
)


def run(fig: ThesisFigure) -> Any:
    """The figure's answer: its sweep, or the robot study's analysis."""
    return actions.run(fig.request, "sweep" if fig.kind == "sweep" else "analyze")


def draw(fig: ThesisFigure, fmt: str = "svg") -> bytes:
    if fig.kind != "sweep":
        figure = plots.figure(run(fig), fig.kind)
        figure.suptitle(fig.title, fontsize=9)
        return plots.render(figure, fmt)
    figure = plots.sweep_figure(run(fig), fig.printed)
    figure.suptitle(f"{fig.title}\n(solid: exact; dashed: Appendix B; x: printed)", fontsize=9)
    return plots.render(figure, fmt)
