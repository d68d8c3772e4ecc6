"""Robots and the ``positioning_accuracy`` study (seed 002): request and response.

A robot is a preset name, or a list of links, each in a convention it must name: ``dh``
(standard Denavit-Hartenberg), ``craig`` (Craig's modified DH) or ``skew`` (seed 003's
link: standard DH with a skew ``gamma`` about y); degrees and mm.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import (
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
)

from caldoe.schemas.common import STUDY_DOC, MonteCarloSpec, Probability, Strict

Preset = Literal["planar_2r", "spatial_3r", "kermack_3dof", "puma560_thesis"]
Angle = Annotated[float, Field(ge=-3600, le=3600)]
Length = Annotated[float, Field(ge=-1e6, le=1e6)]


class LinkSpec(Strict):
    """One link in the convention it names (required: the word "modified" means Craig's
    convention to most readers and seed 003's skew link to others, so it is not accepted).

    * ``dh``: ``A = Rot(z, theta) Trans(z, d) Trans(x, a) Rot(x, alpha)`` (seed 003 II.A);
    * ``craig``: ``A = Rot(x, alpha) Trans(x, a) Rot(z, theta) Trans(z, d)`` (Craig,
      *Introduction to Robotics*, eq. 3.6): a row of Craig's table, ``alpha_{i-1}``,
      ``a_{i-1}``, ``theta_i``, ``d_i``;
    * ``skew``: ``D = A Rot(y, gamma)`` (seed 003 II.C), the standard link with a skew.

    A skew misalignment (``gamma<i>`` in a study's misalignments) is ``Rot(y, gamma)`` after
    the link's transform in every convention.
    """

    field_rules: ClassVar[tuple[str, ...]] = ("only a 'skew' link has a nominal skew",)

    type: Literal["revolute", "prismatic"] = Field("revolute", description="Joint type.")
    convention: Literal["dh", "craig", "skew"] = Field(
        description="Required. 'dh': standard DH, Rot(z, theta) Trans(z, d) Trans(x, a) "
        "Rot(x, alpha); 'craig': Craig's modified DH, Rot(x, alpha) Trans(x, a) "
        "Rot(z, theta) Trans(z, d); 'skew': seed 003's link, standard DH then Rot(y, gamma)."
    )
    theta: Angle = Field(0.0, description="Joint angle offset, degrees.")
    # ``d_mm`` and ``a_mm`` on the wire (``d`` and ``a`` are accepted too): one-letter
    # names clash with generated clients' locals (openapi-python-client's ``d``)
    d: Length = Field(
        0.0,
        validation_alias=AliasChoices("d_mm", "d"),
        description="DH offset d along z, mm ('d' is accepted too).",
    )
    a: Length = Field(
        0.0,
        validation_alias=AliasChoices("a_mm", "a"),
        description="DH length a along x, mm ('a' is accepted too).",
    )
    alpha: Angle = Field(0.0, description="Twist about x, degrees.")
    gamma: Angle = Field(0.0, description="Skew about y, degrees ('skew' links only).")

    @field_validator("convention", mode="before")
    @classmethod
    def _not_modified(cls, v: object) -> object:
        if v == "modified":
            raise ValueError(
                "'modified' is ambiguous: write 'craig' for Craig's modified DH or 'skew' "
                "for seed 003's skew link (standard DH then Rot(y, gamma))"
            )
        return v

    @field_validator("gamma")
    @classmethod
    def _skew_only_on_skew_links(cls, v: float, info: ValidationInfo) -> float:
        convention = info.data.get("convention")
        if v != 0.0 and convention is not None and convention != "skew":
            raise ValueError(
                f"only a 'skew' link has a nominal skew; a '{convention}' link has none "
                "(give it as a misalignment, or write the link as 'skew')"
            )
        return v


#: A 4x4 transform, its size in the schema.
Matrix4 = Annotated[
    list[
        Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=4, max_length=4)]
    ],
    Field(min_length=4, max_length=4),
]


class RobotSpec(Strict):
    """A serial robot given link by link."""

    links: list[LinkSpec] = Field(min_length=1, max_length=24)
    base: Matrix4 | None = Field(None, description="4x4 world-to-base transform (mm).")
    tool: Matrix4 | None = Field(None, description="4x4 last-link-to-tool transform (mm).")

    @field_validator("base", "tool")
    @classmethod
    def _four_by_four(cls, v: Matrix4 | None) -> Matrix4 | None:
        if v is not None and (len(v) != 4 or any(len(r) != 4 for r in v)):
            raise ValueError("must be a 4x4 matrix")
        return v


JointValues = list[Annotated[float, Field(ge=-1e6, le=1e6)]]


class RobotAtPose(Strict):
    """A robot and a pose: the part every robot study's request shares."""

    robot: Preset | RobotSpec = Field(description="A preset name or a robot's links.")
    link_length_mm: float | None = Field(
        None, gt=0, le=1e6, description="Link length of planar_2r and spatial_3r (default 1000)."
    )
    joints: JointValues = Field(description="The pose: degrees (mm for prismatic joints).")


class PositioningAccuracyRequest(RobotAtPose):
    """The hand's error ellipsoids at a pose, from the joints' standard deviations."""

    study: Literal["positioning_accuracy"] = Field("positioning_accuracy", description=STUDY_DOC)
    joint_std: list[Annotated[float, Field(ge=0, le=3600)]] = Field(
        description="Standard deviation of each joint, degrees (mm for prismatic joints)."
    )
    probability: Probability = Field(0.95, description="Probability p of the regions.")
    chi2_quantile: float | None = Field(
        None,
        gt=0,
        le=1000,
        description="Override of chi2_p(n) (seed 002 rounds: 2.26 for n = 2, 3.5 for n = 3).",
    )
    kappa: float | None = Field(
        None,
        gt=0,
        le=10,
        description="Override of the polygon multiplier sqrt(3) p^(1/n) (seed 002: 1.43, 1.525).",
    )
    monte_carlo: MonteCarloSpec | None = Field(
        None, description="Check with the real forward kinematics."
    )


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RegionOut(_Out):
    radii: list[float] = Field(description="Principal radii, mm, largest first.")
    axes: list[list[float]] = Field(description="Unit vector of each radius, world frame.")
    probability: float
    quantile: float | None = Field(description="chi2_p(n) used (analytic method).")
    kappa: float | None = Field(description="Multiplier used (polygon/polyhedron method).")
    method: str


class HandCovariance(_Out):
    names: list[str] = Field(description="World axes of the space the hand moves in.")
    matrix: list[list[float]] = Field(description="mm^2.")


class AccuracyMonteCarloOut(_Out):
    samples: int
    seed: int
    mean_offset: list[float] = Field(description="Mean hand deviation, mm (non-linearity).")
    covariance: list[list[float]]
    std_ratio: list[float] = Field(description="Monte Carlo over first order, per axis.")
    coverage: float = Field(description="Fraction of draws inside the ellipsoid.")


class PositioningAccuracyResponse(_Out):
    study: str
    robot: str
    joints: list[float]
    position: list[float] = Field(description="Nominal hand position, mm.")
    covariance: HandCovariance
    ellipsoid: RegionOut = Field(
        description="Ellipse/ellipsoid of probability concentration (seed 002, 2.1/3.1)."
    )
    zonotope_ellipsoid: RegionOut = Field(description="Polygon/polyhedron method (2.2/3.2).")
    monte_carlo: AccuracyMonteCarloOut | None = None


class WorkspaceSearch(Strict):
    """Search the joint space for the largest position error."""

    joint_limits: list[tuple[Angle, Angle]] | None = Field(
        None,
        description="[low, high] per joint, degrees (mm for prismatic joints); default +/-180.",
    )
    starts: int = Field(16, ge=1, le=200, description="Ipopt multistart starts.")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="Seed of the Sobol starts.")


class PathSpec(Strict):
    """A Cartesian straight line from the request's pose to another (seed 003 Fig. III.5)."""

    end_joints: JointValues = Field(
        description="The pose at the end of the line: degrees (mm for prismatic joints)."
    )
    samples: int = Field(
        21, ge=2, le=10_001, description="Samples at equal steps of the time t (0 to 1)."
    )


class MisalignmentRequest(RobotAtPose):
    """The error matrix of small link misalignments at a pose (seed 003 IV.A)."""

    study: Literal["misalignment"] = Field("misalignment", description=STUDY_DOC)
    misalignments: dict[str, Annotated[float, Field(ge=-1e3, le=1e3)]] = Field(
        description="Parameter name and error, e.g. {'theta2': 0.01, 'a2': 0.1}: degrees "
        "for theta, alpha, gamma; mm for d, a."
    )
    path: PathSpec | None = Field(
        None,
        description="Also follow a straight line with the shifted-cosine time history "
        "s = (1 - cos(pi t)) / 2 (seed 003 Fig. III.6).",
    )
    workspace_maximum: WorkspaceSearch | None = Field(
        None, description="Also find the largest position error and where."
    )


class Share(_Out):
    parameter: str
    position_error: float = Field(description="This misalignment's position error alone, mm.")


class WorkspaceMaximumOut(_Out):
    position_error_norm: float = Field(description="Largest |position error|, mm.")
    joints: list[float] = Field(description="Where it occurs, degrees (mm).")
    starts: int
    converged: int
    status: str


class PathSample(_Out):
    time: float = Field(description="Non-dimensional time t, 0 to 1.")
    s: float = Field(description="Fraction of the line covered, (1 - cos(pi t)) / 2.")
    status: str = Field(description="The inverse kinematics' status at this sample.")
    joints: list[float] | None = Field(description="Commanded joints, degrees (mm).")
    position_error_norm: float | None = Field(description="|E p| here, mm.")
    rotation_error_deg: float | None = Field(description="|w| here, degrees.")
    xi_deg: float | None = Field(description="Seed 003's xi here, degrees (see the pose's).")


class PathMaximum(_Out):
    time: float
    s: float
    joints: list[float]
    position_error_norm: float = Field(description="The largest |E p| along the path, mm.")


class PathOut(_Out):
    configuration: dict[str, int] | None = Field(
        description="The start pose's arm, elbow and wrist flags (+1 right/up/theta5 >= 0), "
        "kept along the line; None for robots without a closed-form family."
    )
    end_in_other_configuration: bool = Field(
        description="The end joints are in another configuration: the line ends at their "
        "tool pose, reached in the start's configuration."
    )
    samples: list[PathSample]
    maximum: PathMaximum | None = Field(description="None when no sample was solved.")
    shares: list[Share] = Field(description="Each misalignment's largest part on the path.")
    unsolved: int = Field(description="Samples the inverse kinematics could not solve.")


class MisalignmentResponse(_Out):
    study: str
    robot: str
    joints: list[float]
    error_matrix: list[list[float]] = Field(description="E = sum dT/dp dp, 4x4 (mm).")
    position_error: list[float] = Field(description="Tool position error, mm.")
    position_error_norm: float
    rotation_error_deg: float = Field(
        description="The tool's rotation angle |w| (R^T dR = [w]x), degrees."
    )
    xi_deg: float | None = Field(
        description="Seed 003's orientation error xi (Fig. IV.3), degrees: the signed angle "
        "by which the tool's x axis leaves the plane through the base z axis and its ideal "
        "direction (E_21 at theta_1 = 0); null where that axis lies along the base z axis."
    )
    shares: list[Share] = Field(description="Each misalignment's part, largest first.")
    path: PathOut | None = None
    workspace_maximum: WorkspaceMaximumOut | None = None
