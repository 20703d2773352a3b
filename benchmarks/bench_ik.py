"""Benchmark vsdrake's closed-form IK against py-opw-kinematics and Drake's numerical IK.

Run from the repository root::

    .venv/bin/python benchmarks/bench_ik.py [--n 10000] [--n-single 2000] [--n-drake 100]
                                            [--seed 0] [--json out.json]

All methods see the same seeded random poses ``X = forward_kinematics(q)`` with
``q`` uniform within the Table A.2 joint limits (the single-pose and Drake runs
use the first ``--n-single`` / ``--n-drake`` of them).

Methods
-------
- ``vsdrake ik_branches``: vectorised, all 8 branches (limit-masked) for the
  whole batch in one call.
- ``opw reach``: ``py_opw_kinematics.Robot.reach`` (Rust), all 8 branches per
  pose with joint-limit margins, ``threads=1`` (and ``threads=0``, one per core,
  for information). Also ``Robot.batch_inverse`` (one ranked solution per pose).
  OPW parameters of this robot: a1=a1, a2=-L3, b=0, c1=L1, c2=L2, c3=L4, c4=Lt,
  offsets (0, 0, -pi/2, 0, 0, 0), no flipped axes; base = our D-H frame 0 and
  tool = our ``ee`` frame (no ee_transform). The script verifies this: opw's FK
  is compared with ours and every opw IK solution is pushed through our
  ``forward_kinematics``.
- ``vsdrake inverse_kinematics``: one pose per call, without and with ``q_prev``
  (``q_prev`` = true joints + N(0, 0.05 rad) noise, a tracking-like estimate); the compiled
  kernel (numba, vsdrake/jit.py) and the Python-float reference path, next to opw's single
  ``Robot.inverse`` (goal of issue 17: no slower).
- ``Drake InverseKinematics``: the D-H plant of ``benchmarks/_dh_plant.py``,
  full pose to ~1e-12 with SNOPT (IPOPT if SNOPT is unavailable), one new
  program per pose; seeds: a fixed nominal seed ("cold") and true joints +
  N(0, 0.1 rad) ("warm"). Drake's textbook position+orientation *constraint*
  formulation is timed too, with its achieved accuracy.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
for _p in (str(_REPO), str(_REPO / "benchmarks")):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import vsdrake.jit as jit  # noqa: E402
from vsdrake.kinematics import (  # noqa: E402
    IRB4600,
    JOINT_LIMITS,
    forward_kinematics,
    ik_branches,
    inverse_kinematics,
    wrap_to_pi,
)
from vsdrake.kinematics.ik import _inverse_kinematics_reference  # noqa: E402

OPW_PARAMS = dict(
    a1=IRB4600.a1,
    a2=-IRB4600.L3,
    b=0.0,
    c1=IRB4600.L1,
    c2=IRB4600.L2,
    c3=IRB4600.L4,
    c4=IRB4600.Lt,
    offsets=(0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0),
    flip_axes=(False,) * 6,
)


def best_time(fn, repeat: int) -> tuple[float, float]:
    """(min, median) wall time of ``fn()`` over ``repeat`` runs, seconds."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), float(np.median(ts))


def random_poses(n: int, seed: int):
    rng = np.random.default_rng(seed)
    q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(n, 6))
    return q, forward_kinematics(q), rng


def match_branch_sets(ours: np.ndarray, theirs: np.ndarray, theirs_ok: np.ndarray, tol: float = 1e-9):
    """Count poses where the valid branch sets of both solvers coincide (angles compared mod 2*pi)."""
    n_bad = 0
    worst = 0.0
    for k in range(len(ours)):
        a = ours[k][np.all(np.isfinite(ours[k]), axis=-1)]
        b = theirs[k][theirs_ok[k]]
        if len(a) == 0 and len(b) == 0:
            continue
        if len(a) == 0 or len(b) == 0:
            n_bad += 1
            continue
        d = np.abs(wrap_to_pi(a[:, None, :] - b[None, :, :])).max(axis=-1)
        da, db = d.min(axis=1).max(), d.min(axis=0).max()
        worst = max(worst, da, db)
        if da > tol or db > tol:
            n_bad += 1
    return n_bad, worst


def bench_opw(X, q_true, q_prev, n_single, repeat, results, notes):
    try:
        import py_opw_kinematics as opw
        from scipy.spatial.transform import RigidTransform
    except ImportError as exc:  # pragma: no cover
        notes.append(f"py_opw_kinematics not importable ({exc}); opw rows skipped")
        return
    n = len(X)
    model = opw.KinematicModel(**OPW_PARAMS)
    robot = opw.Robot(model, degrees=False)
    # --- convention check: opw FK == our FK, no base/tool correction needed.
    X_opw = robot.batch_forward(q_true).as_matrix()
    fk_diff = float(np.abs(X_opw - X).max())
    results["opw_fk_vs_ours_max_abs"] = fk_diff
    t_conv, _ = best_time(lambda: RigidTransform.from_matrix(X), repeat)
    poses = RigidTransform.from_matrix(X)
    limits = JOINT_LIMITS.copy()
    t1, t1m = best_time(lambda: robot.reach(poses, joint_limits=limits, threads=1), repeat)
    t0, _ = best_time(lambda: robot.reach(poses, joint_limits=limits, threads=0), repeat)
    tb, tbm = best_time(lambda: robot.batch_inverse(poses), repeat)
    results["opw_reach_us"] = t1 / n * 1e6
    results["opw_reach_median_us"] = t1m / n * 1e6
    results["opw_reach_allcores_us"] = t0 / n * 1e6
    results["opw_batch_inverse_us"] = tb / n * 1e6
    results["opw_rigidtransform_from_matrix_us"] = t_conv / n * 1e6
    # Single-pose API (all solutions of one pose, ranked), prebuilt RigidTransforms.
    ns = min(n, n_single)
    singles = [RigidTransform.from_matrix(x) for x in X[:ns]]
    qp = [tuple(v) for v in q_prev[:ns]]
    ts, _ = best_time(lambda: [robot.inverse(p) for p in singles], max(1, repeat // 2))
    tq, _ = best_time(lambda: [robot.inverse(p, c) for p, c in zip(singles, qp)], max(1, repeat // 2))
    results["opw_inverse_single_us"] = ts / ns * 1e6
    results["opw_inverse_single_current_us"] = tq / ns * 1e6
    # --- verify opw solutions in OUR model.
    reach = robot.reach(poses, joint_limits=limits, threads=1)
    J = reach.joints
    exists = np.all(np.isfinite(J), axis=-1)
    Xrep = np.broadcast_to(X[:, None], J.shape[:2] + (4, 4))
    res_all = np.abs(forward_kinematics(J[exists]) - Xrep[exists]).max(axis=(-1, -2))
    in_lim = exists & (reach.limit_margin >= -1e-9)
    results["opw_reach_branches_existing"] = int(exists.sum())
    results["opw_reach_branches_in_limits"] = int(in_lim.sum())
    results["opw_reach_fk_residual_max"] = float(res_all.max())
    qb = robot.batch_inverse(poses)
    okb = np.all(np.isfinite(qb), axis=-1)
    results["opw_batch_inverse_fk_residual_max"] = float(np.abs(forward_kinematics(qb[okb]) - X[okb]).max())
    results["opw_batch_inverse_nan_rows"] = int((~okb).sum())
    ours = ik_branches(X)
    n_bad, worst = match_branch_sets(ours, J, in_lim)
    results["opw_vs_vsdrake_branch_set_mismatch_poses"] = n_bad
    results["opw_vs_vsdrake_branch_set_max_dev_rad"] = worst
    results["vsdrake_branches_valid"] = int(np.all(np.isfinite(ours), axis=-1).sum())
    if fk_diff > 1e-12:
        notes.append(f"opw FK differs from ours by {fk_diff:.3g}: convention NOT matched")


def bench_drake(X, q_true, rng, results, notes):
    from _dh_plant import DrakeIK, build_dh_plant

    n = len(X)
    dh = build_dh_plant()
    results["drake_plant_fk_vs_ours_max_abs"] = float(
        max(np.abs(dh.forward_kinematics(q) - forward_kinematics(q)).max() for q in q_true)
    )
    nominal = np.array([0.0, 0.3, 0.0, 0.0, 0.5, 0.0])
    warm = q_true + rng.normal(0.0, 0.1, size=q_true.shape)
    warm = np.clip(warm, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])

    def run(solver_ik, seeds, key):
        t_build = t_solve = 0.0
        res = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            prog = solver_ik.build(X[k])
            t1 = time.perf_counter()
            q, _ = solver_ik.solve_program(prog, seeds[k])
            t2 = time.perf_counter()
            t_build += t1 - t0
            t_solve += t2 - t1
            res[k] = np.abs(forward_kinematics(q) - X[k]).max() if np.all(np.isfinite(q)) else np.inf
        results[f"{key}_us"] = (t_build + t_solve) / n * 1e6
        results[f"{key}_solve_only_us"] = t_solve / n * 1e6
        results[f"{key}_fk_lt_1e-9"] = int((res < 1e-9).sum())
        results[f"{key}_fk_lt_1e-8"] = int((res < 1e-8).sum())
        results[f"{key}_fk_lt_1e-4"] = int((res < 1e-4).sum())
        conv = res[res < 1e-6]
        results[f"{key}_fk_residual_max_converged"] = float(conv.max()) if len(conv) else float("nan")

    ik = DrakeIK(dh, mode="points")
    results["drake_solver"] = ik.solver_name
    run(ik, np.broadcast_to(nominal, X.shape[:1] + (6,)), "drake_cold")
    run(ik, warm, "drake_warm")
    ikc = DrakeIK(dh, mode="constraints", tol=1e-9)
    run(ikc, warm, "drake_constraints_warm")
    results["drake_n_poses"] = n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10000, help="poses for the batch benchmarks")
    ap.add_argument("--n-single", type=int, default=2000, help="poses for single-pose inverse_kinematics")
    ap.add_argument("--n-drake", type=int, default=100, help="poses for Drake's numerical IK")
    ap.add_argument("--repeat", type=int, default=5, help="repetitions of each batch timing (min is reported)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None, help="write the results to this JSON file")
    ap.add_argument("--skip-drake", action="store_true")
    args = ap.parse_args(argv)

    q_true, X, rng = random_poses(args.n, args.seed)
    results: dict = {
        "n": args.n,
        "seed": args.seed,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
    }
    notes: list[str] = []

    # --- vsdrake batch, all 8 branches.
    t, tm = best_time(lambda: ik_branches(X), args.repeat)
    results["vsdrake_ik_branches_us"] = t / args.n * 1e6
    results["vsdrake_ik_branches_median_us"] = tm / args.n * 1e6
    Q = ik_branches(X)
    ok = np.all(np.isfinite(Q), axis=-1)
    Xrep = np.broadcast_to(X[:, None], Q.shape[:2] + (4, 4))
    results["vsdrake_ik_branches_fk_residual_max"] = float(np.abs(forward_kinematics(Q[ok]) - Xrep[ok]).max())

    # --- vsdrake single pose.
    ns = min(args.n_single, args.n)
    Xs = [np.ascontiguousarray(x) for x in X[:ns]]
    q_prev = q_true[:ns] + np.random.default_rng(args.seed + 1).normal(0.0, 0.05, size=(ns, 6))
    q_prev = np.clip(q_prev, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    for x in Xs[:50]:  # warm-up
        inverse_kinematics(x)
    t, _ = best_time(lambda: [inverse_kinematics(x) for x in Xs], max(1, args.repeat // 2))
    results["vsdrake_ik_single_us"] = t / ns * 1e6
    t, _ = best_time(lambda: [inverse_kinematics(x, qp) for x, qp in zip(Xs, q_prev)], max(1, args.repeat // 2))
    results["vsdrake_ik_single_qprev_us"] = t / ns * 1e6
    # the NumPy / Python-float reference path (used without numba), same poses, same run
    t, _ = best_time(lambda: [_inverse_kinematics_reference(x) for x in Xs], max(1, args.repeat // 2))
    results["vsdrake_ik_single_reference_us"] = t / ns * 1e6
    t, _ = best_time(
        lambda: [_inverse_kinematics_reference(x, qp) for x, qp in zip(Xs, q_prev)], max(1, args.repeat // 2)
    )
    results["vsdrake_ik_single_qprev_reference_us"] = t / ns * 1e6
    results["vsdrake_compiled"] = jit.ENABLED
    sol = np.array([inverse_kinematics(x, qp) for x, qp in zip(Xs, q_prev)])
    results["vsdrake_ik_single_qprev_fk_residual_max"] = float(np.abs(forward_kinematics(sol) - X[:ns]).max())
    results["vsdrake_ik_single_qprev_max_dev_from_true_rad"] = float(np.abs(sol - q_true[:ns]).max())

    bench_opw(X, q_true, q_prev, ns, args.repeat, results, notes)

    if not args.skip_drake:
        nd = min(args.n_drake, args.n)
        bench_drake(X[:nd], q_true[:nd], np.random.default_rng(args.seed + 2), results, notes)

    # --- ratios.
    r = results
    if "opw_reach_us" in r:
        r["ratio_vsdrake_branches_over_opw_reach"] = r["vsdrake_ik_branches_us"] / r["opw_reach_us"]
    if "drake_cold_us" in r:
        r["ratio_drake_cold_over_vsdrake_single"] = r["drake_cold_us"] / r["vsdrake_ik_single_us"]
        r["ratio_drake_warm_over_vsdrake_single_qprev"] = r["drake_warm_us"] / r["vsdrake_ik_single_qprev_us"]
    r["notes"] = notes

    print_table(r)
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2, sort_keys=True))
        print(f"\nwrote {args.json}")
    return r


def print_table(r):
    n = r["n"]
    print(
        f"IRB 4600-45/2.05 IK benchmark, {n} random in-limit poses (seed {r['seed']}), "
        f"Python {r['python']} on {r['machine']}"
    )
    print()
    rows = [("vsdrake ik_branches (batch, 8 branches)", "vsdrake_ik_branches_us")]
    if "opw_reach_us" in r:
        rows += [
            ("opw Robot.reach (batch, 8 branches, 1 thread)", "opw_reach_us"),
            ("opw Robot.reach (batch, 8 branches, all cores)", "opw_reach_allcores_us"),
            ("opw Robot.batch_inverse (batch, 1 ranked sol.)", "opw_batch_inverse_us"),
            ("  (+ scipy RigidTransform.from_matrix for opw input)", "opw_rigidtransform_from_matrix_us"),
        ]
    rows += [
        ("vsdrake inverse_kinematics (single, no q_prev)", "vsdrake_ik_single_us"),
        ("vsdrake inverse_kinematics (single, q_prev)", "vsdrake_ik_single_qprev_us"),
        ("  reference path without numba (single, no q_prev)", "vsdrake_ik_single_reference_us"),
        ("  reference path without numba (single, q_prev)", "vsdrake_ik_single_qprev_reference_us"),
    ]
    if "opw_inverse_single_us" in r:
        rows += [
            ("opw Robot.inverse (single, all sol., no current)", "opw_inverse_single_us"),
            ("opw Robot.inverse (single, all sol., current_joints)", "opw_inverse_single_current_us"),
        ]
    if "drake_cold_us" in r:
        rows += [
            (f"Drake IK {r['drake_solver']}, cold seed (build+solve)", "drake_cold_us"),
            ("  of which solve only", "drake_cold_solve_only_us"),
            (f"Drake IK {r['drake_solver']}, warm seed (build+solve)", "drake_warm_us"),
            (f"Drake IK {r['drake_solver']}, pos+orient constraints, warm", "drake_constraints_warm_us"),
        ]
    print(f"{'method':58s} {'us/pose':>12s}")
    print("-" * 71)
    for name, key in rows:
        print(f"{name:58s} {r[key]:12.3f}")
    print()
    print("ratios")
    print("-" * 71)
    if "ratio_vsdrake_branches_over_opw_reach" in r:
        x = r["ratio_vsdrake_branches_over_opw_reach"]
        print(
            f"{'vsdrake ik_branches / opw reach (1 thread)':58s} {x:12.2f}x   ({'opw' if x > 1 else 'vsdrake'} faster)"
        )
    if "ratio_drake_cold_over_vsdrake_single" in r:
        x = r["ratio_drake_cold_over_vsdrake_single"]
        print(f"{'Drake IK cold / vsdrake single (goal >= 100x)':58s} {x:12.1f}x   {'PASS' if x >= 100 else 'FAIL'}")
        x = r["ratio_drake_warm_over_vsdrake_single_qprev"]
        print(f"{'Drake IK warm / vsdrake single with q_prev':58s} {x:12.1f}x   {'PASS' if x >= 100 else 'FAIL'}")
    if "opw_inverse_single_us" in r:  # issue 17: the single-pose path no slower than opw's single inverse
        for ours, theirs, label in (
            ("vsdrake_ik_single_us", "opw_inverse_single_us", "no q_prev / no current"),
            ("vsdrake_ik_single_qprev_us", "opw_inverse_single_current_us", "q_prev / current_joints"),
        ):
            x = r[ours] / r[theirs]
            print(f"{'vsdrake single / opw inverse (' + label + ')':58s} {x:12.2f}x   {'PASS' if x <= 1 else 'FAIL'}")
    for key, label in (("vsdrake_ik_single_us", "no q_prev"), ("vsdrake_ik_single_qprev_us", "q_prev")):
        g = r[key]
        print(f"{'vsdrake single-pose goal <= 50 us (' + label + ')':58s} {g:12.3f}    {'PASS' if g <= 50 else 'FAIL'}")
    print()
    print("accuracy / consistency (max abs entry of FK(q) - X in OUR forward_kinematics)")
    print("-" * 71)
    print(f"{'vsdrake ik_branches':58s} {r['vsdrake_ik_branches_fk_residual_max']:12.3g}")
    print(f"{'vsdrake inverse_kinematics with q_prev':58s} {r['vsdrake_ik_single_qprev_fk_residual_max']:12.3g}")
    if "opw_reach_us" in r:
        print(f"{'opw FK vs our FK (same q, convention check)':58s} {r['opw_fk_vs_ours_max_abs']:12.3g}")
        print(f"{'opw reach solutions (all existing branches)':58s} {r['opw_reach_fk_residual_max']:12.3g}")
        print(f"{'opw batch_inverse solutions':58s} {r['opw_batch_inverse_fk_residual_max']:12.3g}")
        print(
            f"{'in-limit branches: vsdrake / opw':58s} "
            f"{r['vsdrake_branches_valid']:>6d} / {r['opw_reach_branches_in_limits']}"
        )
        print(
            f"{'poses whose in-limit branch sets differ (1e-9 rad)':58s} "
            f"{r['opw_vs_vsdrake_branch_set_mismatch_poses']:12d}"
            f"   (max dev {r['opw_vs_vsdrake_branch_set_max_dev_rad']:.2g} rad)"
        )
    if "drake_cold_us" in r:
        nd = r["drake_n_poses"]
        print(f"{'Drake plant FK vs our FK':58s} {r['drake_plant_fk_vs_ours_max_abs']:12.3g}")
        for key, label in (
            ("drake_cold", "Drake IK cold"),
            ("drake_warm", "Drake IK warm"),
            ("drake_constraints_warm", "Drake IK constraints, warm"),
        ):
            print(
                f"{label + ': converged <1e-9 / <1e-8 / <1e-4 of ' + str(nd):58s} "
                f"{r[key + '_fk_lt_1e-9']:4d} / {r[key + '_fk_lt_1e-8']:4d} / {r[key + '_fk_lt_1e-4']:4d}"
                f"   (max converged resid {r[key + '_fk_residual_max_converged']:.2g})"
            )
    for note in r["notes"]:
        print("NOTE:", note)


if __name__ == "__main__":
    main()
