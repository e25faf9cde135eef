"""Convergence study of the fixed-step RK4 integrator (swimenv.model.integrate.DEFAULT_DT).

U posture at v_o = -0.1 m/s, a small smooth travelling-wave torque u_j(t) = 1e-6 sin(40 t - 2 pi j / 17)
N m on all 17 joints, integrated for 0.1 s with fixed-step RK4 at dt = 2e-3 ... 1.25e-4 s. Errors at
t = 0.1 s against a solve_ivp DOP853 reference (rtol 1e-13, atol 1e-15), which is itself checked
against RK4 at dt = 1e-5. Prints the table and the observed order log2(e(2 dt) / e(dt)).

    python benchmarks/convergence.py
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from swimenv.model import Chain, pack_state, simulate, simulate_reference, u_posture  # noqa: E402
from swimenv.model.integrate import DEFAULT_DT  # noqa: E402

T_FINAL = 0.1
AMP, OMEGA = 1e-6, 40.0
DTS = [2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4]


def main() -> None:
    post = u_posture()
    chain = Chain(post.body)
    n = chain.n
    phase = 2 * np.pi * np.arange(n - 1) / (n - 1)

    def torque(t, y):
        return np.broadcast_to(AMP * np.sin(OMEGA * t - phase), (y.shape[0], n - 1))

    y0 = pack_state(post.eta, np.zeros(n), post.velocity)
    t0 = time.perf_counter()
    ref = simulate_reference(chain, y0, T_FINAL, torque, rtol=1e-13, atol=1e-15, t_eval=[T_FINAL])
    t_ref = time.perf_counter() - t0
    yr = ref.y[:, -1]
    th_r, v_r = yr[:n], yr[2 * n + 2:]
    dev = np.max(np.abs(th_r - post.eta))
    print(f"U posture at v_o = {post.speed} m/s, torque {AMP:g} N m at {OMEGA:g} rad/s, t = {T_FINAL} s")
    print(f"reference: solve_ivp DOP853 rtol 1e-13 ({ref.nfev} evaluations, {t_ref:.2f} s); "
          f"max|theta - eta| at t_end = {dev:.3e} rad, v = ({v_r[0]:.6e}, {v_r[1]:.3e}) m/s")
    t0 = time.perf_counter()
    fine = simulate(chain, y0, T_FINAL, 1e-5, torque, save_every=10**6).y[-1, 0]
    print(f"check: RK4 dt = 1e-5 vs reference: max theta error {np.max(np.abs(fine[:n] - th_r)):.2e} rad, "
          f"v error {np.max(np.abs(fine[2 * n + 2:] - v_r)):.2e} m/s ({time.perf_counter() - t0:.1f} s)")
    print()
    hdr = (f"{'dt [s]':>9} {'steps':>6} {'max|e_theta| [rad]':>19} {'rel. to |theta|':>16} "
           f"{'rel. to |theta-eta|':>20} {'|e_v| [m/s]':>12} {'order(theta)':>13} {'order(v)':>9}")
    print(hdr)
    print("-" * len(hdr))
    prev = None
    for dt in DTS:
        y = simulate(chain, y0, T_FINAL, dt, torque, save_every=10**6).y[-1, 0]
        e_th = np.max(np.abs(y[:n] - th_r))
        e_v = np.max(np.abs(y[2 * n + 2:] - v_r))
        if prev is None:
            o_th = o_v = "-"
        else:
            o_th = f"{np.log2(prev[0] / e_th):.2f}"
            o_v = f"{np.log2(prev[1] / e_v):.2f}"
        mark = "  <- DEFAULT_DT" if dt == DEFAULT_DT else ""
        print(f"{dt:9.3g} {round(T_FINAL / dt):6d} {e_th:19.3e} {e_th / np.max(np.abs(th_r)):16.3e} "
              f"{e_th / dev:20.3e} {e_v:12.3e} {o_th:>13} {o_v:>9}{mark}")
        prev = (e_th, e_v)


if __name__ == "__main__":
    main()
