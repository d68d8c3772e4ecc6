"""The design NLP of a study structure, built once and re-solved with new parameters.

Decision variables ``x = [z, t, zeta]``:

* ``z`` — the set-up, scaled (``s = z * scale``: metres for lengths);
* ``t`` — epigraph variables of the worst-case bound, ``t_qi >= |c_q J_qi Delta_i|`` so
  that ``sum_i t_qi`` is the bound without absolute values; held in split form
  ``t = p + n``, ``p - n = c_q J_qi Delta_i``, ``p, n >= 0`` for Ipopt, or as two rows
  ``t -+ c_q J_qi Delta_i >= 0`` for the active-set SQP.  Only for the pairs that can
  move the objective: estimates with a nonzero weight (:attr:`Structure.active`) and, of
  their primitives, those whose sensitivity is not structurally zero.  The others'
  errors are computed for the answer only;
* ``zeta`` — the epigraph of the weighted maximum (minimax form).

Objective, in objective units (mm for lengths, arc-seconds for angles; ``c_q`` converts):
the thesis's weighted sum of squares ``sum_q w_q e_q^2`` (eq. 5.2.9) or the weighted maximum
``max_q w_q e_q``, over ``e_q`` the worst-case bound or the standard uncertainty
``sqrt(diag(J Sigma J^T))``, times a scale parameter so that Ipopt sees values near one.

Parameters ``p`` (so one built solver serves every request of the structure): the carried-in
inputs ``b0``, their sensitivity ``J_src``, the half-widths ``Delta``, the covariance
``Sigma`` of all primitives, the weights, the lab numbers and the objective scale.

Constraints: the epigraph rows, the model's domain (``expr >= margin``, so iterates stay
where the formulas are defined) and the lab (``expr >= 0``), the latter two in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from caldoe.optim.analysis.intermediate import intermediate_function
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate, evaluate_rows
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.studies.base import BuiltStudy
from caldoe.optim.units import objective_factor, to_internal

MEASURES = ("worst_case", "standard", "thesis_intermediate")
FORMS = ("sum_of_squares", "max")
EPIGRAPHS = ("split", "rows")
_RULE_SCALE = 1e-3  # domain and lab rows in metres


@dataclass(frozen=True)
class Structure:
    """What fixes the shape of the NLP (the solver cache key)."""

    built: BuiltStudy
    estimator: str
    measure: str
    form: str
    n_src: int
    active: tuple[bool, ...] = ()
    """Per estimate: does its weight count (nonzero)?  ``()`` means every estimate."""
    epigraph: str = "split"
    """How ``t >= |v|`` is held: ``"split"`` (``t = p + n``, ``p - n = v``, ``p, n >= 0``:
    bounds, which cost an interior-point method less than rows) or ``"rows"`` (``t - v >= 0``
    and ``t + v >= 0``: half the variables, which an active-set QP pays for)."""


@dataclass(frozen=True, eq=False)
class DesignNLP:
    """The symbolic design problem and its layout."""

    structure: Structure
    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    n_z: int
    n_t: int
    n_zeta: int
    active: tuple[int, ...]  # the estimates in the NLP's objective
    pairs: tuple[tuple[int, int], ...]  # (estimate, primitive) of each epigraph term
    scale: FloatArray  # z -> internal set-up
    param_layout: dict[str, slice]
    g_names: tuple[str, ...]  # row names (epigraph rows are "epigraph")
    g_kinds: tuple[str, ...]  # "epigraph" | "objective" | "domain" | "lab"
    g_fields: tuple[str, ...]
    g_texts: tuple[str, ...]
    g_lower: FloatArray
    g_upper: FloatArray  # 0 for the epigraph's equality rows, inf for the rest
    lab_jacobian: ca.Function  # (x, p) -> dg/dlab
    objective: ca.Function  # (s_internal, p) -> true objective (no epigraph)
    errors: ca.Function  # (s_internal, p) -> e_q in objective units
    rules: ca.Function  # (s_internal, p) -> [domain - margin; lab] (scaled)
    epigraph_init: ca.Function  # (s_internal, p) -> c J Delta / err_scale at each pair


def _jacobian_total(st: Structure, s: ca.SX, b0: ca.SX, jsrc: ca.SX, cov: ca.SX) -> ca.SX:
    """Sensitivity of the estimates to all primitives at set-up ``s`` (symbolic)."""
    built = st.built
    n_own = built.n_obs
    if st.estimator == "closed_form":
        m0 = built.readings(s, b0)
        jm, jb = built.closed_jacobian(m0, b0)
    else:
        u0 = built.truth(s, b0)
        hu, hb = built.forward_jacobian(u0, b0)
        own = cov[st.n_src :, st.n_src :]
        root_w = ca.diag(1.0 / ca.sqrt(ca.diag(own)))
        a = root_w @ hu  # whitened rows
        col = 1.0 / ca.sqrt(ca.sum1(a**2))  # unit columns: a well-conditioned normal matrix
        a = a @ ca.diag(col)
        gain = ca.diag(col) @ ca.solve(a.T @ a, a.T) @ root_w
        _, gu, gb = built.from_unknowns(u0, b0)
        jm, jb = gu @ gain, -(gu @ gain @ hb) + gb
    if st.n_src == 0:
        return jm
    return ca.horzcat(jb @ jsrc, jm) if n_own else jb @ jsrc


def _thesis_terms(st: Structure, s: ca.SX, b0: ca.SX, delta: ca.SX, wc_inputs: ca.SX) -> ca.SX:
    """The terms of Appendix B's worst case (:mod:`optim.propagation.intermediate`), one
    column each, so that ``sum |terms|`` is the measure: a product of two magnitudes is the
    magnitude of the product, ``|dG/dP| |dP/dm| = |dG/dP dP/dm|``, so the thesis's nested
    sums are one sum of absolute values, which the worst case's epigraph takes as it is."""
    if st.estimator != "closed_form":
        raise InvalidInput(
            "objective.measure", "thesis_intermediate goes with the closed_form estimator"
        )
    built = st.built
    own = delta[st.n_src :]
    m0 = built.readings(s, b0)
    jp, jd, jb, dp_dm, dp_db = intermediate_function(built)(m0, b0)
    n_obs, n_b = jd.shape[1], jb.shape[1]
    cols = []
    for v in range(jp.shape[1]):  # every point coordinate, along each path of B.3.3
        for c in range(dp_dm.shape[1]):
            if not dp_dm[v, c].is_zero():
                cols.append(jp[:, v] * dp_dm[v, c] * own[c % n_obs])
        for c in range(dp_db.shape[1]):
            if not dp_db[v, c].is_zero():
                cols.append(jp[:, v] * dp_db[v, c] * wc_inputs[c % n_b])
    cols += [jd[:, i] * own[i] for i in range(jd.shape[1])]
    cols += [jb[:, j] * wc_inputs[j] for j in range(jb.shape[1])]
    return ca.horzcat(*cols)


@lru_cache(maxsize=64)  # structures come from requests: bounded
def build_nlp(st: Structure) -> DesignNLP:
    """Build the symbolic NLP of a structure (cached)."""
    built = st.built
    study = built.study
    if st.measure not in MEASURES:
        raise InvalidInput("objective.measure", f"must be one of {list(MEASURES)}")
    if st.form not in FORMS:
        raise InvalidInput("objective.form", f"must be one of {list(FORMS)}")
    if st.epigraph not in EPIGRAPHS:
        raise ValueError(f"epigraph must be one of {list(EPIGRAPHS)}")
    n_s = len(study.setup)
    n_b = len(study.inputs)
    n_tot = st.n_src + built.n_obs
    k = len(study.estimates)
    n_lab = len(study.lab_parameters)

    groups = {
        "b0": n_b,
        "jsrc": n_b * st.n_src,
        "delta": n_tot,
        "cov": n_tot * n_tot,
        "weights": k,
        "lab": n_lab,
        "obj_scale": 1,
        "err_scale": k,
        "zeta_scale": 1,
        "wc_inputs": n_b,
    }
    layout, i = {}, 0
    for name, size in groups.items():
        layout[name] = slice(i, i + size)
        i += size
    p = ca.SX.sym("p", i)
    b0 = p[layout["b0"]]
    jsrc = ca.reshape(p[layout["jsrc"]], n_b, st.n_src)
    delta = p[layout["delta"]]
    cov = ca.reshape(p[layout["cov"]], n_tot, n_tot)
    w = p[layout["weights"]]
    lab = p[layout["lab"]]
    obj_scale = p[layout["obj_scale"]]
    err_scale = p[layout["err_scale"]]  # typical error of each estimate (objective units)
    zeta_scale = p[layout["zeta_scale"]]
    wc_inputs = p[layout["wc_inputs"]]  # the inputs' own worst cases (thesis measure)

    scale = np.array([v.scale * to_internal(v.unit) for v in study.setup])
    c = np.array([objective_factor(q.unit) for q in study.estimates])

    s_sym = ca.SX.sym("s", n_s)
    jac = ca.diag(ca.DM(c)) @ _jacobian_total(st, s_sym, b0, jsrc, cov)  # objective units
    if st.measure == "thesis_intermediate":
        signed = ca.diag(ca.DM(c)) @ _thesis_terms(st, s_sym, b0, delta, wc_inputs)
    else:
        signed = jac * ca.repmat(delta.T, k, 1)  # c_q J_qi Delta_i
    wc = ca.sum2(ca.fabs(signed))
    var = ca.diag(jac @ cov @ jac.T)
    bounded = st.measure in ("worst_case", "thesis_intermediate")
    err = wc if bounded else ca.sqrt(var)
    true_obj = ca.sum1(w * err**2) if st.form == "sum_of_squares" else ca.mmax(w * err)

    act = [i for i, a in enumerate(st.active) if a] or list(range(k))
    n_a = len(act)
    w_a = ca.vertcat(*[w[i] for i in act])
    z = ca.SX.sym("z", n_s)
    s = z * ca.DM(scale)
    jac_z = ca.substitute(jac[act, :], s_sym, s)
    signed_z = ca.substitute(signed[act, :], s_sym, s)
    g_rows, names, kinds, fields, texts, lower = [], [], [], [], [], []
    upper: list[float] = []
    parts = [z]
    n_t = n_zeta = 0
    pairs: list[tuple[int, int]] = []
    if bounded:
        # The epigraph t_qi >= |v_qi|, in split form (t = p + n with p - n = v, p, n >= 0:
        # at a minimum p n = 0, so p + n = |v|; the bounds on p, n cost Ipopt less than two
        # inequality rows per term, a third smaller KKT system, ~20 % faster a start) or as
        # rows (t - v >= 0, t + v >= 0: half the variables, for the active-set SQP).
        # Terms only where v_qi is not structurally zero, for the weighted estimates.
        pairs = [
            (act[r], j)
            for r in range(n_a)
            for j in range(signed_z.shape[1])
            if not signed_z[r, j].is_zero()
        ]
        n_v = len(pairs)
        row_of = {q: r for r, q in enumerate(act)}
        flat_signed = ca.vertcat(
            *[signed_z[row_of[q], j] / err_scale[q] for q, j in pairs]
        )  # in units of err_scale: all near one
        if st.epigraph == "split":
            pos, neg = ca.SX.sym("pos", n_v), ca.SX.sym("neg", n_v)
            parts += [pos, neg]
            n_t = 2 * n_v
            terms = pos + neg
            g_rows.append(flat_signed - (pos - neg))
            lower += [0.0] * n_v
            upper += [0.0] * n_v
            n_rows = n_v
        else:
            terms = ca.SX.sym("t", n_v)
            parts.append(terms)
            n_t = n_v
            g_rows += [terms - flat_signed, terms + flat_signed]
            n_rows = 2 * n_v
            lower += [0.0] * n_rows
            upper += [np.inf] * n_rows
        names += ["epigraph"] * n_rows
        kinds += ["epigraph"] * n_rows
        fields += [""] * n_rows
        texts += [""] * n_rows
        summing = ca.DM.zeros(n_a, n_v)  # e_q = sum of its terms
        for t, (q, _) in enumerate(pairs):
            summing[row_of[q], t] = 1.0
        err_a = ca.vertcat(*[err_scale[i] for i in act])
        e_z = (summing @ terms) * err_a
        e_sq = e_z**2
    else:
        e_sq = ca.diag(jac_z @ cov @ jac_z.T)
    if st.form == "sum_of_squares":
        f = ca.sum1(w_a * e_sq) * obj_scale
    else:
        zeta = ca.SX.sym("zeta")
        parts.append(zeta)
        n_zeta = 1
        if bounded:
            g_rows.append(zeta - w_a * e_z / zeta_scale)
        else:
            g_rows.append(zeta**2 - w_a**2 * e_sq / zeta_scale**2)
        names += [f"max_{study.estimates[i].name}" for i in act]
        kinds += ["objective"] * n_a
        fields += [""] * n_a
        texts += [""] * n_a
        lower += [0.0] * n_a
        upper += [np.inf] * n_a
        f = zeta * zeta_scale * obj_scale

    lab_map = dict(zip([lp.name for lp in study.lab_parameters], [lab[j] for j in range(n_lab)]))
    dom_rules = study.domain(s, b0, built.options)
    lab_rules = study.lab(s, b0, lab_map, built.options)
    dom_expr = [(r.expr - r.margin) * _RULE_SCALE for r in dom_rules]
    lab_expr = [r.expr * _RULE_SCALE for r in lab_rules]
    g_rows += dom_expr + lab_expr
    for r in dom_rules:
        names.append(r.name)
        kinds.append("domain")
        fields.append(r.field)
        texts.append(r.text)
        lower.append(0.0)
        upper.append(np.inf)
    for r in lab_rules:
        names.append(r.name)
        kinds.append("lab")
        fields.append(r.field)
        texts.append(r.text)
        lower.append(0.0)
        upper.append(np.inf)
    x = ca.vertcat(*parts)
    g = ca.vertcat(*g_rows)
    rules_expr = ca.vertcat(*(dom_expr + lab_expr))
    rules_s = ca.substitute(rules_expr, z, s_sym / ca.DM(scale))
    return DesignNLP(
        structure=st,
        x=x,
        p=p,
        f=f,
        g=g,
        n_z=n_s,
        n_t=n_t,
        n_zeta=n_zeta,
        active=tuple(act),
        pairs=tuple(pairs),
        scale=scale,
        param_layout=layout,
        g_names=tuple(names),
        g_kinds=tuple(kinds),
        g_fields=tuple(fields),
        g_texts=tuple(texts),
        g_lower=np.array(lower),
        g_upper=np.array(upper),
        lab_jacobian=ca.Function("lab_jac", [x, p], [ca.densify(ca.jacobian(g, lab))]),
        objective=ca.Function("objective", [s_sym, p], [true_obj]),
        errors=ca.Function("errors", [s_sym, p], [ca.densify(err)]),
        rules=ca.Function("rules", [s_sym, p], [ca.densify(rules_s)]),
        epigraph_init=ca.Function(
            "epi0",
            [s_sym, p],
            [ca.densify(ca.vertcat(ca.SX(0, 1), *[signed[q, j] / err_scale[q] for q, j in pairs]))],
        ),
    )


def pack_parameters(
    nlp: DesignNLP,
    *,
    b0: FloatArray,
    jsrc: FloatArray,
    delta: FloatArray,
    cov: FloatArray,
    weights: FloatArray,
    lab: FloatArray,
    obj_scale: float = 1.0,
    err_scale: FloatArray | None = None,
    zeta_scale: float = 1.0,
    wc_inputs: FloatArray | None = None,
) -> FloatArray:
    """The numeric parameter vector (column-major matrices, as CasADi reshapes)."""
    values = {
        "b0": b0,
        "jsrc": np.asarray(jsrc).reshape(-1, order="F"),
        "delta": delta,
        "cov": np.asarray(cov).reshape(-1, order="F"),
        "weights": weights,
        "lab": lab,
        "obj_scale": [obj_scale],
        "err_scale": np.ones(len(weights)) if err_scale is None else err_scale,
        "zeta_scale": [zeta_scale],
        "wc_inputs": np.zeros(len(b0)) if wc_inputs is None else wc_inputs,
    }
    out = np.zeros(nlp.p.numel())
    for name, sl in nlp.param_layout.items():
        out[sl] = np.asarray(values[name], dtype=float).ravel()
    return out


def objective_value(nlp: DesignNLP, s: FloatArray, p: FloatArray) -> float:
    """The true (non-epigraph) objective at internal set-up ``s``."""
    return float(evaluate(nlp.objective, s, p)[0][0])


def objective_values(nlp: DesignNLP, s_rows: FloatArray, p: FloatArray) -> FloatArray:
    """Objective at every row of ``s_rows`` (N, n_s): for grid searches and baselines."""
    n = s_rows.shape[0]
    return evaluate_rows(nlp.objective, s_rows, np.tile(p, (n, 1)))[0][:, 0]


def feasible_minimum(nlp: DesignNLP, s_rows: FloatArray, p: FloatArray) -> tuple[float, int]:
    """The smallest objective over the rows that keep every rule, and how many rows do:
    the grid search the optimizer is compared with."""
    rules = rule_values(nlp, s_rows, p)
    ok = np.all(np.isfinite(rules) & (rules >= 0), axis=1)
    if not ok.any():
        return float("inf"), 0
    return float(np.nanmin(objective_values(nlp, s_rows[ok], p))), int(ok.sum())


def rule_values(nlp: DesignNLP, s_rows: FloatArray, p: FloatArray) -> FloatArray:
    """Domain (minus margin) and lab rule values (>= 0 when satisfied), (N, n_rules)."""
    n = s_rows.shape[0]
    with np.errstate(all="ignore"):
        return evaluate_rows(nlp.rules, s_rows, np.tile(p, (n, 1)))[0]
