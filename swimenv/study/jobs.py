"""One job of the RL study, run in a process of its own (a Ray task, :class:`swimenv.rl.grid.RayScheduler`):
a training followed by its evaluation, a CMA-ES gait search followed by its evaluation, a re-evaluation,
or the evaluation of a cell's experts. Its progress lines on stdout are ``@progress <steps> <total>``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from swimenv.study.grid import (EXPERTS, PROGRESS, _label, _load, _rel, best_k_gait, expert_current,
                                expert_env)

def bc_env_kwargs(job: dict) -> dict:
    """The env kwargs a behaviour-cloned agent records and trains with: a phase clock at the optimal
    expert's gait frequency (its torque law depends on the stroke's phase; swimenv.rl.bc)."""
    from swimenv.rl.bc import expert_clock

    return {"phase_clock": expert_clock(job["env_id"], cost=job["cost"], dynamics=job["dynamics"])}


def ensure_demos(job: dict) -> dict:
    """The ``train`` kwargs of a behaviour-cloned agent: its demonstrations (recorded here, once,
    when the folder lacks them: ``demos_episodes`` expert-optimal episodes) and their dataset id."""
    from swimenv.rl.demos import default_dataset_id, record_demos

    d = Path(job["demos"])
    did = default_dataset_id(job["env_id"], job["cost"], job["dynamics"], "torque", "optimal")
    if not (d / did).is_dir():
        print(f"{_label(job)} recording {job['demos_episodes']} expert-optimal episodes into {_rel(d)}", flush=True)
        record_demos(job["env_id"], job["demos_episodes"], d, gait="optimal", seed=0, dataset_id=did,
                     env_kwargs={"cost": job["cost"], "dynamics": job["dynamics"], "action_mode": "torque",
                                 **job["env_kwargs"]})
    return {"init_from_demos": str(d), "demos_dataset": did}




def _trace_summary(tr: dict, dt: float, period: float, points: int = 400) -> dict:
    """Period-averaged v_x(t) of one episode, downsampled (for the speed-trace plot); a gait-mode
    trace is already one mean per stroke."""
    v = np.asarray(tr["v_x"], dtype=float)
    if tr.get("steps") is not None:
        t = np.cumsum(np.asarray(tr["steps"], dtype=float)) * dt
        return {"t": t.tolist(), "vbar_x": v.tolist()}
    w = max(1, int(round(period / dt)))
    if len(v) >= w:
        c = np.cumsum(np.concatenate([[0.0], v]))
        vbar = (c[w:] - c[:-w]) / w
        t = (np.arange(len(vbar)) + w) * dt
    else:
        vbar, t = v, (np.arange(len(v)) + 1) * dt
    idx = np.unique(np.linspace(0, len(vbar) - 1, min(points, len(vbar))).astype(int)) if len(vbar) else []
    return {"t": [float(t[i]) for i in idx], "vbar_x": [float(vbar[i]) for i in idx]}


def evaluate_to(path: Path, policy: str, env_id: str, env_overrides: dict, episodes: int,
                best_k: dict | None = None) -> dict:
    """Evaluate ``policy`` (an expert name or a run folder) and write the summary with a speed trace to ``path``.

    :param best_k: ``expert-optimal-K`` only: :func:`swimenv.study.grid.best_k_gait` of the cell (its K and
        the certified optimum, the start of the expert's own solve with its tracking margin).
    """
    from swimenv.rl.evaluate import evaluate_policy_spec, write_json_atomic

    kw = {}
    if policy == "expert-optimal-K":
        kw["optimal_kwargs"] = {"solver": "ipopt", "harmonics": best_k["harmonics"], "initial": best_k["initial"],
                                "perturbed_starts": 0}
    res = evaluate_policy_spec(policy, env_id, episodes=episodes, seed=1000, env_overrides=env_overrides,
                               return_traces=True, **kw)
    traces = res.pop("traces")
    if best_k is not None:
        res["harmonics"] = best_k["harmonics"]
        res["optimum_mean_cost"] = best_k["mean_cost"]  # the optimiser's cost of the gait without the margin
    res["policy"] = _rel(policy) if policy not in EXPERTS else policy
    period = 2 * math.pi / res["expert_reference"]["gait_omega"]
    res["speed_trace"] = _trace_summary(traces[0], res["control_dt"], period)
    write_json_atomic(path, res)
    return res


def run_job(job: dict) -> None:
    """One subprocess: a training followed by its evaluation, or an expert evaluation."""
    import torch

    torch.set_num_threads(1)
    kind = job["kind"]
    if kind == "expert":
        from swimenv.gait.lemma import GaitError

        d = Path(job["dir"])
        failed = False
        best_k = best_k_gait(job["env_id"], job["cost"], job["dynamics"])
        for pol in EXPERTS:
            p = d / f"{pol}.json"
            stale_k = pol == "expert-optimal-K" and best_k is not None and (_load(p) or {}).get("harmonics") != best_k["harmonics"]
            if not expert_current(p, job["dynamics"], pol) or stale_k:
                t0 = time.perf_counter()
                try:
                    if pol == "expert-optimal-K" and best_k is None:
                        raise GaitError("no certified best-K optimum of this cell in experiments/results/"
                                        "convergence_in_k.json (experiments/convergence_in_k.py)")
                    evaluate_to(p, pol, job["env_id"], {"cost": job["cost"], "dynamics": job["dynamics"],
                                                        **expert_env(job["dynamics"], pol)},
                                job["episodes"], best_k=best_k if pol == "expert-optimal-K" else None)
                except GaitError as exc:  # no optimum under the env's rules (e.g. bilinear): recorded, not retried
                    from swimenv.envs.core import SwimmerConfig
                    from swimenv.rl.evaluate import write_json_atomic

                    kw = {"cost": job["cost"], "dynamics": job["dynamics"], **expert_env(job["dynamics"], pol)}
                    write_json_atomic(p, {"policy": pol, "unavailable": f"{type(exc).__name__}: {exc}",
                                          "env_kwargs": kw, "rk4_step": SwimmerConfig.rk4_step_of(kw)})
                    print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol}: no such gait "
                          f"({type(exc).__name__}: {exc})", flush=True)
                    continue
                except Exception as exc:  # noqa: BLE001 - report, keep the other expert, retry on rerun
                    failed = True
                    print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol} failed: "
                          f"{type(exc).__name__}: {exc}", flush=True)
                    continue
                print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol} evaluated in "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
        if failed:
            sys.exit(1)
        return
    d = Path(job["dir"])
    if kind == "evaluate":
        t0 = time.perf_counter()
        evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])
        print(f"{_label(job)} re-evaluated "
              f"in {time.perf_counter() - t0:.0f} s", flush=True)
        return
    if kind == "cmaes":  # a black-box gait search (resumable through its es.pkl), then its evaluation
        from swimenv.rl.blackbox import cmaes_gait_search

        x0 = json.loads(Path(job["x0_from"]).read_text())["best_action"] if job.get("x0_from") else None
        res = cmaes_gait_search(job["env_id"], env_kwargs=job["env_kwargs"], generations=job["timesteps"],
                                popsize=job["popsize"], sigma0=job["sigma0"], seed=job["seed"], out=d, x0=x0,
                                eval_episodes=job["eval_episodes_curve"],
                                log=lambda m: print(f"{PROGRESS} {m.split()[1].split('/')[0]} {job['timesteps']}"
                                                    if m.startswith("generation") else f"{_label(job)} {m}", flush=True))
        print(f"{_label(job)} searched {res.generations} generations in {res.seconds / 60:.1f} min", flush=True)
        evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])
        return
    from swimenv.rl.train import TrainingInterrupted, train

    def progress(steps: int, total: int) -> None:  # read by the scheduler's heartbeat
        print(f"{PROGRESS} {steps} {total}", flush=True)

    extra = {}  # the new agents' options (only when set: the PPO agents' calls are as before)
    if job.get("algo", "ppo") != "ppo":
        extra["algo"] = job["algo"]
    if job.get("noise", "white") != "white":
        extra["noise"] = job["noise"]
    if job.get("demos"):
        job["env_kwargs"] = {**job.get("env_kwargs", {}), **bc_env_kwargs(job)}
        extra.update(ensure_demos(job))
    try:
        res = train(job["env_id"], mode=job["mode"], cost=job["cost"], dynamics=job["dynamics"],
                    timesteps=job["timesteps"], seed=job["seed"], out=d, resume=True,
                    n_envs=job["n_envs"] or None, config=job["config"] or None, eval_freq=job["eval_freq"],
                    save_freq=job["save_freq"], n_eval_episodes=job["eval_episodes_curve"], progress_bar=False,
                    progress=progress, env_overrides=job.get("env_kwargs") or None,
                    hyper_overrides=job.get("hyper") or None, **extra)
    except TrainingInterrupted as exc:  # Ctrl-C / SIGTERM: checkpointed at the end of the rollout
        print(f"{_label(job)} {exc}", flush=True)
        sys.exit(128 + exc.signum)
    print(f"{_label(job)} trained "
          f"{res.num_timesteps} steps in {res.total_seconds / 60:.1f} min ({res.steps_per_second:.0f} steps/s "
          f"this session)", flush=True)
    evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])
