"""The only module that calls ``casadi.nlpsol``: build once, re-solve with new parameters.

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

from optim.design.compiled import compiled_nlp, ready, start_build
from optim.design.problem import DesignNLP
from optim.design.settings import DesignSettings
from optim.design.status import Status, from_ipopt
from optim.errors import SolverError
from optim.propagation.observations import FloatArray

_INF = 1e20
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


class IpoptSolver:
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
        if settings.runs_every_start(nlp.x.numel()):
            # a small NLP runs every start to find its best local optimum: a small initial
            # barrier keeps each start in its own basin (Ipopt's 0.1 pulls them towards one
            # central path, and joint_stiffness's 8 starts then reached only its two worse
            # optima); its starts cost milliseconds either way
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
            n = x0.size
            return Solution(
                Status.ERROR,
                f"casadi: {exc}",
                x0,
                float("nan"),
                np.full(self.nlp.g.numel(), np.nan),
                np.zeros(n),
                np.zeros(self.nlp.g.numel()),
                0,
                time.perf_counter() - t0,
            )
        stats = self._solver.stats()
        return Solution(
            status=from_ipopt(str(stats.get("return_status", ""))),
            solver_status=str(stats.get("return_status", "")),
            x=np.asarray(r["x"].full(), dtype=float).ravel(),
            f=float(r["f"]),
            g=np.asarray(r["g"].full(), dtype=float).ravel(),
            lam_x=np.asarray(r["lam_x"].full(), dtype=float).ravel(),
            lam_g=np.asarray(r["lam_g"].full(), dtype=float).ravel(),
            iterations=int(stats.get("iter_count", 0)),
            time_s=time.perf_counter() - t0,
        )


#: Built solvers, least recently used last out: a request can name a new structure (a
#: robot's misalignments), so the cache is bounded.
_SOLVERS: OrderedDict[tuple[Any, ...], IpoptSolver] = OrderedDict()
_MAX_SOLVERS = 64


#: The Hessian that measured faster, per structure (``hessian="auto"``).
_HESSIAN_CHOICE: OrderedDict[Any, str] = OrderedDict()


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


def get_solver(nlp: DesignNLP, settings: DesignSettings, hessian: str = "exact") -> IpoptSolver:
    """The cached solver of this NLP, Hessian and solver options (built on first use)."""
    key = (
        nlp.structure,
        settings.max_iter,
        settings.tol,
        settings.start_time_limit_s,
        hessian,
        settings.compiled,
        settings.agree_min_variables,
        settings.small_nlp_mu_init,
        repr(sorted(dict(settings.nlpsol_opts).items())),
    )
    solver = _SOLVERS.get(key)
    if solver is not None and solver.pending is not None and ready(solver.pending):
        solver = None  # its compiled library has landed: swap the interpreted one out
    if solver is None:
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
