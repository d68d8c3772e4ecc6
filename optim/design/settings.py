"""Settings of the design optimizer (frozen; after do-mpc's ``_controllersettings``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from optim.errors import InvalidInput

HESSIANS = ("auto", "exact", "limited-memory")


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

    hessian: str = "auto"
    """``"exact"`` (second derivatives by AD), ``"limited-memory"`` (Ipopt's L-BFGS), or
    ``"auto"``: the first start of a new structure runs both and the faster one at the same
    optimum serves that structure from then on (the answer's ``solver.hessian`` says which)."""

    agree: int = 3
    """Stop the multistart once this many converged starts agree on the best objective
    (within ``agree_rtol``); 0 runs every start."""

    agree_rtol: float = 1e-6
    """Relative tolerance within which two starts' objectives agree."""

    agree_min_variables: int = 100
    """The early stop applies to NLPs with at least this many variables (set-up and
    epigraph).  Smaller ones run every planned start: a start costs a few milliseconds
    there, and their lab rules make several local optima (the point study's focus
    spheres leave a worse one at Z = 0 that most starts reach), so the extra starts buy a
    better design for little time.  The rule is by size, not by time, so that the same
    request gets the same answer on a busy machine."""

    small_nlp_mu_init: float = 1e-4
    """Ipopt's initial barrier parameter for NLPs under ``agree_min_variables`` variables
    (which run every start): small, so the starts explore their own basins."""

    on_start: Callable[[int, int, float | None, float], None] | None = field(
        default=None, compare=False
    )
    """Called after each start with (starts done, starts planned, best objective so far or
    None, seconds elapsed): progress for a terminal or a job."""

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

    def runs_every_start(self, n_variables: int) -> bool:
        """Whether an NLP of this many variables is small (``agree_min_variables``): it runs
        every planned start, with Ipopt's barrier starting at ``small_nlp_mu_init``."""
        return n_variables < self.agree_min_variables

    def __post_init__(self) -> None:
        if not 1 <= self.starts <= 1000:
            raise InvalidInput("solver.starts", "must be between 1 and 1000")
        if not 1 <= self.max_iter <= 100_000:
            raise InvalidInput("solver.max_iter", "must be between 1 and 100000")
        if not 0 < self.tol < 1:
            raise InvalidInput("solver.tol", "must lie between 0 and 1")
        if self.hessian not in HESSIANS:
            raise InvalidInput("solver.hessian", f"must be one of {list(HESSIANS)}")
        if not 0 <= self.agree <= 1000:
            raise InvalidInput("solver.agree", "must be between 0 and 1000")
        if not 0 < self.time_limit_s <= 86_400:
            raise InvalidInput("solver.time_limit_s", "must be positive and at most a day")
