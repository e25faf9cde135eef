"""`swimenv tune` as issue 19 found it: two workers started at once on a fresh SQLite file (one died
on the schema creation), `--json` with 44 lines of logs before its JSON, and a best-entry YAML whose
"use with:" command failed until --cost was added."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("rl_zoo3")

from swimenv.cli import build_parser  # noqa: E402
from swimenv.rl.config import load_hyperparams  # noqa: E402

ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")

# each process waits until the same wall-clock instant, then creates the study on a fresh file
RACE = """
import sys, time
from swimenv.rl.tune import _storage_url, prepare_study
url, start = sys.argv[1], float(sys.argv[2])
u = _storage_url(url)
while time.time() < start:
    pass
prepare_study(u, "race")
import optuna
print(len(optuna.load_study(study_name="race", storage=u).get_trials()))
"""


def test_two_processes_create_one_study_on_a_fresh_sqlite_file(tmp_path):
    # without prepare_study's retries, optuna.create_study(load_if_exists=True) from two processes
    # at the same instant failed in 8 of 24 starts here ("table ... already exists", UNIQUE constraint)
    for k in range(4):
        db = tmp_path / f"race{k}.db"
        start = f"{time.time() + 6.0:.3f}"  # both have imported by then (~3 s)
        procs = [subprocess.Popen([sys.executable, "-c", RACE, f"sqlite:///{db}", start], env=ENV,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
        for p in procs:
            out, err = p.communicate(timeout=120)
            assert p.returncode == 0, err[-2000:]
            assert out.strip() == "0"
        studies = optuna.get_all_study_summaries(storage=f"sqlite:///{db}")
        assert [s.study_name for s in studies] == ["race"]


def _worker(tmp: Path, log: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "swimenv.cli", "tune", "--env", "swimenv/Jellyfish-v0", "--trials", "1",
           "--timesteps", "64", "--storage", "sqlite:///fresh.db", "--env-kwarg", "episode_seconds=0.02",
           "--hyper", "n_envs=1", "--n-evaluations", "1", "--eval-episodes", "1",
           "--sampler", "random", "--pruner", "none", "--log-folder", log, "--cost", "torque", "--json"]
    return subprocess.Popen(cmd, cwd=tmp, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_tune_workers_on_a_fresh_sqlite_file_json_and_use_with(tmp_path):
    procs = [_worker(tmp_path, f"logs{k}") for k in range(2)]  # started together, no study created first
    results = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-3000:]
        lines = out.strip().splitlines()
        assert len(lines) == 1, out[-3000:]  # --json: stdout is the result alone, the logs went to stderr
        results.append(json.loads(lines[0]))
    trials = optuna.load_study(study_name=results[0]["study_name"], storage=f"sqlite:///{tmp_path / 'fresh.db'}")
    assert len(trials.get_trials()) == 2  # both workers ran their trial in the one study
    res = max(results, key=lambda r: r["n_trials"])
    assert res["n_trials"] == 2 and res["entry_key"] == "swimenv/Jellyfish-v0:torque:torque"
    yml = tmp_path / res["config_out"]
    assert res["entry"]["n_envs"] == 1  # the --hyper the trials ran with is what the entry records
    header = [ln for ln in yml.read_text().splitlines() if ln.startswith("#")]
    use = next(ln for ln in header if "swimenv train" in ln).lstrip("# ").strip()
    argv = shlex.split(use)
    assert argv[:2] == ["swimenv", "train"]
    args = build_parser().parse_args(argv[1:])  # the printed command is one the CLI accepts ...
    assert (args.env, args.mode, args.cost, args.algo) == ("swimenv/Jellyfish-v0", "torque", "torque", "ppo")
    # ... and the entry it names is found by train's lookup with those flags (without --cost it was not)
    hp = load_hyperparams(args.env, args.mode, path=tmp_path / args.config, cost=args.cost)  # run from tmp_path
    assert hp.key == "swimenv/Jellyfish-v0:torque:torque"
