"""The station-placement NLP: decision vector, parameters, objective and rows, and Ipopt.

Decision vector ``z = (x, tau)``: the moving stations' coordinates in metres
(:class:`~.plan.Placement`) and, for a worst-target objective, the epigraph variable
``tau`` (um^2).  Parameters (what a start fixes, so one built solver serves every start):
which pairs are read (``mask``), each reading's external-reliability limit (``ext``, mm),
the sight lines' separating half-spaces ``L x <= h`` (metres; unused rows ``0 <= 1``) and,
for a worst-target objective, which targets the floors and the epigraph are written for.

The active set.  Every target's readings enter the normal equations (``S`` sums them
all), but a worst-target objective and the floors bind at few targets: of 200, a handful
set the worst semi-axis and none may be near a floor.  So the rows of a target's floors
and of its epigraph are written for ``n_slots`` *slots*, each a parameter naming one
target (its position, datum columns, pairs and limits); the solve loop
(:mod:`.solve`) fills them with the targets nearest to binding and solves again with the
offenders when the re-check finds a target outside them above the objective or below a
floor.  When it finds none, every row left out holds at the optimum with a zero multiplier,
so the optimum is the whole problem's KKT point.  Ipopt's cost per iteration follows the
rows and the Jacobian's dense part: 8,612 rows become about 1,200 at 200 targets.

Rows, every one ``>= 0``: the reliability floors of each reading (:mod:`.model`), what each
station needs to read each of its pairs (range, elevation, acceptance, intersection
angle), the epigraph (one target's minors), the sight lines, a polygon region's edges.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.design.status import Status, from_ipopt
from caldoe.optim.ipopt_deadline import deadline_option
from caldoe.optim.network_design import model
from caldoe.optim.network_design.plan import Placement
from caldoe.optim.network_design.sight import Plane

MAP_MODE = "serial"
EPIGRAPH = ("worst_axis", "worst_position", "worst_direction")


@dataclass(frozen=True)
class Groups:
    """Where each kind of row sits in ``g``."""

    floors_block: slice
    floors_small: slice
    floors_bars: slice
    sight: slice
    epigraph: slice
    los: slice
    polygon: slice
    n_floor_block: int  # rows per block target
    n_floor_small: int


@dataclass(frozen=True)
class RowPlan:
    """What :func:`row_labels` needs to name each row: the sight rows' targets (with and
    without a nest normal) and the sight-line row count."""

    bar_cols: list[list[int]]
    with_n: list[int]
    without: list[int]
    small_unknown: np.ndarray  # the small targets among the unknowns, in cov's order
    n_los: int
    sight_kept: np.ndarray  # which of sight_labels' rows the NLP has (:func:`binding_sight`)


@dataclass
class DesignNLP:
    structure: model.Structure
    placement: Placement
    consts: dict[str, FloatArray]
    solver: ca.Function
    evaluate: (
        ca.Function
    )  # (z, p) -> (f, g, cov in units (3 x 3T_unknown), r_slots, r_small, r_bars)
    groups: Groups
    n_los: int
    epigraph: bool
    n_slots: int  # block targets the floors and the epigraph are written for
    rows: RowPlan
    warm_options: dict[str, dict[str, Any]]  # "rounds", "polish": their nlpsol options
    problem: dict[str, ca.MX]
    _warm: dict[str, ca.Function] = field(default_factory=dict)

    def warm(self, kind: str) -> ca.Function:
        """The same NLP warm-started (``rounds``: to the cold solve's tolerance, the next
        round of a start; ``polish``: to the full one), built on first use: a build of
        the 200-target NLP costs seconds, and many answers need neither."""
        if kind not in self._warm:
            self._warm[kind] = ca.nlpsol(
                f"network_design_{kind}", "ipopt", self.problem, self.warm_options[kind]
            )
        return self._warm[kind]

    @property
    def n_x(self) -> int:
        return self.placement.M.shape[1]

    @property
    def every_target(self) -> bool:
        """The slots are the block targets themselves, in their order (no active set)."""
        return self.n_slots == len(self.consts["blocks"])

    def slots(self, chosen: np.ndarray | None = None) -> np.ndarray:
        """The block targets in the slots: ``chosen`` (checked), or the first ones (every
        block target when there is a slot for each)."""
        blocks = self.consts["blocks"]
        if chosen is None or self.every_target:
            return blocks[: self.n_slots]
        chosen = np.asarray(chosen, dtype=int)
        if chosen.shape != (self.n_slots,) or len(set(chosen.tolist())) != self.n_slots:
            raise ValueError(f"{self.n_slots} distinct block targets are wanted: {chosen}")
        if not np.all(self.structure.layout.block[chosen] >= 0):
            raise ValueError(f"not all of {chosen} are block targets")
        return chosen

    def unknown_targets(self, slots: np.ndarray | None = None) -> np.ndarray:
        """The target of each 3-column block of ``evaluate``'s ``cov``."""
        return np.concatenate([self.slots(slots), self.rows.small_unknown]).astype(int)

    def labels(self, slots: np.ndarray | None = None) -> list[tuple[Any, ...]]:
        """What each row of ``g`` is with ``slots`` in the slots (:func:`row_labels`)."""
        return row_labels(self.structure, self.consts, self.slots(slots), self.rows)

    def parameters(
        self,
        on: np.ndarray,
        ext: np.ndarray,
        planes: list[Plane],
        unit: float,
        slots: np.ndarray | None = None,
    ) -> FloatArray:
        """The parameter vector of a start: ``on`` (K, T) pairs read; ``ext`` (3K, T) each
        reading's external-reliability limit, mm; the sight lines' planes; the objective's
        unit (um^2 or um^2 of the sum); the block targets in the slots (every one when
        the NLP has a slot for each)."""
        st, c = self.structure, self.consts
        slot_t = self.slots(slots)
        slots = np.zeros((model.SLOTS * st.k, len(st.plan.targets)))
        for k, ds in enumerate(st.plan.stations):
            for kind in ds.station.readings:
                j = {"hz": 0, "v": 1, "d": 2}[kind]
                slots[model.SLOTS * k + j] = on[k]
        los_l = np.zeros((self.n_los, self.n_x))
        los_h = np.ones(self.n_los)
        pm = self.placement
        if len(planes) > self.n_los:  # a row a start needs must not be dropped
            raise ValueError(f"{len(planes)} sight-line planes for {self.n_los} rows")
        for i, pl in enumerate(planes):
            rows = slice(3 * pl.station, 3 * pl.station + 3)
            los_l[i] = pl.n @ pm.M[rows]
            los_h[i] = (pl.c - float(pl.n @ pm.c[rows])) / 1000.0
        b, s = c["blocks"], c["small"]
        chosen: list[FloatArray] = []
        if not self.every_target:  # the slots' targets: position (m), datum columns, pairs
            n_d = st.n_datum
            j = st.layout.block[slot_t]
            cols = (n_d * j[:, None] + np.arange(n_d)[None, :]).ravel()
            chosen = [
                st.plan.points[slot_t].T.ravel(order="F"),
                c["g"][:, cols].ravel(order="F"),
                slots[:, slot_t].ravel(order="F"),
            ]
        return np.concatenate(
            [
                slots[:, b].ravel(order="F"),
                slots[:, s].ravel(order="F"),
                *chosen,
                ext[:, slot_t].ravel(order="F"),
                ext[:, s].ravel(order="F"),
                on.T.ravel(),
                los_l.ravel(order="F"),
                los_h,
                [unit],
            ]
        )


def build(
    st: model.Structure,
    pm: Placement,
    consts: dict[str, FloatArray],
    bars: tuple[FloatArray, FloatArray, list[tuple[int, int]]],
    n_los: int,
    settings: dict[str, Any],
    n_slots: int | None = None,
) -> DesignNLP:
    """The NLP of ``st`` with ``n_los`` sight-line rows and ``n_slots`` block targets'
    floors and epigraph (every block target's when ``None``, and always for an objective
    that sums over the targets); ``bars`` are the scale bars' rows over the small unknowns,
    their standard deviations and their end targets' columns."""
    plan, k, m = st.plan, st.k, st.m
    pts = plan.points
    blocks, small = consts["blocks"], consts["small"]
    tb, ts, n_t = len(blocks), len(small), len(plan.targets)
    n_x = pm.M.shape[1]
    kind = plan.objective.kind
    epigraph = kind in EPIGRAPH
    ns = tb if n_slots is None or not epigraph else min(max(int(n_slots), 1), tb)
    every = ns == tb
    x = ca.MX.sym("x", n_x)
    tau = ca.MX.sym("tau") if epigraph else ca.MX(0, 1)
    z = ca.vertcat(x, tau)
    mask_b = ca.MX.sym("mask_b", model.SLOTS * k, tb)
    mask_s = ca.MX.sym("mask_s", model.SLOTS * k, ts)
    chosen: list[ca.MX] = []
    if not every:  # the slots' targets (every block target's are constants otherwise)
        slot_p = ca.MX.sym("slot_p", 3, ns)
        slot_g = ca.MX.sym("slot_g", 3, st.n_datum * ns)
        slot_mask = ca.MX.sym("slot_mask", model.SLOTS * k, ns)
        chosen = [slot_p, slot_g, slot_mask]
    ext_b = ca.MX.sym("ext_b", model.SLOTS * k, ns)
    ext_s = ca.MX.sym("ext_s", model.SLOTS * k, ts)
    on = ca.MX.sym("on", k, n_t)
    los_l = ca.MX.sym("los_l", n_los, n_x)
    los_h = ca.MX.sym("los_h", n_los)
    unit = ca.MX.sym("unit")  # um^2 of one unit of tau (the start's measure): tau ~ 1
    p = ca.vertcat(
        *(ca.vec(v) for v in (mask_b, mask_s, *chosen, ext_b, ext_s, on, los_l, los_h)), unit
    )
    pos = ca.mtimes(ca.DM(pm.M), x) * 1000.0 + ca.DM(pm.c)

    s_mat = ca.MX(ca.DM(consts["c0"]))
    a_bar, sd_bar, bar_cols = bars
    if a_bar.size:
        s_mat += ca.DM(a_bar.T @ (a_bar / sd_bar[:, None] ** 2))
    if tb:  # every block target's part of S, its Jacobian written out (model.block_schur)
        s_mat += model.block_schur_function(st, pm, pts[blocks], consts["g"])(x, mask_b)
        # the slots' own D^-1 and K (every block target's, or the slots' targets' again)
        normals = model.normals_function(st).map("m", MAP_MODE, ns, [0], [3])
        if every:
            slot_pts, slot_mask_v, slot_g_v = ca.DM(pts[blocks].T), mask_b, ca.DM(consts["g"])
        else:
            slot_pts, slot_mask_v, slot_g_v = slot_p, slot_mask, slot_g
        d_inv, kt, _, _ = normals(pos, slot_pts, slot_mask_v, slot_g_v)
    if ts:
        f1s = model.small_normals_function(st).map("m", MAP_MODE, ts, [0], [0])
        s_mat += f1s(pos, ca.DM(pts[small].T), mask_s, ca.DM(consts["select"]))
    s_inv = ca.inv(s_mat) if m else ca.MX(0, 0)

    covs, floors_b, floors_s, red_b, red_s = [], ca.MX(0, 1), ca.MX(0, 1), ca.MX(0, 1), ca.MX(0, 1)
    if tb:
        f2 = model.block_analysis_function(st).map("m", MAP_MODE, ns, [0, 6], [])
        kst = ca.mtimes(s_inv, kt)
        cov_b, red_b, fl_b = f2(pos, slot_pts, slot_mask_v, d_inv, kt, kst, s_inv, ext_b)
        covs.append(cov_b)
        floors_b = ca.vec(fl_b)
    unknown_small = [j for j, t in enumerate(small) if st.layout.target_cols[t] >= 0]
    if ts:
        f2s = model.small_analysis_function(st).map("m", MAP_MODE, ts, [0, 4], [])
        cov_s, red_s, fl_s = f2s(
            pos, ca.DM(pts[small].T), mask_s, ca.DM(consts["select"]), s_inv, ext_s
        )
        floors_s = ca.vec(fl_s)
        for j in unknown_small:
            covs.append(cov_s[:, 3 * j : 3 * j + 3])
    cov = ca.horzcat(*covs) * (1e6 / unit) if covs else ca.MX(3, 0)
    n_unknown = cov.shape[1] // 3

    # the scale bars' own readings: redundancy and floors
    r_bars, floors_bars = ca.MX(0, 1), []
    if a_bar.size:
        a = ca.DM(a_bar)
        r_bars = 1 - ca.sum2(ca.mtimes(a, s_inv) * a) / ca.DM(sd_bar**2)
        fl, lam0 = plan.floors, plan.levels.lambda0
        for j in range(a_bar.shape[0]):
            if fl.r_min:
                floors_bars.append(r_bars[j] - fl.r_min)
            if fl.mdb_distance_mm is not None:
                floors_bars.append(r_bars[j] - lam0 * sd_bar[j] ** 2 / fl.mdb_distance_mm**2)
            if fl.external_mm is not None:
                q = ca.mtimes(s_inv, a[j, :].T)
                for c0 in bar_cols[j]:
                    shift2 = ca.sumsqr(q[c0 : c0 + 3])
                    floors_bars.append(
                        r_bars[j] - lam0 * shift2 / (fl.external_mm**2 * sd_bar[j] ** 2)
                    )
    floors_bars_v = ca.vertcat(*floors_bars) if floors_bars else ca.MX(0, 1)

    # what each station needs to read each pair
    sight_rows = []
    with_n = [t for t in range(n_t) if plan.normals[t] is not None]
    without = [t for t in range(n_t) if plan.normals[t] is None]
    for group, normal in ((with_n, True), (without, False)):
        if not group:
            continue
        f3 = model.sight_function(st, normal).map("m", MAP_MODE, len(group), [0], [])
        nrm = np.array([plan.normals[t] if normal else (0.0, 0.0, 1.0) for t in group]).T
        cols = [on[:, t] for t in group]
        sight_rows.append(ca.vec(f3(pos, ca.DM(pts[group].T), ca.horzcat(*cols), ca.DM(nrm))))
    sight_kept = binding_sight(st, pm, sight_labels(st, with_n, without))
    sight_v = ca.vertcat(*sight_rows)[sight_kept.tolist()] if sight_kept.size else ca.MX(0, 1)

    if epigraph:
        fe = model.objective_function(kind, plan.objective.direction).map(
            "m", MAP_MODE, n_unknown, [1], []
        )
        epi = ca.vec(fe(cov, tau))
        f = tau
    else:
        epi = ca.MX(0, 1)
        diag = ca.vertcat(
            *[
                ca.vertcat(cov[0, 3 * j], cov[1, 3 * j + 1], cov[2, 3 * j + 2])
                for j in range(n_unknown)
            ]
        )
        if kind == "mean":
            f = ca.sum1(diag) / max(n_unknown, 1)
        else:
            w = np.tile(np.asarray(plan.objective.weights, dtype=float), n_unknown)
            f = ca.dot(ca.DM(w), diag)
    los = los_h - ca.mtimes(los_l, x) if n_los else ca.MX(0, 1)
    poly = []
    for s_i, ds in enumerate(plan.stations):
        if ds.region is None or ds.mount is not None:
            continue
        for a_x, a_y, b in ds.region.halfplanes:
            row = a_x * pm.M[3 * s_i] + a_y * pm.M[3 * s_i + 1]
            const = b - a_x * pm.c[3 * s_i] - a_y * pm.c[3 * s_i + 1]
            poly.append(const / 1000.0 - ca.dot(ca.DM(row), x))
    poly_v = ca.vertcat(*poly) if poly else ca.MX(0, 1)
    parts = [floors_b, floors_s, floors_bars_v, sight_v, epi, los, poly_v]
    g = ca.vertcat(*parts)
    edges = np.cumsum([0] + [int(v.shape[0]) for v in parts])
    groups = Groups(
        *(slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])),
        model.floors_per_target(st),
        model.floors_per_target(st),
    )
    opts = {
        "print_time": False,
        "error_on_fail": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(settings.get("max_iter", 200)),
        # L-BFGS creeps near a kink of the epigraph: an objective that stops moving (1e-6
        # relative over 5 iterations) at a dual infeasibility below 1e-4 is converged
        "ipopt.tol": float(settings.get("tol", 1e-6)),
        "ipopt.acceptable_tol": 1e-4,
        "ipopt.acceptable_iter": 5,
        "ipopt.acceptable_obj_change_tol": 1e-6,
        "ipopt.constr_viol_tol": 1e-7,
        "ipopt.hessian_approximation": settings.get("hessian", "limited-memory"),
        # SR1, not BFGS: at a worst-target optimum several targets' epigraph rows bind, and
        # BFGS's positive definite model crept along that kink 2 mm an iteration for
        # hundreds of iterations.  On 18 tracker cells (3 starts each) SR1 left no start
        # unconverged (BFGS 3), was better on 5 and worse on 1, in 2/3 of the time
        "ipopt.limited_memory_update_type": "sr1",
        "ipopt.max_wall_time": float(settings.get("wall_s", 60.0)),
    }
    # the request's deadline, read after every iteration: a solver serves many solves, and
    # max_wall_time (fixed at the build) would give a late one the whole limit again
    opts |= deadline_option("network_design")  # kept alive by warm_options below
    opts.update(settings.get("ipopt", {}))
    opts.update(settings.get("nlpsol", {}))
    problem = {"x": z, "p": p, "f": f, "g": g}
    solver = ca.nlpsol("network_design", "ipopt", problem, opts)
    # warm from an optimum and its multipliers: the next round of a start (to the cold
    # solve's tolerance) and the polish of the best start (to the full one)
    warm = dict(opts) | {
        "ipopt.warm_start_init_point": "yes",
        "ipopt.warm_start_bound_push": 1e-9,
        "ipopt.warm_start_mult_bound_push": 1e-9,
        "ipopt.mu_init": 1e-6,
        "ipopt.max_iter": 100,
    }
    strict = warm | {
        "ipopt.max_iter": 30,  # a polish: it carries on, it does not start again
        "ipopt.tol": 1e-10,
        "ipopt.acceptable_tol": 1e-7,
        "ipopt.acceptable_iter": 3,
        "ipopt.acceptable_obj_change_tol": 1e-9,
    }
    evaluate = ca.Function("evaluate", [z, p], [f, g, cov, red_b, red_s, r_bars])
    rows = RowPlan(bars[2], with_n, without, small[unknown_small].astype(int), n_los, sight_kept)
    out = DesignNLP(
        st, pm, consts, solver, evaluate, groups, n_los, epigraph, ns, rows,
        {"rounds": warm, "polish": strict}, problem,
    )  # fmt: skip
    if len(out.labels()) != int(g.shape[0]):  # the labels mirror the rows' construction
        raise AssertionError(f"{len(out.labels())} labels for {g.shape[0]} rows")
    return out


def _floor_names(st: model.Structure, kind: str) -> list[str]:
    fl = st.plan.floors
    names = ["r_min"] if fl.r_min else []
    if (fl.mdb_distance_mm if kind == "d" else fl.mdb_angle) is not None:
        names.append("mdb")
    if fl.external_mm is not None:
        names.append("external")
    return names


def row_labels(
    st: model.Structure, consts: dict[str, FloatArray], slots: np.ndarray, rows: RowPlan
) -> list[tuple[Any, ...]]:
    """Each row of ``g``, in the order :func:`build` stacks them, with the block targets
    ``slots`` in the slots: ``("floor", name, station, target, kind)``, ``("bar_floor",
    name, bar)``, ``("sight", rule, station, target)``, ``("intersection", a, b,
    target)``, ``("epigraph", target)``, ``("los", i)``, ``("polygon", station, edge)``."""
    plan = st.plan
    bar_cols, with_n, without, n_los = rows.bar_cols, rows.with_n, rows.without, rows.n_los
    unknown_targets = np.concatenate([slots, rows.small_unknown]).astype(int)
    out: list[tuple[Any, ...]] = []
    for group in (slots, consts["small"]):
        for t in group:
            for k, ds in enumerate(plan.stations):
                for kind in ds.station.readings:
                    out += [("floor", n, k, int(t), kind) for n in _floor_names(st, kind)]
    for j, cols in enumerate(bar_cols):
        fl = plan.floors
        names = (["r_min"] if fl.r_min else []) + (
            ["mdb"] if fl.mdb_distance_mm is not None else []
        )
        names += ["external"] * (len(cols) if fl.external_mm is not None else 0)
        out += [("bar_floor", n, j) for n in names]
    sight = sight_labels(st, with_n, without)
    out += [sight[i] for i in rows.sight_kept]
    if plan.objective.kind in EPIGRAPH:
        per = 7 if plan.objective.kind == "worst_axis" else 1
        for t in unknown_targets:
            out += [("epigraph", int(t))] * per
    out += [("los", i) for i in range(n_los)]
    for s_i, ds in enumerate(plan.stations):
        if ds.region is None or ds.mount is not None:
            continue
        out += [("polygon", s_i, e) for e in range(len(ds.region.halfplanes))]
    return out


def sight_labels(
    st: model.Structure, with_n: list[int], without: list[int]
) -> list[tuple[Any, ...]]:
    """Every row :func:`model.sight_function` gives, in the order :func:`build` stacks
    them: ``("sight", rule, station, target)`` and ``("intersection", a, b, target)``."""
    plan = st.plan
    out: list[tuple[Any, ...]] = []
    for group, normal in ((with_n, True), (without, False)):
        for t in group:
            for k, ds in enumerate(plan.stations):
                sight = ds.sight
                rules = ["min_range"]
                if np.isfinite(sight.max_range_mm):
                    rules.append("max_range")
                if sight.elevation_min_deg > -90.0:
                    rules.append("elevation_min")
                if sight.elevation_max_deg < 90.0:
                    rules.append("elevation_max")
                if normal and sight.acceptance_deg is not None:
                    rules.append("acceptance")
                out += [("sight", r, k, t) for r in rules]
            if plan.min_intersection > 0:
                angular = [
                    k for k, ds in enumerate(plan.stations) if "d" not in ds.station.readings
                ]
                for i, a in enumerate(angular):
                    out += [("intersection", a, b, t) for b in angular[i + 1 :]]
    return out


#: How far inside a range limit (mm) every position a station can take must stay for its
#: row to be left out of the NLP.
RANGE_CLEARANCE_MM = 1.0


def reach(pm: Placement, k: int) -> tuple[FloatArray, FloatArray]:
    """The box of every position station ``k`` can take (mm): the placement's bounds
    through its affine map."""
    rows, c = pm.M[3 * k : 3 * k + 3], pm.c[3 * k : 3 * k + 3]
    up = np.where(rows > 0, rows * pm.upper, np.where(rows < 0, rows * pm.lower, 0.0))
    down = np.where(rows > 0, rows * pm.lower, np.where(rows < 0, rows * pm.upper, 0.0))
    return c + 1000.0 * down.sum(axis=1), c + 1000.0 * up.sum(axis=1)


def binding_sight(st: model.Structure, pm: Placement, labels: list[tuple[Any, ...]]) -> np.ndarray:
    """The rows of ``labels`` (:func:`sight_labels`) that can bind somewhere the stations
    can stand: a range row is left out when every position of the station's :func:`reach`
    keeps :data:`RANGE_CLEARANCE_MM` inside that range of the target (its row holds
    everywhere, and a row of a pair not read is 1).  Elevation, acceptance and
    intersection rows are kept."""
    pts = st.plan.points
    boxes = [reach(pm, k) for k in range(st.k)]
    keep = []
    for i, lab in enumerate(labels):
        if lab[0] == "sight" and lab[1] in ("min_range", "max_range"):
            _, rule, k, t = lab
            lo, hi = boxes[k]
            p = pts[t]
            sight = st.plan.stations[k].sight
            if rule == "min_range":
                nearest = float(np.linalg.norm(np.clip(p, lo, hi) - p))
                need = max(sight.min_range_mm, model.MIN_RANGE_MM) + model.RANGE_SLACK_MM
                if nearest >= need + RANGE_CLEARANCE_MM:
                    continue
            else:
                farthest = float(np.linalg.norm(np.maximum(np.abs(p - lo), np.abs(p - hi))))
                if farthest <= sight.max_range_mm - model.RANGE_SLACK_MM - RANGE_CLEARANCE_MM:
                    continue
        keep.append(i)
    return np.asarray(keep, dtype=int)


@dataclass(frozen=True)
class Outcome:
    status: Status
    solver_status: str
    z: FloatArray
    f: float
    g: FloatArray
    lam_g: FloatArray
    lam_x: FloatArray
    iterations: int
    time_s: float


def run(
    nlp: DesignNLP,
    z0: FloatArray,
    p: FloatArray,
    warm: Outcome | None = None,
    polish: bool = False,
) -> Outcome:
    """One Ipopt solve from ``z0`` (``warm``: with that outcome's multipliers, to the full
    tolerance with ``polish``); CasADi's own failure is an outcome, not a crash."""
    t0 = time.perf_counter()
    lbx = np.concatenate([nlp.placement.lower, [1e-12] if nlp.epigraph else []])
    ubx = np.concatenate([nlp.placement.upper, [np.inf] if nlp.epigraph else []])
    solver = nlp.solver if warm is None else nlp.warm("polish" if polish else "rounds")
    n_g = int(solver.size1_out("g"))
    args: dict[str, Any] = {
        "x0": z0,
        "p": p,
        "lbx": lbx,
        "ubx": ubx,
        "lbg": np.zeros(n_g),
        "ubg": np.full(n_g, np.inf),
    }
    if warm is not None:  # its multipliers; the point is z0 (the same as warm.z, or moved)
        args |= {"lam_g0": warm.lam_g, "lam_x0": warm.lam_x}
    try:
        r = solver(**args)
    except RuntimeError as exc:
        zeros = np.zeros(n_g)
        return Outcome(
            Status.ERROR,
            str(exc)[:200],
            z0,
            np.nan,
            zeros,
            zeros,
            np.zeros(z0.size),
            0,
            time.perf_counter() - t0,
        )
    stats = solver.stats()
    return Outcome(
        from_ipopt(str(stats.get("return_status", ""))),
        str(stats.get("return_status", "")),
        np.asarray(r["x"]).ravel(),
        float(r["f"]),
        np.asarray(r["g"]).ravel(),
        np.asarray(r["lam_g"]).ravel(),
        np.asarray(r["lam_x"]).ravel(),
        int(stats.get("iter_count", 0)),
        time.perf_counter() - t0,
    )
