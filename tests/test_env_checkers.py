"""Gymnasium's and Stable-Baselines3's env checkers on both ids, both dynamics, both action modes."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import swimenv  # noqa: F401
from swimenv.envs import SwimmerEnv, SwimmerVectorEnv

IDS = ["swimenv/Jellyfish-v0", "swimenv/Leech-v0"]
SHORT = {"episode_seconds": 0.05}


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("dynamics", ["nonlinear", "bilinear"])
@pytest.mark.parametrize("action_mode", ["torque", "servo"])
def test_gymnasium_and_sb3_checkers(env_id, dynamics, action_mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, dynamics=dynamics, action_mode=action_mode, render_mode="rgb_array", **SHORT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    msgs = [str(w.message) for w in caught if "swimenv" in str(w.filename) or "env_checker" in str(w.filename)]
    assert not msgs, msgs
    env2 = gym.make(env_id, dynamics=dynamics, action_mode=action_mode, **SHORT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env2.unwrapped, warn=True)
    assert not [w for w in caught if issubclass(w.category, UserWarning)], [str(w.message) for w in caught]


def test_module_colon_id_form():
    env = gym.make("swimenv:swimenv/Jellyfish-v0", **SHORT)
    assert isinstance(env.unwrapped, SwimmerEnv)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_uses_native_vector_env(env_id):
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **SHORT)
    assert isinstance(envs.unwrapped, SwimmerVectorEnv)
    assert isinstance(envs.metadata["autoreset_mode"], AutoresetMode)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3,) + envs.single_observation_space.shape and obs.dtype == np.float32
    obs, rew, term, trunc, info = envs.step(np.zeros(envs.action_space.shape, dtype=np.float32))
    assert rew.shape == (3,) and term.dtype == bool and trunc.dtype == bool
    assert set(["cost_rate", "v_x", "diverged", "_v_x"]) <= set(info)


def test_registered_spec_kwargs():
    spec_j = gym.spec("swimenv/Jellyfish-v0")
    spec_l = gym.spec("swimenv/Leech-v0")
    assert spec_j.kwargs["posture"] == "u" and spec_l.kwargs["posture"] == "straight"
    assert spec_j.kwargs["target_speed"] == -0.1 == spec_l.kwargs["target_speed"]
    assert spec_j.vector_entry_point and spec_l.vector_entry_point
    swimenv.envs.register_envs()  # idempotent, no re-registration warning
