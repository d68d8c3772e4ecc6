"""The modern DYNAM: operation counts of the generated dynamics, and evaluations per second
against a plain numpy Newton-Euler, in one run.

Prints, for seed 003's 2-degree-of-freedom case (a planar two-link arm) the
multiplications and additions of the inverse dynamics CasADi generates (parameters as
numbers, common subexpressions removed; and with every link parameter an input, for the
misalignment sensitivities) next to the seed's counts; then, for the Kermack arm (Table
B.1) and a 6-joint arm, inverse-dynamics evaluations per second of:

* a plain numpy recursive Newton-Euler, one state at a time (the baseline);
* the CasADi function called once per state (interpreted), and mapped over all states;
* the generated C code compiled with gcc -O2 (when gcc is installed), mapped likewise.

Run: ``python bench/dynamics.py [--states N]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from caldoe.optim.dynamics import Body, Dynamics
from caldoe.optim.dynamics.codegen import generate_c, operation_counts, torque_function
from caldoe.optim.kinematics import preset
from caldoe.optim.kinematics.presets import KERMACK_INERTIA
from caldoe.optim.robot import Link, Robot

SEED_003 = {
    "unsimplified": (798, 399),
    "simplified": (203, 104),
    "trigonometric reduction": (41, 40),
    "numeric Hollerbach": (1068, 886),
    "Newton-Euler": (252, 214),
}


def numpy_rnea(dyn: Dynamics, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Textbook Newton-Euler for standard-DH revolute chains, in link frames (numpy)."""
    n = dyn.robot.dof
    p = dyn.robot.nominal_parameters.reshape(n, 5)
    rots, offs = [], []
    for j in range(n):
        theta, d, a, alpha = p[j, 0] + q[j], p[j, 1] * 1e-3, p[j, 2] * 1e-3, p[j, 3]
        ct, st, ca_, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        rots.append(np.array([[ct, -st * ca_, st * sa], [st, ct * ca_, -ct * sa], [0, sa, ca_]]))
        offs.append(np.array([a, d * sa, d * ca_]))  # origin of frame j in frame j, R^T p
    z = np.array([0.0, 0.0, 1.0])
    w, dw, acc = np.zeros(3), np.zeros(3), -np.array(dyn.gravity)
    forces, moments, coms = [], [], []
    for j in range(n):
        r_t = rots[j].T
        w_new = r_t @ (w + z * qd[j])
        dw = r_t @ (dw + z * qdd[j] + np.cross(w, z * qd[j]))
        w = w_new
        acc = r_t @ acc + np.cross(dw, offs[j]) + np.cross(w, np.cross(w, offs[j]))
        body = dyn.bodies[j][0]
        c = np.array(body.com_mm) * 1e-3
        a_c = acc + np.cross(dw, c) + np.cross(w, np.cross(w, c))
        forces.append(body.mass * a_c)
        moments.append(body.inertia @ dw + np.cross(w, body.inertia @ w))
        coms.append(c)
    tau = np.zeros(n)
    f, m = np.zeros(3), np.zeros(3)
    for j in reversed(range(n)):
        if j + 1 < n:
            f_child, m_child = rots[j + 1] @ f, rots[j + 1] @ m
        else:
            f_child, m_child = np.zeros(3), np.zeros(3)
        f = forces[j] + f_child
        m = (
            moments[j]
            + m_child
            + np.cross(offs[j] + coms[j], forces[j])
            + np.cross(offs[j], f_child)
        )
        tau[j] = (rots[j] @ m)[2]
    return tau


def six_joint() -> Dynamics:
    h = np.pi / 2
    links = (
        Link(convention="dh", d=671.8, alpha=h),
        Link(convention="dh", a=431.8),
        Link(convention="dh", d=150.0, a=20.3, alpha=-h),
        Link(convention="dh", d=431.8, alpha=h),
        Link(convention="dh", alpha=-h),
        Link(convention="dh", d=56.5),
    )
    rng = np.random.default_rng(4)
    bodies = []
    for _ in links:
        a = rng.normal(size=(3, 3))
        bodies.append(
            (Body(float(rng.uniform(0.5, 15)), tuple(rng.uniform(-150, 150, 3)), a @ a.T * 0.05),)
        )
    return Dynamics(Robot(links), tuple(bodies))


def kermack() -> Dynamics:
    return Dynamics(
        preset("kermack_3dof"), tuple((Body(x.mass, x.com, x.inertia),) for x in KERMACK_INERTIA)
    )


def compiled(f: ca.Function, folder: Path) -> ca.Function | None:
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        return None
    source = generate_c(f, folder)
    lib = folder / f"{f.name()}.so"
    subprocess.run([gcc, "-O2", "-fPIC", "-shared", str(source), "-o", str(lib)], check=True)
    return ca.external(f.name(), str(lib))


def rate(fn, reps: int) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    fn()
    return reps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=20_000)
    args = ap.parse_args()
    two = Dynamics(
        preset("planar_2r", 500.0),
        (
            (Body(5.0, (-250.0, 0.0, 0.0), np.diag([0.01, 0.1, 0.1])),),
            (Body(3.0, (-250.0, 0.0, 0.0), np.diag([0.01, 0.06, 0.06])),),
        ),
    )
    print("2-dof planar arm, inverse dynamics (multiplications, additions):")
    for label, kw in (
        ("caldoe, parameters as numbers, CSE", {"numeric_parameters": True, "cse": True}),
        ("caldoe, parameters as numbers", {"numeric_parameters": True, "cse": False}),
        ("caldoe, every link parameter an input", {"numeric_parameters": False, "cse": True}),
    ):
        c = operation_counts(torque_function(two, **kw))
        print(
            f"  {label:40s} {c['multiplications']:5d} {c['additions']:5d}  "
            f"(+{c['trigonometric']} sin/cos)"
        )
    for label, (mul, add) in SEED_003.items():
        print(f"  seed 003, {label:30s} {mul:5d} {add:5d}")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        for name, dyn in (("Kermack 3-dof", kermack()), ("6-joint DH", six_joint())):
            print(measure(name, dyn, rng, args.states, Path(tmp) / name.split()[0]))


def measure(name: str, dyn: Dynamics, rng: np.random.Generator, states: int, tmp: Path) -> str:
    """One robot's line of the rate table."""
    n = dyn.robot.dof
    q, qd, qdd = (rng.uniform(-np.pi, np.pi, (states, n)) for _ in range(3))
    few = min(2000, states)
    base = rate(lambda: [numpy_rnea(dyn, q[i], qd[i], qdd[i]) for i in range(few)], few)
    check = np.array([numpy_rnea(dyn, q[i], qd[i], qdd[i]) for i in range(50)])
    assert np.allclose(check, dyn.torques(q[:50], qd[:50], qdd[:50]), rtol=1e-9, atol=1e-9)
    f = torque_function(dyn)
    one = rate(lambda: [f(q[i], qd[i], qdd[i]) for i in range(few)], few)
    mapped = f.map(states)
    many = rate(lambda: mapped(q.T, qd.T, qdd.T), states)
    line = (
        f"{name}: numpy NE {base:9.0f}/s | CasADi per call {one:9.0f}/s "
        f"(x{one / base:.1f}) | mapped {many:10.0f}/s (x{many / base:.0f})"
    )
    ext = compiled(f, tmp)
    if ext is not None:
        cmap = ext.map(states)
        fast = rate(lambda: cmap(q.T, qd.T, qdd.T), states)
        line += f" | C -O2 mapped {fast:10.0f}/s (x{fast / base:.0f})"
    return line


if __name__ == "__main__":
    main()
