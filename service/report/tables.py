"""Human-readable tables of responses (``--format table``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse
from caldoe.service.report import display


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    sep = "  ".join("-" * w for w in widths)
    body = [
        "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))
        for r in rows
    ]
    return "\n".join([line, sep, *body])


def _g(x: float | None, digits: int = 6) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def sweep_table(r: SweepResponse) -> str:
    """One row per point: the swept values, each estimate's worst case and standard
    uncertainty by the display rules (angles in arc-seconds, degrees beside; lengths
    under 1 mm in micrometres), and the status (with the rules a point breaks)."""
    names = list(r.units)
    swept = [a.name for a in r.axes]
    swept_units = _setup_units(r.study)
    headers = [f"{a} ({swept_units[a]})" if a in swept_units else a for a in swept]
    for n in names:
        headers += [f"{n} worst", f"{n} std"]
    headers.append("status")
    rows = []
    for p in r.points:
        row = [_g(p.values[a]) for a in swept]
        for n in names:
            e = p.estimates[n] if p.estimates else None
            row += [
                "-" if e is None else display.uncertainty(e.worst_case, r.units[n]),
                "-" if e is None else display.uncertainty(e.standard_uncertainty, r.units[n]),
            ]
        row.append(p.status + (f" ({', '.join(p.rules)})" if p.rules else ""))
        rows.append(row)
    units = ", ".join(f"{k} in {v}" for k, v in r.units.items())
    units += "; angles' uncertainties shown in arc-seconds, degrees beside"
    title = (
        f"{r.study} sweep ({r.estimator}{', other variables optimized' if r.optimize_rest else ''})"
    )
    return "\n".join([title, f"errors: {units}; {r.message}", _table(headers, rows)])


def analysis_table(r: AnalyzeResponse, title: str | None = None) -> str:
    parts = [title or f"{r.study} ({r.estimator})"]
    parts.append("set-up: " + ", ".join(f"{k} = {_g(v)}" for k, v in r.setup.items()))
    any_e = next(iter(r.estimates.values()))
    rows = [
        [
            name,
            display.value_with_uncertainty(e.value, e.standard_uncertainty),
            e.unit,
            display.uncertainty(e.worst_case, e.unit),
            "-"
            if e.thesis_intermediate is None
            else display.uncertainty(e.thesis_intermediate, e.unit),
            display.uncertainty(e.standard_uncertainty, e.unit),
            display.uncertainty(e.expanded_uncertainty, e.unit),
        ]
        for name, e in r.estimates.items()
    ]
    headers = ["estimate", "value", "unit", "worst-case", "thesis (B)", "std. u"]
    parts.append(_table([*headers, f"U ({any_e.coverage:g})"], rows))
    parts.append(
        "values rounded to their standard uncertainty, uncertainties to two digits "
        "(GUM 7.2.6); angles' uncertainties in arc-seconds, degrees beside (--format json: "
        "full precision, degrees)"
    )
    top = []
    for name, e in r.estimates.items():
        main = max(e.contributions, key=lambda c: abs(c.variance_share))
        top.append(f"{name}: {main.observation} ({100 * main.variance_share:.0f}% of variance)")
    parts.append("largest contributions: " + "; ".join(top))
    for label, ell in (("ellipsoid", r.ellipsoid), ("zonotope ellipsoid", r.zonotope_ellipsoid)):
        if ell is not None:
            parts.append(
                f"{label} (p = {ell.coverage:g}): radii "
                + ", ".join(_g(x, 4) for x in ell.radii)
                + f" {ell.unit}"
            )
    if r.monte_carlo is not None:
        mc = r.monte_carlo
        parts.append(
            f"Monte Carlo ({mc.valid_samples}/{mc.samples} draws): std ratio "
            + ", ".join(f"{k} {v:.3f}" for k, v in mc.std_ratio.items())
            + f" -- {mc.message}"
        )
    parts += [f"warning: {w}" for w in r.warnings]
    return "\n".join(parts)


def _setup_units(study: str) -> dict[str, str]:
    """Each set-up variable's unit (mm, deg, N), from the study catalogue."""
    from caldoe.optim.studies import STUDIES

    known = STUDIES.get(study)
    return {v.name: v.unit for v in known.setup} if known is not None else {}


def optimize_table(r: OptimizeResponse) -> str:
    parts = [
        f"{r.study}: design status {r.status} ({r.solver.successful_starts}/"
        f"{len(r.solver.starts)} starts converged, {r.solver.time_ms:.0f} ms, "
        f"{r.solver.method}, {r.solver.hessian} Hessian)",
        f"multistart: {len(r.solver.starts)} of {r.solver.starts_planned} starts run; "
        f"{r.solver.stop_reason}",
    ]
    weights = r.objective_weights or dict.fromkeys(r.objective_units, 1.0)
    terms = ", ".join(
        f"{k} in {v}" + ("" if weights.get(k, 1.0) == 1.0 else f" x {_g(weights[k])}")
        for k, v in r.objective_units.items()
    )
    form = "weighted sum of squares" if r.objective_form == "sum_of_squares" else "maximum"
    measure = r.objective_measure.replace("_", " ")
    parts.append(
        f"objective ({form} of the {measure} errors of {terms}): "
        f"initial {_g(r.initial_objective_value)}"
        f" -> best {_g(r.objective_value)}"
    )
    units = _setup_units(r.study)
    rows = [
        [
            k,
            _g(r.initial.setup[k]),
            _g(v),
            units.get(k, ""),
            "free" if k in r.free else "fixed",
            f"[{_g(r.bounds[k][0])}, {_g(r.bounds[k][1])}]",
        ]
        for k, v in r.setup.items()
    ]
    parts.append(_table(["setup", "initial", "best", "unit", "", "bounds"], rows))
    parts.append(analysis_table(r, "best set-up"))
    if r.active_constraints:
        rows = [
            [c.name, c.kind, _g(c.limit), c.unit, _g(c.multiplier, 4)] for c in r.active_constraints
        ]
        parts.append(
            _table(["active constraint", "kind", "limit", "unit", "d obj / d limit"], rows)
        )
    if r.violated_constraints:
        rows = [[c.name, c.field, _g(c.violation, 4), c.unit] for c in r.violated_constraints]
        parts.append(_table(["violated constraint", "field", "by", "unit"], rows))
    return "\n\n".join(parts)


def _angle_error(x_deg: float | None) -> str:
    """An angular error by the display rule: arc-seconds, its degrees beside (signed)."""
    return "-" if x_deg is None else f"{_g(x_deg * 3600.0, 4)} ({_g(x_deg, 4)})"


def misalignment_table(r: Any) -> str:
    """A misalignment answer as text; its angular errors in arc-seconds, degrees beside."""
    parts = [
        f"{r.study}: robot {r.robot} at joints {', '.join(_g(x) for x in r.joints)}",
        f"position error {_g(r.position_error_norm, 4)} mm, rotation "
        f"{_angle_error(r.rotation_error_deg)} arcsec (deg), xi {_angle_error(r.xi_deg)} "
        "arcsec (deg)",
    ]
    parts += [f"  {s.parameter}: {_g(s.position_error, 4)} mm" for s in r.shares]
    if r.path is not None:
        rows = [
            [
                _g(x.time, 3),
                _g(x.s, 3),
                x.status,
                _g(x.position_error_norm, 4),
                _angle_error(x.rotation_error_deg),
                _angle_error(x.xi_deg),
            ]
            if x.joints is not None
            else [_g(x.time, 3), _g(x.s, 3), x.status, "-", "-", "-"]
            for x in r.path.samples
        ]
        heads = ["t", "s", "status", "|E p| mm", "|w| arcsec (deg)", "xi arcsec (deg)"]
        parts.append(_table(heads, rows))
        if r.path.maximum is not None:
            parts.append(
                f"path maximum {_g(r.path.maximum.position_error_norm, 4)} mm at t = "
                f"{_g(r.path.maximum.time, 3)}"
            )
    if r.workspace_maximum is not None:
        w = r.workspace_maximum
        parts.append(
            f"workspace maximum {_g(w.position_error_norm, 4)} mm at joints "
            + ", ".join(_g(x, 5) for x in w.joints)
            + f" ({w.status})"
        )
    return "\n".join(parts)


def accuracy_table(r: Any) -> str:
    """A positioning-accuracy answer as text."""
    parts = [
        f"{r.study}: robot {r.robot} at joints {', '.join(_g(x) for x in r.joints)}",
        "hand at " + ", ".join(_g(x, 6) for x in r.position) + " mm",
    ]
    for label, e in (("ellipsoid", r.ellipsoid), ("zonotope ellipsoid", r.zonotope_ellipsoid)):
        used = f"quantile {e.quantile:.4g}" if e.quantile is not None else f"kappa {e.kappa:.4g}"
        parts.append(
            f"{label} (p = {e.probability:g}, {used}): radii "
            + ", ".join(_g(x, 4) for x in e.radii)
            + " mm"
        )
    if r.monte_carlo is not None:
        parts.append(
            "Monte Carlo: std ratio "
            + ", ".join(f"{x:.3f}" for x in r.monte_carlo.std_ratio)
            + f", coverage {r.monte_carlo.coverage:.3f}"
        )
    return "\n".join(parts)


def inverse_table(r: Any) -> str:
    """An inverse-kinematics answer as text."""
    cfg = ", ".join(f"{k} {v}" for k, v in r.configuration.items())
    head = f"{r.study}: robot {r.robot}, {cfg}; seeded by {r.seeded_by}"
    rows = [
        [
            str(i),
            s.status,
            "-" if s.joints is None else ", ".join(_g(x, 8) for x in s.joints),
            _g(s.position_error_mm, 3),
            str(s.iterations),
        ]
        for i, s in enumerate(r.solutions)
    ]
    table = _table(["target", "status", "joints", "error mm", "iterations"], rows)
    return f"{head}\n\n{table}"


def _parameters_table(params: Any, with_value: bool) -> str:
    """Each parameter's value to the last digit of its two-digit uncertainty (GUM 7.2.6:
    ``Y_c1 2499.9935`` beside ``u 0.0035``, not ``2499.99``); a parameter the data cannot
    identify (u 0 or none) says so instead of showing u 0."""
    head = ["parameter", "thesis", "unit", "nominal"] + (["value"] if with_value else []) + ["u"]

    def known(p: Any) -> bool:
        return p.std is not None and p.std > 0 and math.isfinite(p.std)

    rows = [
        [p.name, p.thesis_name or "-", p.unit, _g(p.nominal)]
        + (
            [display.value_with_uncertainty(p.value, p.std) if known(p) else _g(p.value)]
            if with_value
            else []
        )
        + [display.significant(p.std)[0] if known(p) else "not identifiable"]
        for p in params
    ]
    return _table(head, rows)


def pose_design_table(r: Any) -> str:
    """A pose-design answer as text."""
    d = r.design
    parts = [
        f"{r.study}: robot {r.robot}, {len(r.poses)} poses, {r.criterion}-optimal "
        f"({r.weighting} weights): {r.status}" + (f" ({r.message})" if r.message else ""),
        "criterion: "
        + ", ".join(f"{k} {_g(v, 6)}" for k, v in r.steps.items())
        + f"; relaxation bound {_g(r.relaxation_bound, 6)}, gap {_g(r.gap, 3)}",
        _table(
            ["pose", "joints (deg)", "point (mm)", "u (mm)"],
            [
                [
                    str(i),
                    ", ".join(_g(x, 5) for x in p.joints),
                    ", ".join(_g(x, 6) for x in p.point),
                    ", ".join(_g(x, 2) for x in p.point_std),
                ]
                for i, p in enumerate(r.poses)
            ],
        ),
        _parameters_table(d.parameters, with_value=False)
        if r.comparison is None
        else _table(
            ["parameter", "unit", "u designed", "u your poses"],
            [
                [a.name, a.unit, _g(a.std, 3), _g(b.std, 3)]
                for a, b in zip(d.parameters, r.comparison.parameters, strict=True)
            ],
        ),
        "observability: "
        + ", ".join(
            f"{k} {_g(getattr(d.observability, k), 4)}" for k in ("O1", "O2", "O3", "O4", "O5")
        ),
    ]
    return "\n\n".join(parts)


def identification_table(r: Any) -> str:
    """An identification answer as text."""
    parts = [
        f"{r.study}: robot {r.robot}: {r.status}; residual rms {_g(r.residual_rms_mm, 3)} mm, "
        f"chi2 {_g(r.chi2, 4)} on {r.degrees_of_freedom} degrees of freedom",
        _parameters_table(r.parameters, with_value=True),
    ]
    parts += [c.text for c in r.identifiability.combinations]
    return "\n\n".join(parts)


def cross_coupling_table(r: Any) -> str:
    """A cross-coupling answer as text."""
    rows = [
        [
            c.joints,
            _g(c.delta_deg, 5),
            _g(c.sigma, 4),
            _g(c.standard_uncertainty, 2),
            _g(c.per_revolution_deg, 4),
        ]
        for c in r.couplings
    ]
    text = _table(["jk", "delta deg", "sigma_jk", "u", "per 360 deg"], rows) if rows else ""
    if r.compensation_checks:
        checks = [
            [
                c.joints,
                _g(c.predicted_reading_deg, 6),
                _g(c.reading_deg, 6),
                _g(c.correction_deg, 3),
                _g(c.expanded_uncertainty, 2),
            ]
            for c in r.compensation_checks
        ]
        heads = ["jk", "predicted deg", "read deg", "to correct deg", "U"]
        text += ("\n\n" if text else "") + "compensation (4.7.2)\n" + _table(heads, checks)
    return text


def transmission_table(r: Any) -> str:
    k = _g(r.k, 5) + ("" if r.k_std is None else f" +- {_g(r.k_std, 2)}")
    return (
        f"{r.study}: K = A sin(k theta), A = {_g(r.amplitude_deg, 4)} +- "
        f"{_g(r.amplitude_std_deg, 2)} deg, k = {k}; chi2 {_g(r.chi2, 4)} on "
        f"{r.degrees_of_freedom} degrees of freedom"
    )


def backlash_table(r: Any) -> str:
    rows = [
        [name, _g(b.stiffness_Nm_per_deg, 5), _g(b.stiffness_std, 2), _g(b.intercept_deg, 4)]
        for name, b in (("loading", r.loading), ("unloading", r.unloading))
        if b is not None
    ]
    text = _table(["branch", "K N*m/deg", "u", "intercept deg"], rows)
    if r.dead_zone_deg is not None:
        text += f"\n\ndead zone {_g(r.dead_zone_deg, 4)} deg"
    for name, fit in (("loading", r.loading_two_slope), ("unloading", r.unloading_two_slope)):
        if fit is not None:
            text += (
                f"\n\n{name}, two slopes: K {_g(fit.below.stiffness_Nm_per_deg, 5)} N*m/deg "
                f"below {_g(fit.threshold_Nm, 4)} N*m, {_g(fit.above.stiffness_Nm_per_deg, 5)} "
                f"above (offset {_g(fit.offset_deg, 3)} deg)"
            )
    return text


def joint_misalignment_table(r: Any) -> str:
    return (
        f"{r.study}: Delta alpha = {_g(r.delta_alpha_deg, 4)} +- {_g(r.delta_alpha_std_deg, 2)}"
        f" deg, Delta theta = {_g(r.delta_theta_deg, 4)} +- {_g(r.delta_theta_std_deg, 2)} deg"
    )


def dynamics_table(r: Any) -> str:
    """A dynamics answer as text: peaks, deviations and each misalignment's share."""
    n = len(r.peak_torque)
    head = ["", *[f"joint {j + 1}" for j in range(n)]]
    rows = [
        ["peak torque", *[_g(x, 4) for x in r.peak_torque]],
        ["max deviation", *[_g(x, 3) for x in r.max_deviation]],
        ["max deviation %", *[_g(x, 3) for x in r.max_deviation_percent]],
    ]
    rows += [
        [f"{s.parameter} alone %", *[_g(x, 3) for x in s.max_deviation_percent]] for s in r.shares
    ]
    return f"{r.study}: {r.robot}, {len(r.samples)} samples ({', '.join(r.units)})\n\n" + _table(
        head, rows
    )


def joint_correction_table(r: Any) -> str:
    """Corrected joint angles with their standard uncertainty."""
    n = len(r.corrected[0]) if r.corrected else 0
    rows = [
        [str(i), *[f"{_g(v, 7)} +- {_g(s, 2)}" for v, s in zip(row, std, strict=True)]]
        for i, (row, std) in enumerate(zip(r.corrected, r.std, strict=True))
    ]
    return f"{r.study} (degrees)\n\n" + _table(
        ["pose", *[f"joint {j + 1}" for j in range(n)]], rows
    )


def _external_um(mm: float | None) -> str:
    """External reliability in um, or "no check" where it is unbounded (null)."""
    return "no check" if mm is None else f"{1000 * mm:.1f}"


def network_table(r: Any) -> str:
    """Targets with their uncertainty and external reliability; the observations a w-test
    flags or data snooping rejected; the global test."""
    head = f"{r.study} ({r.mode}): {r.message}\n\n"
    if r.status != "converged":
        head = (
            f"NOT CONVERGED: the {r.study} adjustment did not converge; its numbers below "
            f"are not an estimate (check the units and the approximate layout)\n{head}"
        )
    if r.warnings:
        head += "".join(f"warning: {w}\n" for w in r.warnings) + "\n"
    targets = _table(
        ["target", "X mm", "Y mm", "Z mm", "u_X um", "u_Y um", "u_Z um", "ext. rel. um"],
        [
            [
                t.name + (" (fixed)" if t.fixed else ""),
                f"{t.X:.3f}",
                f"{t.Y:.3f}",
                f"{t.Z:.3f}",
                *[f"{1000 * s:.1f}" for s in t.sigma_mm],
                _external_um(t.external_mm),
            ]
            for t in r.targets
        ],
    )
    worst = sorted(r.observations, key=lambda o: o.redundancy)[:5]
    weakest = _table(
        ["station", "target", "kind", "r", "MDB", "unit", "ext. rel. um"],
        [
            [
                o.station,
                o.target,
                o.kind,
                f"{o.redundancy:.3f}",
                "no check" if not o.controlled else "-" if o.mdb is None else _g(o.mdb, 3),
                o.error_unit,
                _external_um(o.external_mm),
            ]
            for o in worst
        ],
    )
    out = head + targets + "\n\nThe least controlled observations:\n\n" + weakest
    if r.rejected:
        out += "\n\nRejected by data snooping:\n\n" + _table(
            ["index", "station", "target", "kind", "w"],
            [[str(x.index), x.station, x.target, x.kind, f"{x.w:.2f}"] for x in r.rejected],
        )
    return out


def network_design_table(r: Any) -> str:
    """The designed stations against the request's, what holds them there, what a tighter
    floor costs and the trade-off over the number of stations."""
    out = f"{r.study}: {r.status}: {r.message}\n\n"
    if r.stations:
        out += _table(
            ["station", "X mm", "Y mm", "Z mm", "from X", "from Y", "from Z"],
            [
                [
                    s.name,
                    f"{s.X:.1f}",
                    f"{s.Y:.1f}",
                    f"{s.Z:.1f}",
                    *(["-"] * 3 if s.initial is None else [f"{s.initial[a]:.1f}" for a in "XYZ"]),
                ]
                for s in r.stations
            ],
        )
    if r.active:
        out += "\n\nWhat holds the layout:\n" + "\n".join(f"  - {t}" for t in r.active)
    if r.floor_costs:
        out += "\n\nTighter floors:\n" + "\n".join(f"  - {c.text}" for c in r.floor_costs)
    if r.trade_off:

        def um(v: float | None) -> str:
            return "-" if v is None else f"{1000 * v:.1f}"

        out += "\n\nHow many stations:\n\n" + _table(
            [
                "K",
                "objective um",
                "worst MDB arcsec",
                "worst MDB um",
                "smallest r",
                "buys um",
                "status",
            ],
            [
                [
                    str(t.K),
                    um(t.objective),
                    "-" if t.worst_mdb_arcsec is None else _g(t.worst_mdb_arcsec, 3),
                    um(t.worst_mdb_mm),
                    "-" if t.smallest_r is None else f"{t.smallest_r:.3f}",
                    um(t.buys),
                    t.status,
                ]
                for t in r.trade_off
            ],
        )
    return out


#: The text form of each plain-data study's answer.
def robot_calibration_table(r: Any) -> str:
    """A calibration: errors before and after, the global test, the parameters."""
    a = r.model_dump(mode="json") if hasattr(r, "model_dump") else r
    sets = [("fit", a["fit"])]
    sets += [
        (k, a["validation"][k])
        for k in ("holdout", "not_selected", "kfold")
        if k in a["validation"]
    ]
    out = [
        f"{a['robot']}: {a['status']}, {a['poses']['used']} readings used, "
        f"{a['poses']['rejected']} rejected"
    ]
    out.append(
        _table(
            ["set", "mean before mm", "mean after mm", "RMS after mm", "max after mm"],
            [
                [
                    k,
                    f"{v['before']['mean_mm']:.4g}",
                    f"{v['after']['mean_mm']:.4g}",
                    f"{v['after']['rms_mm']:.4g}",
                    f"{v['after']['max_mm']:.4g}",
                ]
                for k, v in sets
            ],
        )
    )
    st = a["statistics"]
    out.append(
        f"global test {'passed' if st['global_test_passed'] else 'failed'}: s0 "
        f"{st['sigma0']:.4g}, f {st['dof']}; condition number "
        f"{a['identifiability']['condition_number']:.4g}"
    )
    for k in ("holdout", "not_selected"):
        conf = a["validation"].get(k, {}).get("conformity")
        if conf:
            out.append(
                f"conformity ({k}, tolerance {conf['tolerance_mm']:g} mm): {conf['statement']}"
            )
    out.append(
        _table(
            ["parameter", "unit", "calibrated", "correction", "std"],
            [
                [
                    p["name"],
                    p["unit"],
                    f"{p['value']:.6g}",
                    f"{p['correction']:.4g}",
                    "no check" if p["std"] is None else f"{p['std']:.3g}",
                ]
                for p in a["parameters"]
                if p["identified"]
            ],
        )
    )
    out += [f"warning: {w}" for w in a["warnings"]]
    return "\n".join(out)


STUDY_TABLES = {
    "positioning_accuracy": accuracy_table,
    "misalignment": misalignment_table,
    "inverse_kinematics": inverse_table,
    "pose_design": pose_design_table,
    "identification": identification_table,
    "cross_coupling": cross_coupling_table,
    "transmission_error": transmission_table,
    "backlash": backlash_table,
    "joint_misalignment": joint_misalignment_table,
    "dynamics": dynamics_table,
    "joint_correction": joint_correction_table,
    "network": network_table,
    "network_design": network_design_table,
    "robot_calibration": robot_calibration_table,
}
