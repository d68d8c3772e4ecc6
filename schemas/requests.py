"""Requests: one model per study, told apart by ``study``.

The same request serves ``analyze`` and ``optimize``; ``free``, ``bounds``, ``objective``
and ``solver`` matter only to ``optimize``.  Missing set-up values take the thesis lab's
defaults; default bounds are the thesis lab's (``GET /v1/studies`` lists them).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from caldoe.schemas.common import (
    STUDY_DOC,
    Baseline,
    Instrument,
    Millimetres,
    MonteCarloSpec,
    Objective,
    Probability,
    SolverOptions,
    Strict,
)
from caldoe.schemas.sweep import SweepSpec

Estimator = Literal["closed_form", "least_squares"]


def _check_bounds(
    v: dict[str, tuple[float, float]] | None,
) -> dict[str, tuple[float, float]] | None:
    for name, (lo, hi) in (v or {}).items():
        if lo > hi:
            raise ValueError(
                f"bounds of {name}: the low end must not exceed the high end, got [{lo}, {hi}]"
            )
    return v


class _Common(Strict):
    field_rules: ClassVar[tuple[str, ...]] = (
        "weights: each key must be one of the study's estimates",
        "the low end must not exceed the high end",
    )

    instrument: Instrument = Field(
        default_factory=Instrument, description="Instrument resolutions."
    )
    coverage: Probability = Field(
        0.95,
        description="Coverage probability of the expanded uncertainties and confidence regions.",
    )
    estimator: Estimator = Field(
        "closed_form",
        description="The thesis's closed form, or weighted least squares on the forward model.",
    )
    monte_carlo: MonteCarloSpec | None = Field(None, description="Run a Monte Carlo check.")
    objective: Objective = Field(default_factory=Objective, description="optimize only.")
    solver: SolverOptions = Field(default_factory=SolverOptions, description="optimize only.")
    sweep: SweepSpec | None = Field(
        None, description="sweep only: the variable(s) to vary and over which values."
    )

    #: The study's estimates: the names ``objective.weights`` may use.
    estimate_names: ClassVar[tuple[str, ...]] = ()

    @field_validator("bounds", check_fields=False)
    @classmethod
    def _bounds_ordered(
        cls, v: dict[str, tuple[float, float]] | None
    ) -> dict[str, tuple[float, float]] | None:
        return _check_bounds(v)

    @field_validator("objective")
    @classmethod
    def _weights_named(cls, v: Objective) -> Objective:
        return _check_weights(v, cls.estimate_names)


# --- precalibration -----------------------------------------------------------------------

PrecalibrationVar = Literal["L", "R", "r1", "X1", "Y1", "Y2"]


#: A length that must be positive (a distance of the set-up), mm.
PositiveMillimetres = Annotated[float, Field(gt=0, le=1e6)]


class PrecalibrationSetup(Strict):
    """Geometry of the pre-calibration (thesis Fig. 4.1.b), mm."""

    L: PositiveMillimetres | None = Field(
        None, description="Distance AB between the theodolites, mm (default 1610)."
    )
    R: PositiveMillimetres | None = Field(
        None, description="Distance CE between the outer ruler marks, mm (default 1850)."
    )
    r1: PositiveMillimetres | None = Field(
        None, description="Distance CD, mm; 0 < r1 < R (default 900)."
    )
    X1: Millimetres | None = Field(
        None,
        description="Foot of A on the ruler line, measured from C towards E, mm (default 100).",
    )
    Y1: PositiveMillimetres | None = Field(
        None, description="Distance of theodolite A from the ruler line, mm (default 1500)."
    )
    Y2: PositiveMillimetres | None = Field(
        None,
        description="Distance of theodolite B from the ruler line, "
        "mm; |Y1 - Y2| < L (default 1500).",
    )


class PrecalibrationLab(Strict):
    """The lab of the pre-calibration."""

    min_focus_distance_mm: Millimetres | None = Field(
        None, ge=0, description="Y_opt: Y1, Y2 >= Y_opt (default 1400)."
    )
    min_mark_spacing_mm: Millimetres | None = Field(
        None, ge=0, description="Smallest distance between ruler marks, mm (default 50)."
    )


class PrecalibrationRequest(_Common):
    """Pre-calibration: estimate L, gamma1, gamma2 from a ruler (thesis 4.2, 5.2)."""

    estimate_names: ClassVar[tuple[str, ...]] = ("L", "gamma1", "gamma2")

    study: Literal["precalibration"] = Field("precalibration", description=STUDY_DOC)
    setup: PrecalibrationSetup = Field(default_factory=PrecalibrationSetup)
    lab: PrecalibrationLab = Field(default_factory=PrecalibrationLab)
    free: list[PrecalibrationVar] | None = Field(
        None, description="Set-up variables to optimize (default all)."
    )
    bounds: dict[PrecalibrationVar, tuple[Millimetres, Millimetres]] | None = Field(
        None,
        description="[low, high] per set-up variable, mm (default the thesis lab: "
        "500 <= L, R <= 3000, Y_opt <= Y1, Y2 <= 4000).",
    )


# --- point ---------------------------------------------------------------------------------

PointVar = Literal["X", "Y", "Z"]


class PointSetup(Strict):
    """Target position in R_f, mm."""

    X: Millimetres | None = Field(None, description="Along AB, mm (default 800).")
    Y: Millimetres | None = Field(None, description="In front of AB, mm; Y > 0 (default 1500).")
    Z: Millimetres | None = Field(None, description="Above A's horizontal plane, mm (default 300).")


class PointLab(Strict):
    min_focus_distance_mm: Millimetres | None = Field(
        None, ge=0, description="Smallest distance from either theodolite (default 1400)."
    )
    min_intersection_angle_deg: float | None = Field(
        None, ge=0, lt=180, description="Smallest angle APB (default 10)."
    )


class Chained(_Common):
    """A study that triangulates points: its baseline comes from a pre-calibration."""

    field_rules: ClassVar[tuple[str, ...]] = ("give exactly one of 'baseline' or 'precalibration'",)

    baseline: Baseline | None = Field(
        None, description="L, gamma1, gamma2 and covariance, given directly."
    )
    precalibration: PrecalibrationRequest | None = Field(
        None, description="A whole pre-calibration request whose result feeds the baseline."
    )

    @model_validator(mode="after")
    def _one_source(self) -> Chained:
        if (self.baseline is None) == (self.precalibration is None):
            raise ValueError("give exactly one of 'baseline' or 'precalibration'")
        return self


class PointRequest(Chained):
    """Triangulation of a point from two azimuths and one elevation (A.2, B.3)."""

    estimate_names: ClassVar[tuple[str, ...]] = ("X", "Y", "Z")

    study: Literal["point"] = Field("point", description=STUDY_DOC)
    setup: PointSetup = Field(default_factory=PointSetup)
    lab: PointLab = Field(default_factory=PointLab)
    chi2_quantile: float | None = Field(None, gt=0, le=1000, description="Override of chi2_p(3).")
    kappa: float | None = Field(
        None, gt=0, description="Override of the polyhedron multiplier sqrt(3) p^(1/3)."
    )
    free: list[PointVar] | None = Field(None, description="Coordinates to optimize.")
    bounds: dict[PointVar, tuple[Millimetres, Millimetres]] | None = Field(
        None, description="[low, high] per coordinate, mm."
    )


def _check_weights(v: Objective, names: tuple[str, ...]) -> Objective:
    for key in v.weights or {}:
        if key not in names:
            raise ValueError(
                f"weights: each key must be one of the study's estimates {list(names)}, got {key!r}"
            )
    return v


# --- link compliance ------------------------------------------------------------------------

LinkComplianceVar = Literal[
    "L", "x_1", "x_2", "x_3", "x_4", "x_5", "x_6", "P_1", "P_2", "P_3", "P_4", "EI", "K",
]  # fmt: skip

_Load = Annotated[float, Field(gt=0, le=1e5)]


class LinkComplianceSetup(Strict):
    """Where the load hangs and the dial gauges stand (mm from the joint centre), the loads
    (N), and the link's and joint's true stiffness (not chosen)."""

    L: PositiveMillimetres | None = Field(None, description="Distance of the load, mm (800).")
    x_1: Millimetres | None = Field(None, description="Dial gauge 1, mm (150); x_i <= L.")
    x_2: Millimetres | None = Field(None, description="Dial gauge 2, mm (300).")
    x_3: Millimetres | None = Field(None, description="Dial gauge 3, mm (450).")
    x_4: Millimetres | None = Field(None, description="Dial gauge 4, mm (600).")
    x_5: Millimetres | None = Field(None, description="Dial gauge 5, mm (700).")
    x_6: Millimetres | None = Field(None, description="Dial gauge 6, mm (800).")
    P_1: _Load | None = Field(None, description="Load 1, N (50).")
    P_2: _Load | None = Field(None, description="Load 2, N (100).")
    P_3: _Load | None = Field(None, description="Load 3, N (75).")
    P_4: _Load | None = Field(None, description="Load 4, N (25).")
    EI: float | None = Field(
        None,
        gt=0,
        le=1e9,
        description="True flexural rigidity, N*m^2 (default 2.03e5: an aluminium tube of "
        "100/80 mm diameter).",
    )
    K: float | None = Field(
        None,
        gt=0,
        le=1e7,
        description="True stiffness of the joint the link turns about, N*m/deg (default "
        "448.6: PUMA joint 4, thesis 5.5.2).",
    )


class LinkComplianceLab(Strict):
    link_length_mm: Millimetres | None = Field(
        None, gt=0, description="Length of the link: L <= it (default 900)."
    )
    min_gauge_spacing_mm: Millimetres | None = Field(
        None, ge=0, description="Smallest distance between two dial gauges, mm (50)."
    )
    max_torque_Nm: float | None = Field(
        None, gt=0, le=1e6, description="The joint's maximum static torque, N*m (100)."
    )


class LinkComplianceRequest(_Common):
    """A link's flexural rigidity E I from dial-gauge deflections under known loads (4.6,
    eq. 4.6.1), with the joint's own turn under the load fitted beside it."""

    estimate_names: ClassVar[tuple[str, ...]] = ("EI", "K")

    study: Literal["link_compliance"] = Field("link_compliance", description=STUDY_DOC)
    gauges: int = Field(
        3, ge=2, le=6, description="Dial gauges used, x_1 .. x_n (two at least: two unknowns)."
    )
    loads: int = Field(2, ge=1, le=4, description="Loads used, P_1 .. P_m.")
    setup: LinkComplianceSetup = Field(default_factory=LinkComplianceSetup)
    lab: LinkComplianceLab = Field(default_factory=LinkComplianceLab)
    free: list[LinkComplianceVar] | None = Field(
        None, description="Set-up variables to optimize (default L and the used x_i, P_k)."
    )
    bounds: dict[LinkComplianceVar, tuple[float, float]] | None = Field(
        None, description="[low, high] per variable (mm, N)."
    )
