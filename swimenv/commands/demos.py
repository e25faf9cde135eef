"""``swimenv demos``: record the expert as a Minari dataset (:mod:`swimenv.rl.demos`)."""

from __future__ import annotations

import argparse
import json
import os

from swimenv.commands._checks import MAX_BODY_STEPS

NAME = "demos"
HELP = ("Record expert episodes of a swimmer env as a Minari dataset (load it with minari.load_dataset after "
        "setting MINARI_DATASETS_PATH to --out).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="Gymnasium id, e.g. swimenv/Jellyfish-v0")
    p.add_argument("--episodes", type=int, required=True,
                   help="number of episodes, 1..4096, stepped as one batch (episodes x steps per episode "
                        f"<= {MAX_BODY_STEPS:.0e}: all are held in memory)")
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


def _check_dataset_id(dataset_id: str) -> None:
    """Minari's own id parser, before any episode is recorded (a bad id failed only after recording,
    and a folder named by it then broke every later call in the same --out)."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
        ok = True
    except (ValueError, TypeError):  # TypeError: no -vN version (minari's int(None))
        ok = False
    if not ok:
        raise ValueError(f"--dataset-id must look like [namespace/]name-vN (letters, digits, -, _; a namespace of "
                         f"2 or more characters), got {dataset_id!r}")


def _check_datasets_folder(out: str) -> None:
    """An existing --out must be a folder minari can list (a damaged dataset in it fails every call)."""
    from pathlib import Path

    if not Path(out).is_dir():
        return
    import minari

    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(out).resolve())
    try:
        minari.list_local_datasets()
    except (ValueError, TypeError, KeyError, OSError) as exc:
        raise ValueError(f"--out {out}: minari cannot list the datasets in it ({str(exc).splitlines()[0][:160]}); "
                         "move the damaged folder away or choose another --out") from None
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from dataclasses import asdict

    from swimenv.commands._checks import episode_steps, int_in, merge_env_flags, swimenv_env_id, writable_dir
    from swimenv.commands.train import parse_kv
    from swimenv.rl.demos import record_demos

    int_in("--episodes", args.episodes, 1, 4096)
    swimenv_env_id(args.env)
    kw = merge_env_flags(parse_kv(args.env_kwarg), cost=("--cost", args.cost), dynamics=("--dynamics", args.dynamics),
                         action_mode=("--mode", args.mode))
    if kw.get("action_mode", "torque") not in ("torque", "servo"):
        raise ValueError(f"the expert records in action_mode 'torque' or 'servo' (--mode), not {kw['action_mode']!r}")
    if args.dataset_id is not None:
        _check_dataset_id(args.dataset_id)
    writable_dir(args.out, "--out")
    _check_datasets_folder(args.out)
    steps = episode_steps(args.env, kw)
    if args.episodes * steps > MAX_BODY_STEPS:
        raise ValueError(f"--episodes {args.episodes} x {steps} steps per episode = {args.episodes * steps:.3g} "
                         f"body-steps, above {MAX_BODY_STEPS:.0e} (all are held in memory): fewer episodes or a "
                         "shorter episode_seconds")
    res = record_demos(args.env, args.episodes, args.out, gait=args.gait, seed=args.seed, env_kwargs=kw,
                       dataset_id=args.dataset_id, overwrite=args.overwrite)
    if args.json:
        print(json.dumps(asdict(res)))
    else:
        print(f"{res.dataset_id}: {res.episodes} episodes, {res.steps} steps, mean return {res.mean_return:.4g}, "
              f"mean v_x {1e3 * res.mean_v_x:.2f} mm/s, {res.terminated} terminated; "
              f"load with MINARI_DATASETS_PATH={res.path} minari.load_dataset({res.dataset_id!r})")
    return 0
