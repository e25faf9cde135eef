"""One small training killed with SIGKILL at >= 5 random (seeded) moments and resumed each time
ends exactly like an uninterrupted one: the same step count, the same evaluation steps in a
continuous eval.csv, a best model, and monitor logs that hold no discarded work.

Kept small (torque mode, 20k steps, 2 bodies, 0.2 s episodes, a 16-unit net): ~1 min on 2 cores.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import multiprocessing
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from swimenv.rl.records import make_venv
from swimenv.rl.train import train

ENV = "swimenv/Jellyfish-v0"
BUDGET = 20_000  # not a multiple of the 1024-step rollout: SB3 stops at the first rollout boundary past it
EVAL_FREQ = 4096
HYPER = {"n_envs": 2, "n_steps": 512, "batch_size": 256, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"}
ENV_KW = {"episode_seconds": 0.2}
ROLLOUT = HYPER["n_envs"] * HYPER["n_steps"]


def _train(out: Path, **kw):
    return train(ENV, mode="torque", timesteps=BUDGET, seed=5, out=out, save_freq=ROLLOUT, eval_freq=EVAL_FREQ,
                 n_eval_episodes=2, env_overrides=ENV_KW, hyper_overrides=dict(HYPER), resume=True, **kw)


def _child(out: str) -> None:
    """A training session in a forked process (killed with SIGKILL by the test)."""
    code = 1
    try:
        _train(Path(out), log=lambda m: None)
        code = 0
    finally:
        os._exit(code)  # never run the parent's (pytest's) exit handlers


def _eval_steps(out: Path) -> list[int]:
    with open(out / "eval.csv", newline="") as fh:
        return [int(r["timesteps"]) for r in csv.DictReader(fh)]


def _monitor_steps(out: Path) -> int:
    """Env steps in the completed training episodes of all monitor files."""
    total = 0
    for f in (out / "monitor").glob("*.monitor.csv"):
        lines = f.read_text().splitlines()[2:]
        total += sum(int(float(line.split(",")[1])) for line in lines if line)
    return total


def test_sigkill_at_random_points_then_resume_ends_like_an_uninterrupted_run(tmp_path):
    # Sessions are forked from this process (imports and the env's model already loaded, so each
    # starts in a fraction of a second) and killed with SIGKILL, which no handler can intercept.
    import stable_baselines3  # noqa: F401  (imported before forking; no torch work happens here until the end)

    make_venv(ENV, 1, 0, ENV_KW).close()  # warm the model cache (gait solve, compiled kernels)
    ctx = multiprocessing.get_context("fork")
    out = tmp_path / "killed"
    rng = np.random.default_rng(20261216)  # random kill moments, reproducible choice
    kills, progress = 0, []
    for _ in range(12):
        if kills >= 5:
            break
        start = time.time()
        proc = ctx.Process(target=_child, args=(str(out),))
        proc.start()
        # wait until this session trains (it opens its own monitor file), then kill after a random delay
        while time.time() - start < 60 and proc.is_alive():
            if any(f.stat().st_mtime >= start for f in (out / "monitor").glob("*.monitor.csv")):
                break
            time.sleep(0.01)
        latest = out / "checkpoints" / "latest.json"
        if kills >= 2:  # on a loaded machine a rollout can outlast the delays: let later kills fall after a checkpoint
            while time.time() - start < 120 and proc.is_alive() and not latest.exists():
                time.sleep(0.01)
        time.sleep(float(rng.uniform(0.2, 2.5)))
        if not proc.is_alive():  # finished before the kill
            assert proc.exitcode == 0
            break
        os.kill(proc.pid, signal.SIGKILL)
        proc.join()
        kills += 1
        progress.append(json.loads(latest.read_text())["num_timesteps"] if latest.exists() else 0)
    assert kills >= 5, f"only {kills} kills before the run finished (checkpoints {progress})"
    assert progress[-1] > 0  # the kills did not all fall before the first checkpoint
    print(f"kills: {kills}, checkpoint after each: {progress}")
    # the last session, uninterrupted (here, then the reference: no fork after torch has worked)
    res = _train(out, log=lambda m: None)
    # the uninterrupted reference
    ref = tmp_path / "ref"
    res_ref = _train(ref, log=lambda m: None)
    expected = -(-BUDGET // ROLLOUT) * ROLLOUT
    assert res_ref.num_timesteps == expected  # SB3 finishes the rollout that crosses the budget
    assert res.num_timesteps == res_ref.num_timesteps and res.resumed
    rec = json.loads((out / "result.json").read_text())
    assert rec["num_timesteps"] == expected and rec["out_dir"] == "." and rec["model_path"] == "model.zip"
    # the learning curve: one evaluation per EVAL_FREQ steps of the run, at the same steps as the
    # uninterrupted run (each at the first vector step past a multiple of EVAL_FREQ), none lost or doubled
    steps = _eval_steps(out)
    assert steps == _eval_steps(ref)
    assert len(steps) == expected // EVAL_FREQ
    for k, s in enumerate(steps, start=1):
        assert k * EVAL_FREQ <= s < k * EVAL_FREQ + HYPER["n_envs"]
    # a best model, and its record agrees with the learning curve's best row
    best = json.loads((out / "best" / "best.json").read_text())
    assert (out / "best" / "model.zip").is_file() and (out / "best" / "model.vecnormalize.pkl").is_file()
    with open(out / "eval.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    top = max(rows, key=lambda r: float(r["mean_reward"]))
    assert best["num_timesteps"] == int(top["timesteps"])
    # the monitor logs hold the episodes of the work kept, and none of the work discarded: their
    # steps fit in the steps trained, short only by the episodes unfinished when a session ended
    # (at most n_envs x 200 steps per session; without the trimming the ~5 discarded partial
    # rollouts, up to 1024 steps each, would be counted too)
    sessions = len(list((out / "monitor").glob("*.monitor.csv")))
    logged = _monitor_steps(out)
    assert res.num_timesteps - sessions * HYPER["n_envs"] * 200 <= logged <= res.num_timesteps
    # no record holds an absolute path
    for rec in [out / "result.json", out / "checkpoints" / "latest.json", out / "best" / "best.json"]:
        assert str(tmp_path) not in rec.read_text()
