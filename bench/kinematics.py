"""Kinematics throughput and inverse kinematics against the thesis's method, in one run.

1. Forward kinematics and Jacobians per second for the thesis's PUMA 560: caldoe's CasADi
   functions evaluated on many poses at once (``Robot.fk_many`` and the mapped Jacobian)
   against a plain numpy loop over poses that multiplies the six DH matrices.
2. Inverse kinematics of misaligned robots: caldoe's damped Newton seeded by the corrected
   closed form, against seed 003's perturbation method (III.A: start from the ideal robot's
   inverse equations, try every joint +-h, keep the combination whose endpoint is nearest
   the target; here h halves when no combination improves).  The thesis reports fewer than
   sixteen iterations to 0.001 % of the target on its three-link arm; both methods run to
   that tolerance on the same targets, and caldoe also to 1e-10 mm.

Run: ``python bench/kinematics.py [--poses N] [--ik-poses M]``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.kinematics import Robot, inverse_kinematics, preset
from caldoe.optim.kinematics.closed_form import family_of, solve
from caldoe.optim.kinematics.inverse import configuration_of


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=100_000)
    ap.add_argument("--ik-poses", type=int, default=2_000)
    ap.add_argument("--free-targets", type=int, default=10_000)
    args = ap.parse_args()
    throughput(args.poses)
    inverse(args.ik_poses)
    without_closed_form(args.free_targets)


def _free_robots() -> dict[str, list[dict[str, float]]]:
    """Robots outside the closed-form families, as users type them (standard DH, mm, deg):
    Corke's PUMA 560 (examples/inverse_kinematics_dh.json) and the outside check's 6R, the
    same without link 1's twist (axes 1 and 2 parallel, so every pose is singular)."""
    path = Path(__file__).resolve().parents[1] / "examples" / "inverse_kinematics_dh.json"
    corke = json.loads(path.read_text())["robot"]["links"]
    return {"outside check's 6R": [{**corke[0], "alpha": 0}, *corke[1:]], "Corke's PUMA 560": corke}


def without_closed_form(n_targets: int) -> None:
    """Random reachable targets of robots without a closed form, without and with initial
    joints: the share met (by forward kinematics, to 1e-6 mm and 1e-3 arc-seconds), of all
    and of the well-conditioned ones (scaled Jacobian at the target's joints >= 1e-3), and
    the time per target."""
    from caldoe.optim.kinematics.inverse import _errors, _reach, _residual_function
    from caldoe.optim.studies.robot_input import robot_from

    print(f"\ninverse kinematics without a closed form, {n_targets} random targets each")
    rng = np.random.default_rng(7)
    for name, links in _free_robots().items():
        robot = robot_from({"links": links}, None)
        qs = rng.uniform(-math.pi, math.pi, (n_targets, 6))
        poses = np.array([robot.fk(q) for q in qs])
        fn = _residual_function(robot, True, None)
        p = np.tile(robot.nominal_parameters, (n_targets, 1))
        rows = np.zeros((n_targets, 12))
        jac = np.swapaxes(evaluate_rows(fn, qs, p, rows)[1], 1, 2)
        sv = np.linalg.svd(jac, compute_uv=False)
        good = sv[:, -1] / sv[:, 0] >= 1e-3
        inverse_kinematics(robot, poses[:10])  # build once
        for label, initial in (("zero joints + multistart", None), ("initial joints", qs + 0.05)):
            t0 = time.perf_counter()
            ik = inverse_kinematics(robot, poses, initial=initial)
            dt = time.perf_counter() - t0
            got = np.array(
                [robot.fk(q) if np.all(np.isfinite(q)) else np.eye(4) for q in ik.joints]
            )
            rows_t = np.concatenate(
                [poses[:, :3, :3].transpose(0, 2, 1).reshape(-1, 9), poses[:, :3, 3]], 1
            )
            d = got[:, :3, :3] - poses[:, :3, :3]
            res = np.concatenate(
                [got[:, :3, 3] - rows_t[:, 9:], _reach(robot) / math.sqrt(2) * d.reshape(-1, 9)],
                axis=1,
            )
            pos, ori = _errors(res, _reach(robot), True)
            met = ik.found & (pos <= 1e-6) & (np.degrees(ori) * 3600 <= 1e-3)
            wrong = int((ik.found & ~met).sum())
            print(
                f"  {name:20s} {label:26s} met {met.mean():7.2%} of all, "
                f"{met[good].mean() if good.any() else float('nan'):7.2%} of "
                f"{good.sum()} well-conditioned; answers off target {wrong}; "
                f"{dt / n_targets * 1e3:6.3f} ms per target"
            )


def misaligned(robot: Robot, rng: np.random.Generator) -> Robot:
    """Lengths off by up to 1 mm, twists and skews by up to 0.3 deg, like seed 001 Fig. 5.10."""
    p = robot.nominal_parameters.copy()
    for j in range(robot.dof):
        p[5 * j] += math.radians(rng.uniform(-0.3, 0.3))
        p[5 * j + 1] += rng.uniform(-1, 1)
        p[5 * j + 2] += rng.uniform(-1, 1)
        p[5 * j + 3] += math.radians(rng.uniform(-0.3, 0.3))
        p[5 * j + 4] += math.radians(rng.uniform(-0.3, 0.3))
    return robot.with_parameters(p, f"misaligned {robot.name}")


def perturbation_method(
    robot: Robot, targets: np.ndarray, q0: np.ndarray, rel_tol: float, max_iter: int = 400
) -> tuple[np.ndarray, np.ndarray]:
    """Seed 003 III.A, batched over targets: per iteration 3^n endpoint evaluations."""
    n, dof = q0.shape
    combos = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * dof, indexing="ij")).reshape(dof, -1).T
    q, h = q0.copy(), np.full(n, 0.01)
    iters = np.zeros(n)
    tol = rel_tol * np.linalg.norm(targets, axis=1)
    err = np.linalg.norm(robot.fk_many(q) - targets, axis=1)
    for _ in range(max_iter):
        active = np.flatnonzero(err > tol)
        if active.size == 0:
            break
        cand = q[active, None, :] + h[active, None, None] * combos[None]
        pos = robot.fk_many(cand.reshape(-1, dof)).reshape(active.size, len(combos), 3)
        dist = np.linalg.norm(pos - targets[active, None, :], axis=2)
        best = np.argmin(dist, axis=1)
        moved = dist[np.arange(active.size), best] < err[active]
        q[active[moved]] = cand[moved, best[moved]]
        err[active[moved]] = dist[moved, best[moved]]
        h[active[~moved]] /= 2.0
        iters[active] += 1
    return iters, err <= tol


def inverse(n_poses: int) -> None:
    rng = np.random.default_rng(1)
    print(f"\ninverse kinematics, {n_poses} random poses of misaligned robots")
    arm = misaligned(preset("kermack_3dof"), rng)
    qs = rng.uniform([-math.pi, -math.pi / 2, -2.8], [math.pi, math.pi / 2, -0.2], (n_poses, 3))
    targets = arm.fk_many(qs)
    flags = np.array([configuration_of(arm, q) for q in qs])
    fam = family_of(arm)
    ideal = solve(fam, targets, flags[:, 0], flags[:, 1], flags[:, 2]).joints
    t0 = time.perf_counter()
    it_p, ok_p = perturbation_method(arm, targets, ideal, 1e-5)
    t_pert = time.perf_counter() - t0
    rel = 1e-5 * float(np.min(np.linalg.norm(targets, axis=1)))
    inverse_kinematics(arm, targets[:10])  # build once
    t0 = time.perf_counter()
    ours = inverse_kinematics(arm, targets, arm=flags[:, 0], elbow=flags[:, 1], tol_mm=rel)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    same_seed = inverse_kinematics(
        arm, targets, arm=flags[:, 0], elbow=flags[:, 1], initial=ideal, tol_mm=rel
    )
    t_same = time.perf_counter() - t0
    t0 = time.perf_counter()
    tight = inverse_kinematics(arm, targets, arm=flags[:, 0], elbow=flags[:, 1])
    t_tight = time.perf_counter() - t0
    print(f"  {arm.name}, to 0.001 % of the target (position only, as the thesis)")
    print(
        f"    perturbation method   median {np.median(it_p):5.1f} iterations, max "
        f"{it_p.max():4.0f}, converged {ok_p.mean():6.1%}, {t_pert * 1e3:8.1f} ms"
    )
    print(
        f"    caldoe damped Newton  median {np.median(ours.iterations):5.1f} iterations, max "
        f"{ours.iterations.max():4.0f}, solved {ours.found.mean():6.1%}, {t_ours * 1e3:8.1f} ms"
    )
    print(
        f"    caldoe, ideal seed    median {np.median(same_seed.iterations):5.1f} iterations, "
        f"max {same_seed.iterations.max():4.0f}, solved {same_seed.found.mean():6.1%}, "
        f"{t_same * 1e3:8.1f} ms  (the perturbation method's start)"
    )
    print(
        f"    caldoe to 1e-10 mm    median {np.median(tight.iterations):5.1f} iterations, max "
        f"{tight.iterations.max():4.0f}, solved {tight.found.mean():6.1%}, "
        f"{t_tight * 1e3:8.1f} ms"
    )
    print(f"    ratio perturbation / caldoe, time        {t_pert / t_ours:8.1f}")
    print(
        f"    ratio perturbation / caldoe, iterations from the same seed  "
        f"{np.median(it_p) / max(np.median(same_seed.iterations), 1):8.1f} (medians)"
    )
    puma = misaligned(preset("puma560_thesis"), rng)
    qs = rng.uniform(-math.pi, math.pi, (n_poses, 6))
    poses = np.array([puma.fk(q) for q in qs])
    flags = np.array([configuration_of(puma, q) for q in qs])
    inverse_kinematics(puma, poses[:10])
    t0 = time.perf_counter()
    ik = inverse_kinematics(puma, poses, arm=flags[:, 0], elbow=flags[:, 1], wrist=flags[:, 2])
    t_puma = time.perf_counter() - t0
    statuses = {s: ik.status.count(s) for s in sorted(set(ik.status))}
    print(f"  {puma.name}, full pose to 1e-10 mm and 1e-13 rad")
    print(
        f"    caldoe damped Newton  median {np.median(ik.iterations):5.1f} iterations, "
        f"{n_poses / t_puma:8.0f} poses/s; {statuses}"
    )


def throughput(n_poses: int) -> None:
    args = argparse.Namespace(poses=n_poses)
    puma = preset("puma560_thesis")
    rng = np.random.default_rng(0)
    qs = rng.uniform(-math.pi, math.pi, (args.poses, 6))
    p = puma.nominal_parameters
    puma.fk_many(qs[:10])  # build the maps once
    t0 = time.perf_counter()
    ours = puma.fk_many(qs)
    t_fk = time.perf_counter() - t0
    jac = puma.functions["jacobian"]
    evaluate_rows(jac, qs[:10], np.tile(p, (10, 1)))
    t0 = time.perf_counter()
    evaluate_rows(jac, qs, np.tile(p, (qs.shape[0], 1)))
    t_jac = time.perf_counter() - t0
    n_loop = min(args.poses, 20_000)
    t0 = time.perf_counter()
    loop = np.empty((n_loop, 3))
    for i in range(n_loop):
        t = puma.base.copy()
        for j, link in enumerate(puma.links):
            t = t @ _dh(link.theta + qs[i, j], link.d, link.a, link.alpha)
        loop[i] = (t @ puma.tool)[:3, 3]
    t_loop = (time.perf_counter() - t0) * args.poses / n_loop
    assert np.allclose(loop, ours[:n_loop], atol=1e-9)
    print(f"PUMA 560 (thesis), {args.poses} random poses")
    print(f"  forward kinematics, CasADi vectorized  {args.poses / t_fk:12.0f} poses/s")
    print(f"  Jacobians, CasADi vectorized           {args.poses / t_jac:12.0f} poses/s")
    print(f"  forward kinematics, numpy loop         {args.poses / t_loop:12.0f} poses/s")
    print(f"  ratio vectorized / loop                {t_loop / t_fk:12.1f}")


if __name__ == "__main__":
    main()
