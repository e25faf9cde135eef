"""Benchmark of the optimal-gait solver (sweep + refinement + Pareto bisection), one core.

Prints the time of one full solve per cost at n = 18 (bilinearisation excluded, cache off) and its
growth with the number of links n = 10 ... 100 (straight posture, which is a nominal posture for
any n and has no springs, K = 0; power, bending-rate and torque-rate costs; each cell gives the
best time and the optimal omega). The U posture admits positive springs only for n ~ 18-30, so the
growth study uses the straight chain.

Run: ``python benchmarks/bench_solver.py [--repeat R]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, before numpy is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import time

import numpy as np

from swimenv.gait import solve_gait
from swimenv.gait.solver import _as_bilinear
from swimenv.model import BodyParams, straight_posture, u_posture


def time_solve(bm, cost: str, repeat: int) -> tuple[float, float, object]:
    """Best and median wall time (s) of ``repeat`` uncached solves."""
    ts = []
    sol = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        sol = solve_gait(bm, cost, use_cache=False)
        ts.append(time.perf_counter() - t0)
    return min(ts), float(np.median(ts)), sol


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="solves per entry (best and median reported)")
    ap.add_argument("--sizes", default="10,18,30,50,75,100", help="link counts of the growth table")
    args = ap.parse_args()

    bm = _as_bilinear(u_posture())
    solve_gait(bm, "power", use_cache=False)  # warm-up (imports, LAPACK initialisation)
    print("Full solve at n = 18, U posture, v_x = -0.1 m/s, ||theta_hat||^2 <= 10 (one core)")
    print(f"{'cost':<14} {'best ms':>8} {'median ms':>10} {'omega':>9} {'1 - beta':>10}")
    for cost in ("power", "bending_rate", "torque_rate"):
        best, med, s = time_solve(bm, cost, args.repeat)
        print(f"{cost:<14} {1e3 * best:>8.1f} {1e3 * med:>10.1f} {s.omega:>9.3f} {s.one_minus_beta:>10.3e}")
    for cost in ("power", "torque_rate"):
        t0 = time.perf_counter()
        solve_gait(bm, cost, symmetric=True, use_cache=False)
        print(f"{cost + ' (sym)':<14} {1e3 * (time.perf_counter() - t0):>8.1f}")

    print()
    print("Growth with n (straight posture, v_x = -0.1 m/s, ||theta_hat||^2 <= 10; best ms @ omega rad/s)")
    costs = ("power", "bending_rate", "torque_rate")
    print(f"{'n':>4} " + " ".join(f"{c:>22}" for c in costs) + f" {'bilinearize ms':>15}")
    for n in (int(x) for x in args.sizes.split(",")):
        post = straight_posture(BodyParams(n_links=n))
        t0 = time.perf_counter()
        bmn = _as_bilinear(post)
        tb = time.perf_counter() - t0
        r = max(2, args.repeat // 3) if n <= 50 else 1
        cells = []
        for cost in costs:
            try:
                best, _, s = time_solve(bmn, cost, r)
                cells.append(f"{1e3 * best:.1f} @ {s.omega:.2f}")
            except ValueError as exc:  # report, do not hide, a failed solve
                cells.append(f"failed ({type(exc).__name__})")
        print(" ".join([f"{n:>4}"] + [f"{c:>22}" for c in cells]) + f" {1e3 * tb:>15.1f}", flush=True)

if __name__ == "__main__":
    main()
