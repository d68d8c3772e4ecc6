"""Figures of answers, drawn with matplotlib (SVG or PNG): what ``caldoe plot`` writes and
``POST /v1/studies/{study}/figure`` serves.

Every figure is drawn from a wire answer (:mod:`schemas`), so a saved answer draws as
well as a fresh one:

* ``plan``: the lab to scale, seen from above in R_f (X along AB, Y in front): the
  theodolites A and B, the pre-calibration's ruler marks C, D, E, every triangulated target
  (from its readings and the baseline, A.2.1-A.2.3), the sight lines and the focusing limit;
  for an optimize answer the initial set-up beside the optimum.  link_compliance draws
  its link from the side: joint, dial gauges, load;
* ``budget``: each estimate's uncertainty budget, one bar per reading (its share of the
  variance);
* ``ellipses``: the confidence ellipse in each coordinate plane of the region's estimates
  (the projection of the ellipsoid), with the polyhedron method's beside it;
* ``sweep``: a sweep's curves (worst case exact and as the thesis sums it, standard
  uncertainty) against the swept variable, points outside the domain or lab marked; for
  two variables, contours of each estimate's worst case;
* for the robot studies: ``ellipses`` of a ``positioning_accuracy`` answer (seed 002's
  ellipse of probability concentration beside the polygon method's, about the hand), and
  ``path`` of a ``misalignment`` answer with a path (seed 003's position and orientation
  errors along the line).
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse

from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.robot_calibration import RobotCalibrationResponse
from caldoe.schemas.robots import MisalignmentResponse, PositioningAccuracyResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service.report import display

KINDS = ("plan", "budget", "ellipses", "sweep", "path", "reliability", "validation", "report")
FORMATS = ("svg", "png")


def figure(answer: Any, kind: str) -> Figure:
    """The figure ``kind`` of an answer; ``ValueError`` naming what the answer lacks."""
    from caldoe.service.report import network_plots  # it places labels with this module's

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}")
    if network_plots.is_network(answer):
        return network_plots.figure(answer, kind)
    if isinstance(answer, RobotCalibrationResponse) or kind in ("validation", "report"):
        from caldoe.service.report import calibration_report

        if not isinstance(answer, RobotCalibrationResponse) or kind != "validation":
            raise ValueError(
                "a robot_calibration answer draws kind validation (svg, png) or report "
                "(format html); the other kinds are of other studies"
            )
        return calibration_report.validation_figure(answer.model_dump(mode="json"))
    if kind == "reliability":
        raise ValueError("a reliability figure needs a network or network_design answer")
    if kind == "sweep":
        if not isinstance(answer, SweepResponse):
            raise ValueError("a sweep figure needs a sweep answer (a request with 'sweep')")
        return sweep_figure(answer)
    if isinstance(answer, PositioningAccuracyResponse) and kind == "ellipses":
        return accuracy_figure(answer)
    if kind == "path":
        if not isinstance(answer, MisalignmentResponse) or answer.path is None:
            raise ValueError("a path figure needs a misalignment answer with a path")
        return path_figure(answer)
    if not isinstance(answer, AnalyzeResponse):
        raise ValueError(f"a {kind} figure needs an analyze or optimize answer")
    if kind == "plan":
        return plan_figure(answer)
    if kind == "budget":
        return budget_figure(answer)
    return ellipse_figure(answer)


def render(fig: Figure, fmt: str = "svg") -> bytes:
    """The figure as SVG or PNG bytes."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {list(FORMATS)}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, bbox_inches="tight", dpi=120)
    return buf.getvalue()


def _subplots(nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Figure, Any]:
    """A figure of its own (no pyplot: no global state, so threads may draw at once)."""
    fig = Figure(figsize=kw.pop("figsize", (7, 5)))
    return fig, fig.subplots(nrows, ncols, **kw)


# -- the lab plan ----------------------------------------------------------------------------


def _baseline(a: AnalyzeResponse) -> tuple[float, float, float] | None:
    """L (mm), gamma1, gamma2 (deg) of a chained answer: its given baseline or the nested
    pre-calibration's estimates; a pre-calibration's own estimates."""
    obs = {o.name: o.value for o in a.observations}
    if "baseline.L" in obs:
        return obs["baseline.L"], obs["baseline.gamma1"], obs["baseline.gamma2"]
    source = a.precalibration or (a if a.study == "precalibration" else None)
    if source is None:
        return None
    e = source.estimates
    return e["L"].value, e["gamma1"].value, e["gamma2"].value


def targets(a: AnalyzeResponse) -> list[tuple[str, np.ndarray]]:
    """Every triangulated target of the answer (mm, R_f): each reading triple
    ``alpha<tag>, beta<tag>, phi<tag>`` through A.2.1-A.2.3 with the baseline."""
    base = _baseline(a)
    if base is None or a.study == "precalibration":
        return []
    L, g1, g2 = base
    obs = {o.name: o.value for o in a.observations}
    out = []
    for name, alpha in obs.items():
        if not name.startswith("alpha"):
            continue
        tag = name[len("alpha") :]
        if f"beta{tag}" not in obs or f"phi{tag}" not in obs:
            continue
        ar = math.radians(alpha - g1)
        br = math.radians(obs[f"beta{tag}"] - g2)
        if not abs(math.sin(ar + br)) > 1e-12:  # parallel sight lines (or NaN): no point
            continue
        x = L * math.sin(br) * math.cos(ar) / math.sin(ar + br)
        y = L * math.sin(ar) * math.sin(br) / math.sin(ar + br)
        z = math.hypot(x, y) * math.tan(math.radians(obs[f"phi{tag}"]))
        out.append((tag.strip("_") or "P", np.array([x, y, z])))
    return out


def precalibration_marks(setup: dict[str, float]) -> dict[str, np.ndarray]:
    """A, B, C, D, E of a pre-calibration set-up in R_f (mm): the ruler frame of
    :mod:`optim.studies.precalibration` (A at the origin, y towards the ruler) turned so
    that X runs along AB."""
    L, R, r1 = setup["L"], setup["R"], setup["r1"]
    X1, Y1, Y2 = setup["X1"], setup["Y1"], setup["Y2"]
    ruler = {
        "A": np.array([0.0, 0.0]),
        "B": np.array([math.sqrt(max(L**2 - (Y1 - Y2) ** 2, 0.0)), Y1 - Y2]),
        "C": np.array([-X1, Y1]),
        "D": np.array([r1 - X1, Y1]),
        "E": np.array([R - X1, Y1]),
    }
    ab = ruler["B"] / np.linalg.norm(ruler["B"])
    turn = np.array([[ab[0], ab[1]], [-ab[1], ab[0]]])  # AB onto +X
    return {k: turn @ v for k, v in ruler.items()}


def plan_layer(a: AnalyzeResponse) -> dict[str, Any] | None:
    """The lab plan of one answer as geometry (mm, R_f seen from above: X along AB, Y in
    front of it): ``points`` (name, kind, x, y), ``segments`` (kind, the two ends) and
    ``circles`` (kind, centre, radius).  Kinds: theodolite (A, B), mark (C, D, E), target;
    segments ruler and sight; circles focus (the minimum focusing distance about each
    theodolite).  ``None`` when the answer has no theodolite geometry."""
    points: list[dict[str, Any]] = []
    segments: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []

    def point(name: str, kind: str, p: np.ndarray) -> None:
        points.append({"name": name, "kind": kind, "x": float(p[0]), "y": float(p[1])})

    def segment(kind: str, p: np.ndarray, q: np.ndarray) -> None:
        segments.append(
            {"kind": kind, "from": [float(p[0]), float(p[1])], "to": [float(q[0]), float(q[1])]}
        )

    if a.study == "precalibration":
        pts = precalibration_marks(a.setup)
        for k in ("C", "D", "E"):
            for t in ("A", "B"):
                segment("sight", pts[t], pts[k])
        segment("ruler", pts["C"], pts["E"])
        stations = (pts["A"], pts["B"])
        for k, p in pts.items():
            point(k, "theodolite" if k in "AB" else "mark", p)
    else:
        base = _baseline(a)
        if base is None:
            return None
        stations = (np.array([0.0, 0.0]), np.array([base[0], 0.0]))
        point("A", "theodolite", stations[0])
        point("B", "theodolite", stations[1])
        for tag, p in targets(a):
            for t in stations:
                segment("sight", t, p[:2])
            point(tag, "target", p[:2])
    focus = a.lab.get("min_focus_distance_mm")
    if focus:
        for name, c in zip("AB", stations, strict=True):
            circles.append(
                {"kind": "focus", "about": name, "x": float(c[0]), "y": float(c[1]), "r": focus}
            )
    return {"points": points, "segments": segments, "circles": circles}


def plan_geometry(a: AnalyzeResponse) -> dict[str, Any]:
    """The lab plan as geometry, what the lab designer page draws to scale: one layer
    (``setup``) for an analysis, two (``initial``, ``optimal``) for an optimize answer."""
    pairs = (
        [("initial", a.initial), ("optimal", a)]
        if isinstance(a, OptimizeResponse)
        else [("setup", a)]
    )
    layers = []
    for name, answer in pairs:
        layer = plan_layer(answer)
        if layer is not None:
            layers.append({"name": name, **layer})
    return {"study": a.study, "unit": "mm", "frame": "R_f from above", "layers": layers}


#: A plan label: the point's name, where it is (mm), its font size and colour.
Label = tuple[str, float, float, float, Any]


def _plan_layer(ax: Any, a: AnalyzeResponse, style: dict[str, Any]) -> list[Label]:
    """Draw one answer's plan; its points' labels are returned, to be placed once every
    layer is drawn (:func:`_place_labels`)."""
    layer = plan_layer(a)
    if layer is None:
        return []
    for seg in layer["segments"]:
        (x0, y0), (x1, y1) = seg["from"], seg["to"]
        if seg["kind"] == "ruler":
            ax.plot([x0, x1], [y0, y1], lw=3, solid_capstyle="butt", **style)
        else:
            ax.plot([x0, x1], [y0, y1], lw=0.5, alpha=0.45, **style)
    for c in layer["circles"]:
        ax.add_patch(Circle((c["x"], c["y"]), c["r"], fill=False, ls=":", lw=0.8, **style))
    labels: list[Label] = []
    for p in layer["points"]:
        marker, size = {"theodolite": ("^", 8), "mark": ("o", 6)}.get(p["kind"], ("o", 4))
        ax.plot(p["x"], p["y"], marker, ms=size, **style)
        labels.append((p["name"], p["x"], p["y"], 7 if p["kind"] == "target" else 9, style))
    return labels


#: Distances (points) and directions at which a label is tried beside its point, nearest
#: first: a crowded plan (link_parameters' 12 targets) pushes labels outwards.
_RINGS_PT = (3.0, 7.0, 12.0, 18.0, 26.0, 36.0, 48.0)
_DIRECTIONS = 16


def _place_labels(fig: Figure, ax: Any, labels: list[Label]) -> None:
    """Annotate each point with its name where the label meets no other label and no
    point: greedily, on rings of growing distance, with a thin leader line when the label
    had to move off its point.  The axes' limits and aspect are fixed first, so the
    pixel geometry is the drawn one."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not labels:
        return
    canvas = FigureCanvasAgg(fig)
    renderer = canvas.get_renderer()
    ax.autoscale_view()
    ax.apply_aspect()
    px_per_pt = fig.dpi / 72.0
    points = [ax.transData.transform((x, y)) for _, x, y, _, _ in labels]
    taken = [(q[0] - 4, q[1] - 4, q[0] + 4, q[1] + 4) for q in points]  # the markers

    def free(box: tuple[float, float, float, float]) -> bool:
        return all(
            box[2] <= o[0] or o[2] <= box[0] or box[3] <= o[1] or o[3] <= box[1] for o in taken
        )

    for (name, x, y, size, style), q in zip(labels, points, strict=True):
        probe = ax.text(0, 0, name, fontsize=size)
        extent = probe.get_window_extent(renderer)
        probe.remove()
        w, h = extent.width + 2, extent.height + 2
        chosen = None
        for ring in _RINGS_PT:
            for k in range(_DIRECTIONS):
                angle = math.pi / 4 + 2 * math.pi * k / _DIRECTIONS  # up-right first
                dx, dy = ring * math.cos(angle), ring * math.sin(angle)
                cx, cy = q[0] + dx * px_per_pt, q[1] + dy * px_per_pt
                x0 = cx - (0 if dx > 0.3 * ring else w if dx < -0.3 * ring else w / 2)
                y0 = cy - (0 if dy > 0.3 * ring else h if dy < -0.3 * ring else h / 2)
                box = (x0, y0, x0 + w, y0 + h)
                if free(box):
                    chosen = (dx, dy, box, ring)
                    break
            if chosen is not None:
                break
        if chosen is None:  # nowhere free: the outermost up-right place
            ring = _RINGS_PT[-1]
            dx = dy = ring / math.sqrt(2)
            x0, y0 = q[0] + dx * px_per_pt, q[1] + dy * px_per_pt
            chosen = (dx, dy, (x0, y0, x0 + w, y0 + h), ring)
        dx, dy, box, ring = chosen
        taken.append(box)
        ax.annotate(
            name,
            (x, y),
            textcoords="offset points",
            xytext=(dx, dy),
            ha="left" if dx > 0.3 * ring else "right" if dx < -0.3 * ring else "center",
            va="bottom" if dy > 0.3 * ring else "top" if dy < -0.3 * ring else "center",
            fontsize=size,
            arrowprops=(
                {"arrowstyle": "-", "lw": 0.4, "color": style.get("color", "k")}
                if ring > _RINGS_PT[1]
                else None
            ),
            **style,
        )


def _link_plan(a: AnalyzeResponse) -> Figure:
    fig, ax = _subplots(figsize=(7, 2.6))
    s = a.setup
    gauges = sorted(v for k, v in s.items() if k.startswith("x_"))
    length = a.lab.get("link_length_mm", s["L"])
    ax.plot([0, length], [0, 0], lw=6, color="0.6", solid_capstyle="butt")
    ax.plot(0, 0, "s", ms=12, color="k")
    ax.annotate("joint", (0, 0), textcoords="offset points", xytext=(-10, 10))
    for i, x in enumerate(gauges, 1):
        ax.annotate("", (x, 0), (x, -60), arrowprops={"arrowstyle": "->"})
        ax.annotate(f"gauge {i}", (x, -60), ha="center", va="top", fontsize=8)
    ax.annotate("", (s["L"], -5), (s["L"], 80), arrowprops={"arrowstyle": "->", "color": "C3"})
    ax.annotate("load", (s["L"], 80), ha="center", va="bottom", color="C3")
    ax.set(xlabel="distance from the joint centre, mm", yticks=[], ylim=(-120, 130))
    ax.set_title(f"{a.study}: the link from the side")
    return fig


def plan_figure(a: AnalyzeResponse) -> Figure:
    """The lab to scale (mm), the optimum over the initial set-up for an optimize answer."""
    if a.study == "link_compliance":
        return _link_plan(a)
    fig, ax = _subplots(figsize=(7, 6))
    if isinstance(a, OptimizeResponse):
        labels = _plan_layer(ax, a.initial, {"color": "0.65"})
        labels += _plan_layer(ax, a, {"color": "C0"})
        ax.set_title(f"{a.study}: initial (grey) and optimal (blue) set-up")
    else:
        labels = _plan_layer(ax, a, {"color": "C0"})
        ax.set_title(f"{a.study}: the lab seen from above")
    if not ax.lines:
        ax.text(
            0.5, 0.5, "no theodolite geometry in this answer", ha="center", transform=ax.transAxes
        )
    ax.set(xlabel="X along AB, mm", ylabel="Y in front of AB, mm", aspect="equal")
    ax.grid(alpha=0.3)
    _place_labels(fig, ax, labels)
    return fig


# -- budget, ellipses, sweeps ----------------------------------------------------------------


def budget_figure(a: AnalyzeResponse) -> Figure:
    """One panel per estimate: each reading's share of the variance (a bar per reading)."""
    names = list(a.estimates)
    height = 1.2 + 0.28 * len(a.observations) * len(names)
    fig, axes = _subplots(len(names), 1, figsize=(7, min(height, 60)), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        e = a.estimates[name]
        labels = [c.observation for c in e.contributions]
        shares = [100.0 * c.variance_share for c in e.contributions]
        ax.barh(labels, shares, color="C0")
        ax.invert_yaxis()
        ax.set_title(  # the display rule: an angle's errors in arc-seconds, degrees beside
            f"{name}: worst case {display.uncertainty(e.worst_case, e.unit)}, "
            f"u = {display.uncertainty(e.standard_uncertainty, e.unit)}",
            fontsize=9,
        )
        ax.set_xlabel("share of the variance, %")
        ax.tick_params(axis="y", labelsize=7)
    fig.tight_layout()
    return fig


def _plane(region: Any, i: int, j: int) -> tuple[float, float, float]:
    """Width, height and angle (deg) of the region's projection onto coordinates i, j."""
    return _ellipse_2d(region.radii, region.axes, i, j)


def ellipse_figure(a: AnalyzeResponse) -> Figure:
    """The confidence ellipse in every coordinate plane of the region, about the estimate,
    with the polyhedron (zonotope) method's ellipse beside it."""
    region = a.ellipsoid
    if region is None:
        raise ValueError(f"the {a.study} answer has no confidence region to draw")
    names = region.names
    planes = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))] or [(0, 0)]
    fig, axes = _subplots(1, len(planes), figsize=(4.2 * len(planes), 4), squeeze=False)
    for ax, (i, j) in zip(axes[0], planes, strict=True):
        for reg, color, text in (
            (region, "C0", f"{100 * region.coverage:g} % ellipse"),
            (a.zonotope_ellipsoid, "C3", "polyhedron method"),
        ):
            if reg is None:
                continue
            w, h, ang = _plane(reg, i, j)
            ax.add_patch(Ellipse((0, 0), w, h, angle=ang, fill=False, color=color, label=text))
            lim = max(w, h) * 0.6
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
        ax.set(
            xlabel=f"{names[i]} - estimate, {region.unit}",
            ylabel=f"{names[j]} - estimate, {region.unit}",
            aspect="equal",
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{a.study}: confidence regions")
    fig.tight_layout()
    return fig


def shown_unit(unit: str) -> tuple[float, str]:
    """The factor and unit an error is drawn in (the display rule of
    :mod:`service.report.display`): angles in arc-seconds, the rest in their own unit."""
    return (3600.0, "arcsec") if unit == "deg" else (1.0, unit)


def _degrees_beside(ax: Any, fontsize: float | None) -> None:
    """A right-hand axis in degrees beside an axis drawn in arc-seconds."""
    right = ax.secondary_yaxis("right", functions=(lambda a: a / 3600.0, lambda d: d * 3600.0))
    right.set_ylabel("deg", fontsize=fontsize)
    if fontsize is not None:
        right.tick_params(labelsize=7)


def _value(point: Any, name: str, key: str) -> float:
    value = getattr(point.estimates[name], key) if point.estimates else None
    return math.nan if value is None else float(value)


#: A printed value from the thesis's text to mark on a sweep's figure: the swept values at
#: the point, the estimate and the value (the estimate's unit).
Printed = tuple[dict[str, float], str, float]

#: A second axis of at most this many values draws as a family of curves (as the thesis
#: draws its Figs. 5.1-5.11), a longer one as contours.
FAMILY_MAX = 8


#: A4 portrait, inches: a figure of many panels is a grid that fits the page.
PAGE_IN = (8.27, 11.69)
#: The smallest legend text (points).
LEGEND_PT = 7


def _setup_unit(study: str, name: str) -> str:
    """The unit of a study's set-up variable (mm, deg, N), for an axis label."""
    from caldoe.optim.studies import STUDIES

    known = STUDIES.get(study)
    units = {v.name: v.unit for v in known.setup} if known is not None else {}
    return units.get(name, "")


def _grid(n: int) -> tuple[int, int, tuple[float, float]]:
    """Rows, columns and size of a figure of ``n`` panels: one column up to four, then a
    grid of two or three columns, never taller than an A4 page."""
    cols = 1 if n <= 4 else 2 if n <= 10 else 3
    rows = -(-n // cols)
    width = 7.0 if cols == 1 else PAGE_IN[0]
    return rows, cols, (width, min(PAGE_IN[1], 0.5 + 2.6 * rows if cols == 1 else 2.2 * rows))


def sweep_figure(s: SweepResponse, printed: tuple[Printed, ...] = ()) -> Figure:
    """Curves of each estimate's errors over the sweep: one variable, or a family of curves
    for a short second axis; contours for two long axes.  The exact worst case is solid,
    the thesis's (Appendix B) dashed, the standard uncertainty dotted; ``printed`` values
    are crosses in their curve's colour.  Many estimates make a grid that fits a page,
    with one legend for all panels."""
    names = list(s.units)
    rows, cols, size = _grid(len(names))
    fig = Figure(figsize=size, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    x_axis, family = s.axes[0], s.axes[1] if len(s.axes) == 2 else None
    if family is not None and len(family.values) > FAMILY_MAX:
        if len(x_axis.values) > FAMILY_MAX:
            return _contours(s, fig, axes[: len(names), None], names)
        x_axis, family = family, x_axis  # the long axis along x, the short one as curves
    groups = [(None, list(s.points))]
    if family is not None:
        groups = [(v, [p for p in s.points if p.values[family.name] == v]) for v in family.values]
    x = np.array(x_axis.values)
    x_unit = _setup_unit(s.study, x_axis.name)
    shared = cols > 1  # a grid's panels share one legend, below them
    for ax, name in zip(axes, names, strict=False):
        factor, y_unit = shown_unit(s.units[name])
        for g, (value, pts) in enumerate(groups):
            color = f"C{g % 10}"
            tag = "" if value is None else f"{family.name} = {value:g}: "  # type: ignore[union-attr]
            for key, style, text in (
                ("worst_case", "-", "exact"),
                ("thesis_intermediate", "--", "thesis (App. B)"),
                ("standard_uncertainty", ":", "std. uncertainty"),
            ):
                y = factor * np.array([_value(p, name, key) for p in pts], dtype=float)
                if np.isfinite(y).any() and not (key == "standard_uncertainty" and family):
                    ax.plot(x, y, style, color=color, label=f"{tag}{text}")
        undefined = [  # Appendix B's sums singular there (B.3.3 at X = 0): a gap, marked
            p.values[x_axis.name]
            for p in s.points
            if p.estimates
            and p.estimates[name].thesis_intermediate is None
            and any(
                q.estimates and q.estimates[name].thesis_intermediate is not None for q in s.points
            )
        ]
        if undefined:
            ax.plot(
                undefined,
                np.zeros(len(undefined)),
                "v",
                color="0.4",
                ms=5,
                label="App. B undefined (singular)",
            )
        off = [p.values[x_axis.name] for p in s.points if p.status != "ok"]
        if off:  # outside the model's domain or breaking a lab rule
            ax.plot(off, np.zeros(len(off)), "|", color="C3", ms=6, label="outside domain or lab")
        marked = False
        for where, est, val in printed:
            if est != name:
                continue
            g = next(
                (
                    i
                    for i, (v, _) in enumerate(groups)
                    if family is None or where.get(family.name) == v
                ),
                0,
            )
            label = "_" if marked else "printed in the thesis"
            ax.plot(
                where[x_axis.name], factor * val, "x", color=f"C{g % 10}", ms=8, mew=2, label=label
            )
            marked = True
        unit = f", {x_unit}" if x_unit else ""
        ax.set_xlabel(f"{x_axis.name}{unit}", fontsize=8 if shared else None)
        ax.set_ylabel(f"\u0394{name}, {y_unit}", fontsize=8 if shared else None)
        if shared:
            ax.tick_params(labelsize=7)
        if factor != 1.0:
            _degrees_beside(ax, 8 if shared else None)
        ax.grid(alpha=0.3)
        if not any(line.get_label()[:1] != "_" for line in ax.get_lines()):
            ax.text(
                0.5, 0.5, "no point of the sweep is defined", ha="center", transform=ax.transAxes
            )
        elif not shared:
            ax.legend(fontsize=LEGEND_PT, ncol=2)
    if shared:
        handles: dict[str, Any] = {}
        for ax in axes[: len(names)]:
            for line in ax.get_lines():
                handles.setdefault(line.get_label(), line)
        shown = {k: v for k, v in handles.items() if not k.startswith("_")}
        if shown:
            fig.legend(
                list(shown.values()),
                list(shown),
                loc="outside lower center",
                ncol=min(4, len(shown)),
                fontsize=LEGEND_PT,
            )
    title = f"{s.study} sweep" + (" (other variables optimized)" if s.optimize_rest else "")
    fig.suptitle(title)
    return fig


def _contours(s: SweepResponse, fig: Figure, axes: Any, names: list[str]) -> Figure:
    xa, ya = np.array(s.axes[0].values), np.array(s.axes[1].values)
    for ax, name in zip(axes[:, 0], names, strict=True):
        factor, unit = shown_unit(s.units[name])
        z = factor * np.array(
            [p.estimates[name].worst_case if p.estimates else np.nan for p in s.points]
        ).reshape(xa.size, ya.size)
        cs = ax.contourf(xa, ya, z.T, levels=12)
        fig.colorbar(cs, ax=ax, label=f"{name} worst case, {unit}")
        labels = []
        for axis in s.axes:
            unit = _setup_unit(s.study, axis.name)
            labels.append(f"{axis.name}, {unit}" if unit else axis.name)
        ax.set(xlabel=labels[0], ylabel=labels[1])
    fig.suptitle(f"{s.study} sweep")
    return fig


def _ellipse_2d(radii: list[float], axes: list[list[float]], i: int = 0, j: int = 1) -> tuple:  # type: ignore[type-arg]
    a = np.asarray(axes, dtype=float)
    shape = a.T @ np.diag(np.asarray(radii, dtype=float) ** 2) @ a
    vals, vecs = np.linalg.eigh(shape[np.ix_([i, j], [i, j])])
    vals = np.clip(vals, 0.0, None)
    return (
        2 * math.sqrt(vals[1]),
        2 * math.sqrt(vals[0]),
        math.degrees(math.atan2(vecs[1, 1], vecs[0, 1])),
    )


def accuracy_figure(r: PositioningAccuracyResponse) -> Figure:
    """Seed 002: the hand's ellipse of probability concentration and the polygon method's,
    about the nominal position, in each coordinate plane of the space the hand moves in."""
    names = r.covariance.names
    planes = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    fig, axes = _subplots(1, len(planes), figsize=(4.4 * len(planes), 4.2), squeeze=False)
    for ax, (i, j) in zip(axes[0], planes, strict=True):
        lim = 0.0
        for reg, color, text in (
            (r.ellipsoid, "C0", f"ellipse, p = {r.ellipsoid.probability:g}"),
            (r.zonotope_ellipsoid, "C3", "polygon method"),
        ):
            w, h, ang = _ellipse_2d(reg.radii, reg.axes, i, j)
            ax.add_patch(Ellipse((0, 0), w, h, angle=ang, fill=False, color=color, label=text))
            lim = max(lim, 0.6 * max(w, h))
        ax.set(
            xlim=(-lim, lim),
            ylim=(-lim, lim),
            aspect="equal",
            xlabel=f"{names[i]} error, mm",
            ylabel=f"{names[j]} error, mm",
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    joints = ", ".join(f"{q:g}" for q in r.joints)
    fig.suptitle(f"{r.robot} at ({joints}): the hand's confidence regions (seed 002)")
    fig.tight_layout()
    return fig


def path_figure(r: MisalignmentResponse) -> Figure:
    """Seed 003: the tool's position and orientation errors along the straight line.  The
    orientation panel is in arc-seconds (degrees beside): the rotation error's size, and
    xi, the signed turn of Fig. IV.3 (its sign says which way the tool is turned)."""
    assert r.path is not None
    s = np.array([x.s for x in r.path.samples])
    fig, axes = _subplots(2, 1, figsize=(7, 5.4), squeeze=False)
    top, bottom = axes[0, 0], axes[1, 0]
    position = [math.nan if x.position_error_norm is None else x.position_error_norm
                for x in r.path.samples]  # fmt: skip
    top.plot(s, position, "-o", ms=3, label="|E p|")
    top.set(ylabel="position error |E p|, mm")
    factor, unit = shown_unit("deg")
    size = [math.nan if x.rotation_error_deg is None else factor * x.rotation_error_deg
            for x in r.path.samples]  # fmt: skip
    xi = [math.nan if x.xi_deg is None else factor * x.xi_deg for x in r.path.samples]
    bottom.plot(s, size, "-o", ms=3, label="rotation error (its size)")
    bottom.plot(s, xi, "--", label="xi, signed (Fig. IV.3)")
    bottom.axhline(0.0, color="0.5", lw=0.6)
    bottom.set(ylabel=f"orientation error, {unit}")
    _degrees_beside(bottom, None)
    for ax in (top, bottom):
        ax.set(xlabel="fraction of the line covered, s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=LEGEND_PT)
    fig.suptitle(f"{r.robot}: errors along the path (seed 003)")
    fig.tight_layout()
    return fig
