"""Ipopt stopped at the request's deadline, between two of its iterations.

Ipopt's own ``max_wall_time`` is fixed when CasADi builds the solver, and a solver built once
serves many solves (the starts and rounds of a design); a solve that begins late in the
request would still be given the whole of it.  :func:`deadline_option` gives a solver an
``iteration_callback`` that reads the deadline of the *current* request
(:mod:`caldoe.optim.budget`, a context variable, so it follows the calling thread) after
every iteration and asks Ipopt to stop once it has passed: Ipopt then returns
``User_Requested_Stop`` with its last iterate, within one iteration of the limit.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from caldoe.optim import budget


class DeadlineStop(ca.Callback):
    """CasADi's iteration callback: it answers 1 (stop) once :func:`budget.expired` holds.
    It reads none of the iterate (every input is empty, which ``nlpsol`` accepts for any
    NLP), so one kind serves every solver; each solver still gets its own, as a CasADi
    Function is used by one thread at a time."""

    def __init__(self, name: str) -> None:
        ca.Callback.__init__(self)
        self.construct(name, {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity(0, 0)

    def eval(self, arg: Any) -> list[int]:
        return [1 if budget.expired() else 0]


def deadline_option(name: str) -> dict[str, Any]:
    """The ``nlpsol`` options that stop a solve at the request's deadline.  CasADi holds
    the callback by a weak reference: whoever builds the solver keeps these options (and
    with them the callback) alive as long as the solver, or the solve fails with "Callback
    object has been deleted"."""
    return {"iteration_callback": DeadlineStop(f"{name}_deadline")}
