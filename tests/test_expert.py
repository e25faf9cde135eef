"""The expert policy holds the optimal gait through the env's own action interface."""

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401  (registers the ids)
from swimenv.expert import ExpertPolicy, SpeedUnreachableError
from swimenv.model import Chain, enforced_gait

SETTLE = 1.0  # s: the start-up ramp (1 period) and the velocity transient (~0.2 s) are over


def rollout(env, policy, seconds=2.0):
    obs, _ = env.reset(seed=0)
    policy.reset()
    vx, vy, cost = [], [], []
    while True:
        a, _ = policy.predict(obs)
        obs, r, term, trunc, info = env.step(a)
        assert np.all(np.isfinite(obs))
        if info["time"] > SETTLE:
            vx.append(info["v_x"])
            vy.append(info["v_y"])
            cost.append(info["cost_rate"])
        if term or trunc:
            break
    assert not info["diverged"], "the expert lost the gait"
    return np.mean(vx), np.mean(vy), np.mean(cost)


@pytest.mark.parametrize("mode", ["torque", "servo"])
def test_expert_on_bilinear_body_is_the_solver_optimum(mode):
    env = gym.make("swimenv/Jellyfish-v0", dynamics="bilinear", action_mode=mode)
    pol = ExpertPolicy.from_env(env)
    vx, vy, cost = rollout(env, pol)
    c_ref = env.unwrapped.core.model.c_ref
    # the solver's gait satisfies the averaged constraint at v_x = -0.1; the simulated bilinear
    # velocity differs by its neglected oscillation (the paper: -100.7 mm/s): within 2%
    assert vx == pytest.approx(-0.1, rel=0.02)
    assert abs(vy) < 1e-3 * abs(vx)  # mirror-symmetric power gait
    # the measured mean power equals the frequency-domain optimum within 2%
    assert cost == pytest.approx(c_ref, rel=0.02)


def test_expert_on_nonlinear_body_swims_at_the_enforced_gait_speed():
    env = gym.make("swimenv/Jellyfish-v0")
    pol = ExpertPolicy.from_env(env)
    vx, _, cost = rollout(env, pol)
    core = env.unwrapped.core
    gait = core.model.gait
    v_enf = enforced_gait(Chain(core.model.posture.body), core.eta, gait.theta_phasor, gait.omega,
                          periods=1).periodic_mean_velocity[0]
    # tracking error ~1e-4 rad (control-period study): the tracked body swims like the enforced gait
    assert vx == pytest.approx(v_enf, rel=0.01)
    assert -0.075 < vx < -0.065  # docs/physics.md §5: about -69.6 mm/s
    assert cost == pytest.approx(0.66e-3, rel=0.05)  # docs/physics.md §5: about 0.66 mW


def test_speed_matched_expert_reaches_the_target():
    env = gym.make("swimenv/Jellyfish-v0", cost="bending_rate")
    pol = ExpertPolicy.from_env(env, matched=True)
    assert pol.reached_target and pol.scale > 1.0
    vx, _, _ = rollout(env, pol)
    assert vx == pytest.approx(-0.1, rel=0.05)


def test_speed_matched_on_the_bilinear_body_barely_rescales():
    # the bilinear body already swims at the target with the solver's gait (-100.4 mm/s enforced)
    env = gym.make("swimenv/Jellyfish-v0", dynamics="bilinear", episode_seconds=0.1)
    pol = ExpertPolicy.from_env(env, matched=True)
    assert pol.reached_target and pol.scale == pytest.approx(1.0, abs=0.01)


def test_speed_matched_power_gait_is_unreachable_and_says_so():
    # the nonlinear body's enforced-gait speed peaks near -87 mm/s as the amplitude grows
    env = gym.make("swimenv/Jellyfish-v0", episode_seconds=0.1)
    with pytest.raises(SpeedUnreachableError, match="fastest") as info:
        ExpertPolicy.from_env(env, matched=True)
    assert -0.095 < info.value.best_speed < -0.08
    pol = ExpertPolicy.from_env(env, matched=True, best_effort=True)
    assert pol.reached_target is False and pol.scale == pytest.approx(info.value.best_scale)


def test_predict_shapes_and_vector_env():
    venv = gym.make_vec("swimenv/Jellyfish-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        episode_seconds=0.3)
    pol = ExpertPolicy.from_env(venv)
    obs, _ = venv.reset(seed=1)
    a, state = pol.predict(obs, episode_start=np.ones(3, dtype=bool))
    assert a.shape == (3, venv.single_action_space.shape[0]) and a.dtype == np.float32 and state is None
    for _ in range(300):
        a, _ = pol.predict(obs)
        obs, r, term, trunc, info = venv.step(a)
        assert np.all(np.isfinite(obs))
    assert not np.any(info["diverged"])
    env = gym.make("swimenv/Jellyfish-v0", episode_seconds=0.1)
    one = ExpertPolicy.from_env(env)
    o, _ = env.reset(seed=0)
    assert one.predict(o)[0].shape == env.action_space.shape


def test_bad_arguments():
    env = gym.make("swimenv/Jellyfish-v0", episode_seconds=0.1)
    with pytest.raises(ValueError, match="kp"):
        ExpertPolicy.from_env(env, kp=-1.0)
    with pytest.raises(TypeError, match="swimenv environment"):
        ExpertPolicy.from_env(gym.make("CartPole-v1"))
