"""``robot_calibration``: a real arm calibrated from its measurement files, end to end.

Plain data in and out (mm, degrees, arc-seconds).  The measured poses' CSV
(:mod:`.poses_csv`) and the arm (a preset of :mod:`.arms` or a DH table) become the
calibration model (:mod:`.model`); the identifiable parameters are chosen and estimated
with the global test and data snooping over poses (:mod:`.identify`); the calibration is
validated on a hold-out CSV and by k-fold cross-validation, with ISO 9283 figures for
repeated poses and an ISO 14253-1 statement against a tolerance (:mod:`.validate`); the
answer carries the DH table, its covariance and a URDF (:mod:`.export`).  With
``selection``, the poses to identify from are first chosen from the file by index
(:mod:`.select`) and the others validate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.robot import Link
from caldoe.optim.robotcal import export, identify, select, validate
from caldoe.optim.robotcal.arms import arm_preset
from caldoe.optim.robotcal.model import GRAVITY, ArmModel
from caldoe.optim.robotcal.poses_csv import MeasuredPoses, read_poses

NAME = "robot_calibration"
TITLE = "Calibration of a real arm from measured poses: identify, validate, export"
REFERENCE = "Rajagopalan 1986 ch. 6; Hayati 1983; ISO 9283; ISO 14253-1; Baarda 1968"
_DEG = math.pi / 180.0
#: What turns a spec sheet's MPE into a standard uncertainty.
DIVISORS = {"rectangular": math.sqrt(3.0), "normal_95": 1.959964}


def _links(robot: Mapping[str, Any]) -> tuple[tuple[Link, ...], tuple | None, tuple | None, str]:
    if robot.get("preset"):
        pre = arm_preset(str(robot["preset"]))
        links = tuple(
            Link(convention="dh", a=a, alpha=al, d=d, theta=th) for a, al, d, th in pre.dh
        )
        masses, coms = pre.masses, pre.coms_mm
        name = pre.name
    else:
        rows = robot.get("links") or []
        if not rows:
            raise InvalidInput("robot", "give a preset or the links of a DH table")
        links = tuple(
            Link(
                type=r.get("type", "revolute"),
                convention={"mdh": "craig"}.get(
                    r.get("convention", "dh"), r.get("convention", "dh")
                ),
                theta=float(r.get("theta_deg", 0.0)) * _DEG,
                d=float(r.get("d_mm", 0.0)),
                a=float(r.get("a_mm", 0.0)),
                alpha=float(r.get("alpha_deg", 0.0)) * _DEG,
                gamma=float(r.get("beta_deg", 0.0)) * _DEG,
            )
            for r in rows
        )
        masses, coms, name = None, None, str(robot.get("name", "arm"))
    if robot.get("masses_kg") is not None:
        masses = tuple(float(m) for m in robot["masses_kg"])
        coms = tuple(tuple(float(v) for v in c) for c in robot.get("coms_mm") or [])
        if len(masses) != len(links) or len(coms) != len(links):
            raise InvalidInput(
                "robot.masses_kg",
                f"give a mass and a centre of mass for each of the {len(links)} links",
            )
    return links, masses, coms, name


def _base(spec: Mapping[str, Any] | None) -> np.ndarray:
    s = spec or {}
    t = export._trans(
        float(s.get("X_mm", 0.0)), float(s.get("Y_mm", 0.0)), float(s.get("Z_mm", 0.0))
    )
    r = (
        export._rot("z", float(s.get("rz_deg", 0.0)) * _DEG)
        @ export._rot("y", float(s.get("ry_deg", 0.0)) * _DEG)
        @ export._rot("x", float(s.get("rx_deg", 0.0)) * _DEG)
    )
    return t @ r


def model_from(request: Mapping[str, Any], targets: list[str]) -> ArmModel:
    """The calibration model the request asks for."""
    links, masses, coms, name = _links(request["robot"])
    given = dict(request.get("tools") or {})
    for t in given:
        if t not in targets:
            raise InvalidInput(
                f"tools.{t}", f"no reading of target {t!r} in poses_csv; its targets: {targets}"
            )
    tools = {t: tuple(float(v) for v in given.get(t, (0.0, 0.0, 0.0))) for t in targets}
    mode = request.get("compliance", "none")
    n = len(links)
    pairs: tuple[tuple[int, int], ...] = ()
    if request.get("compliance_pairs"):
        pairs = tuple((int(a) - 1, int(b) - 1) for a, b in request["compliance_pairs"])
    elif mode == "full":
        pairs = tuple((i, j) for i in range(n) for j in range(i + 1, n))
    spec = request.get("transmission") or {}
    trans: tuple[tuple[int, int], ...] = ()
    if spec:
        joints = spec.get("joints") or "all"
        joints = range(1, n + 1) if joints == "all" else joints
        trans = tuple((int(j) - 1, int(h)) for j in joints for h in spec.get("harmonics") or [1])
    return ArmModel(
        links,
        _base(request.get("base")),
        tools,
        masses,
        coms,
        tuple(request.get("gravity") or GRAVITY),
        mode != "none" or bool(pairs),
        trans,
        pairs,
        _payload(request.get("payload")),
        name,
    )


def _payload(spec: Mapping[str, Any] | None) -> tuple[float, tuple[float, float, float]] | None:
    if not spec:
        return None
    com = tuple(float(v) for v in spec.get("com_mm") or (0.0, 0.0, 0.0))
    return float(spec["mass_kg"]), (com[0], com[1], com[2])


def covariances(
    request: Mapping[str, Any], poses: MeasuredPoses, field: str
) -> tuple[np.ndarray, list[str]]:
    """Each reading's covariance (N, 3, 3, mm^2) by the request's weighting."""
    weighting = request.get("weighting", "equal")
    n = len(poses)
    warnings: list[str] = []
    if weighting == "per_point":
        if poses.cov is None:
            raise InvalidInput(
                "weighting",
                f"per_point needs each point's uncertainty in {field}: sx_mm, sy_mm, sz_mm or "
                "cov_xx_mm2 .. cov_zz_mm2",
            )
        return poses.cov, warnings
    if weighting == "instrument":
        spec = request.get("instrument") or {}
        a_um, b_um = float(spec.get("mpe_um", 15.0)), float(spec.get("mpe_um_per_m", 6.0))
        divisor = DIVISORS[spec.get("distribution", "rectangular")]
        if spec.get("position_mm") is None:
            warnings.append(
                "instrument.position_mm is not given: the distances of the MPE's length term "
                "are taken from the measuring frame's origin"
            )
        at = np.asarray(spec.get("position_mm") or (0.0, 0.0, 0.0), dtype=float)
        dist_m = np.linalg.norm(poses.xyz - at, axis=1) / 1000.0
        u = (a_um + b_um * dist_m) / 1000.0 / divisor
        return u[:, None, None] ** 2 * np.eye(3), warnings
    sigma = float(request.get("sigma_mm", 0.015))
    return np.tile(np.eye(3) * sigma**2, (n, 1, 1)), warnings


def _data(
    request: Mapping[str, Any], poses: MeasuredPoses, model: ArmModel, field: str
) -> tuple[identify.Data, list[str]]:
    if poses.dof != model.dof:
        raise InvalidInput(
            f"{field}.header", f"the file has {poses.dof} joint columns, the arm {model.dof} joints"
        )
    cov, warnings = covariances(request, poses, field)
    index = {t: k for k, t in enumerate(model.target_names)}
    for i, t in enumerate(poses.target):
        if t not in index:
            raise InvalidInput(f"{field}.line{poses.lines[i]}.target", f"unknown target {t!r}")
    target = np.array([index[t] for t in poses.target])
    return identify.Data(poses.q, target, poses.xyz, cov, poses.pose), warnings


def candidates_of(request: Mapping[str, Any], model: ArmModel) -> list[str]:
    chosen = request.get("parameters", "all")
    if chosen == "all":
        return list(model.names)
    if chosen == "geometric":
        return model.geometric
    unknown = [c for c in chosen if c not in model.index]
    if unknown:
        raise InvalidInput(
            "parameters", f"unknown parameter {unknown[0]!r}; known: {list(model.names)}"
        )
    return [n for n in model.names if n in set(chosen)]


def _priors(request: Mapping[str, Any], model: ArmModel) -> dict[str, float]:
    out = {}
    for name, value in (request.get("prior_std") or {}).items():
        if name not in model.index:
            raise InvalidInput(
                f"prior_std.{name}", f"unknown parameter; known: {list(model.names)}"
            )
        out[name] = float(value) / model.parameters[model.index[name]].to_api
    return out


def _words(dep: identify.Dependence, model: ArmModel) -> str:
    parts = []
    for name, c in list(dep.combination.items())[:4]:
        ratio = (
            c
            * model.parameters[model.index[dep.name]].to_api
            / model.parameters[model.index[name]].to_api
        )
        parts.append(f"{ratio:+.3g} {name}")
    what = "inseparable from" if dep.exact else f"nearly dependent (ratio {dep.ratio:.1e}) on"
    combo = " ".join(parts) if parts else "nothing: it moves no measured point"
    return f"{dep.name} is {what} {combo}; held at its nominal value"


def _options(request: Mapping[str, Any], model: ArmModel) -> dict[str, Any]:
    return {
        "rank_tolerance": float(request.get("rank_tolerance", 1e-4)),
        "prior": _priors(request, model),
        "alpha_global": float(request.get("alpha_global", 0.05)),
        "alpha0": float(request.get("alpha0", 0.001)),
    }


def calibrate(
    model: ArmModel, data: identify.Data, candidates: list[str], request: Mapping[str, Any]
) -> identify.Fit:
    return identify.fit_with_snooping(
        model,
        data,
        candidates,
        snooping=bool(request.get("snooping", True)),
        max_rejected=request.get("max_rejected"),
        **_options(request, model),
    )


def _predicted_cov(model: ArmModel, fit: identify.Fit, data: identify.Data) -> np.ndarray:
    cols = [model.index[c] for c in fit.identifiability.kept]
    jac = model.jacobian(data.q, data.target, fit.p)[:, cols].reshape(len(data.pose), 3, -1)
    return np.einsum("nia,ab,njb->nij", jac, fit.covariance, jac)


def _per_pose(
    data: identify.Data, before: np.ndarray, after: np.ndarray, lines: tuple[int, ...]
) -> list[dict]:
    return [
        {
            "pose": data.pose[i],
            "line": lines[i],
            "before_mm": float(np.linalg.norm(before[i])),
            "after_mm": float(np.linalg.norm(after[i])),
            "error_mm": after[i].tolist(),
        }
        for i in range(len(data.pose))
    ]


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    started = time.perf_counter()
    if not request.get("poses_csv"):
        raise InvalidInput("poses_csv", "the measured poses are needed (see examples/wam/grid.csv)")
    poses = read_poses(request["poses_csv"], "poses_csv")
    targets = list(dict.fromkeys(poses.target))
    holdout = (
        read_poses(request["holdout_csv"], "holdout_csv") if request.get("holdout_csv") else None
    )
    if holdout is not None:
        targets += [t for t in dict.fromkeys(holdout.target) if t not in targets]
    model = model_from(request, targets)
    candidates = candidates_of(request, model)
    data, warnings = _data(request, poses, model, "poses_csv")
    budget.admit("poses_csv", 3 * len(poses) * len(model.names) * 20, "Jacobian numbers")
    selection = None
    train_rows = np.arange(len(poses))
    if request.get("selection"):
        selection = _select(request["selection"], model, data, candidates, request)
        train_rows = np.array(selection["rows"])
    train = data.subset(train_rows)
    fit = calibrate(model, train, candidates, request)
    used = train.subset(fit.rows)
    std = fit.std()
    nominal_res = used.xyz - model.points(used.q, used.target, model.nominal)
    answer: dict[str, Any] = {
        "study": NAME,
        "robot": model.name,
        "status": "converged" if fit.converged else "not_converged",
        "iterations": fit.iterations,
        "poses": {
            "given": len(set(poses.pose)),
            "readings": len(poses),
            "used": len(fit.rows),
            "rejected": len(fit.rejected),
        },
        "parameters": _parameter_rows(model, fit, std),
        "identifiability": {
            "identified": list(fit.identifiability.kept),
            "not_identified": [
                {
                    "name": d.name,
                    "ratio": d.ratio,
                    "exact": d.exact,
                    "combination": d.combination,
                    "words": _words(d, model),
                }
                for d in fit.identifiability.dependent
            ],
            "condition_number": fit.identifiability.condition_number,
            "rank_tolerance": fit.identifiability.rank_tolerance,
        },
        "statistics": _statistics(fit),
        "fit": {
            "before": validate.error_summary(nominal_res),
            "after": validate.error_summary(fit.residuals),
        },
        "residuals": [
            {
                "pose": used.pose[i],
                "line": poses.lines[train_rows[fit.rows[i]]],
                "residual_mm": fit.residuals[i].tolist(),
                "norm_mm": float(np.linalg.norm(fit.residuals[i])),
                "w_max": float(np.max(np.abs(fit.w[i]))),
                "F": float(fit.pose_f[i]),
            }
            for i in range(len(fit.rows))
        ],
        "rejected": [{**r, "line": poses.lines[poses.pose.index(r["pose"])]} for r in fit.rejected],
        "warnings": warnings,
    }
    answer["validation"] = _validation(
        request, model, fit, data, train_rows, holdout, candidates, poses
    )
    if selection is not None:
        answer["selection"] = {k: v for k, v in selection.items() if k != "rows"}
    rows = export.dh_rows(model, fit.p, std)
    answer["dh_table"] = rows
    answer["dh_csv"] = export.dh_csv(rows)
    answer["covariance"] = {
        "parameters": list(fit.identifiability.kept),
        "matrix": _api_cov(model, fit).tolist(),
    }
    answer["urdf"] = export.urdf(model, fit.p)
    if fit.scaled:
        answer["warnings"].append(
            f"the global test fails (s0 = {math.sqrt(fit.variance_factor):.3g}): the residuals are "
            "larger than the weights say (unmodelled error); the standard deviations are "
            "scaled by s0"
        )
    near = [d for d in fit.identifiability.dependent if not d.exact]
    if near:
        answer["warnings"].append(
            f"{len(near)} nearly dependent parameter(s) held at their nominal values: "
            + "; ".join(_words(d, model) for d in near[:3])
        )
    answer["elapsed_s"] = time.perf_counter() - started
    return answer


def _parameter_rows(model: ArmModel, fit: identify.Fit, std: dict[str, float]) -> list[dict]:
    out = []
    for par in model.parameters:
        k = model.index[par.name]
        s = std.get(par.name)
        out.append(
            {
                "name": par.name,
                "kind": par.kind,
                "unit": {
                    "angle": "deg",
                    "length": "mm",
                    "compliance": "arcsec/(N m)",
                    "transmission": "arcsec",
                }[par.kind],
                "nominal": par.nominal * par.to_api,
                "value": float(fit.p[k] * par.to_api),
                "correction": float((fit.p[k] - par.nominal) * par.to_api),
                "std": None if s is None else float(s * par.to_api),
                "identified": s is not None,
            }
        )
    return out


def _api_cov(model: ArmModel, fit: identify.Fit) -> np.ndarray:
    f = np.array([model.parameters[model.index[n]].to_api for n in fit.identifiability.kept])
    return fit.covariance * np.outer(f, f)


def _statistics(fit: identify.Fit) -> dict[str, Any]:
    s0 = math.sqrt(fit.variance_factor) if fit.variance_factor == fit.variance_factor else None
    return {
        "omega": fit.omega,
        "dof": fit.dof,
        "variance_factor": fit.variance_factor,
        "sigma0": s0,
        "chi2_quantile": fit.chi2_quantile,
        "global_test_passed": fit.test_passed,
        "std_scaled": fit.scaled,
        "pose_test_quantile": fit.f_quantile,
    }


def _validation(
    request: Mapping[str, Any],
    model: ArmModel,
    fit: identify.Fit,
    data: identify.Data,
    train_rows: np.ndarray,
    holdout: MeasuredPoses | None,
    candidates: list[str],
    poses: MeasuredPoses,
) -> dict[str, Any]:
    spec = dict(request.get("validation") or {})
    out: dict[str, Any] = {}
    sets = []
    if holdout is not None:
        hd, _ = _data(request, holdout, model, "holdout_csv")
        sets.append(("holdout", hd, holdout.lines))
    rest = np.setdiff1d(np.arange(len(data.pose)), train_rows)
    if rest.size:
        sets.append(("not_selected", data.subset(rest), tuple(poses.lines[i] for i in rest)))
    for label, d, lines in sets:
        before = d.xyz - model.points(d.q, d.target, model.nominal)
        after = d.xyz - model.points(d.q, d.target, fit.p)
        block: dict[str, Any] = {
            "before": validate.error_summary(before),
            "after": validate.error_summary(after),
            "per_pose": _per_pose(d, before, after, lines),
        }
        targets = tuple(model.target_names[t] for t in d.target)
        iso = validate.iso9283(d.pose, targets, d.xyz, model.points(d.q, d.target, fit.p))
        if iso:
            block["iso9283"] = iso
        if spec.get("tolerance_mm") is not None:
            block["conformity"] = validate.conformity(
                after,
                _predicted_cov(model, fit, d),
                d.cov,
                float(spec["tolerance_mm"]),
                float(spec.get("coverage_factor", 2.0)),
            )
        out[label] = block
    k = spec.get("kfold")
    k = (5 if holdout is None else 0) if k is None else int(k)
    if k >= 2:
        out["kfold"] = _kfold(
            request, model, data.subset(train_rows), candidates, k, int(spec.get("seed", 0))
        )
    return out


def _kfold(
    request: Mapping[str, Any],
    model: ArmModel,
    data: identify.Data,
    candidates: list[str],
    k: int,
    seed: int,
) -> dict[str, Any]:
    poses = len(set(data.pose))
    if k > poses:
        raise InvalidInput(
            "validation.kfold", f"{k} folds of {poses} poses: give at most one fold a pose"
        )
    folds = validate.kfold_assignment(data.pose, k, seed)
    before, after = [], []
    for f in range(k):
        budget.check("k-fold cross-validation", "validation.kfold")
        train, test = np.flatnonzero(folds != f), np.flatnonzero(folds == f)
        try:
            sub = calibrate(model, data.subset(train), candidates, {**request, "snooping": False})
        except InvalidInput as exc:  # a fold too small to identify from
            raise InvalidInput(
                "validation.kfold",
                f"fold {f + 1} of {k} leaves {len(train)} readings to identify from: {exc.rule}",
            ) from exc
        t = data.subset(test)
        before.append(t.xyz - model.points(t.q, t.target, model.nominal))
        after.append(t.xyz - model.points(t.q, t.target, sub.p))
    return {
        "folds": k,
        "seed": seed,
        "before": validate.error_summary(np.vstack(before)),
        "after": validate.error_summary(np.vstack(after)),
    }


def _select(
    spec: Mapping[str, Any],
    model: ArmModel,
    data: identify.Data,
    candidates: list[str],
    request: Mapping[str, Any],
) -> dict[str, Any]:
    count = int(spec.get("count", 30))
    criterion = spec.get("criterion", "prediction")
    jw = identify._whiten(
        identify.whiteners(data.cov), model.jacobian(data.q, data.target, model.nominal)
    )
    ident = identify.choose_identifiable(
        jw, model.names, candidates, float(request.get("rank_tolerance", 1e-4))
    )
    cols = [model.index[c] for c in ident.kept]
    rows = jw[:, cols].reshape(len(data.pose), 3, -1)
    chosen, value, sweeps = select.choose(rows, count, criterion, q=data.q)
    return {
        "criterion": criterion,
        "count": count,
        "indices": chosen,
        "poses": [data.pose[i] for i in chosen],
        "value": value,
        "exchange_sweeps": sweeps,
        "rows": chosen,
    }
