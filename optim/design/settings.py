"""Settings of the design optimizer (frozen; after do-mpc's ``_controllersettings``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from caldoe.optim.errors import InvalidInput

HESSIANS = ("auto", "exact", "limited-memory")
METHODS = ("auto", "ipopt", "sqp")


@dataclass(frozen=True)
class DesignSettings:
    """How the design problem is solved."""

    starts: int = 8
    """Number of starts of the multistart (the user's set-up first, then a Sobol design)."""

    seed: int = 0
    """Seed of the space-filling start design: the same seed gives the same starts."""

    max_iter: int = 300
    """Ipopt iteration limit per start."""

    tol: float = 1e-9
    """Ipopt's relative convergence tolerance."""

    time_limit_s: float = 60.0
    """Wall-clock budget for the whole multistart: no start begins after it has passed."""

    start_time_limit_s: float = 60.0
    """Ipopt's own wall-clock limit for one start (``max_wall_time``, fixed per solver)."""

    method: str = "auto"
    """``"ipopt"`` (interior point), ``"sqp"`` (CasADi's SQP with BFGS and the DAQP
    active-set QP solver, for NLPs of at most 100 variables), or ``"auto"``: Ipopt for
    larger NLPs and where ``hessian`` names one of Ipopt's; for a small one, the first
    request of its structure runs the multistart with both and the better (a lower best
    objective, else fewer iterations) serves the structure from then on (the answer's
    ``solver.method`` says which)."""

    hessian: str = "auto"
    """Ipopt's Hessian: ``"exact"`` (second derivatives by AD), ``"limited-memory"``
    (Ipopt's L-BFGS), or ``"auto"``: the first start of a new structure runs both and the
    faster one at the same optimum serves that structure from then on (the answer's
    ``solver.hessian`` says which; the SQP's is ``"bfgs"``)."""

    agree: int = 3
    """Stop the multistart once this many converged starts agree on the best objective
    (within ``agree_rtol``) and they are at least ``agree_share`` of the converged starts;
    0 runs every start."""

    agree_rtol: float = 1e-6
    """Relative tolerance within which two starts' objectives agree."""

    agree_share: float = 0.7
    """The share of the converged starts that must agree on the best before the multistart
    stops: where starts scatter over several local optima (joint_stiffness: its best basin
    is reached by one start in eight), three that agree on the best so far are no evidence
    that nothing better is left, and the multistart goes on.  The rule is by outcome, not
    by time, so that the same request gets the same answer on a busy machine."""

    small_nlp_variables: int = 100
    """NLPs under this many variables (set-up and epigraph) start Ipopt's barrier at
    ``small_nlp_mu_init``."""

    small_nlp_mu_init: float = 1e-4
    """Ipopt's initial barrier parameter for small NLPs (``small_nlp_variables``): small,
    so the starts explore their own basins (Ipopt's 0.1 pulls them towards one central path,
    and joint_stiffness's 8 starts then reached only its two worse optima)."""

    on_start: Callable[[int, int, float | None, float], None] | None = field(
        default=None, compare=False
    )
    """Called once the solver is built (starts done 0) and after each start with (starts
    done, starts planned, best objective so far or None, seconds elapsed): progress for a
    terminal or a job."""

    compiled: bool = False
    """Run the NLP's derivatives as compiled C (needs a C compiler; built once per structure
    and machine, about 10 s, and cached in ``$CALDOE_CACHE_DIR``): each start then runs
    about 1.6x faster.  Without a compiler the interpreted NLP is used."""

    compile_wait: bool = False
    """With ``compiled``: wait for the first build (``True``), or start it in the background
    and serve the interpreted NLP until the library is there (``False``)."""

    compile_max_instructions: int = 5000
    """With ``compiled``: compile only NLPs whose f and g take at most this many CasADi
    instructions (larger ones take minutes to compile for a small gain)."""

    nlpsol_opts: Mapping[str, Any] = field(default_factory=dict)
    """Extra options passed through to ``casadi.nlpsol`` (e.g. ``{"ipopt.mu_init": 1e-2}``)."""

    def is_small(self, n_variables: int) -> bool:
        """Whether an NLP of this many variables is small (``small_nlp_variables``)."""
        return n_variables < self.small_nlp_variables

    def __post_init__(self) -> None:
        if not 1 <= self.starts <= 1000:
            raise InvalidInput("solver.starts", "must be between 1 and 1000")
        if not 1 <= self.max_iter <= 100_000:
            raise InvalidInput("solver.max_iter", "must be between 1 and 100000")
        if not 0 < self.tol < 1:
            raise InvalidInput("solver.tol", "must lie between 0 and 1")
        if self.method not in METHODS:
            raise InvalidInput("solver.method", f"must be one of {list(METHODS)}")
        if self.method == "sqp" and self.hessian not in ("auto",):
            raise InvalidInput(
                "solver.hessian", "applies to method 'ipopt' only: the SQP uses BFGS"
            )
        if not 0 < self.agree_share <= 1:
            raise InvalidInput("solver.agree_share", "must lie in (0, 1]")
        if self.hessian not in HESSIANS:
            raise InvalidInput("solver.hessian", f"must be one of {list(HESSIANS)}")
        if not 0 <= self.agree <= 1000:
            raise InvalidInput("solver.agree", "must be between 0 and 1000")
        if not 0 < self.time_limit_s <= 86_400:
            raise InvalidInput("solver.time_limit_s", "must be positive and at most a day")
