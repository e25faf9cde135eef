"""The paper's amplitude bound as an env rule (issue 17 item 4): ``amplitude_bound`` / ``amplitude_window``.

The env checks A_t = 2 (mean |vartheta|^2 - |mean vartheta|^2) over the last ``amplitude_window`` seconds of
its control-step samples of vartheta = theta - eta (swimenv.envs.core) against the bound; the -v1 bilinear
env carries the paper's ||theta_hat||^2 <= 10 by default. Here: the helper against the analytic value, the
env's window on a prescribed harmonic shape (its dynamics replaced by the shape itself, so only the rule is
tested), the episode's end, the validation, the defaults, and the optimal expert on the bilinear body.
"""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401  (registers the ids)
from swimenv.envs.config import SwimmerArgumentTypeError, SwimmerConfig
from swimenv.envs.registration import ENV_IDS
from swimenv.model.contact import shape_amplitude

DT = 1e-3  # the torque mode's control period
W = 1000  # samples in the default 1 s window


def dirichlet(x: float, samples: int = W, dt: float = DT) -> float:
    """|mean_j e^{i x j dt}| over ``samples`` samples: the boxcar window's kernel."""
    return abs(math.sin(samples * x * dt / 2) / (samples * math.sin(x * dt / 2)))


def ripple_bound(omega: float, samples: int = W, dt: float = DT) -> float:
    """The largest relative deviation of the window's A from ||theta_hat||^2 for a harmonic of frequency
    omega (swimenv.model.contact.shape_amplitude): |D(2 omega)| + 2 |D(omega)|^2."""
    return dirichlet(2 * omega, samples, dt) + 2 * dirichlet(omega, samples, dt) ** 2


def _phasor(seed=0, n=18):
    rng = np.random.default_rng(seed)
    return rng.standard_normal(n) + 1j * rng.standard_normal(n)


# ------------------------------------------------------------------------------------------ the helper
def test_helper_equals_the_phasor_norm_over_whole_periods():
    """Evenly sampled whole periods: A = ||theta_hat||^2 exactly (the window means of e^{i w t} and e^{2 i w t}
    vanish), whatever the window's start; measured to ~1e-15 relative."""
    th = _phasor()
    norm2 = float(np.vdot(th, th).real)
    w = 2 * np.pi * 6.0  # six periods in the 1 s window
    for t0 in (0.0, 0.0123, 0.4):
        t = t0 + DT * np.arange(1, W + 1)
        x = np.real(th[None, :] * np.exp(1j * w * t)[:, None])
        assert shape_amplitude(x) == pytest.approx(norm2, rel=1e-12)
        # an offset (a turned body, vartheta's mean) does not count
        assert shape_amplitude(x + 0.7) == pytest.approx(norm2, rel=1e-12)


def test_helper_off_whole_periods_stays_within_the_derived_bound():
    """A window that is not a whole number of periods: |A - ||theta_hat||^2| <= ||theta_hat||^2 (|D(2 w)| +
    2 |D(w)|^2) (the derivation is in shape_amplitude's docstring). At the paper's power frequency (39.67
    rad/s, 6.31 periods a second) the bound is 2.7 %; a standing wave (real theta_hat, where
    |theta_hat^T theta_hat| = ||theta_hat||^2) comes within a factor 2 of it as the window slides."""
    w = 39.6666
    b = ripple_bound(w)
    assert 0.02 < b < 1 / w + 8 / w ** 2  # the continuous estimate 1/(w L) + 8/(w L)^2, L = 1 s
    for th in (_phasor(1), _phasor(2).real.astype(complex)):
        norm2 = float(np.vdot(th, th).real)
        dev = []
        for t0 in np.linspace(0.0, 2 * np.pi / w, 23):
            t = t0 + DT * np.arange(1, W + 1)
            dev.append(shape_amplitude(np.real(th[None, :] * np.exp(1j * w * t)[:, None])) / norm2 - 1)
        dev = np.abs(dev)
        assert dev.max() <= b * (1 + 1e-9)
    assert dev.max() > 0.5 * b  # the standing wave: the bound is nearly attained


# ------------------------------------------------------------------------ the env on a prescribed shape
def _prescribe(env, theta_hat: np.ndarray, omega: float):
    """Replace the core's substep loop by the shape theta(t) = eta + Re[theta_hat_b e^{i w t}] itself
    (theta_hat (N, n)): the rule's bookkeeping (both backends) runs on a known harmonic."""
    core = env.unwrapped.core
    n = core.n
    th = np.atleast_2d(theta_hat)

    def fake(y0, action, alive, prev_u, prev_valid):
        t = (core.steps + 1) * core.dt  # the end of this control period
        e = np.exp(1j * omega * t)[:, None]
        y = y0.copy()
        y[:, :n] = core.eta + np.real(th * e)
        y[:, n:2 * n] = np.real(1j * omega * th * e)
        y[:, 2 * n:2 * n + 2] = y0[:, 2 * n:2 * n + 2] + core.dt * y0[:, 2 * n + 2:]
        z = np.zeros(core.num_envs)
        keep = ~alive
        y[keep] = y0[keep]
        return y, prev_u, prev_valid | alive, np.zeros(core.num_envs, dtype=bool), (z, z.copy(), z.copy())

    core._kernel = fake
    return core


def _paper_phasor(env) -> np.ndarray:
    th = np.asarray(env.unwrapped.core.model.gait.theta_phasor, dtype=complex)
    return th / math.sqrt(float(np.vdot(th, th).real))  # ||.||^2 = 1 exactly


def _run(env, seed=0):
    env.reset(seed=seed)
    rows = []
    while True:
        _, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        rows.append((info["time"], info["amplitude"], info["amplitude_exceeded"], r, term, trunc))
        if term or trunc:
            return rows, info


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_env_window_equals_the_phasor_norm(backend):
    """The paper's gait shape (||theta_hat||^2 = 10) at w = 12 pi rad/s, six periods in the 1 s window: the
    env's running A equals 10 to 1e-10 relative at every full window (exact for whole periods; the running
    sums add ~W rounding errors of 1e-16, and they are summed afresh at each turn of the ring), NaN before
    it is full; and equals the helper on the env's own samples to 1e-12."""
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", amplitude_bound=10.5, episode_seconds=2.5,
                   backend=backend)
    core = _prescribe(env, math.sqrt(10.0) * _paper_phasor(env), 12 * np.pi)
    env.reset(seed=0)
    samples, amps, times = [], [], []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        samples.append(core.y[0, :core.n] - core.eta)
        amps.append(info["amplitude"])
        times.append(info["time"])
        assert not term
        if trunc:
            break
    amps, times = np.array(amps), np.array(times)
    full = times >= 1.0 - 1e-9
    assert np.isnan(amps[~full]).all() and np.isfinite(amps[full]).all()
    assert np.abs(amps[full] / 10.0 - 1).max() < 1e-10
    k = len(samples)
    assert amps[-1] == pytest.approx(shape_amplitude(np.array(samples[k - W:])), rel=1e-12)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_above_the_bound_ends_the_episode_below_it_does_not(backend):
    """The v1 bilinear env (bound 10): the shape at ||theta_hat||^2 = 10.1 ends its episode at the first full
    window (t = 1 s) with ``amplitude_exceeded`` (not a divergence or a self-contact) and the termination
    penalty -r_max x the steps left (this one included); at 9.9 it runs its 6 s."""
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", backend=backend)
    assert env.unwrapped.core.amplitude_bound == 10.0
    _prescribe(env, math.sqrt(10.1) * _paper_phasor(env), 12 * np.pi)
    rows, info = _run(env)
    t, a, exc, r, term, trunc = rows[-1]
    assert term and not trunc and exc and t == pytest.approx(1.0)
    assert not info["diverged"] and not info["self_contact"]
    assert a == pytest.approx(10.1, rel=1e-10)
    assert r == pytest.approx(-100.0 * (6000 - 1000 + 1))
    assert not any(x[2] for x in rows[:-1])
    with pytest.raises(RuntimeError):  # an ended episode is not stepped on
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))

    _prescribe(env, math.sqrt(9.9) * _paper_phasor(env), 12 * np.pi)
    rows, info = _run(env)
    assert rows[-1][5] and not rows[-1][4] and rows[-1][0] == pytest.approx(6.0)
    a = np.array([x[1] for x in rows])
    assert np.nanmax(np.abs(a / 9.9 - 1)) < 1e-10 and not info["amplitude_exceeded"]


def test_env_off_whole_periods_within_the_derived_bound():
    """The paper's power frequency (39.67 rad/s: the 1 s window holds 6.31 periods): the env's A at every full
    window stays within ||theta_hat||^2 (1 +- the bound), here 10 (1 +- 2.7 %); the paper's mirror-symmetric
    stroke keeps well inside it (|theta_hat^T theta_hat| = 0.11 ||theta_hat||^2): measured -0.44 % ... +0.05 %,
    so a gait exactly on the bound crosses it (see the expert tests below)."""
    w = 39.66660548400561
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", amplitude_bound=12.0, episode_seconds=3.0)
    _prescribe(env, math.sqrt(10.0) * _paper_phasor(env), w)
    rows, _ = _run(env)
    dev = np.array([x[1] for x in rows if x[0] >= 1.0 - 1e-9]) / 10.0 - 1
    assert np.abs(dev).max() <= ripple_bound(w)
    assert -0.006 < dev.min() < -0.003 and 0.0 < dev.max() < 0.001


def test_vector_env_and_autoreset():
    """The native vector env shares the core: body 0 at 9.9, body 1 at 10.1; only body 1 ends at t = 1 s,
    and (SAME_STEP) its final info carries the reason while the reset info's window is empty again. Then the
    bodies are out of step (the core's general path): body 0 keeps 9.9, body 1 ends again after its own 1 s."""
    envs = gym.make_vec("swimenv/Jellyfish-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        dynamics="bilinear", autoreset_mode="SameStep", episode_seconds=3.0)
    ph = _paper_phasor(envs)
    _prescribe(envs, np.stack([math.sqrt(9.9) * ph, math.sqrt(10.1) * ph]), 12 * np.pi)
    _, info = envs.reset(seed=0)
    assert np.isnan(info["amplitude"]).all() and not info["amplitude_exceeded"].any()
    for k in range(1, 1001):
        _, r, term, trunc, info = envs.step(np.zeros(envs.action_space.shape, dtype=np.float32))
        if k < 1000:
            assert not term.any()
    assert list(term) == [False, True]
    fi = info["final_info"]
    assert fi["amplitude_exceeded"][1] and not fi["amplitude_exceeded"][0]
    assert fi["amplitude"] == pytest.approx([9.9, 10.1], rel=1e-10)
    assert info["amplitude"][0] == pytest.approx(9.9, rel=1e-10) and np.isnan(info["amplitude"][1])
    assert not info["amplitude_exceeded"][1]  # reset: an empty window
    # the reset body's window refills from its own samples
    core = envs.unwrapped.core
    assert core.steps[1] == 0 and not core.amp_ring[1].any()
    for k in range(1001, 2001):
        _, r, term, trunc, info = envs.step(np.zeros(envs.action_space.shape, dtype=np.float32))
        assert not term[0] and info["amplitude"][0] == pytest.approx(9.9, rel=1e-10)
        assert term[1] == (k == 2000)
        if k < 2000:
            assert np.isnan(info["amplitude"][1])  # its window refills
    assert info["final_info"]["amplitude"][1] == pytest.approx(10.1, rel=1e-10)


def test_core_pickles_with_its_window():
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", backend="numpy")
    core = _prescribe(env, math.sqrt(9.0) * _paper_phasor(env), 12 * np.pi)
    env.reset(seed=0)
    for _ in range(1200):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    c2 = pickle.loads(pickle.dumps(core))
    assert c2.amplitude == pytest.approx(core.amplitude) and np.array_equal(c2.amp_ring, core.amp_ring)
    assert c2.amplitude_steps == W and c2.amplitude_bound == 10.0


def test_gait_and_oscillator_modes_report_the_rule():
    """The wrapped cores (one decision a stroke, the oscillator) pass the rule's keys on and stop a body it ended."""
    for mode in ("gait", "oscillator"):
        env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", action_mode=mode)
        _, info = env.reset(seed=0)
        assert math.isnan(info["amplitude"]) and info["amplitude_exceeded"] is False
        _, _, term, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        assert "amplitude" in info and not term and not info["amplitude_exceeded"]
        inner = env.unwrapped.core.inner
        assert inner.amplitude_bound == 10.0
        assert inner.amplitude_steps == round(1.0 / inner.dt)


# ------------------------------------------------------------------------------- validation and defaults
@pytest.mark.parametrize("value", [-1.0, 0.0, 1e3 + 1, math.inf, math.nan, "Paper", "none", ""])
def test_bad_amplitude_bound_values(value):
    with pytest.raises(ValueError, match=r"amplitude_bound must be None, 'paper'.*\(0, 1000\] rad\^2"):
        SwimmerConfig(amplitude_bound=value)


@pytest.mark.parametrize("value", [True, np.True_, b"10", 1j, np.array([1.0, 2.0]), [10.0], object()])
def test_bad_amplitude_bound_types(value):
    with pytest.raises(SwimmerArgumentTypeError, match="amplitude_bound"):
        SwimmerConfig(amplitude_bound=value)


def test_good_amplitude_bounds():
    assert SwimmerConfig(amplitude_bound=np.float32(2.5)).amplitude_bound == 2.5
    assert SwimmerConfig(amplitude_bound=1000).rules.amplitude_bound == 1000.0
    assert SwimmerConfig(amplitude_bound=np.array(4.0)).amplitude_bound == 4.0


@pytest.mark.parametrize("kw", [
    {"amplitude_window": 0.0}, {"amplitude_window": -1.0}, {"amplitude_window": math.nan},
    {"amplitude_window": math.inf}, {"amplitude_window": 2e4},
    # with the rule on: within [control_dt, episode_seconds], at most 1e5 samples
    {"amplitude_bound": 10.0, "amplitude_window": 2.5},  # episode 2 s
    {"amplitude_bound": 10.0, "amplitude_window": 1e-4},  # below the 1 ms control period
    {"amplitude_bound": 10.0, "amplitude_window": 1.5, "control_dt": 1e-5, "substeps": 1},  # 1.5e5 samples
])
def test_bad_amplitude_window_values(kw):
    with pytest.raises(ValueError, match=r"amplitude_window must be a time in \[control_dt, episode_seconds\]"):
        SwimmerConfig(**kw)


@pytest.mark.parametrize("value", [None, "1", True, 1j, np.array([1.0])])
def test_bad_amplitude_window_types(value):
    with pytest.raises(SwimmerArgumentTypeError, match="amplitude_window"):
        SwimmerConfig(amplitude_window=value)


def test_amplitude_window_rounds_to_control_periods():
    c = SwimmerConfig(amplitude_bound=10.0, amplitude_window=0.2504)
    assert c.amplitude_steps == 250 and c.amplitude_window == 0.2504
    assert SwimmerConfig(amplitude_window=5.0).amplitude_window == 5.0  # no rule: no range beyond (0, 1e4] s


def test_defaults_v0_none_v1_bilinear_ten_v1_nonlinear_none():
    for body in ("Jellyfish", "Leech"):
        for dyn in ("nonlinear", "bilinear"):
            v0 = SwimmerConfig(**ENV_IDS[f"swimenv/{body}-v0"], dynamics=dyn)
            v1 = SwimmerConfig(**ENV_IDS[f"swimenv/{body}-v1"], dynamics=dyn)
            assert v0.amplitude_bound is None and v0.rules.amplitude_bound is None
            assert v1.amplitude_bound == (10.0 if dyn == "bilinear" else None)
            assert v1.rules.amplitude_bound == v1.amplitude_bound
            assert v0.amplitude_window == v1.amplitude_window == 1.0
    assert SwimmerConfig().amplitude_bound is None
    assert SwimmerConfig(amplitude_bound="paper").amplitude_bound is None  # nonlinear
    assert SwimmerConfig(amplitude_bound="paper", dynamics="bilinear").amplitude_bound == 10.0
    # the made envs: the rule's info keys only where it is on
    env = gym.make("swimenv/Jellyfish-v0", dynamics="bilinear")
    _, info = env.reset(seed=0)
    assert "amplitude" not in info and env.unwrapped.core.amplitude_bound is None
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert "amplitude" not in info and "amplitude_exceeded" not in info
    env = gym.make("swimenv/Jellyfish-v1")
    assert env.unwrapped.config.amplitude_bound is None and env.unwrapped.config.rules.amplitude_bound is None
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear")
    assert env.unwrapped.config.rules.amplitude_bound == 10.0
    assert env.unwrapped.core.amplitude_steps == W


# ------------------------------------------------------------------------- the experts on the bilinear body
def _swim(env, ex, seed=0):
    obs, _ = env.reset(seed=seed)
    ts, vx, cr, amp = [], [], [], []
    while True:
        obs, _r, term, trunc, info = env.step(ex.predict(obs)[0])
        ts.append(info["time"])
        vx.append(info["v_x"])
        cr.append(info["cost_rate"])
        amp.append(info["amplitude"])
        if term or trunc:
            return info, term, *map(np.asarray, (ts, vx, cr, amp))


def test_paper_expert_on_the_bound_is_ended_by_the_window_ripple_a_margin_keeps_it():
    """The tracking expert with the paper's gait (||theta_hat||^2 = 10: on the bound) on the v1 bilinear env:
    its windowed A ripples above 10 (measured +9e-5 at t = 1.147 s), so the rule ends its episode (the gait
    needs a margin); the same gait at 0.99 x the bound swims the 6 s."""
    from swimenv.expert import ExpertPolicy

    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", cost="power")
    info, term, ts, _, _, amp = _swim(env, ExpertPolicy.from_env(env))
    assert term and info["amplitude_exceeded"] and not info["diverged"] and not info["self_contact"]
    assert 1.0 <= ts[-1] < 1.5
    assert 10.0 < amp[-1] < 10.0 * (1 + ripple_bound(39.67))
    info, term, ts, _, _, amp = _swim(env, ExpertPolicy.from_env(env, scale=math.sqrt(0.99)))
    assert not term and ts[-1] == pytest.approx(6.0) and np.nanmax(amp) < 10.0


def test_bilinear_yardstick_under_the_bound():
    """optimal_gait_of on the v1 bilinear env takes the bound from the env's rules. Theorem 1's model (eq. (3)
    with v held at its mean, ``steady_velocity=True``) gives Theorem 1's optimum (0.98742 mW at 39.67 rad/s)
    to 1e-5; the env's own eq. (3) (the measured v in L v) gives a different, cheaper optimum on the bound:
    0.97628 mW at 36.79 rad/s, 1.13 % below Theorem 1's."""
    from swimenv.expert.policy import optimal_gait_of
    from swimenv.gait.solver import solve_gait

    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", cost="power")
    core = env.unwrapped.core
    thm = solve_gait(core.model.bilinear, "power", amplitude_bound=10.0)
    g1 = optimal_gait_of(core, steady_velocity=True)
    assert g1.amplitude_bound == 10.0
    assert g1.mean_cost == pytest.approx(thm.mean_cost, rel=1e-5) and g1.omega == pytest.approx(thm.omega, rel=1e-4)
    g = optimal_gait_of(core)
    assert g.amplitude_bound == 10.0 and g.amplitude == pytest.approx(10.0, rel=1e-6)
    assert g.mean_cost / thm.mean_cost - 1 == pytest.approx(-0.0113, abs=5e-4)
    assert g.v_mean[0] == pytest.approx(-0.1, rel=1e-3)
    # the margin tightens the bound: x (1 - amplitude_margin), by default x (1 - margin)
    assert optimal_gait_of(core, margin=0.05).amplitude_bound == pytest.approx(9.5)
    assert optimal_gait_of(core, amplitude_margin=0.01).amplitude_bound == pytest.approx(9.9)
    with pytest.raises(ValueError, match="amplitude_margin"):
        optimal_gait_of(core, amplitude_margin=1.0)


# cost: (the tracked gait's mean cost, its frequency) measured with the expert's 1 % amplitude margin
@pytest.mark.parametrize("cost", ["power", "bending_rate", "torque_rate"])
def test_optimal_expert_swims_the_v1_bilinear_episode(cost):
    """ExpertPolicy(gait="optimal") on swimenv/Jellyfish-v1, dynamics="bilinear": the bound 10 from the env's
    rules, 0.99 x it for the tracked gait (OPTIMAL_AMPLITUDE_MARGIN); it swims the whole 6 s episode, the
    rule never ending it (windowed A at most 9.92), within 2 % of the target speed and 1 % of the gait's cost
    (whole periods after the 2 s warm-up). Measured: power 0.98648 mW at -100.04 mm/s (Theorem 1: 0.98742);
    bending rate 384.1 rad^2/s^2 at -100.39 (Theorem 1: 506.0); torque rate 7.104e-6 at -99.93 (Theorem 1:
    6.878e-6; the SLSQP solve of this gait stops at KKT 4e-2)."""
    from swimenv.expert import ExpertPolicy
    from swimenv.expert.policy import OPTIMAL_AMPLITUDE_MARGIN

    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", cost=cost)
    ex = ExpertPolicy.from_env(env, gait="optimal")
    g = ex.optimal
    assert g.amplitude_bound == pytest.approx(10.0 * (1 - OPTIMAL_AMPLITUDE_MARGIN))
    info, term, ts, vx, cr, amp = _swim(env, ex)
    assert not term and ts[-1] == pytest.approx(6.0) and not info["amplitude_exceeded"]
    assert np.nanmax(amp) < 10.0 * (1 - 0.5 * OPTIMAL_AMPLITUDE_MARGIN)
    k = int((ts[-1] - 2.0) // g.period)
    sel = ts > ts[-1] - k * g.period + 1e-9
    v, c = float(vx[sel].mean()), float(cr[sel].mean())
    assert v == pytest.approx(-0.1, rel=0.02)
    assert c == pytest.approx(g.mean_cost, rel=0.01)
    print(f"{cost}: v {v * 1e3:.3f} mm/s, cost {c:.6g} (gait {g.mean_cost:.6g}, omega {g.omega:.3f}), A max {np.nanmax(amp):.4f}")


def test_evaluation_counts_amplitude_terminations():
    """swimenv.rl.evaluate counts an episode ended by the amplitude rule as terminated (not a success): the
    paper's gait (||theta_hat||^2 = 10) against a bound of 1 rad^2 ends every episode once the 1 s window
    is full."""
    from swimenv.rl.evaluate import evaluate_policy_spec

    ev = evaluate_policy_spec("expert", "swimenv/Jellyfish-v1", episodes=1, seed=1000,
                              env_overrides={"dynamics": "bilinear", "amplitude_bound": 1.0, "episode_seconds": 2.0})
    assert ev["amplitude_exceeded_rate"] == 1.0 and ev["terminated_rate"] == 1.0
    assert ev["self_contact_rate"] == 0.0 and ev["diverged_rate"] == 0.0 and ev["success_rate"] == 0.0
