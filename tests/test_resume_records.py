"""Resume records that do not lie (issue 19) and models without the machine's paths (issue 18).

* A hyperparameter changed on ``--resume`` is either applied to the loaded model and recorded
  (``learning_rate``) or refused with one line naming it (``n_steps``, SAC's ``buffer_size``).
* A damaged or missing eval.csv, run.json or checkpoints/ folder is named, never rebuilt or wiped;
  ``--restart`` starts over explicitly.
* A checkpoint record's step count is checked against its file names and its model's own
  ``num_timesteps``.
* A saved model holds no absolute path (SB3 stores ``tensorboard_log`` in the archive's data).

One tiny run (384 steps, 128-step rollouts, 0.1 s episodes) is trained once and copied per case.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from swimenv.cli import main
from swimenv.rl.records import read_eval_rows

ENV = "swimenv/Jellyfish-v0"
SMOKE = ["--env-kwarg", "episode_seconds=0.1", "--hyper", "n_envs=2", "--hyper", "n_steps=64", "--hyper",
         "batch_size=64", "--hyper", "n_epochs=1", "--hyper", "policy_kwargs=dict(net_arch=[16])"]


def _train(out: Path, steps: int, *extra: str) -> int:
    return main(["train", "--env", ENV, "--timesteps", str(steps), "--seed", "4", "--out", str(out),
                 "--eval-freq", "128", "--save-freq", "128", "--eval-episodes", "1", "--no-progress", *SMOKE, *extra])


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("res") / "run"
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


def _snapshot(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------- no absolute paths
def test_saved_models_hold_no_absolute_path(tmp_path):
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    # 2048 steps with a lin_ schedule (a closure would be pickled by value, with its source file's path)
    assert main(["train", "--env", ENV, "--timesteps", "2048", "--out", str(out), "--eval-freq", "1024",
                 "--save-freq", "1024", "--eval-episodes", "1", "--no-progress", *SMOKE,
                 "--hyper", "learning_rate=lin_3e-4"]) == 0
    assert list((out / "tb").rglob("events.out.tfevents.*"))  # TensorBoard still logs into OUT/tb
    needles = {os.getcwd(), "/work", "/tmp", str(tmp_path), str(Path(__file__).resolve().parents[1])}
    zips = [out / "model.zip", out / "best" / "model.zip", *sorted((out / "checkpoints").glob("step_*.zip"))]
    assert len(zips) == 4
    for z in zips:
        with zipfile.ZipFile(z) as zf:
            blobs = {m: zf.read(m) for m in zf.namelist()}
        # the data member's pickled objects (policy class, spaces, schedules ...) are base64 inside its JSON
        blobs.update({f"data:{k}": base64.b64decode(v[":serialized:"])
                      for k, v in json.loads(blobs["data"]).items() if isinstance(v, dict) and ":serialized:" in v})
        assert "data:lr_schedule" in blobs
        for member, blob in blobs.items():
            for needle in needles:
                assert needle.encode() not in blob, f"{z.name}:{member} holds {needle!r}"
    model = PPO.load(out / "model.zip")
    assert model.tensorboard_log is None
    assert model.lr_schedule(1.0) == pytest.approx(3e-4) and model.lr_schedule(0.5) == pytest.approx(1.5e-4)


# ---------------------------------------------------------------------------- hyperparameters on resume
def _policy_params(path: Path) -> np.ndarray:
    from stable_baselines3 import PPO

    model = PPO.load(path)
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_resume_with_a_new_learning_rate_applies_and_records_it(trained, tmp_path, capsys):
    from stable_baselines3 import PPO

    out = _copy(trained, tmp_path)
    before = _policy_params(out / "checkpoints" / "step_0000000384.zip")
    old_lr = json.loads((out / "run.json").read_text())["hyperparams"]["algo_kwargs"]["learning_rate"]
    assert old_lr == pytest.approx(3e-4)  # the entry's
    with pytest.warns(UserWarning, match="learning_rate=1e-09"):
        assert _train(out, 512, "--resume", "--hyper", "learning_rate=1e-9") == 0
    run = json.loads((out / "run.json").read_text())
    assert run["hyperparams"]["algo_kwargs"]["learning_rate"] == 1e-9
    assert run["hyperparam_changes"] == [{"at_timesteps": 384,
                                          "changes": {"learning_rate": {"from": old_lr, "to": 1e-9}}}]
    # the model learnt with it: its schedule and its optimiser hold 1e-9 ...
    model = PPO.load(out / "model.zip")
    assert model.learning_rate == 1e-9 and model.lr_schedule(1.0) == 1e-9
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(1e-9)
    # ... and one rollout of updates (2 Adam steps of size <~ lr each) moved no weight by more than
    # 1e-6; at the old 3e-4 the same updates move weights by ~1e-4
    assert np.abs(_policy_params(out / "model.zip") - before).max() < 1e-6
    # the next resume keeps the history and adds nothing (nothing changed)
    assert _train(out, 640, "--resume", "--hyper", "learning_rate=1e-9") == 0
    assert json.loads((out / "run.json").read_text())["hyperparam_changes"] == run["hyperparam_changes"]


def test_resume_with_a_hyperparameter_the_model_cannot_take_is_refused(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    before = _snapshot(out)
    capsys.readouterr()
    assert _train(out, 512, "--resume", "--hyper", "n_steps=32") == 2
    line = _one_line_error(capsys)
    assert "hyperparameter n_steps is 32" in line and "trained with 64" in line and "--hyper n_steps=64" in line
    assert _snapshot(out) == before  # nothing written


def test_sac_buffer_size_changed_on_resume_is_refused(tmp_path):
    from swimenv.rl.train import train

    out = tmp_path / "sac"
    kw = dict(algo="sac", out=out, seed=1, eval_freq=0, log=lambda m: None)
    train("Pendulum-v1", timesteps=200, **kw)
    with pytest.raises(ValueError, match=r"hyperparameter buffer_size is 100 .* trained with 5000") as exc:
        train("Pendulum-v1", timesteps=400, resume=True, hyper_overrides={"buffer_size": 100}, **kw)
    assert "\n" not in str(exc.value)
    assert json.loads((out / "run.json").read_text())["hyperparams"]["algo_kwargs"]["buffer_size"] == 5000


# ---------------------------------------------------------------------------- damaged or missing records
@pytest.mark.parametrize("damage, needle", [
    ("garbage", "not a learning curve"),
    ("bad_row", "line 3 is not a row of the learning curve"),
    ("missing", "missing, the checkpoint at 384 steps records 3 evaluations"),
    ("lost_rows", "holds 1 evaluations up to step 384, the checkpoint records 3"),
])
def test_damaged_or_missing_eval_csv_is_named_not_rebuilt(trained, tmp_path, capsys, damage, needle):
    out = _copy(trained, tmp_path)
    csv_path = out / "eval.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    assert len(lines) == 4  # header + evaluations at 128, 256, 384
    if damage == "garbage":
        csv_path.write_text("this is not\na learning curve\n")
    elif damage == "bad_row":
        csv_path.write_text(lines[0] + lines[1] + "garbage,,\n" + lines[3])
    elif damage == "missing":
        csv_path.unlink()
    else:
        csv_path.write_text(lines[0] + lines[1])
    before = _snapshot(out)
    capsys.readouterr()
    assert _train(out, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert str(csv_path) in line and needle in line and "--restart" in line
    assert _snapshot(out) == before  # neither rebuilt nor wiped


def test_a_line_cut_off_by_a_kill_is_not_damage(trained, tmp_path):
    out = _copy(trained, tmp_path)
    with open(out / "eval.csv", "a") as fh:
        fh.write("512,9.9,-1.2")  # no newline: the row being written when the process was killed
    assert _train(out, 512, "--resume") == 0
    assert [r["timesteps"] for r in read_eval_rows(out / "eval.csv")] == [128, 256, 384, 512]


def test_deleted_checkpoints_folder_is_named_and_restart_starts_over(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    shutil.rmtree(out / "checkpoints")
    before = _snapshot(out)
    capsys.readouterr()
    assert _train(out, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert str(out / "checkpoints") in line and "missing" in line and "--restart" in line
    assert _snapshot(out) == before  # eval.csv, best/, model.zip kept
    (out / "notes.txt").write_text("mine")  # not a record of the run: --restart leaves it
    assert _train(out, 256, "--restart") == 0
    assert "--restart: removed" in capsys.readouterr().err
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 256 and not res["resumed"]
    assert [r["timesteps"] for r in read_eval_rows(out / "eval.csv")] == [128, 256]
    assert (out / "notes.txt").read_text() == "mine"


def test_records_without_run_json_are_named(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    shutil.rmtree(out / "checkpoints")
    (out / "run.json").unlink()
    capsys.readouterr()
    assert _train(out, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert str(out / "run.json") in line and "missing beside" in line and "eval.csv" in line
    assert (out / "eval.csv").is_file()
    # and without --resume it is refused as a run, not trained over
    assert _train(out, 512) == 2 and "already holds a training run" in _one_line_error(capsys)


def test_a_checkpoint_record_edited_to_1e9_steps_is_not_believed(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    ck = out / "checkpoints"
    for name in ("step_0000000384.json", "latest.json"):
        rec = json.loads((ck / name).read_text())
        rec["num_timesteps"] = 10**9
        (ck / name).write_text(json.dumps(rec))
    assert _train(out, 512, "--resume") == 0
    err = capsys.readouterr().err
    assert "step_0000000384.json: unreadable checkpoint record (it records num_timesteps 1000000000" in err
    assert "from the checkpoint at 256 steps" in err
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 512 and res["session_timesteps"] == 256
    # with no older checkpoint to fall back on, it is a one-line error naming the record
    out2 = _copy(trained, tmp_path / "b")
    for f in (out2 / "checkpoints").glob("step_0000000256.*"):
        f.unlink()
    rec = json.loads((out2 / "checkpoints" / "step_0000000384.json").read_text())
    rec["num_timesteps"] = 10**9
    for name in ("step_0000000384.json", "latest.json"):
        (out2 / "checkpoints" / name).write_text(json.dumps(rec))
    capsys.readouterr()
    assert _train(out2, 512, "--resume") == 2
    line = _one_line_error(capsys)
    assert "1000000000" in line and "step_0000000384.json" in line


def test_a_checkpoint_whose_model_holds_another_step_count_is_refused(trained, tmp_path, capsys):
    out = _copy(trained, tmp_path)
    ck = out / "checkpoints"
    for suffix in (".zip", ".vecnormalize.pkl"):  # the 256-step model under the 384-step names
        shutil.copyfile(ck / f"step_0000000256{suffix}", ck / f"step_0000000384{suffix}")
    assert _train(out, 512, "--resume") == 0
    err = capsys.readouterr().err
    assert "records 384 steps, its model step_0000000384.zip holds 256" in err
    assert "falling back to the older one at 256 steps" in err
    assert json.loads((out / "result.json").read_text())["num_timesteps"] == 512
