"""The RL layer: config loading, PPO smoke training (checkpoint, kill, resume, save, reload,
evaluate), evaluation metrics, the residual wrapper, and clear errors for bad policy files.

Kept short: tiny episodes (0.1 s = 100 torque steps), tiny rollouts, one thread.
"""

from __future__ import annotations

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
pytest.importorskip("torch")

from swimenv.cli import main
from swimenv.rl.config import entry_to_hyperparams, load_hyperparams, parse_schedule
from swimenv.rl.evaluate import episode_metrics, gait_spectrum, summarize

ENV = "swimenv/Jellyfish-v0"
REPO = Path(__file__).resolve().parents[1]
# tiny episodes and rollouts; everything else is the real env and the real baselines/ppo.yml entry
SMOKE_ENV = {"episode_seconds": 0.1}
SMOKE_HYPER = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}


def _kv(d: dict) -> list[str]:
    out = []
    for k, v in d.items():
        out += ["--env-kwarg" if k in SMOKE_ENV else "--hyper", f"{k}={json.dumps(v)}"]
    return out


# ---------------------------------------------------------------------------- config
def test_config_entries_follow_rl_zoo_format():
    hp = load_hyperparams(ENV, "torque")
    assert hp.key == f"{ENV}:torque"
    assert hp.normalize and hp.normalize_kwargs["clip_reward"] >= 1e6  # the divergence penalty must not be clipped
    assert hp.resolved_policy_kwargs()["log_std_init"] == pytest.approx(-3.5)
    # gamma's horizon spans many gait periods (>= 10 power periods of 0.158 s) at the 1 ms torque period
    assert 1e-3 / (1 - hp.algo_kwargs["gamma"]) >= 10 * 0.158
    servo = load_hyperparams(ENV, "servo")
    assert servo.env_kwargs["action_mode"] == "servo"
    assert 5e-3 / (1 - servo.algo_kwargs["gamma"]) >= 10 * 0.158
    res = load_hyperparams("swimenv/Leech-v0", "residual")
    assert res.vec_env_wrapper[0][0] == "swimenv.rl.residual.ResidualVecEnv"
    # the plain id (rl-zoo's key) is the torque entry and carries only keys rl-zoo knows
    plain = load_hyperparams(ENV)
    assert plain.key == ENV and not plain.env_kwargs and not plain.vec_env_wrapper
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("NoSuchEnv-v0", "torque")


def test_config_cost_keyed_entry_is_looked_up_before_the_mode_entry(tmp_path):
    # the shipped file has no cost-keyed entry: every cost falls back to id:mode
    for cost in ("power", "bending_rate", "torque_rate"):
        assert load_hyperparams(ENV, "servo", cost=cost).key == f"{ENV}:servo"
    # a cost alone (no mode) never picks a cost-keyed entry
    assert load_hyperparams(ENV, None, cost="bending_rate").key == ENV
    # the order id:mode:cost > id:mode > id, on a file of our own
    cfg = tmp_path / "ppo.yml"
    cfg.write_text("E-v0:\n  n_timesteps: 1\nE-v0:servo:\n  n_timesteps: 2\n"
                   "E-v0:servo:power:\n  n_timesteps: 3\n")
    assert load_hyperparams("E-v0", None, cfg, cost="power").n_timesteps == 1
    assert load_hyperparams("E-v0", "servo", cfg, cost="power").n_timesteps == 3
    assert load_hyperparams("E-v0", "servo", cfg, cost="torque_rate").n_timesteps == 2
    assert load_hyperparams("E-v0", "torque", cfg, cost="power").n_timesteps == 1


def test_experiment_budgets_per_cell(study):
    rx = study
    cfg = rx.parse_args(["--timesteps", "2000", "--stage2-timesteps", "1000", "--servo-timesteps", "1500"])
    assert [rx.budget(cfg, c) for c in rx.stage1()] == [2000, 1500, 2000] * 2  # torque, servo, residual
    assert [rx.budget(cfg, c) for c in rx.stage2("servo")] == [1000] * 3
    assert rx.train_job(cfg, rx.stage2("servo")[0], 0)["timesteps"] == 1000
    same = rx.parse_args(["--timesteps", "2000", "--stage2-timesteps", "0"])  # 0: the stage-1 budget
    assert {rx.budget(same, c) for c in rx.stage2("servo")} == {2000}
    quick = rx.parse_args(["--quick"])
    assert max(rx.budget(quick, c) for c in rx.stage1() + rx.stage2("servo")) <= 60_000


def test_experiment_keeps_an_earlier_agents_stage2_cells(study, tmp_path):
    rx = study
    cfg = rx.parse_args(["--runs", str(tmp_path)])
    assert rx.earlier_cells(cfg, "servo") == []
    old = rx.Cell("swimenv/Jellyfish-v0", "bending_rate", "nonlinear", "residual")
    old.dir(tmp_path, 1).mkdir(parents=True)
    (old.dir(tmp_path, 1) / "evaluation.json").write_text("{}")
    assert rx.earlier_cells(cfg, "servo") == [old]
    assert rx.earlier_cells(cfg, "residual") == []  # the best agent's own cells are not extra


def test_experiment_redoes_evaluations_from_another_integrator_step(study, tmp_path):
    rx = study
    p = tmp_path / "evaluation.json"
    assert not rx.evaluation_current(p)  # missing
    p.write_text(json.dumps({"env_kwargs": {"action_mode": "servo"}}))
    assert not rx.evaluation_current(p)  # from before rk4_step was recorded
    p.write_text(json.dumps({"env_kwargs": {"action_mode": "servo"}, "rk4_step": 1e-3}))
    assert not rx.evaluation_current(p)  # the servo's old 1 ms step
    p.write_text(json.dumps({"env_kwargs": {"action_mode": "servo"}, "rk4_step": 2.5e-4}))
    assert not rx.evaluation_current(p)  # from before the self-contact rule (no self_contact_rate)
    p.write_text(json.dumps({"env_kwargs": {"action_mode": "servo"}, "rk4_step": 2.5e-4, "self_contact_rate": 0.0}))
    assert rx.evaluation_current(p)
    p.write_text(json.dumps({"env_kwargs": {"cost": "power"}, "rk4_step": 1e-3, "self_contact_rate": 0.0}))
    assert rx.evaluation_current(p)  # torque mode (expert, residual): 1 ms
    p.write_text(json.dumps({"env_kwargs": {"cost": "power"}, "rk4_step": 1e-3, "unavailable": "no gait"}))
    assert rx.evaluation_current(p)  # a recorded "no such gait" (expert-optimal on eq. 3) is not retried
    cfg = rx.parse_args(["--runs", str(tmp_path / "runs"), "--timesteps", "100", "--servo-timesteps", "100"])
    cell = rx.stage1()[1]
    d = cell.dir(tmp_path / "runs", 0)
    d.mkdir(parents=True)
    assert rx.job_for(cfg, cell, 0)["kind"] == "train"
    (d / "result.json").write_text(json.dumps({"num_timesteps": 100}))
    assert rx.job_for(cfg, cell, 0)["kind"] == "evaluate"  # trained, no current evaluation
    (d / "evaluation.json").write_text(json.dumps({"env_kwargs": {"action_mode": "servo"}, "rk4_step": 2.5e-4,
                                                   "self_contact_rate": 0.0}))
    assert rx.job_for(cfg, cell, 0) is None


def test_config_parses_zoo_strings_and_schedules():
    hp = entry_to_hyperparams("X-v0", {
        "n_timesteps": "1e5", "normalize": "{'norm_obs': True, 'norm_reward': False}",
        "policy_kwargs": "dict(log_std_init=-2, activation_fn=nn.ReLU, net_arch=[dict(pi=[64], vf=[64])])",
        "learning_rate": "lin_3e-4", "gamma": 0.999})
    assert hp.n_timesteps == 100_000 and hp.normalize and hp.normalize_kwargs == {"norm_obs": True, "norm_reward": False}
    from torch import nn

    pk = hp.resolved_policy_kwargs()
    assert pk["activation_fn"] is nn.ReLU and pk["net_arch"] == [{"pi": [64], "vf": [64]}]
    lr = hp.resolved_algo_kwargs()["learning_rate"]
    assert lr(1.0) == pytest.approx(3e-4) and lr(0.5) == pytest.approx(1.5e-4)
    assert parse_schedule(0.1) == 0.1
    with pytest.raises(ValueError):
        entry_to_hyperparams("X-v0", {"n_timesteps": 1, "policy_kwargs": "dict(a=__import__('os'))"})


# ---------------------------------------------------------------------------- metrics
def test_gait_spectrum_recovers_frequency_amplitude_and_phase():
    dt, w = 1e-3, 39.7
    t = np.arange(1500) * dt
    amp = np.linspace(0.1, 0.5, 5)
    ph = -0.6 * np.arange(5)
    phi = 0.2 + amp * np.cos(w * t[:, None] + ph)
    west, hat = gait_spectrum(phi, dt)
    assert west == pytest.approx(w, rel=2e-3)
    assert np.abs(hat) == pytest.approx(amp, rel=2e-2)
    rel = np.angle(hat * np.conj(hat[0]))
    assert rel == pytest.approx(ph - ph[0], abs=2e-2)


def test_episode_metrics_and_success():
    dt, T = 1e-3, 1000
    t = np.arange(T) * dt
    tr = {"cost_rate": np.full(T, 1e-3), "v_x": np.full(T, -0.098), "v_y": 0.01 * np.sin(40 * t),
          "heading": 0.002 * t, "power": np.full(T, 1e-3), "positive_power": np.full(T, 3e-3),
          "reward": -np.ones(T), "phi": 0.3 * np.cos(40 * t[:, None] + np.zeros(3)), "diverged": False}
    m = episode_metrics(tr, dt, -0.1, transient=0.5)
    assert m.success and m.mean_cost == pytest.approx(1e-3) and m.v_x == pytest.approx(-0.098)
    assert m.cost_of_transport == pytest.approx(1e-3 / 0.098) and m.heading_drift == pytest.approx(0.002)
    assert m.gait_frequency == pytest.approx(40, rel=1e-2) and m.joint_amplitudes == pytest.approx([0.3] * 3, rel=2e-2)
    slow = episode_metrics({**tr, "v_x": np.full(T, -0.09)}, dt, -0.1, transient=0.5)
    assert not slow.success
    s = summarize([m, slow])
    assert s["success_rate"] == 0.5 and s["v_x"] == pytest.approx(-0.094) and s["v_x_sd"] == pytest.approx(0.004)
    for key in ("mean_cost", "v_x", "abs_v_y", "heading_drift", "cost_of_transport", "success_rate",
                "gait_frequency", "joint_amplitudes", "positive_power"):
        assert key in s and f"{key}_sd" in s


# ---------------------------------------------------------------------------- PPO smoke
def _train_cli(out: Path, timesteps: int, *extra: str) -> int:
    return main(["train", "--env", ENV, "--mode", "torque", "--timesteps", str(timesteps), "--seed", "3",
                 "--out", str(out), "--eval-freq", "128", "--save-freq", "128", "--eval-episodes", "2",
                 "--no-progress", *_kv(SMOKE_ENV), *_kv(SMOKE_HYPER), *extra])


def test_resume_after_the_integrator_step_changed_keeps_the_history(tmp_path):
    out = tmp_path / "run"
    assert _train_cli(out, 128) == 0
    info = json.loads((out / "run.json").read_text())
    info.pop("rk4_step")  # as a run trained before the step was recorded
    (out / "run.json").write_text(json.dumps(info))
    with pytest.warns(UserWarning, match="RK4 step unrecorded"):
        assert _train_cli(out, 256, "--resume") == 0
    info = json.loads((out / "run.json").read_text())
    assert info["rk4_step"] == pytest.approx(1e-3)
    assert info["rk4_step_changes"] == [{"at_timesteps": 128, "from": None, "to": pytest.approx(1e-3)}]


def test_ppo_smoke_train_checkpoint_resume_reload_evaluate(tmp_path, capsys):
    out = tmp_path / "run"
    assert _train_cli(out, 256) == 0
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["num_timesteps"] == 256
    assert (out / "checkpoints" / ck["model"]).is_file() and (out / "checkpoints" / ck["vecnormalize"]).is_file()
    assert (out / "model.zip").is_file() and (out / "model.vecnormalize.pkl").is_file()
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    rows = (out / "eval.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,") and len(rows) == 3  # evaluations at 128 and 256 steps
    # a second run into the same directory without --resume is refused (one-line error, exit 2)
    capsys.readouterr()
    assert _train_cli(out, 512) == 2
    assert "--resume" in capsys.readouterr().err
    # resume: continues the budget from the checkpoint, same TensorBoard run, learning curve extended
    assert _train_cli(out, 512, "--resume") == 0
    res = json.loads((out / "result.json").read_text())
    assert res["num_timesteps"] == 512 and res["session_timesteps"] == 256 and res["resumed"]
    assert len((out / "eval.csv").read_text().splitlines()) == 5
    assert len(list((out / "tb").iterdir())) == 1
    # resuming a finished run does nothing
    assert _train_cli(out, 512, "--resume") == 0
    assert "already trained" in capsys.readouterr().out
    # reload and evaluate through the CLI
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(out), "--episodes", "2", "--transient", "0.02", "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["episodes"] == 2 and ev["env_id"] == ENV and ev["env_kwargs"]["episode_seconds"] == 0.1
    # the integrator step is recorded where it was trained and where it was measured
    assert json.loads((out / "run.json").read_text())["rk4_step"] == pytest.approx(1e-3)
    assert ev["rk4_step"] == pytest.approx(1e-3)
    for key in ("mean_cost", "v_x", "abs_v_y", "heading_drift", "cost_of_transport", "success_rate",
                "gait_frequency", "joint_amplitudes", "positive_power"):
        assert key in ev and f"{key}_sd" in ev
    # a checkpoint file can be evaluated directly too (only the newest two are kept)
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["num_timesteps"] == 512 and len(list((out / "checkpoints").glob("step_*.zip"))) == 2
    assert main(["evaluate", "--policy", str(out / "checkpoints" / ck["model"]), "--episodes", "1",
                 "--transient", "0.02", "--json"]) == 0


def test_killed_run_leaves_a_readable_checkpoint_and_resumes(tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "swimenv.cli", "train", "--env", ENV, "--timesteps", "100000", "--seed", "1",
           "--out", str(out), "--eval-freq", "100000", "--save-freq", "128", "--no-progress",
           *_kv(SMOKE_ENV), *_kv(SMOKE_HYPER)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    latest = out / "checkpoints" / "latest.json"
    t0 = time.time()
    try:
        while time.time() - t0 < 60:
            if latest.exists() and json.loads(latest.read_text())["num_timesteps"] >= 384:
                break
            if proc.poll() is not None:
                pytest.fail(f"training exited early: {proc.stderr.read().decode()[-500:]}")
            time.sleep(0.05)
        else:
            pytest.fail("no checkpoint within 60 s")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    ck = json.loads(latest.read_text())
    from stable_baselines3 import PPO

    PPO.load(out / "checkpoints" / ck["model"])  # complete and readable
    steps = ck["num_timesteps"]
    assert main(["train", "--env", ENV, "--timesteps", str(steps + 128), "--seed", "1", "--out", str(out),
                 "--eval-freq", "100000", "--save-freq", "128", "--no-progress", "--resume",
                 *_kv(SMOKE_ENV), *_kv(SMOKE_HYPER)]) == 0
    res = json.loads((out / "result.json").read_text())
    assert res["resumed"] and res["num_timesteps"] == steps + 128


# ---------------------------------------------------------------------------- errors
def test_missing_or_corrupt_policy_gives_one_line_error(tmp_path, capsys):
    assert main(["evaluate", "--policy", str(tmp_path / "nope.zip"), "--env", ENV, "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "not found" in err and "\n" not in err and "Traceback" not in err
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"this is not a model")
    assert main(["evaluate", "--policy", str(bad), "--env", ENV, "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot load policy" in err and "\n" not in err
    import zipfile

    trunc = tmp_path / "trunc.zip"
    with zipfile.ZipFile(trunc, "w") as zf:
        zf.writestr("data", "{not json")
    assert main(["evaluate", "--policy", str(trunc), "--env", ENV, "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot load policy" in err and "\n" not in err


def test_cli_help_does_not_import_torch():
    code = ("import sys; from swimenv.cli import build_parser; build_parser(); "
            "print('torch' in sys.modules or 'stable_baselines3' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------- residual
class _ConstExpert:
    def __init__(self, value):
        self.value = value
        self.starts = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.starts.append(np.asarray(episode_start).copy())
        return np.full((obs.shape[0], 17), self.value, dtype=np.float32), state


def test_residual_wrapper_adds_a_bounded_correction():
    from swimenv.rl.residual import ResidualVecEnv
    from swimenv.rl.train import make_venv

    base = make_venv(ENV, 2, 0, SMOKE_ENV)
    ex = _ConstExpert(0.1)
    venv = ResidualVecEnv(base, ex, scale=0.2)
    obs = venv.reset()
    assert obs.shape == (2, base.observation_space.shape[0] + 17)
    assert np.allclose(obs[:, -17:], 0.1)
    a = np.ones((2, 17), dtype=np.float32)
    a[1] = -5.0  # clipped to -1
    _, _, _, infos = venv.step(a)
    assert np.allclose(infos[0]["residual_action"], 0.2) and np.allclose(infos[1]["residual_action"], -0.2)
    assert np.allclose(infos[0]["expert_action"], 0.1)
    assert ex.starts[0].all() and not ex.starts[1].any()
    with pytest.raises(ValueError):
        ResidualVecEnv(base, ex, scale=0.0)


def test_hold_base_keeps_a_noisy_torque_agent_alive_where_raw_torques_end_by_contact():
    """residual expert "hold" (issue 20 item 4): the expert's joint PD to the nominal posture, no gait. Raw
    torque noise of 3 % of the range ends an episode by self-contact within 0.3 s (measured: 78 ms, seed 0);
    on the hold, noise of 10 % of the range (scale 1: the correction spans the whole range) keeps every body
    going for 0.5 s, near the posture (no stroke: the speed stays below 5 mm/s)."""
    from swimenv.rl.residual import ResidualVecEnv
    from swimenv.rl.train import make_venv

    rng = np.random.default_rng(0)
    kw = {"episode_seconds": 0.5, "dynamics": "nonlinear"}
    raw = make_venv(ENV, 2, 0, kw)
    raw.reset()
    ended = np.zeros(2, dtype=bool)
    for _ in range(300):
        _, _, dones, _ = raw.step((0.03 * rng.standard_normal((2, 17))).astype(np.float32))
        ended |= dones
    assert ended.all()  # every raw-torque body ended by contact within 0.3 s
    held = ResidualVecEnv(make_venv(ENV, 2, 0, kw), "hold", scale=1.0)
    held.reset()
    for step in range(499):
        _, _, dones, infos = held.step((0.1 * rng.standard_normal((2, 17))).astype(np.float32))
        assert not dones.any(), step
    assert max(abs(i["v_x"]) for i in infos) < 5e-3
    with pytest.raises(ValueError, match="'hold'"):
        ResidualVecEnv(make_venv(ENV, 1, 0, kw), "holdd")


def test_residual_agent_trains_on_the_expert_and_evaluates(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["train", "--env", ENV, "--mode", "residual", "--dynamics", "bilinear", "--timesteps", "128",
                 "--out", str(out), "--eval-freq", "128", "--eval-episodes", "1", "--no-progress",
                 *_kv(SMOKE_ENV), *_kv(SMOKE_HYPER)]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["mode"] == "residual" and run["env_kwargs"]["action_mode"] == "torque"
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(out), "--episodes", "2", "--transient", "0.02", "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["mode"] == "residual" and ev["diverged_rate"] == 0.0
    # a fresh residual agent acts almost like the expert (PPO's initial mean is ~0)
    assert main(["evaluate", "--policy", "expert", "--env", ENV, "--dynamics", "bilinear", "--episodes", "2",
                 "--transient", "0.02", "--json", *_kv(SMOKE_ENV)]) == 0
    ex = json.loads(capsys.readouterr().out)
    assert ev["v_x"] == pytest.approx(ex["v_x"], rel=0.05)
