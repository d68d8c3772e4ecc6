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


def evaluate(
    fn: ca.Function, *args: FloatArray, out: list[FloatArray] | None = None
) -> list[FloatArray]:
    """Evaluate ``fn`` (dense outputs) on flat float64 arguments; returns flat outputs
    (written into ``out``, contiguous float64 arrays of the outputs' sizes, when given)."""
    buf, trigger = fn.buffer()
    keep = []
    for i, a in enumerate(args):
        arr = np.ascontiguousarray(a, dtype=float).reshape(-1)
        if arr.size != fn.nnz_in(i):
            raise ValueError(
                f"argument {i} of {fn.name()} has {arr.size} values, expected {fn.nnz_in(i)}"
            )
        keep.append(arr)
        if arr.size:  # an empty input stays a null pointer: an empty array's address is
            # arbitrary, and CasADi refused one that fell inside its work memory
            buf.set_arg(i, memoryview(arr))
    outs = [np.empty(fn.nnz_out(i)) for i in range(fn.n_out())] if out is None else out
    for i, o in enumerate(outs):
        if o.size != fn.numel_out(i):
            raise ValueError(f"output {i} of {fn.name()} is sparse; densify it")
        if o.size:
            buf.set_res(i, memoryview(o))
    trigger()
    return outs


@lru_cache(maxsize=64)
def mapped(fn: ca.Function, n: int) -> ca.Function:
    """``fn.map(n)``, cached (building a map costs about a millisecond)."""
    return fn.map(n, "serial")


#: Rows evaluated per call of a mapped function.  A serial map's build grows with its
#: width (0.2 s at 6,000 rows of the link-parameter model, 1 s at 20,000 of a 24-link
#: chain) and every batch size needed its own: larger batches go through in blocks of this
#: width, and smaller ones of over 16 rows in one block of the next power of two, the last
#: block padded, so a few maps serve every size (a least-squares batch shrinks as its rows
#: converge: 142 sizes).
ROW_BLOCK = 512


def evaluate_rows(fn: ca.Function, *args: FloatArray) -> list[FloatArray]:
    """Evaluate ``fn`` on every row of the ``(N, .)`` arguments at once.

    Returns one array per output, shaped ``(N, n_out)`` for column outputs and
    ``(N, cols, rows)`` (each sample's matrix transposed) for matrix outputs.
    """
    n = args[0].shape[0]
    width = n if n <= 16 else min(1 << (n - 1).bit_length(), ROW_BLOCK)
    outs = evaluate(mapped(fn, n), *args) if width == n else _in_blocks(fn, n, args, width)
    shaped = []
    for i, o in enumerate(outs):
        rows, cols = fn.size_out(i)
        shaped.append(o.reshape(n, rows) if cols == 1 else o.reshape(n, cols, rows))
    return shaped


def _in_blocks(
    fn: ca.Function, n: int, args: tuple[FloatArray, ...], width: int
) -> list[FloatArray]:
    """:func:`evaluate_rows`'s flat outputs, ``width`` rows per call."""
    block = mapped(fn, width)
    flat = [np.ascontiguousarray(a, dtype=float).reshape(n, -1) for a in args]
    outs = [np.empty((n, fn.nnz_out(i))) for i in range(fn.n_out())]
    for start in range(0, n, width):
        stop = min(start + width, n)
        part = [a[start:stop] for a in flat]
        if stop - start == width:  # straight into the outputs' rows
            evaluate(block, *part, out=[o[start:stop].reshape(-1) for o in outs])
            continue
        pad = width - (stop - start)  # the last block: padded with its own last row
        part = [np.concatenate([p, np.repeat(p[-1:], pad, axis=0)]) for p in part]
        for o, r in zip(outs, evaluate(block, *part), strict=True):
            o[start:stop] = r.reshape(width, -1)[: stop - start]
    return [o.reshape(-1) for o in outs]
