"""The joint covariance of the unknowns the user names (issue 41 item 1), against the
dense inverse of the normal matrix; its band against the dense matrix's band."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.adjustment import solve
from caldoe.optim.networks.covariance import joint_covariance
from tests.optim.networks.nets import exact_readings, measured, tracker_network

ARCSEC = 180.0 / np.pi * 3600.0


@pytest.fixture(scope="module")
def sol():
    net = tracker_network(n_targets=7, seed=2)
    return solve(measured(net, exact_readings(net) + 1e-9))


def _dense_inverse(sol) -> tuple[np.ndarray, list[str]]:
    """Q = (A^T P A)^-1 over every unknown, A written out densely (blocks, then small)."""
    rows, lay = sol.rows, sol.layout
    nb, ns = lay.n_blocks, lay.n_small
    a = np.zeros((rows.a_small.shape[0], 3 * nb + ns))
    a[:, 3 * nb :] = rows.a_small
    for i, b in enumerate(rows.block):
        if b >= 0:
            a[i, 3 * b : 3 * b + 3] = rows.a_block[i]
    p = 1.0 / sol.std**2
    return np.linalg.inv(a.T @ (a * p[:, None])), lay.unknown_names(sol.net)


def test_every_unknowns_covariance_is_the_normal_matrixs_inverse(sol) -> None:
    q, order = _dense_inverse(sol)
    out = joint_covariance(sol, "all")
    index = {n.lower(): k for k, n in enumerate(order)}
    pick = [index[n.lower()] for n in out["names"]]
    scale = np.array([ARCSEC if u == "arcsec" else 1.0 for u in out["units"]])
    want = q[np.ix_(pick, pick)] * np.outer(scale, scale)
    assert np.allclose(out["matrix"], want, rtol=1e-9, atol=1e-15)
    assert "S2.kappa" in out["names"] and "T0.X" in out["names"]


def test_a_band_is_the_dense_matrixs_band(sol) -> None:
    dense = np.array(joint_covariance(sol, ["T1", "S2", "T4.Z"])["matrix"])
    banded = joint_covariance(sol, ["T1", "S2", "T4.Z"], band=4)
    assert banded["band"] == 4
    for k, diag in enumerate(banded["bands"]):
        assert np.allclose(diag, np.diagonal(dense, k), rtol=1e-12, atol=1e-18)


def test_an_unknown_name_is_refused_naming_it(sol) -> None:
    with pytest.raises(InvalidInput) as exc:
        joint_covariance(sol, ["T1", "nowhere"])
    assert exc.value.field == "full_covariance.parameters.1" and "nowhere" in exc.value.rule
