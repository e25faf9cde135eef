"""Off-policy algorithms (SAC, TD3, TQC, CrossQ) and exploration noise (white, pink, gSDE) in
``swimenv train``: training, replay-buffer checkpoints and resume, the noise really used, refusals,
and ``swimenv evaluate`` on an off-policy model. Plumbing runs on the Pendulum-v1 stand-in entries
of baselines/<algo>.yml (600 steps, 2 envs, a second or two each)."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swimenv.cli import main
from swimenv.rl.noise import SUPPORTED_NOISES, apply_policy_noise, check_noise, make_pink_action_noise
from swimenv.rl.train import TrainingInterrupted, train

REPO = Path(__file__).resolve().parents[1]
STAND_IN = "Pendulum-v1"
OFF = ("sac", "td3", "tqc", "crossq")


def _train(out: Path, algo: str, noise: str = "white", timesteps: int = 600, **kw):
    kw.setdefault("eval_freq", 0)
    return train(STAND_IN, algo=algo, noise=noise, timesteps=timesteps, out=out, seed=1, log=lambda m: None, **kw)


def _buffer_size(path: Path) -> int:
    with open(path, "rb") as fh:  # our own file, written by the test
        return int(pickle.load(fh).size())


@pytest.mark.parametrize("algo,noise", [("sac", "white"), ("td3", "white"), ("tqc", "pink"),
                                        ("crossq", "pink"), ("sac", "gsde")])
def test_each_offpolicy_algo_trains_and_checkpoints_its_buffer(tmp_path, algo, noise):
    out = tmp_path / algo
    res = _train(out, algo, noise)
    assert res.num_timesteps == 600 and (out / "model.zip").is_file()
    run = json.loads((out / "run.json").read_text())
    assert run["algo"] == algo and run["noise"] == noise
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    buf = out / "checkpoints" / ck["replay_buffer"]
    assert buf.is_file() and buf.stat().st_size == ck["replay_buffer_bytes"]
    # 600 steps over 2 envs = 300 vector steps, all kept (buffer_size 5000 in the stand-in entries)
    assert ck["replay_buffer_size"] == 300 == _buffer_size(buf)


def test_stopped_offpolicy_run_resumes_with_its_replay_buffer(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    out = tmp_path / "run"

    def stop_at(n, total):  # a SIGTERM mid-run: checkpoint at the next rollout start, then stop
        if n >= 300:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(TrainingInterrupted) as exc:
        _train(out, "sac", "pink", timesteps=800, progress=stop_at, progress_seconds=0.0, save_freq=10_000)
    stopped = exc.value.num_timesteps
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["num_timesteps"] == stopped and ck["replay_buffer_size"] == stopped // 2
    sizes = []
    orig = SAC.load_replay_buffer

    def spy(self, *a, **k):
        orig(self, *a, **k)
        sizes.append(int(self.replay_buffer.size()))

    monkeypatch.setattr(SAC, "load_replay_buffer", spy)
    res = _train(out, "sac", "pink", timesteps=800, resume=True)
    assert res.resumed and res.num_timesteps == 800
    assert sizes == [stopped // 2]  # the buffer after resume holds exactly the transitions before
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["replay_buffer_size"] == 400 == _buffer_size(out / "checkpoints" / ck["replay_buffer"])


def test_resume_falls_back_when_the_newest_buffer_is_damaged(tmp_path):
    out = tmp_path / "run"
    _train(out, "td3", "pink", timesteps=600, save_freq=200)
    ck = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert ck["num_timesteps"] == 600
    assert len(list((out / "checkpoints").glob("*.replay_buffer.pkl"))) == 2  # pruned with the checkpoints
    buf = out / "checkpoints" / ck["replay_buffer"]
    buf.write_bytes(buf.read_bytes()[:100])  # a buffer cut off by a kill
    notes: list[str] = []
    res = train(STAND_IN, algo="td3", noise="pink", timesteps=800, out=out, seed=1, resume=True, eval_freq=0,
                log=notes.append)
    assert any("falling back" in n and "replay_buffer" in n for n in notes), notes
    assert "at 400 steps" in " ".join(notes) and res.session_timesteps == 400


def test_resume_with_another_noise_is_refused(tmp_path):
    out = tmp_path / "run"
    _train(out, "sac", "white", timesteps=200)
    with pytest.raises(ValueError, match="noise='white', not 'pink'"):
        _train(out, "sac", "pink", timesteps=400, resume=True)


@pytest.mark.parametrize("algo,noise", [("ppo", "pink"), ("td3", "gsde"), ("crossq", "gsde"), ("sac", "red")])
def test_bad_algo_noise_pairs_are_refused_before_anything_is_written(tmp_path, capsys, algo, noise):
    out = tmp_path / "run"
    with pytest.raises(ValueError) as exc:
        _train(out, algo, noise)
    msg = str(exc.value)
    assert noise in msg and "\n" not in msg and not out.exists()
    if noise != "red":
        assert algo in msg and "supported pairs" in msg
        capsys.readouterr()
        assert main(["train", "--env", STAND_IN, "--algo", algo, "--noise", noise, "--out", str(out),
                     "--no-progress"]) == 2
        err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln]
        assert len(err) == 1 and algo in err[0] and noise in err[0] and not out.exists()


def test_cli_refusal_is_one_line_exit_2_in_a_fresh_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "swimenv.cli", "train", "--env", STAND_IN, "--algo", "td3",
                        "--noise", "gsde", "--out", str(tmp_path / "x")], capture_output=True, text=True,
                       cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert "td3" in r.stderr and "gsde" in r.stderr and not (tmp_path / "x").exists()


def test_supported_pairs_table():
    for algo, noises in SUPPORTED_NOISES.items():
        for n in ("white", "pink", "gsde"):
            if n in noises:
                check_noise(algo, n)
            else:
                with pytest.raises(ValueError):
                    check_noise(algo, n)


def _band_ratio(x: np.ndarray) -> float:
    """Mean periodogram power in the lowest 5% of frequencies over that in the top half, per
    series along the last axis, averaged over the others."""
    x = x - x.mean(axis=-1, keepdims=True)
    p = np.abs(np.fft.rfft(x, axis=-1)) ** 2
    n = p.shape[-1]
    low = p[..., 1: max(2, n // 20)].mean()
    high = p[..., n // 2:].mean()
    return float(low / high)


# For a 1/f spectrum sampled at f_k = k/T (T = 1000), the band ratio is
#   mean_{k=1..25} 1/k / mean_{k=250..500} 1/k = (3.82/25) / (0.694/251) = 55,
# for white noise it is 1. Periodogram bins are chi^2_2 / 2 distributed (relative sd 1 each); the low
# band pools 24 bins x 4 envs (x 1 or 3 dims) >= 96 bins, so its mean has relative sd <= 0.1 and the
# white ratio lies in [0.6, 1.5] with > 4 sd margin; pink must exceed 10 (a fifth of 55; the finite
# sequence and the Gaussian's tanh squashing lower it a little).
T = 1000


def _sac_exploration(noise: str) -> tuple[np.ndarray, np.ndarray]:
    """SAC's exploration noise eps = (a_gauss - mean) / sd over T rollout steps at fixed states."""
    import torch as th
    from stable_baselines3 import SAC

    from swimenv.rl.records import make_venv

    venv = make_venv(STAND_IN, 4, 0)
    model = SAC("MlpPolicy", venv, seed=0, policy_kwargs=dict(net_arch=[16]), learning_starts=0)
    apply_policy_noise(model, "sac", noise, n_envs=4, seq_len=T, seed=0) if noise == "pink" else None
    obs = th.as_tensor(venv.reset(), dtype=th.float32)
    eps = []
    with th.no_grad():
        for _ in range(T):
            model.actor(obs)  # the rollout's call (actions_from_params)
            d = model.actor.action_dist
            eps.append(((d.gaussian_actions - d.distribution.mean) / d.distribution.stddev).numpy())
        # the losses' call (log_prob_from_params) on a batch of another size stays white and works
        a, logp = model.actor.action_log_prob(th.zeros(32, obs.shape[1]))
    assert a.shape == (32, 1) and th.isfinite(logp).all()
    return np.asarray(eps).transpose(1, 2, 0), a.numpy()  # (env, dim, time)


def test_pink_noise_is_really_used_by_sac_and_is_independent_across_envs():
    pink, _ = _sac_exploration("pink")
    white, _ = _sac_exploration("white")
    assert _band_ratio(pink) > 10.0, _band_ratio(pink)
    assert 0.6 < _band_ratio(white) < 1.5, _band_ratio(white)
    # one process per env: the 4 envs' noises differ (pink.PinkNoiseDist alone would give them all the same)
    assert np.abs(pink[0] - pink[1]).mean() > 0.3
    assert np.std(pink) == pytest.approx(1.0, abs=0.25)  # unit variance, scaled by the policy's sd


def test_td3_pink_action_noise_is_pink_and_per_env():
    noise = make_pink_action_noise(0.1, T, 3, 4, seed=0)
    x = np.asarray([noise() for _ in range(T)]).transpose(1, 2, 0)  # (env, dim, time)
    assert x.shape == (4, 3, T) and _band_ratio(x) > 10.0
    assert np.std(x) == pytest.approx(0.1, rel=0.3)
    assert np.abs(x[0] - x[1]).mean() > 0.03
    # a trained TD3 keeps this noise (SB3 does not re-wrap it into deep copies)
    from stable_baselines3.common.noise import VectorizedActionNoise

    assert isinstance(noise, VectorizedActionNoise) and len({id(n) for n in noise.noises}) == 4


def test_evaluate_loads_an_offpolicy_model(tmp_path, capsys):
    out = tmp_path / "sac"
    env = ["--env-kwarg", "episode_seconds=0.02"]
    hyper = ["--hyper", "n_envs=2", "--hyper", "learning_starts=40", "--hyper", "buffer_size=2000",
             "--hyper", "batch_size=16", "--hyper", "policy_kwargs=dict(log_std_init=-3.5, net_arch=[16])"]
    assert main(["train", "--env", "swimenv/Jellyfish-v0", "--algo", "sac", "--noise", "pink", "--timesteps", "100",
                 "--out", str(out), "--eval-freq", "0", "--no-progress", *env, *hyper]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--policy", str(out), "--episodes", "2", "--transient", "0.005", "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["episodes"] == 2 and ev["env_id"] == "swimenv/Jellyfish-v0" and np.isfinite(ev["mean_cost"])


def test_ppo_gsde_trains_with_use_sde(tmp_path):
    from stable_baselines3 import PPO

    out = tmp_path / "ppo"
    train(STAND_IN, algo="ppo", noise="gsde", timesteps=512, out=out, seed=1, eval_freq=0, log=lambda m: None)
    assert json.loads((out / "run.json").read_text())["noise"] == "gsde"
    assert PPO.load(out / "model.zip").use_sde


def test_pink_sequence_length_is_the_episode_in_control_steps():
    from swimenv.rl.noise import episode_steps
    from swimenv.rl.records import make_venv
    from swimenv.rl.train import _core_of_venv

    venv = make_venv("swimenv/Jellyfish-v0", 2, 0, {"episode_seconds": 0.05})
    assert episode_steps(venv, _core_of_venv(venv)) == 50  # 0.05 s / 1 ms
    assert episode_steps(make_venv(STAND_IN, 2, 0)) == 200  # Pendulum-v1's TimeLimit
