"""Environment throughput of both backends (``backend="numba"``, the compiled control step, and
``"numpy"``, the reference) beside Gymnasium's MuJoCo Swimmer-v5 measured in the same run (if
``import mujoco`` works: ``pip install -e ".[bench]"``), as env-steps/s and the ratio to
Swimmer-v5; PPO training throughput (SB3 PPO with the ``baselines/ppo.yml`` hyperparameters, one
torch thread) for the torque and servo agents with both backends; the compile time of the numba
kernels in a fresh process (cold cache, then warm); and the theta_ddot solve, dense O(n^3) vs the
O(n) banded one (``swimenv.model.fast``). Prints tables; not a test.

    python benchmarks/bench_env.py [--seconds 1.0] [--ppo-steps 50000] [--quick] [--json out.json]
    python benchmarks/bench_env.py --single [--seconds 10]   # issue 19: the single env vs Swimmer-v5 only

``--single`` times the path rl-zoo and most users take, ``gym.make("swimenv/Jellyfish-v0")`` in
torque mode stepped one call at a time, against ``gym.make("Swimmer-v5")`` in alternating bursts,
and prints where a step goes; ``--make-large`` times ``gym.make("swimenv/Leech-v0", n_links=100)`` +
reset in fresh processes (numba cache cold, then warm).

Each of our env steps is one control period of the 18-link body (1 ms and one 1 ms RK4 step in
torque mode, 5 ms and twenty 0.25 ms RK4 steps in servo mode: the env defaults); a Swimmer-v5
step is 40 ms of a 3-link body.
Each row times the numba env, the numpy env and Swimmer-v5 in alternating bursts (5 rounds), so a
shared machine's changing load weighs alike on the three and the ratios are measured side by side.
Actions are zero (the body coasts; no resets during the timing), so the env numbers are the cost of
the physics plus the env bookkeeping, not of a policy. PPO training counts env steps per wall
second of ``model.learn`` (rollouts, policy inference and updates; no evaluation callback), the two
backends' models trained in alternating one-rollout chunks.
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


def make_single(env_id, **kw):
    """(step function, bodies per step, control period) of a single env under zero actions."""
    env = gym.make(env_id, episode_seconds=1e4, **kw)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    return (lambda: env.step(a)), 1, env.unwrapped.dt


def make_vector(env_id, N, **kw):
    envs = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", episode_seconds=1e4, **kw)
    envs.reset(seed=0)
    a = np.zeros(envs.action_space.shape, dtype=np.float32)
    return (lambda: envs.step(a)), N, envs.unwrapped.dt


def make_mujoco():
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

    return step, 1, env.unwrapped.dt


def interleaved(entries, seconds, rounds=5) -> list[dict]:
    """Time the (step, bodies, dt) entries in alternating bursts of seconds / rounds each, so that
    the load of a shared machine varies alike for all of them; env-steps/s over all bursts."""
    tot = [[0.0, 0] for _ in entries]
    for _ in range(rounds):
        for k, (step, _, _) in enumerate(entries):
            per, m = time_loop(step, seconds / rounds)
            tot[k][0] += per * m
            tot[k][1] += m
    return [{"steps_per_s": N * m / t, "sim_s_per_s": N * dt * m / t} for (t, m), (_, N, dt) in zip(tot, entries)]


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


def bench_ppo(mode: str, steps: int, env_id: str) -> list[dict]:
    """SB3 PPO training env-steps/s with the baselines' hyperparameters for ``mode``, one model per
    backend, trained in alternating chunks of one rollout each (so both see the same machine load)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from swimenv.rl.config import load_hyperparams
    from swimenv.rl.vec_adapter import make_sb3_vec_env

    torch.set_num_threads(1)
    hp = load_hyperparams(env_id, mode)
    models = {}
    for backend in ("numba", "numpy"):
        venv = make_sb3_vec_env(env_id, num_envs=hp.n_envs, seed=0, **dict(hp.env_kwargs, backend=backend))
        if hp.normalize:
            venv = VecNormalize(venv, **hp.normalize_kwargs)
        models[backend] = PPO(hp.policy, venv, seed=0, verbose=0, device="cpu",
                              policy_kwargs=hp.resolved_policy_kwargs(), **hp.resolved_algo_kwargs())
    chunk = models["numba"].n_steps * hp.n_envs
    spent = {b: 0.0 for b in models}
    while min(m.num_timesteps for m in models.values()) < steps:
        for b, model in models.items():
            t0 = time.perf_counter()
            model.learn(total_timesteps=chunk, reset_num_timesteps=False)
            spent[b] += time.perf_counter() - t0
    return [{"mode": mode, "backend": b, "timesteps": int(m.num_timesteps), "seconds": spent[b],
             "steps_per_s": m.num_timesteps / spent[b], "n_envs": hp.n_envs} for b, m in models.items()]


def single_breakdown(env_id: str, seconds: float) -> dict:
    """Where a single numba env step goes (torque mode, zero actions), microseconds per call: the
    whole ``env.step`` through Gymnasium's wrappers, the unwrapped env's, ``SwimmerCore.step``, its
    kernel call (the RK4 substep), its compiled bookkeeping (self-contact, speed average, distance,
    heading, reward, episode end), the observation and the action validation, timed in alternating
    bursts."""
    from swimenv.envs.swimmer import validate_actions

    env = gym.make(env_id, episode_seconds=1e4)
    env.reset(seed=0)
    un = env.unwrapped
    core = un.core
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    a2 = np.zeros((1, core.l))
    alive = np.ones(1, dtype=bool)
    no = np.zeros(1, dtype=bool)
    cr = np.zeros(1)
    rngs = [un.np_random]
    parts = {"env.step": lambda: env.step(a), "unwrapped step": lambda: un.step(a), "core.step": lambda: core.step(a2),
             "kernel": lambda: core._kernel(core.y, a2, alive, core.prev_u, core.prev_u_valid),
             "bookkeeping": lambda: core._finish(core.y, core.y, alive, no, cr),
             "observe": lambda: core.observe(rngs),
             "validate": lambda: validate_actions(a, (core.l,))}
    res = interleaved([(f, 1, 1.0) for f in parts.values()], seconds)
    return {k: 1e6 / r["steps_per_s"] for k, r in zip(parts, res)}


def print_single_breakdown(sg: dict) -> None:
    tot = sg["env.step"]
    reward = sg["core.step"] - sg["kernel"] - sg["bookkeeping"]
    wrappers = tot - sg["unwrapped step"]
    rest = sg["unwrapped step"] - sg["core.step"] - sg["observe"] - sg["validate"]
    print(f"single env: env.step {tot:.1f} us = kernel {sg['kernel']:.1f} ({sg['kernel'] / tot:.0%}) + compiled "
          f"bookkeeping and reward {sg['bookkeeping']:.1f} ({sg['bookkeeping'] / tot:.0%}) + the rest of core.step "
          f"(state updates, info arrays) {reward:.1f} ({reward / tot:.0%}) + observe {sg['observe']:.1f} "
          f"({sg['observe'] / tot:.0%}) + validation {sg['validate']:.1f} ({sg['validate'] / tot:.0%}) + the env's "
          f"info dict and the rest {rest:.1f} ({rest / tot:.0%}) + Gymnasium's wrappers {wrappers:.1f} "
          f"({wrappers / tot:.0%})")


def bench_single(seconds: float, rounds: int = 10) -> dict:
    """The single env (``gym.make(env_id)``, torque mode, numba, one step per call) against
    Swimmer-v5 in ``rounds`` alternating bursts: env-steps/s and the ratio."""
    mj = make_mujoco()
    if mj is None:
        raise SystemExit("--single needs MuJoCo: pip install 'gymnasium[mujoco]'")
    ours = make_single("swimenv/Jellyfish-v0")
    t = interleaved([ours, mj], seconds, rounds=rounds)
    return {"jellyfish_steps_per_s": t[0]["steps_per_s"], "swimmer_v5_steps_per_s": t[1]["steps_per_s"],
            "ratio": t[0]["steps_per_s"] / t[1]["steps_per_s"], "seconds": seconds, "rounds": rounds}


_MAKE_LARGE_SNIPPET = """
import time
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np, gymnasium as gym, swimenv
t1, c1 = time.perf_counter(), time.process_time()
env = gym.make("swimenv/Leech-v0", n_links=100)
env.reset(seed=0)
t2, c2 = time.perf_counter(), time.process_time()
env.step(np.zeros(env.action_space.shape))
t3, c3 = time.perf_counter(), time.process_time()
print(t1 - t0, t2 - t1, c2 - c1, t3 - t2, c3 - c2)
"""


def bench_make_large() -> dict:
    """``gym.make("swimenv/Leech-v0", n_links=100)`` + reset, then the first step, in a fresh process,
    numba cache cold (an empty NUMBA_CACHE_DIR) and warm: wall and CPU seconds."""
    import subprocess
    import sys
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for label in ("cold", "warm"):
            res = subprocess.run([sys.executable, "-c", _MAKE_LARGE_SNIPPET], env=env, capture_output=True, text=True,
                                 check=True)
            imp, mk, mk_cpu, st, st_cpu = (float(x) for x in res.stdout.split())
            out[label] = {"import_s": imp, "make_reset_s": mk, "make_reset_cpu_s": mk_cpu, "first_step_s": st,
                          "first_step_cpu_s": st_cpu}
    return out


def bench_breakdown(env_id: str, seconds: float) -> dict:
    """Where a numba env step goes (torque mode, zero actions, microseconds): the single env's
    (:func:`single_breakdown`); per body at N = 256 the env step, the kernel and the self-contact
    check; and one state derivative per body (compiled, blocks of 8)."""
    from swimenv.model import compiled as cm

    out = {"single_us": single_breakdown(env_id, seconds)}
    N = 256
    envs = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", episode_seconds=1e4)
    envs.reset(seed=0)
    vc = envs.unwrapped.core
    A = np.zeros((N, vc.l), dtype=np.float32)
    AN = np.zeros((N, vc.l))
    aliveN = np.ones(N, dtype=bool)
    th = vc.y[:, :vc.n].copy()
    vparts = {"env step": lambda: envs.step(A),
              "kernel": lambda: vc._kernel(vc.y, AN, aliveN, vc.prev_u, vc.prev_u_valid),
              "self-contact check": lambda: vc._min_clearance(th)}
    res = interleaved([(f, 1, 1.0) for f in vparts.values()], seconds)
    out["vector256_us_per_body"] = {k: 1e6 / r["steps_per_s"] / N for k, r in zip(vparts, res)}
    m, ch = vc.model, vc.chain
    vec = cm.pack_chain(ch, m.posture.eta)
    z = (np.zeros((5, 1, 1)), np.zeros((2, 2, 1)), np.zeros((2, 2, 1, 1)), np.zeros((1, 2)), np.zeros((2, 2)))
    act = np.asarray(ch.body.actuated, dtype=np.int64)
    rng = np.random.default_rng(0)
    y = vc.y + np.concatenate([0.05 * rng.standard_normal((N, ch.n)), rng.standard_normal((N, ch.n)),
                               np.zeros((N, 4))], axis=1)
    u = np.zeros((N, vc.l))
    per, _ = time_loop(lambda: cm.derivative(y, u, vec, *z, act, 0, ch.mass), seconds)
    out["derivative_us_per_body"] = 1e6 * per / N
    return out


_COMPILE_SNIPPET = """
import time
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np, gymnasium as gym, swimenv
t1, c1 = time.perf_counter(), time.process_time()
env = gym.make("swimenv/Jellyfish-v0")
env.reset(seed=0)
env.step(np.zeros(env.action_space.shape))
t2, c2 = time.perf_counter(), time.process_time()
print(t1 - t0, t2 - t1, c2 - c1)
"""


def bench_compile() -> dict:
    """First env creation (gym.make + reset + one step) in a fresh process, numba cache cold and warm.

    The cold run points NUMBA_CACHE_DIR at an empty directory (the repository's ``__pycache__`` is
    left alone); the warm run reuses it.
    """
    import subprocess
    import sys
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for label in ("cold", "warm"):
            res = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True, text=True,
                                 check=True)
            imp, first, cpu = (float(x) for x in res.stdout.split())
            out[label] = {"import_s": imp, "first_env_s": first, "first_env_cpu_s": cpu}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=1.0, help="timing loop length per entry")
    p.add_argument("--env", default="swimenv/Jellyfish-v0")
    p.add_argument("--ppo-steps", type=int, default=50_000, help="PPO training budget per run (0: skip)")
    p.add_argument("--quick", action="store_true", help="0.3 s timing loops, 10k PPO steps")
    p.add_argument("--json", default=None)
    p.add_argument("--single", action="store_true", help="only the single env vs Swimmer-v5 (and its breakdown)")
    p.add_argument("--make-large", action="store_true", help="only gym.make(Leech, n_links=100) + reset, cold/warm")
    a = p.parse_args(argv)
    if a.single:
        r = bench_single(a.seconds)
        print(f"# single env, torque, numba, one step per call, {r['rounds']} alternating bursts of "
              f"{a.seconds / r['rounds']:.2f} s each\n")
        print(f"swimenv/Jellyfish-v0 {r['jellyfish_steps_per_s']:,.0f} steps/s, Swimmer-v5 "
              f"{r['swimmer_v5_steps_per_s']:,.0f} steps/s: ratio {r['ratio']:.2f}")
        r["breakdown_us"] = sg = single_breakdown("swimenv/Jellyfish-v0", a.seconds / 2)
        print_single_breakdown(sg)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(r, fh, indent=1)
        return 0
    if a.make_large:
        r = bench_make_large()
        print("| numba cache | imports (s) | make + reset, wall (s) | make + reset, CPU (s) | first step, wall (s) | "
              "first step, CPU (s) |")
        print("|---|---|---|---|---|---|")
        for label, x in r.items():
            print(f"| {label} | {x['import_s']:.2f} | {x['make_reset_s']:.2f} | {x['make_reset_cpu_s']:.2f} | "
                  f"{x['first_step_s']:.2f} | {x['first_step_cpu_s']:.2f} |")
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(r, fh, indent=1)
        return 0
    if a.quick:
        a.seconds, a.ppo_steps = min(a.seconds, 0.3), min(a.ppo_steps, 10_000)
    kw = _env_kwargs()
    res: dict = {"env": a.env, "rows": [], "ppo": []}
    print(f"# env throughput, one core (OPENBLAS_NUM_THREADS=1), {a.env}, zero actions\n", flush=True)
    mj = make_mujoco()
    cases = [("torque", "single", 1), ("torque", "vector", 16), ("torque", "vector", 256), ("servo", "single", 1),
             ("servo", "vector", 256)]
    refs = []
    for mode, kind, N in cases:  # each row: numba, numpy and Swimmer-v5 timed in alternating bursts
        entries = []
        for backend in ("numba", "numpy"):
            if kind == "single":
                entries.append(make_single(a.env, action_mode=mode, backend=backend, **kw))
            else:
                entries.append(make_vector(a.env, N, action_mode=mode, backend=backend, **kw))
        if mj:
            entries.append(mj)
        timed = interleaved(entries, a.seconds)
        ref = timed[2]["steps_per_s"] if mj else None
        refs.append(ref)
        for backend, r in zip(("numba", "numpy"), timed[:2]):
            res["rows"].append({"kind": kind, "mode": mode, "N": N, "backend": backend, **r,
                                "ratio_swimmer_v5": r["steps_per_s"] / ref if ref else None,
                                "swimmer_v5_steps_per_s": ref})
    res["mujoco_swimmer_v5"] = {"steps_per_s_per_row": refs, "dt": mj[2]} if mj else None
    print("| env | mode | N | numba env-steps/s | vs Swimmer-v5 | numpy env-steps/s | vs Swimmer-v5 | numba / numpy | "
          "Swimmer-v5 steps/s (same bursts) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = res["rows"]
    for k in range(0, len(rows), 2):
        rc, rn = rows[k], rows[k + 1]

        def ratio(r):
            return f"{r['ratio_swimmer_v5']:.2f}" if r["ratio_swimmer_v5"] else "n/a"

        sw = f"{rc['swimmer_v5_steps_per_s']:,.0f}" if rc["swimmer_v5_steps_per_s"] else "n/a"
        print(f"| swimenv {rc['kind']} | {rc['mode']} | {rc['N']} | {rc['steps_per_s']:,.0f} | {ratio(rc)} | "
              f"{rn['steps_per_s']:,.0f} | {ratio(rn)} | {rc['steps_per_s'] / rn['steps_per_s']:.1f} | {sw} |",
              flush=True)
    if a.ppo_steps > 0:
        print(f"\n# PPO training (SB3, baselines/ppo.yml, torch 1 thread, {a.ppo_steps:,} steps), env-steps/s\n")
        print("| agent | n_envs | numba | numpy | numba / numpy |")
        print("|---|---|---|---|---|")
        for mode in ("torque", "servo"):
            pair = bench_ppo(mode, a.ppo_steps, a.env)
            res["ppo"] += pair
            print(f"| {mode} | {pair[0]['n_envs']} | {pair[0]['steps_per_s']:,.0f} | {pair[1]['steps_per_s']:,.0f} | "
                  f"{pair[0]['steps_per_s'] / pair[1]['steps_per_s']:.2f} |", flush=True)
    print("\n# where a numba step goes (torque mode), microseconds\n")
    res["breakdown"] = bd = bench_breakdown(a.env, a.seconds)
    print_single_breakdown(bd["single_us"])
    vb = bd["vector256_us_per_body"]
    print("vector env N=256, per body: " + ", ".join(f"{k} {v:.2f}" for k, v in vb.items()))
    print(f"one state derivative of eq. (1), compiled, per body (N=256): {bd['derivative_us_per_body']:.2f}")
    print("\n# numba compile time: first gym.make + reset + step in a fresh process (after the imports)\n")
    res["compile"] = cp = bench_compile()
    print("| numba cache | imports, wall (s) | first env, wall (s) | first env, CPU time of the process (s) |")
    print("|---|---|---|---|")
    for label in ("cold", "warm"):
        print(f"| {label} | {cp[label]['import_s']:.2f} | {cp[label]['first_env_s']:.2f} | "
              f"{cp[label]['first_env_cpu_s']:.2f} |")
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
