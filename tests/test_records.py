"""Training records: damaged files are named and refused or fallen back from, never silently
retrained over; nothing is written for bad arguments; records hold relative paths.

One tiny run (384 steps, 128-step rollouts, 0.1 s episodes) is trained once and copied per case.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from swimenv.cli import main
from swimenv.rl.records import checkpoint_candidates, read_eval_rows, trim_monitors, truncate_csv

ENV = "swimenv/Jellyfish-v0"
SMOKE = ["--env-kwarg", "episode_seconds=0.1", "--hyper", "n_envs=2", "--hyper", "n_steps=64", "--hyper",
         "batch_size=64", "--hyper", "n_epochs=1", "--hyper", "policy_kwargs=dict(net_arch=[16])"]


def _train(out: Path, steps: int, *extra: str) -> int:
    return main(["train", "--env", ENV, "--timesteps", str(steps), "--seed", "2", "--out", str(out),
                 "--eval-freq", "128", "--save-freq", "128", "--eval-episodes", "1", "--no-progress", *SMOKE, *extra])


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "run"
    assert _train(out, 384) == 0
    return out


def _copy(trained: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(trained, dst)
    return dst


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_checkpoints_have_their_own_records_and_relative_paths(trained):
    cands, notes = checkpoint_candidates(trained)
    assert [c["num_timesteps"] for c in cands] == [384, 256] and not notes  # the two newest
    for name in ("result.json", "checkpoints/latest.json", "best/best.json"):
        text = (trained / name).read_text()
        assert str(trained) not in text and str(trained.parent) not in text
    res = json.loads((trained / "result.json").read_text())
    assert res["out_dir"] == "." and res["model_path"] == "model.zip"


def test_garbage_latest_json_falls_back_to_the_checkpoint_records(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    (out / "checkpoints" / "latest.json").write_text("garbage{")
    assert _train(out, 512, "--resume") == 0
    err = capsys.readouterr().err
    assert "latest.json: unreadable" in err and "from the checkpoint at 384 steps" in err
    assert json.loads((out / "result.json").read_text())["num_timesteps"] == 512


def test_corrupt_newest_checkpoint_falls_back_to_the_older_one(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    (out / "checkpoints" / "step_0000000384.zip").write_bytes(b"PK\x03\x04 truncated")
    assert _train(out, 512, "--resume") == 0
    err = capsys.readouterr().err
    assert "checkpoint at 384 steps unusable" in err and "falling back to the older one at 256 steps" in err
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 512 and res["session_timesteps"] == 256
    # the learning curve was cut back to 256 and continued: one row per 128 steps
    assert [r["timesteps"] for r in read_eval_rows(out / "eval.csv")] == [128, 256, 384, 512]


def test_corrupt_statistics_without_fallback_is_a_one_line_error_naming_the_file(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    for f in (out / "checkpoints").glob("step_0000000256.*"):
        f.unlink()
    (out / "checkpoints" / "step_0000000384.vecnormalize.pkl").write_bytes(b"\x80\x04garbage")
    model_before = (out / "model.zip").read_bytes()
    capsys.readouterr()
    assert _train(out, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert "step_0000000384.vecnormalize.pkl" in line and "--restart" in line
    assert (out / "model.zip").read_bytes() == model_before  # nothing retrained over it


def test_garbage_run_json_is_an_error_naming_it(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    (out / "run.json").write_text("[1, 2")
    capsys.readouterr()
    assert _train(out, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert str(out / "run.json") in line and "not valid JSON" in line


def test_killed_between_model_and_result_finishes_without_training(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    (out / "result.json").unlink()
    assert _train(out, 384, "--resume") == 0
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 384 and res["session_timesteps"] == 0
    assert _train(out, 384, "--resume") == 0 and "already trained" in capsys.readouterr().out


def test_run_stopped_before_its_first_checkpoint_restarts_from_zero_and_says_so(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    for f in (out / "checkpoints").iterdir():  # the folder is made before run.json; it stays, empty
        f.unlink()
    for name in ("result.json", "model.zip"):
        (out / name).unlink()
    assert _train(out, 256, "--resume") == 0
    assert "no checkpoint yet" in capsys.readouterr().err
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 256 and not res["resumed"]
    assert [r["timesteps"] for r in read_eval_rows(out / "eval.csv")] == [128, 256]


def test_a_model_without_its_record_is_not_taken_for_a_checkpoint(trained, tmp_path, capsys):
    # a kill between a checkpoint's model and its record leaves the model alone: not a checkpoint
    out = _copy(trained, tmp_path)
    ck = out / "checkpoints"
    shutil.copyfile(ck / "step_0000000384.zip", ck / "step_0000000512.zip")
    assert [c["num_timesteps"] for c in checkpoint_candidates(out)[0]] == [384, 256]
    assert _train(out, 512, "--resume") == 0
    assert "from the checkpoint at 384 steps" in capsys.readouterr().err


@pytest.mark.parametrize("extra, needle", [
    (["--cost", "bogus"], "cost"),
    (["--hyper", "bogus=1"], "bogus"),
    (["--eval-freq", "-1"], "--eval-freq"),
    (["--save-freq", "0"], "--save-freq"),
    (["--env-kwarg", "bogus=1"], "bogus"),
    # hyperparameters outside their range (issue 19): refused with the range, before anything is written
    (["--hyper", "gamma=2"], "gamma must be a number in (0, 1], got 2"),
    (["--hyper", "gamma=0"], "gamma must be a number in (0, 1]"),
    (["--hyper", "gamma=NaN"], "gamma must be a number in (0, 1]"),
    (["--hyper", "gae_lambda=1.5"], "gae_lambda must be a number in (0, 1]"),
    (["--hyper", "learning_rate=0"], "learning_rate must be a number > 0"),
    (["--hyper", "learning_rate=lin_-1e-3"], "learning_rate must be a number > 0"),
    (["--hyper", "learning_rate=fast"], "learning_rate must be a number > 0"),
    (["--hyper", "n_steps=0"], "n_steps must be an integer >= 1"),
    (["--hyper", "n_steps=12.5"], "n_steps must be an integer >= 1"),
    (["--hyper", "batch_size=-4"], "batch_size must be an integer >= 1"),
    (["--hyper", "n_epochs=0"], "n_epochs must be an integer >= 1"),
    (["--hyper", "clip_range=0"], "clip_range must be a number > 0"),
    (["--hyper", "ent_coef=-0.1"], "ent_coef must be a number >= 0"),
    (["--hyper", "max_grad_norm=0"], "max_grad_norm must be a number > 0"),
    (["--verbose", "5"], "--verbose must be 0, 1 or 2"),
    (["--verbose", "-1"], "--verbose must be 0, 1 or 2"),
    (["--mode", "torque", "--env-kwarg", "action_mode=servo"], "action_mode='servo' contradicts --mode torque"),
    (["--mode", "servo", "--env-kwarg", "action_mode=torque"], "action_mode='torque' contradicts --mode servo"),
    (["--restart", "--resume"], "give one of them"),
    (["--timesteps", "100000000000"], "--timesteps must be in [1, 1e+10]"),
    (["--cost", "torque_rate", "--env-kwarg", "cost=power"], "contradicts --cost torque_rate"),
    (["--dynamics", "bilinear", "--env-kwarg", "dynamics=nonlinear"], "contradicts --dynamics bilinear"),
])
def test_bad_arguments_write_nothing(tmp_path, capsys, extra, needle):
    out = tmp_path / "run"
    assert _train(out, 128, *extra) == 2
    assert needle in _one_line_error(capsys)
    assert not out.exists()


def test_eval_freq_zero_means_no_evaluation(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--env", ENV, "--timesteps", "128", "--out", str(out), "--eval-freq", "0",
                 "--no-progress", *SMOKE]) == 0
    assert not (out / "eval.csv").exists() and (out / "model.zip").is_file()


def test_csv_and_monitor_trimming(tmp_path):
    p = tmp_path / "eval.csv"
    p.write_text("timesteps,wall_seconds,mean_reward,std_reward,mean_cost,v_x,abs_v_y,positive_power,"
                 "gait_frequency,success_rate,diverged_rate\n128,1,-1,0,,,,,,0,0\n256,2,-2,0,,,,,,0,0\n384,3,-3")
    assert [r["timesteps"] for r in truncate_csv(p, 300)] == [128, 256]  # the cut-off line is dropped too
    assert [r["timesteps"] for r in read_eval_rows(p)] == [128, 256]
    mon = tmp_path / "monitor"
    mon.mkdir()
    (mon / "0.monitor.csv").write_text("#{}\nr,l,t\n1,100,0.1\n2,100,0.2\n")
    (mon / "1.monitor.csv").write_text("#{}\nr,l,t\n3,100,0.1\n")
    trim_monitors(mon, {"file": "0.monitor.csv", "bytes": len("#{}\nr,l,t\n1,100,0.1\n")})
    assert sorted(f.name for f in mon.iterdir()) == ["0.monitor.csv"]
    assert (mon / "0.monitor.csv").read_text().splitlines()[-1] == "1,100,0.1"


def test_sigterm_checkpoints_at_the_end_of_the_rollout_and_stops(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "swimenv.cli", "train", "--env", ENV, "--timesteps", "1000000", "--out", str(out),
           "--eval-freq", "0", "--save-freq", "1000000", "--no-progress", *SMOKE]
    proc = subprocess.Popen(cmd, cwd=Path(__file__).resolve().parents[1], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    t0 = time.time()
    while time.time() - t0 < 60 and proc.poll() is None and not list(out.glob("monitor/*.monitor.csv")):
        time.sleep(0.05)  # until it trains
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err.decode()[-500:]
    assert "checkpoint saved; continue with --resume" in err.decode()
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["num_timesteps"] > 0 and ck["num_timesteps"] % 128 == 0  # a rollout boundary (2 x 64 steps)


def test_wall_time_checkpoints_between_rollouts(tmp_path):
    out = tmp_path / "run"
    # step checkpoints effectively off; a wall-time interval shorter than a rollout checkpoints at each boundary
    assert main(["train", "--env", ENV, "--timesteps", "384", "--out", str(out), "--eval-freq", "0",
                 "--save-freq", "1000000", "--save-seconds", "1e-6", "--no-progress", *SMOKE]) == 0
    steps = [c["num_timesteps"] for c in checkpoint_candidates(out)[0]]
    assert steps == [384, 256]  # 128 and 256 were taken (only the two newest kept), 384 at the end
    assert all(s % 128 == 0 for s in steps)  # rollout boundaries (2 bodies x 64 steps)


def test_self_contact_ends_count_as_terminations_in_the_metrics():
    import numpy as np

    from swimenv.rl.evaluate import episode_metrics, summarize

    T, dt = 40, 1e-3  # an episode that ended by self-contact after 40 ms, inside the 0.5 s transient
    tr = {k: np.zeros(T) for k in ("cost_rate", "v_x", "v_y", "heading", "power", "positive_power", "reward")}
    tr.update(phi=np.zeros((T, 3)), diverged=False, self_contact=True)
    m = episode_metrics(tr, dt, -0.1, transient=0.5)
    assert m.self_contact and not m.success and np.isnan(m.v_x)
    import dataclasses

    s = summarize([m, dataclasses.replace(m, self_contact=False, diverged=True)])
    assert s["diverged_rate"] == 0.5 and s["self_contact_rate"] == 0.5 and s["terminated_rate"] == 1.0
