"""``swimenv train``: train an SB3 agent (PPO, SAC, TD3, TQC, CrossQ) on a swimmer env (resumable; see
:mod:`swimenv.rl.train`)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from swimenv.rl.registry import ALGO_NAMES, DEFAULT_ALGO, DEFAULT_MODE, DEFAULT_NOISE, MODES, NOISES

NAME = "train"
HELP = ("Train a Stable-Baselines3 agent (PPO, SAC, TD3, TQC or CrossQ; --noise white|pink|gsde) on a "
        "swimmer env with the hyperparameters of baselines/<algo>.yml (rl-zoo format): native vector env, "
        "VecNormalize, evaluation, atomic checkpoints (model + normalization statistics + the replay buffer "
        "of an off-policy algorithm, side by side), TensorBoard logs; --resume continues from the last "
        "checkpoint.")


def parse_kv(items: list[str] | None) -> dict:
    """KEY=VALUE pairs; values parsed as JSON when possible (numbers, true/false, lists), else strings."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"expected KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="Gymnasium id, e.g. swimenv/Jellyfish-v0")
    p.add_argument("--cost", default=None, help="Table I cost (env kwarg cost; default: the env's, power)")
    p.add_argument("--algo", default=DEFAULT_ALGO, choices=list(ALGO_NAMES),
                   help="RL algorithm: ppo (on-policy), sac, td3 (SB3), tqc, crossq (sb3-contrib), "
                        "hyperparameters from baselines/<algo>.yml")
    p.add_argument("--noise", default=DEFAULT_NOISE, choices=list(NOISES),
                   help="exploration: white (the algorithm's own; TD3: the entry's noise_type/noise_std), "
                        "pink (1/f noise, pink-noise-rl: sac, tqc, crossq, td3), gsde (use_sde: ppo, sac, tqc)")
    p.add_argument("--mode", default=DEFAULT_MODE, choices=list(MODES),
                   help="torque: the agent sets joint torques; servo: servo set points; "
                        "residual: a bounded torque correction to the expert's; gait: one stroke's "
                        "joint phasors and frequency per decision (action_mode='gait'); oscillator: per-joint "
                        "amplitudes, phase offsets and one frequency every 20 ms (action_mode='oscillator')")
    p.add_argument("--timesteps", type=int, default=None,
                   help="env-step budget, 1..1e10 (default: n_timesteps of the entry)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--out", required=True, help="output directory of the run")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--restart", action="store_true",
                   help="discard the run in --out (its run.json, checkpoints/, eval.csv, best/, monitor/, tb/, "
                        "model and result; nothing else in the folder) and train from step 0")
    p.add_argument("--n-envs", type=int, default=None, help="bodies stepped in one batch (default: the entry's)")
    p.add_argument("--dynamics", choices=["nonlinear", "bilinear"], default=None, help="env dynamics")
    p.add_argument("--config", default=None, help="hyperparameter YAML (default: baselines/<algo>.yml)")
    p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="extra env kwarg (repeatable)")
    p.add_argument("--hyper", action="append", metavar="KEY=VALUE",
                   help="override a hyperparameter of the entry (repeatable), e.g. --hyper n_steps=512")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="evaluate every N env steps of the run, across resumes (0: never; default: the entry's)")
    p.add_argument("--save-freq", type=int, default=None,
                   help="checkpoint at the first rollout boundary N env steps after the last (default: the entry's)")
    p.add_argument("--save-seconds", type=float, default=300.0,
                   help="... or this many seconds of wall time after it (SIGTERM / SIGINT also checkpoint)")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity: 0, 1 or 2")
    p.add_argument("--init-from-demos", default=None, metavar="DIR",
                   help="clone the expert's demonstrations (the Minari datasets folder of swimenv demos --out) into "
                        "the fresh torque-mode PPO policy before learning (normalisation, actor, critic, log_std; "
                        "DAgger rounds with the expert); not redone on --resume")
    p.add_argument("--demos-dataset", default=None, metavar="ID",
                   help="the dataset id in --init-from-demos, if the folder holds several")
    p.add_argument("--bc", action="append", metavar="KEY=VALUE",
                   help="behaviour-cloning setting (repeatable), e.g. --bc dagger_iterations=4 (swimenv.rl.bc.clone_into)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from dataclasses import asdict

    from swimenv.rl.train import TrainingInterrupted, train

    try:
        res = train(args.env, mode=args.mode, algo=args.algo, cost=args.cost, dynamics=args.dynamics,
                    timesteps=args.timesteps, seed=args.seed, out=args.out, resume=args.resume, restart=args.restart,
                    n_envs=args.n_envs,
                    config=args.config, env_overrides=parse_kv(args.env_kwarg),
                    hyper_overrides=parse_kv(args.hyper), eval_freq=args.eval_freq, save_freq=args.save_freq,
                    save_seconds=args.save_seconds, n_eval_episodes=args.eval_episodes,
                    progress_bar=not args.no_progress, verbose=args.verbose, noise=args.noise,
                    init_from_demos=args.init_from_demos, demos_dataset=args.demos_dataset, bc_kwargs=parse_kv(args.bc))
    except TrainingInterrupted as exc:
        print(f"swimenv train: {exc}", file=sys.stderr)
        return 128 + exc.signum
    if args.json:
        print(json.dumps(asdict(res)))
    elif res.already_done:
        print(f"{args.out}: already trained for {res.num_timesteps} steps (model {res.model_path})")
    else:
        print(f"trained {res.session_timesteps} steps in {res.seconds:.1f} s ({res.steps_per_second:.0f} steps/s), "
              f"{res.num_timesteps} in total{' (resumed)' if res.resumed else ''}; model: {res.model_path}")
    return 0
