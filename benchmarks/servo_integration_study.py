"""How short must the RK4 step be in servo mode? The servo's fast loop against policies that jump.

The servo (``action_mode="servo"``) runs a joint PD inside the integrator. Its closed loop has a
fast, overdamped mode; the expert's smooth set points hardly excite it, but a policy that moves
its set points in steps every control period (as PPO's do) does. This study prints

1. the fastest eigenvalue of the servo-held body (linearised about the nominal posture, central
   differences of the env's own right-hand side) and of the torque-mode body, with lambda * h for
   the RK4 steps tried;
2. mean power, bending rate and v_x over 0.2 s of seeded bang-bang set points (0.3 of the servo
   range, power gait; 0.1 for the bending-rate gait, whose range is wider) against the number of
   RK4 substeps per 5 ms control period;
3. with ``--policy DIR`` (a trained servo run directory, repeatable): that policy's evaluation
   (2 episodes) against the substeps.

    python benchmarks/servo_integration_study.py [--policy experiments/runs/.../servo/seed1]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import swimenv  # noqa: E402,F401

ENV_ID = "swimenv/Jellyfish-v0"
SUBSTEPS = (5, 10, 20, 40, 80)


def fastest_eigenvalue(dynamics: str, mode: str) -> complex:
    env = gym.make(ENV_ID, dynamics=dynamics, action_mode=mode)
    env.reset(seed=0)
    core = env.unwrapped.core
    y0 = core.y[:1].copy()
    sp = core.phi_eta_a[:1] if mode == "servo" else None
    u0 = np.zeros((1, core.l))

    def f(y):
        return core._deriv(y, core._servo(y, sp) if mode == "servo" else u0)

    m = y0.shape[1]
    jac = np.zeros((m, m))
    eps = 1e-7
    for k in range(m):
        e = np.zeros((1, m))
        e[0, k] = eps
        jac[:, k] = (f(y0 + e) - f(y0 - e))[0] / (2 * eps)
    lam = np.linalg.eigvals(jac)
    return complex(lam[np.argmax(np.abs(lam))])


def chatter(dynamics: str, substeps: int, cost: str, amp: float, steps: int = 40) -> tuple[float, float, float]:
    env = gym.make(ENV_ID, dynamics=dynamics, action_mode="servo", cost=cost, substeps=substeps)
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    p, c, v = [], [], []
    for _ in range(steps):
        _, _, term, _, info = env.step((amp * np.sign(rng.standard_normal(17))).astype(np.float32))
        if term:
            return float("nan"), float("nan"), float("nan")
        p.append(info["power"])
        c.append(info["cost_rate"])
        v.append(info["v_x"])
    return float(np.mean(p)), float(np.mean(c)), float(np.mean(v))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", default=[], help="trained servo run directory (repeatable)")
    a = ap.parse_args(argv)
    print("1. fastest eigenvalue of the held body (U posture, Jellyfish)")
    for dyn in ("bilinear", "nonlinear"):
        for mode in ("servo", "torque"):
            lam = fastest_eigenvalue(dyn, mode)
            hs = "  ".join(f"h={5 / s:.3g} ms: {abs(lam) * 5e-3 / s:.2f}" for s in SUBSTEPS)
            print(f"   {dyn:9s} {mode:6s} lambda = {lam.real:9.4g} {lam.imag:+.3g}j 1/s   |lambda h|  {hs}")
    print("\n2. seeded bang-bang servo set points, 0.2 s (5 ms control period)")
    print(f"   {'dynamics':9s} {'substeps':>8s} {'h (ms)':>7s} {'power (mW)':>11s} {'bend (rad²/s²)':>15s} "
          f"{'v_x (mm/s)':>10s}")
    for dyn in ("bilinear", "nonlinear"):
        for s in SUBSTEPS:
            p, _, v = chatter(dyn, s, "power", 0.3)
            _, b, _ = chatter(dyn, s, "bending_rate", 0.1)
            print(f"   {dyn:9s} {s:8d} {5 / s:7.3g} {1e3 * p:11.4f} {b:15.5g} {1e3 * v:10.3f}")
    if a.policy:
        from swimenv.rl.evaluate import evaluate_policy_spec

        print("\n3. trained servo policies, 2 evaluation episodes")
        for run in a.policy:
            for s in SUBSTEPS:
                e = evaluate_policy_spec(run, episodes=2, seed=1000, env_overrides={"substeps": s})
                print(f"   {run.split('runs/')[-1]:45s} substeps {s:3d}: mean cost {e['mean_cost']:.5g}  "
                      f"P+ {1e3 * e['positive_power']:.4f} mW  v_x {1e3 * e['v_x']:.2f} mm/s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
