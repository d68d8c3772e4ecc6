"""Requests of the chapter-6 studies as core objects: the calibration model and the
theodolite pair that measures its tool points (plain data: degrees, mm, arc-seconds)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.analysis import upstream_analysis
from caldoe.optim.chain import InputSource, given
from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification import PLACEMENT, TOOL, CalibrationModel, TheodolitePair
from caldoe.optim.identification.measurement import PointInstrument
from caldoe.optim.identification.model import is_angle
from caldoe.optim.identification.tracker import TrackerStation
from caldoe.optim.instruments import Instrument
from caldoe.optim.networks.study import boxes_from
from caldoe.optim.networks.study import instrument_from as polar_from
from caldoe.optim.networks.visibility import sight_of
from caldoe.optim.robot import Robot
from caldoe.optim.studies.precalibration import PRECALIBRATION
from caldoe.optim.studies.robot_input import joint_units, robot_from

_DEG = math.pi / 180.0
_PLACEMENT_DEFAULT = {"X_c1": 800.0, "Y_c1": 2500.0, "Z_c1": -300.0}
_TOOL_DEFAULT = {"X_t": 700.0, "Y_t": 50.0, "Z_t": 0.0}
#: The thesis's names of the PUMA 560's lengths and offsets (Fig. 3.5, eq. 6.6).
PUMA_THESIS_NAMES = {"d2": "d1", "d4": "d2", "d6": "d3", "a2": "a1", "a3": "a2"}
#: Eq. 6.6's parameters (Z_t left out: it moves the tool point exactly as d3 does).
PUMA_SET = ("d2", "d4", "d6", "a2", "a3", "X_t", "Y_t", "X_c1", "Y_c1", "Z_c1")


def thesis_name(request: Mapping[str, Any], name: str) -> str | None:
    if request.get("robot") == "puma560_thesis":
        return PUMA_THESIS_NAMES.get(name, name if name in (*PLACEMENT, *TOOL) else None)
    return name if name in (*PLACEMENT, *TOOL) else None


def default_parameters(robot: Robot, request: Mapping[str, Any]) -> tuple[str, ...]:
    if request.get("robot") == "puma560_thesis":
        return PUMA_SET
    lengths = [n for n in robot.parameter_names() if n[0] in "ad"]
    return (*lengths, "X_c1", "Y_c1", "Z_c1", "X_t", "Y_t", "Z_t")


def model_from(request: Mapping[str, Any]) -> CalibrationModel:
    robot = robot_from(request.get("robot"), request.get("link_length_mm"))
    pl = {**_PLACEMENT_DEFAULT, **dict(request.get("placement") or {})}
    tool = {**_TOOL_DEFAULT, **dict(request.get("tool") or {})}
    placement = tuple(
        float(pl.get(k, 0.0)) * (_DEG if k.startswith("dtheta") else 1.0) for k in PLACEMENT
    )
    names = request.get("parameters") or default_parameters(robot, request)
    return CalibrationModel(
        robot,
        placement=placement,  # type: ignore[arg-type]
        tool_point=tuple(float(tool[k]) for k in TOOL),  # type: ignore[arg-type]
        identify=tuple(names),
    )


def unit_of(name: str) -> str:
    return "deg" if is_angle(name) else "mm"


def to_api(name: str, value: float) -> float:
    """A parameter value (or its uncertainty) from internal units to degrees or mm."""
    return value / _DEG if is_angle(name) else value


def from_api(name: str, value: float) -> float:
    """A parameter value (or its uncertainty) from degrees or mm to internal units."""
    return value * _DEG if is_angle(name) else value


#: The finest theodolite resolution a calibration study accepts, arc-seconds: each point is
#: weighted by its covariance, which a zero (or a denormal) resolution makes singular.
MIN_WEIGHTING_ARCSEC = 1e-3


def instrument_from(spec: Mapping[str, Any] | None, field: str = "") -> Instrument:
    """The theodolites' instrument; with ``field`` (where the spec sits in the request),
    the angle resolutions must be fine enough to weight points by, and are refused there
    when they are not."""
    s = dict(spec or {})
    if field:
        for name in ("azimuth_resolution_arcsec", "elevation_resolution_arcsec"):
            v = float(s.get(name, 3.0))
            if not v >= MIN_WEIGHTING_ARCSEC:
                raise InvalidInput(
                    f"{field}.{name}",
                    f"must be at least {MIN_WEIGHTING_ARCSEC} arc-seconds: each measured "
                    "point is weighted by the inverse of its covariance",
                )
    return Instrument(
        azimuth_arcsec=float(s.get("azimuth_resolution_arcsec", 3.0)),
        elevation_arcsec=float(s.get("elevation_resolution_arcsec", 3.0)),
        length_mm=s.get("length_accuracy_mm", 0.1),
        distribution=s.get("distribution", "rectangular"),
    )


def baseline_from(spec: Mapping[str, Any], instrument: Instrument) -> InputSource:
    """The baseline given directly, from a nested pre-calibration, or the thesis lab's."""
    if spec.get("baseline") is not None:
        b = spec["baseline"]
        return given(
            ["L", "gamma1", "gamma2"],
            ["mm", "deg", "deg"],
            [b["L"], b.get("gamma1", 0.0), b.get("gamma2", 0.0)],
            b["covariance"],
            b.get("worst_case"),
            field="theodolites.baseline",
        )
    pre = dict(spec.get("precalibration") or {})
    inst = instrument_from(pre["instrument"]) if pre.get("instrument") else instrument
    return upstream_analysis(
        PRECALIBRATION,
        "theodolites.precalibration",
        setup={k: v for k, v in dict(pre.get("setup") or {}).items() if v is not None},
        instrument=inst,
        estimator=pre.get("estimator", "closed_form"),
        lab={k: v for k, v in dict(pre.get("lab") or {}).items() if v is not None},
    ).source


def pair_from(request: Mapping[str, Any]) -> TheodolitePair:
    spec = dict(request.get("theodolites") or {})
    instrument = instrument_from(spec.get("instrument"), "theodolites.instrument")
    return TheodolitePair(
        instrument,
        baseline_from(spec, instrument),
        float(spec.get("min_focus_distance_mm", 1400.0)),
        float(spec.get("min_intersection_angle_deg", 10.0)),
        float(spec.get("max_intersection_angle_deg", 170.0)),
    )


def joint_rows(robot: Robot, rows: Any, field: str) -> np.ndarray:
    """Poses in API units as internal joint values (N, dof)."""
    try:
        q = np.asarray(rows, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"each pose needs {robot.dof} joint values") from exc
    if q.ndim != 2 or q.shape[1] != robot.dof:
        raise InvalidInput(field, f"each pose needs {robot.dof} joint values")
    return q * joint_units(robot)


def tracker_from(request: Mapping[str, Any]) -> TrackerStation:
    """The request's ``tracker``: a polar instrument (the network study's instrument spec)
    standing levelled at ``X, Y, Z`` (mm), ``kappa`` (degrees) in the frame the tool points
    are in (R_f, where the robot stands at its placement), with the lab's ``obstacles``."""

    spec = dict(request["tracker"])
    inst = dict(spec.get("instrument") or {})
    pose = (
        float(spec.get("X", 0.0)),
        float(spec.get("Y", 0.0)),
        float(spec.get("Z", 0.0)),
        0.0,
        0.0,
        math.radians(float(spec.get("kappa", 0.0))),
    )
    polar = polar_from(inst, "tracker.instrument")
    if "d" not in polar.observes:
        raise InvalidInput(
            "tracker.instrument.kind",
            "one station fixes a point only with its distance: a laser_tracker or a "
            "total_station (two theodolites are the theodolites block)",
        )
    return TrackerStation(polar, pose, sight_of(inst), boxes_from(spec))


def measurement_from(request: Mapping[str, Any]) -> PointInstrument:
    """What measures the tool point: the request's ``tracker``, else its theodolites."""
    if request.get("tracker"):
        return tracker_from(request)
    return pair_from(request)
