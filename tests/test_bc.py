"""Behaviour cloning of the expert into PPO (swimenv.rl.bc, train(init_from_demos=...), issue 12).

Short episodes (0.6 s: the expert's one-period start-up ramp of 0.25 s and 1.4 periods of the gait)
and few demonstrations keep this file to a few tens of seconds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

minari = pytest.importorskip("minari")
pytest.importorskip("stable_baselines3")

from swimenv.cli import main  # noqa: E402
from swimenv.rl import bc  # noqa: E402
from swimenv.rl.demos import record_demos  # noqa: E402

ENV = "swimenv/Jellyfish-v0"
SECONDS = 0.6
# tiny PPO for the plumbing: 2 bodies, rollouts of 2 x 64 steps
TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}
BC_FAST = {"epochs": 15, "value_epochs": 15, "dagger_iterations": 1, "dagger_episodes": 2, "dagger_epochs": 2}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    clock = bc.expert_clock(ENV, cost="power", dynamics="nonlinear")
    kw = {"cost": "power", "dynamics": "nonlinear", "phase_clock": clock, "episode_seconds": SECONDS}
    out = tmp_path_factory.mktemp("demos")
    record_demos(ENV, 6, out, gait="optimal", seed=3, env_kwargs=kw)
    other = tmp_path_factory.mktemp("demos_torque_cost")
    record_demos(ENV, 2, other, gait="paper", env_kwargs={**kw, "cost": "torque"})  # (no optimal gait for torque)
    return {"clock": clock, "kw": kw, "demos": out, "other": other}


def _fresh_model(kw, seed=0):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from swimenv.rl.train import make_venv, resolve_hyperparams

    hp = resolve_hyperparams(ENV, "torque", overrides=TINY)
    algo = hp.resolved_algo_kwargs()
    v = VecNormalize(VecMonitor(make_venv(ENV, hp.n_envs, seed, kw)), gamma=algo["gamma"], **hp.normalize_kwargs)
    return PPO(hp.policy, v, seed=seed, policy_kwargs=hp.resolved_policy_kwargs(), **algo)


def test_the_env_clock_runs_with_the_expert_reference(setup):
    """The phase clock the policy sees is the expert's reference phase: omega = the optimal expert's
    gait frequency (not the paper's optimum's), and 0 at reset, where the expert restarts its clock:
    obs[k] holds sin/cos(omega k dt) for the k-th action, the expert's reference time k dt."""
    d = bc.load_demos(setup["demos"])
    from swimenv.expert import ExpertPolicy
    from swimenv.rl.records import make_venv

    venv = make_venv(ENV, 1, 0, setup["kw"])
    expert = ExpertPolicy.from_env(venv, gait="optimal")
    core = expert.core
    assert core.clock_omega == pytest.approx(expert.ref.omega, rel=1e-12)
    assert not math.isclose(expert.ref.omega, core.model.gait_omega, rel_tol=0.05)  # 25.2 vs 39.7 rad/s
    first = d.observations[d.episode == 0]
    k = np.arange(first.shape[0])
    ph = expert.ref.omega * k * core.dt
    np.testing.assert_allclose(first[:, -2], np.sin(ph), atol=1e-6)  # float32 observations
    np.testing.assert_allclose(first[:, -1], np.cos(ph), atol=1e-6)
    # the expert's clock after k predictions is k dt: relabelling the recorded states at that time
    # gives the recorded actions (to float32 rounding)
    expert.clock = k * core.dt
    a, _ = expert.predict(first)
    np.testing.assert_allclose(a, d.actions[d.episode == 0], atol=1e-6)
    venv.close()


def test_returns_match_vecnormalize_and_the_stationary_tail():
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    rng = np.random.default_rng(0)
    r = rng.normal(-1.0, 0.3, 50)
    starts = np.zeros(50, dtype=bool)
    starts[[0, 20]] = True
    gamma = 0.9
    # VecNormalize's own accumulation (returns = returns * gamma + r, zeroed after a done)
    ref, R = [], 0.0
    for t in range(50):
        if starts[t]:
            R = 0.0
        R = R * gamma + r[t]
        ref.append(R)
    got = bc.running_returns(r, starts, gamma)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    rms = RunningMeanStd(shape=())
    rms.update(np.asarray(ref))
    assert np.var(got) == pytest.approx(rms.var, rel=1e-4)  # RunningMeanStd starts from a prior count of 1e-4
    # a stationary reward continued by the tail: G_t = r / (1 - gamma) at every t
    np.testing.assert_allclose(bc.returns_to_go(np.full(30, -2.0), gamma, -2.0), -2.0 / (1 - gamma), rtol=1e-12)
    # a terminated episode has no tail: G_0 = sum gamma^k r
    assert bc.returns_to_go(np.ones(3), 0.5, None)[0] == pytest.approx(1.75)


def test_cloned_policy_reproduces_the_expert(setup):
    d = bc.load_demos(setup["demos"])
    model = _fresh_model(setup["kw"])
    res = bc.clone_into(model, d, epochs=30, value_epochs=30, heldout=0.2, seed=1)
    assert res.heldout_episodes == 1 and res.train_episodes == 5 and res.steps == 6 * 600
    # Actions: a constant policy's MSE is the expert's action variance (0.017 here); the fit must
    # explain 99% of it on the held-out episode (measured 99.82-99.91% over 4 seeds, 30 epochs on 5
    # episodes). That alone does not hold the unstable body (README): the DAgger rounds of init_from_demos do.
    assert res.action_mse_heldout < 0.01 * res.action_var_heldout
    assert res.action_mse_train < 0.01 * res.action_var_heldout
    # The critic: a constant one has R^2 = 0; the pre-fit must explain 90% of the variance of the
    # normalised returns-to-go on the held-out episode (measured 0.975-0.997 over 4 seeds).
    assert res.value_r2_heldout > 0.9
    # VecNormalize: the demos' statistics, seen through it; log_std set low
    vn = model.get_vec_normalize_env()
    np.testing.assert_allclose(vn.obs_rms.mean, d.observations.astype(float).mean(axis=0), rtol=1e-9, atol=1e-12)
    R = bc.running_returns(d.rewards, d.starts, model.gamma)
    assert vn.ret_rms.var == pytest.approx(R.var(), rel=1e-9)
    assert res.return_scale == pytest.approx(math.sqrt(R.var() + vn.epsilon), rel=1e-12)
    assert np.all(model.policy.log_std.detach().numpy() == pytest.approx(bc.DEFAULT_LOG_STD))
    # the cloned mean on the held-out states, through the same normalisation: independent recomputation
    obs = vn.normalize_obs(d.observations)
    a, _ = model.predict(obs, deterministic=True)
    mse = np.mean((np.clip(a, -1, 1) - d.actions) ** 2)
    assert mse < 0.01 * np.mean(np.var(d.actions, axis=0))


def test_train_records_the_cloning_and_a_resume_does_not_redo_it(setup, tmp_path, monkeypatch):
    from swimenv.rl.train import train

    kw = setup["kw"]
    out = tmp_path / "run"
    res = train(ENV, mode="torque", timesteps=128, seed=0, out=out, env_overrides=kw, hyper_overrides=TINY,
                eval_freq=0, save_freq=128, init_from_demos=setup["demos"], bc_kwargs=BC_FAST)
    assert res.num_timesteps == 128
    info = json.loads((out / "run.json").read_text())
    assert not info["init_from_demos"].startswith("/") and info["bc"]["steps"] == 3600
    assert info["bc"]["dagger_iterations"] == 1 and len(info["bc"]["dagger_survival"]) == 2
    assert info["bc"]["log_std"] == bc.DEFAULT_LOG_STD and info["bc"]["settings"] == BC_FAST
    assert (out / "bc.zip").is_file() and (out / "bc.vecnormalize.pkl").is_file()

    def refuse(*a, **k):
        raise AssertionError("behaviour cloning redone on a resume")

    monkeypatch.setattr(bc, "init_from_demos", refuse)
    res2 = train(ENV, mode="torque", timesteps=256, seed=0, out=out, env_overrides=kw, hyper_overrides=TINY,
                 eval_freq=0, save_freq=128, init_from_demos=setup["demos"], bc_kwargs=BC_FAST, resume=True)
    assert res2.resumed and res2.num_timesteps == 256
    info2 = json.loads((out / "run.json").read_text())
    assert info2["bc"] == info["bc"] and info2["init_from_demos"] == info["init_from_demos"]
    with pytest.raises(ValueError, match="init-from-demos"):  # a resume without the demos it started from
        train(ENV, mode="torque", timesteps=384, seed=0, out=out, env_overrides=kw, hyper_overrides=TINY,
              eval_freq=0, save_freq=128, resume=True)


def test_a_mismatched_dataset_is_refused_before_anything_is_written(setup, tmp_path):
    from swimenv.rl.train import train

    kw = setup["kw"]
    cases = [
        (setup["other"], kw, "cost='torque'"),  # recorded on another cost
        (setup["demos"], {**kw, "phase_clock": 30.0}, "phase clock"),  # another clock frequency
        (setup["demos"], {k: v for k, v in kw.items() if k != "phase_clock"}, "phase clock"),  # none
    ]
    for i, (demos, env_kw, what) in enumerate(cases):
        out = tmp_path / f"run{i}"
        with pytest.raises(ValueError, match=what):
            train(ENV, mode="torque", timesteps=128, out=out, env_overrides=env_kw, hyper_overrides=TINY,
                  eval_freq=0, init_from_demos=demos, bc_kwargs=BC_FAST)
        assert not out.exists()
    with pytest.raises(ValueError, match="torque-mode PPO"):
        train(ENV, mode="servo", timesteps=128, out=tmp_path / "servo", env_overrides=kw, init_from_demos=setup["demos"])
    with pytest.raises(ValueError, match="unknown behaviour-cloning setting"):
        train(ENV, mode="torque", timesteps=128, out=tmp_path / "bad", env_overrides=kw, hyper_overrides=TINY,
              init_from_demos=setup["demos"], bc_kwargs={"epoch": 3})
    assert not (tmp_path / "servo").exists() and not (tmp_path / "bad").exists()


def test_cli_bad_demos_folder_is_one_line_exit_2(tmp_path, capsys):
    rc = main(["train", "--env", ENV, "--out", str(tmp_path / "run"), "--timesteps", "128",
               "--init-from-demos", str(tmp_path / "missing"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--init-from-demos" in err[0] and "missing" in err[0]
    (tmp_path / "empty").mkdir()
    rc = main(["train", "--env", ENV, "--out", str(tmp_path / "run"), "--timesteps", "128",
               "--init-from-demos", str(tmp_path / "empty"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no Minari dataset" in err[0]
    assert not (tmp_path / "run").exists()
