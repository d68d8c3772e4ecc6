"""The modern DYNAM (seed 003 III): C code of the dynamics functions, and their cost.

Seed 003's program DYNAM generated the equations of motion symbolically and counted their
multiplications and additions (for its 2-degree-of-freedom arm: 798 and 399 unsimplified,
203 and 104 simplified, 41 and 40 with trigonometric reduction; 1068 and 886 for the
numeric Hollerbach recursion, 252 and 214 for Newton-Euler).  Here CasADi builds the same
functions as expression graphs; :func:`operation_counts` counts what they evaluate, and
:func:`generate_c` writes them as C (CasADi's code generator).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from caldoe.optim.dynamics.rnea import Dynamics

_KINDS = {
    "multiplications": (ca.OP_MUL, ca.OP_SQ),
    "additions": (ca.OP_ADD, ca.OP_SUB, ca.OP_NEG),
    "divisions": (ca.OP_DIV, ca.OP_INV),
    "trigonometric": (ca.OP_SIN, ca.OP_COS, ca.OP_TAN),
}


def operation_counts(f: ca.Function) -> dict[str, int]:
    """Multiplications (squares included), additions (and subtractions, negations),
    divisions and trigonometric calls of an SX function, and its instructions in all."""
    counts = dict.fromkeys(_KINDS, 0)
    total = f.n_instructions()
    for k in range(total):
        op = f.instruction_id(k)
        for kind, ops in _KINDS.items():
            if op in ops:
                counts[kind] += 1
    counts["instructions"] = total
    return counts


def torque_function(
    dyn: Dynamics, *, numeric_parameters: bool = True, cse: bool = True
) -> ca.Function:
    """``tau(q, qd, qdd)``: with the link parameters as numbers (folded into the graph, as
    a generated program for one robot would be) or as inputs (``tau(q, qd, qdd, p)``, the
    form whose sensitivities to misalignments come by AD); ``cse`` removes common
    subexpressions."""
    n = dyn.robot.dof
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    if numeric_parameters:
        p = ca.SX(ca.DM(np.asarray(dyn.robot.nominal_parameters)))
        inputs = [q, qd, qdd]
    else:
        p = ca.SX.sym("p", 5 * n)
        inputs = [q, qd, qdd, p]
    tau = dyn.torque_expression(q, qd, qdd, p)
    if cse:
        tau = ca.cse(tau)
    return ca.Function("tau", inputs, [tau])


def generate_c(f: ca.Function, folder: Path | str) -> Path:
    """Write ``f`` as a C file (with its header) in ``folder``; returns the C file."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": True})
    gen.add(f)
    gen.generate(str(folder) + "/")
    return folder / f"{f.name()}.c"
