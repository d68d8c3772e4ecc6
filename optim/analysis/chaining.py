"""One study's answer carried into another as its inputs (thesis 4.3: the pre-calibration's
``L, gamma1, gamma2`` with their covariance enter every triangulation).

The upstream study is analyzed like any other; its estimates, their covariance and the
readings behind them become an :class:`~optim.chain.InputSource` of the downstream study,
so that the downstream propagation carries the upstream readings' errors exactly
(``Sigma_q = J_m Sigma_m J_m^T + J_b (J_src Sigma_src J_src^T) J_b^T``, thesis eq. 4.3.1).
A refusal of the upstream request names its field where it sits in the downstream one.
"""

from __future__ import annotations

from typing import Any

from caldoe.optim.analysis.pipeline import analyze
from caldoe.optim.analysis.results import Analysis
from caldoe.optim.errors import InvalidInput
from caldoe.optim.studies.base import Study


def upstream_analysis(study: Study, field: str, **analyze_kwargs: Any) -> Analysis:
    """Analyze ``study``, whose answer a request at ``field`` carries in; an
    :class:`InvalidInput` names ``field.<its own field>``."""
    try:
        return analyze(study, **analyze_kwargs)
    except InvalidInput as exc:
        raise InvalidInput(f"{field}.{exc.field}", exc.rule) from exc
