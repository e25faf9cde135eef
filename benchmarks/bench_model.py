"""Model benchmarks: cost of one acceleration evaluation (eq. 1) and one RK4 step per env, and how
the dense theta_ddot solve grows with the number of links n. Prints tables; not a test.

    python benchmarks/bench_model.py

Single-threaded BLAS (OPENBLAS_NUM_THREADS=1) so the numbers are per core. Each entry is the best
of 5 repeats of a loop that runs for ~0.1 s.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402

from swimenv.model import BodyParams, Chain, pack_state, rk4_step, u_posture  # noqa: E402
from swimenv.model.integrate import DEFAULT_DT  # noqa: E402

try:  # optional O(n) solver (swimenv/model/fast.py)
    from swimenv.model.fast import accelerations_fast  # noqa: E402
except ImportError:  # pragma: no cover
    accelerations_fast = None


def best_time(fn, min_time=0.1, repeats=5) -> float:
    """Seconds per call, best of ``repeats`` loops of at least ``min_time``."""
    fn()
    k = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(k):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_time:
            break
        k *= 2
    best = dt / k
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        for _ in range(k):
            fn()
        best = min(best, (time.perf_counter() - t0) / k)
    return best


def states(chain: Chain, N: int, eta, speed=-0.1, seed=0):
    rng = np.random.default_rng(seed)
    n = chain.n
    theta = eta + 0.1 * rng.standard_normal((N, n))
    dtheta = rng.standard_normal((N, n))
    v = np.tile([speed, 0.0], (N, 1)) + 0.01 * rng.standard_normal((N, 2))
    u = 1e-6 * rng.standard_normal((N, chain.body.n_actuated))
    return theta, dtheta, v, u


def main() -> None:
    print(f"numpy {np.__version__}, OPENBLAS_NUM_THREADS=1, RK4 dt = {DEFAULT_DT} s")
    post = u_posture()
    chain = Chain(post.body)
    print("\nn = 18 (U posture body), microseconds per env")
    print(f"{'N':>6} {'accelerations':>14} {'RK4 step':>10} {'batch gain':>11}")
    rk1 = None
    for N in (1, 64, 1024):
        th, dth, v, u = states(chain, N, post.eta)
        y = pack_state(th, dth, v)
        t_acc = best_time(lambda: chain.accelerations(th, dth, v, u))
        t_rk = best_time(lambda: rk4_step(chain, y, DEFAULT_DT, u))
        rk1 = t_rk if rk1 is None else rk1
        print(f"{N:6d} {1e6 * t_acc / N:14.2f} {1e6 * t_rk / N:10.2f} {rk1 / (t_rk / N):10.1f}x")

    print("\nGrowth with n (batch N = 64), microseconds per env")
    hdr = f"{'n':>5} {'accelerations':>14} {'mass_matrix':>12} {'dense solve':>12} {'solve share':>12}"
    if accelerations_fast is not None:
        hdr += f" {'O(n) accel':>11} {'speed-up':>9} {'max rel diff':>13}"
    print(hdr)
    N = 64
    for n in (10, 18, 50, 100):
        body = BodyParams(n_links=n)
        ch = Chain(body)
        eta = np.linspace(np.pi - 0.068, 0.068, n)
        th, dth, v, u = states(ch, N, eta)
        Jt = ch.mass_matrix(th)
        rhs = np.random.default_rng(1).standard_normal((N, n, 1))
        t_acc = best_time(lambda: ch.accelerations(th, dth, v, u))
        t_mm = best_time(lambda: ch.mass_matrix(th))
        t_sol = best_time(lambda: np.linalg.solve(Jt, rhs))
        line = (f"{n:5d} {1e6 * t_acc / N:14.2f} {1e6 * t_mm / N:12.2f} {1e6 * t_sol / N:12.2f} "
                f"{100 * t_sol / t_acc:11.0f}%")
        if accelerations_fast is not None:
            t_fast = best_time(lambda: accelerations_fast(ch, th, dth, v, u))
            a_d, _ = ch.accelerations(th, dth, v, u)
            a_f, _ = accelerations_fast(ch, th, dth, v, u)
            diff = np.max(np.abs(a_f - a_d)) / np.max(np.abs(a_d))
            line += f" {1e6 * t_fast / N:11.2f} {t_acc / t_fast:8.2f}x {diff:13.1e}"
        print(line)


if __name__ == "__main__":
    main()
