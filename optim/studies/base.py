"""What every study is made of, and its one-time CasADi build.

A study (one module per thesis set-up) is a frozen :class:`Study`: setup variables with
units and default bounds, the quantities it estimates, the inputs it carries in from
another study, its primitive observations, and four symbolic pieces:

* ``readings(s, b, opts)`` — the inverse trigonometric analysis: the readings a perfect
  instrument shows for set-up ``s`` (the thesis's 5.2.1);
* ``closed_form(m, b, opts)`` — the thesis's explicit estimator ``q = g(m, b)``;
* ``truth(s, b, opts)`` and ``forward(u, b, opts)`` — the unknowns ``u`` of the general
  least-squares estimator and its forward model ``m = h(u, b)``;
* ``domain(s, b, opts)`` and ``lab(s, b, lab, opts)`` — rules ``expr > 0`` of the model's
  domain and lab constraints ``expr >= 0``.

Inside the expressions lengths are mm and angles radians.  :func:`build` turns a study and
its options into CasADi functions once; the result is cached per structure.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca

from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments import ObservationSpec

#: Frozen, hashable study options (e.g. which reference lengths are observed).
Options = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class SetupVariable:
    """A geometry the experimenter chooses.

    ``default`` and ``bounds`` are API units (mm or degrees): the thesis lab.  ``scale`` is
    the typical magnitude the optimizer divides by (metres for lengths).  ``designable`` is
    false for a quantity of the set-up the experimenter does not choose (the orientation of
    the axis being measured): it is held at its value unless ``free`` names it.
    """

    name: str
    unit: str
    description: str
    default: float
    bounds: tuple[float, float]
    scale: float = 1000.0
    designable: bool = True


@dataclass(frozen=True)
class Quantity:
    """An estimated, carried-in or unknown quantity (API unit); ``weight`` is its default
    weight in the design objective."""

    name: str
    unit: str
    description: str
    weight: float = 1.0


@dataclass(frozen=True)
class LabParameter:
    """A number describing the lab (minimum focusing distance, ...), API units."""

    name: str
    unit: str
    description: str
    default: float


@dataclass(frozen=True)
class Rule:
    """A symbolic rule ``expr > 0`` (domain) or ``expr >= 0`` (lab), with its wording."""

    name: str
    field: str
    text: str
    expr: ca.SX
    margin: float = 0.0


@dataclass(frozen=True)
class Study:
    """A measurement set-up of the thesis: data plus CasADi expressions."""

    name: str
    title: str
    reference: str
    setup: tuple[SetupVariable, ...]
    estimates: tuple[Quantity, ...]
    inputs: tuple[Quantity, ...]
    unknowns: tuple[Quantity, ...]
    estimate_index: tuple[int, ...]
    region: tuple[str, ...]
    lab_parameters: tuple[LabParameter, ...]
    observations: Callable[[Options], tuple[ObservationSpec, ...]]
    readings: Callable[[ca.SX, ca.SX, Options], ca.SX]
    closed_form: Callable[[ca.SX, ca.SX, Options], ca.SX]
    truth: Callable[[ca.SX, ca.SX, Options], ca.SX]
    forward: Callable[[ca.SX, ca.SX, Options], ca.SX]
    domain: Callable[[ca.SX, ca.SX, Options], list[Rule]]
    lab: Callable[[ca.SX, ca.SX, Mapping[str, ca.SX], Options], list[Rule]]
    options_from: Callable[[Mapping[str, Any]], Options] = field(default=lambda _: ())
    used_setup_names: Callable[[Options], tuple[str, ...]] | None = None
    #: Request fields that are structure options (read by ``options_from``).
    request_options: tuple[str, ...] = ()

    unknowns_for: Callable[[Options], tuple[Quantity, ...]] | None = None
    #: ``q = g(u, b)`` when the estimates are functions of the least-squares unknowns rather
    #: than some of them (default: ``u[estimate_index]``).
    estimates_from: Callable[[ca.SX, ca.SX, Options], ca.SX] | None = None

    def unknowns_of(self, opts: Options) -> tuple[Quantity, ...]:
        """The least-squares unknowns of this structure."""
        return self.unknowns if self.unknowns_for is None else self.unknowns_for(opts)

    def used_setup(self, opts: Options) -> tuple[str, ...]:
        """The set-up variables this structure's model reads."""
        return self.setup_names if self.used_setup_names is None else self.used_setup_names(opts)

    def setup_variable(self, name: str) -> SetupVariable:
        for v in self.setup:
            if v.name == name:
                return v
        raise InvalidInput("setup", f"unknown setup variable {name!r} for study {self.name!r}")

    @property
    def setup_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.setup)

    @property
    def estimate_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.estimates)


@dataclass(frozen=True)
class AnalysisStudy:
    """A study with no set-up to design: plain data (API units) in, plain data out."""

    name: str
    title: str
    reference: str
    run: Callable[[Mapping[str, Any]], dict[str, Any]]


@dataclass(frozen=True, eq=False)
class BuiltStudy:
    """CasADi functions of one study structure (a study with fixed options).

    Compared and hashed by identity: :func:`build` makes one per structure.
    """

    study: Study
    options: Options
    observations: tuple[ObservationSpec, ...]
    s: ca.SX
    b: ca.SX
    lab_symbols: dict[str, ca.SX]
    readings: ca.Function  # (s, b) -> m
    closed_form: ca.Function  # (m, b) -> q
    closed_jacobian: ca.Function  # (m, b) -> (dq/dm, dq/db)
    truth: ca.Function  # (s, b) -> u
    forward: ca.Function  # (u, b) -> m
    forward_jacobian: ca.Function  # (u, b) -> (dh/du, dh/db)
    from_unknowns: ca.Function  # (u, b) -> (q, dq/du, dq/db): the LS estimates
    domain_rules: tuple[Rule, ...]
    domain: ca.Function  # (s, b) -> rule values (> 0 required)
    lab_rules: tuple[Rule, ...]
    lab_function: ca.Function  # (s, b, lab) -> rule values (>= 0 required)
    at_setup_closed: ca.Function  # (s, b) -> (domain, m0, q0, dq/dm, dq/db), one call
    at_setup_ls: ca.Function  # (s, b) -> (domain, m0, u0, dh/du, dh/db), one call

    @property
    def n_obs(self) -> int:
        return len(self.observations)

    @property
    def angular_observations(self) -> tuple[bool, ...]:
        return tuple(o.kind in ("azimuth", "elevation", "encoder") for o in self.observations)


D = ca.densify


@lru_cache(maxsize=128)  # structures come from requests: bounded
def build(study: Study, options: Options = ()) -> BuiltStudy:
    """Build (once per structure) the CasADi functions of ``study`` with ``options``."""
    obs = study.observations(options)
    s = ca.SX.sym("s", len(study.setup))
    b = ca.SX.sym("b", len(study.inputs))
    m = ca.SX.sym("m", len(obs))
    u = ca.SX.sym("u", len(study.unknowns_of(options)))
    lab = {p.name: ca.SX.sym(p.name) for p in study.lab_parameters}
    lab_vec = ca.vertcat(*lab.values()) if lab else ca.SX(0, 1)
    q = study.closed_form(m, b, options)
    h = study.forward(u, b, options)
    dom = study.domain(s, b, options)
    labr = study.lab(s, b, lab, options)
    return BuiltStudy(
        study=study,
        options=options,
        observations=obs,
        s=s,
        b=b,
        lab_symbols=lab,
        readings=ca.Function("readings", [s, b], [D(study.readings(s, b, options))]),
        closed_form=ca.Function("closed_form", [m, b], [D(q)]),
        closed_jacobian=ca.Function(
            "closed_jacobian", [m, b], [D(ca.jacobian(q, m)), D(ca.jacobian(q, b))]
        ),
        truth=ca.Function("truth", [s, b], [D(study.truth(s, b, options))]),
        forward=ca.Function("forward", [u, b], [D(h)]),
        forward_jacobian=ca.Function(
            "forward_jacobian", [u, b], [D(ca.jacobian(h, u)), D(ca.jacobian(h, b))]
        ),
        from_unknowns=_from_unknowns(study, options, u, b),
        domain_rules=tuple(dom),
        domain=ca.Function("domain", [s, b], [ca.vertcat(*[r.expr for r in dom])]),
        lab_rules=tuple(labr),
        lab_function=ca.Function(
            "lab",
            [s, b, lab_vec],
            [D(ca.vertcat(*[r.expr for r in labr])) if labr else ca.SX(0, 1)],
        ),
        **_at_setup(study, options, s, b, m, q, u, h, dom),
    )


def _from_unknowns(study: Study, options: Options, u: ca.SX, b: ca.SX) -> ca.Function:
    if study.estimates_from is None:
        q = u[list(study.estimate_index)]
    else:
        q = study.estimates_from(u, b, options)
    return ca.Function("from_unknowns", [u, b], [D(q), D(ca.jacobian(q, u)), D(ca.jacobian(q, b))])


def _at_setup(
    study: Study,
    options: Options,
    s: ca.SX,
    b: ca.SX,
    m: ca.SX,
    q: ca.SX,
    u: ca.SX,
    h: ca.SX,
    dom: list[Rule],
) -> dict[str, ca.Function]:
    """Everything an analysis needs at one set-up, in one call per estimator route."""
    m0 = study.readings(s, b, options)
    u0 = study.truth(s, b, options)
    domain = ca.vertcat(*[r.expr for r in dom])
    sub_m = [ca.substitute(x, m, m0) for x in (q, ca.jacobian(q, m), ca.jacobian(q, b))]
    sub_u = [ca.substitute(x, u, u0) for x in (ca.jacobian(h, u), ca.jacobian(h, b))]
    return {
        "at_setup_closed": ca.Function(
            "at_setup_closed", [s, b], [D(domain), D(m0), *[D(x) for x in sub_m]]
        ),
        "at_setup_ls": ca.Function(
            "at_setup_ls", [s, b], [D(domain), D(m0), D(u0), *[D(x) for x in sub_u]]
        ),
    }


def cross2(u: tuple[ca.SX, ca.SX], v: tuple[ca.SX, ca.SX]) -> ca.SX:
    """z-component of the planar cross product ``u x v``."""
    return u[0] * v[1] - u[1] * v[0]


def dot2(u: tuple[ca.SX, ca.SX], v: tuple[ca.SX, ca.SX]) -> ca.SX:
    return u[0] * v[0] + u[1] * v[1]


def ccw_angle(u: tuple[ca.SX, ca.SX], v: tuple[ca.SX, ca.SX]) -> ca.SX:
    """Counter-clockwise angle from ``u`` to ``v`` in (-pi, pi]."""
    return ca.atan2(cross2(u, v), dot2(u, v))
