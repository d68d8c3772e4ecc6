"""The joint covariance of a network's unknowns, as much of it as a user asks for.

The adjustment's normal equations are solved by blocks (:mod:`.normals`): each target of
a block ``b`` has its 3 x 3 ``D_b`` and coupling ``K_b`` (``x_b = D_b^-1 (...) - K_b y``),
the small unknowns ``y`` (stations, orientations, scale-bar targets, the instruments'
own parameters) the Schur complement ``S``.  Every unknown is then a row ``g`` over the
small unknowns (``-K_b``'s row for a block target's coordinate, a unit row for a small
unknown) plus, for a block target, its own ``D_b^-1``:

    Q_ij = g_i S^-1 g_j^T + [i, j in the same block b] (D_b^-1)_ij

(the inverse of a 2 x 2 block matrix by its Schur complement).  A dense answer forms it
for the chosen unknowns; a banded one only the entries within ``band`` of the diagonal,
row chunk by row chunk, so its memory grows with the band, not the square.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.adjustment import Solution
from caldoe.optim.networks.model import STATION_PARAMETERS

#: The most numbers a covariance answer may hold (dense: n^2; banded: n (band + 1)): about
#: 200 MB as floats, several times that as JSON.
MAX_NUMBERS = 25_000_000
_ARCSEC_PER_RAD = 180.0 / np.pi * 3600.0


def _unknowns(sol: Solution) -> tuple[list[str], list[str], list[tuple[int, int, int]]]:
    """Every unknown's name (``T7.X``, ``S1.kappa``, ``tracker.scale``), unit (mm, arcsec,
    or the instrument parameter's) and where it lives: ``(block, component, -1)`` for a
    block target's coordinate, ``(-1, -1, small column)`` for a small unknown."""
    net, lay = sol.net, sol.layout
    names, units, where = [], [], []
    for t, tgt in enumerate(net.targets):
        for c, axis in enumerate("XYZ"):
            if lay.block[t] >= 0:
                where.append((int(lay.block[t]), c, -1))
            elif lay.target_cols[t] >= 0:
                where.append((-1, -1, int(lay.target_cols[t]) + c))
            else:
                continue
            names.append(f"{tgt.name}.{axis}")
            units.append("mm")
    for s, st in enumerate(net.stations):
        for p, par in enumerate(STATION_PARAMETERS):
            col = int(lay.station_cols[s, p])
            if col >= 0:
                names.append(f"{st.name}.{par}")
                units.append("mm" if p < 3 else "arcsec")
                where.append((-1, -1, col))
    for (key, par), col in zip(lay.extra, lay.extra_cols, strict=True):
        names.append(f"{key}.{par}")
        units.append("mm" if par == "additive_constant" else "ppm" if par == "scale" else "")
        where.append((-1, -1, int(col)))
    return names, units, where


def select(sol: Solution, wanted: Sequence[str] | str) -> list[int]:
    """Indices (into :func:`_unknowns`) of the unknowns ``wanted`` names: ``"all"``,
    ``"targets"``, ``"stations"``, a target or station name (all its unknowns), or one
    unknown (``T7.X``, ``S1.kappa``)."""
    names, _, _ = _unknowns(sol)
    targets = {t.name for t in sol.net.targets}
    stations = {s.name for s in sol.net.stations}
    items = [wanted] if isinstance(wanted, str) else list(wanted)
    out: list[int] = []
    for i, item in enumerate(items):
        if item == "all":
            hit = list(range(len(names)))
        elif item == "targets":
            hit = [k for k, n in enumerate(names) if n.rsplit(".", 1)[0] in targets]
        elif item == "stations":
            hit = [k for k, n in enumerate(names) if n.rsplit(".", 1)[0] in stations]
        elif item in targets or item in stations or any(n.startswith(f"{item}.") for n in names):
            hit = [k for k, n in enumerate(names) if n.rsplit(".", 1)[0] == item]
        else:
            hit = [k for k, n in enumerate(names) if n == item]
        if not hit:
            field = "full_covariance.parameters" + ("" if isinstance(wanted, str) else f".{i}")
            raise InvalidInput(
                field,
                f"{item!r} names no unknown of this network (a fixed target or station "
                "parameter has none); use a target or station name, T.X, S.kappa, "
                "'targets', 'stations' or 'all'",
            )
        out += [k for k in hit if k not in out]
    return out


def joint_covariance(
    sol: Solution, wanted: Sequence[str] | str = "targets", band: int | None = None
) -> dict[str, Any]:
    """The covariance of the chosen unknowns (module docstring): ``matrix`` (dense), or
    ``bands`` (``bands[k][i] = Q[i, i + k]`` for ``k = 0 .. band``).  Lengths in mm,
    angles in arc-seconds, as ``units`` says per unknown."""
    names, units, where = _unknowns(sol)
    chosen = select(sol, wanted)
    n = len(chosen)
    size = n * n if band is None else n * (min(band, max(n - 1, 0)) + 1)
    if size > MAX_NUMBERS:
        raise InvalidInput(
            "full_covariance",
            f"{n} unknowns make {size:,} numbers, beyond the {MAX_NUMBERS:,} an answer may "
            "hold: choose fewer parameters, or a narrower band",
        )
    f = sol.factored
    m = f.S_inv.shape[0]
    g = np.zeros((n, m))
    block = np.full(n, -1)
    comp = np.zeros(n, dtype=int)
    for row, k in enumerate(chosen):
        b, c, col = where[k]
        if b >= 0:
            g[row] = -f.K[b][c]
            block[row], comp[row] = b, c
        else:
            g[row, col] = 1.0
    scale = np.array([_ARCSEC_PER_RAD if units[k] == "arcsec" else 1.0 for k in chosen])
    gs = g @ f.S_inv

    def entries(rows: slice, cols: slice) -> np.ndarray:
        q = gs[rows] @ g[cols].T
        same = (block[rows, None] == block[None, cols]) & (block[rows, None] >= 0)
        i, j = np.nonzero(same)
        if i.size:
            b = block[rows][i]
            q[i, j] += f.D_inv[b, comp[rows][i], comp[cols][j]]
        return q * scale[rows, None] * scale[None, cols]

    out: dict[str, Any] = {"names": [names[k] for k in chosen], "units": [units[k] for k in chosen]}
    if band is None:
        out["matrix"] = entries(slice(0, n), slice(0, n)).tolist()
        return out
    width = min(band, max(n - 1, 0))
    bands = [np.zeros(n - k) for k in range(width + 1)]
    step = max(1, 2_000_000 // max(n, 1))
    for i0 in range(0, n, step):
        budget.check("the banded covariance", "full_covariance")
        i1 = min(n, i0 + step)
        j1 = min(n, i1 + width)
        block_q = entries(slice(i0, i1), slice(i0, j1))
        for k in range(width + 1):
            rows = np.arange(i0, min(i1, n - k))
            bands[k][rows] = block_q[rows - i0, rows - i0 + k]
    out["band"] = width
    out["bands"] = [b.tolist() for b in bands]
    return out
