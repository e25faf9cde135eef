"""Environment throughput: env-steps/s of the single env and the native vector env (N = 1, 16,
256, 1024) on one core, beside Gymnasium's MuJoCo Swimmer-v5 measured in the same run (if
``import mujoco`` works: ``pip install -e ".[bench]"``), with the ratio, and as simulated seconds
per wall-clock second. Also: the theta_ddot solve, dense O(n^3) vs the O(n) banded one
(``swimenv.model.fast``), per body at n = 18 and n = 100. Prints tables; not a test.

    python benchmarks/bench_env.py [--seconds 1.0] [--json out.json]

Each of our env steps is one control period of the 18-link body (1 ms and one 1 ms RK4 step in
torque mode, 5 ms and twenty 0.25 ms RK4 steps in servo mode: the env defaults); a Swimmer-v5
step is 40 ms of a 3-link body.
Actions are zero (the body coasts; no resets during the timing), so the numbers are the cost of the
physics plus the env bookkeeping, not of a policy.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import swimenv  # noqa: E402,F401
from swimenv.model import BodyParams, Chain, u_posture  # noqa: E402


def _env_kwargs() -> dict:
    try:  # the real defaults when the solver exists; the physics cost does not depend on them
        import swimenv.gait  # noqa: F401
        from swimenv.gait import solve_gait  # noqa: F401

        return {}
    except ImportError:  # pragma: no cover
        return {"c_ref": 1e-3, "gait_omega": 39.7, "torque_limit": 1.5e-4}


def time_loop(step, min_time: float) -> tuple[float, int]:
    step()
    k, t0 = 0, time.perf_counter()
    while True:
        step()
        k += 1
        el = time.perf_counter() - t0
        if el >= min_time:
            return el / k, k


def bench_single(env_id, seconds, **kw) -> dict:
    env = gym.make(env_id, episode_seconds=1e6, **kw)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    per, _ = time_loop(lambda: env.step(a), seconds)
    dt = env.unwrapped.dt
    return {"steps_per_s": 1 / per, "sim_s_per_s": dt / per}


def bench_vector(env_id, N, seconds, **kw) -> dict:
    envs = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", episode_seconds=1e6, **kw)
    envs.reset(seed=0)
    a = np.zeros(envs.action_space.shape, dtype=np.float32)
    per, _ = time_loop(lambda: envs.step(a), seconds)
    dt = envs.unwrapped.dt
    return {"steps_per_s": N / per, "sim_s_per_s": N * dt / per}


def bench_mujoco(seconds) -> dict | None:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return None
    env = gym.make("Swimmer-v5")
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)

    def step():
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()

    per, _ = time_loop(step, seconds)
    return {"steps_per_s": 1 / per, "sim_s_per_s": env.unwrapped.dt / per, "dt": env.unwrapped.dt}


def bench_solve(seconds) -> list[dict]:
    from swimenv.model.fast import accelerations_fast

    rows = []
    for n in (18, 100):
        p = u_posture(BodyParams(n_links=n))
        ch = Chain(p.body)
        for N in (1, 256):
            rng = np.random.default_rng(0)
            th = p.eta + 0.1 * rng.standard_normal((N, n))
            dth = rng.standard_normal((N, n))
            v = np.tile(p.velocity, (N, 1))
            u = np.zeros((N, n - 1))
            args = (th, dth, v, u)
            dense, _ = time_loop(lambda a=args, c=ch: c.accelerations(*a), seconds / 4)
            fast, _ = time_loop(lambda a=args, c=ch: accelerations_fast(c, *a), seconds / 4)
            rows.append({"n": n, "N": N, "dense_us_per_body": 1e6 * dense / N, "fast_us_per_body": 1e6 * fast / N})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=1.0, help="timing loop length per entry")
    p.add_argument("--env", default="swimenv/Jellyfish-v0")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    kw = _env_kwargs()
    res: dict = {"env": a.env, "rows": []}
    mj = bench_mujoco(a.seconds)
    res["mujoco_swimmer_v5"] = mj
    ref = mj["steps_per_s"] if mj else None
    print(f"# env throughput, one core (OPENBLAS_NUM_THREADS=1), {a.env}\n")
    print("| env | mode | N | env-steps/s | ratio to Swimmer-v5 | simulated s / wall s |")
    print("|-----|------|---|-------------|---------------------|----------------------|")
    if mj:
        print(f"| MuJoCo Swimmer-v5 (3 links, dt {mj['dt'] * 1e3:.0f} ms) | - | 1 | {mj['steps_per_s']:,.0f} | 1.00 | "
              f"{mj['sim_s_per_s']:,.0f} |")
    for mode in ("torque", "servo"):
        rows = [("single", 1, bench_single(a.env, a.seconds, action_mode=mode, **kw))]
        for N in (1, 16, 256, 1024):
            rows.append(("vector", N, bench_vector(a.env, N, a.seconds, action_mode=mode, **kw)))
        for kind, N, r in rows:
            ratio = f"{r['steps_per_s'] / ref:.2f}" if ref else "n/a"
            print(f"| swimenv {kind} | {mode} | {N} | {r['steps_per_s']:,.0f} | {ratio} | {r['sim_s_per_s']:.2f} |",
                  flush=True)
            res["rows"].append({"kind": kind, "mode": mode, "N": N, **r})
    print("\n# theta_ddot solve per body (accelerations incl. fluid and Coriolis terms), microseconds\n")
    print("| n | N | dense O(n^3) | banded O(n) | speed-up |")
    print("|---|---|--------------|-------------|----------|")
    res["solve"] = bench_solve(a.seconds)
    for r in res["solve"]:
        print(f"| {r['n']} | {r['N']} | {r['dense_us_per_body']:.2f} | {r['fast_us_per_body']:.2f} | "
              f"{r['dense_us_per_body'] / r['fast_us_per_body']:.2f} |")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
