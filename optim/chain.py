"""Chaining studies: one study's estimates, with their covariance, as another's inputs.

An :class:`InputSource` carries quantities ``b`` together with what they came from: the
primitive observation blocks behind them, the sensitivity ``db/d(primitives)`` and the real
estimator that produced them.  A downstream study stacks those primitives in front of its
own, so its sensitivity matrix is ``[dq/db . db/dm_src, dq/dm]`` and correlations that
come from shared inputs (the same L error in every triangulated point) are kept exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import (
    FloatArray,
    ObservationBlock,
    correlated_quantities,
    stack,
)
from caldoe.optim.units import to_internal


@dataclass(frozen=True)
class InputSource:
    """Quantities carried into a study (internal units).

    Attributes
    ----------
    names, units : tuple of str
    values : ndarray, shape (p,)
    blocks : tuple of ObservationBlock
        The primitive observations behind the quantities.
    jacobian : ndarray, shape (p, n_src)
        Sensitivity of the quantities to those primitives.
    estimator : callable
        Maps primitive draws (N, n_src) to quantity draws (N, p): the upstream estimator.
    origin : str
        ``"baseline"`` (given directly) or the upstream study's name.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    values: FloatArray
    blocks: tuple[ObservationBlock, ...]
    jacobian: FloatArray
    estimator: Callable[[FloatArray], FloatArray]
    origin: str

    @property
    def n_primitives(self) -> int:
        return sum(b.size for b in self.blocks)

    @property
    def worst_case(self) -> FloatArray:
        """Each quantity's own worst-case bound, ``|J| Delta`` over its primitives (the
        intermediates' bounds of the thesis's Appendix B measure)."""
        return np.abs(self.jacobian) @ stack(self.blocks).half_widths


def given(
    names: Sequence[str],
    units: Sequence[str],
    values: Sequence[float],
    covariance: Sequence[Sequence[float]],
    worst_case: Sequence[float] | None = None,
    *,
    field: str = "baseline",
) -> InputSource:
    """Quantities stated directly with their covariance (API units: mm, degrees).

    ``worst_case`` optionally gives each quantity's worst-case bound; without it the bound
    is ``sqrt(3) u`` (the rectangular half-width with the same standard uncertainty).
    """
    f = np.array([to_internal(u) for u in units])
    vals = np.asarray(values, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    if vals.shape != (len(names),) or not np.all(np.isfinite(vals)):
        raise InvalidInput(field, f"needs finite values for {list(names)}")
    try:
        block = correlated_quantities(
            [f"{field}.{n}" for n in names],
            list(units),
            vals * f,
            cov * np.outer(f, f),
            None if worst_case is None else np.asarray(worst_case, dtype=float) * f,
        )
    except InvalidInput as exc:
        raise InvalidInput(f"{field}.covariance", exc.rule) from exc
    return InputSource(
        names=tuple(names),
        units=tuple(units),
        values=vals * f,
        blocks=(block,),
        jacobian=np.eye(len(names)),
        estimator=lambda x: x,
        origin=field,
    )
