"""Building blocks shared by every study's request and response.

Units at the boundary: lengths in mm, angles in degrees, instrument resolutions in
arc-seconds.  Every model refuses unknown fields and non-finite numbers.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

#: How every request names its study.
STUDY_DOC = (
    "The study. Optional in the body of a study's own route (/v1/studies/{study}/...), "
    "which names it; a batch item or a request file must give it."
)


#: Unit suffixes of field names: the unit goes in its own column, not in the title.
UNIT_SUFFIXES = ("_arcsec", "_deg", "_mm", "_Nm", "_N", "_kgm2", "_kg", "_s", "_percent")
#: Words a field name abbreviates.
_WORDS = {"min": "minimum", "max": "maximum", "std": "standard deviation", "com": "centre of mass"}
#: Names whose title is not their words (a symbol said in words, a clearer phrase).
_TITLES = {
    "min_focus_distance_mm": "Minimum focusing distance",
    "chi2_quantile": "Chi-square quantile",
    "kappa": "Polyhedron multiplier kappa",
    "num": "Points",
    "samples": "Samples",
    "max_iter": "Iterations per start",
    "optimize_rest": "Optimize the rest after the limit",
    "time_limit_s": "Time limit",
    "link_length_mm": "Link length",
    "dial_gauge_resolution_mm": "Dial-gauge resolution",
    "length_accuracy_mm": "Ruler length accuracy",
    "degrees_of_freedom": "Degrees of freedom",
    "monte_carlo": "Monte Carlo",
    "instrument": "Instrument",
}
#: Symbols kept as the thesis writes them (their description says what they are).
_GREEK = {"alpha", "beta", "gamma", "theta", "sigma", "kappa", "phi", "xi"}


def field_title(name: str, _info: object = None) -> str:
    """The title of a field: its words in sentence case without the unit suffix
    (``min_mark_spacing_mm`` -> "Minimum mark spacing"), or the thesis's symbol as it
    is (``X1``, ``gamma1``, ``R_p``, ``K_t``)."""
    description = str(getattr(_info, "description", "") or "")
    if name == "kappa" and "circle" in description:  # a station's, not the polyhedron's
        return "Circle zero kappa (counter-clockwise from +X)"
    if name in _TITLES:
        return _TITLES[name]
    stem = next((name[: -len(u)] for u in UNIT_SUFFIXES if name.endswith(u)), name)
    words = stem.split("_")
    if any(not w.isalpha() or not w.islower() or len(w) < 3 or w in _GREEK for w in words):
        return stem  # a symbol
    text = " ".join(_WORDS.get(w, w) for w in words)
    return text[0].upper() + text[1:]


def _state_rules(schema: dict[str, Any], model: type[BaseModel]) -> None:
    """Put a model's rules between fields, which JSON Schema cannot say, into its schema:
    ``x-rules`` (the phrases a refusal's message contains) and a sentence in its
    description.  A model lists its own in ``field_rules``; those of its bases come too."""
    rules: list[str] = []
    for klass in reversed(model.__mro__):
        for rule in klass.__dict__.get("field_rules", ()):
            if rule not in rules:
                rules.append(rule)
    if rules:
        schema["x-rules"] = rules
        said = "Rules between fields (a request breaking one is refused with 422): "
        said += "; ".join(rules) + "."
        schema["description"] = f"{schema.get('description', '')}\n\n{said}".strip()


class Strict(BaseModel):
    """Base of every wire model: unknown fields and NaN/infinite numbers are refused.
    Each field's JSON Schema title is :func:`field_title` of its name (the page's label);
    the rules between fields a model checks are stated in its schema (``field_rules``)."""

    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        field_title_generator=field_title,
        json_schema_extra=_state_rules,
    )

    #: The rules between fields this model's validators check, each the phrase its
    #: refusal's message contains.
    field_rules: ClassVar[tuple[str, ...]] = ()


NonNegative = Annotated[float, Field(ge=0)]
#: An angle resolution: at most 1 degree (beyond that a linear error analysis means nothing).
ArcsecResolution = Annotated[float, Field(ge=0, le=3600)]
#: A length accuracy: at most 1 m.
LengthAccuracy = Annotated[float, Field(ge=0, le=1000)]
#: A lab length or coordinate: within 1 km.
Millimetres = Annotated[float, Field(ge=-1e6, le=1e6)]
Probability = Annotated[float, Field(gt=0, lt=1)]


#: The Instrument field that gives each kind of reading its resolution or accuracy: a
#: study reads the fields of the kinds its observations are (the catalogue lists them).
READING_FIELDS = {
    "azimuth": "azimuth_resolution_arcsec",
    "elevation": "elevation_resolution_arcsec",
    "length": "length_accuracy_mm",
    "encoder": "encoder_resolution_arcsec",
    "load": "load_accuracy_N",
    "lever": "lever_accuracy_mm",
    "deflection": "dial_gauge_resolution_mm",
}
#: Instrument fields every study with readings reads.
READING_RULES = ("distribution", "degrees_of_freedom")


class Instrument(Strict):
    """Theodolite resolutions and reference-length accuracy.

    Resolutions ``Delta`` are read by ``distribution``, which gives each its standard
    uncertainty and the error bound of the thesis's worst-case measure (``Delta`` for the
    thesis's rectangular reading).
    """

    field_rules: ClassVar[tuple[str, ...]] = (
        "give the accuracy of every reference length (R and r1) when length_accuracy_mm is "
        "given per length",
    )

    azimuth_resolution_arcsec: ArcsecResolution = Field(
        3.0,
        description="Horizontal-circle resolution of both theodolites, arc-seconds "
        "(the thesis's TM-20C: 3).",
    )
    elevation_resolution_arcsec: ArcsecResolution = Field(
        3.0, description="Vertical-circle resolution, arc-seconds."
    )
    length_accuracy_mm: LengthAccuracy | dict[Literal["R", "r1", "r2"], LengthAccuracy] = Field(
        0.1,
        description="Accuracy of the ruler's reference lengths, mm: one number for all, "
        "or one per length. Giving r2 its own accuracy makes DE a third, independent "
        "observation; otherwise r2 = R - r1.",
    )
    encoder_resolution_arcsec: ArcsecResolution = Field(
        21.6,
        description="Resolution of the robot's joint encoders, arc-seconds (PUMA 560: about "
        "0.006 deg = 21.6); applies to joint positions read from the robot.",
    )
    load_accuracy_N: Annotated[float, Field(ge=0, le=1e5)] = Field(
        0.5,
        description="Accuracy of a calibrated load, newtons (joint stiffness, link compliance).",
    )
    lever_accuracy_mm: LengthAccuracy = Field(
        0.5,
        description="Accuracy of a distance from the joint centre, mm: a load's lever arm, a "
        "dial gauge's place along the link.",
    )
    dial_gauge_resolution_mm: LengthAccuracy = Field(
        0.01,
        description="Resolution of the dial gauges that read a link's deflection, mm "
        "(link compliance; a common dial indicator: 0.01).",
    )
    degrees_of_freedom: dict[
        Literal["azimuth", "elevation", "length", "encoder", "load", "lever", "deflection"],
        Annotated[float, Field(ge=1, le=1e9)],
    ] = Field(
        default_factory=dict,
        description="Degrees of freedom nu of each kind of reading's standard uncertainty; a "
        "kind left out is type B (nu infinite). A type-A uncertainty from the mean of n "
        "repeated readings has nu = n - 1. The estimates then carry Welch-Satterthwaite's "
        "nu_eff and a Student-t coverage factor (GUM G.4).",
    )
    distribution: Literal["rectangular", "quantization", "normal"] = Field(
        "rectangular",
        description="How a resolution Delta is read, which sets the standard uncertainty "
        "u and the bound b the worst case sums: 'rectangular' (error within +/- Delta: "
        "u = Delta/sqrt(3), b = Delta, the thesis's worst case), 'quantization' (reading "
        "step Delta, error within +/- Delta/2: u = Delta/sqrt(12), b = Delta/2) or "
        "'normal' (Delta is the standard deviation: u = Delta; a normal error has no "
        "bound, so b = 3 Delta, exceeded with probability 0.27 %).",
    )

    @field_validator("length_accuracy_mm")
    @classmethod
    def _lengths_complete(cls, v: float | dict[str, float]) -> float | dict[str, float]:
        if isinstance(v, dict):
            missing = [k for k in ("R", "r1") if k not in v]
            if missing:
                raise ValueError(
                    "give the accuracy of every reference length (R and r1) when "
                    f"length_accuracy_mm is given per length; missing {missing}"
                )
        return v


class MonteCarloSpec(Strict):
    """Monte Carlo check with the real estimator (JCGM 101)."""

    samples: int = Field(10_000, ge=100, le=2_000_000, description="Number of draws.")
    seed: int = Field(
        0,
        ge=0,
        le=2**53 - 1,
        description="Seed of numpy's default_rng (at most 2^53 - 1, the largest integer every "
        "JSON reader holds exactly).",
    )


class Objective(Strict):
    """What the design minimises.

    Errors enter in objective units: mm for lengths, arc-seconds for angles.
    """

    measure: Literal["worst_case", "standard", "thesis_intermediate"] = Field(
        "worst_case",
        description="The worst-case bound propagated exactly from the primitive readings, the "
        "GUM standard uncertainty, or the worst case as the thesis's Appendix B sums it "
        "(intermediates' bounds added as independent; closed-form estimator only).",
    )
    form: Literal["sum_of_squares", "max"] = Field(
        "sum_of_squares",
        description="Weighted sum of squares (thesis eq. 5.2.9) or weighted maximum.",
    )
    weights: dict[str, Annotated[float, Field(ge=0, le=1e6)]] | None = Field(
        None,
        description="Weight per estimate (>= 0). An estimate left out keeps its study's "
        "default weight: 1 for what the study sets out to find (L, gamma1, gamma2; a link's "
        "lengths and offsets), 0 for by-products such as joint centres "
        "(GET /v1/studies lists each estimate's default_weight). The answer's "
        "objective_weights lists the estimates that enter the objective.",
    )


class SolverOptions(Strict):
    """How the design problem is solved."""

    starts: int = Field(8, ge=1, le=200, description="Starts of the seeded multistart.")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="Seed of the Sobol start design.")
    max_iter: int = Field(300, ge=1, le=10_000, description="Ipopt iterations per start.")
    time_limit_s: float = Field(60.0, gt=0, le=3600, description="Wall-clock budget, seconds.")
    agree: int = Field(
        3,
        ge=0,
        le=200,
        description="Stop once this many converged starts agree on the best objective "
        "(within 1e-6 relative) and they are at least 70 % of the converged starts (where "
        "starts scatter over several local optima the multistart goes on); 0 runs every "
        "start.",
    )
    method: Literal["auto", "ipopt", "sqp"] = Field(
        "auto",
        description="ipopt (interior point), sqp (SQP with BFGS and an active-set QP "
        "solver; design NLPs of at most 100 variables), or auto: Ipopt for larger NLPs, and "
        "for a small one the better of the two (lower best objective, else fewer iterations), "
        "measured once per study structure.",
    )
    hessian: Literal["auto", "exact", "limited-memory"] = Field(
        "auto",
        description="Ipopt's Hessian: exact (by AD), limited-memory (L-BFGS), or auto (the "
        "faster of the two at the same optimum, measured once per study structure). Only "
        "auto goes with method sqp, which uses BFGS.",
    )


#: A 3x3 matrix, its size in the schema.
Matrix3 = Annotated[
    list[
        Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=3, max_length=3)]
    ],
    Field(min_length=3, max_length=3),
]


class Baseline(Strict):
    """The theodolite baseline and offsets with their covariance, given directly."""

    L: float = Field(..., gt=0, le=1e6, description="Distance between the theodolites, mm.")
    gamma1: float = Field(0.0, ge=-180, le=180, description="Azimuth offset of A, degrees.")
    gamma2: float = Field(0.0, ge=-180, le=180, description="Azimuth offset of B, degrees.")
    covariance: Matrix3 = Field(
        ...,
        description="3x3 covariance of (L, gamma1, gamma2) in mm and degrees "
        "(mm^2, mm*deg, deg^2).",
    )
    worst_case: (
        Annotated[list[Annotated[float, Field(ge=0, le=1e6)]], Field(min_length=3, max_length=3)]
        | None
    ) = Field(
        None,
        description="Optional worst-case bounds of (L, gamma1, gamma2), mm and degrees; "
        "default sqrt(3) times the standard uncertainty.",
    )
