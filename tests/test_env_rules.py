"""The task's rules in the env (issue 10): self-contact ends an episode like a divergence, in both
dynamics; the reward's speed average is frequency-neutral."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs.core import speed_average_step
from swimenv.model.contact import min_clearance
from swimenv.model.integrate import enforced_gait


def _zigzag(core) -> np.ndarray:
    """The nominal posture with links 8..10 folded into a Z: joints 8 and 9 bent by -+0.85 pi
    (|phi| = 0.85 pi -+ 0.18 rad with the U's curvature, inside the joint limit of 0.95 pi the tests
    use), so link 10 comes back alongside link 8, 2 l sin(0.15 pi) = 2.7 mm away (the clearance is
    2.98 mm)."""
    theta = core.eta.copy()
    theta[8:] += 0.85 * np.pi
    theta[9:] -= 0.85 * np.pi
    return theta


@pytest.mark.parametrize("dynamics", ["nonlinear", "bilinear"])
def test_self_contact_terminates_with_the_divergence_penalty(dynamics):
    env = gym.make("swimenv/Jellyfish-v0", dynamics=dynamics, joint_limit=0.95 * np.pi)
    core = env.unwrapped.core
    env.reset(seed=0)
    theta = _zigzag(core)
    phi = np.abs(theta[:-1] - theta[1:])
    assert phi.max() < core.cfg.joint_limit  # not a joint-limit divergence
    assert min_clearance(core.chain, theta)[0] < core.clearance
    core.y[0, :core.n] = theta
    _, r, term, trunc, info = env.step(np.zeros(17, dtype=np.float32))
    assert term and not trunc
    assert info["self_contact"] and not info["diverged"]
    # the penalty of a divergence: -reward_floor per remaining step, this one included
    assert r == pytest.approx(-100.0 * core.max_steps)


def test_contact_rule_off_and_nominal_posture_clear():
    env = gym.make("swimenv/Jellyfish-v0", contact_clearance=0.0, joint_limit=0.95 * np.pi)
    core = env.unwrapped.core
    env.reset(seed=0)
    core.y[0, :core.n] = _zigzag(core)
    _, _, term, _, info = env.step(np.zeros(17, dtype=np.float32))
    assert not term and not info["self_contact"]
    # the default rule never fires on an episode of the nominal posture held still
    env = gym.make("swimenv/Jellyfish-v0")
    env.reset(seed=0)
    for _ in range(20):
        _, _, term, _, info = env.step(np.zeros(17, dtype=np.float32))
        assert not term and not info["self_contact"]


def test_vector_env_reports_self_contact_per_body():
    envs = gym.make_vec("swimenv/Jellyfish-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        joint_limit=0.95 * np.pi)
    core = envs.unwrapped.core
    envs.reset(seed=0)
    core.y[1, :core.n] = _zigzag(core)
    _, _, term, _, info = envs.step(np.zeros((3, 17), dtype=np.float32))
    assert list(term) == [False, True, False]
    assert list(info["self_contact"]) == [False, True, False]


@pytest.mark.parametrize("bad", [-1e-3, "3mm", np.array([1e-3, 2e-3]), 2.0])
def test_contact_clearance_validated(bad):
    with pytest.raises(ValueError, match="contact_clearance"):
        gym.make("swimenv/Jellyfish-v0", contact_clearance=bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "1s", 1e9])
def test_speed_tau_validated(bad):
    with pytest.raises(ValueError, match="speed_tau"):
        gym.make("swimenv/Jellyfish-v0", speed_tau=bad)


@pytest.mark.parametrize("env_id", ["swimenv/Jellyfish-v0", "swimenv/Leech-v0"])
def test_speed_term_is_frequency_neutral(env_id):
    """A periodic gait on target on average pays a speed term < 1% of its cost term at any
    frequency from 1/2 to 2x the nominal one.

    The gaits: the paper's power-optimal shape enforced on the nonlinear body at f x omega*; its
    exact periodic velocity (monodromy) is rescaled to average the target, as the same shape at
    a larger amplitude would (speed, ripple and power all scale as amplitude^2 at leading order),
    so its cost term is its power x (target / mean speed) / c_ref. The per-period mean velocities
    go through the env's own speed average; the first 10 s (> 4 tau) are its start-up.
    The old average, a boxcar over one *nominal* period, fails the same test below nominal."""
    env = gym.make(env_id)
    core = env.unwrapped.core
    m, ch, dt, tgt = core.model, core.chain, core.dt, core.cfg.target_speed
    eta, th_hat, w0 = m.posture.eta, m.gait.theta_phasor, m.gait.omega
    factors = np.array([0.5, 0.7, 1.0, 1.4, 2.0])
    t = np.arange(0.0, 20.0, dt)
    v_steps, cost_terms = [], []
    for f in factors:
        w = f * w0
        eg = enforced_gait(ch, eta, th_hat, w, periods=1, steps_per_period=400)
        T, tp, vp = 2 * np.pi / w, eg.periodic_t, eg.periodic_v
        ts = tp[:-1]
        ph = np.exp(1j * w * ts)
        th = eta + np.real(ph[:, None] * th_hat)
        dth = np.real(1j * w * ph[:, None] * th_hat)
        ddth = np.real(-w * w * ph[:, None] * th_hat)
        _, u = ch.inverse_dynamics(th, dth, ddth, vp[:-1])
        power = np.mean(np.sum((dth @ ch.B_act) * u, axis=1))
        scale = tgt / eg.periodic_mean_velocity[0]
        cost_terms.append(power * scale / m.c_ref)
        # mean velocity over each control period (8-point midpoint rule of the periodic trace)
        sub = (np.arange(8) + 0.5) / 8 * dt
        v = np.mean([np.stack([np.interp((t + s) % T, tp, vp[:, k]) for k in range(2)], -1) for s in sub], axis=0)
        v_steps.append(scale * v)
    v_steps = np.stack(v_steps, axis=1)  # (steps, 5, 2)
    cost_terms = np.array(cost_terms)
    assert np.all(cost_terms > 0.3)  # sane: the cost terms of gaits on target are O(1)
    v_target = np.array([tgt, 0.0])
    vbar = np.tile(v_target, (len(factors), 1))
    inner = vbar.copy()
    terms = np.zeros(len(factors))
    late = t > 10.0
    for k in range(len(t)):
        vbar, inner = speed_average_step(vbar, inner, v_steps[k], core.speed_alpha)
        if late[k]:
            terms += core.cfg.w_speed * (((vbar - v_target) / abs(tgt)) ** 2).sum(axis=1)
    speed_terms = terms / late.sum()
    assert np.all(speed_terms < 0.01 * cost_terms), speed_terms / cost_terms
    # the old one-nominal-period boxcar (window = round(2 pi / omega* / dt) steps) fails at 1/2
    win = int(round(2 * np.pi / w0 / dt))
    csum = np.cumsum(v_steps, axis=0)
    box = (csum[win:] - csum[:-win]) / win
    old = core.cfg.w_speed * (((box[late[win:]] - v_target) / abs(tgt)) ** 2).sum(axis=2).mean(axis=0)
    if env_id == "swimenv/Jellyfish-v0":  # the Leech's speed ripple is 20x smaller (1.4 vs 32 mm/s)
        assert old[0] > 0.01 * cost_terms[0]
