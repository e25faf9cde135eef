"""The rollout/update trade-off of PPO training (issue 9, item 5): n_envs 16 vs 64 at the same
rollout size, batch size, n_epochs and evaluation frequency, on Jellyfish power, in torque and
servo mode, 3 seeds each, the same step budget. Measures throughput (env steps/s of the whole
training) *and* learning quality (the final policy's deterministic evaluation: episode reward,
v_x, terminated rate), so that a faster setting is adopted only if it loses no quality.

    python benchmarks/rollout_update_study.py                 # 12 trainings, resumable
    python benchmarks/rollout_update_study.py --timesteps 100000 --seeds 0

With more bodies per batch the rollout has fewer steps per body (n_steps = rollout / n_envs), so
the env's per-call overhead is shared by more bodies, but each body's trajectory in a rollout is
shorter. Runs go to ``runs/rollout_study/`` (not committed); the table is printed and written to
``docs/rollout_update_study.txt``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]

ROLLOUT = {"torque": 8192, "servo": 4096}  # the baselines' rollout sizes (16 x 512, 16 x 256)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--modes", nargs="+", default=["torque", "servo"])
    p.add_argument("--n-envs", type=int, nargs="+", default=[16, 64])
    p.add_argument("--episodes", type=int, default=4, help="final evaluation episodes")
    p.add_argument("--runs", default=str(REPO / "runs" / "rollout_study"))
    p.add_argument("--out", default=str(REPO / "docs" / "rollout_update_study.txt"))
    a = p.parse_args(argv)
    from swimenv.rl.evaluate import evaluate_policy_spec
    from swimenv.rl.train import train

    rows = []
    t_all = time.time()
    for mode in a.modes:
        for n in a.n_envs:
            for seed in a.seeds:
                d = Path(a.runs) / mode / f"n{n}" / f"seed{seed}"
                res = train("swimenv/Jellyfish-v0", mode=mode, cost="power", timesteps=a.timesteps, seed=seed, out=d,
                            resume=d.exists(), n_envs=n, hyper_overrides={"n_steps": ROLLOUT[mode] // n},
                            eval_freq=50_000, save_freq=10**9, log=lambda s: None)
                ev = d / "final_eval.json"
                if ev.exists():
                    e = json.loads(ev.read_text())
                else:
                    e = evaluate_policy_spec(str(d), episodes=a.episodes, seed=1000)
                    ev.write_text(json.dumps({k: e[k] for k in ("episode_reward", "v_x", "mean_cost", "terminated_rate")}))
                rows.append({"mode": mode, "n_envs": n, "seed": seed, "steps": res.num_timesteps,
                             "steps_per_s": res.num_timesteps / max(res.total_seconds, 1e-9), **e})
                print(f"{mode} n_envs={n} seed {seed}: {rows[-1]['steps_per_s']:.0f} steps/s, episode reward "
                      f"{e['episode_reward']:.1f}, v_x {1e3 * (e['v_x'] or float('nan')):.1f} mm/s, "
                      f"terminated {e['terminated_rate']:.2f}", flush=True)
    import numpy as np

    lines = [f"rollout/update study: Jellyfish power, {a.timesteps} steps per training, seeds {a.seeds}, "
             f"rollouts {ROLLOUT}, batch 256, n_epochs 10 (baselines/ppo.yml), eval every 50k",
             "| mode | n_envs | n_steps | steps/s (mean ± sd) | speed-up | episode reward (mean ± sd) | v_x (mm/s) | terminated |",
             "|---|---|---|---|---|---|---|---|"]
    for mode in a.modes:
        base = None
        for n in a.n_envs:
            r = [x for x in rows if x["mode"] == mode and x["n_envs"] == n]
            sps = np.array([x["steps_per_s"] for x in r])
            rew = np.array([x["episode_reward"] for x in r], dtype=float)
            vx = np.array([np.nan if x["v_x"] is None else x["v_x"] for x in r], dtype=float)
            term = np.array([x["terminated_rate"] for x in r], dtype=float)
            base = base or sps.mean()
            lines.append(f"| {mode} | {n} | {ROLLOUT[mode] // n} | {sps.mean():.0f} ± {sps.std():.0f} | "
                         f"{sps.mean() / base:.2f} | {rew.mean():.1f} ± {rew.std():.1f} | {1e3 * np.nanmean(vx):.1f} | "
                         f"{term.mean():.2f} |")
    lines.append(f"total {(time.time() - t_all) / 60:.1f} min")
    text = "\n".join(lines)
    print(text)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
