"""The modern DYNAM: operation counts, and generated C that computes the same torques."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.dynamics import Body, Dynamics
from caldoe.optim.dynamics.codegen import generate_c, operation_counts, torque_function
from caldoe.optim.kinematics import preset


def two_link() -> Dynamics:
    return Dynamics(
        preset("planar_2r", 500.0),
        (
            (Body(5.0, (-250.0, 0.0, 0.0), np.diag([0.01, 0.1, 0.1])),),
            (Body(3.0, (-250.0, 0.0, 0.0), np.diag([0.01, 0.06, 0.06])),),
        ),
    )


def test_the_two_link_arm_costs_less_than_seed_003s_newton_euler() -> None:
    """Seed 003 counts 252 multiplications and 214 additions for Newton-Euler on its
    2-dof arm; the folded CasADi graph needs a fifth of that."""
    counts = operation_counts(torque_function(two_link()))
    assert 0 < counts["multiplications"] < 252 and 0 < counts["additions"] < 214
    symbolic = operation_counts(torque_function(two_link(), numeric_parameters=False))
    assert symbolic["multiplications"] > counts["multiplications"]  # the parameters cost


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_generated_c_gives_the_same_torques(tmp_path: Path) -> None:
    dyn = two_link()
    f = torque_function(dyn)
    source = generate_c(f, tmp_path)
    lib = tmp_path / "tau.so"
    subprocess.run(["gcc", "-O2", "-fPIC", "-shared", str(source), "-o", str(lib)], check=True)
    ext = ca.external("tau", str(lib))
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = [rng.uniform(-2, 2, 2) for _ in range(3)]
        assert np.allclose(np.asarray(ext(*x)), np.asarray(f(*x)), rtol=1e-14, atol=1e-12)
