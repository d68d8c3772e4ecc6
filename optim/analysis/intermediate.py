"""The thesis's own error measure (Appendix B): worst cases summed over intermediates.

Appendix B does not propagate the primitive readings to an estimate in one step.  It
differentiates the estimate's formula with respect to intermediate quantities and adds
their own worst-case bounds as if they were independent:

* the pre-calibration's outputs L, gamma1, gamma2 (B.1-B.2), each with its worst case;
* every triangulated point's X, Y, Z (B.3), each with its worst case from its three
  readings and the baseline;
* the study's own direct readings (an encoder, a load, a lever) with their resolutions.

So for an estimate ``q = G(P_1 .. P_n, d, b)`` of the points ``P``, direct readings ``d``
and carried-in ``b``::

    Delta q = sum |dG/dP| Delta P + sum |dG/dd| Delta d + sum |dG/db| Delta b

and a point's own bounds nest as B.3.3 prints them: X from its readings and the baseline
(A.2.1), then Y through X (Y = X tan(alpha - gamma1), A.2.2), then Z through X and Y
(Z = sqrt(X^2 + Y^2) tan(phi), A.2.3)::

    Delta X = sum |dX/dm| Delta m + sum |dX/db| Delta b
    Delta Y = |Y/X| Delta X + |X sec^2(alpha')| (Delta alpha + Delta gamma1)
    Delta Z = |X tan(phi)/r| Delta X + |Y tan(phi)/r| Delta Y + |r sec^2(phi)| Delta phi

The partial derivatives are CasADi's, of A.2.2 and A.2.3 written in X (and Y), not copied
from the scan.  Each nested product is kept as one term of a sum of absolute values (the
*layers* below), which is what the design's epigraph takes.

(B.4-B.7 for the joint studies).  A quantity that reaches ``q`` along two paths (the
baseline: through every point and directly) is counted on each, and terms that cancel
in the exact propagation do not: the measure bounds the exact worst case from above,
which is why the thesis's printed errors are larger than caldoe's (issue 12).  The
pre-calibration has no intermediates: there it equals the exact worst case.

``G`` comes without re-deriving any formula: the study's own closed form, with each point's
three readings replaced by the readings of a free point ``P`` (the inverse of the
triangulation, :func:`optim.instruments.theodolite_pair.sight_readings`).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from caldoe.optim.instruments.theodolite_pair import sight_readings, triangulate
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.studies.base import BuiltStudy, ObservationSpec


def sight_groups(observations: tuple[ObservationSpec, ...]) -> list[tuple[int, int, int]]:
    """The readings that triangulate a point: ``alpha<tag>``, ``beta<tag>`` (azimuths at A
    and B) and ``phi<tag>`` (elevation at A), by index."""
    index = {o.name: i for i, o in enumerate(observations)}
    groups = []
    for o in observations:
        if o.kind != "azimuth" or not o.name.startswith("alpha"):
            continue
        tag = o.name[len("alpha") :]
        beta, phi = index.get(f"beta{tag}"), index.get(f"phi{tag}")
        if beta is not None and phi is not None and observations[phi].kind == "elevation":
            groups.append((index[o.name], beta, phi))
    return groups


#: Layers of a point coordinate's nested bound (B.3.3): ``Delta P_v = sum over layers of
#: |layer_v| . Delta``, one layer per path from a primitive to the coordinate.
LAYERS = 4


def _nested_layers(
    m: ca.SX, b: ca.SX, groups: list[tuple[int, int, int]], tri: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """The B.3.3 layers of every point coordinate: ``(3n, LAYERS * n_obs)`` over the
    readings and ``(3n, LAYERS * n_b)`` over the carried-in quantities.

    For a point (X, Y, Z) from its readings (alpha, beta, phi) and b = (L, gamma1, gamma2):
    layer 0 is X's own Jacobian, carried into Y by dY/dX and into Z by dZ/dX; layer 1 is
    Y's own terms (alpha, gamma1) and, for Z, X's through Y; layer 2 Y's own through Z;
    layer 3 Z's own (phi)."""
    n_obs, n_b = m.numel(), b.numel()
    x_s, y_s, a_s, g_s, f_s = (ca.SX.sym(n) for n in ("X", "Y", "alpha", "gamma1", "phi"))
    y_of = x_s * ca.tan(a_s - g_s)  # A.2.2 in X
    z_of = ca.sqrt(x_s**2 + y_s**2) * ca.tan(f_s)  # A.2.3 in X and Y
    partials = ca.Function(
        "b33",
        [x_s, y_s, a_s, g_s, f_s],
        [ca.jacobian(y_of, v) for v in (x_s, a_s, g_s)]
        + [ca.jacobian(z_of, v) for v in (x_s, y_s, f_s)],
    )
    rows_m: list[ca.SX] = []
    rows_b: list[ca.SX] = []
    zero_m, zero_b = ca.SX(1, n_obs), ca.SX(1, n_b)
    for k, (ia, _ib, ip) in enumerate(groups):
        X, Y = tri[3 * k], tri[3 * k + 1]
        cyx, cya, cyg, czx, czy, czf = partials(X, Y, m[ia], b[1], m[ip])
        x_m, x_b = ca.jacobian(X, m), ca.jacobian(X, b)
        y_own_m = ca.SX(1, n_obs)
        y_own_m[ia] = cya
        y_own_b = ca.SX(1, n_b)
        y_own_b[1] = cyg
        z_own_m = ca.SX(1, n_obs)
        z_own_m[ip] = czf
        layers = (  # (X, Y, Z) rows of each layer, over m and over b
            ((x_m, x_b), (cyx * x_m, cyx * x_b), (czx * x_m, czx * x_b)),
            ((zero_m, zero_b), (y_own_m, y_own_b), (czy * cyx * x_m, czy * cyx * x_b)),
            ((zero_m, zero_b), (zero_m, zero_b), (czy * y_own_m, czy * y_own_b)),
            ((zero_m, zero_b), (zero_m, zero_b), (z_own_m, zero_b)),
        )
        for v in range(3):
            rows_m.append(ca.horzcat(*[layer[v][0] for layer in layers]))
            rows_b.append(ca.horzcat(*[layer[v][1] for layer in layers]))
    return ca.vertcat(*rows_m), ca.vertcat(*rows_b)


@lru_cache(maxsize=64)  # built studies are per structure: bounded
def intermediate_function(built: BuiltStudy) -> ca.Function:
    """``(m, b) -> (dG/dP, dG/dd, dG/db, dP/dm, dP/db)`` at the readings ``m``.

    ``dP/dm`` is (3n, LAYERS * n_obs) and ``dP/db`` (3n, LAYERS * n_b): the layers of each
    point coordinate's nested bound (:func:`_nested_layers`, B.3.3), so that
    ``Delta P = sum_layers |dP/dm| Delta m + |dP/db| Delta b``; ``dG/dd`` covers every
    reading that triangulates no point (zero columns for the others), so that the caller
    can weigh all readings alike.
    """
    study, opts = built.study, built.options
    n_obs, n_b = built.n_obs, len(study.inputs)
    m = ca.SX.sym("m", n_obs)
    b = ca.SX.sym("b", n_b)
    groups = sight_groups(built.observations) if n_b == 3 else []
    points = [ca.SX.sym(f"P{k}", 3) for k in range(len(groups))]
    readings = [m[i] for i in range(n_obs)]
    for (ia, ib, ip), p in zip(groups, points, strict=True):
        sight = sight_readings(p, b)
        readings[ia], readings[ib], readings[ip] = sight[0], sight[1], sight[2]
    grouped = {i for g in groups for i in g}
    direct_mask = ca.DM([0.0 if i in grouped else 1.0 for i in range(n_obs)])
    q = study.closed_form(ca.vertcat(*readings), b, opts)
    p_all = ca.vertcat(*points) if points else ca.SX(0, 1)
    jp = ca.jacobian(q, p_all)
    jd = ca.jacobian(q, m) @ ca.diag(direct_mask)
    jb = ca.jacobian(q, b) if n_b else ca.SX(q.numel(), 0)
    tri = ca.vertcat(*[triangulate(m[list(g)], b) for g in groups]) if groups else ca.SX(0, 1)
    at = [ca.substitute(x, p_all, tri) if groups else x for x in (jp, jd, jb)]
    if groups:
        dp_dm, dp_db = _nested_layers(m, b, groups, tri)
    else:
        dp_dm, dp_db = ca.SX(0, LAYERS * n_obs), ca.SX(0, LAYERS * n_b)
    return ca.Function("intermediate", [m, b], [ca.densify(x) for x in (*at, dp_dm, dp_db)])


def thesis_worst_case(
    built: BuiltStudy,
    m0: FloatArray,
    b0: FloatArray,
    own_half_widths: FloatArray,
    input_worst_case: FloatArray,
) -> FloatArray:
    """Appendix B's worst case of each estimate (internal units) at the readings ``m0``.

    ``input_worst_case``: the carried-in quantities' own worst-case bounds (L, gamma1,
    gamma2 from their pre-calibration), empty for a study without inputs."""
    rows = thesis_worst_cases(built, m0[None, :], b0[None, :], own_half_widths, input_worst_case)
    return rows[0]


def thesis_worst_cases(
    built: BuiltStudy,
    m0: FloatArray,
    b0: FloatArray,
    own_half_widths: FloatArray,
    input_worst_case: FloatArray,
) -> FloatArray:
    """:func:`thesis_worst_case` at N points: readings ``m0`` (N, n_obs), inputs ``b0``
    (N, p); one mapped evaluation.  Returns (N, k)."""
    from caldoe.optim.fastcall import evaluate_rows

    fn = intermediate_function(built)
    with np.errstate(all="ignore"):
        outs = evaluate_rows(fn, m0, b0)
    # evaluate_rows gives each matrix transposed per row: (N, cols, rows)
    jp, jd, jb, dp_dm, dp_db = (
        np.swapaxes(x.reshape(m0.shape[0], fn.size_out(i)[1], fn.size_out(i)[0]), 1, 2)
        for i, x in enumerate(outs)
    )
    hw = np.asarray(own_half_widths, dtype=float)
    wc_b = np.asarray(input_worst_case, dtype=float)
    total = np.abs(jd) @ hw
    if jp.shape[2]:  # each point coordinate's nested bound: its layers, each summed
        wc_points = np.abs(dp_dm) @ np.tile(hw, LAYERS)
        if wc_b.size:
            wc_points = wc_points + np.abs(dp_db) @ np.tile(wc_b, LAYERS)
        total = total + np.einsum("nkv,nv->nk", np.abs(jp), wc_points)
    if wc_b.size:
        total = total + np.abs(jb) @ wc_b
    return total


#: Appendix B's sums divide by intermediates that can vanish (B.3.3 by a sighted point's
#: X in R_f): at X = 0 the bound is infinite, and near it grows as 1 / X.  Where it is
#: above the exact worst case (every reading propagated in one step, which is finite
#: there) by more than this factor, the measure is reported as undefined (null, with a
#: warning) instead of a number such as 1.4e16 mm.  For B.3.3's 1/X growth at the thesis's
#: set-ups this is within about a micrometre of X = 0.
SINGULAR_RATIO = 1e6


def defined_thesis(thesis: FloatArray, exact_worst_case: FloatArray) -> FloatArray:
    """``thesis`` with NaN where Appendix B's measure is singular: not finite, or above
    :data:`SINGULAR_RATIO` times the exact worst case (arrays of one shape)."""
    t = np.asarray(thesis, dtype=float)
    wc = np.asarray(exact_worst_case, dtype=float)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(t) | (t > SINGULAR_RATIO * np.maximum(wc, 1e-300))
    return np.where(bad, np.nan, t)
