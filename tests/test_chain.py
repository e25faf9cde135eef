"""Independent checks of the nonlinear chain model, eq. (1) (swimenv.model.chain).

Scales used throughout: link rates ~3 rad/s, v ~0.1 m/s, torques ~2e-5 N m (the paper's
optimal gaits need peak torques ~5e-5 N m, docs/physics.md §7). J_theta has condition number ~250
at such states, so every algebraic identity below holds to ~1e-13 relative in float64; the
tolerances (1e-10 relative to the largest term of each identity) leave a wide margin for
rounding yet are far below any modelling error (a wrong sign or factor gives O(1)).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swimenv.model import BodyParams, Chain, pack_state, simulate, u_posture

N_LINKS = 18
RTOL = 1e-10  # identities of exact algebra; see module docstring


@pytest.fixture(scope="module")
def upost():
    return u_posture()


def _bodies(upost):
    rng = np.random.default_rng(7)
    n = 7
    irregular = BodyParams(
        n_links=n,
        link_masses=rng.uniform(0.5, 2.0, n) * 1e-4,
        half_lengths=rng.uniform(0.5, 2.0, n) * 3e-3,
        c_normal=rng.uniform(0.5, 2.0, n) * 2e-3,
        c_tangential=rng.uniform(0.5, 2.0, n) * 3e-4,
        inertias=rng.uniform(0.5, 2.0, n) * 3e-10,
        joint_damping=rng.uniform(0.5, 2.0, n - 1) * 1e-9,
        joint_stiffness=rng.uniform(0.5, 2.0, n - 1) * 1e-7,
    )
    return {
        "leech": BodyParams(),  # no springs, no damping
        "u_springs": upost.body,  # springs from eq. (2)
        "odd": upost.body.with_(actuated="odd"),  # underactuated, springs
        "irregular": irregular,  # non-uniform links, springs and damping
    }


BODY_NAMES = ["leech", "u_springs", "odd", "irregular"]


@pytest.fixture(scope="module")
def bodies(upost):
    return _bodies(upost)


def random_state(chain: Chain, rng, N=6, eta=None, rate=3.0, speed=0.1, torque=2e-5):
    n = chain.n
    eta = np.linspace(np.pi - 0.068, 0.068, n) if eta is None else eta
    theta = eta + 0.3 * rng.standard_normal((N, n))
    dtheta = rate * rng.standard_normal((N, n))
    v = speed * rng.standard_normal((N, 2))
    u = torque * rng.standard_normal((N, chain.body.n_actuated))
    return theta, dtheta, v, u


def assert_rel(a, b, rtol=RTOL, scale=None):
    """|a - b| <= rtol * scale, scale defaulting to the largest magnitude of a and b."""
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.max(np.abs(a)), np.max(np.abs(b))) if scale is None else scale
    err = np.max(np.abs(a - b))
    assert err <= rtol * scale, f"max error {err:.3g} > {rtol:.1g} * scale {scale:.3g}"


def position_jacobians(chain: Chain, theta):
    """d x_i / d theta_j and d y_i / d theta_j by complex step (exact to rounding), (N, n, n)."""
    N, n = theta.shape
    h = 1e-30
    Jx = np.empty((N, n, n))
    Jy = np.empty((N, n, n))
    for j in range(n):
        tc = theta.astype(complex)
        tc[:, j] += 1j * h
        x, y = chain.link_positions(tc, np.zeros((N, 2)))
        Jx[:, :, j] = x.imag / h
        Jy[:, :, j] = y.imag / h
    return Jx, Jy


# ---------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("name", BODY_NAMES)
def test_links_are_connected_and_com_is_the_argument(bodies, name):
    chain = Chain(bodies[name])
    rng = np.random.default_rng(1)
    theta, *_ = random_state(chain, rng)
    com = rng.standard_normal((theta.shape[0], 2)) * 0.05
    x, y = chain.link_positions(theta, com)
    c, s, l_ = np.cos(theta), np.sin(theta), chain.l_i
    # head of link i (centre + l_i t_i) = tail of link i+1 (centre - l_{i+1} t_{i+1}); positions
    # are ~0.05 m, so 1e-15 m is rounding only.
    np.testing.assert_allclose(x[:, :-1] + l_[:-1] * c[:, :-1], x[:, 1:] - l_[1:] * c[:, 1:], atol=1e-15)
    np.testing.assert_allclose(y[:, :-1] + l_[:-1] * s[:, :-1], y[:, 1:] - l_[1:] * s[:, 1:], atol=1e-15)
    m = chain.m_i
    np.testing.assert_allclose((x * m).sum(1) / m.sum(), com[:, 0], atol=1e-15)
    np.testing.assert_allclose((y * m).sum(1) / m.sum(), com[:, 1], atol=1e-15)
    # joint_positions: n + 1 points, consecutive distance 2 l_i
    xs, ys = chain.joint_positions(theta, com)
    np.testing.assert_allclose(np.hypot(np.diff(xs, axis=1), np.diff(ys, axis=1)), 2 * l_ + 0 * xs[:, 1:], rtol=1e-12)


def test_link_velocities_match_finite_differences_of_positions(bodies):
    chain = Chain(bodies["u_springs"])
    rng = np.random.default_rng(2)
    theta, dtheta, v, _ = random_state(chain, rng, N=2)
    dt = 1e-5
    tr = simulate(chain, pack_state(theta, dtheta, v), 0.01, dt)
    n = chain.n
    th, dth, com, vv = (tr.y[:, :, a:b] for a, b in ((0, n), (n, 2 * n), (2 * n, 2 * n + 2), (2 * n + 2, 2 * n + 4)))
    X, Y = zip(*(chain.link_positions(th[k], com[k]) for k in range(len(tr.t))))
    X, Y = np.stack(X), np.stack(Y)
    # central differences: truncation dt^2/6 * x''' with rates <~ 10 rad/s and 150 1/s modes,
    # i.e. relative ~ (1e-5 * 150)^2 / 6 < 1e-6 of the velocity scale; 1e-5 is a safe bound
    fdx = (X[2:] - X[:-2]) / (2 * dt)
    fdy = (Y[2:] - Y[:-2]) / (2 * dt)
    vx, vy = zip(*(chain.link_velocities(th[k], dth[k], vv[k]) for k in range(1, len(tr.t) - 1)))
    vx, vy = np.stack(vx), np.stack(vy)
    scale = max(np.abs(vx).max(), np.abs(vy).max())
    assert_rel(fdx, vx, 1e-5, scale)
    assert_rel(fdy, vy, 1e-5, scale)


@pytest.mark.parametrize("name", BODY_NAMES)
def test_mass_matrix_from_kinetic_energy_of_link_positions(bodies, name):
    """J_theta = sum_i m_i (Jx_i^T Jx_i + Jy_i^T Jy_i) + diag(J_i), built only from link_positions."""
    chain = Chain(bodies[name])
    theta, *_ = random_state(chain, np.random.default_rng(3), N=3)
    Jx, Jy = position_jacobians(chain, theta)
    m = chain.m_i
    Jind = np.einsum("i,bij,bik->bjk", m, Jx, Jx) + np.einsum("i,bij,bik->bjk", m, Jy, Jy)
    Jind += np.diag(chain.J)
    assert_rel(chain.mass_matrix(theta), Jind, 1e-12)
    # symmetric positive definite
    Jt = chain.mass_matrix(theta)
    np.testing.assert_allclose(Jt, np.swapaxes(Jt, 1, 2), rtol=1e-14, atol=0)
    assert np.all(np.linalg.eigvalsh(Jt) > 0)


@pytest.mark.parametrize("name", BODY_NAMES)
def test_fluid_forces_from_resistive_force_theory(bodies, name):
    """Drag forces rebuilt per link from RFT, generalized forces by virtual work, power as f . v."""
    chain = Chain(bodies[name])
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(4))
    Jx, Jy = position_jacobians(chain, theta)
    xd = v[:, :1] + np.einsum("bij,bj->bi", Jx, dtheta)
    yd = v[:, 1:] + np.einsum("bij,bj->bi", Jy, dtheta)
    lxd, lyd = chain.link_velocities(theta, dtheta, v)
    assert_rel(lxd, xd, 1e-12)
    assert_rel(lyd, yd, 1e-12)
    tx, ty = np.cos(theta), np.sin(theta)  # tangent
    nx, ny = -ty, tx  # normal
    vt = xd * tx + yd * ty
    vn = xd * nx + yd * ny
    fx = chain.body.c_tangential * vt * tx + chain.body.c_normal * vn * nx
    fy = chain.body.c_tangential * vt * ty + chain.body.c_normal * vn * ny
    rot = chain.body.c_normal * chain.body.half_lengths**2 / 3 * dtheta  # rod of length 2 l_i
    f = chain.fluid(theta, dtheta, v)
    assert_rel(f.fx, fx, 1e-12)
    assert_rel(f.fy, fy, 1e-12)
    assert_rel(f.torque, rot, 1e-12)
    Q = np.einsum("bi,bij->bj", fx, Jx) + np.einsum("bi,bij->bj", fy, Jy) + rot
    assert_rel(f.on_theta, Q, 1e-12)
    power = (fx * xd + fy * yd + rot * dtheta).sum(1)
    assert_rel(f.power, power, 1e-12)
    assert np.all(f.power > 0)  # drag is dissipative (sector condition)
    # Newton for the centre of mass: m v_dot = total force of the fluid on the body = -sum drag
    _, dv = chain.accelerations(theta, dtheta, v, u)
    assert_rel(chain.mass * dv[:, 0], -fx.sum(1), 1e-12)
    assert_rel(chain.mass * dv[:, 1], -fy.sum(1), 1e-12)


def test_coriolis_matches_christoffel_symbols(bodies):
    for name in ("leech", "irregular"):
        chain = Chain(bodies[name])
        theta, dtheta, *_ = random_state(chain, np.random.default_rng(5), N=3)
        N, n = theta.shape
        h = 1e-30
        dJ = np.empty((N, n, n, n))  # dJ[b, k] = d J_theta / d theta_k
        for k in range(n):
            tc = theta.astype(complex)
            tc[:, k] += 1j * h
            dJ[:, k] = chain.mass_matrix(tc).imag / h
        d = np.moveaxis(dJ, 1, 3)  # d[b, i, j, k] = dJ_ij / dtheta_k
        Gam = 0.5 * (d + np.swapaxes(d, 2, 3) - np.moveaxis(d, 3, 1))  # Gamma_ijk
        c = np.einsum("bijk,bj,bk->bi", Gam, dtheta, dtheta)
        assert_rel(chain.coriolis(theta, dtheta), c, 1e-11)


# ---------------------------------------------------------------------- dynamics
@pytest.mark.parametrize("name", BODY_NAMES)
def test_energy_balance_is_exact(bodies, name):
    """dE/dt = -(fluid + damper dissipation) + theta_dot^T B u, with E including springs.

    dE/dt is computed analytically from the accelerations: theta_dot^T J theta_ddot +
    1/2 theta_dot^T (dJ/dt) theta_dot + m v.v_dot + theta^T K theta_dot, with dJ/dt by complex step
    along theta_dot (exact to rounding).
    """
    chain = Chain(bodies[name])
    rng = np.random.default_rng(6)
    for torque in (0.0, 2e-5):
        theta, dtheta, v, u = random_state(chain, rng, torque=torque)
        ddth, dv = chain.accelerations(theta, dtheta, v, u)
        h = 1e-30
        Jdot = chain.mass_matrix(theta + 1j * h * dtheta).imag / h
        Jt = chain.mass_matrix(theta)
        terms = [
            np.einsum("bi,bij,bj->b", dtheta, Jt, ddth),
            0.5 * np.einsum("bi,bij,bj->b", dtheta, Jdot, dtheta),
            chain.mass * (v * dv).sum(1),
            np.einsum("bi,ij,bj->b", theta, chain.K, dtheta),
        ]
        dEdt = sum(terms)
        p_in = chain.input_power(dtheta, u)
        p_out = chain.dissipated_power(theta, dtheta, v)
        scale = max(np.abs(t).max() for t in terms + [p_in, p_out])
        assert_rel(dEdt, p_in - p_out, RTOL, scale)
        # the two sides are not trivially zero
        assert np.all(p_out > 0)
        if torque:
            assert np.abs(p_in).max() > 1e-3 * scale


def test_energy_balance_integrated_along_trajectory(upost):
    """E(T) - E(0) = int (theta_dot^T B u - P_diss) dt along an RK4 trajectory with springs and torques."""
    chain = Chain(upost.body)
    n = chain.n
    rng = np.random.default_rng(8)
    q = 1e-5 * rng.standard_normal(n - 1)

    def torque(t, y):
        return np.broadcast_to(q * np.sin(40 * t + np.arange(n - 1)), (y.shape[0], n - 1))

    dt, T = 1e-4, 0.05
    y0 = pack_state(upost.eta, 0.5 * rng.standard_normal(n), upost.velocity)
    tr = simulate(chain, y0, T, dt, torque)
    th, dth, v = tr.y[:, 0, :n], tr.y[:, 0, n : 2 * n], tr.y[:, 0, 2 * n + 2 :]
    E = chain.energy(th, dth, v)
    u = np.stack([torque(t, y0)[0] for t in tr.t])
    P = chain.input_power(dth, u) - chain.dissipated_power(th, dth, v)
    # composite Simpson (T/dt even): quadrature error ~ dt^4 P'''' T, RK4 error ~ dt^4 as well;
    # both ~1e-8 relative to int |P| here, so 1e-6 is a safe bound that a wrong term violates.
    from scipy.integrate import simpson

    work = simpson(P, x=tr.t)
    scale = simpson(np.abs(P), x=tr.t)
    assert abs((E[-1] - E[0]) - work) <= 1e-6 * scale
    assert scale > 0


@pytest.mark.parametrize("name", BODY_NAMES)
def test_straight_chain_at_rest_stays_at_rest(bodies, name):
    chain = Chain(bodies[name])
    n = chain.n
    for theta in (np.zeros(n), np.full(n, 1.234) if name == "leech" else np.zeros(n)):
        th = np.tile(theta, (3, 1))
        z = np.zeros((3, n))
        ddth, dv = chain.accelerations(th, z, np.zeros((3, 2)), np.zeros((3, chain.body.n_actuated)))
        assert np.all(ddth == 0) and np.all(dv == 0)
        ddth, dv = chain.accelerations(th, z, np.zeros((3, 2)), None)
        assert np.all(ddth == 0) and np.all(dv == 0)
    # a few integrator steps leave the state bit-identical
    y0 = pack_state(np.zeros(n), np.zeros(n), np.zeros(2))
    tr = simulate(chain, y0, 0.01, 1e-3)
    assert np.all(tr.y == y0)


def _mirror(theta, dtheta, v, u):
    return -theta, -dtheta, v * np.array([1.0, -1.0]), -u


@pytest.mark.parametrize("name", BODY_NAMES)
def test_mirror_symmetry_about_x_axis(bodies, name):
    chain = Chain(bodies[name])
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(9))
    ddth, dv = chain.accelerations(theta, dtheta, v, u)
    ddm, dvm = chain.accelerations(*_mirror(theta, dtheta, v, u))
    assert_rel(ddm, -ddth)
    assert_rel(dvm, dv * np.array([1.0, -1.0]))


def test_chain_reversal_symmetry(bodies):
    """Relabelling the links tail-to-head (theta'_k = theta_{n+1-k} + pi, u' = -reversed u, all per-link
    parameters reversed) describes the same physical body, so the accelerations are the reversed ones."""
    b = bodies["irregular"]
    rb = BodyParams(n_links=b.n_links, link_masses=b.link_masses[::-1], half_lengths=b.half_lengths[::-1],
                    c_normal=b.c_normal[::-1], c_tangential=b.c_tangential[::-1], inertias=b.inertias[::-1],
                    joint_damping=b.joint_damping[::-1], joint_stiffness=b.joint_stiffness[::-1])
    chain, rchain = Chain(b), Chain(rb)
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(10))
    ddth, dv = chain.accelerations(theta, dtheta, v, u)
    ddr, dvr = rchain.accelerations(theta[:, ::-1] + np.pi, dtheta[:, ::-1], v, -u[:, ::-1])
    assert_rel(ddr, ddth[:, ::-1])
    assert_rel(dvr, dv)


@settings(max_examples=25, deadline=None)
@given(alpha=st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False), seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(BODY_NAMES))
def test_rotation_invariance(alpha, seed, name):
    body = _ROT_BODIES[name]
    chain = Chain(body)
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(seed), N=2)
    ddth, dv = chain.accelerations(theta, dtheta, v, u)
    c, s = np.cos(alpha), np.sin(alpha)
    R = np.array([[c, -s], [s, c]])
    ddr, dvr = chain.accelerations(theta + alpha, dtheta, v @ R.T, u)
    # the rotated state rounds sin/cos differently: errors ~ cond(J) * eps ~ 1e-13 relative
    assert_rel(ddr, ddth, 1e-9)
    assert_rel(dvr, dv @ R.T, 1e-9)


_ROT_BODIES = _bodies(u_posture())


@pytest.mark.parametrize("name", BODY_NAMES)
def test_inverse_dynamics_inverts_accelerations(bodies, name):
    chain = Chain(bodies[name])
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(11))
    ddth, _ = chain.accelerations(theta, dtheta, v, u)
    tau, u_rec = chain.inverse_dynamics(theta, dtheta, ddth, v)
    # tau is a sum of terms ~1e-5 N m that cancel to B u: compare against the largest of them
    f = chain.fluid(theta, dtheta, v)
    scale = max(np.abs(f.on_theta).max(), np.abs(chain.coriolis(theta, dtheta)).max(), np.abs(u).max())
    assert_rel(tau, chain.joint_torque(u), RTOL, scale)
    assert_rel(u_rec, u, RTOL, scale)


def test_underactuated_input_matrix(bodies):
    chain = Chain(bodies["odd"])
    n = chain.n
    assert chain.body.actuated == tuple(range(0, n - 1, 2))
    assert chain.B_act.shape == (n, 9)
    np.testing.assert_array_equal(chain.B_act, chain.B[:, 0::2])
    # column c: +1 on link 2c, -1 on link 2c + 1 (0-based), joint 2c + 1 (1-based)
    for c in range(9):
        col = np.zeros(n)
        col[2 * c], col[2 * c + 1] = 1.0, -1.0
        np.testing.assert_array_equal(chain.B_act[:, c], col)
    u = np.arange(1.0, 10.0)[None]
    np.testing.assert_array_equal(chain.joint_torque(u)[0], chain.B[:, 0::2] @ u[0])
    # the pseudo-inverse is a left inverse of B_a (full column rank)
    np.testing.assert_allclose(chain.B_act_pinv @ chain.B_act, np.eye(9), atol=1e-14)
    # joint power: theta_dot^T B_a u = sum over actuated joints of phi_dot_j u_j
    dth = np.random.default_rng(12).standard_normal((1, n))
    phid = (dth[0, :-1] - dth[0, 1:])[0::2]
    assert chain.input_power(dth, u)[0] == pytest.approx(phid @ u[0], rel=1e-13)


@pytest.mark.parametrize("name", BODY_NAMES)
def test_batch_rows_are_independent(bodies, name):
    chain = Chain(bodies[name])
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(13))
    ddth, dv = chain.accelerations(theta, dtheta, v, u)
    for b in (0, 3):
        d1, v1 = chain.accelerations(theta[b : b + 1], dtheta[b : b + 1], v[b : b + 1], u[b : b + 1])
        assert_rel(d1[0], ddth[b], 1e-12)
        assert_rel(v1[0], dv[b], 1e-12)


# ---------------------------------------------------------------------- validation
def test_check_state_validates(bodies):
    chain = Chain(bodies["odd"])
    n = chain.n
    th, dth, v, u = chain.check_state(np.zeros(n), np.zeros((4, n)), [0.1, 0.0], np.zeros(9))
    assert th.shape == (4, n) and dth.shape == (4, n) and v.shape == (4, 2) and u.shape == (4, 9)
    th[0, 0] = 5.0  # returned arrays are copies, not broadcast views
    assert th[1, 0] == 0.0
    cases = [
        ("theta", dict(theta=np.zeros(n + 1))),
        ("theta", dict(theta=np.zeros((2, 3, n)))),
        ("dtheta", dict(dtheta=np.zeros((2, n - 1)))),
        ("v", dict(v=np.zeros(3))),
        ("u", dict(u=np.zeros(n - 1))),  # 17 torques for 9 actuated joints
        ("theta", dict(theta=np.full(n, np.nan))),
        ("dtheta", dict(dtheta=np.full(n, np.inf))),
        ("v", dict(v=[np.nan, 0.0])),
        ("u", dict(u=np.full(9, np.nan))),
        ("batch", dict(theta=np.zeros((2, n)), dtheta=np.zeros((3, n)))),
    ]
    for field, kw in cases:
        args = dict(theta=np.zeros(n), dtheta=np.zeros(n), v=np.zeros(2), u=np.zeros(9)) | kw
        with pytest.raises(ValueError, match=field):
            chain.check_state(**args)
    with pytest.raises(TypeError):
        Chain("not a body")


# ---------------------------------------------------------------------- O(n) solver (swimenv.model.fast)
@pytest.mark.parametrize("name", BODY_NAMES + ["long"])
def test_fast_accelerations_match_dense(bodies, name):
    """Woodbury + banded Cholesky against the dense solve; both are backward stable on a matrix of
    condition ~250 (n = 18) to ~1e4 (n = 100), so 1e-10 relative is rounding with a wide margin."""
    from swimenv.model.fast import accelerations_fast

    body = BodyParams(n_links=100) if name == "long" else bodies[name]
    chain = Chain(body)
    theta, dtheta, v, u = random_state(chain, np.random.default_rng(14), N=5)
    theta = theta + np.random.default_rng(15).uniform(-np.pi, np.pi, (5, 1))  # any heading
    ddth, dv = chain.accelerations(theta, dtheta, v, u)
    ddf, dvf = accelerations_fast(chain, theta, dtheta, v, u)
    assert_rel(ddf, ddth, 1e-10)
    np.testing.assert_array_equal(dvf, dv)
    d0, _ = accelerations_fast(chain, theta[:1], dtheta[:1], v[:1], None)  # no torque, batch of one
    assert_rel(d0, chain.accelerations(theta[:1], dtheta[:1], v[:1], None)[0], 1e-10)
