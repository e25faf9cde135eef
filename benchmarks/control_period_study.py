"""Control-period study: which control period / RK4 substeps let the tracking expert hold the
optimal gait through the env's own action interface? (Chooses the env defaults; not a test.)

    OPENBLAS_NUM_THREADS=1 python benchmarks/control_period_study.py [--env swimenv/Jellyfish-v0]
        [--cost power] [--seconds 2] [--json out.json]

The body is open-loop unstable about the nominal posture (docs/physics.md §5), so a torque held
over a control period dt with the feedback computed only once per period must be refreshed faster
than the instability grows. For each setting the expert (:class:`swimenv.expert.ExpertPolicy`:
inverse-dynamics feedforward along theta*(t) at the measured velocity + joint PD, kp = 3e-5 N m/rad,
kd = 9e-8 N m s/rad; in servo mode the same law as the servo's set point) drives the *nonlinear*
env for ``--seconds`` from the default start (nominal posture at v_o, seeded noise), and we report:

* ``diverged``: whether the episode terminated (and when);
* ``track_rms`` / ``track_max``: RMS and max over t >= 0.5 s of the joint-angle tracking error
  |phi - phi*(t)| (rad, over all joints);
* ``v_x``: mean velocity over the whole gait periods in the second half (mm/s);
* ``power`` / ``positive_power``: mean net and positive joint power over the same window (mW);
* ``reward``: mean reward per step; ``wall``: wall-clock seconds of the run.

Rows: torque mode at dt in {0.5, 1, 2, 5} ms with 0.5 ms RK4 substeps (0.25 ms at 0.5 ms), an
integration check at dt = 1 ms with 1, 2, 4, 8 substeps, servo mode at dt in {2, 5, 10} ms (0.5 ms
substeps) and at 5 ms with 1 ms and 0.25 ms substeps, and the reward of zero and random actions
for scale.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import swimenv  # noqa: E402,F401


def run(env_id: str, cost: str, seconds: float, *, policy: str = "expert", seed: int = 0, **kw) -> dict:
    env = gym.make(env_id, cost=cost, episode_seconds=seconds, **kw)
    u = env.unwrapped
    core = u.core
    n = core.n
    obs, info = env.reset(seed=seed)
    expert = None
    if policy == "expert":
        from swimenv.expert import ExpertPolicy

        expert = ExpertPolicy.from_env(env)
        expert.reset()
    rng = np.random.default_rng(seed)
    B = core.chain.B
    ts, errs, com, rews, pw, ppw = [], [], [], [], [], []
    t0 = time.perf_counter()
    diverged_at = None
    steps = 0
    while True:
        if expert is not None:
            a, _ = expert.predict(obs)
        elif policy == "zero":
            a = np.zeros(core.l, dtype=np.float32)
        else:
            a = rng.uniform(-1, 1, core.l).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        steps += 1
        t = info["time"]
        y = core.y[0]
        if expert is not None:
            th_r, _, _ = expert.ref.at(np.array([t]))
            errs.append(np.abs((y[:n] - th_r[0]) @ B))
        ts.append(t)
        com.append(y[2 * n:2 * n + 2].copy())
        rews.append(r)
        pw.append(info["power"])
        ppw.append(info["positive_power"])
        if term:
            diverged_at = t
            break
        if trunc:
            break
    wall = time.perf_counter() - t0
    ts = np.asarray(ts)
    out = {"policy": policy, "action_mode": u.config.action_mode, "control_dt_ms": 1e3 * u.config.control_dt,
           "substeps": u.config.substeps, "rk4_step_ms": 1e3 * u.config.control_dt / u.config.substeps,
           "diverged": diverged_at is not None, "diverged_at": diverged_at, "steps": steps, "wall": wall,
           "reward": float(np.mean(rews[:-1] if diverged_at is not None and len(rews) > 1 else rews)),
           "reward_incl_penalty": float(np.sum(rews)) / max(1, core.max_steps)}
    if errs:
        e = np.asarray(errs)
        sel = ts >= 0.5
        out["track_rms"] = float(np.sqrt(np.mean(e[sel] ** 2))) if sel.any() else float("nan")
        out["track_max"] = float(e[sel].max()) if sel.any() else float("nan")
    T = core.model.gait_period
    if diverged_at is None:
        k = int(np.floor((seconds / 2) / T))
        t_from = seconds - k * T
        i0 = int(np.argmin(np.abs(ts - t_from)))
        c = np.asarray(com)
        span = ts[-1] - ts[i0]
        out["v_x"] = float((c[-1, 0] - c[i0, 0]) / span)
        out["v_y"] = float((c[-1, 1] - c[i0, 1]) / span)
        out["power"] = float(np.mean(pw[i0 + 1:]))
        out["positive_power"] = float(np.mean(ppw[i0 + 1:]))
    env.close()
    return out


def fmt(r: dict) -> str:
    def f(key, scale=1.0, spec=".3g"):
        v = r.get(key)
        return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(scale * v, spec)

    div = f"yes, {1e3 * r['diverged_at']:.0f} ms" if r["diverged"] else "no"
    return (f"| {r['policy']:<6} | {r['action_mode']:<6} | {r['control_dt_ms']:>5.2g} | {r['substeps']:>3d} | "
            f"{r['rk4_step_ms']:>5.3g} | {div:<13} | {f('track_rms', 1, '.2e'):>9} | {f('track_max', 1, '.2e'):>9} | "
            f"{f('v_x', 1e3, '.2f'):>8} | {f('power', 1e3, '.3f'):>7} | {f('positive_power', 1e3, '.3f'):>7} | "
            f"{f('reward', 1, '.3f'):>8} | {r['wall']:>5.1f} |")


HEADER = ("| policy | mode   | dt ms | sub | h ms  | diverged      | track rms | track max | v_x mm/s | P mW    "
          "| P+ mW   | r/step   | wall s |\n"
          "|--------|--------|-------|-----|-------|---------------|-----------|-----------|----------|---------"
          "|---------|----------|--------|")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="swimenv/Jellyfish-v0")
    p.add_argument("--cost", default="power")
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="write the rows to this JSON file")
    p.add_argument("--quick", action="store_true", help="only the four torque-mode periods and servo at 5 ms")
    a = p.parse_args(argv)
    settings = []
    for dt in (0.5e-3, 1e-3, 2e-3, 5e-3):
        sub = max(1, int(round(dt / 5e-4))) * (2 if dt < 1e-3 else 1)  # 0.5 ms RK4 steps (0.25 ms at 0.5 ms)
        settings.append(dict(action_mode="torque", control_dt=dt, substeps=sub))
    if not a.quick:
        for sub in (1, 4, 8):
            settings.append(dict(action_mode="torque", control_dt=1e-3, substeps=sub))
    for dt in ((5e-3,) if a.quick else (2e-3, 5e-3, 10e-3)):
        settings.append(dict(action_mode="servo", control_dt=dt, substeps=int(round(dt / 5e-4))))
    if not a.quick:
        settings.append(dict(action_mode="servo", control_dt=5e-3, substeps=5))
        settings.append(dict(action_mode="servo", control_dt=5e-3, substeps=20))
    rows = []
    print(f"# control-period study: {a.env}, cost {a.cost}, nonlinear dynamics, {a.seconds:g} s, seed {a.seed}\n")
    print(HEADER, flush=True)
    for s in settings:
        r = run(a.env, a.cost, a.seconds, seed=a.seed, **s)
        rows.append(r)
        print(fmt(r), flush=True)
    for pol in ("zero", "random"):
        r = run(a.env, a.cost, a.seconds, policy=pol, seed=a.seed)
        rows.append(r)
        print(fmt(r), flush=True)
    print("\nr/step excludes the divergence penalty; with it, the random policy's mean reward per step of the "
          "episode is " + ", ".join(f"{r['reward_incl_penalty']:.4g}" for r in rows if r["policy"] == "random"))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"env": a.env, "cost": a.cost, "seconds": a.seconds, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
