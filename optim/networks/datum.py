"""The datum: which similarity motions the observations leave free, and the inner
constraints that fix them in a free network.

A network's observations do not change when the whole network (targets and stations
together) is moved by a similarity transformation they cannot see: translations always,
rotations about the vertical when every station is levelled (about any axis when the
stations are free), and scale when no distance and no scale bar is observed.  Those
motions, linearized, are the candidate null directions ``g_k`` of the design matrix (the
seven Helmert parameters); ``A g_k = 0`` tells which are real.

A free network fixes them by inner constraints over its datum points, ``G^T dx = 0``, with
``G`` the null directions restricted to those points' coordinates: the minimum-trace
solution over them, which an S-transformation of any other solution gives too.
"""

from __future__ import annotations

import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.networks.layout import Layout, Rows
from caldoe.optim.networks.model import Network

#: The Helmert motions, in the order of :func:`helmert_directions`.
HELMERT = (
    "translation along x",
    "translation along y",
    "translation along z",
    "rotation about x",
    "rotation about y",
    "rotation about z",
    "scale",
)


def _rot(axis: int, eps: float) -> FloatArray:
    c, s = np.cos(eps), np.sin(eps)
    i, j = [(1, 2), (0, 2), (0, 1)][axis]
    r = np.eye(3)
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = (-s, s) if axis != 1 else (s, -s)
    return r


def _matrix(angles: FloatArray) -> FloatArray:
    o, p, k = angles
    return _rot(2, k) @ _rot(1, p) @ _rot(0, o)


def _angles(r: FloatArray) -> FloatArray:
    """``(omega, phi, kappa)`` of ``R = R_z(kappa) R_y(phi) R_x(omega)``."""
    return np.array(
        [
            np.arctan2(r[2, 1], r[2, 2]),
            -np.arcsin(np.clip(r[2, 0], -1, 1)),
            np.arctan2(r[1, 0], r[0, 0]),
        ]
    )


def helmert_directions(
    net: Network, lay: Layout, poses: FloatArray, points: FloatArray, centre: FloatArray
) -> FloatArray:
    """The seven linearized similarity motions about ``centre`` over the unknowns (7, u)."""
    g = np.zeros((7, lay.n_unknowns))
    nb = 3 * lay.n_blocks

    rel = np.asarray(points, dtype=float).reshape(-1, 3) - centre
    motions = _motions_of(rel)  # (7, T, 3): every target's at once
    blocks = np.flatnonzero(lay.block >= 0)
    for k in range(7):
        cols = 3 * lay.block[blocks][:, None] + np.arange(3)
        g[k, cols] = motions[k, blocks]
    small = np.flatnonzero((lay.block < 0) & (lay.target_cols >= 0))
    for k in range(7):
        cols = nb + lay.target_cols[small][:, None] + np.arange(3)
        g[k, cols] = motions[k, small]
    eps = 1e-6
    for s in range(len(net.stations)):
        rel = poses[s, :3] - centre
        motions = _motions(rel)
        r = _matrix(poses[s, 3:])
        turned = [
            (_angles(_rot(a, eps) @ r) - _angles(_rot(a, -eps) @ r)) / (2 * eps) for a in range(3)
        ]
        for k in range(7):
            full = np.concatenate([motions[k], turned[k - 3] if 3 <= k <= 5 else np.zeros(3)])
            cols = lay.station_cols[s]
            g[k, nb + cols[cols >= 0]] = full[cols >= 0]
    for (_, par), c in zip(lay.extra, lay.extra_cols, strict=True):
        if par == "scale":  # a larger network read by a meter that reads short: unseen
            g[6, nb + c] = -1e6
    return g


def _motions(rel: FloatArray) -> list[FloatArray]:
    """The seven motions of one point at ``rel`` from the centre: three shifts, three
    turns ``e_i x rel``, the scale ``rel``."""
    return list(_motions_of(np.asarray(rel, dtype=float)[None, :])[:, 0])


def _motions_of(rel: FloatArray) -> FloatArray:
    """:func:`_motions` of many points (T, 3) at once: (7, T, 3)."""
    n = rel.shape[0]
    out = np.zeros((7, n, 3))
    out[0, :, 0] = out[1, :, 1] = out[2, :, 2] = 1.0
    x, y, z = rel[:, 0], rel[:, 1], rel[:, 2]
    out[3, :, 1], out[3, :, 2] = -z, y  # e_x x rel
    out[4, :, 0], out[4, :, 2] = z, -x  # e_y x rel
    out[5, :, 0], out[5, :, 1] = -y, x  # e_z x rel
    out[6] = rel
    return out


def design_product(rows: Rows, lay: Layout, x: FloatArray) -> FloatArray:
    """``A x`` for a vector over the unknowns (blocks, then small)."""
    nb = 3 * lay.n_blocks
    out = rows.a_small @ x[nb:]
    has = rows.block >= 0
    xb = x[:nb].reshape(-1, 3)
    out[has] += np.einsum("ni,ni->n", rows.a_block[has], xb[rows.block[has]])
    return out


def null_motions(rows: Rows, lay: Layout, std: FloatArray, g: FloatArray) -> list[int]:
    """Indices of the Helmert motions ``g`` the observations cannot see (``A g = 0``
    relative to the size of the rows)."""
    found = []
    for k in range(g.shape[0]):
        if not np.any(g[k]):
            continue
        ag = design_product(rows, lay, g[k]) / std
        ref = design_product(_abs_rows(rows), lay, np.abs(g[k])) / std
        if np.linalg.norm(ag) <= 1e-7 * max(np.linalg.norm(ref), 1e-300):
            found.append(k)
    return found


def _abs_rows(rows: Rows) -> Rows:
    return Rows(
        rows.computed,
        np.abs(rows.a_small),
        rows.block,
        np.abs(rows.a_block),
        rows.range_mm,
        rows.zenith,
    )
