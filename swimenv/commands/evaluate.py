"""``swimenv evaluate``: evaluate the expert or a trained agent (see :mod:`swimenv.rl.evaluate`)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from swimenv.commands._checks import MAX_BODY_STEPS

NAME = "evaluate"
MAX_EPISODES = 4096  # bodies in one batch (the vector env's bound)
EXPERTS = ("expert", "expert-matched", "expert-optimal")
HELP = ("Evaluate a policy (expert, expert-matched, or a trained model PATH / run directory) over "
        "K episodes: mean and sd, after a start-up transient, of the mean Table I cost, v_x, |v_y|, "
        "heading drift, cost of transport, success rate, gait frequency, joint amplitudes and "
        "positive joint power (SI units).")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", required=True,
                   help="expert | expert-matched | expert-optimal | PATH (model .zip, run directory, or a "
                        "gait search folder: its best constant gait action)")
    p.add_argument("--env", default=None, help="Gymnasium id (default: the run's for a PATH policy)")
    p.add_argument("--dynamics", choices=["nonlinear", "bilinear"], default=None, help="env dynamics")
    p.add_argument("--cost", default=None, help="Table I cost (env kwarg)")
    p.add_argument("--mode", choices=["torque", "servo"], default=None,
                   help="action interface of the expert (default: the env's, torque)")
    p.add_argument("--env-kwarg", action="append", metavar="KEY=VALUE", help="extra env kwarg (repeatable)")
    p.add_argument("--episodes", type=int, default=8,
                   help=f"episodes K, 1..{MAX_EPISODES} (run in parallel, seeds seed..seed+K-1; K x steps per episode "
                        f"<= {MAX_BODY_STEPS:.0e})")
    p.add_argument("--seed", type=int, default=1000, help="first episode seed")
    p.add_argument("--transient", type=float, default=None,
                   help="start-up transient excluded from the metrics, s (default 0.5)")
    p.add_argument("--stochastic", action="store_true",
                   help="sample a trained agent's actions (default deterministic; the expert and a gait search's "
                        "constant action have nothing to sample)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from swimenv.commands._checks import episode_steps, float_in, int_in, merge_env_flags, swimenv_env_id
    from swimenv.commands.train import parse_kv
    from swimenv.rl.evaluate import (
        TRANSIENT_SECONDS,
        evaluate_policy_spec,
        gait_search_result,
        load_run_info,
        resolve_model_path,
    )

    int_in("--episodes", args.episodes, 1, MAX_EPISODES)
    if args.transient is not None:
        float_in("--transient", args.transient, 0.0, 1e4, unit="s")
    over = merge_env_flags(parse_kv(args.env_kwarg), dynamics=("--dynamics", args.dynamics),
                           cost=("--cost", args.cost), action_mode=("--mode", args.mode))
    expert = args.policy in EXPERTS
    if args.env is not None:
        swimenv_env_id(args.env)
    if expert:
        if args.stochastic:
            raise ValueError(f"--stochastic: the {args.policy} policy is deterministic (a tracked gait), there is "
                             "nothing to sample; drop --stochastic")
        if over.get("action_mode", "torque") not in ("torque", "servo"):
            raise ValueError(f"the {args.policy} policy acts in action_mode 'torque' or 'servo' (--mode), not "
                             f"{over['action_mode']!r}: evaluate a gait-mode agent or search folder as --policy PATH")
        if args.env is None:
            raise ValueError(f"--env is required for the {args.policy} policy")
        env_id, kw = args.env, over
    elif (search := gait_search_result(Path(args.policy))) is not None:
        if args.stochastic:
            raise ValueError(f"--stochastic: {args.policy} is a gait search's constant action, there is nothing to "
                             "sample; drop --stochastic")
        env_id, kw = args.env or search.get("env_id"), {**dict(search.get("env_kwargs") or {}), **over}
        kw["action_mode"] = "gait"
    else:
        _, _, run_dir = resolve_model_path(args.policy)
        info = load_run_info(run_dir)
        env_id, kw = args.env or info.get("env_id"), {**dict(info.get("env_kwargs") or {}), **over}
    if env_id is not None:
        swimenv_env_id(env_id, "--env" if args.env else f"env_id of {args.policy}")
        steps = episode_steps(env_id, kw)
        if args.episodes * steps > MAX_BODY_STEPS:
            raise ValueError(f"--episodes {args.episodes} x {steps} steps per episode = {args.episodes * steps:.3g} "
                             f"body-steps, above {MAX_BODY_STEPS:.0e} (all are kept in memory): fewer episodes or a "
                             "shorter episode_seconds")
    res = evaluate_policy_spec(args.policy, args.env, episodes=args.episodes, seed=args.seed, env_overrides=over,
                               transient=TRANSIENT_SECONDS if args.transient is None else args.transient,
                               deterministic=not args.stochastic)
    if args.json:
        print(json.dumps(res))
        return 0
    def f(k, s=1.0, fmt=".4g"):
        if res.get(k) is None:
            return "n/a"
        return f"{s * res[k]:{fmt}} ± {s * (res.get(k + '_sd') or 0):{fmt}}"
    print(f"{res['policy']} on {res['env_id']} {res['env_kwargs']}: {res['episodes']} episodes, "
          f"metrics after {res['transient']:g} s")
    print(f"  mean cost          {f('mean_cost')}")
    print(f"  v_x                {f('v_x', 1e3)} mm/s (target {1e3 * res['target_speed']:.4g})")
    print(f"  |v_y|              {f('abs_v_y', 1e3)} mm/s")
    print(f"  heading drift      {f('heading_drift')} rad/s")
    print(f"  cost of transport  {f('cost_of_transport')}")
    print(f"  success rate       {f('success_rate')}")
    print(f"  gait frequency     {f('gait_frequency')} rad/s")
    print(f"  positive power     {f('positive_power', 1e3)} mW (net {f('net_power', 1e3)} mW)")
    if res.get("joint_amplitudes"):
        print("  joint amplitudes   " + " ".join(f"{a:.3f}" for a in res["joint_amplitudes"]) + " rad")
    return 0
