"""Zero-copy evaluation of CasADi functions on numpy arrays.

``Function.__call__`` returns ``DM`` objects whose conversion to numpy dominates batched
work (seconds for 10^5 samples); ``Function.buffer`` writes straight into numpy memory.
CasADi stores matrices column-major, so a C-ordered numpy array of shape ``(N, n)`` is the
``n x N`` matrix a mapped function takes, and its ``n_out x N`` result is ``(N, n_out)``.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from caldoe.optim.arrays import FloatArray


def evaluate(fn: ca.Function, *args: FloatArray) -> list[FloatArray]:
    """Evaluate ``fn`` (dense outputs) on flat float64 arguments; returns flat outputs."""
    buf, trigger = fn.buffer()
    keep = []
    for i, a in enumerate(args):
        arr = np.ascontiguousarray(a, dtype=float).reshape(-1)
        if arr.size != fn.nnz_in(i):
            raise ValueError(
                f"argument {i} of {fn.name()} has {arr.size} values, expected {fn.nnz_in(i)}"
            )
        keep.append(arr)
        buf.set_arg(i, memoryview(arr))
    outs = [np.empty(fn.nnz_out(i)) for i in range(fn.n_out())]
    for i, o in enumerate(outs):
        if o.size != fn.numel_out(i):
            raise ValueError(f"output {i} of {fn.name()} is sparse; densify it")
        buf.set_res(i, memoryview(o))
    trigger()
    return outs


@lru_cache(maxsize=64)
def mapped(fn: ca.Function, n: int) -> ca.Function:
    """``fn.map(n)``, cached (building a map costs about a millisecond)."""
    return fn.map(n, "serial")


def evaluate_rows(fn: ca.Function, *args: FloatArray) -> list[FloatArray]:
    """Evaluate ``fn`` on every row of the ``(N, .)`` arguments at once.

    Returns one array per output, shaped ``(N, n_out)`` for column outputs and
    ``(N, cols, rows)`` (each sample's matrix transposed) for matrix outputs.
    """
    n = args[0].shape[0]
    outs = evaluate(mapped(fn, n), *args)
    shaped = []
    for i, o in enumerate(outs):
        rows, cols = fn.size_out(i)
        shaped.append(o.reshape(n, rows) if cols == 1 else o.reshape(n, cols, rows))
    return shaped
