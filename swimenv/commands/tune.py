"""``swimenv tune``: an Optuna hyperparameter search through rl-zoo's optimiser (:mod:`swimenv.rl.tune`)."""

from __future__ import annotations

import argparse
import json
import os

NAME = "tune"
HELP = ("Search an algorithm's hyperparameters with Optuna (rl-baselines3-zoo's samplers, pruning on the "
        "evaluation reward). Workers that share --storage and --study-name share one study; the best trial is "
        "written as a baselines/ YAML entry.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from swimenv.commands.train import parse_kv  # noqa: F401  (same KEY=VALUE syntax as train)

    p.add_argument("--env", required=True, help="Gymnasium id, e.g. swimenv/Jellyfish-v0")
    p.add_argument("--cost", default=None, help="Table I cost (default: the env's, power)")
    p.add_argument("--mode", default=None, choices=["torque", "servo"], help="the env's action mode (default torque)")
    p.add_argument("--algo", default="ppo", help="algorithm with a baselines/<algo>.yml and an rl-zoo sampler")
    p.add_argument("--trials", type=int, default=10, help=f"trials this worker runs, {_b('trials')}")
    p.add_argument("--timesteps", type=int, default=100_000, help=f"env steps per trial, {_b('timesteps')}")
    p.add_argument("--storage", default="sqlite:///tune.db",
                   help="Optuna storage: an SQLAlchemy URL (sqlite:///tune.db, postgresql://user:pw@host/db) or a "
                        "JournalStorage file ending in .log; workers started at once on a fresh SQLite file each "
                        "create or load the study")
    p.add_argument("--study-name", default=None, help="study name (default: <env>-<mode>-<cost>-<algo>)")
    p.add_argument("--n-jobs", type=int, default=1, help=f"parallel trials in this worker, {_b('n_jobs')}")
    p.add_argument("--n-evaluations", type=int, default=4,
                   help=f"evaluations per trial (pruning points), {_b('n_evaluations')} and at most --timesteps")
    p.add_argument("--eval-episodes", type=int, default=2, help=f"episodes per evaluation, {_b('eval_episodes')}")
    p.add_argument("--n-startup-trials", type=int, default=None,
                   help=f"random trials before the TPE sampler takes over and the median pruner prunes, "
                        f"{_b('n_startup_trials')} (default 5; only with --sampler tpe or --pruner median)")
    p.add_argument("--sampler", default="tpe", choices=["tpe", "random", "cmaes"], help="Optuna sampler")
    p.add_argument("--pruner", default="median", choices=["median", "halving", "none"], help="Optuna pruner")
    p.add_argument("--seed", type=int, default=0, help="seed of the training envs")
    p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="extra env kwarg (repeatable)")
    p.add_argument("--hyper", action="append", metavar="KEY=VALUE",
                   help=f"a hyperparameter fixed for every trial (repeatable), e.g. --hyper n_envs=4 (n_envs "
                        f"{_b('n_envs')})")
    p.add_argument("--config", default=None, help="hyperparameter YAML (default: baselines/<algo>.yml)")
    p.add_argument("--log-folder", default="runs/tune", help="rl-zoo's log folder")
    p.add_argument("--config-out", default=None,
                   help="where to write the best trial's entry (default: <log-folder>/<study>/best_<study>.yml)")
    p.add_argument("--json", action="store_true",
                   help="print the result as one JSON object (stdout holds only the result; logs go to stderr)")


def _b(name: str) -> str:
    from swimenv.rl.tune import TUNE_BOUNDS

    lo, hi = TUNE_BOUNDS[name]
    return f"{lo}..{hi:g}" if hi < 1e6 else f"{lo}..{hi:.0e}"


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import contextlib
    import sys
    from dataclasses import asdict

    from swimenv.commands._checks import merge_env_flags, swimenv_env_id, writable_dir, writable_file
    from swimenv.commands.train import parse_kv
    from swimenv.rl.tune import train_command, tune

    swimenv_env_id(args.env)
    if args.n_startup_trials is not None and args.sampler != "tpe" and args.pruner != "median":
        raise ValueError(f"--n-startup-trials applies to the tpe sampler and the median pruner; with --sampler "
                         f"{args.sampler} --pruner {args.pruner} it would be ignored: drop it")
    n_startup = 5 if args.n_startup_trials is None else args.n_startup_trials
    kw = merge_env_flags(parse_kv(args.env_kwarg), cost=("--cost", args.cost), action_mode=("--mode", args.mode))
    cost = kw.pop("cost", None)
    mode = kw.pop("action_mode", "torque")
    writable_dir(args.log_folder, "--log-folder")
    if args.config_out is not None:  # written after the last trial: checked before the first
        writable_file(args.config_out, "--config-out")
    # rl-zoo, SB3 and Optuna print their progress: to stderr, so that stdout holds only the result
    with contextlib.redirect_stdout(sys.stderr):
        res = tune(args.env, cost=cost, mode=mode, algo=args.algo, trials=args.trials,
                   timesteps=args.timesteps, storage=args.storage, study_name=args.study_name, n_jobs=args.n_jobs,
                   n_evaluations=args.n_evaluations, eval_episodes=args.eval_episodes,
                   n_startup_trials=n_startup, sampler=args.sampler, pruner=args.pruner, seed=args.seed,
                   env_kwargs=kw, hyper=parse_kv(args.hyper), config=args.config,
                   log_folder=args.log_folder, config_out=args.config_out)
    if args.json:
        print(json.dumps(asdict(res), default=str))
    else:
        print(f"study {res.study_name} on {res.storage}: {res.n_trials} trials ({res.n_complete} complete); "
              f"best #{res.best_number} reward {res.best_value}; entry {res.entry_key} -> {res.config_out}")
        if res.config_out is not None:
            env_id, mode_, cost_ = res.entry_key.rsplit(":", 2)
            print(f"use with: {train_command(env_id, mode_, cost_, args.algo, res.config_out)}")
    return 0
