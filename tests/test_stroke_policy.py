"""swimenv.rl.stroke_policy: the random initial action mean (a random stroke), SB3's policy otherwise, its training
by PPO on the gait interface, its save / load, and the errors."""

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from gymnasium import spaces  # noqa: E402

from swimenv.rl.stroke_policy import RandomStrokePolicy  # noqa: E402

OBS = spaces.Box(-10.0, 10.0, (12,), np.float32)
ACT = spaces.Box(-1.0, 1.0, (35,), np.float32)


def _policy(stroke_init, seed=0, **kw):
    th.manual_seed(seed)
    return RandomStrokePolicy(OBS, ACT, lambda _: 3e-4, stroke_init=stroke_init, **kw)


def _mean(pol, obs):
    with th.no_grad():
        return pol.get_distribution(th.as_tensor(obs, dtype=th.float32)).distribution.mean.numpy()


def test_the_initial_mean_is_a_random_constant_of_sd_stroke_init():
    pol = _policy(0.05)
    b = pol.action_net.bias.detach().numpy()
    # 35 draws of sd 0.05: the sample sd is within 30 % of it (chi distribution, 35 degrees of freedom: 3.5 sd)
    assert 0.035 < b.std() < 0.065
    obs = np.random.default_rng(1).uniform(-1, 1, (4, 12)).astype(np.float32)
    m = _mean(pol, obs)
    # SB3's action layer (gain 0.01) adds a state feedback of ~0.01 of a unit latent: the mean is the bias up to it
    assert np.abs(m - b).max() < 0.02 and np.abs(m).max() > 0.08
    assert not np.allclose(pol.action_net.bias.detach().numpy(), _policy(0.05, seed=1).action_net.bias.detach().numpy())


def test_a_zero_stroke_is_sb3s_policy():
    from stable_baselines3.common.policies import ActorCriticPolicy

    pol = _policy(0.0)
    th.manual_seed(0)
    ref = ActorCriticPolicy(OBS, ACT, lambda _: 3e-4)
    assert float(pol.action_net.bias.detach().abs().max()) == 0.0
    obs = np.random.default_rng(2).uniform(-1, 1, (3, 12)).astype(np.float32)
    np.testing.assert_allclose(_mean(pol, obs), _mean(ref, obs), atol=1e-7)


def test_ppo_trains_saves_and_loads_the_stroke(tmp_path):
    from stable_baselines3 import PPO

    from swimenv.rl.records import make_venv

    venv = make_venv("swimenv/Jellyfish-v0", 2, 0, {"action_mode": "gait", "episode_seconds": 0.5})
    model = PPO(RandomStrokePolicy, venv, n_steps=8, batch_size=16, n_epochs=1, seed=4,
                policy_kwargs={"stroke_init": 0.05})
    b0 = model.policy.action_net.bias.detach().clone()
    assert float(b0.abs().max()) > 0.05  # seeded by SB3 from the run's seed: off the saddle
    assert id(model.policy.action_net.bias) in {id(p) for g in model.policy.optimizer.param_groups for p in g["params"]}
    model.learn(16)
    b1 = model.policy.action_net.bias.detach().clone()
    assert float((b1 - b0).abs().max()) > 0  # PPO's update moved the stroke
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", env=venv)
    assert isinstance(loaded.policy, RandomStrokePolicy) and loaded.policy.stroke_init == 0.05
    assert th.equal(loaded.policy.action_net.bias, b1)


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf")])
def test_bad_stroke_init(value):
    with pytest.raises(ValueError, match="stroke_init must be a finite number >= 0"):
        RandomStrokePolicy(OBS, ACT, lambda _: 3e-4, stroke_init=value)


def test_a_discrete_action_space_is_refused():
    with pytest.raises(ValueError, match="needs continuous"):
        RandomStrokePolicy(OBS, spaces.Discrete(3), lambda _: 3e-4)
