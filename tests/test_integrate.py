"""Integration: packing, RK4 (order, agreement with solve_ivp, energy), divergence detection,
input validation and the enforced-gait simulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from swimenv.model import (
    DEFAULT_DT,
    BodyParams,
    Chain,
    enforced_gait,
    pack_state,
    rk4_step,
    simulate,
    simulate_reference,
    state_derivative,
    u_posture,
    unpack_state,
)

N = 18


@pytest.fixture(scope="module")
def upost():
    return u_posture()


@pytest.fixture(scope="module")
def uchain(upost):
    return Chain(upost.body)


def wave_torque(n_act, amp=1e-6, omega=40.0):
    phase = 2 * np.pi * np.arange(n_act) / n_act

    def torque(t, y):
        return np.broadcast_to(amp * np.sin(omega * t - phase), (y.shape[0], n_act))

    return torque


def test_pack_unpack_roundtrip():
    rng = np.random.default_rng(0)
    th, dth, com, v = rng.standard_normal((3, 5)), rng.standard_normal((3, 5)), rng.standard_normal((3, 2)), \
        rng.standard_normal((3, 2))
    y = pack_state(th, dth, v, com)
    assert y.shape == (3, 14)
    for a, b in zip(unpack_state(y, 5), (th, dth, com, v)):
        np.testing.assert_array_equal(a, b)
    # broadcasting of a single state's pieces; com defaults to 0
    y1 = pack_state(np.ones(5), 0.0, [1.0, 2.0])
    np.testing.assert_array_equal(y1, [[1] * 5 + [0] * 5 + [0, 0, 1, 2]])


def test_state_derivative_layout(uchain, upost):
    rng = np.random.default_rng(1)
    y = pack_state(upost.eta + 0.1 * rng.standard_normal((2, N)), rng.standard_normal((2, N)),
                   0.1 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)))
    u = 1e-5 * rng.standard_normal((2, N - 1))
    d = state_derivative(uchain, y, u)
    th, dth, com, v = unpack_state(y, N)
    ddth, dv = uchain.accelerations(th, dth, v, u)
    np.testing.assert_array_equal(d, np.concatenate([dth, ddth, v, dv], axis=1))


def test_energy_never_increases_without_input_or_springs(upost):
    """u = 0, no springs: E decreases at every RK4 step. The exact decrease per 0.25 ms step is
    >= 0.26 % of E on these states (fluid dissipation), orders of magnitude above RK4's O(dt^5)
    energy error (~1e-9 relative), so a strict inequality is a fair test."""
    chain = Chain(BodyParams())
    rng = np.random.default_rng(2)
    y0 = pack_state(upost.eta + 0.3 * rng.standard_normal((4, N)), 3 * rng.standard_normal((4, N)),
                    0.1 * rng.standard_normal((4, 2)))
    tr = simulate(chain, y0, 0.3, DEFAULT_DT)
    th, dth, _, v = unpack_state(tr.y.reshape(-1, 2 * N + 4), N)
    E = chain.energy(th, dth, v).reshape(len(tr.t), 4)
    assert np.all(np.diff(E, axis=0) < 0)
    assert np.all(E[-1] < 0.01 * E[0])  # and it really dissipates


def _reference_final(chain, y0, T, torque):
    return simulate_reference(chain, y0, T, torque, rtol=1e-13, atol=1e-15, t_eval=[T]).y[:, -1]


def test_rk4_converges_at_fourth_order(uchain, upost):
    """Error at t = 0.03 s against a tight DOP853 reference for dt = 1e-3, 5e-4, 2.5e-4.

    With |lambda| dt <= 0.15 (fastest linear modes ~150 1/s) RK4 is in its asymptotic regime
    (the benchmark shows ratios 16.5-17 at these steps); accept ratios 12-21 (order 3.6-4.4):
    a second- or third-order bug gives 4 or 8, far outside.
    """
    rng = np.random.default_rng(3)
    y0 = pack_state(upost.eta + 0.05 * rng.standard_normal(N), 2.0 * rng.standard_normal(N), upost.velocity)
    torque = wave_torque(N - 1, amp=2e-6)
    T = 0.03
    ref = _reference_final(uchain, y0, T, torque)
    errs = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        y = simulate(uchain, y0, T, dt, torque, save_every=10**6).y[-1, 0]
        errs.append(np.max(np.abs(y[: 2 * N] - ref[: 2 * N])))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    print("RK4 error ratios", ratios)
    assert all(12 < r < 21 for r in ratios), (errs, ratios)
    assert errs[-1] > 1e-13  # still far above the reference's own error, so the ratio is meaningful


def test_fixed_step_and_solve_ivp_agree(uchain, upost):
    """At DEFAULT_DT the RK4 path matches DOP853 (rtol 1e-10) after 0.05 s to < 1e-8 relative to
    each block's magnitude (theta, theta_dot, com, v). The convergence benchmark measures ~5e-11
    relative for this step; the unstable U posture amplifies local errors (modes up to +110 1/s)."""
    rng = np.random.default_rng(4)
    y0 = pack_state(upost.eta, 0.05 * rng.standard_normal(N), upost.velocity)
    # 1e-6 N m: 1e-5 N m on the light end links already spins them at ~500 rad/s within 0.05 s
    torque = wave_torque(N - 1, amp=1e-6)
    T = 0.05
    res = simulate_reference(uchain, y0, T, torque, t_eval=[0.025, T])  # default DOP853, rtol 1e-10
    tr = simulate(uchain, y0, T, DEFAULT_DT, torque)
    assert res.success
    blocks = [slice(0, N), slice(N, 2 * N), slice(2 * N, 2 * N + 2), slice(2 * N + 2, 2 * N + 4)]
    for t, yr in zip(res.t, res.y.T):
        k = int(np.argmin(np.abs(tr.t - t)))
        assert abs(tr.t[k] - t) < 1e-12
        for b in blocks:
            err = np.max(np.abs(tr.y[k, 0, b] - yr[b]))
            assert err < 1e-8 * np.max(np.abs(yr[b])), (b, err)
    # a constant array torque equals the same torque as a callable
    u = 1e-5 * rng.standard_normal((1, N - 1))
    a = rk4_step(uchain, y0, 1e-3, u)
    b = rk4_step(uchain, y0, 1e-3, lambda t, y: u)
    np.testing.assert_array_equal(a, b)


def test_simulate_sampling(uchain, upost):
    y0 = pack_state(upost.eta, np.zeros(N), upost.velocity)
    tr = simulate(uchain, y0, 0.01, 1e-3, save_every=3)
    np.testing.assert_allclose(tr.t, [0, 3e-3, 6e-3, 9e-3, 10e-3], atol=1e-15)
    assert tr.y.shape == (5, 1, 2 * N + 4)
    full = simulate(uchain, y0, 0.01, 1e-3)
    np.testing.assert_array_equal(tr.y[-1], full.y[-1])
    np.testing.assert_array_equal(tr.y[1], full.y[3])
    assert not tr.diverged.any() and np.all(np.isnan(tr.diverged_at))
    # the centre of mass integrates v
    v = full.y[:, 0, 2 * N + 2 :]
    com = full.y[:, 0, 2 * N : 2 * N + 2]
    from scipy.integrate import simpson

    np.testing.assert_allclose(com[-1], simpson(v, x=full.t, axis=0), rtol=1e-6, atol=1e-6 * np.abs(com).max())


def test_mean_velocity(uchain):
    t = np.linspace(0, 1, 11)
    y = np.zeros((11, 2, 2 * N + 4))
    y[:, 0, 2 * N + 2] = -0.1
    y[:, 1, 2 * N + 3] = t  # linear ramp: mean over [0.5, 1] is 0.75
    from swimenv.model import Trajectory

    tr = Trajectory(t, y, np.zeros(2, bool), np.full(2, np.nan))
    mv = tr.mean_velocity(N, 0.5)
    np.testing.assert_allclose(mv, [[-0.1, 0.0], [0.0, 0.75]], atol=1e-15)
    with pytest.raises(ValueError, match="t_from"):
        tr.mean_velocity(N, 0.99)


@pytest.mark.parametrize("kw,field", [
    (dict(dt=0.0), "dt"), (dict(dt=-1e-3), "dt"), (dict(dt=np.nan), "dt"), (dict(dt=np.inf), "dt"),
    (dict(t_final=0.0), "t_final"), (dict(t_final=-1.0), "t_final"), (dict(t_final=np.nan), "t_final"),
    (dict(save_every=0), "save_every"),
])
def test_simulate_rejects_bad_arguments(uchain, upost, kw, field):
    y0 = pack_state(upost.eta, np.zeros(N), upost.velocity)
    args = dict(t_final=0.01, dt=1e-3) | kw
    with pytest.raises(ValueError, match=field):
        simulate(uchain, y0, args.pop("t_final"), **args)


def test_simulate_rejects_bad_states(uchain, upost):
    y0 = pack_state(upost.eta, np.zeros(N), upost.velocity)
    with pytest.raises(ValueError, match="y0"):
        simulate(uchain, y0[:, :-1], 0.01)
    bad = y0.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="y0"):
        simulate(uchain, bad, 0.01)
    with pytest.raises(ValueError, match="y0"):
        simulate_reference(uchain, y0[0, :-2], 0.01)


def test_divergence_is_flagged_and_contained(uchain, upost):
    """A huge torque (1 N m, ~1e5 times the gait's) spins the links past max_rate: the body is flagged,
    frozen at its last finite state, and never writes NaN; a healthy body in the same batch is untouched."""
    y0 = pack_state(np.tile(upost.eta, (2, 1)), np.zeros((2, N)), upost.velocity)
    u = np.zeros((2, N - 1))
    u[0] = 1.0
    tr = simulate(uchain, y0, 0.02, DEFAULT_DT, u)
    assert tr.diverged.tolist() == [True, False]
    assert 0 < tr.diverged_at[0] <= 0.02 and np.isnan(tr.diverged_at[1])
    assert np.all(np.isfinite(tr.y))
    k = int(np.searchsorted(tr.t, tr.diverged_at[0]))
    assert np.all(tr.y[k:, 0] == tr.y[k - 1, 0])  # frozen from the divergence on
    assert np.max(np.abs(tr.y[k - 1, 0, N : 2 * N])) <= 1e4  # the frozen state is within max_rate
    alone = simulate(uchain, y0[1:], 0.02, DEFAULT_DT, u[1:])
    # same arithmetic up to the batched LAPACK solve's rounding (~1e-15 of the state seen)
    np.testing.assert_allclose(tr.y[:, 1], alone.y[:, 0], rtol=0, atol=1e-12 * np.abs(alone.y).max())
    # overflow to inf/NaN is also caught, with a large max_rate and a huge step
    tr2 = simulate(uchain, y0[:1], 0.5, 0.05, u[:1], max_rate=1e300)
    assert tr2.diverged[0] and np.all(np.isfinite(tr2.y))


# ---------------------------------------------------------------------- enforced gait
def symmetric_phasor(amp=0.2, waves=1.0):
    """A mirror-symmetric gait about the U: theta_hat_k = -theta_hat_{n-1-k} (the reflection about the
    x axis maps link k to link n+1-k with theta -> pi - theta)."""
    h = amp * np.exp(-2j * np.pi * waves * np.arange(N) / (N - 1))
    return h - h[::-1]


def test_enforced_gait_periodic_mean_matches_long_simulation(uchain, upost):
    th_hat = symmetric_phasor() + 0.05 * np.exp(1j * np.arange(N))  # asymmetric, to exercise v_y
    omega = 40.0
    res = enforced_gait(uchain, upost.eta, th_hat, omega, periods=15, steps_per_period=400, v0=upost.velocity)
    # transient decays like exp(-a1 t / m), m / a1 ~ 0.046 s, 15 periods = 2.36 s -> e^-51: the
    # last-period mean equals the periodic one up to rounding
    np.testing.assert_allclose(res.mean_velocity, res.periodic_mean_velocity, rtol=0, atol=1e-12)
    assert abs(res.periodic_mean_velocity[0]) > 1e-3 and abs(res.periodic_mean_velocity[1]) > 1e-6
    # periodic state is periodic
    np.testing.assert_allclose(res.periodic_v[0], res.periodic_v[-1], rtol=0, atol=1e-13)
    # independent check: integrate m v_dot = -N^T Gamma (R theta_dot + N v) with solve_ivp over the
    # last period from the periodic initial state, using Chain.fluid directly
    m = uchain.mass

    def rhs(t, v):
        ph = np.exp(1j * omega * t)
        th = upost.eta + np.real(th_hat * ph)
        dth = np.real(1j * omega * th_hat * ph)
        return -uchain.fluid(th[None], dth[None], v[None]).on_v[0] / m

    T = 2 * np.pi / omega
    sol = solve_ivp(rhs, (0, T), res.periodic_v[0], method="DOP853", rtol=1e-11, atol=1e-14,
                    t_eval=res.periodic_t, dense_output=False)
    # RK4 with h = T/400 = 3.9e-4 s against time scales >= ~1/(40 * harmonics): error ~1e-9 of |v|
    np.testing.assert_allclose(sol.y.T, res.periodic_v, rtol=0, atol=1e-8 * abs(res.periodic_mean_velocity[0]))
    np.testing.assert_allclose(sol.y[:, -1], res.periodic_v[0], rtol=0, atol=1e-8 * 0.1)


def test_enforced_gait_without_motion_just_decelerates(uchain, upost):
    """theta_hat = 0 at the U: constant drag matrix C = N^T Gamma N, so v(t) = v_0 exp(-C_xx t / m)
    exactly (C_yx = lateral force = 0 by symmetry); the periodic state is v = 0."""
    res = enforced_gait(uchain, upost.eta, np.zeros(N), 40.0, periods=5, steps_per_period=200, v0=upost.velocity)
    np.testing.assert_array_equal(res.periodic_mean_velocity, [0.0, 0.0])
    a1 = -upost.drag_force / abs(upost.speed)  # C_xx
    exact = upost.speed * np.exp(-a1 * res.t / uchain.mass)
    # RK4 with h = 0.16 s / 200 = 7.9e-4 s on rate a1/m = 21.7 1/s: local error (h a1/m)^5/120 ~ 1e-9
    np.testing.assert_allclose(res.v[:, 0], exact, rtol=1e-7, atol=1e-15)
    assert np.max(np.abs(res.v[:, 1])) < 1e-15
    assert abs(res.mean_velocity[0]) < 1e-3 * abs(upost.speed)  # after 0.8 s it has nearly stopped


def test_mirror_symmetric_gait_has_no_lateral_velocity(uchain, upost):
    for waves in (0.5, 1.0):
        res = enforced_gait(uchain, upost.eta, symmetric_phasor(0.2, waves), 40.0, periods=3,
                            steps_per_period=256, v0=upost.velocity)
        vx = res.periodic_mean_velocity[0]
        assert abs(vx) > 1e-5  # it swims (slowly: ~0.2 mm/s for this ad-hoc wave)...
        # ...straight: v_y vanishes by symmetry; the terms cancel to rounding (~1e-14 of |v_x| seen)
        assert abs(res.periodic_mean_velocity[1]) < 1e-11 * abs(vx)
        assert np.max(np.abs(res.periodic_v[:, 1])) < 1e-11 * abs(vx)
        assert np.max(np.abs(res.v[:, 1])) < 1e-11 * abs(vx)
    # control: the same wave without the mirror symmetry drifts sideways (|mean v_y| ~ 4.7 mm/s)
    h = 0.2 * np.exp(-2j * np.pi * np.arange(N) / (N - 1))
    res = enforced_gait(uchain, upost.eta, h, 40.0, periods=3, steps_per_period=256, v0=upost.velocity)
    assert abs(res.periodic_mean_velocity[1]) > 1e-3


def test_enforced_gait_rejects_bad_arguments(uchain, upost):
    th = symmetric_phasor()
    with pytest.raises(ValueError, match="omega"):
        enforced_gait(uchain, upost.eta, th, 0.0)
    with pytest.raises(ValueError, match="omega"):
        enforced_gait(uchain, upost.eta, th, np.nan)
    with pytest.raises(ValueError, match="periods"):
        enforced_gait(uchain, upost.eta, th, 40.0, periods=0.5)
    with pytest.raises(ValueError, match="steps_per_period"):
        enforced_gait(uchain, upost.eta, th, 40.0, steps_per_period=8)
    with pytest.raises(ValueError, match="theta_hat"):
        enforced_gait(uchain, upost.eta, th[:-1], 40.0)
