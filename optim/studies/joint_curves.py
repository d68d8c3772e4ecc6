"""Fits of measured joint curves: transmission error (5.4.2) and backlash (4.5).

* ``transmission_error``: the error between the measured joint angle and the controller's
  reading follows ``K(theta) = A sin(k theta)`` (thesis: ``K_4 = 0.050 sin(9/10 theta_4)``,
  ``K_6 = 0.047 sin(9/5 theta_6)``).  ``A`` is fitted by weighted least squares for a given
  ``k``, or ``A`` and ``k`` together (a grid over ``k``, then Gauss-Newton), with the
  measurement's standard uncertainty as the weight; the answer gives ``A``, ``k``, their
  standard uncertainties and correlation, and the chi-square of the fit.
* ``backlash``: deflections under loads applied then removed.  Each branch is a line
  ``theta = theta_0 + N L cos(theta_i) / K``: its slope gives a stiffness, and the gap
  between the branches' intercepts is the dead zone the thesis calls backlash.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput

_DEG = math.pi / 180.0


def _series(values: Any, field: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(values if values is not None else (), dtype=float).ravel()
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise InvalidInput(field, "needs finite numbers")
    if n is not None and arr.size != n:
        raise InvalidInput(field, f"needs {n} values, one per reading")
    return arr


def _std(spec: Any, n: int, field: str) -> np.ndarray:
    s = (
        np.broadcast_to(np.asarray(spec, dtype=float), (n,))
        if np.ndim(spec) == 0
        else _series(spec, field, n)
    )
    if np.any(s < 1e-9) or np.any(s > 1e3):
        raise InvalidInput(field, "standard uncertainties must lie between 1e-9 and 1000 deg")
    return np.asarray(s, dtype=float)


_GRID_NUMBERS = 2_000_000  # grid values held at once: memory stays flat in the readings


def _rows(grid: np.ndarray, n: int) -> Iterator[np.ndarray]:
    """``grid`` in pieces of at most ``_GRID_NUMBERS / n`` values, the deadline checked
    before each piece after the first."""
    step = max(1, _GRID_NUMBERS // max(n, 1))
    for i in range(0, grid.size, step):
        if i:
            budget.check("the transmission-error grid over k", "controller_deg")
        yield grid[i : i + step]


def _grid_chi2(ks: np.ndarray, th: np.ndarray, err: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The chi-square of the best amplitude at each ``k`` of ``ks``."""
    sg = np.sin(np.outer(ks, th))
    den = np.maximum(sg**2 @ w, 1e-300)
    amps = (sg * err) @ w / den
    return np.asarray(((err - amps[:, None] * sg) ** 2) @ w)


def fit_sine(
    theta_deg: np.ndarray, error_deg: np.ndarray, std_deg: np.ndarray, k: float | None
) -> dict[str, Any]:
    """Weighted least squares of ``error = A sin(k theta)``."""
    th = theta_deg * _DEG
    w = 1.0 / std_deg**2

    def amplitude(kk: float) -> tuple[float, float]:
        s = np.sin(kk * th)
        den = float(np.sum(w * s * s))
        if den <= 0:
            return 0.0, float("inf")
        a = float(np.sum(w * s * error_deg) / den)
        return a, float(np.sum(w * (error_deg - a * s) ** 2))

    if k is not None:
        s = np.sin(k * th)
        if float(np.sum(w * s * s)) < 1e-300:
            raise InvalidInput(
                "controller_deg", "every reading sits at a zero of sin(k theta): A is undetermined"
            )
        a, chi2 = amplitude(k)
        cov = np.array([[1.0 / float(np.sum(w * s * s))]])
        kk, fitted_k = float(k), False
    else:
        grid = np.linspace(0.05, 6.0, 1200)
        chi = np.concatenate([_grid_chi2(part, th, error_deg, w) for part in _rows(grid, th.size)])
        kk = float(grid[int(np.argmin(chi))])
        a = amplitude(kk)[0]
        for _ in range(50):  # Gauss-Newton on (A, k)
            s, c = np.sin(kk * th), np.cos(kk * th)
            r = error_deg - a * s
            jac = np.stack([s, a * th * c], axis=1)
            step = np.linalg.solve(jac.T @ (w[:, None] * jac), jac.T @ (w * r))
            a, kk = a + step[0], kk + step[1]
            if np.all(np.abs(step) < 1e-13 * np.maximum(1.0, np.abs([a, kk]))):
                break
        s, c = np.sin(kk * th), np.cos(kk * th)
        jac = np.stack([s, a * th * c], axis=1)
        cov = np.linalg.inv(jac.T @ (w[:, None] * jac))
        chi2 = float(np.sum(w * (error_deg - a * s) ** 2))
        fitted_k = True
    dof = th.size - cov.shape[0]
    return {
        "amplitude_deg": a,
        "amplitude_std_deg": float(math.sqrt(cov[0, 0])),
        "k": kk,
        "k_std": float(math.sqrt(cov[1, 1])) if fitted_k else None,
        "correlation": float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if fitted_k else None,
        "k_fitted": fitted_k,
        "chi2": chi2,
        "degrees_of_freedom": dof,
        "residual_rms_deg": float(math.sqrt(np.mean((error_deg - a * np.sin(kk * th)) ** 2))),
    }


def run_transmission(request: Mapping[str, Any]) -> dict[str, Any]:
    theta = _series(request.get("controller_deg"), "controller_deg")
    n = theta.size
    if request.get("error_deg") is not None:
        error = _series(request.get("error_deg"), "error_deg", n)
    else:
        error = _series(request.get("measured_deg"), "measured_deg", n) - theta
    std = _std(request.get("error_std_deg", 0.01), n, "error_std_deg")
    k = request.get("k")
    if k is None and n < 3:
        raise InvalidInput("controller_deg", "fitting A and k needs at least three readings")
    if k is not None and (not math.isfinite(float(k)) or float(k) <= 0):
        raise InvalidInput("k", "must be a positive number")
    if k is None and np.unique(theta).size < 3:
        raise InvalidInput("controller_deg", "fitting A and k needs three different angles")
    try:
        with np.errstate(all="raise"):
            out = fit_sine(theta, error, std, None if k is None else float(k))
    except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
        raise InvalidInput("controller_deg", "these readings do not determine A and k") from exc
    numbers = [v for v in out.values() if isinstance(v, float)]
    if not all(math.isfinite(v) for v in numbers):
        raise InvalidInput("controller_deg", "these readings do not determine A and k")
    return {"study": "transmission_error", **out}


_MIN_TORQUE_SPAN = 1e-9  # N*m: below a nano-newton-metre no deflection is measurable


def _branch(
    load: np.ndarray, angle: np.ndarray, lever_m: float, cos_t: float, name: str
) -> dict[str, float]:
    """The straight line ``theta = theta_0 + T / K`` through one branch (thesis 4.5).

    ``T = N L cos(theta_i)`` is the torque at each load.  The line is fitted in the centred,
    unit-spread torque ``(T - mean T) / ptp T``, whose normal matrix is always well
    conditioned, so a tiny lever or tiny loads cannot make a singular fit: torques that
    span less than ``_MIN_TORQUE_SPAN`` are refused naming the loads.
    """
    torque = load * lever_m * cos_t  # N*m
    spread = float(np.ptp(torque))
    if not (spread >= _MIN_TORQUE_SPAN and math.isfinite(spread)):
        raise InvalidInput(
            f"{name}.load_N",
            f"the torques N * lever * cos(theta_i) span {spread:.3g} N*m: they must span at "
            f"least {_MIN_TORQUE_SPAN:g} N*m to give a slope",
        )
    centre = float(np.mean(torque))
    u = (torque - centre) / spread
    suu = float(u @ u)
    slope_u = float(u @ (angle - angle.mean())) / suu
    slope = slope_u / spread
    intercept = float(angle.mean() - slope * centre)
    res = angle - (intercept + slope * torque)
    dof = max(load.size - 2, 1)
    var = float(res @ res) / dof
    if not abs(slope) > 1e-15:
        raise InvalidInput(f"{name}.deflection_deg", "the deflections do not change with the load")
    out = {
        "intercept_deg": intercept,
        "slope_deg_per_Nm": slope,
        "stiffness_Nm_per_deg": 1.0 / slope,
        "stiffness_std": math.sqrt(var / suu) / spread / slope**2,
        "residual_rms_deg": float(math.sqrt(np.mean(res**2))),
    }
    if not all(math.isfinite(v) for v in out.values()):
        raise InvalidInput(
            f"{name}.load_N", "the fit overflows: the loads, lever and deflections are out of scale"
        )
    return out


def two_slope(
    load: np.ndarray, angle: np.ndarray, lever_m: float, cos_t: float, name: str
) -> dict[str, Any]:
    """Thesis 5.5.2: a stiffness that changes at a torque threshold, with an offset.

    The branch is split between two consecutive torques (at least two points on each
    side); each side gets its own straight line (:func:`_branch`), and the split with the
    smallest residual sum of squares wins.  The threshold is where the two lines meet when
    that lies between the split's torques, else (an offset at the threshold) the middle
    of that interval; the answer gives the interval either way.
    """
    torque = load * lever_m * cos_t
    order = np.argsort(torque, kind="stable")
    t, a = torque[order], angle[order]
    if t.size < 4:
        raise InvalidInput(f"{name}.load_N", "a two-slope fit needs at least 4 loads")
    best: tuple[float, int, dict[str, float], dict[str, float]] | None = None
    for m in range(2, t.size - 1):
        if t[m - 1] == t[m] or np.ptp(t[:m]) == 0 or np.ptp(t[m:]) == 0:
            continue
        try:
            low = _branch(t[:m], a[:m], 1.0, 1.0, name)
            high = _branch(t[m:], a[m:], 1.0, 1.0, name)
        except InvalidInput:
            continue
        sse = m * low["residual_rms_deg"] ** 2 + (t.size - m) * high["residual_rms_deg"] ** 2
        if best is None or sse < best[0]:
            best = (sse, m, low, high)
    if best is None:
        raise InvalidInput(f"{name}.load_N", "no split leaves two distinct torques on each side")
    sse, m, low, high = best
    interval = (float(t[m - 1]), float(t[m]))
    s1, s2 = low["slope_deg_per_Nm"], high["slope_deg_per_Nm"]
    meet = None
    if s1 != s2:
        meet = (high["intercept_deg"] - low["intercept_deg"]) / (s1 - s2)
    inside = meet is not None and interval[0] <= meet <= interval[1]
    threshold = meet if inside else 0.5 * (interval[0] + interval[1])
    offset = (high["intercept_deg"] + s2 * threshold) - (low["intercept_deg"] + s1 * threshold)
    return {
        "below": low,
        "above": high,
        "threshold_Nm": float(threshold),
        "threshold_interval_Nm": list(interval),
        "offset_deg": float(offset),
        "residual_rms_deg": float(math.sqrt(sse / t.size)),
    }


def run_backlash(request: Mapping[str, Any]) -> dict[str, Any]:
    lever = float(request.get("lever_mm", 0.0))
    if not 1e-3 <= lever <= 1e5:
        raise InvalidInput("lever_mm", "must lie between 0.001 mm and 100 m")
    cos_t = math.cos(float(request.get("theta_i_deg", 0.0)) * _DEG)
    branches: dict[str, Any] = {}
    for name in ("loading", "unloading"):
        spec = request.get(name)
        if spec is None:
            continue
        load = _series(spec.get("load_N"), f"{name}.load_N")
        angle = _series(spec.get("deflection_deg"), f"{name}.deflection_deg", load.size)
        if load.size < 2 or np.ptp(load) == 0:
            raise InvalidInput(f"{name}.load_N", "needs at least two different loads")
        branches[name] = _branch(load, angle, lever / 1000.0, cos_t, name)
        if request.get("two_slope"):
            branches[f"{name}_two_slope"] = two_slope(load, angle, lever / 1000.0, cos_t, name)
    if "loading" not in branches:
        raise InvalidInput("loading", "give the loading branch")
    both = "unloading" in branches
    return {
        "study": "backlash",
        "loading": branches["loading"],
        "unloading": branches.get("unloading"),
        "dead_zone_deg": (
            branches["unloading"]["intercept_deg"] - branches["loading"]["intercept_deg"]
            if both
            else None
        ),
        "slope_change": (
            branches["unloading"]["slope_deg_per_Nm"] / branches["loading"]["slope_deg_per_Nm"]
            if both
            else None
        ),
        "loading_two_slope": branches.get("loading_two_slope"),
        "unloading_two_slope": branches.get("unloading_two_slope"),
    }


STUDIES: Sequence[tuple[str, str, str, Any]] = (
    (
        "transmission_error",
        "Transmission error curve K = A sin(k theta) from measured joint angles",
        "Rajagopalan 1986, section 5.4.2",
        run_transmission,
    ),
    (
        "backlash",
        "Stiffness of the loading and unloading branches and the dead zone between them",
        "Rajagopalan 1986, sections 4.5, 5.5",
        run_backlash,
    ),
)
