"""The bilinear model (eq. 3) against finite differences and simulations of the nonlinear model."""

import numpy as np
import pytest

from swimenv.model import BodyParams, Chain, enforced_gait, straight_posture, u_posture
from swimenv.model.bilinear import bilinearize, taylor_coefficient


@pytest.fixture(scope="module")
def bm():
    return bilinearize(u_posture())


def _C(chain, theta):
    z = np.zeros_like(theta)
    cols = [chain.fluid(theta, z, np.tile(e, (theta.shape[0], 1))).on_v for e in np.eye(2)]
    return np.stack(cols, axis=2)


def _E(chain, theta):
    z = np.zeros_like(theta)
    cols = [chain.fluid(theta, z, np.tile(e, (theta.shape[0], 1))).on_theta for e in np.eye(2)]
    return np.stack(cols, axis=2)


def test_taylor_coefficient_exact_on_known_function():
    f = lambda x: np.exp(x[:, 0]) * np.sin(x[:, 1])  # noqa: E731
    x0 = np.array([0.3, 0.7])
    d = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    c2 = taylor_coefficient(f, x0, d, 2)
    # d/dt^2 / 2 at t = 0: e^a sin b / 2, -e^a sin b / 2, and for (1,1): (e^a (sin b + 2 cos b - sin b)) / 2
    ea, sb, cb = np.exp(0.3), np.sin(0.7), np.cos(0.7)
    np.testing.assert_allclose(c2, [ea * sb / 2, -ea * sb / 2, ea * cb], rtol=1e-12)


def test_nominal_coefficients_match_the_nonlinear_model(bm):
    chain, eta = bm.chain, bm.eta
    np.testing.assert_allclose(bm.J, chain.mass_matrix(eta[None])[0], rtol=0, atol=0)
    # eq. (2): E_0 v_o + k_eta = 0
    np.testing.assert_allclose(bm.E0 @ bm.v_o + chain.K @ eta, 0, atol=1e-12 * np.abs(bm.E0).max())
    # a_1 = drag / speed at the U posture (docs/physics.md §4: ~0.0239 N s/m)
    assert bm.a[0] == pytest.approx(0.0239, rel=5e-3)
    assert abs(bm.a[1]) < 1e-15


def test_damping_is_the_jacobian_of_the_drag(bm):
    chain, eta, n = bm.chain, bm.eta, bm.n
    rng = np.random.default_rng(0)
    w = rng.standard_normal(n)
    f = chain.fluid(eta[None], w[None], np.zeros((1, 2))).on_theta[0]
    np.testing.assert_allclose(bm.D @ w, f, rtol=1e-12, atol=1e-18)
    # R^T Gamma R is symmetric positive definite (the fluid only dissipates)
    np.testing.assert_allclose(bm.D, bm.D.T, atol=1e-14 * np.abs(bm.D).max())
    assert np.linalg.eigvalsh(bm.D).min() > 0


@pytest.mark.parametrize("h", [1e-5])
def test_first_derivatives_against_central_differences(bm, h):
    chain, eta, n = bm.chain, bm.eta, bm.n
    rng = np.random.default_rng(1)
    d = rng.standard_normal(n)
    fdE = (_E(chain, (eta + h * d)[None]) - _E(chain, (eta - h * d)[None]))[0] / (2 * h)
    np.testing.assert_allclose(np.einsum("ink,k->ni", bm.Lam, d), fdE, atol=1e-8 * np.abs(fdE).max())
    fdC = (_C(chain, (eta + h * d)[None]) - _C(chain, (eta - h * d)[None]))[0] / (2 * h)
    np.testing.assert_allclose(np.einsum("ijk,k->ij", bm.C1, d), fdC, atol=1e-8 * np.abs(fdC).max())


def test_quadratic_term_remainder_is_third_order(bm):
    chain, eta, n = bm.chain, bm.eta, bm.n
    rng = np.random.default_rng(2)
    d = rng.standard_normal(n)
    errs = []
    for h in (0.08, 0.04, 0.02):
        approx = bm.C0 + h * np.einsum("ijk,k->ij", bm.C1, d) + h * h * np.einsum("k,ijkl,l->ij", d, bm.C2, d)
        errs.append(np.abs(_C(chain, (eta + h * d)[None])[0] - approx).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    # O(h^3) remainder: halving h divides the error by ~8 (6..10 allows the h^4 term)
    assert np.all((ratios > 6) & (ratios < 10)), ratios
    # each link's drag depends on its own angle only, so the Hessian is diagonal (docs/physics.md §3.7)
    off = bm.C2.copy()
    off[:, :, np.arange(n), np.arange(n)] = 0
    assert np.abs(off).max() < 1e-12 * np.abs(bm.C2).max()


def test_shape_accelerations_agree_to_first_order(bm):
    chain, eta, n = bm.chain, bm.eta, bm.n
    rng = np.random.default_rng(3)
    d, w = rng.standard_normal(n), rng.standard_normal(n)
    v = bm.v_o[None]
    u0 = 1e-3 * rng.standard_normal((1, chain.B_act.shape[1]))
    errs = []
    for eps in (1e-3, 5e-4, 2.5e-4):
        # the deviation, its rate and the torque all scale with eps (eq. 3 is their linearisation)
        th, dth, u = (eps * d)[None], (eps * w)[None], eps * u0
        nl, _ = chain.accelerations(eta + th, dth, v, u)
        bl, _ = bm.accelerations(th, dth, v, u)
        errs.append(np.abs(nl - bl).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 3.5), ratios  # the difference is O(eps^2): ratio ~4


@pytest.mark.parametrize("make", [u_posture, lambda: straight_posture(BodyParams(n_links=8))])
def test_enforced_gait_velocity_agrees_to_second_order(make):
    posture = make()
    bm = bilinearize(posture)
    chain = Chain(posture.body)
    n = chain.n
    rng = np.random.default_rng(4)
    shape = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(n)
    rel = []
    for amp in (0.04, 0.02, 0.01):
        nl = enforced_gait(chain, posture.eta, amp * shape, 40.0, periods=1, steps_per_period=400)
        bl = enforced_gait(chain, posture.eta, amp * shape, 40.0, periods=1, steps_per_period=400,
                           terms=bm.velocity_terms)
        vnl, vbl = nl.periodic_mean_velocity, bl.periodic_mean_velocity
        rel.append(np.linalg.norm(vnl - vbl) / np.linalg.norm(vbl))
    # the mean velocity is O(amp^2) and the models differ in higher orders: the relative
    # difference shrinks at least linearly with the amplitude
    assert rel[0] > rel[1] > rel[2]
    assert rel[0] / rel[2] > 3.0, rel
    assert rel[2] < 0.02


def test_bilinearize_rejects_non_posture():
    with pytest.raises(TypeError, match="NominalPosture"):
        bilinearize(np.zeros(18))
