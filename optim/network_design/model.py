"""A planned network's pre-analysis as CasADi expressions of its stations' positions.

The mathematics is :mod:`optim.networks.normals`' (the block-arrow normal equations),
written once more symbolically so that Ipopt gets exact derivatives.  For an unknown
target ``t`` that no scale bar joins, each of its readings ``i`` (weight
``w_i = 1 / sigma_i^2``, ``sigma_i`` the instrument's at that range and zenith angle, zero
for a pair the station does not read) adds to

    D_t = sum w a_t^T a_t,   B_t = sum w a_t^T a_s  (+ the datum's columns G_t),
    C_t = sum w a_s^T a_s,

with ``a_t`` its row over the target and ``a_s`` over the small unknowns (the stations'
parameters, the bar ends, the free datum's multipliers).  The Schur complement
``S = C - sum_t B_t^T D_t^-1 B_t`` gives everything:

* the target's covariance ``Q_tt = D_t^-1 + K_t S^-1 K_t^T`` (``K_t = D_t^-1 B_t``);
* a reading's ``a Q_xx a^T = a_t D_t^-1 a_t^T + h^T S^-1 h`` with
  ``h = a_s^T - K_t^T a_t^T``, so its redundancy number ``r = 1 - a Q_xx a^T / sigma^2``;
* its own target's shift under an undetected bias ``MDB = sigma sqrt(lambda0 / r)``:
  ``Q_t. a^T MDB / sigma^2`` with ``Q_t. a^T = D_t^-1 a_t^T - K_t S^-1 h``.

Floors become smooth rows ``>= 0``: ``r - r_min``; ``r - lambda0 sigma^2 / MDB_max^2``
(``MDB <= MDB_max``); ``r - lambda0 |Q_t. a^T|^2 / (E^2 sigma^2)`` (the shift <= ``E``).
Targets on a scale bar are small unknowns (their rows carry a selection ``E`` of their
columns); a fixed target's readings touch the stations only.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.instruments.polar import polar_function
from caldoe.optim.network_design.plan import Placement, Plan
from caldoe.optim.networks.layout import Layout
from caldoe.optim.networks.model import OBSERVATION_KINDS, Station

#: Slots of a station's readings of one target, ``(hz, v, d)``.
SLOTS = 3
#: The per-target functions' options: common subexpressions shared (a reading's
#: derivatives repeat its geometry; 2,831 instructions become 1,139 in a station's).
SX_OPTIONS = {"cse": True}
#: ``(pose, point) -> (readings, d/dpose, d/dpoint)`` (:mod:`optim.instruments.polar`).
_POLAR = polar_function()


@dataclass(frozen=True)
class Structure:
    """What the symbolic model is built over: the plan, the columns of the small unknowns
    (:class:`~optim.networks.layout.Layout`) and the free datum's constraint count."""

    plan: Plan
    layout: Layout
    n_datum: int

    @property
    def m(self) -> int:
        return self.layout.n_small + self.n_datum

    @property
    def k(self) -> int:
        return len(self.plan.stations)


@dataclass(frozen=True)
class Reading:
    slot: int  # 3 k + kind index
    kind: str
    a_t: ca.SX  # (1, 3)
    a_s: ca.SX  # (1, m)
    sigma: ca.SX
    on: ca.SX  # 1 where the station reads this, 0 where not

    @property
    def weight(self) -> ca.SX:
        return self.on / self.sigma**2


def _inv3(d: ca.SX) -> ca.SX:
    """The inverse of a 3x3 matrix by its adjugate."""
    adj = ca.SX(3, 3)
    for i in range(3):
        for j in range(3):
            r = [x for x in range(3) if x != j]
            c = [x for x in range(3) if x != i]
            minor = d[r[0], c[0]] * d[r[1], c[1]] - d[r[0], c[1]] * d[r[1], c[0]]
            adj[i, j] = minor if (i + j) % 2 == 0 else -minor
    return adj / ca.det(d)


def readings(
    st: Structure,
    pos: ca.SX,
    p: ca.SX,
    mask: ca.SX,
    select: ca.SX | None,
    only: int | None = None,
) -> list[Reading]:
    """Every reading of the target at ``p`` from each station at ``pos`` (3K; ``only``:
    from that station alone), its row over the target and over the small unknowns (plus
    ``a_t select`` for a small target)."""
    out = []
    for k, ds in enumerate(st.plan.stations):
        if only is not None and k != only:
            continue
        station: Station = ds.station
        pose = ca.vertcat(pos[3 * k : 3 * k + 3], ca.DM(station.pose[3:]))
        meas, js, jp = _POLAR(pose, p)
        for kind in station.readings:
            j = OBSERVATION_KINDS[kind]
            a_s = ca.SX(1, st.m)
            for par in station.unknown:
                a_s[0, int(st.layout.station_cols[k, par])] = js[j, par]
            a_t = jp[j, :]
            if select is not None:
                a_s = a_s + a_t @ select
            sigma = station.instrument.standard_expression(kind, meas[2], meas[1])
            slot = SLOTS * k + j
            out.append(Reading(slot, kind, a_t, a_s, sigma, mask[slot]))
    return out


def normals_function(st: Structure) -> ca.Function:
    """``(pos 3K, p 3, mask 3K, g 3 x n_datum) -> (D^-1, K^T, B^T, C)`` of one block
    target; the model sums ``C - B^T K`` over the targets as one product of the stacked
    ``B^T`` and ``K^T`` (dense work belongs in one matrix product, not in every target)."""
    pos, p = ca.SX.sym("pos", 3 * st.k), ca.SX.sym("p", 3)
    mask, g = ca.SX.sym("mask", SLOTS * st.k), ca.SX.sym("g", 3, st.n_datum)
    d, b, c = ca.SX(3, 3), ca.SX(3, st.m), ca.SX(st.m, st.m)
    for r in readings(st, pos, p, mask, None):
        d += r.weight * (r.a_t.T @ r.a_t)
        b += r.weight * (r.a_t.T @ r.a_s)
        c += r.weight * (r.a_s.T @ r.a_s)
    if st.n_datum:
        b[:, st.layout.n_small :] += g
    d_inv = _inv3(d)
    k = d_inv @ b
    return ca.Function("block_normals", [pos, p, mask, g], [d_inv, k.T, b.T, c], SX_OPTIONS)


def station_normals_derivatives(st: Structure, k: int, directions: FloatArray) -> ca.Function:
    """``(pos_k 3, p 3, mask 3K) -> (dD, dB^T, dC for each direction)``: the derivatives of
    station ``k``'s part of one block target's ``D_t``, ``B_t^T`` and ``C_t`` (the sums of
    :func:`normals_function`) along each column of ``directions`` (3, n; mm per unit).  A
    station's readings are its own: they depend on its position alone."""
    pos_k, p = ca.SX.sym("pos_k", 3), ca.SX.sym("p", 3)
    mask = ca.SX.sym("mask", SLOTS * st.k)
    pos = ca.vertcat(*[pos_k if j == k else ca.SX.zeros(3) for j in range(st.k)])
    d, b, c = ca.SX(3, 3), ca.SX(3, st.m), ca.SX(st.m, st.m)
    for r in readings(st, pos, p, mask, None, only=k):
        d += r.weight * (r.a_t.T @ r.a_t)
        b += r.weight * (r.a_t.T @ r.a_s)
        c += r.weight * (r.a_s.T @ r.a_s)
    outs: list[ca.SX] = []
    for v in np.asarray(directions, dtype=float).T:
        outs += [ca.reshape(ca.jtimes(ca.vec(w), pos_k, ca.DM(v)), *w.shape) for w in (d, b.T, c)]
    return ca.Function(f"station_{k}_normals_derivatives", [pos_k, p, mask], outs, SX_OPTIONS)


def block_schur_function(
    st: Structure, pm: Placement, points: FloatArray, g: FloatArray
) -> ca.Function:
    """``(x, mask 3K x T) -> S_b``: the block targets' part of the reduced normal matrix,
    ``S_b = sum_t C_t - B_t^T D_t^-1 B_t`` over the targets at ``points`` (T, 3) with datum
    columns ``g`` (3 x n_datum T), the stations where :class:`~.plan.Placement` puts them,
    with its Jacobian in ``x`` written out (:func:`block_schur_jacobian`) instead of left
    to forward AD.

    Forward AD carried every variable's direction through every target's readings, a
    station's directions through the other stations' readings too: 19 evaluations' work,
    the most of each Ipopt iteration at 200 targets.  The Jacobian in the mask (a
    parameter) is not given: the NLP is differentiated in its variables only."""
    n_t, n_x = points.shape[0], pm.M.shape[1]
    x = ca.MX.sym("x", n_x)
    mask = ca.MX.sym("mask", SLOTS * st.k, n_t)
    pos = ca.mtimes(ca.DM(pm.M), x) * 1000.0 + ca.DM(pm.c)
    f1 = normals_function(st).map("schur_normals", "serial", n_t, [0], [3])
    _, kt, bt, c_sum = f1(pos, ca.DM(points.T), mask, ca.DM(g))
    s_b = c_sum - ca.mtimes(bt, kt.T)
    jac = block_schur_jacobian(st, pm, points, g)
    out = ca.MX.sym("s_b", st.m, st.m)
    wrapped = ca.Function(
        "jac_block_schur",
        [x, mask, out],
        [jac(x, mask), ca.MX(st.m * st.m, SLOTS * st.k * n_t)],
        ["x", "mask", "out_s_b"],
        ["jac_s_b_x", "jac_s_b_mask"],
    )
    return ca.Function(
        "block_schur",
        [x, mask],
        [s_b],
        ["x", "mask"],
        ["s_b"],
        {"custom_jacobian": wrapped, "jac_penalty": 0},
    )


def block_schur_jacobian(
    st: Structure, pm: Placement, points: FloatArray, g: FloatArray
) -> ca.Function:
    """``(x, mask) -> d vec(S_b) / d x`` (m^2 x n).  Along a variable's direction, which
    moves one station ``k``, with ``K_t = D_t^-1 B_t`` and that station's derivatives
    ``dD``, ``dB``, ``dC`` of each target's sums (:func:`station_normals_derivatives`; the
    datum's columns are constant),

        dS_b = sum_t dC - dB^T K_t - K_t^T dB + K_t^T dD K_t,

    the sums over the targets as products of the stacked ``dB^T`` and ``K^T dD`` with the
    stacked ``K`` (dense work in matrix products, not in every target)."""
    n_t, m, n_x = points.shape[0], st.m, pm.M.shape[1]
    x = ca.MX.sym("x", n_x)
    mask = ca.MX.sym("mask", SLOTS * st.k, n_t)
    pos = ca.mtimes(ca.DM(pm.M), x) * 1000.0 + ca.DM(pm.c)
    pts = ca.DM(points.T)
    f1 = normals_function(st).map("schur_normals", "serial", n_t, [0], [3])
    _, kt, _, _ = f1(pos, pts, mask, ca.DM(g))  # K_t^T, stacked: m x 3T
    kt_1, dd_1 = ca.SX.sym("kt", m, 3), ca.SX.sym("dd", 3, 3)
    weigh = ca.Function("kt_dd", [kt_1, dd_1], [kt_1 @ dd_1], SX_OPTIONS)
    weigh = weigh.map("kt_dd", "serial", n_t, [], [])
    columns = [ca.MX(m * m, 1) for _ in range(n_x)]
    for k in range(st.k):
        rows = pm.M[3 * k : 3 * k + 3]
        mine = [j for j in range(n_x) if np.any(rows[:, j])]
        if not mine:
            continue
        directions = rows[:, mine] * 1000.0  # mm of station k per unit of each variable
        n_d = len(mine)
        fk = station_normals_derivatives(st, k, directions).map(
            f"station_{k}_derivatives", "serial", n_t, [0], [3 * i + 2 for i in range(n_d)]
        )
        outs = fk(pos[3 * k : 3 * k + 3], pts, mask)
        for i, j in enumerate(mine):
            dd, dbt, dc = outs[3 * i : 3 * i + 3]  # 3 x 3T, m x 3T, m x m (summed)
            prod = ca.mtimes(dbt, kt.T)
            columns[j] = columns[j] + ca.vec(dc - prod - prod.T + ca.mtimes(weigh(kt, dd), kt.T))
    return ca.Function("block_schur_jacobian", [x, mask], [ca.horzcat(*columns)])


def small_normals_function(st: Structure) -> ca.Function:
    """``(pos, p, mask, select 3 x m) -> C`` of the readings of a target among the small
    unknowns (``select`` picks its columns; zero for a fixed target)."""
    pos, p = ca.SX.sym("pos", 3 * st.k), ca.SX.sym("p", 3)
    mask, sel = ca.SX.sym("mask", SLOTS * st.k), ca.SX.sym("select", 3, st.m)
    c = ca.SX(st.m, st.m)
    for r in readings(st, pos, p, mask, sel):
        c += r.weight * (r.a_s.T @ r.a_s)
    return ca.Function("small_normals", [pos, p, mask, sel], [c], SX_OPTIONS)


def _floor_rows(st: Structure, r: Reading, redundancy: ca.SX, q: ca.SX, ext: ca.SX) -> list[ca.SX]:
    """The reading's floor rows (each ``>= 0``; 1 where the pair is not read)."""
    fl, lam0 = st.plan.floors, st.plan.levels.lambda0
    on = r.on
    rows = []
    if fl.r_min:
        rows.append(redundancy - fl.r_min)
    limit = fl.mdb_distance_mm if r.kind == "d" else fl.mdb_angle
    if limit is not None:
        rows.append(redundancy - lam0 * r.sigma**2 / limit**2)
    if fl.external_mm is not None:
        rows.append(redundancy - lam0 * ca.sumsqr(q) / (ext[r.slot] ** 2 * r.sigma**2))
    return [on * row + (1 - on) for row in rows]


def floors_per_target(st: Structure) -> int:
    fl = st.plan.floors
    per = int(bool(fl.r_min)) + int(fl.external_mm is not None)
    n = 0
    for ds in st.plan.stations:
        for kind in ds.station.readings:
            limit = fl.mdb_distance_mm if kind == "d" else fl.mdb_angle
            n += per + int(limit is not None)
    return n


def block_analysis_function(st: Structure) -> ca.Function:
    """``(pos, p, mask, D^-1, K^T, (K S^-1)^T, S^-1, ext 3K) -> (Q_tt, r 3K, floor rows)``
    of one block target (``r`` is 1 in slots it does not read)."""
    pos, p = ca.SX.sym("pos", 3 * st.k), ca.SX.sym("p", 3)
    mask, ext = ca.SX.sym("mask", SLOTS * st.k), ca.SX.sym("ext", SLOTS * st.k)
    d_inv, kt = ca.SX.sym("d_inv", 3, 3), ca.SX.sym("kt", st.m, 3)
    kst, s_inv = ca.SX.sym("kst", st.m, 3), ca.SX.sym("s_inv", st.m, st.m)
    cov = d_inv + kst.T @ kt
    red = ca.SX.ones(SLOTS * st.k)
    floor: list[ca.SX] = []
    for r in readings(st, pos, p, mask, None):
        # h^T S^-1 h expanded, so that the sparse a_s (one station's columns) stays sparse
        ks_as = kst.T @ r.a_s.T
        explained = r.a_t @ cov @ r.a_t.T + r.a_s @ s_inv @ r.a_s.T - 2 * (r.a_t @ ks_as)
        red[r.slot] = r.on * (1 - explained / r.sigma**2) + (1 - r.on)
        q = cov @ r.a_t.T - ks_as
        floor += _floor_rows(st, r, red[r.slot], q, ext)
    return ca.Function(
        "block_analysis",
        [pos, p, mask, d_inv, kt, kst, s_inv, ext],
        [cov, red, _column(floor)],
        SX_OPTIONS,
    )


def small_analysis_function(st: Structure) -> ca.Function:
    """``(pos, p, mask, select, S^-1, ext) -> (Q_tt, r, floor rows)`` of a small target."""
    pos, p = ca.SX.sym("pos", 3 * st.k), ca.SX.sym("p", 3)
    mask, ext = ca.SX.sym("mask", SLOTS * st.k), ca.SX.sym("ext", SLOTS * st.k)
    sel, s_inv = ca.SX.sym("select", 3, st.m), ca.SX.sym("s_inv", st.m, st.m)
    red = ca.SX.ones(SLOTS * st.k)
    floor: list[ca.SX] = []
    for r in readings(st, pos, p, mask, sel):
        y = s_inv @ r.a_s.T
        red[r.slot] = r.on * (1 - (r.a_s @ y) / r.sigma**2) + (1 - r.on)
        floor += _floor_rows(st, r, red[r.slot], sel @ y, ext)
    cov = sel @ s_inv @ sel.T
    return ca.Function(
        "small_analysis", [pos, p, mask, sel, s_inv, ext], [cov, red, _column(floor)], SX_OPTIONS
    )


def _column(rows: list[ca.SX]) -> ca.SX:
    return ca.vertcat(*rows) if rows else ca.SX(0, 1)


def sight_function(st: Structure, normal: bool) -> ca.Function:
    """``(pos, p, on K, n 3) -> rows >= 0`` of what each station needs to read the target:
    its range (m), elevation limits (sin), the SMR's acceptance (cos; with ``normal``) and,
    between two stations that read angles only, the intersection angle (cos)."""
    pos, p = ca.SX.sym("pos", 3 * st.k), ca.SX.sym("p", 3)
    on, n = ca.SX.sym("on", st.k), ca.SX.sym("n", 3)
    rows: list[ca.SX] = []
    rel, dist = [], []
    for k, ds in enumerate(st.plan.stations):
        d = p - pos[3 * k : 3 * k + 3]
        dd = ca.sqrt(ca.sumsqr(d))
        rel.append(d)
        dist.append(dd)
        sight = ds.sight
        # each rule kept a little inside (SIGHT_SLACK), so that the re-check at the optimum
        # (:func:`optim.networks.visibility.hidden_reasons`) never finds a pair just outside
        mine = [(dd - max(sight.min_range_mm, MIN_RANGE_MM) - RANGE_SLACK_MM) / 1000.0]
        if np.isfinite(sight.max_range_mm):
            mine.append((sight.max_range_mm - RANGE_SLACK_MM - dd) / 1000.0)
        if sight.elevation_min_deg > -90.0:
            mine.append(d[2] / dd - np.sin(np.radians(sight.elevation_min_deg)) - ANGLE_SLACK)
        if sight.elevation_max_deg < 90.0:
            mine.append(np.sin(np.radians(sight.elevation_max_deg)) - ANGLE_SLACK - d[2] / dd)
        if normal and sight.acceptance_deg is not None:
            cos = -(d.T @ n) / (dd * ca.norm_2(n))
            mine.append(cos - np.cos(np.radians(sight.acceptance_deg)) - ANGLE_SLACK)
        rows += [on[k] * row + (1 - on[k]) for row in mine]
    if st.plan.min_intersection > 0:
        angular = [k for k, ds in enumerate(st.plan.stations) if "d" not in ds.station.readings]
        for i, a in enumerate(angular):
            for b in angular[i + 1 :]:
                cos = (rel[a].T @ rel[b]) / (dist[a] * dist[b])
                both = on[a] * on[b]
                rows.append(both * (np.cos(st.plan.min_intersection) - cos) + (1 - both))
    return ca.Function("sight", [pos, p, on, n], [_column(rows)], SX_OPTIONS)


#: The shortest line of sight the design allows even without an instrument's own minimum
#: range (the readings' derivatives grow without bound as a station nears a target).
MIN_RANGE_MM = 10.0
#: How far inside its range limits (mm) and its elevation and acceptance limits (sine or
#: cosine) the design keeps each pair it reads.
RANGE_SLACK_MM = 1e-3
ANGLE_SLACK = 1e-6


def objective_function(kind: str, direction: tuple[float, float, float]) -> ca.Function:
    """``(Q 3x3 um^2, tau) -> rows >= 0`` of the epigraph ``tau >=`` the target's measure:
    the principal minors of ``tau I - Q`` (``worst_axis``: all seven, which hold together
    exactly when Q's largest eigenvalue is below ``tau``; the second and third divided by
    ``tau`` and ``tau^2`` to stay in um^2), ``tau - tr Q`` or ``tau - d^T Q d``."""
    q, tau = ca.SX.sym("q", 3, 3), ca.SX.sym("tau")
    if kind == "worst_position":
        rows = tau - ca.trace(q)
    elif kind == "worst_direction":
        d = ca.DM(direction) / float(np.linalg.norm(direction))
        rows = tau - d.T @ q @ d
    else:
        m = tau * ca.SX.eye(3) - q
        first = [m[i, i] for i in range(3)]
        second = [(m[i, i] * m[j, j] - m[i, j] ** 2) / tau for i, j in ((0, 1), (0, 2), (1, 2))]
        rows = ca.vertcat(*first, *second, ca.det(m) / tau**2)
    return ca.Function("epigraph", [q, tau], [rows], SX_OPTIONS)


def numeric_inputs(st: Structure, g: FloatArray | None, scale: float) -> dict[str, FloatArray]:
    """The constant inputs: block and small targets' indices and positions, each block
    target's datum columns ``G_t`` (3 x n_datum each, scaled), the small targets'
    selections, and the part of ``C`` the scale bars and the datum's small columns make."""
    lay = st.layout
    blocks = np.flatnonzero(lay.block >= 0)
    blocks = blocks[np.argsort(lay.block[blocks])]
    small = np.flatnonzero(lay.block < 0)  # bar ends and fixed targets
    n_s, m = lay.n_small, st.m
    gb = np.zeros((3, st.n_datum * len(blocks)))
    c0 = np.zeros((m, m))
    if g is not None:
        nb3 = 3 * lay.n_blocks
        for j in range(len(blocks)):
            gb[:, st.n_datum * j : st.n_datum * (j + 1)] = g[:, 3 * j : 3 * j + 3].T * scale
        gs = g[:, nb3:].T * scale
        c0[:n_s, n_s:] += gs
        c0[n_s:, :n_s] += gs.T
    select = np.zeros((3, m * len(small)))
    for j, t in enumerate(small):
        if lay.target_cols[t] >= 0:
            select[:, m * j + lay.target_cols[t] : m * j + lay.target_cols[t] + 3] = np.eye(3)
    return {"blocks": blocks, "small": small, "g": gb, "select": select, "c0": c0}
