"""The per-stroke gait interface, action_mode="gait" (issue 12): one decision per gait period, a
tracking layer that realises the commanded gait, the optimal gaits inside the action space."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs.gait_mode import gait_action, gait_from_action


def _paper_action(env) -> np.ndarray:
    core = env.unwrapped.core
    g = core.model.gait
    cfg = core.cfg
    phi_hat = np.asarray(g.theta_phasor) @ core.inner.B_a  # joint phasors of the paper's optimum
    return gait_action(phi_hat, g.omega, amplitude=cfg.gait_amplitude, omega_ref=core.omega_ref,
                       omega_range=cfg.gait_omega_range).astype(np.float32)


def _episode(env, action):
    env.reset(seed=0)
    infos, rets = [], 0.0
    while True:
        _, r, term, trunc, info = env.step(action)
        infos.append(info)
        rets += r
        if term or trunc:
            return infos, rets, term


def test_tracking_layer_realises_the_paper_gait_on_the_bilinear_body():
    """Commanding the paper's optimum every stroke on eq. (3), the model it is optimal for, gives the
    solver's speed and cost: the tracking layer realises the commanded gait. The first stroke ramps
    up from rest in shape and the last is cut by the time limit; strokes 3..12 are steady. 2% covers
    the phase step of rounding the 158.4 ms period to 158 control periods (measured: 0.4% slow,
    0.1% dear)."""
    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", dynamics="bilinear")
    m = env.unwrapped.core.model
    infos, _, term = _episode(env, _paper_action(env))
    assert not term and len(infos) == 13  # 2 s of 158-ms strokes
    assert sum(i["steps"] for i in infos) == 2000  # every control period of the episode, once
    steady = infos[2:12]
    v = np.mean([i["v_x"] for i in steady])
    c = np.mean([i["cost_rate"] for i in steady])
    assert v == pytest.approx(-0.1, rel=0.02)
    assert c == pytest.approx(m.c_ref, rel=0.02)
    assert max(i["clip_fraction"] for i in infos) == 0.0
    assert all(i["omega"] == pytest.approx(m.gait.omega) for i in infos)


def test_gait_mode_matches_the_torque_mode_expert_on_the_nonlinear_body():
    """The same gait through the torque interface by the expert (feedforward + PD, the same law):
    speed and power agree to 2% (the expert keeps one clock, the strokes restart their phase)."""
    from swimenv.expert import ExpertPolicy

    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait")
    infos, _, term = _episode(env, _paper_action(env))
    assert not term
    v_gait = np.mean([i["v_x"] for i in infos[2:12]])
    p_gait = np.mean([i["power"] for i in infos[2:12]])
    tenv = gym.make("swimenv/Jellyfish-v0")
    expert = ExpertPolicy.from_env(tenv)
    obs, _ = tenv.reset(seed=0)
    vs, ps = [], []
    for k in range(2000):
        a, _ = expert.predict(obs, episode_start=np.array([k == 0]))
        obs, _, term, _, info = tenv.step(a)
        assert not term
        if 316 <= k < 1900:  # the same span as strokes 3..12
            vs.append(info["v_x"])
            ps.append(info["power"])
    assert v_gait == pytest.approx(np.mean(vs), rel=0.02)
    assert p_gait == pytest.approx(np.mean(ps), rel=0.02)


@pytest.mark.parametrize("cost", ["power", "bending_rate", "torque_rate"])
def test_paper_optima_lie_inside_the_action_space(cost):
    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", cost=cost)
    a = _paper_action(env)
    assert env.action_space.contains(a)
    core = env.unwrapped.core
    phi_hat, omega = gait_from_action(a[None], 1, 17, core.cfg.gait_amplitude, core.omega_ref, core.cfg.gait_omega_range)
    np.testing.assert_allclose(phi_hat[0, 0], np.asarray(core.model.gait.theta_phasor) @ core.inner.B_a, rtol=1e-6, atol=1e-7)
    assert omega[0] == pytest.approx(core.model.gait.omega, rel=1e-6)


def test_action_layout_harmonics_and_refusals():
    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", gait_harmonics=3)
    assert env.action_space.shape == (2 * 3 * 17 + 1,)
    with pytest.raises(ValueError, match="outside the action space"):
        gait_action(np.full(17, 4.0), 40.0, amplitude=0.9 * np.pi, omega_ref=39.7, omega_range=4.0)
    with pytest.raises(ValueError, match="every joint actuated"):
        gym.make("swimenv/Jellyfish-v0", action_mode="gait", actuated="odd")
    for kw, name in (({"gait_harmonics": 0}, "gait_harmonics"), ({"gait_amplitude": -1.0}, "gait_amplitude"),
                     ({"gait_omega_range": 1.0}, "gait_omega_range")):
        with pytest.raises(ValueError, match=name):
            gym.make("swimenv/Jellyfish-v0", action_mode="gait", **kw)


def test_vector_env_equals_single_envs_and_pickles():
    """Bodies with different frequencies take different numbers of control periods per decision;
    the vector env steps them as one batch and still reproduces each single env."""
    rng = np.random.default_rng(3)
    acts = rng.uniform(-0.15, 0.15, size=(3, 35)).astype(np.float32)
    acts[:, -1] = [-0.2, 0.0, 0.25]
    venv = gym.make_vec("swimenv/Jellyfish-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        action_mode="gait", episode_seconds=0.6)
    vobs, _ = venv.reset(seed=10)
    out = [venv.step(acts) for _ in range(2)]
    for i in range(3):
        env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", episode_seconds=0.6)
        obs, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(obs, vobs[i])
        for k in range(2):
            obs, r, *_ , info = env.step(acts[i])
            np.testing.assert_allclose(obs, out[k][0][i], rtol=1e-12, atol=1e-12)
            assert r == pytest.approx(out[k][1][i], rel=1e-12)
            assert info["steps"] == out[k][4]["steps"][i]
    assert len({float(out[0][4]["steps"][i]) for i in range(3)}) == 3
    clone = pickle.loads(pickle.dumps(venv.unwrapped))
    a = clone.step(acts)
    b = venv.step(acts)
    np.testing.assert_array_equal(a[0], b[0])


def test_ramp_helper_derivatives_match_finite_differences():
    """swimenv.expert.reference.ramped (the start-up ramp shared by the experts and the gait interface): its first
    and second derivatives are those of s(t) g(t) (central differences, h = 1e-5 s: error ~h^2 |f'''|
    ~ 1e-6 of the scale here), per-body ramp lengths, and no ramp (length 0) leaves g unchanged."""
    from swimenv.expert.reference import ramped

    w, T = 30.0, np.array([0.2, 0.35, 0.0])

    def g(t):
        e = np.exp(1j * w * t)[:, None] * np.array([0.3 + 0.1j, -0.2j])[None, :]
        return np.real(e), np.real(1j * w * e), np.real(-w * w * e)

    t = np.array([0.07, 0.21, 0.1])
    f, df, ddf = ramped(t, T, *g(t))
    h = 1e-5
    fp, fm = ramped(t + h, T, *g(t + h))[0], ramped(t - h, T, *g(t - h))[0]
    np.testing.assert_allclose(df, (fp - fm) / (2 * h), rtol=0, atol=1e-5)
    np.testing.assert_allclose(ddf, (fp - 2 * f + fm) / h**2, rtol=0, atol=2e-2)
    np.testing.assert_array_equal(f[2], g(t)[0][2])  # no ramp


def test_gait_center_paper_puts_the_paper_gait_at_the_zero_action():
    """``gait_center="paper"``: a = 0 commands the paper's optimum (its joint phasors at omega*), the
    map stays affine (gait_action inverts gait_of), the nonlinear optimum under the rules stays
    inside the action space, and a bad centre is refused naming the parameter."""
    from swimenv.expert import optimal_gait_of

    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", dynamics="nonlinear", gait_center="paper")
    core = env.unwrapped.core
    g = core.model.gait
    ph0, w0 = core.gait_of(np.zeros((1, core.l)))
    np.testing.assert_allclose(ph0[0, 0], np.asarray(g.theta_phasor) @ core.inner.B_a, atol=1e-15)
    assert w0[0] == pytest.approx(g.omega, rel=1e-15)
    opt = optimal_gait_of(core.inner)
    a = gait_action(opt.joint_phasors, opt.omega, amplitude=core.amplitude, omega_ref=core.omega_ref,
                    omega_range=core.omega_range, center=core.center)
    assert np.abs(a).max() < 1.0
    ph, w = core.gait_of(a[None])
    np.testing.assert_allclose(ph[0], opt.joint_phasors, atol=1e-12)
    assert w[0] == pytest.approx(opt.omega, rel=1e-12)
    with pytest.raises(ValueError, match="gait_center"):
        gym.make("swimenv/Jellyfish-v0", action_mode="gait", gait_center="optimum")
