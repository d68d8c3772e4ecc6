"""``joint_correction``: joint readings corrected for the running errors (thesis eq. 6.1).

Plain data in and out (degrees).  The correction factors of each joint (transmission
``K_t``, joint compliance ``K_jc``, link compliance ``K_lc``, backlash ``K_b`` and the
cross coupling ``K_sigma`` with the next joint), as the other studies' answers give them,
with their standard uncertainties; the answer is the corrected angles with theirs.  The
``identification`` study takes the same ``running_errors`` to correct its poses.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification.correction import correct, running_errors

NAME = "joint_correction"
TITLE = "Joint readings corrected for the running errors (eq. 6.1)"
REFERENCE = "Rajagopalan 1986, section 6.2, eq. 6.1"


def errors_from(spec: Mapping[str, Any]) -> Any:
    """The request's ``running_errors`` block as :class:`RunningErrors`."""
    return running_errors(list(spec.get("factors") or []), spec.get("std"))


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    spec = request.get("running_errors") or {}
    errors = errors_from(spec)
    readings = request.get("readings")
    try:
        r = np.asarray(readings, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("readings", "rows of joint angles, degrees") from exc
    if r.ndim != 2 or r.shape[0] == 0:
        raise InvalidInput("readings", "rows of joint angles, degrees")
    reading_std = request.get("reading_std_deg")
    var = None
    if reading_std is not None:
        rs = np.asarray(reading_std, dtype=float)
        if rs.shape != (errors.gain.size,):
            raise InvalidInput("reading_std_deg", f"needs one value per joint ({errors.gain.size})")
        var = rs**2
    corrected, std = correct(r, errors, var)
    return {
        "study": NAME,
        "corrected": corrected.tolist(),
        "std": std.tolist(),
        "matrix": errors.matrix.tolist(),
    }
