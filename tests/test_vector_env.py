"""The native vector env: equal to N single envs, autoreset modes, partial resets, pickling, and the
SB3 VecEnv adapter (VecNormalize, VecMonitor, PPO smoke)."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import swimenv  # noqa: F401

J = "swimenv/Jellyfish-v0"
L = "swimenv/Leech-v0"


def make_vec(env_id=J, n=3, **kw):
    kw.setdefault("episode_seconds", 0.02)
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


@pytest.mark.parametrize("env_id,kw", [(J, {}), (L, {"obs_noise": 0.01}), (J, {"action_mode": "servo"}),
                                       (J, {"dynamics": "bilinear"})])
def test_vector_equals_single_envs_across_autoresets(env_id, kw):
    N, seed = 4, 11
    kw = dict(kw, episode_seconds=0.015 if kw.get("action_mode") != "servo" else 0.05)
    venv = make_vec(env_id, N, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(N)]
    ov, _ = venv.reset(seed=seed)
    os_ = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(ov, os_)
    rng = np.random.default_rng(0)
    done = np.zeros(N, dtype=bool)
    n_done = 0
    for _ in range(40):
        a = rng.uniform(-0.02, 0.02, (N, 17)).astype(np.float32)
        ov, rv, tv, trv, iv = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP autoreset: this step resets sub-env i
                o, r, t, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, t, tr, info = e.step(a[i])
                np.testing.assert_allclose(iv["v_x"][i], info["v_x"], rtol=1e-9, atol=1e-15)
            np.testing.assert_allclose(ov[i], o, rtol=1e-5, atol=1e-6)
            assert rv[i] == pytest.approx(r, rel=1e-9, abs=1e-12)
            assert (tv[i], trv[i]) == (t, tr)
            done[i] = t or tr
        n_done += int(done.sum())
    assert n_done > 0  # episodes ended and were reset


def test_same_step_autoreset_and_final_obs():
    venv = make_vec(n=2, autoreset_mode=AutoresetMode.SAME_STEP, episode_seconds=0.005)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 17)))
    assert trunc.all()
    assert info["_final_obs"].all() and info["final_obs"][0].shape == (40,)
    assert info["final_info"]["time"][0] == pytest.approx(0.005)
    assert info["time"][0] == 0.0  # the returned obs / info are the new episode's
    obs2, rew2, *_ = venv.step(np.zeros((2, 17)))
    assert rew2[0] != 0.0  # no dummy step in SAME_STEP mode


def test_next_step_autoreset_gives_zero_reward_reset_step():
    venv = make_vec(n=2, episode_seconds=0.003)
    venv.reset(seed=0)
    for _ in range(3):
        _, rew, term, trunc, _ = venv.step(np.zeros((2, 17)))
    assert trunc.all()
    obs, rew, term, trunc, info = venv.step(np.zeros((2, 17)))
    assert np.all(rew == 0.0) and not term.any() and not trunc.any()
    assert np.all(info["time"] == 0.0)


def test_partial_reset_and_seed_list():
    venv = make_vec(n=3)
    obs, _ = venv.reset(seed=[5, 6, 7])
    single, _ = gym.make(J, episode_seconds=0.02).reset(seed=6)
    np.testing.assert_array_equal(obs[1], single)
    for _ in range(3):
        venv.step(np.zeros((3, 17)))
    t_before = venv.unwrapped.core.t.copy()
    obs, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    t_after = venv.unwrapped.core.t
    assert t_after[1] == 0 and t_after[0] == t_before[0] and t_after[2] == t_before[2]
    with pytest.raises(ValueError):
        venv.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_vector_bad_actions_and_pickle():
    venv = make_vec(n=2)
    venv.reset(seed=0)
    a = np.zeros((2, 17))
    a[1, 2] = np.nan
    with pytest.raises(ValueError):
        venv.step(a)
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 17)))
    venv.step(np.full((2, 17), 0.01))
    clone = pickle.loads(pickle.dumps(venv))
    o1, r1, *_ = venv.step(np.full((2, 17), 5.0))  # clipped
    o2, r2, *_ = clone.step(np.full((2, 17), 1.0))
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)


def test_vector_render():
    venv = make_vec(n=2, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (360, 480, 3)


# ---------------------------------------------------------------------------- SB3 adapter
def test_sb3_adapter_matches_dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from swimenv.rl.vec_adapter import make_sb3_vec_env

    kw = dict(episode_seconds=0.004)
    ad = make_sb3_vec_env(J, num_envs=2, seed=3, **kw)
    dv = DummyVecEnv([lambda: gym.make(J, **kw) for _ in range(2)])
    dv.seed(3)
    np.testing.assert_array_equal(ad.reset(), dv.reset())
    a = np.full((2, 17), 0.01, dtype=np.float32)
    for _ in range(6):
        o1, r1, d1, i1 = ad.step(a)
        o2, r2, d2, i2 = dv.step(a)
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert ("terminal_observation" in x) == ("terminal_observation" in y)
            if "terminal_observation" in x:
                np.testing.assert_allclose(x["terminal_observation"], y["terminal_observation"], rtol=1e-5, atol=1e-6)
                assert x["time"] == pytest.approx(0.004)
    assert ad.get_attr("dt") == [1e-3, 1e-3]
    assert ad.env_is_wrapped(object) == [False, False]


def test_sb3_adapter_ppo_smoke_with_vecnormalize_and_monitor():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from swimenv.rl.vec_adapter import SB3VecEnvAdapter

    torch.set_num_threads(1)
    vec = make_vec(n=4, episode_seconds=0.02, action_mode="servo")  # NEXT_STEP: the adapter switches it
    venv = VecNormalize(VecMonitor(SB3VecEnvAdapter(vec)))
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(log_std_init=-3.5, net_arch=[32, 32]))
    model.learn(256)
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (4, 17)
    assert vec.unwrapped.autoreset_mode == AutoresetMode.SAME_STEP
