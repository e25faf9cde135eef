"""Gain study for the expert's joint PD (docs/physics.md §7; README "Expert").

For the power gait on swimenv/Jellyfish-v0 (nonlinear and bilinear, torque mode at the default
1 ms control period), run the expert for 2 s with several (kp, kd) pairs, and without its
feedforward, and print: whether the episode diverged, the RMS tracking error of the link angles
over the second half, the mean v_x and the mean net power over the second second.

    python benchmarks/expert_gain_study.py
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import swimenv  # noqa: E402,F401
from swimenv.expert import ExpertPolicy  # noqa: E402

CASES = [
    # (kp N m/rad, kd N m s/rad, feedforward)
    (0.0, 0.0, True),
    (1e-5, 0.0, True),
    (3e-5, 0.0, True),
    (1e-5, 3e-8, True),
    (3e-5, 3e-8, True),
    (3e-5, 9e-8, True),
    (3e-5, 2e-7, True),
    (6e-5, 1.8e-7, True),
    (1e-4, 0.0, True),
    (1e-4, 3e-7, True),
    (3e-4, 9e-7, True),
    (3e-5, 9e-8, False),
    (1e-4, 3e-7, False),
]


def run(dynamics: str, kp: float, kd: float, ff: bool, seconds: float = 2.0):
    env = gym.make("swimenv/Jellyfish-v0", dynamics=dynamics, episode_seconds=seconds)
    pol = ExpertPolicy.from_env(env, kp=kp, kd=kd, feedforward=ff)
    core = env.unwrapped.core
    obs, _ = env.reset(seed=0)
    pol.reset()
    err, vx, pw = [], [], []
    while True:
        t = float(pol.clock[0])
        a, _ = pol.predict(obs)
        obs, r, term, trunc, info = env.step(a)
        if t >= seconds / 2:
            th_ref = pol.ref.at(np.array([t + core.dt]))[0][0]
            err.append(np.sqrt(np.mean((core.y[0, : core.n] - th_ref) ** 2)))
            vx.append(info["v_x"])
            pw.append(info["power"])
        if term or trunc:
            break
    if info["diverged"]:
        return f"diverged at {info['time']:.3f} s"
    return f"rms err {np.mean(err):9.2e} rad   v_x {1e3 * np.mean(vx):8.2f} mm/s   power {1e3 * np.mean(pw):7.4f} mW"


def main() -> None:
    for dyn in ("nonlinear", "bilinear"):
        print(f"\nswimenv/Jellyfish-v0, power gait, {dyn} dynamics, torque mode, 1 ms control period")
        print(f"{'kp':>8} {'kd':>8} {'ff':>4}   result")
        for kp, kd, ff in CASES:
            print(f"{kp:8.0e} {kd:8.0e} {'yes' if ff else 'no':>4}   {run(dyn, kp, kd, ff)}")


if __name__ == "__main__":
    main()
