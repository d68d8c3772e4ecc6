"""What holds the designed layout where it is, in words, and what a tighter floor costs.

Ipopt's multipliers name the rows that bind at the optimum (:func:`active_constraints`):
for each station that moves, the strongest of its region's bounds and edges, its sight
lines' half-spaces, its range, elevation and acceptance rows; then the floors that bind
and the targets that set a worst-target objective.  A floor's cost (:func:`floor_costs`)
is not read from a multiplier but solved: the design is solved again from its optimum with
the floor tightened one step, and the answer is the difference in the objective.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput, TimeLimitReached
from caldoe.optim.network_design.plan import Floors
from caldoe.optim.network_design.solve import Design, Run, design

#: How far a floor's cost raises ``r_min``; the MDB and external limits go 10 % lower.
R_STEP = 0.05
#: A tighter floor's cost below this share of the objective is reported as none.
NEGLIGIBLE = 1e-4
#: A row binds when its multiplier is above this share of the largest one.
ACTIVE_SHARE = 1e-4

_SIGHT = {
    "min_range": "minimum range",
    "max_range": "maximum range",
    "elevation_min": "lowest elevation",
    "elevation_max": "highest elevation",
    "acceptance": "SMR's acceptance cone",
}


def _where(pos: np.ndarray) -> str:
    return f"(x, y, z) = ({pos[0]:.0f}, {pos[1]:.0f}, {pos[2]:.0f}) mm"


def active_constraints(result: Design, best: Run) -> list[str]:
    """Sentences naming what binds at the optimum, strongest first."""
    out = best.outcome
    if out is None or best.positions is None:
        return []
    plan, pm, problem = result.plan, result.placement, result.nlp
    names = [ds.station.name for ds in plan.stations]
    tnames = [t.name for t in plan.targets]
    lam_g, lam_x = np.abs(out.lam_g), np.abs(out.lam_x)
    scale = max(float(lam_g.max(initial=0.0)), float(lam_x.max(initial=0.0)), 1e-300)
    per_station: dict[int, tuple[float, str]] = {}

    def hold(k: int, weight: float, text: str) -> None:
        if weight > per_station.get(k, (0.0, ""))[0]:
            per_station[k] = (weight, text)

    for j, name in enumerate(pm.names):
        if lam_x[j] > ACTIVE_SHARE * scale:
            k, axis = pm.owner[j], "XYZ".index(name.split(".")[-1])
            side = (
                "upper" if abs(out.z[j] - pm.upper[j]) <= abs(out.z[j] - pm.lower[j]) else "lower"
            )
            v = best.positions[k, axis]
            hold(
                k,
                lam_x[j],
                f"its region's {side} bound holds {names[k]} at {'xyz'[axis]} = {v:.0f} mm",
            )
    floors: list[tuple[float, str]] = []
    worst: list[tuple[float, str]] = []
    for i, lab in enumerate(problem.labels(best.slots)):
        w = lam_g[i]
        if w <= ACTIVE_SHARE * scale:
            continue
        kind = lab[0]
        if kind == "los" and lab[1] < len(best.planes) and best.planes[lab[1]].target < 0:
            pl = best.planes[lab[1]]
            hold(
                pl.station,
                w,
                f"obstacle {plan.boxes[pl.box].name!r} itself holds {names[pl.station]} at "
                f"{_where(best.positions[pl.station])}",
            )
        elif kind == "los" and lab[1] < len(best.planes):
            pl = best.planes[lab[1]]
            hold(
                pl.station,
                w,
                f"the sight line from {names[pl.station]} to {tnames[pl.target]} past obstacle "
                f"{plan.boxes[pl.box].name!r} holds {names[pl.station]} at "
                f"{_where(best.positions[pl.station])}",
            )
        elif kind == "sight":
            _, rule, k, t = lab
            hold(
                k,
                w,
                f"the {_SIGHT[rule]} to {tnames[t]} holds {names[k]} at "
                f"{_where(best.positions[k])}",
            )
        elif kind == "intersection":
            _, a, b, t = lab
            text = f"the intersection angle of {names[a]} and {names[b]} at {tnames[t]}"
            hold(a, w, f"{text} holds {names[a]} at {_where(best.positions[a])}")
        elif kind == "polygon":
            _, k, e = lab
            hold(
                k, w, f"edge {e + 1} of its region holds {names[k]} at {_where(best.positions[k])}"
            )
        elif kind == "floor":
            _, floor, k, t, reading = lab
            floors.append(
                (w, f"the {_floor_text(floor)} of {names[k]} -> {tnames[t]} ({reading}) binds")
            )
        elif kind == "bar_floor":
            _, floor, j = lab
            floors.append(
                (w, f"the {_floor_text(floor)} of scale bar {plan.scale_bars[j].name} binds")
            )
        elif kind == "epigraph":
            worst.append((w, tnames[lab[1]]))
    sentences = [text for _, text in sorted(per_station.values(), key=lambda v: -v[0])]
    seen: set[str] = set()
    for _, text in sorted(floors, key=lambda v: -v[0]):
        if text not in seen and len(seen) < 5:
            sentences.append(text)
            seen.add(text)
    if worst:
        order = list(dict.fromkeys(name for _, name in sorted(worst, key=lambda v: -v[0])))
        head = f"{order[0]} sets the objective"
        if len(order) > 1:
            head += f", with {', '.join(order[1:6])} at the same value"
        sentences.append(head)
    return sentences


def _floor_text(name: str) -> str:
    return {
        "r_min": "redundancy floor",
        "mdb": "MDB limit",
        "external": "external-reliability limit",
    }[name]


def floor_costs(result: Design, best: Run, settings: dict[str, Any]) -> list[dict[str, Any]]:
    """Each floor tightened one step (``r_min`` + :data:`R_STEP`, an MDB or external limit
    10 % lower) and the design solved again from its optimum: what it costs in the
    objective (a floor that does not bind costs nothing)."""
    plan = result.plan
    fl = plan.floors
    steps: list[tuple[str, Floors, float, float, str]] = []
    if fl.r_min:
        to = min(fl.r_min + R_STEP, 0.95)
        steps.append(("r_min", dataclasses.replace(fl, r_min=to), fl.r_min, to, ""))
    if fl.mdb_angle is not None:
        to = fl.mdb_angle * 0.9
        steps.append(
            (
                "mdb_arcsec",
                dataclasses.replace(fl, mdb_angle=to),
                fl.mdb_angle / _ARC,
                to / _ARC,
                "arcsec",
            )
        )
    if fl.mdb_distance_mm is not None:
        to = fl.mdb_distance_mm * 0.9
        steps.append(
            ("mdb_mm", dataclasses.replace(fl, mdb_distance_mm=to), fl.mdb_distance_mm, to, "mm")
        )
    if fl.external_mm is not None:
        to = fl.external_mm * 0.9
        steps.append(
            ("external_mm", dataclasses.replace(fl, external_mm=to), fl.external_mm, to, "mm")
        )
    x = best.outcome.z[: result.placement.M.shape[1]] if best.outcome is not None else None
    # the same floors solved again from the optimum: the reference each tighter floor's
    # solve is measured against (a re-solve may go on from where the multistart stopped)
    reference = best.objective
    if budget.expired():  # the design took the whole limit: each cost is a solve more
        return []
    if steps:
        try:
            again = design(plan, settings, from_x=x)
        except TimeLimitReached:
            return []
        if again.best is not None and again.best.objective is not None:
            reference = min(reference, again.best.objective)  # type: ignore[type-var]
    out = []
    for name, floors, before, after, unit in steps:
        if budget.expired():
            break
        tighter = dataclasses.replace(plan, floors=floors)
        try:
            again = design(tighter, settings, from_x=x)
        except TimeLimitReached:  # the costs found so far are the answer's
            break
        except InvalidInput as exc:
            again, why = None, exc.rule
        else:
            why = again.runs[0].message if again.runs and again.best is None else ""
        row: dict[str, Any] = {"floor": name, "before": before, "after": after, "unit": unit}
        if again is not None and again.best is not None and again.best.objective is not None:
            cost = max(again.best.objective - reference, 0.0)  # type: ignore[operator]
            row |= {"objective": again.best.objective, "costs": cost, "feasible": True}
            head = f"{_verb(name)} {name} from {before:.3g} to {after:.3g}"
            row["text"] = (
                f"{head} costs {_amount(cost, plan.objective.kind)} on the objective"
                if cost > NEGLIGIBLE * reference  # type: ignore[operator]
                else f"{head} costs nothing measurable: the floor does not bind there"
            )
        else:
            row |= {"objective": None, "costs": None, "feasible": False}
            row["text"] = (
                f"{_verb(name)} {name} from {before:.3g} to {after:.3g} leaves no feasible "
                "layout near this one" + (f" ({why})" if why else "")
            )
        out.append(row)
    return out


_ARC = np.pi / 648000.0


def _verb(name: str) -> str:
    return "raising" if name == "r_min" else "lowering"


def _amount(cost: float, kind: str) -> str:
    if kind == "weighted_sum":
        return f"{cost:.3g} mm^2"
    return f"{cost * 1000:.1f} um"
