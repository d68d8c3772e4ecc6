"""Stages 2-3 of an analysis: the exact readings, the primitive observation blocks and the
sensitivity of the estimates to them (AD through the closed form, or the implicit-function
theorem on the forward model for least squares)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caldoe.optim.analysis.results import ESTIMATORS
from caldoe.optim.analysis.setup import check_domain, outputs_of
from caldoe.optim.chain import InputSource
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.propagation.observations import (
    FloatArray,
    ObservationBlock,
    independent_readings,
)
from caldoe.optim.propagation.sensitivity import implicit_jacobian
from caldoe.optim.studies.base import BuiltStudy


def own_block(built: BuiltStudy, instrument: Instrument, m0: FloatArray) -> ObservationBlock:
    obs = built.observations
    return independent_readings(
        [o.name for o in obs],
        [o.unit for o in obs],
        [o.kind for o in obs],
        m0,
        [instrument.resolution(o) for o in obs],
        [instrument.distribution] * len(obs),
        [instrument.dof(o) for o in obs],
    )


@dataclass(frozen=True)
class Linearization:
    """Internal results of step 3: estimates, sensitivities and the primitive blocks."""

    q0: FloatArray
    jacobian: FloatArray  # (k, n_src + n_own)
    blocks: tuple[ObservationBlock, ...]
    own: ObservationBlock


def linearize(
    built: BuiltStudy,
    s: FloatArray,
    instrument: Instrument,
    inputs: InputSource | None,
    estimator: str,
) -> Linearization:
    """Check the domain, then readings, estimates and the sensitivity to every primitive."""
    if estimator not in ESTIMATORS:
        raise InvalidInput("estimator", f"must be one of {list(ESTIMATORS)}")
    b0 = inputs.values if inputs is not None else np.zeros(0)
    if estimator == "closed_form":
        domain, m0, q0, jm, jb = outputs_of(built.at_setup_closed, s, b0)
        check_domain(built, domain)
        own = own_block(built, instrument, m0)
    else:
        domain, m0, u0, hu, hb = outputs_of(built.at_setup_ls, s, b0)
        check_domain(built, domain)
        own = own_block(built, instrument, m0)
        du_dm, du_db = implicit_jacobian(hu, hb, least_squares_weight(own))
        q0, gu, gb = outputs_of(built.from_unknowns, u0, b0)
        jm, jb = gu @ du_dm, gu @ du_db + gb
    if not (np.all(np.isfinite(jm)) and np.all(np.isfinite(q0))):
        raise InvalidInput("setup", "the estimator is singular at this geometry")
    if inputs is None:
        return Linearization(q0, jm, (own,), own)
    jac = np.hstack([jb @ inputs.jacobian, jm])
    return Linearization(q0, jac, (*inputs.blocks, own), own)


def least_squares_weight(own: ObservationBlock) -> FloatArray:
    std = own.standard_uncertainties
    floor = np.where(std > 0, std, np.max(std) if np.max(std) > 0 else 1.0)
    return np.diag(1.0 / floor**2)


def batch_estimator(
    built: BuiltStudy,
    s: FloatArray,
    instrument: Instrument,
    inputs: InputSource | None,
    estimator: str,
    own: ObservationBlock,
):  # type: ignore[no-untyped-def]
    """The real estimator on draws of all primitives: (N, n_src + n_own) -> (N, k)."""
    n_src = inputs.n_primitives if inputs is not None else 0
    b0 = inputs.values if inputs is not None else np.zeros(0)
    weight = least_squares_weight(own)
    angular = np.array(built.angular_observations)

    def run(draws: FloatArray) -> FloatArray:
        n = draws.shape[0]
        b = inputs.estimator(draws[:, :n_src]) if inputs is not None else np.zeros((n, 0))
        m = draws[:, n_src:]
        if estimator == "closed_form":
            return evaluate_rows(built.closed_form, m, b)[0]
        u_nominal = np.asarray(built.truth(s, b0).full(), dtype=float).ravel()
        res = solve_batch(
            built.forward, built.forward_jacobian, m, b, np.tile(u_nominal, (n, 1)), weight, angular
        )
        out = evaluate_rows(built.from_unknowns, res.u, b)[0]
        out[~res.converged] = np.nan
        return out

    return run
