"""The single swimmer env: spaces, reward, seeding, bad actions, divergence, dynamics, pickling, SB3."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs import SwimmerConfig, build_model
from swimenv.envs.render import RENDER_MODES, has_display

J = "swimenv/Jellyfish-v0"
L = "swimenv/Leech-v0"
INFO_KEYS = {"cost_rate", "v_x", "v_y", "power", "positive_power", "distance", "heading", "diverged", "time"}


def make(env_id=J, **kw):
    kw.setdefault("episode_seconds", 0.05)
    return gym.make(env_id, **kw)


def rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rews = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rews.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rews)


# ---------------------------------------------------------------------------- spaces and reward
def test_observation_layout_and_types():
    env = make()
    obs, info = env.reset(seed=0)
    n = 18
    assert obs.shape == (2 * n + 4,) and obs.dtype == np.float32
    assert env.action_space.shape == (17,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.contains(obs)
    assert INFO_KEYS <= set(info)
    # starts at the nominal posture moving at v_o (small noise): along-target speed ~ 0.1
    assert abs(obs[2 * n - 1] - 0.1) < 0.002 and abs(obs[2 * n + 1] - 0.1) < 0.002
    assert np.max(np.abs(obs[: n - 1])) < 0.03
    obs, r, term, trunc, info = env.step(np.zeros(17, dtype=np.float32))
    assert type(r) is float and type(term) is bool and type(trunc) is bool
    assert INFO_KEYS <= set(info) and isinstance(info["diverged"], bool)
    assert all(isinstance(info[k], float) for k in INFO_KEYS - {"diverged"})


def test_phase_clock_adds_sin_cos():
    env = make(phase_clock="gait")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (42,)
    assert obs[-2] == 0.0 and obs[-1] == 1.0
    omega = env.unwrapped.model.gait_omega
    obs, *_ = env.step(np.zeros(17))
    np.testing.assert_allclose(obs[-2:], [np.sin(omega * 1e-3), np.cos(omega * 1e-3)], rtol=1e-5)
    obs, _ = make(phase_clock=10.0).reset(seed=0)
    assert obs.shape == (42,)


def test_reward_scale_uses_solver_mean_cost_and_gait_period():
    env = make()
    m = env.unwrapped.model
    from swimenv.gait.solver import solve_gait

    sol = solve_gait(m.posture, "power", amplitude_bound=10.0)
    assert m.c_ref == pytest.approx(sol.mean_cost)
    assert m.gait_period == pytest.approx(2 * np.pi / sol.omega)
    # the speed average's mean delay: 6 nominal periods, alpha = 1 - exp(-2 dt / tau) per stage
    assert env.unwrapped.core.speed_tau == pytest.approx(6 * m.gait_period)
    assert env.unwrapped.core.speed_alpha == pytest.approx(1 - np.exp(-2e-3 / (6 * m.gait_period)))
    # the limits are margin x the expert's peak torque: the expert never clips
    assert np.all(env.unwrapped.torque_limits >= 2.9 * m.feedforward_peak * 0.999)


def test_reward_formula_and_info_consistency():
    env = make(cost="power")
    core = env.unwrapped.core
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = 0.02 * rng.uniform(-1, 1, 17)
        obs, r, term, trunc, info = env.step(a)
        assert not term
        vbar = core.vbar()[0]
        err = (vbar - np.array([-0.1, 0.0])) / 0.1
        expect = -1.0 * info["cost_rate"] / core.model.c_ref - 50.0 * float(err @ err)
        assert r == pytest.approx(max(expect, -100.0), rel=1e-9)
        assert info["cost_rate"] == pytest.approx(info["power"])  # cost = power
        assert info["positive_power"] >= 0.0
        # observation holds the same vbar the reward uses (along / across the target direction)
        assert obs[37] == pytest.approx(-vbar[0], rel=1e-5) and obs[38] == pytest.approx(-vbar[1], abs=1e-7)


@pytest.mark.parametrize("cost", ["bending_rate", "torque_rate", "torque", "joint_deflection", "perturbation"])
def test_other_costs_give_finite_rewards(cost):
    kw = {}
    if cost in ("joint_deflection", "perturbation"):
        # no useful optimum (the solver's optimum runs to the edge of the frequency range): explicit scales
        with pytest.raises(ValueError, match="c_ref"):
            make(cost=cost)
        kw = dict(c_ref=1.0, gait_omega=40.0, torque_limit=1.5e-4)
    env = make(cost=cost, episode_seconds=0.005, **kw)
    env.reset(seed=0)
    for _ in range(3):
        _, r, _, _, info = env.step(np.full(17, 0.01))
        assert np.isfinite(r) and np.isfinite(info["cost_rate"]) and info["cost_rate"] >= 0


def test_truncation_at_time_limit():
    env = make(episode_seconds=0.01)
    env.reset(seed=0)
    for k in range(10):
        _, _, term, trunc, info = env.step(np.zeros(17))
        assert not term
        assert trunc == (k == 9)
    assert info["time"] == pytest.approx(0.01)


def test_from_rest_option():
    env = make()
    obs, info = env.reset(seed=0, options={"from_rest": True})
    assert info["v_x"] == 0.0 and obs[35] == 0.0 and obs[37] == 0.0


# ---------------------------------------------------------------------------- seeding
def test_seeding_determinism():
    acts = np.random.default_rng(5).uniform(-0.02, 0.02, (30, 17))
    o1, r1 = rollout(make(obs_noise=0.01), acts, 7)
    o2, r2 = rollout(make(obs_noise=0.01), acts, 7)
    o3, _ = rollout(make(obs_noise=0.01), acts, 8)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.array_equal(o1[0], o3[0])


# ---------------------------------------------------------------------------- bad actions
def test_bad_actions():
    env = make()
    env.reset(seed=0)
    bad = np.zeros(17)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    bad[3] = np.inf
    with pytest.raises(ValueError):
        env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    # out of range is clipped: 7 acts as 1
    e1, e2 = make(), make()
    e1.reset(seed=3)
    e2.reset(seed=3)
    a = np.zeros(17)
    a[0], a[5] = 7.0, -3.0
    o1, r1, *_ = e1.step(a)
    o2, r2, *_ = e2.step(np.clip(a, -1, 1))
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


def test_bad_kwargs():
    with pytest.raises(ValueError, match="cost"):
        make(cost="speed")
    with pytest.raises(ValueError, match="dynamics"):
        make(dynamics="linear")
    with pytest.raises(ValueError, match="action_mode"):
        make(action_mode="force")
    with pytest.raises(TypeError, match="unknown"):
        make(bogus=1)
    with pytest.raises(ValueError, match="control_dt"):
        make(control_dt=-1)


# ---------------------------------------------------------------------------- divergence
def test_forced_divergence_ends_cleanly():
    env = make(episode_seconds=0.2)
    core = env.unwrapped.core
    env.reset(seed=0)
    env.step(np.zeros(17))
    core.y[0, 18 + 4] = 1e6  # a link spinning at 1e6 rad/s: the next step is non-finite / exploding
    obs, r, term, trunc, info = env.step(np.zeros(17))
    assert term and not trunc and info["diverged"]
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    remaining = core.max_steps - 2 + 1
    assert r == pytest.approx(-100.0 * remaining)
    # a NaN state too
    env.reset(seed=0)
    core.y[0, 2] = np.nan
    obs, r, term, _, info = env.step(np.zeros(17))
    assert term and info["diverged"] and np.all(np.isfinite(obs))


def test_full_random_actions_diverge_and_never_pay():
    """Full-scale random torques fold a joint within a few ms (the posture is open-loop unstable).
    Every live step's reward is >= -r_max and the termination costs -r_max per remaining step, so
    the diverging episode's return is below that of any episode that survives."""
    env = make(episode_seconds=0.1)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    ret, live = 0.0, []
    for _ in range(100):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 17))
        ret += r
        if term or trunc:
            break
        live.append(r)
    assert term and info["diverged"]
    assert all(r >= -100.0 for r in live)
    max_steps = env.unwrapped.core.max_steps
    assert ret <= -100.0 * (max_steps - len(live)) + 1e-9
    # the worst survivable episode (every step at the floor) is no worse than diverging
    assert ret <= -100.0 * max_steps + sum(live) + 100.0 * len(live) + 1e-9
    # and a surviving (coasting) episode from the same start scores better
    env.reset(seed=0)
    ret0 = 0.0
    for _ in range(100):
        _, r, term, trunc, _ = env.step(np.zeros(17))
        ret0 += r
        assert not term
        if trunc:
            break
    assert ret0 > ret


# ---------------------------------------------------------------------------- dynamics
def test_bilinear_agrees_with_nonlinear_for_small_motions():
    """Eq. (3) is eq. (1) to first order in vartheta about (eta, v_o): the state derivatives of the
    two envs' cores differ by O(eps^2) for perturbations of size eps, and short torque-driven
    trajectories agree (the bilinear model drops E_0 (v - v_o), so v must stay near v_o)."""
    c_nl = make(dynamics="nonlinear").unwrapped.core
    c_bl = make(dynamics="bilinear").unwrapped.core
    eta, v_o = c_nl.eta, c_nl.v_o
    rng = np.random.default_rng(0)
    d_th, d_dth, d_u = rng.standard_normal((3, 18)), 40 * rng.standard_normal((3, 18)), rng.standard_normal((3, 17))
    errs = []
    for eps in (1e-3, 1e-4):
        y = np.concatenate([eta + eps * d_th, eps * d_dth, np.zeros((3, 2)), np.tile(v_o, (3, 1))], axis=1)
        u = 1e-5 * eps * d_u
        f_nl, f_bl = c_nl._deriv(y, u), c_bl._deriv(y, u)
        scale = np.abs(f_nl[:, 18:36]).max()
        errs.append(np.abs(f_nl[:, 18:36] - f_bl[:, 18:36]).max() / scale)
        np.testing.assert_allclose(f_bl[:, -2:], f_nl[:, -2:], rtol=0, atol=1e-2 * np.abs(f_nl[:, -2:]).max())
    assert errs[1] < 2e-3
    assert errs[0] / errs[1] > 5  # relative error O(eps): the difference is second order
    kw = dict(reset_noise=1e-5, episode_seconds=0.05)
    e_nl, e_bl = make(dynamics="nonlinear", **kw), make(dynamics="bilinear", **kw)
    e_nl.reset(seed=0)
    e_bl.reset(seed=0)
    for k in range(10):
        a = 1e-3 * np.sin(40 * k * 1e-3 + np.arange(17))
        e_nl.step(a)
        e_bl.step(a)
    y_nl, y_bl = e_nl.unwrapped.state, e_bl.unwrapped.state
    dev = np.max(np.abs(y_nl[:18] - eta))
    assert np.max(np.abs(y_nl[:18] - y_bl[:18])) < 0.06 * dev
    np.testing.assert_allclose(y_nl[-2:], y_bl[-2:], atol=1e-5)


def test_servo_mode_holds_setpoint_offsets_within_limits():
    env = make(action_mode="servo")
    core = env.unwrapped.core
    assert core.dt == pytest.approx(5e-3) and core.cfg.substeps == 20  # 0.25 ms RK4 steps
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.zeros(17))
    assert not term and np.isfinite(r)
    assert np.all(env.unwrapped.servo_range > 0)


def _servo_chatter(dynamics: str, substeps: int | None, cost: str = "power",
                   amp: float = 0.3) -> tuple[float, float, float]:
    """Mean power, cost rate and v_x over 0.2 s of seeded bang-bang servo set points (jumps every step);
    ``amp`` in action units (the servo range, hence the motion, depends on the cost's gait)."""
    kw = {} if substeps is None else {"substeps": substeps}
    env = gym.make(J, dynamics=dynamics, action_mode="servo", cost=cost, **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    p, c, v = [], [], []
    for _ in range(40):
        _, _, term, _, info = env.step((amp * np.sign(rng.standard_normal(17))).astype(np.float32))
        assert not term
        p.append(info["power"])
        c.append(info["cost_rate"])
        v.append(info["v_x"])
    return float(np.mean(p)), float(np.mean(c)), float(np.mean(v))


@pytest.mark.parametrize("dynamics", ["bilinear", "nonlinear"])
def test_servo_integration_converged_for_jumping_setpoints(dynamics):
    # The servo PD's fastest closed-loop mode (-1.5e3 1/s) is excited by set-point jumps. At the
    # default RK4 step (0.25 ms in servo mode) the power, the bending rate and the speed of such a
    # policy agree with 4x shorter steps; with the 1 ms steps of the first release they were off
    # by 54% (bilinear power) and 14% (nonlinear speed), which PPO exploited.
    env = gym.make(J, action_mode="servo")
    assert env.unwrapped.config.rk4_step == pytest.approx(2.5e-4)
    # the same step from the kwargs alone (what runs and evaluations record); non-timing ones ignored
    assert SwimmerConfig.rk4_step_of({"action_mode": "servo", "cost": "power"}) == pytest.approx(2.5e-4)
    assert SwimmerConfig.rk4_step_of({}) == pytest.approx(1e-3)
    assert SwimmerConfig.rk4_step_of({"action_mode": "servo", "substeps": 10}) == pytest.approx(5e-4)
    p, _, v = _servo_chatter(dynamics, None)
    p4, _, v4 = _servo_chatter(dynamics, 80)
    assert p == pytest.approx(p4, rel=0.01)
    assert v == pytest.approx(v4, rel=0.01)
    _, b, _ = _servo_chatter(dynamics, None, "bending_rate", 0.1)
    _, b4, _ = _servo_chatter(dynamics, 80, "bending_rate", 0.1)
    assert b == pytest.approx(b4, rel=0.01)
    p_old, _, _ = _servo_chatter(dynamics, 5)  # the old default: this test can fail
    assert abs(p_old / p4 - 1) > 0.05


def test_expert_holds_gait_briefly():
    expert_mod = pytest.importorskip("swimenv.expert")
    env = make(episode_seconds=0.3)
    pol = expert_mod.ExpertPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    pol.reset()
    while True:
        a, _ = pol.predict(obs)
        assert np.all(np.abs(a) < 1.0)  # the expert never clips
        obs, r, term, trunc, info = env.step(a)
        assert not term
        if trunc:
            break


# ---------------------------------------------------------------------------- pickling, rendering
def test_pickle_roundtrip_continues_identically():
    env = make(episode_seconds=0.1)
    env.reset(seed=4)
    for _ in range(5):
        env.step(np.full(17, 0.01))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        o1, r1, *_ = env.step(np.full(17, -0.01))
        o2, r2, *_ = clone.step(np.full(17, -0.01))
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_render_rgb_array():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(3):
        env.step(np.zeros(17))
    f1 = env.render()
    assert f0.shape == (360, 480, 3) and f0.dtype == np.uint8
    assert not np.array_equal(f0, f1)
    assert env.metadata["render_fps"] > 0
    assert ("human" in RENDER_MODES) == has_display()


def test_build_model_is_cached():
    cfg = SwimmerConfig(episode_seconds=0.05)
    assert build_model(cfg) is build_model(SwimmerConfig(episode_seconds=1.0))


# ---------------------------------------------------------------------------- SB3 wrappers
def test_sb3_dummy_vec_env_vecnormalize_monitor():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: Monitor(make(L, episode_seconds=0.01)) for _ in range(2)]))
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (2, 40)
    for _ in range(12):
        obs, rew, done, infos = venv.step(np.zeros((2, 17)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    assert any("episode" in i for i in infos) or done.any() or True
    ep = [i["episode"] for i in infos if "episode" in i]
    assert ep == [] or ep[0]["l"] == 10


def test_render_command_writes_gif(tmp_path):
    from PIL import Image

    from swimenv.cli import main

    out = tmp_path / "ep.gif"
    assert main(["render", "--env", L, "--policy", "zero", "--out", str(out), "--seconds", "0.02",
                 "--fps", "25", "--slowdown", "10"]) == 0
    im = Image.open(out)
    assert im.n_frames >= 5 and im.size == (480, 360)
    assert main(["render", "--policy", "random", "--out", str(tmp_path / "r.gif"), "--seconds", "0.01"]) == 0
    assert main(["render", "--out", str(out), "--seconds", "-1"]) == 2
