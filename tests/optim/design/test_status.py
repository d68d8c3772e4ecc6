from __future__ import annotations

import pytest

from caldoe.optim.design import IPOPT_STATUS_MAP, Status, from_ipopt

# Ipopt's ApplicationReturnStatus (IpReturnCodes_inc.h), as CasADi names them.
IPOPT_RETURN_STATUSES = [
    "Solve_Succeeded",
    "Solved_To_Acceptable_Level",
    "Infeasible_Problem_Detected",
    "Search_Direction_Becomes_Too_Small",
    "Diverging_Iterates",
    "User_Requested_Stop",
    "Feasible_Point_Found",
    "Maximum_Iterations_Exceeded",
    "Restoration_Failed",
    "Error_In_Step_Computation",
    "Maximum_CpuTime_Exceeded",
    "Maximum_WallTime_Exceeded",
    "Not_Enough_Degrees_Of_Freedom",
    "Invalid_Problem_Definition",
    "Invalid_Option",
    "Invalid_Number_Detected",
    "Unrecoverable_Exception",
    "NonIpopt_Exception_Thrown",
    "Insufficient_Memory",
    "Internal_Error",
]


@pytest.mark.parametrize("name", IPOPT_RETURN_STATUSES)
def test_every_ipopt_status_is_mapped(name: str) -> None:
    assert name in IPOPT_STATUS_MAP


def test_only_convergence_counts_as_solved() -> None:
    solved = {n for n in IPOPT_RETURN_STATUSES if from_ipopt(n).solved}
    assert solved == {"Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Point_Found"}
    assert from_ipopt("Something_New") is Status.ERROR
