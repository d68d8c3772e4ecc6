"""Ipopt stopped at the request's deadline by the iteration callback, not by the solver's
build-time ``max_wall_time``."""

from __future__ import annotations

import casadi as ca
import numpy as np

from caldoe.optim import budget
from caldoe.optim.ipopt_deadline import deadline_option

_KEEP: dict[int, dict] = {}


def _rosenbrock_chain(n: int = 30, stop: bool = True) -> ca.Function:
    """An NLP that takes Ipopt dozens of iterations from (-1.2, 1, -1.2, ...)."""
    x = ca.MX.sym("x", n)
    p = ca.MX.sym("p")
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    g = ca.sum1(x**2) - p  # one row, inactive at the optimum (all ones) for p < n
    opts = {"print_time": False, "error_on_fail": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    if stop:
        opts |= deadline_option("chain")
    solver = ca.nlpsol("chain", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
    _KEEP[id(solver)] = opts  # the callback lives as long as its solver's options
    return solver


def _solve(solver: ca.Function, n: int = 30) -> tuple[str, int, np.ndarray]:
    x0 = np.tile([-1.2, 1.0], n // 2)
    r = solver(x0=x0, p=0.0, lbg=0.0, ubg=np.inf)
    stats = solver.stats()
    return str(stats["return_status"]), int(stats["iter_count"]), np.asarray(r["x"]).ravel()


def test_without_a_limit_the_callback_changes_nothing() -> None:
    status, iterations, x = _solve(_rosenbrock_chain())
    plain = _solve(_rosenbrock_chain(stop=False))
    assert status == plain[0] == "Solve_Succeeded" and iterations == plain[1] > 10
    assert np.array_equal(x, plain[2])


def test_a_solve_begun_past_the_deadline_stops_at_its_first_iteration() -> None:
    solver = _rosenbrock_chain()
    with budget.time_limit(0.0):
        status, iterations, _ = _solve(solver)
    assert status == "User_Requested_Stop" and iterations <= 1


def test_the_same_solver_reads_each_requests_own_deadline() -> None:
    """One solver, built once: stopped under one request's spent limit, then run to the end
    under a request with time to spare (max_wall_time could not tell the two apart)."""
    solver = _rosenbrock_chain()
    with budget.time_limit(0.0):
        assert _solve(solver)[0] == "User_Requested_Stop"
    with budget.time_limit(600.0):
        assert _solve(solver)[0] == "Solve_Succeeded"
