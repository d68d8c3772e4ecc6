"""A prior on some parameters while others depend on each other (issue 36: ``prior_std``
with structural dependencies ended in an uncaught LinAlgError in bounded_step)."""

from __future__ import annotations

import numpy as np

from caldoe.optim.identification.identify import bounded_step


def test_a_prior_with_dependent_parameters_takes_the_minimum_norm_step() -> None:
    rng = np.random.default_rng(1)
    base = rng.normal(size=(30, 2))
    jw = np.column_stack([base[:, 0], base[:, 0], base[:, 1]])  # columns 0 and 1 alike
    truth = np.array([0.3, 0.2, -0.4])
    r = -(jw @ truth)  # the residual a step of `truth` removes
    prior = np.diag([0.0, 0.0, 4.0])  # a prior on the third parameter only
    inf = np.full(3, np.inf)
    step, on_bound = bounded_step(jw, r, np.zeros(3), -inf, inf, prior, np.zeros(3), np.ones(3))
    assert np.all(np.isfinite(step)) and not on_bound.any()
    # the data fix the sum of the two alike parameters, the minimum norm splits it evenly
    np.testing.assert_allclose(step[0] + step[1], 0.5, atol=0.05)
    np.testing.assert_allclose(step[0], step[1], atol=1e-9)
