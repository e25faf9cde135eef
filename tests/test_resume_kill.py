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
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from swimenv.rl.train import train

REPO = Path(__file__).resolve().parents[1]
ENV = "swimenv/Jellyfish-v0"
BUDGET = 20_000  # not a multiple of the 1024-step rollout: SB3 stops at the first rollout boundary past it
EVAL_FREQ = 4096
HYPER = {"n_envs": 2, "n_steps": 512, "batch_size": 256, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[16])"}
ENV_KW = {"episode_seconds": 0.2}
ROLLOUT = HYPER["n_envs"] * HYPER["n_steps"]


def _cmd(out: Path) -> list[str]:
    cmd = [sys.executable, "-m", "swimenv.cli", "train", "--env", ENV, "--mode", "torque", "--timesteps",
           str(BUDGET), "--seed", "5", "--out", str(out), "--save-freq", str(ROLLOUT), "--eval-freq", str(EVAL_FREQ),
           "--eval-episodes", "2", "--no-progress", "--resume"]
    for k, v in ENV_KW.items():
        cmd += ["--env-kwarg", f"{k}={json.dumps(v)}"]
    for k, v in HYPER.items():
        cmd += ["--hyper", f"{k}={v if isinstance(v, str) else json.dumps(v)}"]
    return cmd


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
    # the uninterrupted reference, in this process
    ref = tmp_path / "ref"
    res_ref = train(ENV, mode="torque", timesteps=BUDGET, seed=5, out=ref, save_freq=ROLLOUT, eval_freq=EVAL_FREQ,
                    n_eval_episodes=2, env_overrides=ENV_KW, hyper_overrides=dict(HYPER), log=lambda m: None)
    expected = -(-BUDGET // ROLLOUT) * ROLLOUT
    assert res_ref.num_timesteps == expected  # SB3 finishes the rollout that crosses the budget

    out = tmp_path / "killed"
    rng = np.random.default_rng(20261216)  # random kill moments, reproducible choice
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    kills, progress = 0, []
    for _ in range(12):
        if kills >= 5:
            break
        start = time.time()
        proc = subprocess.Popen(_cmd(out), cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # wait until this session trains (it opens its own monitor file), then kill after a random delay
        while time.time() - start < 60 and proc.poll() is None:
            if any(f.stat().st_mtime >= start for f in (out / "monitor").glob("*.monitor.csv")):
                break
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.0, 1.6)))
        if proc.poll() is not None:  # finished (or failed) before the kill
            err = proc.stderr.read().decode()
            assert proc.returncode == 0, err[-800:]
            break
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
        kills += 1
        latest = out / "checkpoints" / "latest.json"
        progress.append(json.loads(latest.read_text())["num_timesteps"] if latest.exists() else 0)
    assert kills >= 5, f"only {kills} kills before the run finished (checkpoints {progress})"
    assert progress[-1] > 0  # the kills did not all fall before the first checkpoint
    # the last session, uninterrupted
    done = subprocess.run(_cmd(out), cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-800:]
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == res_ref.num_timesteps
    assert res["resumed"] and res["out_dir"] == "." and res["model_path"] == "model.zip"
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
    # the monitor logs hold no discarded work: their episodes fit in the steps trained
    assert _monitor_steps(out) <= res["num_timesteps"]
    # no record holds an absolute path
    for rec in [out / "result.json", out / "checkpoints" / "latest.json", out / "best" / "best.json"]:
        assert str(tmp_path) not in rec.read_text()
