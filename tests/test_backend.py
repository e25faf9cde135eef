"""The compiled backend (swimenv.model.compiled, numba) against the numpy reference: the kernels one
by one (state derivative, RK4 step, inverse dynamics, self-contact clearance), then the envs
(single and vector, both action modes, both dynamics) on every observation, reward and info entry,
and the torque-rate definition on the RK4 grid (issue 10) in both backends."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs.core import _STATE_FIELDS, SwimmerConfig, SwimmerCore, build_model
from swimenv.expert.reference import GaitReference, feedforward_torque
from swimenv.model import compiled as cm
from swimenv.model.contact import min_clearance

J = "swimenv/Jellyfish-v0"


def _consts(dynamics):
    m = build_model(SwimmerConfig(dynamics=dynamics))
    ch = m.chain
    vec = cm.pack_chain(ch, m.posture.eta)
    if dynamics == "bilinear":
        bl = cm.pack_bilinear(m.bilinear)
    else:
        bl = (np.zeros((5, 1, 1)), np.zeros((2, 2, 1)), np.zeros((2, 2, 1, 1)), np.zeros((1, 2)), np.zeros((2, 2)))
    return m, vec, bl, np.asarray(ch.body.actuated, dtype=np.int64)


def _states(m, N, rng, amp=0.3, rate=2.0):
    n = m.chain.n
    th = m.posture.eta + amp * rng.standard_normal((N, n))
    dth = rate * rng.standard_normal((N, n))
    v = m.posture.velocity + 0.02 * rng.standard_normal((N, 2))
    return np.concatenate([th, dth, rng.standard_normal((N, 2)), v], axis=1)


# ----------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("dynamics", ["nonlinear", "bilinear"])
def test_derivative_kernel_matches_numpy(dynamics):
    m, vec, bl, act = _consts(dynamics)
    n = m.chain.n
    rng = np.random.default_rng(1)
    y = _states(m, 64, rng)
    u = 1e-5 * rng.standard_normal((64, len(act)))
    d = cm.derivative(y, u, vec, *bl, act, 0 if dynamics == "nonlinear" else 1, m.chain.mass)
    th, dth, v = y[:, :n], y[:, n:2 * n], y[:, 2 * n + 2:]
    if dynamics == "nonlinear":
        dd, dv = m.chain.accelerations(th, dth, v, u)  # the dense O(n^3) solve: an independent method
    else:
        dd, dv = m.bilinear.accelerations(th - m.posture.eta, dth, v, u)
    # relative to each block's scale: rounding of two different factorisations (dense LU vs banded
    # Woodbury Cholesky) of a matrix with condition ~1e3 agrees to ~1e-14
    assert np.abs(d[:, n:2 * n] - dd).max() <= 1e-13 * np.abs(dd).max()
    assert np.abs(d[:, 2 * n + 2:] - dv).max() <= 1e-13 * np.abs(dv).max()
    np.testing.assert_array_equal(d[:, :n], dth)
    np.testing.assert_array_equal(d[:, 2 * n:2 * n + 2], v)


@pytest.mark.parametrize("dynamics,mode", [("nonlinear", "torque"), ("nonlinear", "servo"), ("bilinear", "servo")])
def test_rk4_step_kernel_matches_numpy(dynamics, mode):
    """One control period from the same states: the kernel's RK4 substeps (servo at every stage)
    against SwimmerCore._rk4, and the stage-weighted integrals against the numpy loop."""
    kw = dict(dynamics=dynamics, action_mode=mode, cost="bending_rate")
    cores = {b: SwimmerCore(SwimmerConfig(backend=b, **kw), 32) for b in ("numpy", "numba")}
    m = cores["numpy"].model
    rng = np.random.default_rng(2)
    y0 = _states(m, 32, rng, amp=0.02, rate=0.2)
    # small torques (random joint torques of 0.5 x the limit spin the end links past max_rate in 1 ms)
    a = rng.uniform(-0.5, 0.5, (32, cores["numpy"].l)) * (0.04 if mode == "torque" else 1.0)
    alive = np.ones(32, dtype=bool)
    pu, pv = np.zeros((32, cores["numpy"].l)), np.zeros(32, dtype=bool)
    res = {b: (c._substeps_numpy if b == "numpy" else c._kernel)(y0, a, alive, pu, pv) for b, c in cores.items()}
    np.testing.assert_array_equal(res["numpy"][3], res["numba"][3])  # the same bodies diverged
    ok = ~res["numpy"][3]  # compare the bodies integrated through the whole period
    assert ok.sum() >= 16
    yr, yc = res["numpy"][0][ok], res["numba"][0][ok]
    y0, a = y0[ok], a[ok]
    # one RK4 step by hand for the torque mode (held torque): the independent reference
    c = cores["numpy"]
    if mode == "torque":
        y_hand = y0
        for _ in range(c.cfg.substeps):
            y_hand = c._rk4(y_hand, c.h, a * c.limits, None)
        np.testing.assert_allclose(yr, y_hand, rtol=0, atol=1e-15 * np.abs(y_hand).max())
    scale = np.abs(yr - y0).max(axis=0) + 1e-300  # compare the increments: y itself hides them
    assert (np.abs(yc - yr) / scale).max() < 1e-11
    for k in range(3):  # power, positive power, cost rate
        ref = res["numpy"][4][k][ok]
        assert np.abs(res["numba"][4][k][ok] - ref).max() <= 1e-11 * np.abs(ref).max()


@pytest.mark.parametrize("dynamics", ["nonlinear", "bilinear"])
def test_inverse_dynamics_kernel_matches_numpy(dynamics):
    m, vec, bl, _ = _consts(dynamics)
    ch = m.chain
    rng = np.random.default_rng(3)
    N, n = 16, ch.n
    th = m.posture.eta + 0.2 * rng.standard_normal((N, n))
    dth, ddth = rng.standard_normal((N, n)), 50 * rng.standard_normal((N, n))
    v = m.posture.velocity + 0.01 * rng.standard_normal((N, 2))
    if dynamics == "nonlinear":
        u = cm.inverse_dynamics_nonlinear(th, dth, ddth, v, vec, np.ascontiguousarray(ch.B_act_pinv))
        ref = ch.inverse_dynamics(th, dth, ddth, v)[1]
    else:
        bm = m.bilinear
        vt = th - bm.eta
        u = cm.inverse_dynamics_bilinear(vt, dth, ddth, v, bl[0], vec[7], np.ascontiguousarray(ch.B_act_pinv))
        tau = ddth @ bm.J.T + dth @ bm.D.T + vt @ bm.K.T + np.einsum("inm,bm,bi->bn", bm.Lam, vt, v)
        ref = tau @ ch.B_act_pinv.T
    assert np.abs(u - ref).max() <= 1e-13 * np.abs(ref).max()
    # and the expert's feedforward (which dispatches to the kernels) equals the numpy formula
    gait = m.gait
    ref_gait = GaitReference(m.posture.eta, np.asarray(gait.theta_phasor), gait.omega, 1.0, 1.0)
    t = np.linspace(0.0, 0.3, N)
    model = m.bilinear if dynamics == "bilinear" else ch
    th_c, dth_c, ddth_c = cm.reference_states(t, ref_gait.eta, np.ascontiguousarray(ref_gait.theta_hat.real),
                                              np.ascontiguousarray(ref_gait.theta_hat.imag), ref_gait.omega,
                                              ref_gait.period)
    for a, b in zip((th_c, dth_c, ddth_c), ref_gait.at(t)):  # the reference itself, ramp included (t < 1 period)
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()
    uf = feedforward_torque(model, ref_gait, t, v)
    uf_np = feedforward_torque(model, ref_gait, t, v, backend="numpy")
    assert np.abs(uf - uf_np).max() <= 1e-13 * np.abs(uf_np).max()


def test_clearance_kernel_matches_numpy():
    m, vec, _, _ = _consts("nonlinear")
    rng = np.random.default_rng(4)
    # U-posture shapes bent hard enough that many pairs hit the clamped branches of the closest-point solution
    th = m.posture.eta + 0.8 * rng.standard_normal((200, m.chain.n))
    d = cm.min_clearance(th, vec)
    ref = min_clearance(m.chain, th)
    assert np.abs(d - ref).max() <= 1e-14 * np.abs(ref).max() + 1e-17


@pytest.mark.parametrize("clock,reward", [(None, {}), (25.0, {"speed_penalty": "exact", "speed_warmup": 0.02,
                                                                "w_speed": 3.0})])
def test_bookkeeping_and_observation_kernels_match_numpy(clock, reward):
    """compiled.finish_step / compiled.observe (issue 19's single-env speed-up) against the numpy
    bookkeeping (SwimmerCore._finish_numpy, _reward_numpy) and observation, body by body: bodies
    stepped and not, diverged, in self-contact and not, before and after the speed warm-up, at the
    episode's last step, a NaN cost; with observation noise and a phase clock; both speed penalties."""
    m, vec, _, _ = _consts("nonlinear")
    rng = np.random.default_rng(11)
    N = 40
    y0 = _states(m, N, rng, amp=0.8)
    y = y0 + 1e-3 * rng.standard_normal(y0.shape)
    # a clearance halfway between two of these shapes' own distinct clearances (many equal one link
    # length, where 1 ulp decides): some bodies are in contact, some not, none within rounding
    d = np.unique(cm.min_clearance(np.ascontiguousarray(y[:, :m.chain.n]), vec))
    gaps = np.flatnonzero(np.diff(d) > 1e-9 * d[1:])
    k = int(gaps[np.argmin(np.abs(gaps - d.size / 2))])
    cc = float(0.5 * (d[k] + d[k + 1]))
    kw = dict(c_ref=6.6e-4, gait_omega=40.0, torque_limit=1e-4, contact_clearance=cc, phase_clock=clock,
              obs_noise=0.1, episode_seconds=0.04, **reward)
    cores = {b: SwimmerCore(SwimmerConfig(backend=b, **kw), N) for b in ("numpy", "numba")}
    assert cores["numpy"]._finish is None and cores["numba"]._finish is not None
    alive = rng.random(N) < 0.7
    div_now = alive & (rng.random(N) < 0.2)
    for c in cores.values():
        c.vbar_last = rng.standard_normal((N, 2)) * 0 + np.array([[-0.09, 0.003]])
        c.vbar_inner = np.array([[-0.1, 0.001]]).repeat(N, 0)
        c.com0 = y0[:, 2 * m.chain.n:2 * m.chain.n + 2] - 0.01
        c.contact = np.zeros(N, dtype=bool)
        c.y = y  # episodes of 40 steps of 1 ms: the last six bodies are at their last step
        c.steps = np.minimum(np.arange(N, dtype=np.int64) + 6, 40)
        c.t = c.steps * c.dt
    cost_rate = 1e-3 * rng.random(N)
    cost_rate[5] = np.nan
    ref = cores["numpy"]
    contact, v_step, vbar, dist, heading = ref._finish_numpy(y0, y, alive, div_now)
    r, term, trunc = ref._reward_numpy(vbar, cost_rate, div_now, contact)
    got = cores["numba"]._finish(y0, y, alive, div_now, cost_rate)
    np.testing.assert_array_equal(got[0], contact)
    assert contact.any() and not contact.all()  # both outcomes occur
    assert not (got[0] & (~alive | div_now)).any()  # only stepped, non-diverged bodies are checked
    np.testing.assert_array_equal(got[1], v_step)
    np.testing.assert_array_equal(got[2], vbar)
    np.testing.assert_array_equal(got[3], ref.vbar_inner)
    np.testing.assert_array_equal(got[4], dist)
    # the heading's mean: a sequential sum there, numpy's pairwise one here; both within
    # (n - 1) eps sum|x_i| / n of the exact mean, < 17 * 1.1e-16 * 3 rad = 5.7e-15 for these shapes
    np.testing.assert_allclose(got[5], heading, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(got[6], r)
    np.testing.assert_array_equal(got[7], term)
    np.testing.assert_array_equal(got[8], trunc)
    assert term.any() and trunc.any()
    assert r[5] == (-100.0 * (40 - 11 + 1) if term[5] else -100.0)  # the NaN cost at the floor
    assert len(np.unique(r[~term])) >= (~term).sum() - 1  # rewards differ body by body (the costs do)
    for c in cores.values():
        c.vbar_last = vbar
    obs = {b: c.observe([np.random.default_rng(i) for i in range(N)]) for b, c in cores.items()}
    assert obs["numba"].dtype == np.float32 and obs["numba"].shape == obs["numpy"].shape
    np.testing.assert_allclose(obs["numba"], obs["numpy"], rtol=2e-7, atol=1e-7)  # one float32 rounding
    assert np.mean(obs["numba"] == obs["numpy"]) > 0.99
    sub = np.array([3, 7, 31])
    np.testing.assert_array_equal(cores["numba"].observe(None, idx=sub), cores["numba"].observe()[sub])
    np.testing.assert_allclose(cores["numba"].observe(None, idx=sub), cores["numpy"].observe(None, idx=sub),
                               rtol=2e-7, atol=1e-7)


# ----------------------------------------------------------------------------- envs
# The body is open-loop unstable (eigenvalues up to ~+110 1/s) and random actions drive it into
# divergence and nonlinear motion, so two trajectories that start 1 ulp apart drift apart
# exponentially: after a few hundred steps they are different trajectories, and comparing them
# says nothing about the backends. We therefore copy the numpy env's full state into the numba env
# every RESYNC steps (25 ms in torque mode, 125 ms in servo mode) and compare every step in between:
# each step's quantities are then computed from states that differ by at most 25 steps of rounding
# growth, measured at ~1e-13 of their scale, well inside the 1e-10 asked. Short episodes (many
# resets, divergences and self-contacts included) cover the reset and termination paths.
RESYNC = 25
TOL = 1e-10


def _resync(src: SwimmerCore, dst: SwimmerCore) -> None:
    for k in _STATE_FIELDS:
        setattr(dst, k, np.copy(getattr(src, k)))


WORST: dict[str, float] = {}  # largest scaled difference per quantity (printed with -s)


def _close(a, b, what, axis=None):
    """|a - b| <= TOL * max(|a|, rms) elementwise, rms the quantity's RMS over the run (per column
    with ``axis=0``): relative where the value is not small, relative to its typical size where it
    crosses zero (heading, v_y)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
    fin = np.isfinite(a)
    a0, b0 = np.where(fin, a, 0.0), np.where(fin, b, 0.0)
    rms = np.sqrt(np.mean(a0 * a0, axis=axis, keepdims=axis is not None)) + 1e-300
    err = np.abs(a0 - b0) / np.maximum(np.abs(a0), rms)
    WORST[what] = max(WORST.get(what, 0.0), float(err.max()))
    assert err.max() <= TOL, f"{what}: scaled difference {err.max():.3g}"


def _compare_run(make, steps, nb, rng_actions, amp):
    """Step a numpy and a numba env side by side; return the largest scaled differences."""
    envs = {b: make(b) for b in ("numpy", "numba")}
    obs = {b: e.reset(seed=7)[0] for b, e in envs.items()}
    np.testing.assert_array_equal(obs["numpy"], obs["numba"])
    recs = {b: {"obs": [], "reward": [], "term": [], "trunc": [], "state": [], "vbar": [], "info": {}} for b in envs}
    for k in range(steps):
        if k % RESYNC == 0:
            _resync(envs["numpy"].unwrapped.core, envs["numba"].unwrapped.core)
        a = rng_actions.uniform(-amp, amp, envs["numpy"].action_space.shape).astype(np.float32)
        for b, e in envs.items():
            o, r, te, tr, info = e.step(a)
            rec = recs[b]
            rec["obs"].append(np.asarray(o, dtype=float))
            rec["state"].append(e.unwrapped.core.y.copy())
            rec["vbar"].append(e.unwrapped.core.vbar_last.copy())
            rec["reward"].append(np.asarray(r, dtype=float))
            rec["term"].append(np.asarray(te))
            rec["trunc"].append(np.asarray(tr))
            for key in ("cost_rate", "v_x", "v_y", "power", "positive_power", "distance", "heading", "diverged",
                        "self_contact", "time"):
                rec["info"].setdefault(key, []).append(np.asarray(info[key], dtype=float))
            if nb is None and (te or tr):
                e.reset()
    n_end = 0
    for key in ("term", "trunc"):
        x, y = np.array(recs["numpy"][key]), np.array(recs["numba"][key])
        np.testing.assert_array_equal(x, y)
        n_end += int(x.sum())
    # observations are float32: the float64 state behind them (and the speed average) to 1e-10, the
    # float32 values themselves to one float32 rounding step (two float64 values 1e-14 apart can
    # round to neighbouring float32 numbers)
    for key in ("state", "vbar"):
        x, y = np.array(recs["numpy"][key]), np.array(recs["numba"][key])
        _close(x.reshape(-1, x.shape[-1]), y.reshape(-1, y.shape[-1]), key, axis=0)
    xo, yo = np.array(recs["numpy"]["obs"]), np.array(recs["numba"]["obs"])
    assert np.all(np.abs(xo - yo) <= np.spacing(np.abs(xo).astype(np.float32)).astype(float))
    WORST["obs (float32 steps)"] = max(WORST.get("obs (float32 steps)", 0.0), float(np.mean(xo != yo)))
    _close(np.array(recs["numpy"]["reward"]), np.array(recs["numba"]["reward"]), "reward")
    for key, vals in recs["numpy"]["info"].items():
        _close(np.array(vals), np.array(recs["numba"]["info"][key]), key)
    return n_end


def teardown_module(module):
    print("\nlargest scaled backend differences:", {k: f"{v:.2g}" for k, v in WORST.items()})


CASES = [("nonlinear", "torque", "torque_rate"), ("bilinear", "torque", "power"),
         ("nonlinear", "servo", "power"), ("bilinear", "servo", "bending_rate")]


@pytest.mark.parametrize("dynamics,mode,cost", CASES)
def test_single_env_backends_agree(dynamics, mode, cost):
    # torque: 2,000 steps of 0.1 s episodes; servo (20 RK4 substeps a step, numpy 8 ms a step): 300
    steps = 2000 if mode == "torque" else 300
    eps = 0.1 if mode == "torque" else 0.25

    def make(b):
        return gym.make(J, backend=b, dynamics=dynamics, action_mode=mode, cost=cost, episode_seconds=eps)

    n_end = _compare_run(make, steps, None, np.random.default_rng(5), 0.05 if mode == "torque" else 0.6)
    assert n_end >= 5  # episodes ended (divergence, contact or time limit) and were reset


@pytest.mark.parametrize("dynamics,mode,cost", CASES)
def test_vector_env_backends_agree(dynamics, mode, cost):
    # 8 bodies x 250 steps = 2,000 body-steps, NEXT_STEP autoresets
    def make(b):
        return gym.make_vec(J, num_envs=8, vectorization_mode="vector_entry_point", backend=b, dynamics=dynamics,
                            action_mode=mode, cost=cost, episode_seconds=0.05 if mode == "torque" else 0.25)

    n_end = _compare_run(make, 250, 8, np.random.default_rng(6), 0.05 if mode == "torque" else 0.6)
    assert n_end >= 8


# ----------------------------------------------------------------------------- torque rate on the RK4 grid
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_torque_rate_torque_mode_is_the_held_torque_difference(backend):
    """Torque mode (S = 1, h = dt): the rate is (u_t - u_{t-1}) / dt of the held torques, 0 at the first step."""
    env = gym.make(J, backend=backend, cost="torque_rate")
    env.reset(seed=0)
    lim = env.unwrapped.torque_limits
    dt = env.unwrapped.dt
    rng = np.random.default_rng(8)
    prev = None
    for _ in range(20):
        a = rng.uniform(-0.02, 0.02, 17)
        info = env.step(a)[4]
        u = a * lim
        hand = 0.0 if prev is None else float(np.sum(((u - prev) / dt) ** 2))
        assert info["cost_rate"] == pytest.approx(hand, rel=1e-12, abs=1e-300)
        prev = u


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_torque_rate_servo_mode_sees_the_torque_inside_the_period(backend):
    """Servo mode: the period's rate cost is the mean over its 20 substeps of |du_s|^2 with du_s the
    change of the substep's stage-weighted mean torque over h, evaluated here directly from the
    torque sequence recorded by integrating the period by hand with SwimmerCore._rk4."""
    env = gym.make(J, backend=backend, cost="torque_rate", action_mode="servo")
    env.reset(seed=0)
    core = env.unwrapped.core
    rng = np.random.default_rng(9)
    ref_core = SwimmerCore(SwimmerConfig(backend="numpy", cost="torque_rate", action_mode="servo"), 1)
    S, h = core.cfg.substeps, core.h
    prev_ubar, prev_mean, valid = None, None, False
    seen_inside = 0.0
    for _ in range(6):
        a = rng.uniform(-0.5, 0.5, (1, 17))
        y = core.y.copy()
        sp = core.phi_eta_a + a * core.servo_range
        ubars = []
        for _s in range(S):
            y, (ub,) = ref_core._rk4(y, h, None, sp, lambda yy, uu: (uu,))
            ubars.append(ub[0])
        info = env.step(a[0])[4]
        seq = ([prev_ubar] if valid else []) + ubars
        du = np.diff(np.array(seq), axis=0) / h
        hand = float(np.sum(du * du)) / S
        assert info["cost_rate"] == pytest.approx(hand, rel=1e-9)
        np.testing.assert_allclose(core.prev_u[0], ubars[-1], rtol=0, atol=1e-12 * np.abs(ubars[-1]).max())  # prev_u: the last substep's
        # the old definition (period means over dt) misses the motion inside the period
        if valid:
            old = float(np.sum(((np.mean(ubars, axis=0) - prev_mean) / core.dt) ** 2))
            seen_inside = max(seen_inside, hand / old)
        prev_ubar, prev_mean, valid = ubars[-1], np.mean(ubars, axis=0), True
    assert seen_inside > 2.0


# ----------------------------------------------------------------------------- the kwarg
def test_backend_kwarg():
    assert SwimmerConfig().backend == "numba"  # numba is a core dependency
    assert SwimmerConfig(backend="numpy").backend == "numpy"
    with pytest.raises(ValueError, match="backend must be one of"):
        SwimmerConfig(backend="jax")
    assert SwimmerConfig(backend="numpy").model_key() == SwimmerConfig(backend="numba").model_key()
    assert gym.make(J, backend="numpy").unwrapped.core._kernel is None
    assert gym.make(J).unwrapped.core._kernel is not None
