"""One status vocabulary for every design answer, and Ipopt's return statuses mapped onto it.

The map is total: a test checks that every status Ipopt can return has an entry (after
cvxpy's ``nlp_solvers/ipopt_nlpif.py::STATUS_MAP``).
"""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Outcome of a design problem or of one start."""

    OPTIMAL = "optimal"
    ACCEPTABLE = "acceptable"  # converged to Ipopt's looser "acceptable" tolerances
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"
    TIME_LIMIT = "time_limit"
    DIVERGED = "diverged"
    ERROR = "error"

    @property
    def solved(self) -> bool:
        return self in (Status.OPTIMAL, Status.ACCEPTABLE)


#: Ipopt's ApplicationReturnStatus names (as CasADi reports them) -> Status.
IPOPT_STATUS_MAP: dict[str, Status] = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Feasible_Point_Found": Status.ACCEPTABLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Restoration_Failed": Status.INFEASIBLE,
    "Not_Enough_Degrees_Of_Freedom": Status.INFEASIBLE,
    "Search_Direction_Becomes_Too_Small": Status.NOT_CONVERGED,
    "Maximum_Iterations_Exceeded": Status.NOT_CONVERGED,
    "User_Requested_Stop": Status.NOT_CONVERGED,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "Diverging_Iterates": Status.DIVERGED,
    "Error_In_Step_Computation": Status.ERROR,
    "Invalid_Problem_Definition": Status.ERROR,
    "Invalid_Option": Status.ERROR,
    "Invalid_Number_Detected": Status.ERROR,
    "Unrecoverable_Exception": Status.ERROR,
    "NonIpopt_Exception_Thrown": Status.ERROR,
    "Insufficient_Memory": Status.ERROR,
    "Internal_Error": Status.ERROR,
}


def from_ipopt(return_status: str) -> Status:
    """Map an Ipopt return status; anything unknown is an error, never a silent success."""
    return IPOPT_STATUS_MAP.get(return_status, Status.ERROR)


#: What an Ipopt return status means, in a user's words (an answer's messages never quote
#: the solver's enum names).
IPOPT_WORDS: dict[str, str] = {
    "Infeasible_Problem_Detected": "the solver found no point meeting every constraint "
    "from this start",
    "Restoration_Failed": "the solver lost feasibility and could not regain it from this start",
    "Not_Enough_Degrees_Of_Freedom": "more equations than free variables",
    "Search_Direction_Becomes_Too_Small": "the solver's steps became too small to progress",
    "Maximum_Iterations_Exceeded": "the solver reached its iteration limit",
    "Maximum_CpuTime_Exceeded": "the time limit stopped the solver",
    "Maximum_WallTime_Exceeded": "the time limit stopped the solver",
    "Diverging_Iterates": "the solver's iterates diverged",
    "Invalid_Number_Detected": "the model gave a non-finite number at this start",
}


def solver_words(return_status: str) -> str:
    """An Ipopt return status as words (an unknown name: lower case, underscores as spaces)."""
    return IPOPT_WORDS.get(return_status, return_status.replace("_", " ").lower())
