"""Robot identification and calibration pose design (thesis chapter 6): requests, answers.

Tool positions are measured by the two theodolites; their covariance at each position
comes from the triangulation study with the baseline of a pre-calibration (given, nested,
or by default the thesis lab's).  Parameters are named as the chain names them (``d2``,
``a3``, ``alpha3``, ... per link), plus the placement ``X_c1, Y_c1, Z_c1, dtheta_x, dtheta_y,
dtheta_z`` and the tool ``X_t, Y_t, Z_t``.  For the thesis's PUMA 560 the answers also give
the thesis's names (its d1, d2, d3, a1, a2 are the chain's d2, d4, d6, a2, a3).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, model_validator

from caldoe.schemas.common import STUDY_DOC, Baseline, Instrument, Millimetres, Strict
from caldoe.schemas.joints import RunningErrorsSpec
from caldoe.schemas.network import NetworkInstrument, ObstacleBox
from caldoe.schemas.requests import PrecalibrationRequest
from caldoe.schemas.robots import Angle, JointValues, Preset, RobotSpec

Bounds = tuple[Millimetres, Millimetres]


class Placement(Strict):
    """The robot's world frame in R_f (thesis 6.1): position, mm, and small turns, deg."""

    X_c1: Millimetres = Field(800.0, description="mm, along AB.")
    Y_c1: Millimetres = Field(2500.0, description="mm, in front of AB.")
    Z_c1: Millimetres = Field(-300.0, description="mm, above A's horizontal plane.")
    dtheta_x: Angle = Field(0.0, description="Turn about X of R_f, degrees.")
    dtheta_y: Angle = Field(0.0, description="Turn about Y, degrees.")
    dtheta_z: Angle = Field(0.0, description="Turn about Z, degrees.")


class ToolPoint(Strict):
    """The measured point on the tool, along the tool frame's axes (thesis 6.4), mm."""

    X_t: Millimetres = Field(700.0, description="mm (Fig. 6.4: 700).")
    Y_t: Millimetres = Field(50.0, description="mm (Fig. 6.4: 50).")
    Z_t: Millimetres = Field(0.0, description="mm (inseparable from the last offset d).")


class Theodolites(Strict):
    """How tool positions are measured: resolutions, the baseline, and the sight limits."""

    field_rules: ClassVar[tuple[str, ...]] = (
        "give at most one of 'baseline' or 'precalibration'",
        "min_intersection_angle_deg must be below the maximum",
    )

    instrument: Instrument = Field(default_factory=Instrument)
    baseline: Baseline | None = Field(None, description="L, gamma1, gamma2 with covariance.")
    precalibration: PrecalibrationRequest | None = Field(
        None,
        description="A pre-calibration whose result is the baseline (default: the thesis "
        "lab's, with this instrument).",
    )
    min_focus_distance_mm: Millimetres = Field(1400.0, ge=0, description="Y_opt, mm.")
    min_intersection_angle_deg: float = Field(10.0, ge=0, lt=180)
    max_intersection_angle_deg: float = Field(170.0, gt=0, le=180)

    @model_validator(mode="after")
    def _one_baseline(self) -> Theodolites:
        if self.baseline is not None and self.precalibration is not None:
            raise ValueError("give at most one of 'baseline' or 'precalibration'")
        if self.min_intersection_angle_deg >= self.max_intersection_angle_deg:
            raise ValueError("min_intersection_angle_deg must be below the maximum")
        return self


class TrackerRegion(Strict):
    """A box the tracker's station may stand in, mm in R_f (equal bounds fix an axis)."""

    field_rules: ClassVar[tuple[str, ...]] = ("min must not be above max",)

    min: list[Millimetres] = Field(min_length=3, max_length=3, description="Lowest (x, y, z).")
    max: list[Millimetres] = Field(min_length=3, max_length=3, description="Highest (x, y, z).")

    @model_validator(mode="after")
    def _ordered(self) -> TrackerRegion:
        if any(a > b for a, b in zip(self.min, self.max, strict=True)):
            raise ValueError("min must not be above max")
        return self


class TrackerSpec(Strict):
    """One polar instrument at a known, levelled pose in R_f (the frame the tool points
    are in: the robot stands at its placement there)."""

    field_rules: ClassVar[tuple[str, ...]] = (
        "one station fixes a point only with its distance: give a laser_tracker or a "
        "total_station (two theodolites are the theodolites block)",
    )

    instrument: NetworkInstrument = Field(
        description="Its accuracy and reach (the network study's instrument: kind, "
        "transverse_mpe, distance, min/max range, elevation limits)."
    )
    X: Millimetres = Field(description="Station centre in R_f, mm.")
    Y: Millimetres = Field(description="Station centre in R_f, mm.")
    Z: Millimetres = Field(description="Station centre in R_f, mm.")
    kappa: float = Field(
        0.0,
        ge=-720,
        le=720,
        description="Where its horizontal circle's zero points: the angle from +X of R_f, "
        "counter-clockwise seen from above, degrees (not a clockwise azimuth).",
    )
    obstacles: list[ObstacleBox] = Field(
        default_factory=list, max_length=50, description="Boxes no line of sight may cross."
    )
    region: TrackerRegion | None = Field(
        None,
        description="Design the station too (pose design): where it may stand; the station "
        "and the poses are then designed by alternation, the criterion never falling.",
    )

    @model_validator(mode="after")
    def _measures_distance(self) -> TrackerSpec:
        if self.instrument.kind == "theodolite":
            raise ValueError(
                "one station fixes a point only with its distance: give a laser_tracker or a "
                "total_station (two theodolites are the theodolites block)"
            )
        return self


class _Calibration(Strict):
    robot: Preset | RobotSpec = Field(description="The nominal robot: a preset or links.")
    link_length_mm: float | None = Field(None, gt=0, le=1e6)
    placement: Placement = Field(default_factory=Placement)
    tool: ToolPoint = Field(default_factory=ToolPoint)
    parameters: list[Annotated[str, Field(min_length=1, max_length=64)]] | None = Field(
        None,
        min_length=1,
        max_length=200,
        description="Parameters to identify (default: every link length and offset, the "
        "placement's position and the tool point; for puma560_thesis the set of eq. 6.6).",
    )
    theodolites: Theodolites = Field(default_factory=Theodolites)
    tracker: TrackerSpec | None = Field(
        None,
        description="The tool point measured by one tracker (or total station) instead of "
        "the theodolites, in its frame: R_f is then the tracker's, the placement "
        "(X_c1 .. dtheta_z) is the robot base to tracker transform and the tool point the "
        "SMR's offset; in a pose design, poses it cannot see are no candidates.",
    )


class CandidateSpec(Strict):
    """The pool of candidate poses: given, or sampled (Sobol) inside joint limits."""

    joints: list[JointValues] | None = Field(
        None, max_length=20_000, description="Candidate poses, degrees (mm)."
    )
    count: int = Field(1000, ge=1, le=20_000, description="Poses to sample when not given.")
    joint_limits: list[tuple[Angle, Angle]] | None = Field(
        None, description="[low, high] per joint, degrees; default +/-180."
    )
    seed: int = Field(0, ge=0, le=2**31 - 1)


class TaskSpace(Strict):
    """The work envelope a calibration is for, as poses."""

    joints: list[JointValues] = Field(
        min_length=1, max_length=20_000, description="Poses of the envelope, degrees (mm)."
    )


class PoseDesignRequest(_Calibration):
    """Choose calibration poses that make the identified parameters most precise."""

    study: Literal["pose_design"] = Field("pose_design", description=STUDY_DOC)
    poses: int = Field(20, ge=1, le=200, description="How many poses to choose (N).")
    criterion: Literal["D", "A", "E"] = Field(
        "D",
        description="D: log det of the information; A: trace of the covariance; "
        "E: smallest eigenvalue of the information.",
    )
    weighting: Literal["instrument", "triangulation", "equal"] | None = Field(
        None,
        description="instrument: each pose's own point covariance (the tracker's at that "
        "range and incidence, or the theodolites' triangulation, also called triangulation; "
        "the default); equal: all alike (to compare).",
    )
    task_space: TaskSpace | None = Field(
        None,
        description="Judge the designs by the calibrated robot's predicted position "
        "uncertainty over these poses (its largest and RMS).",
    )
    candidates: CandidateSpec = Field(default_factory=CandidateSpec)
    refine: bool | None = Field(
        None,
        description="Refine the chosen joints with Ipopt (D and A). Default: yes for a "
        "sampled pool, no for given candidates (a measured pool: the answer keeps its poses "
        "and gives their indices).",
    )
    placement_bounds: dict[Literal["X_c1", "Y_c1", "Z_c1"], Bounds] | None = Field(
        None, description="Let the refinement move the robot within these bounds, mm."
    )
    tool_bounds: dict[Literal["X_t", "Y_t", "Z_t"], Bounds] | None = Field(
        None, description="Let the refinement size the tool within these bounds, mm."
    )
    compare_poses: list[JointValues] | None = Field(
        None, max_length=2_000, description="Your own poses, to compare with, degrees."
    )
    time_limit_s: float = Field(
        120.0,
        gt=0,
        le=3600,
        description="Stop the relaxation, exchange and refinement by then (a server may "
        "cap it); the answer's status says so.",
    )


_Bound = Annotated[float, Field(ge=-1e9, le=1e9)]


class IdentificationRequest(_Calibration):
    """Identify parameters from tool positions measured at known joint angles."""

    field_rules: ClassVar[tuple[str, ...]] = ("give one measured point per pose",)

    study: Literal["identification"] = Field("identification", description=STUDY_DOC)
    poses: list[JointValues] = Field(min_length=1, max_length=2_000)
    measured: list[tuple[Millimetres, Millimetres, Millimetres]] = Field(
        min_length=1, max_length=2_000, description="Measured tool points in R_f, mm."
    )
    correlated: bool = Field(
        True,
        description="Weight with the joint covariance of all points (the shared baseline "
        "error correlates them); false: each point's own covariance only.",
    )
    bounds: dict[str, tuple[_Bound, _Bound]] | None = Field(
        None,
        description="Tolerances: {name: [low, high]} (mm, degrees), each containing the "
        "nominal value; each Gauss-Newton step is then a QP (OSQP) and the answer names the "
        "parameters that end on a bound.",
    )
    running_errors: RunningErrorsSpec | None = Field(
        None,
        description="Correct the poses for the running errors first (eq. 6.1, as the "
        "joint_correction study does).",
    )
    prior_std: dict[str, Annotated[float, Field(gt=0, le=1e6)]] | None = Field(
        None,
        description="A prior N(nominal, sigma^2) per parameter (mm, degrees): regularizes "
        "the parameters the poses cannot separate.",
    )

    @model_validator(mode="after")
    def _paired(self) -> IdentificationRequest:
        if len(self.poses) != len(self.measured):
            raise ValueError("give one measured point per pose")
        return self


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ParameterOut(_Out):
    name: str
    thesis_name: str | None
    unit: str
    nominal: float
    value: float | None = Field(description="Identified value (identification only).")
    std: float = Field(description="Standard uncertainty (0 for an inseparable parameter).")


class CombinationOut(_Out):
    dependent: str
    base: list[str]
    coefficients: list[float]
    text: str


class IdentifiabilityOut(_Out):
    rank: int
    base: list[str]
    dependent: list[str]
    combinations: list[CombinationOut]
    condition_number: float | None = Field(description="None when rank deficient.")


class Observability(_Out):
    O1: float
    O2: float
    O3: float
    O4: float
    O5: float
    condition_number: float | None


class DesignValues(_Out):
    """The A-, D- and E-criteria of a design (named with what they measure: one-letter
    names clash with the local variables of generated clients, openapi-python-client's
    ``d`` among them)."""

    A_trace_cov: float | None = Field(
        validation_alias=AliasChoices("A_trace_cov", "A"),
        description="A-criterion: trace of the covariance (scaled parameters).",
    )
    D_log_det: float | None = Field(
        validation_alias=AliasChoices("D_log_det", "D"),
        description="D-criterion: log det of the information.",
    )
    E_min_eig: float = Field(
        validation_alias=AliasChoices("E_min_eig", "E"),
        description="E-criterion: smallest eigenvalue of the information.",
    )


class PoseOut(_Out):
    joints: list[float] = Field(description="Degrees (mm).")
    candidate: int | None = Field(
        None,
        description="The pose's index in candidates.joints (from 0), or in the sampled pool; "
        "null when the refinement moved it off the pool.",
    )
    point: list[float] = Field(description="Tool point in R_f, mm.")
    point_std: list[float] = Field(description="Its standard uncertainty per axis, mm.")


class TaskSpaceOut(_Out):
    poses: int
    max_mm: float = Field(description="Largest predicted position uncertainty, mm.")
    rms_mm: float = Field(description="Its RMS over the envelope's poses, mm.")


class Assessment(_Out):
    values: DesignValues
    observability: Observability
    parameters: list[ParameterOut]
    identifiability: IdentifiabilityOut
    task_space: TaskSpaceOut | None = Field(
        None,
        description="The calibrated robot's predicted position uncertainty over the "
        "request's task_space: sqrt(tr(J Sigma_theta J^T)) per pose.",
    )


class ValidationPoseOut(_Out):
    name: str = Field(description="P1 (the cube's centre) .. P5 (on its diagonals).")
    target: list[float] = Field(description="The ISO 9283 point, mm in R_f.")
    joints: list[float] = Field(description="The nearest visible candidate not chosen, deg.")
    point: list[float] = Field(description="Its tool point, mm.")
    distance_mm: float = Field(description="From the ISO point.")


class StationRoundOut(_Out):
    round: int
    step: str = Field(description="station (poses fixed) or poses (station fixed).")
    station: list[float] = Field(description="The station after the step, mm.")
    value: float = Field(description="The criterion after it (never falls).")


class StationDesignOut(_Out):
    initial: list[float]
    station: list[float]
    rounds: list[StationRoundOut]
    monotone: bool


class ValidationOut(_Out):
    cube_centre: list[float]
    cube_side_mm: float
    points: list[ValidationPoseOut]


class PoseDesignResponse(_Out):
    study: str
    robot: str
    criterion: str
    weighting: str
    instrument: str = Field(description="theodolites or tracker: what measures the tool.")
    poses: list[PoseOut]
    placement: dict[str, float]
    tool: dict[str, float]
    status: str = Field(
        description="optimal, time_limit (best so far), not_certified (the relaxation ended "
        "short of its optimum, solver.relaxation_status says how: its bound holds, the gap "
        "may not be closed) or no_bound (every relaxation solver failed, "
        "solver.relaxation_failures says why: the design comes from the greedy and the "
        "exchange alone)."
    )
    message: str
    relaxation_bound: float | None = Field(
        description="No N poses of the pool can do better: for D and A certified by the "
        "first-order method's optimality condition, for E the conic solver's optimum."
    )
    gap: float | None = Field(description="Bound minus the pool design's value (>= 0).")
    steps: dict[str, float] = Field(
        description="Criterion of the rounded relaxation, the greedy design, the better of "
        "their exchanges, and the Ipopt refinement."
    )
    solver: dict[str, str | int | float] = Field(
        description="relaxation (multiplicative+newton for D and A, barrier+columns for E, "
        "else the conic solver), "
        "relaxation_status, relaxation_iterations, relaxation_failures, refinement_status, "
        "refinement_iterations."
    )
    design: Assessment = Field(
        description="The chosen poses, judged with the joint covariance of their points."
    )
    comparison: Assessment | None = Field(description="The same for compare_poses.")
    candidates: dict[str, int]
    validation: ValidationOut = Field(
        description="ISO 9283's five test poses, disjoint from the calibration poses."
    )
    station_design: StationDesignOut | None = Field(
        None, description="With tracker.region: the station designed with the poses."
    )
    timings_s: dict[str, float]


class IdentificationResponse(_Out):
    study: str
    robot: str
    status: str = Field(description="identified, rank_deficient (base set) or not_converged.")
    parameters: list[ParameterOut]
    identifiability: IdentifiabilityOut
    observability: Observability
    residual_rms_mm: float
    chi2: float = Field(description="Weighted residual sum of squares (about 3N - rank).")
    degrees_of_freedom: int
    iterations: int
    active_bounds: list[str] = Field(
        default_factory=list, description="Parameters held at a bound (std 0: not estimated)."
    )
    invisible_points: int = Field(description="Measured points outside the sight limits.")
