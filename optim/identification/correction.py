"""Joint readings corrected for the running errors (thesis eq. 6.1).

The controller reads its encoders at the actuators, so a joint's true angle differs from
the reading by the transmission error, the joint's and the link's compliance, the
backlash and the cross coupling with the next joint:

    theta_j = theta_j^read (1 + K_t,j + K_jc,j + K_lc,j + K_b,j) + theta_(j+1)^read K_sigma,j

with the factors from the transmission, stiffness, compliance, backlash and
cross-coupling studies.  To first order, each corrected angle's variance is
``(theta_j^read)^2 var(sum K) + (theta_(j+1)^read)^2 var(K_sigma) + (1 + sum K)^2
var(reading_j) + K_sigma^2 var(reading_(j+1))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray

FACTORS = ("K_t", "K_jc", "K_lc", "K_b")


@dataclass(frozen=True)
class RunningErrors:
    """Per joint: the sum of the four factors of eq. 6.1 and the cross coupling with the
    next joint (0 for the last), with their variances."""

    gain: FloatArray  # (n,) K_t + K_jc + K_lc + K_b
    coupling: FloatArray  # (n,) K_sigma,j (theta_(j+1)'s share in theta_j)
    gain_var: FloatArray
    coupling_var: FloatArray

    @property
    def matrix(self) -> FloatArray:
        """``A`` with ``theta = A theta_read`` (upper bidiagonal)."""
        n = self.gain.size
        a = np.diag(1.0 + self.gain)
        a[np.arange(n - 1), np.arange(1, n)] = self.coupling[:-1]
        return a


def running_errors(
    factors: list[dict[str, float]], stds: list[dict[str, float]] | None
) -> RunningErrors:
    """From per-joint ``{K_t, K_jc, K_lc, K_b, K_sigma}`` (missing ones 0) and their
    standard uncertainties (independent)."""
    n = len(factors)
    if n == 0:
        raise InvalidInput("running_errors.factors", "give the factors of every joint")
    if stds is not None and len(stds) != n:
        raise InvalidInput("running_errors.std", f"needs one entry per joint ({n})")
    gain, coupling = np.zeros(n), np.zeros(n)
    gain_var, coupling_var = np.zeros(n), np.zeros(n)
    for j, f in enumerate(factors):
        gain[j] = sum(float(f.get(k, 0.0)) for k in FACTORS)
        coupling[j] = float(f.get("K_sigma", 0.0))
        s = {} if stds is None else stds[j]
        gain_var[j] = sum(float(s.get(k, 0.0)) ** 2 for k in FACTORS)
        coupling_var[j] = float(s.get("K_sigma", 0.0)) ** 2
    if coupling[-1] != 0.0:
        raise InvalidInput(
            f"running_errors.factors.{n - 1}.K_sigma",
            "the last joint has no next joint to couple with",
        )
    if np.any(1.0 + gain <= 0.0):
        raise InvalidInput("running_errors.factors", "1 + K_t + K_jc + K_lc + K_b must be > 0")
    return RunningErrors(gain, coupling, gain_var, coupling_var)


def correct(
    readings: FloatArray, errors: RunningErrors, reading_var: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Eq. 6.1 on readings (N, n; any angle unit): the corrected angles and their standard
    uncertainty (same unit; ``reading_var`` (n,) in that unit squared)."""
    r = np.atleast_2d(np.asarray(readings, dtype=float))
    n = errors.gain.size
    if r.shape[1] != n:
        raise InvalidInput("readings", f"needs {n} joint values per row")
    corrected = r @ errors.matrix.T
    nxt = np.zeros_like(r)
    nxt[:, :-1] = r[:, 1:]
    var = r**2 * errors.gain_var + nxt**2 * errors.coupling_var
    if reading_var is not None:
        rv = np.asarray(reading_var, dtype=float)
        next_var = np.append(rv[1:], 0.0)
        var = var + (1.0 + errors.gain) ** 2 * rv + errors.coupling**2 * next_var
    return corrected, np.sqrt(var)


def readings_for(true_joints: FloatArray, errors: RunningErrors) -> FloatArray:
    """The readings a controller shows at the true joints (eq. 6.1 solved for them)."""
    t = np.atleast_2d(np.asarray(true_joints, dtype=float))
    return np.linalg.solve(errors.matrix, t.T).T
