"""swimenv tune (issue 13): two worker processes share one Optuna study on one SQLite storage, and
the best trial comes back as an entry `swimenv train` reads."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("rl_zoo3")

from swimenv.rl.config import load_hyperparams  # noqa: E402

# cheap trials, enqueued so the test's duration does not depend on what the sampler draws: rollouts
# of 32 steps x 2 envs, one epoch, a tiny net (rl-zoo's PPO parameter names and ranges)
CHEAP = {"batch_size_pow": 5, "n_steps_pow": 5, "one_minus_gamma": 1e-3, "one_minus_gae_lambda": 0.05,
         "learning_rate": 3e-4, "ent_coef": 1e-6, "clip_range": 0.2, "n_epochs": 1, "max_grad_norm": 0.5,
         "net_arch": "tiny", "activation_fn": "tanh"}


def _worker(tmp: Path, study: str, log: str) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "swimenv.cli", "tune", "--env", "swimenv/Jellyfish-v0", "--trials", "2",
           "--timesteps", "128", "--storage", "sqlite:///tune.db", "--study-name", study,
           "--env-kwarg", "episode_seconds=0.02", "--hyper", "n_envs=2", "--n-evaluations", "2",
           "--eval-episodes", "1", "--log-folder", log, "--json"]
    return subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_workers_share_one_study(tmp_path):
    study = "shared"
    st = optuna.create_study(study_name=study, storage=f"sqlite:///{tmp_path / 'tune.db'}", direction="maximize")
    for k in range(4):
        st.enqueue_trial({**CHEAP, "learning_rate": 3e-4 * (k + 1)})
    procs = [_worker(tmp_path, study, f"logs{k}") for k in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:]
        outs.append(json.loads(out.strip().splitlines()[-1]))
    trials = optuna.load_study(study_name=study, storage=f"sqlite:///{tmp_path / 'tune.db'}").get_trials()
    numbers = sorted(t.number for t in trials)
    assert numbers == [0, 1, 2, 3]  # 2 workers x 2 trials, no collision, nothing lost
    workers = {t.user_attrs.get("worker") for t in trials}
    assert len(workers) == 2  # both workers added trials
    # every trial ran one of the enqueued cheap configurations (each taken by exactly one worker)
    assert sorted(round(t.params["learning_rate"] / 3e-4) for t in trials) == [1, 2, 3, 4]
    # the best trial, written as an entry in our format, is read by swimenv train's loader
    res = max(outs, key=lambda r: r["n_trials"])
    assert res["n_trials"] == 4 and res["entry_key"] == "swimenv/Jellyfish-v0:torque:power"
    hp = load_hyperparams("swimenv/Jellyfish-v0", "torque", path=tmp_path / res["config_out"], cost="power")
    assert hp.key == "swimenv/Jellyfish-v0:torque:power"
    assert hp.policy_kwargs["log_std_init"] == -3.5  # the entry's initial noise is kept
    # batch 2^5 = 32 is raised to the floor of 64, which is also the rollout (32 steps x 2 envs)
    assert hp.algo_kwargs["n_steps"] == 32 and hp.algo_kwargs["batch_size"] == 64


def test_bad_arguments_are_refused(tmp_path):
    from swimenv.rl.tune import tune

    with pytest.raises(ValueError, match="mode"):
        tune("swimenv/Jellyfish-v0", mode="residual")
    with pytest.raises(ValueError, match="storage"):
        tune("swimenv/Jellyfish-v0", storage="tune.db")
    with pytest.raises(ValueError, match="unknown env id"):
        tune("swimenv/Nope-v0", storage="sqlite:///x.db")
    with pytest.raises(ValueError, match="trials"):
        tune("swimenv/Jellyfish-v0", trials=0)
