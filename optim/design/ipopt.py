"""The only module that calls ``casadi.nlpsol``: build once, re-solve with new parameters.

Two methods solve the design NLP:

* Ipopt (interior point, exact or L-BFGS Hessian): every structure;
* CasADi's ``sqpmethod`` with a damped BFGS Hessian and the DAQP dual active-set QP
  solver, on the NLP whose epigraph is held in rows (``Structure.epigraph == "rows"``):
  small NLPs (at most :data:`SQP_MAX_VARIABLES` variables).  Their worst-case optima lie on
  kinks of ``sum |v|``, where an active-set method lands in a few iterations and the
  interior point needs 20-40 barrier steps (point, joint_angle: 3-8 times faster a start).

CasADi's ``RuntimeError`` is translated here into an answer with status ``error``; a solve
never raises for a numerical failure.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.design.compiled import compiled_nlp, ready, start_build
from caldoe.optim.design.problem import DesignNLP
from caldoe.optim.design.settings import DesignSettings
from caldoe.optim.design.status import Status, from_ipopt
from caldoe.optim.errors import SolverError
from caldoe.optim.propagation.observations import FloatArray

_INF = 1e20
#: The SQP's dense BFGS and QP grow with the square and cube of the NLP's size: above this
#: many variables only Ipopt serves (joint_orientation's 149 took 4 times Ipopt's time a
#: start and link_parameters' 330 ten times).
SQP_MAX_VARIABLES = 100
log = logging.getLogger("caldoe.design")


@dataclass(frozen=True)
class Solution:
    """Solver-neutral outcome of one solve (after cvxpy's ``Solution``)."""

    status: Status
    solver_status: str
    x: FloatArray
    f: float
    g: FloatArray
    lam_x: FloatArray
    lam_g: FloatArray
    iterations: int
    time_s: float


class _NlpSolver:
    """A built ``casadi.nlpsol`` re-solved with new parameters; subclasses name its status."""

    nlp: DesignNLP
    _solver: ca.Function

    def _status(self, stats: dict[str, Any], x: FloatArray) -> tuple[Status, str]:
        raise NotImplementedError

    def solve(
        self,
        x0: FloatArray,
        p: FloatArray,
        lbx: FloatArray,
        ubx: FloatArray,
        lbg: FloatArray,
        ubg: FloatArray,
    ) -> Solution:
        t0 = time.perf_counter()
        try:
            r = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError as exc:  # CasADi's own failure: an answer, not a crash
            return _failed(self.nlp, x0, exc, t0)
        stats = self._solver.stats()
        x = np.asarray(r["x"].full(), dtype=float).ravel()
        status, solver_status = self._status(stats, x)
        return Solution(
            status=status,
            solver_status=solver_status,
            x=x,
            f=float(r["f"]),
            g=np.asarray(r["g"].full(), dtype=float).ravel(),
            lam_x=np.asarray(r["lam_x"].full(), dtype=float).ravel(),
            lam_g=np.asarray(r["lam_g"].full(), dtype=float).ravel(),
            iterations=int(stats.get("iter_count", 0)),
            time_s=time.perf_counter() - t0,
        )


class IpoptSolver(_NlpSolver):
    """Ipopt on a :class:`DesignNLP` with exact derivatives from CasADi."""

    def __init__(self, nlp: DesignNLP, settings: DesignSettings, hessian: str = "exact") -> None:
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": settings.max_iter,
            "ipopt.tol": settings.tol,
            "ipopt.max_wall_time": settings.start_time_limit_s,
            "ipopt.bound_relax_factor": 0.0,
            "ipopt.constr_viol_tol": 1e-8,  # rows are in metres: 1e-5 mm
        }
        if hessian == "limited-memory":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        if settings.is_small(nlp.x.numel()):
            # a small initial barrier keeps each start in its own basin (see the setting)
            opts["ipopt.mu_init"] = settings.small_nlp_mu_init
        self.hessian = hessian
        opts.update(dict(settings.nlpsol_opts))
        self.nlp = nlp
        self.compiled = False
        #: The library being built in the background for this solver, if any.
        self.pending: Path | None = None
        if settings.compiled and worth_compiling(nlp, settings):
            try:
                if settings.compile_wait:
                    library = compiled_nlp(nlp.x, nlp.p, nlp.f, nlp.g)
                else:
                    library = start_build(nlp.x, nlp.p, nlp.f, nlp.g)
                    if not ready(library):  # interpreted until the build lands
                        self.pending = library
                if self.pending is None:
                    self._solver = ca.nlpsol("design", "ipopt", str(library), opts)
                    self.compiled = True
                    return
            except (SolverError, RuntimeError) as exc:  # no compiler: interpret instead
                log.warning("using the interpreted design NLP: %s", exc)
        self._solver = ca.nlpsol(
            "design", "ipopt", {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}, opts
        )

    def _status(self, stats: dict[str, Any], x: FloatArray) -> tuple[Status, str]:
        name = str(stats.get("return_status", ""))
        return from_ipopt(name), name


class SqpSolver(_NlpSolver):
    """SQP (CasADi ``sqpmethod``: damped BFGS, DAQP QPs, line search) on a small
    :class:`DesignNLP` whose epigraph is held in rows.  Same interface as
    :class:`IpoptSolver`; interpreted (its function evaluations are a tenth of a start,
    the QPs the rest)."""

    hessian = "bfgs"
    compiled = False
    pending: Path | None = None

    def __init__(self, nlp: DesignNLP, settings: DesignSettings) -> None:
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "max_iter": settings.max_iter,
            "tol_du": settings.tol,
            "tol_pr": 1e-10,  # rows in metres and epigraph units, as Ipopt's constr_viol_tol
            "hessian_approximation": "limited-memory",  # sqpmethod's dense damped BFGS
            "qpsol": "daqp",
            "qpsol_options": {"error_on_fail": False},
            # a trial step outside the model's domain (a NaN row) is the line search's to
            # reject, as Ipopt does: not a warning on the service's standard error
            "show_eval_warnings": False,
        }
        opts.update(dict(settings.nlpsol_opts))
        self.nlp = nlp
        self._solver = ca.nlpsol(
            "design_sqp", "sqpmethod", {"x": nlp.x, "p": nlp.p, "f": nlp.f, "g": nlp.g}, opts
        )

    def _status(self, stats: dict[str, Any], x: FloatArray) -> tuple[Status, str]:
        # sqpmethod's statuses are not Ipopt's: success is its own flag, anything else did
        # not converge (a non-finite iterate is an error)
        if not np.all(np.isfinite(x)):
            status = Status.ERROR
        else:
            status = Status.OPTIMAL if stats.get("success") else Status.NOT_CONVERGED
        return status, f"sqpmethod: {stats.get('return_status', '')}"


def _failed(nlp: DesignNLP, x0: FloatArray, exc: Exception, t0: float) -> Solution:
    """CasADi's own failure: an answer with status ``error``, not a crash."""
    n_g = nlp.g.numel()
    return Solution(
        Status.ERROR,
        f"casadi: {exc}",
        x0,
        float("nan"),
        np.full(n_g, np.nan),
        np.zeros(x0.size),
        np.zeros(n_g),
        0,
        time.perf_counter() - t0,
    )


#: Built solvers, least recently used last out: a request can name a new structure (a
#: robot's misalignments), so the cache is bounded.
_SOLVERS: OrderedDict[tuple[Any, ...], IpoptSolver | SqpSolver] = OrderedDict()
_MAX_SOLVERS = 64


#: The Hessian that measured faster, per structure (``hessian="auto"``).
_HESSIAN_CHOICE: OrderedDict[Any, str] = OrderedDict()

#: The method that measured better, per small structure (``method="auto"``).
_METHOD_CHOICE: OrderedDict[Any, str] = OrderedDict()


def sqp_serves(nlp: DesignNLP) -> bool:
    """Whether the SQP may solve this NLP (small enough: :data:`SQP_MAX_VARIABLES`)."""
    return int(nlp.x.numel()) <= SQP_MAX_VARIABLES


def method_choice(nlp: DesignNLP, settings: DesignSettings) -> str | None:
    """The method to use: the settings' own, Ipopt where the SQP does not serve or a request
    names an Ipopt Hessian, or the one measured better for this structure (``None``:
    ``auto`` and not measured yet)."""
    if settings.method != "auto":
        return settings.method
    if settings.hessian != "auto" or not sqp_serves(nlp):
        return "ipopt"
    return _METHOD_CHOICE.get(nlp.structure)


def record_method(nlp: DesignNLP, method: str) -> None:
    _METHOD_CHOICE[nlp.structure] = method
    while len(_METHOD_CHOICE) > 4 * _MAX_SOLVERS:
        _METHOD_CHOICE.popitem(last=False)


def hessian_choice(nlp: DesignNLP, settings: DesignSettings) -> str | None:
    """The Hessian to use: the settings' own, or the one measured faster for this structure
    (``None``: ``auto`` and not measured yet)."""
    if settings.hessian != "auto":
        return settings.hessian
    return _HESSIAN_CHOICE.get(nlp.structure)


def record_hessian(nlp: DesignNLP, hessian: str) -> None:
    _HESSIAN_CHOICE[nlp.structure] = hessian
    while len(_HESSIAN_CHOICE) > 4 * _MAX_SOLVERS:
        _HESSIAN_CHOICE.popitem(last=False)


def get_sqp_solver(nlp: DesignNLP, settings: DesignSettings) -> SqpSolver:
    """The cached SQP solver of this (rows-epigraph) NLP and solver options."""
    key = (
        nlp.structure,
        "sqp",
        settings.max_iter,
        settings.tol,
        repr(sorted(dict(settings.nlpsol_opts).items())),
    )
    solver = _SOLVERS.get(key)
    if not isinstance(solver, SqpSolver):
        solver = _SOLVERS[key] = SqpSolver(nlp, settings)
        while len(_SOLVERS) > _MAX_SOLVERS:
            _SOLVERS.popitem(last=False)
    else:
        _SOLVERS.move_to_end(key)
    return solver


def get_solver(nlp: DesignNLP, settings: DesignSettings, hessian: str = "exact") -> IpoptSolver:
    """The cached solver of this NLP, Hessian and solver options (built on first use)."""
    key = (
        nlp.structure,
        settings.max_iter,
        settings.tol,
        settings.start_time_limit_s,
        hessian,
        settings.compiled,
        settings.small_nlp_variables,
        settings.small_nlp_mu_init,
        repr(sorted(dict(settings.nlpsol_opts).items())),
    )
    solver = _SOLVERS.get(key)
    if isinstance(solver, IpoptSolver) and solver.pending is not None and ready(solver.pending):
        solver = None  # its compiled library has landed: swap the interpreted one out
    if not isinstance(solver, IpoptSolver):
        solver = _SOLVERS[key] = IpoptSolver(nlp, settings, hessian)
        while len(_SOLVERS) > _MAX_SOLVERS:
            _SOLVERS.popitem(last=False)
    else:
        _SOLVERS.move_to_end(key)
    return solver


def worth_compiling(nlp: DesignNLP, settings: DesignSettings) -> bool:
    """Compile only NLPs whose oracle is small enough for the C compiler to finish in
    seconds (the pre-calibration's has about 900 instructions and compiles in 10 s; the
    link parameters' 13,000 took six minutes for a 1.3x faster start)."""
    size = ca.Function("size", [nlp.x, nlp.p], [nlp.f, nlp.g]).n_instructions()
    return bool(size <= settings.compile_max_instructions)


def infinity() -> float:
    return _INF
