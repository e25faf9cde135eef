"""Why PPO cannot learn the rate costs: what exploration noise alone does to the reward.

PPO explores with white Gaussian action noise, resampled at every control step (1 ms in torque
mode, 5 ms in servo mode). A Table I *rate* cost (bending rate sum phi_dot^2, torque rate
sum u_dot^2) is a sum of squared time derivatives, so white noise at the control rate adds to it
something of order (noise / dt)^2, independent of the gait. This study runs the speed-matched
expert on nonlinear swimenv/Jellyfish-v0 for one full episode with zero-mean Gaussian noise added
to its action, and prints the mean cost (as a multiple of the solver's optimal cost c_ref, the
reward's scale), v_x, the mean per-step reward and the fraction of steps whose reward is at the
env's floor (-reward_floor = -100), where the reward no longer depends on the action at all.

* ``residual`` rows: the ResidualVecEnv used by ``--mode residual`` (torque mode, correction
  bound 0.2 of the torque range), noise in the agent's action units; sd 0.135 = e^-2 is the
  residual agent's initial exploration (``log_std_init = -2`` in baselines/ppo.yml).
* ``servo`` rows: the expert's servo set points plus noise in action units; sd 0.030 = e^-3.5 is
  the servo agent's initial exploration.
* sd 0.0067 = e^-5: a smaller initial exploration (tried for the rate costs; PPO became
  unstable with it, see baselines/README.md).
* ``zero action`` rows: the body held at rest (what a policy that does nothing earns).
* ``--gsde``: also measures SB3's generalized state-dependent exploration (gSDE, resampled once
  per rollout) of an untrained servo policy: is its noise smoother in time than white noise? (the
  ratio sd(step-to-step change) / sd(noise) is sqrt(2) = 1.41 for white noise, ~0 for smooth).

    python benchmarks/exploration_noise_study.py [--gsde]

Needs stable-baselines3 (the residual wrapper lives in the RL layer): ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ENV_ID = "swimenv/Jellyfish-v0"


@dataclass
class Config:
    bodies: int = 4
    """bodies per run (one episode each, seed 7)"""
    residual_sds: tuple[float, ...] = (0.0, 0.0067, 0.05, 0.135)
    servo_sds: tuple[float, ...] = (0.0, 0.0067, 0.01, 0.03)
    costs: tuple[str, ...] = ("power", "bending_rate", "torque_rate")
    gsde: bool = False


@dataclass(frozen=True)
class Row:
    mode: str
    cost: str
    noise_sd: float
    cost_over_ref: float
    v_x: float
    reward_per_step: float
    floor_fraction: float
    diverged: float


def _run(cost: str, mode: str, sd: float, bodies: int, *, zero: bool = False) -> Row:
    from swimenv.expert import ExpertPolicy, _core_of
    from swimenv.rl.residual import ResidualVecEnv
    from swimenv.rl.train import make_venv

    kw = {"cost": cost, "dynamics": "nonlinear"}
    if mode == "servo":
        kw["action_mode"] = "servo"
    venv = make_venv(ENV_ID, bodies, 7, kw)
    core = _core_of(venv)
    base = None
    if mode == "residual" and not zero:
        venv = ResidualVecEnv(venv, expert="auto", scale=0.2)  # as in training
    elif not zero:
        base = ExpertPolicy.from_env(venv, matched=True, best_effort=True)
    c_ref = float(core.model.c_ref)
    floor = float(core.cfg.reward_floor)
    rng = np.random.default_rng(0)
    obs = venv.reset()
    n_act = venv.action_space.shape[0]
    state, start = None, np.ones(bodies, dtype=bool)
    costs, vxs, rews, div = [], [], [], np.zeros(bodies, dtype=bool)
    alive = np.ones(bodies, dtype=bool)
    while True:
        a = rng.normal(0.0, sd, size=(bodies, n_act)) if sd > 0 else np.zeros((bodies, n_act))
        if base is not None:
            ae, state = base.predict(obs, state=state, episode_start=start, deterministic=True)
            a = ae + a
        a = np.clip(a, -1.0, 1.0)
        obs, r, done, infos = venv.step(a.astype(np.float32))
        start = done
        for i, info in enumerate(infos):
            if not alive[i]:
                continue
            rews.append(float(r[i]) if not info.get("diverged") else np.nan)
            if info.get("time", 0.0) >= 0.5:  # after the start-up transient, as in evaluate
                costs.append(info["cost_rate"])
                vxs.append(info["v_x"])
            if done[i]:
                div[i] = bool(info.get("diverged"))
                alive[i] = False
        if not alive.any():
            break
    venv.close()
    rews_a = np.asarray(rews, dtype=float)
    fin = rews_a[np.isfinite(rews_a)]
    return Row(mode="zero action" if zero else mode, cost=cost, noise_sd=sd,
               cost_over_ref=float(np.nanmean(costs) / c_ref) if costs else float("nan"),
               v_x=float(np.nanmean(vxs)) if vxs else float("nan"),
               reward_per_step=float(fin.mean()) if fin.size else float("nan"),
               floor_fraction=float(np.mean(fin <= -floor + 1e-9)) if fin.size else float("nan"),
               diverged=float(div.mean()))


def _gsde(cost: str, log_std_init: float, use_sde: bool, bodies: int) -> tuple[float, float, float]:
    """Untrained servo PPO policy: (noise sd, step-to-step sd / noise sd, stochastic cost / c_ref)."""
    import torch
    from stable_baselines3 import PPO

    from swimenv.expert import _core_of
    from swimenv.rl.train import make_venv

    torch.set_num_threads(1)
    kw = {"cost": cost, "dynamics": "nonlinear", "action_mode": "servo"}
    pk = dict(log_std_init=log_std_init, activation_fn=torch.nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))
    model = PPO("MlpPolicy", make_venv(ENV_ID, bodies, 7, kw), use_sde=use_sde, sde_sample_freq=-1,
                policy_kwargs=pk, seed=0, device="cpu", n_steps=256, batch_size=256)
    acts, costs = {}, []
    for det in (True, False):
        venv = make_venv(ENV_ID, bodies, 7, kw)
        core = _core_of(venv)
        obs = venv.reset()
        if use_sde:
            model.policy.reset_noise(bodies)
        seq = []
        for _ in range(core.max_steps - 1):  # stop before the autoreset
            a, _ = model.predict(obs, deterministic=det)
            obs, _, _, infos = venv.step(a)
            seq.append(a)
            if not det:
                costs.append([i["cost_rate"] for i in infos])
        acts[det] = np.asarray(seq)
        c_ref = float(core.model.c_ref)
        venv.close()
    noise = acts[False] - acts[True]
    sd = float(np.std(noise))
    return sd, float(np.std(np.diff(noise, axis=0)) / sd), float(np.nanmean(np.asarray(costs)[len(costs) // 4:]) / c_ref)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gsde", action="store_true", help="also measure gSDE exploration of an untrained servo policy")
    p.add_argument("--bodies", type=int, default=Config.bodies)
    p.add_argument("--costs", nargs="+", default=list(Config.costs), choices=list(Config.costs))
    a = p.parse_args(argv)
    if a.bodies < 1:
        raise SystemExit("--bodies must be >= 1")
    cfg = Config(bodies=a.bodies, gsde=a.gsde, costs=tuple(a.costs))
    import swimenv  # noqa: F401  (registers the ids)

    print(f"{ENV_ID}, nonlinear, speed-matched expert + zero-mean white Gaussian action noise, "
          f"{cfg.bodies} bodies x one 2 s episode")
    print(f"{'mode':<12} {'cost':<13} {'noise sd':>8} {'cost/c_ref':>11} {'v_x mm/s':>9} {'reward/step':>11} "
          f"{'at floor':>8} {'diverged':>8}")
    for cost in cfg.costs:
        rows = [_run(cost, "residual", sd, cfg.bodies) for sd in cfg.residual_sds]
        rows += [_run(cost, "servo", sd, cfg.bodies) for sd in cfg.servo_sds]
        rows += [_run(cost, "torque", 0.0, cfg.bodies, zero=True)]
        for r in rows:
            print(f"{r.mode:<12} {r.cost:<13} {r.noise_sd:8.3f} {r.cost_over_ref:11.3g} {1e3 * r.v_x:9.1f} "
                  f"{r.reward_per_step:11.2f} {r.floor_fraction:8.2f} {r.diverged:8.2f}", flush=True)
    if cfg.gsde:
        print("\nuntrained servo PPO policy (net 128x128 tanh), bending_rate: white noise vs gSDE "
              "(sde_sample_freq = -1)")
        print(f"{'exploration':<26} {'noise sd':>8} {'sd(step change)/sd':>19} {'cost/c_ref':>11}")
        for use_sde, lsi in ((False, -3.5), (True, -3.5), (True, -6.0)):
            sd, ratio, cr = _gsde("bending_rate", lsi, use_sde, cfg.bodies)
            name = f"{'gSDE' if use_sde else 'white'} log_std_init {lsi}"
            print(f"{name:<26} {sd:8.4f} {ratio:19.2f} {cr:11.3g}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
