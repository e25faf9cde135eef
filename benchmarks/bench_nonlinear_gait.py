"""Solve time of the nonlinear periodic-gait optimiser (swimenv.gait.nonlinear), one core.

n = 18 (Jellyfish, U posture), power, target -0.1 m/s, the env's rules. Measured side by side in one
run (the machine is shared, so only the ratios are meant to be compared):

* K = 1, one start (the frequency-scaled paper gait) and the three default starts;
* K = 5 from the K = 1 optimum (what ``harmonics=5`` does after its K = 1 stage), and the whole
  ``harmonics=5`` call (K = 1 stage included);
* the cost of one objective-plus-gradient evaluation (periodic solve + adjoint) for K = 1 and K = 5.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_nonlinear_gait.py [--max-iter 300]

Targets (issue 10): K = 1 <= 30 s (goal 5 s); K = 5 <= 3x the K = 1 time.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


from swimenv.gait.nonlinear import DEFAULT_STARTS, solve_nonlinear_gait  # noqa: E402
from swimenv.gait.periodic import PeriodicProblem  # noqa: E402
from swimenv.model import BodyParams, Chain, make_posture  # noqa: E402


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-iter", type=int, default=300, help="SLSQP iterations of the K = 5 search")
    a = ap.parse_args()
    post = make_posture("u", BodyParams(), -0.1)
    kw = dict(use_cache=False)
    g1, t1 = timed(lambda: solve_nonlinear_gait(post, "power", starts=("frequency-scaled",), **kw))
    g1d, t1d = timed(lambda: solve_nonlinear_gait(post, "power", starts=DEFAULT_STARTS, **kw))
    g5, t5 = timed(lambda: solve_nonlinear_gait(post, "power", harmonics=5, initial=g1, max_iter=a.max_iter, **kw))
    t5_total = t1 + t5  # harmonics=5 runs the K = 1 stage (one start here) and then the K = 5 search
    rows = [("K=1, one start", g1, t1), ("K=1, default starts", g1d, t1d), ("K=5 from the K=1 optimum", g5, t5)]
    print(f"{'solve':28s} {'seconds':>8s} {'mean cost (mW)':>15s} {'omega':>7s} {'KKT':>8s} {'start':s}")
    for name, g, t in rows:
        print(f"{name:28s} {t:8.2f} {1e3 * g.mean_cost:15.5f} {g.omega:7.2f} {g.kkt_residual:8.1e} {g.start}")
    # one evaluation (periodic Newton solve from a warm start + all functionals with adjoint gradients)
    ch = Chain(post.body)
    per_eval = {}
    for K, g in ((1, g1), (5, g5)):
        prob = PeriodicProblem(ch, post.eta, "power", harmonics=K, points=12 * K + 13)
        p = prob.join(g.joint_phasors, g.omega)
        x, _ = prob.solve(p)
        reps = 5
        t = time.perf_counter()
        for _ in range(reps):
            xx, lu = prob.solve(p, x)
            prob.functionals(p, xx, lu)
        per_eval[K] = (time.perf_counter() - t) / reps
    print(f"\none evaluation (solve + adjoint): K=1 {1e3 * per_eval[1]:.1f} ms, K=5 {1e3 * per_eval[5]:.1f} ms "
          f"(ratio {per_eval[5] / per_eval[1]:.2f})")
    print(f"K=1 solve (one start) {t1:.2f} s: target <= 30 s {'met' if t1 <= 30 else 'MISSED'}, goal <= 5 s "
          f"{'met' if t1 <= 5 else 'missed'}; default starts {t1d:.2f} s")
    print(f"K=5 (harmonics=5 call, K=1 stage included) / K=1: {t5_total / t1:.2f}x "
          f"(target <= 3x: {'met' if t5_total <= 3 * t1 else 'MISSED'})")


if __name__ == "__main__":
    main()
