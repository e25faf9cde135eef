"""``swimenv demos``: record the expert as a Minari dataset (:mod:`swimenv.rl.demos`)."""

from __future__ import annotations

import argparse
import json
import os

NAME = "demos"
HELP = ("Record expert episodes of a swimmer env as a Minari dataset (load it with minari.load_dataset after "
        "setting MINARI_DATASETS_PATH to --out).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="Gymnasium id, e.g. swimenv/Jellyfish-v0")
    p.add_argument("--episodes", type=int, required=True, help="number of episodes (1..4096, stepped as one batch)")
    p.add_argument("--out", required=True, help="the datasets folder (MINARI_DATASETS_PATH)")
    p.add_argument("--gait", default="paper", choices=["paper", "matched", "optimal"],
                   help="the expert's gait: the paper's optimum, amplitude-matched to the target speed, or the "
                        "optimum of the env's dynamics under its rules")
    p.add_argument("--cost", default=None, help="Table I cost (env kwarg)")
    p.add_argument("--dynamics", choices=["nonlinear", "bilinear"], default=None, help="env dynamics")
    p.add_argument("--mode", choices=["torque", "servo"], default=None, help="the env's action mode")
    p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="extra env kwarg (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="episode i is seeded SEED + i")
    p.add_argument("--dataset-id", default=None, help="Minari dataset id (default: derived from the env and gait)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset of the same id")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from dataclasses import asdict

    from swimenv.commands.train import parse_kv
    from swimenv.rl.demos import record_demos

    kw = parse_kv(args.env_kwarg)
    for key, val in (("cost", args.cost), ("dynamics", args.dynamics), ("action_mode", args.mode)):
        if val is not None:
            kw[key] = val
    res = record_demos(args.env, args.episodes, args.out, gait=args.gait, seed=args.seed, env_kwargs=kw,
                       dataset_id=args.dataset_id, overwrite=args.overwrite)
    if args.json:
        print(json.dumps(asdict(res)))
    else:
        print(f"{res.dataset_id}: {res.episodes} episodes, {res.steps} steps, mean return {res.mean_return:.4g}, "
              f"mean v_x {1e3 * res.mean_v_x:.2f} mm/s, {res.terminated} terminated; "
              f"load with MINARI_DATASETS_PATH={res.path} minari.load_dataset({res.dataset_id!r})")
    return 0
