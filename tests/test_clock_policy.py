"""swimenv.rl.clock_policy: the clock path's initial random stroke, its place in the action mean, its training,
its save / load, and the errors; swimenv.rl.train.resolve_policy."""

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from gymnasium import spaces  # noqa: E402

from swimenv.rl.clock_policy import ClockStrokePolicy  # noqa: E402
from swimenv.rl.train import resolve_policy  # noqa: E402

_HI = np.array([10.0] * 10 + [1.0, 1.0], np.float32)  # ... then the clock's sin, cos (bounds +-1)
OBS = spaces.Box(-_HI, _HI, dtype=np.float32)
ACT = spaces.Box(-1.0, 1.0, (5,), np.float32)


def _policy(stroke_init, seed=0, **kw):
    th.manual_seed(seed)
    return ClockStrokePolicy(OBS, ACT, lambda _: 3e-4, stroke_init=stroke_init, **kw)


def _mean(pol, obs):
    with th.no_grad():
        return pol.get_distribution(th.as_tensor(obs, dtype=th.float32)).distribution.mean.numpy()


def test_the_mean_is_sb3s_plus_a_random_linear_map_of_the_clock():
    pol = _policy(0.15)
    B = pol.clock_net.weight.detach().numpy()
    assert B.shape == (5, 2)
    # 10 draws of sd 0.15: the sample sd is within a factor 2 of it (chi distribution, 10 degrees of freedom)
    assert 0.075 < B.std() < 0.3
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (4, 12)).astype(np.float32)
    no_clock = obs.copy()
    no_clock[:, -2:] = 0.0
    # only the clock's two entries reach the action through B; the rest of the mean is SB3's
    got = _mean(pol, obs) - _mean(pol, no_clock)
    latent_part = pol.action_net(pol.mlp_extractor.forward_actor(pol.extract_features(th.as_tensor(obs))))
    latent_zero = pol.action_net(pol.mlp_extractor.forward_actor(pol.extract_features(th.as_tensor(no_clock))))
    expect = obs[:, -2:] @ B.T + (latent_part - latent_zero).detach().numpy()
    np.testing.assert_allclose(got, expect, atol=1e-6)


def test_a_zero_stroke_is_sb3s_policy():
    pol = _policy(0.0)
    assert float(pol.clock_net.weight.detach().abs().max()) == 0.0
    from stable_baselines3.common.policies import ActorCriticPolicy

    th.manual_seed(0)
    ref = ActorCriticPolicy(OBS, ACT, lambda _: 3e-4)
    ref.load_state_dict({k: v for k, v in pol.state_dict().items() if not k.startswith("clock_net")})
    obs = np.random.default_rng(2).uniform(-1, 1, (3, 12)).astype(np.float32)
    np.testing.assert_allclose(_mean(pol, obs), _mean(ref, obs), atol=1e-7)


def test_the_optimiser_trains_the_clock_path():
    pol = _policy(0.1)
    in_opt = {id(p) for g in pol.optimizer.param_groups for p in g["params"]}
    assert id(pol.clock_net.weight) in in_opt and all(id(p) in in_opt for p in pol.parameters())
    obs = th.as_tensor(np.random.default_rng(3).uniform(-1, 1, (8, 12)).astype(np.float32))
    before = pol.clock_net.weight.detach().clone()
    _, logp, _ = pol.evaluate_actions(obs, th.ones(8, 5) * 0.5)
    (-logp.mean()).backward()
    pol.optimizer.step()
    assert float((pol.clock_net.weight - before).abs().max()) > 1e-5


def test_ppo_saves_and_loads_the_stroke(tmp_path):
    from stable_baselines3 import PPO

    from swimenv.rl.records import make_venv

    venv = make_venv("swimenv/Jellyfish-v0", 2, 0, {"action_mode": "servo", "control_dt": 0.0125, "phase_clock": 25.0,
                                                  "episode_seconds": 0.5})
    model = PPO(ClockStrokePolicy, venv, n_steps=16, batch_size=32, n_epochs=1, seed=4,
                policy_kwargs={"stroke_init": 0.15})
    B0 = model.policy.clock_net.weight.detach().clone()
    model.learn(32)
    B1 = model.policy.clock_net.weight.detach().clone()
    assert float((B1 - B0).abs().max()) > 0  # PPO's update moved the stroke
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", env=venv)
    assert isinstance(loaded.policy, ClockStrokePolicy) and loaded.policy.stroke_init == 0.15
    assert th.equal(loaded.policy.clock_net.weight, B1)


def test_open_loop_the_state_does_not_reach_the_mean_and_stays_out():
    """feedback=False: the mean is the action layer's bias plus B [sin, cos], before and after an optimiser step."""
    pol = _policy(0.15, feedback=False)
    rng = np.random.default_rng(5)
    obs = rng.uniform(-1, 1, (6, 12)).astype(np.float32)
    other = rng.uniform(-1, 1, (6, 12)).astype(np.float32)
    other[:, -2:] = obs[:, -2:]  # the same clock, a different body state
    B = pol.clock_net.weight.detach().numpy().copy()
    b = pol.action_net.bias.detach().numpy().copy()
    np.testing.assert_allclose(_mean(pol, obs), obs[:, -2:] @ B.T + b, atol=1e-6)
    np.testing.assert_allclose(_mean(pol, obs), _mean(pol, other), atol=1e-6)
    _, logp, _ = pol.evaluate_actions(th.as_tensor(obs), th.ones(6, 5) * 0.5)
    (-logp.mean()).backward()
    pol.optimizer.step()
    assert float(pol.action_net.weight.detach().abs().max()) == 0.0
    assert float(np.abs(pol.clock_net.weight.detach().numpy() - B).max()) > 1e-5  # the path still trains
    assert float(np.abs(pol.action_net.bias.detach().numpy() - b).max()) > 1e-5  # and the constant
    np.testing.assert_allclose(_mean(pol, obs), _mean(pol, other), atol=1e-6)


def test_open_loop_saves_and_loads(tmp_path):
    from stable_baselines3 import PPO

    from swimenv.rl.records import make_venv

    venv = make_venv("swimenv/Jellyfish-v0", 2, 0, {"action_mode": "servo", "control_dt": 0.0125, "phase_clock": 20.0,
                                                  "episode_seconds": 0.5})
    model = PPO(ClockStrokePolicy, venv, n_steps=16, batch_size=32, n_epochs=1, seed=4,
                policy_kwargs={"stroke_init": 0.15, "feedback": False})
    model.learn(32)
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", env=venv)
    assert loaded.policy.feedback is False
    assert float(loaded.policy.action_net.weight.abs().max()) == 0.0
    assert not loaded.policy.action_net.weight.requires_grad


def test_gsde_noise_is_a_random_stroke_of_the_clock():
    """use_sde: the noise is [sin, cos] Theta (Theta 2 x l, drawn by reset_noise), its variance the clock's squares
    times the sd's; the body's state does not reach it."""
    pol = _policy(0.1, feedback=False, use_sde=True, log_std_init=-1.0)
    assert tuple(pol.log_std.shape) == (2, 5) and pol.action_dist.latent_sde_dim == 2
    rng = np.random.default_rng(6)
    obs = rng.uniform(-1, 1, (4, 12)).astype(np.float32)
    pol.reset_noise(4)
    theta = pol.action_dist.exploration_matrices.detach().numpy()  # (4, 2, 5)
    with th.no_grad():
        dist = pol.get_distribution(th.as_tensor(obs))
        act = dist.get_actions().numpy()
        mean = dist.distribution.mean.numpy()
        var = dist.distribution.variance.numpy()
    np.testing.assert_allclose(act - mean, np.einsum("bi,bij->bj", obs[:, -2:], theta), atol=1e-6)
    std = np.exp(-1.0)
    expect = (obs[:, -2:] ** 2).sum(1, keepdims=True) * std**2 * np.ones((1, 5))
    np.testing.assert_allclose(var, expect, atol=2e-6)  # SB3's variance carries a 1e-6 floor
    # 40 draws a column of sd e^-1: the sample sd is within 30 % of it (chi distribution, 40 degrees of freedom)
    pol.reset_noise(20)
    assert 0.7 * std < pol.action_dist.exploration_matrices.std().item() < 1.3 * std


def test_ppo_trains_with_gsde_on_the_clock(tmp_path):
    from stable_baselines3 import PPO

    from swimenv.rl.records import make_venv

    venv = make_venv("swimenv/Jellyfish-v0", 2, 0, {"action_mode": "servo", "control_dt": 0.0125, "phase_clock": 20.0,
                                                  "episode_seconds": 0.5})
    model = PPO(ClockStrokePolicy, venv, n_steps=16, batch_size=32, n_epochs=1, seed=4, use_sde=True,
                sde_sample_freq=-1, policy_kwargs={"stroke_init": 0.15, "feedback": False, "log_std_init": -2.0})
    s0 = model.policy.log_std.detach().clone()
    model.learn(32)
    assert float((model.policy.log_std - s0).abs().max()) > 0  # PPO's update moved the noise's sd
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", env=venv)
    assert loaded.policy.use_sde and tuple(loaded.policy.log_std.shape) == (2, venv.action_space.shape[0])
    assert th.equal(loaded.policy.log_std, model.policy.log_std)


@pytest.mark.parametrize("kw, match", [({"feedback": "no"}, "feedback must be True or False"),
                                       ({"stroke_init": -0.1}, "stroke_init must be a finite number >= 0"),
                                       ({"stroke_init": float("nan")}, "stroke_init must be a finite number >= 0"),
                                       ({"use_sde": True, "squash_output": True}, "takes neither"),
                                       ({"use_sde": True, "use_expln": True}, "takes neither")])
def test_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        ClockStrokePolicy(OBS, ACT, lambda _: 3e-4, **kw)


def test_a_discrete_action_space_or_a_clockless_observation_is_refused():
    """Discrete actions, too short an observation, or one whose last two entries are not the clock's."""
    with pytest.raises(ValueError, match="continuous"):
        ClockStrokePolicy(OBS, spaces.Discrete(3), lambda _: 3e-4)
    with pytest.raises(ValueError, match="ends in the clock"):
        ClockStrokePolicy(spaces.Box(-1, 1, (2,), np.float32), ACT, lambda _: 3e-4)
    with pytest.raises(ValueError, match="make the env with phase_clock"):  # a servo env's observation without it
        ClockStrokePolicy(spaces.Box(-10.0, 10.0, (12,), np.float32), ACT, lambda _: 3e-4)


def test_resolve_policy():
    assert resolve_policy("MlpPolicy") == "MlpPolicy"
    assert resolve_policy("swimenv.rl.clock_policy:ClockStrokePolicy") is ClockStrokePolicy
    with pytest.raises(ValueError, match="a swimenv class as module:Class"):
        resolve_policy("os:system")
    with pytest.raises(ValueError, match="does not import"):
        resolve_policy("swimenv.rl.clock_policy:NoSuchPolicy")
