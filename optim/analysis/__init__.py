"""The analysis of one set-up of any study, as a pipeline of stages.

1. :mod:`.setup`: the set-up and the lab resolved against the study's defaults and
   checked against the model's domain and the lab's rules;
2. :mod:`.linearize`: the exact readings ``m0 = h(s)`` (the inverse trigonometric
   analysis), the primitive observation blocks and the sensitivity ``J = dq/dm`` (AD
   through the closed form, or the implicit-function theorem on the forward model);
3. :mod:`.pipeline`: the measures and the budget, the regions, the Monte Carlo summary
   and the answer in API units (:func:`analyze` runs every stage);
4. :mod:`.intermediate`: the thesis's Appendix B measure, from the study's closed form;
5. :mod:`.chaining`: one study's answer carried into another as its inputs (the
   pre-calibration's baseline into every triangulation).

:mod:`.results` holds what an analysis answers.
"""

from __future__ import annotations

from caldoe.optim.analysis.chaining import upstream_analysis
from caldoe.optim.analysis.linearize import (
    Linearization,
    batch_estimator,
    linearize,
    own_block,
)
from caldoe.optim.analysis.pipeline import analyze
from caldoe.optim.analysis.results import (
    ESTIMATORS,
    Analysis,
    Contribution,
    EstimateResult,
    MonteCarloSummary,
    ObservationResult,
    Region,
)
from caldoe.optim.analysis.setup import (
    check_domain,
    lab_vector,
    lab_violations,
    resolve_lab,
    resolve_setup,
    setup_vector,
    structure,
)

__all__ = [
    "ESTIMATORS",
    "Analysis",
    "Contribution",
    "EstimateResult",
    "Linearization",
    "MonteCarloSummary",
    "ObservationResult",
    "Region",
    "analyze",
    "batch_estimator",
    "check_domain",
    "lab_vector",
    "lab_violations",
    "linearize",
    "own_block",
    "resolve_lab",
    "resolve_setup",
    "setup_vector",
    "structure",
    "upstream_analysis",
]
