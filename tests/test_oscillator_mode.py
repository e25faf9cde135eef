"""The policy-driven oscillator interface, action_mode="oscillator" (issue 20 item 1): the action sets
amplitudes, phase offsets and one frequency every decision, the phase is integrated continuously, and
the optimal one-harmonic gaits lie in the action space."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs.oscillator import (
    TRACK_DT,
    OscillatorSpec,
    oscillator_action,
    oscillator_action_of_gait,
    oscillator_from_action,
)

CURVE = Path(__file__).resolve().parent / "data" / "reward_v1_curve.json"
SPEC = OscillatorSpec(17, 0.9 * np.pi, 0.1, 5.0, 100.0)


def _optimum(cell: str) -> tuple[np.ndarray, float, float, float]:
    """(joint phasor, omega, mean cost, mean v_x) of the K = 1 optimum at the target (the fixture of
    tests/test_reward_v1.py: solve_nonlinear_gait under the env's rules)."""
    g = next(x for x in json.loads(CURVE.read_text())["cells"][cell]["gaits"] if x["factor"] == 1.0)
    return np.array(g["phasor_re"]) + 1j * np.array(g["phasor_im"]), g["omega"], g["mean_cost"], g["v_mean"][0]


def _steady(env, action, periods_from: float = 1.5):
    """Hold ``action`` for an episode; mean speed along the target (from the displacement) and mean cost over the whole
    gait periods after ``periods_from`` s (whole periods: the stroke's velocity ripple averages out)."""
    env.reset(seed=0)
    core = env.unwrapped.core
    omega = oscillator_from_action(np.asarray(action)[None], core.spec)[2][0]
    infos = []
    while True:
        _, _, term, trunc, info = env.step(action)
        infos.append(info)
        if term or trunc:
            break
    assert not term, "the held gait ended early"
    dt = core.dt
    k0 = int(round(periods_from / dt))
    n_per = int((len(infos) - k0) * dt / (2 * np.pi / omega))
    k1 = k0 + int(round(n_per * 2 * np.pi / omega / dt))
    v = (infos[k1 - 1]["distance"] - infos[k0 - 1]["distance"]) / ((k1 - k0) * dt)
    c = np.mean([i["cost_rate"] for i in infos[k0:k1]])
    return v, c, infos


def test_action_map_round_trip_and_bounds():
    rng = np.random.default_rng(0)
    A = rng.uniform(SPEC.amplitude_min, SPEC.amplitude, 17)
    d = rng.uniform(-10, 10, 17)
    a = oscillator_action(A, d, 37.0, SPEC)
    assert a.shape == (35,) and np.all(np.abs(a) <= 1)
    A2, d2, w2 = oscillator_from_action(a[None], SPEC)
    np.testing.assert_allclose(A2[0], A, rtol=1e-12)
    np.testing.assert_allclose(np.exp(1j * d2[0]), np.exp(1j * d), atol=1e-12)  # the same angle mod 2 pi
    assert w2[0] == pytest.approx(37.0, rel=1e-12)
    # the ends of the ranges
    A3, _, w3 = oscillator_from_action(np.array([[1.0] * 17 + [0.0] * 17 + [1.0]]), SPEC)
    assert np.allclose(A3, 0.9 * np.pi) and w3[0] == pytest.approx(100.0)
    A4, _, w4 = oscillator_from_action(-np.ones((1, 35)), SPEC)
    assert np.allclose(A4, 0.01 / (0.9 * np.pi)) and w4[0] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="amplitudes must lie"):
        oscillator_action(np.full(17, 3.0), np.zeros(17), 20.0, SPEC)
    with pytest.raises(ValueError, match="omega must lie"):
        oscillator_action(np.full(17, 0.5), np.zeros(17), 120.0, SPEC)


def test_zero_action_is_a_travelling_wave():
    """a = 0: 0.1 rad on every joint, a wave of one body length head to tail, at sqrt(5 * 100) rad/s."""
    A, d, w = oscillator_from_action(np.zeros((1, 35)), SPEC)
    np.testing.assert_allclose(A[0], 0.1)
    np.testing.assert_allclose(d[0], -2 * np.pi * np.arange(17) / 17)
    assert w[0] == pytest.approx(np.sqrt(500.0))


@pytest.mark.parametrize("env_id,lo,hi", [("swimenv/Leech-v0", 0.045, 0.065), ("swimenv/Jellyfish-v0", -0.004, 0.004)])
def test_zero_action_swims_without_ending(env_id, lo, hi):
    """a = 0 held for 4 s ends no episode; along the target the Leech swims at 56 mm/s, the Jellyfish at
    -1 mm/s (means over 2-4 s, measured; the docstring's numbers)."""
    env = gym.make(env_id, action_mode="oscillator", episode_seconds=4.0)
    env.reset(seed=0)
    d = {}
    while True:
        _, _, term, trunc, info = env.step(np.zeros(35, dtype=np.float32))
        d[round(info["time"], 3)] = info["distance"]
        if term or trunc:
            break
    assert not term
    v = (d[4.0] - d[2.0]) / 2.0
    assert lo < v < hi, v


def test_spaces_observation_and_continuous_phase():
    """The observation ends with sin psi, cos psi, A, delta, omega; psi is the integral of the commanded
    frequencies (no jump when omega changes), and the decision lasts control_dt."""
    env = gym.make("swimenv/Leech-v0", action_mode="oscillator")
    core = env.unwrapped.core
    assert env.action_space.shape == (35,)
    n = 18
    assert env.observation_space.shape == (2 * n + 4 + 2 + 2 * 17 + 1,)
    obs, info = env.reset(seed=1)
    assert obs[2 * n + 4] == 0.0 and obs[2 * n + 5] == 1.0  # psi = 0 at a reset
    assert info["omega"] == pytest.approx(np.sqrt(500.0))
    assert core.dt == 0.02 and core.n_track == int(round(0.02 / TRACK_DT))
    rng = np.random.default_rng(3)
    psi = 0.0
    for _ in range(8):
        a = rng.uniform(-0.3, 0.3, 35).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        A, d, w = oscillator_from_action(a[None].astype(float), core.spec)
        psi += w[0] * 0.02
        assert not term and np.isfinite(r)
        assert obs[2 * n + 4] == pytest.approx(np.sin(psi), abs=1e-6)
        assert obs[2 * n + 5] == pytest.approx(np.cos(psi), abs=1e-6)
        np.testing.assert_allclose(obs[2 * n + 6:2 * n + 23], A[0], rtol=1e-6)
        np.testing.assert_allclose(np.exp(1j * obs[2 * n + 23:2 * n + 40]), np.exp(1j * d[0]), atol=1e-6)
        assert obs[-1] == pytest.approx(w[0], rel=1e-6) and info["omega"] == pytest.approx(w[0])
        assert info["time"] == pytest.approx(env.unwrapped.time)
    assert env.unwrapped.time == pytest.approx(0.16)
    assert env.observation_space.contains(obs)


def test_servo_tracking_commands_the_oscillator_itself():
    """osc_tracking="servo": the servo's set point is the oscillator's phi*(t) (after the ramp)."""
    env = gym.make("swimenv/Leech-v0", action_mode="oscillator", osc_tracking="servo")
    core = env.unwrapped.core
    env.reset(seed=0)
    a = np.random.default_rng(0).uniform(-0.5, 0.5, 35)
    for _ in range(30):
        env.step(a)
    A, d, w = oscillator_from_action(a[None], core.spec)
    t = core.inner.t + 0.5 * TRACK_DT
    psi = core.psi + 0.5 * TRACK_DT * w
    sp = core.setpoint(t, psi)
    np.testing.assert_allclose(sp[0], core.inner.phi_eta_a + A[0] * np.sin(psi[0] + d[0]), atol=1e-12)


def test_bad_oscillator_arguments():
    with pytest.raises(ValueError, match="whole number of"):
        gym.make("swimenv/Leech-v0", action_mode="oscillator", control_dt=0.005)
    with pytest.raises(ValueError, match="osc_omega_min"):
        gym.make("swimenv/Leech-v0", action_mode="oscillator", osc_omega_min=50.0, osc_omega_max=20.0)
    with pytest.raises(ValueError, match="osc_amplitude_zero"):
        gym.make("swimenv/Leech-v0", action_mode="oscillator", osc_amplitude_zero=3.0)
    with pytest.raises(ValueError, match="osc_tracking"):
        gym.make("swimenv/Leech-v0", action_mode="oscillator", osc_tracking="pd")
    with pytest.raises(ValueError, match="every joint actuated"):
        gym.make("swimenv/Leech-v0", action_mode="oscillator", actuated="odd")
    env = gym.make("swimenv/Leech-v0", action_mode="oscillator")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(17))


@pytest.mark.parametrize("env_id,cell", [("swimenv/Jellyfish-v0", "Jellyfish/power/nonlinear"),
                                         ("swimenv/Leech-v0", "Leech/power/nonlinear")])
def test_the_k1_optimum_held_constant_swims_it(env_id, cell):
    """The action that encodes the K = 1 optimum (solve_nonlinear_gait under the env's rules), held for
    4 s, swims at that gait's speed and cost: measured 0.1% / 0.2% (Jellyfish) and 0.1% / 0.2% (Leech)
    off the optimiser's periodic orbit; 3% is the issue's bound. The tracking layer knows nothing of
    the optimum (the inverse dynamics of the env's model along the commanded oscillation)."""
    ph, omega, cost, v_x = _optimum(cell)
    env = gym.make(env_id, action_mode="oscillator", episode_seconds=4.0)
    a = oscillator_action_of_gait(ph, omega, env.unwrapped.core.spec)
    v, c, _ = _steady(env, a)
    assert v == pytest.approx(abs(v_x), rel=0.03)
    assert c == pytest.approx(cost, rel=0.03)


def test_the_paper_gait_on_the_bilinear_body_gives_the_solver_numbers():
    """Second method: the paper's optimum (Theorem 1, swimenv.gait.solve_gait) through the oscillator on
    eq. (3), the model it is optimal for, swims at the solver's target speed and cost (c_ref); measured
    within 1%; 3% bound (Theorem 1 holds v at v_o in L_vartheta v, the env uses the actual v)."""
    env = gym.make("swimenv/Jellyfish-v0", action_mode="oscillator", dynamics="bilinear", episode_seconds=4.0)
    core = env.unwrapped.core
    g = core.model.gait
    a = oscillator_action_of_gait(np.asarray(g.theta_phasor) @ core.inner.B_a, g.omega, core.spec)
    v, c, _ = _steady(env, a)
    assert v == pytest.approx(0.1, rel=0.03)
    assert c == pytest.approx(core.model.c_ref, rel=0.03)


def test_gymnasium_checker_and_the_vector_env_agree_with_single_envs():
    """Gymnasium's env checker passes; the native vector env of 2 bodies gives the trajectories of 2
    single envs seeded seed, seed + 1 (the same batched core)."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make("swimenv/Leech-v1", action_mode="oscillator")
    check_env(env.unwrapped, skip_render_check=True)
    envs = gym.make_vec("swimenv/Leech-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        action_mode="oscillator")
    acts = np.random.default_rng(5).uniform(-0.4, 0.4, (3, 2, 35)).astype(np.float32)
    obs_v, _ = envs.reset(seed=7)
    out_v = [envs.step(a)[:2] for a in acts]
    for i in range(2):
        single = gym.make("swimenv/Leech-v1", action_mode="oscillator")
        o, _ = single.reset(seed=7 + i)
        np.testing.assert_array_equal(o, obs_v[i])
        for k, a in enumerate(acts):
            o, r, *_ = single.step(a[i])
            np.testing.assert_allclose(o, out_v[k][0][i], rtol=1e-6, atol=1e-7)
            assert r == pytest.approx(out_v[k][1][i], rel=1e-9, abs=1e-12)


def report() -> None:
    """Print the table of docs/reward.md section 5 (``python tests/test_oscillator_mode.py --report``)."""
    print("| gait, body | speed (mm/s), env | speed, reference | cost, env | cost, reference |\n|---|---|---|---|---|")
    for env_id, cell in (("swimenv/Jellyfish-v0", "Jellyfish/power/nonlinear"), ("swimenv/Leech-v0", "Leech/power/nonlinear")):
        ph, omega, cost, v_x = _optimum(cell)
        env = gym.make(env_id, action_mode="oscillator", episode_seconds=4.0)
        v, c, _ = _steady(env, oscillator_action_of_gait(ph, omega, env.unwrapped.core.spec))
        print(f"| K = 1 optimum, {cell} | {-v * 1e3:.2f} | {v_x * 1e3:.2f} | {c * 1e3:.4f} mW ({c / cost - 1:+.2%}) | "
              f"{cost * 1e3:.4f} mW |")
    env = gym.make("swimenv/Jellyfish-v0", action_mode="oscillator", dynamics="bilinear", episode_seconds=4.0)
    core = env.unwrapped.core
    g = core.model.gait
    v, c, _ = _steady(env, oscillator_action_of_gait(np.asarray(g.theta_phasor) @ core.inner.B_a, g.omega, core.spec))
    print(f"| paper's gait (Theorem 1), Jellyfish power bilinear | {-v * 1e3:.2f} | -100 | {c * 1e3:.4f} mW "
          f"({c / core.model.c_ref - 1:+.2%}) | {core.model.c_ref * 1e3:.4f} mW (c_ref) |")


if __name__ == "__main__":
    import sys

    if "--report" in sys.argv:
        report()
