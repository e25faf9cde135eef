"""The optimal gait solver (eq. 7, Theorem 1, Pareto bound, symmetric reduction) on the paper's case."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from swimenv.costs import COST_NAMES, get_cost
from swimenv.gait import (
    AmplitudeBoundError,
    GaitError,
    InfeasibleConstraintError,
    SymmetryError,
    UnboundedObjectiveError,
    lemma2,
    mirror_map,
    solve_gait,
)
from swimenv.model import BodyParams, straight_posture, u_posture
from swimenv.model.bilinear import bilinearize

PAPER_OMEGA = {"power": 39.7, "bending_rate": 30.5, "torque_rate": 83.9}
TABLE2 = tuple(PAPER_OMEGA)


@pytest.fixture(scope="module")
def bm():
    return bilinearize(u_posture())


@pytest.fixture(scope="module")
def sols(bm):
    return {c: solve_gait(bm, c) for c in TABLE2}


def _independent_lambda(bm, cost, omegas, eps):
    """lambda(w) of (X + eps A, Y), built here from the model matrices (not the solver's code)."""
    chain = bm.chain
    Ba = chain.B_act
    v_x, a1 = bm.v_o[0], bm.a[0]
    L1, C1 = bm.Lam[0], bm.Cq[0]
    out = []
    for w in omegas:
        P = np.linalg.solve(v_x * L1 + bm.K + 1j * w * bm.D - w * w * bm.J, Ba)  # eq. (7)
        G = np.vstack([P, np.eye(Ba.shape[1])])
        X = G.conj().T @ get_cost(cost).pi(chain, w) @ G + eps * P.conj().T @ P
        Y = P.conj().T @ (1j * (w / v_x) * (L1 - L1.T) - 2 * C1) @ P / (4 * a1)
        X, Y = 0.5 * (X + X.conj().T), 0.5 * (Y + Y.conj().T)
        try:
            mu = scipy.linalg.eigh(Y, X, eigvals_only=True)[-1]
            out.append(1.0 / mu if mu > 0 else np.inf)
        except np.linalg.LinAlgError:
            out.append(lemma2(X, Y).lam)
    return np.array(out)


@pytest.mark.parametrize("cost", TABLE2)
def test_table2_frequencies_within_one_percent(sols, cost):
    s = sols[cost]
    assert s.omega == pytest.approx(PAPER_OMEGA[cost], rel=0.01)
    assert s.period == pytest.approx(2 * np.pi / s.omega)
    assert s.amplitude_sq <= 10.0 * (1 + 1e-9)
    assert s.amplitude_sq == pytest.approx(10.0, rel=1e-6)
    assert s.bound_active and 0 < s.one_minus_beta < 1
    assert s.beta + s.one_minus_beta == pytest.approx(1.0, abs=1e-15)


def test_known_pareto_weights_and_power(sols):
    # docs/physics.md §5: 1 - beta ~ 2e-4 (power), ~ 6e-6 (torque rate); power ~ 0.99 mW
    assert sols["power"].one_minus_beta == pytest.approx(2.0e-4, rel=0.05)
    assert sols["torque_rate"].one_minus_beta == pytest.approx(5.8e-6, rel=0.05)
    assert sols["power"].mean_cost == pytest.approx(0.98743e-3, rel=1e-3)


@pytest.mark.parametrize("cost", TABLE2)
def test_phasor_form_of_eq5_holds(bm, sols, cost):
    s = sols[cost]
    th, w = s.theta_phasor, s.omega
    a1, v_x = bm.a[0], bm.v_o[0]
    r = (2 * a1 + np.real(th.conj() @ bm.Cq[0] @ th)) * v_x + np.real((1j * w * th).conj() @ bm.Lam[0] @ th)
    assert abs(r) <= 1e-9 * abs(2 * a1 * v_x)
    assert s.constraint_residual <= 1e-9


@pytest.mark.parametrize("cost", TABLE2)
def test_no_frequency_on_a_dense_grid_is_better(bm, sols, cost):
    s = sols[cost]
    eps = s.one_minus_beta / s.beta
    dense = np.geomspace(0.05, 2000.0, 700)
    local = s.omega * np.linspace(0.97, 1.03, 61)
    lam = _independent_lambda(bm, cost, np.concatenate([dense, local]), eps)
    lam_o = s.lam / s.beta
    assert np.min(lam) >= lam_o * (1 - 1e-9)
    # and the optimum itself is reproduced by the independent construction
    assert _independent_lambda(bm, cost, [s.omega], eps)[0] == pytest.approx(lam_o, rel=1e-9)


@pytest.mark.parametrize("cost", TABLE2)
def test_time_average_of_integrands_matches_frequency_domain(bm, sols, cost):
    s = sols[cost]
    chain = bm.chain
    K = 64
    t = np.arange(K) * s.period / K
    vt = s.theta(t) - s.eta
    z = np.concatenate([s.theta_phasor, s.torque_phasor])
    for name in COST_NAMES:
        c = get_cost(name)
        avg = np.mean(c.integrand(chain, vt, s.dtheta(t), s.u(t), s.du(t)))
        half = 0.5 * np.real(z.conj() @ c.pi(chain, s.omega) @ z)
        assert avg == pytest.approx(half, rel=1e-9)
        if name == cost:
            assert avg == pytest.approx(s.mean_cost, rel=1e-9)
    # amplitude: time average of |vartheta|^2 is ||theta_hat||^2 / 2
    assert np.mean(np.sum(vt**2, axis=1)) == pytest.approx(0.5 * s.amplitude_sq, rel=1e-9)


def test_signals_are_consistent(sols):
    s = sols["power"]
    t = np.linspace(0.0, 0.3, 301)
    assert s.u(t).shape == (301, 17) and s.theta(t).shape == (301, 18)
    h = 1e-6
    assert np.allclose((s.theta(t + h) - s.theta(t - h)) / (2 * h), s.dtheta(t), rtol=1e-6, atol=1e-6)
    assert np.allclose((s.dtheta(t + h) - s.dtheta(t - h)) / (2 * h), s.ddtheta(t), rtol=1e-5, atol=1e-4)
    assert np.allclose(s.theta(0.0)[0], s.eta + np.real(s.theta_phasor))
    assert s.theta_phasor.shape == (18,) and s.torque_phasor.shape == (17,)
    assert np.all(np.isfinite(s.lam_curve[np.isfinite(s.lam_curve)]))
    assert s.lam_curve_omega.shape == s.lam_curve.shape
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.omega = 1.0


def test_theta_phasor_solves_the_shape_equation(bm, sols):
    s = sols["bending_rate"]
    w = s.omega
    M = bm.v_o[0] * bm.Lam[0] + bm.K + 1j * w * bm.D - w * w * bm.J
    assert np.allclose(M @ s.theta_phasor, bm.chain.B_act @ s.torque_phasor, rtol=0, atol=1e-9 * np.abs(
        bm.chain.B_act @ s.torque_phasor).max())


def test_mirror_map_is_the_reflection_about_the_x_axis(bm):
    """S maps a perturbed U posture to its reflection y -> -y (with the chain traversed backwards)."""
    S = mirror_map(bm.eta)
    assert S is not None and mirror_map(np.zeros(18)) is None
    rng = np.random.default_rng(0)
    vt = 0.2 * rng.standard_normal(18)
    xs, ys = bm.chain.joint_positions((bm.eta + vt)[None])
    xm, ym = bm.chain.joint_positions((bm.eta + S @ vt)[None])
    assert np.allclose(xm[0], xs[0][::-1], atol=1e-12)
    assert np.allclose(ym[0], -ys[0][::-1], atol=1e-12)


def test_symmetry_of_the_optima(bm, sols):
    S = mirror_map(bm.eta)
    for cost in ("power", "bending_rate"):
        th = sols[cost].theta_phasor
        assert sols[cost].mirror_symmetric
        assert np.linalg.norm(S @ th - th) <= 1e-8 * np.linalg.norm(th)
    # torque rate: the mirror image half a period later (S th = -th); the centre joint does not bend
    tr = sols["torque_rate"]
    assert not tr.mirror_symmetric
    assert np.linalg.norm(S @ tr.theta_phasor + tr.theta_phasor) <= 1e-8 * np.linalg.norm(tr.theta_phasor)
    assert abs(tr.joint_phasor[8]) <= 1e-8 * np.abs(tr.joint_phasor).max()


@pytest.mark.parametrize("cost", TABLE2)
def test_symmetric_optimum_never_below_unrestricted(bm, sols, cost):
    sym = solve_gait(bm, cost, symmetric=True)
    full = sols[cost]
    assert sym.symmetric and sym.mirror_symmetric
    assert sym.torque_phasor.shape == (17,)
    S = mirror_map(bm.eta)
    assert np.linalg.norm(S @ sym.theta_phasor - sym.theta_phasor) <= 1e-8 * np.linalg.norm(sym.theta_phasor)
    assert sym.mean_cost >= full.mean_cost * (1 - 1e-7)  # full: amplitude within 1e-8 below the bound
    if cost == "torque_rate":
        assert sym.mean_cost > full.mean_cost * (1 + 1e-5)  # strictly: the paper's observation
    else:
        assert sym.omega == pytest.approx(full.omega, rel=1e-6)


def test_cache_returns_the_same_object(bm, sols):
    assert solve_gait(bm, "power") is sols["power"]
    assert solve_gait(bm, "power", use_cache=False) is not sols["power"]


def test_posture_input_and_other_bodies():
    s = solve_gait(straight_posture(BodyParams(n_links=10)), "torque")
    assert s.theta_phasor.shape == (10,) and np.isfinite(s.mean_cost)
    st = solve_gait(straight_posture(), "bending_rate")
    assert np.isfinite(st.omega) and not st.mirror_symmetric and st.amplitude_sq <= 10 * (1 + 1e-9)
    under = solve_gait(u_posture(BodyParams(actuated="odd")), "torque_rate")
    assert under.torque_phasor.shape == (9,) and under.constraint_residual < 1e-9


def test_errors(bm):
    with pytest.raises(UnboundedObjectiveError, match="unbounded"):
        solve_gait(bm, "power", amplitude_bound=None)
    with pytest.raises(AmplitudeBoundError, match="unreachable"):
        solve_gait(bm, "power", amplitude_bound=1e-3)
    with pytest.raises(SymmetryError):
        solve_gait(straight_posture(), "power", symmetric=True)
    with pytest.raises(SymmetryError, match="actuated"):
        solve_gait(u_posture(BodyParams(actuated="1,2")), "power", symmetric=True)
    with pytest.raises(ValueError, match="valid costs"):
        solve_gait(bm, "speed")
    with pytest.raises(ValueError, match="amplitude_bound"):
        solve_gait(bm, "power", amplitude_bound=-1.0)
    # No thrust (Lam = 0) and drag growing with the amplitude (C_1 > 0): Y < 0 at every frequency.
    C2 = bm.C2.copy()
    C2[0, 0] = np.eye(bm.n) * 1e-3
    dead = dataclasses.replace(bm, Lam=np.zeros_like(bm.Lam), C2=C2)
    with pytest.raises(InfeasibleConstraintError, match="infeasible"):
        solve_gait(dead, "torque_rate")
    assert issubclass(InfeasibleConstraintError, GaitError)


def _nullspace_lambda(bm, cost, omegas, eps):
    """lambda(w) of the scalarised pair built independently of the solver: an SVD null-space basis
    V of 1^T M(w) restricted to the reachable subspace (theta = V c, q = B_a^+ M V c), so that the
    pair stays well conditioned where P = M^-1 B_a is not (spring-free chains at low w)."""
    chain = bm.chain
    Ba = chain.B_act
    Bp = np.linalg.pinv(Ba)
    v_x, a1 = bm.v_o[0], bm.a[0]
    L1, C1 = bm.Lam[0], bm.Cq[0]
    Nc = scipy.linalg.null_space(Ba.T)
    out = []
    for w in omegas:
        M = v_x * L1 + bm.K + 1j * w * bm.D - w * w * bm.J
        V = scipy.linalg.null_space(Nc.T @ M)
        G = np.vstack([V, Bp @ M @ V])
        X = G.conj().T @ get_cost(cost).pi(chain, w) @ G + eps * np.eye(V.shape[1])
        Y = V.conj().T @ (1j * (w / v_x) * (L1 - L1.T) - 2 * C1) @ V / (4 * a1)
        X, Y = 0.5 * (X + X.conj().T), 0.5 * (Y + Y.conj().T)
        try:
            mu = scipy.linalg.eigh(Y, X, eigvals_only=True)[-1]
            out.append(1.0 / mu if mu > 0 else np.inf)
        except np.linalg.LinAlgError:
            try:
                out.append(lemma2(X, Y).lam)
            except InfeasibleConstraintError:
                out.append(np.inf)
    return np.array(out)


@pytest.mark.parametrize("n", [50, 100])
def test_long_straight_chain_power(n):
    """Spring-free straight chains (K = 0) of 50 and 100 links: P_w is badly conditioned at low w
    (cond ~ 1e9 at 0.05 rad/s for n = 50), which once produced spurious zero-cost low-frequency
    'gaits' (UnboundedObjectiveError / AmplitudeBoundError). The optimum must satisfy eq. (5), the
    shape equation and the amplitude bound, and be reproduced by an independent construction."""
    bm = bilinearize(straight_posture(BodyParams(n_links=n)))
    s = solve_gait(bm, "power", use_cache=False)
    th, q, w = s.theta_phasor, s.torque_phasor, s.omega
    a1, v_x = bm.a[0], bm.v_o[0]
    r = (2 * a1 + np.real(th.conj() @ bm.Cq[0] @ th)) * v_x + np.real((1j * w * th).conj() @ bm.Lam[0] @ th)
    assert abs(r) <= 1e-8 * abs(2 * a1 * v_x)
    assert s.constraint_residual <= 1e-8
    assert s.amplitude_sq <= 10.0 * (1 + 1e-6)
    assert s.bound_active and s.amplitude_sq == pytest.approx(10.0, rel=1e-6)
    M = v_x * bm.Lam[0] + bm.K + 1j * w * bm.D - w * w * bm.J
    tau = bm.chain.B_act @ q
    assert np.linalg.norm(M @ th - tau) <= 1e-9 * np.linalg.norm(tau)
    assert s.mean_cost > 0 and 1.0 < w < 1000.0
    eps = s.one_minus_beta / s.beta
    lam_o = s.lam / s.beta
    assert _nullspace_lambda(bm, "power", [w], eps)[0] == pytest.approx(lam_o, rel=1e-8)
    if n == 50:  # no swept frequency is better, including the low-frequency end
        lam = _nullspace_lambda(bm, "power", np.geomspace(0.05, 2000.0, 60), eps)
        assert np.min(lam) >= lam_o * (1 - 1e-9)
