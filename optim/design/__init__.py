"""Design of experiments: Ipopt design NLPs over a study's set-up, with multistart."""

from __future__ import annotations

from caldoe.optim.design.optimize import optimize
from caldoe.optim.design.problem import build_nlp, objective_values, pack_parameters, rule_values
from caldoe.optim.design.results import (
    ActiveConstraint,
    DesignResult,
    Objective,
    StartOutcome,
    ViolatedConstraint,
)
from caldoe.optim.design.settings import DesignSettings
from caldoe.optim.design.status import IPOPT_STATUS_MAP, Status, from_ipopt

__all__ = [
    "IPOPT_STATUS_MAP",
    "ActiveConstraint",
    "DesignResult",
    "DesignSettings",
    "Objective",
    "StartOutcome",
    "Status",
    "ViolatedConstraint",
    "build_nlp",
    "from_ipopt",
    "objective_values",
    "optimize",
    "pack_parameters",
    "rule_values",
]
