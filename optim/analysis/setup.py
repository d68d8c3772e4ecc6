"""Stage 1 of an analysis: the set-up and the lab resolved against the study's defaults,
as vectors in internal units, checked against the model's domain and the lab's rules."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate
from caldoe.optim.instruments import Instrument
from caldoe.optim.propagation.observations import (
    FloatArray,
)
from caldoe.optim.studies.base import BuiltStudy, Study, build
from caldoe.optim.units import to_internal


def _resolve(
    field: str,
    kind: str,
    study: Study,
    defaults: Mapping[str, float],
    given: Mapping[str, float] | None,
) -> dict[str, float]:
    """``defaults`` overridden by ``given``, each value checked finite, unknown names refused."""
    values = dict(given or {})
    unknown = set(values) - set(defaults)
    if unknown:
        raise InvalidInput(
            f"{field}.{sorted(unknown)[0]}", f"unknown {kind}; {study.name} takes {list(defaults)}"
        )
    out = {}
    for name, default in defaults.items():
        value = float(values.get(name, default))
        if not math.isfinite(value):
            raise InvalidInput(f"{field}.{name}", "must be a finite number")
        out[name] = value
    return out


def resolve_setup(study: Study, setup: Mapping[str, float] | None) -> dict[str, float]:
    """The full set-up in API units: the request's values, study defaults for the rest."""
    defaults = {v.name: v.default for v in study.setup}
    return _resolve("setup", "setup variable", study, defaults, setup)


def resolve_lab(study: Study, lab: Mapping[str, float] | None) -> dict[str, float]:
    """Lab parameters in API units: the request's, thesis defaults for the rest."""
    defaults = {p.name: p.default for p in study.lab_parameters}
    return _resolve("lab", "lab parameter", study, defaults, lab)


def setup_vector(study: Study, setup: Mapping[str, float]) -> FloatArray:
    """Internal set-up vector (mm, rad) from API values; a variable the set-up leaves out
    (one the structure does not read) takes its default."""
    return np.array([setup.get(v.name, v.default) * to_internal(v.unit) for v in study.setup])


def lab_vector(study: Study, lab: Mapping[str, float]) -> FloatArray:
    return np.array(
        [
            lab[p.name] * (to_internal(p.unit) if p.unit == "deg" else 1.0)
            for p in study.lab_parameters
        ]
    )


def structure(
    study: Study, instrument: Instrument, options: Mapping[str, Any] | None = None
) -> BuiltStudy:
    """The built study for the options this instrument and the request imply (e.g. how
    many positions a joint is turned to)."""
    context = {"named_lengths": instrument.named_lengths, **dict(options or {})}
    return build(study, study.options_from(context))


def check_domain(built: BuiltStudy, values: FloatArray) -> None:
    """Refuse a set-up whose domain rule values are not all positive, naming the field."""
    for rule, value in zip(built.domain_rules, values):
        if not (np.isfinite(value) and value > 0):
            raise InvalidInput(rule.field, rule.text)


def outputs_of(fn: ca.Function, *args: FloatArray) -> list[FloatArray]:
    """Evaluate a dense-output CasADi function; matrices come back shaped (column-major)."""
    with np.errstate(all="ignore"):
        flat = evaluate(fn, *args)
    out = []
    for k, x in enumerate(flat):
        rows, cols = fn.size_out(k)
        out.append(x if cols == 1 else x.reshape(cols, rows).T)
    return out


def lab_violations(
    built: BuiltStudy, s: FloatArray, b: FloatArray, lab: FloatArray, tol: float = 1e-6
) -> list[str]:
    """Names and wording of the lab constraints the set-up breaks."""
    if not built.lab_rules:
        return []
    (values,) = outputs_of(built.lab_function, s, b, lab)
    return [f"{r.name}: {r.text}" for r, v in zip(built.lab_rules, values) if v < -tol]
