"""The nonlinear periodic-gait optimiser (swimenv.gait.nonlinear, swimenv.gait.periodic).

Heavier checks (all starts, K up to 5, both bodies, the small-amplitude sequence) are in
experiments/nonlinear_optimum.py; these run in a few tens of seconds.
"""

import numpy as np
import pytest
from forced_gait import computed_torque

from swimenv.gait import GaitError, solve_gait
from swimenv.gait.nonlinear import KKT_TOLERANCE, UnreachableTargetError, solve_nonlinear_gait
from swimenv.gait.periodic import PeriodicProblem
from swimenv.gait.solver import _as_bilinear
from swimenv.model import BodyParams, Chain, make_posture, simulate
from swimenv.model.contact import TaskRules, min_clearance

START = ("frequency-scaled",)  # every start ends at the same gait (experiments/nonlinear_optimum.py)


@pytest.fixture(scope="module")
def posture():
    return make_posture("u", BodyParams(), -0.1)


@pytest.fixture(scope="module")
def paper(posture):
    return solve_gait(posture, "power")


@pytest.fixture(scope="module")
def default_optimum(posture):
    return solve_nonlinear_gait(posture, "power", starts=START)


def _problem(posture, dynamics, K=2, **kw):
    return PeriodicProblem(Chain(posture.body), posture.eta, "power", harmonics=K, points=25, dynamics=dynamics,
                           bilinear=_as_bilinear(posture), **kw)


@pytest.mark.parametrize("dynamics, steady", [("nonlinear", False), ("bilinear", False), ("bilinear", True)])
def test_adjoint_gradient_matches_finite_differences(posture, paper, dynamics, steady):
    prob = _problem(posture, dynamics, steady_velocity=steady)
    p = prob.join(paper.joint_phasor * np.exp(0.3j), paper.omega)
    p[:-1] += 0.05 * np.random.default_rng(0).standard_normal(p.size - 1)  # asymmetric: the body turns
    x, lu = prob.solve(p)
    vals, grad = prob.functionals(p, x, lu)
    for i in (0, 9, 40, p.size - 1):
        h = 1e-6 * max(1.0, abs(p[i]))
        out = []
        for sgn in (1, -1):
            q = p.copy()
            q[i] += sgn * h
            xq, luq = prob.solve(q, x)
            out.append(prob.functionals(q, xq, luq, gradient=False)[0])
        for key in ("cost", "vx", "vy", "rho", "amplitude"):
            fd = (out[0][key] - out[1][key]) / (2 * h)
            # central differences carry O(h^2) truncation and ~1e-12 Newton noise / h: 1e-6 of the scale
            scale = max(abs(fd), np.max(np.abs(grad[key])), 1e-300)
            assert abs(grad[key][i] - fd) <= 1e-6 * scale, (key, i, grad[key][i], fd)


def test_periodic_solution_matches_a_long_simulation_with_free_rotation(posture, paper):
    """The full chain (swimenv.model.integrate.simulate, RK4) with its joint angles forced onto phi(t) by
    exact computed torque; the heading and velocity are free. After the transient, its rotation rate and
    body-frame velocity must be the collocation's periodic solution."""
    prob = _problem(posture, "nonlinear", K=2)
    p = prob.join(np.vstack([paper.joint_phasor, 0.2 * paper.joint_phasor[::-1]]) * 1.2, 30.0)
    p[:-1] += 0.03 * np.random.default_rng(1).standard_normal(p.size - 1)
    x, _ = prob.solve(p)
    st = prob.state(p, x)
    assert abs(st.rho) > 1e-2  # it turns: the rotation is genuinely free
    ch = prob.chain
    ph, w = prob.split(p)
    torque = computed_torque(ch, prob.phi_eta, ph, w)

    y0 = np.concatenate([st.theta[0], st.dtheta[0], [0.0, 0.0], 0.9 * st.v[0]])[None]
    T = 2 * np.pi / w
    periods = 5
    traj = simulate(ch, y0, periods * T, dt=T / 800, torque=torque)
    n = ch.n
    last = traj.t >= (periods - 1) * T - 1e-12
    th, dth, v = (traj.y[last, 0, :n], traj.y[last, 0, n:2 * n], traj.y[last, 0, 2 * n + 2:])
    rate = dth.mean(axis=1)  # theta_dot_s has zero link mean, so this is alpha_dot
    heading = (th - posture.eta).mean(axis=1)
    wb = np.stack([np.cos(heading) * v[:, 0] + np.sin(heading) * v[:, 1],
                   -np.sin(heading) * v[:, 0] + np.cos(heading) * v[:, 1]], axis=1)  # body frame
    tau = (w * traj.t[last]) % (2 * np.pi)
    kk = np.fft.fftfreq(prob.M, 1.0 / prob.M)

    def interp(y):
        c = np.fft.fft(y) / prob.M
        return np.real(np.exp(1j * np.outer(tau, kk)) @ c)

    # the alpha offset is arbitrary: compare the rate and the velocity in the turning frame
    r_col = interp(x[:prob.M])
    alpha_col = np.cumsum(np.r_[0.0, np.diff(traj.t[last]) * 0.5 * (r_col[1:] + r_col[:-1])])
    off = np.mean(heading - alpha_col)
    wx_col, wy_col = interp(x[prob.M:2 * prob.M]), interp(x[2 * prob.M:])
    # body-frame velocity of the collocation relative to the heading the simulation measures
    wcol = np.stack([np.cos(off + alpha_col - heading) * wx_col - np.sin(off + alpha_col - heading) * wy_col,
                     np.sin(off + alpha_col - heading) * wx_col + np.cos(off + alpha_col - heading) * wy_col], axis=1)
    scale_v = np.max(np.abs(wb))
    # RK4 at 800 steps a period and a tracking error ~1e-6 rad: agreement to 1e-4 of the swing
    assert np.max(np.abs(rate - r_col)) <= 1e-4 * np.max(np.abs(r_col))
    assert np.max(np.abs(wb - wcol)) <= 1e-4 * scale_v


def test_steady_velocity_bilinear_returns_theorem1(posture, paper):
    """Theorem 1's model (eq. 3 with v held at its mean): the optimiser must return the paper's optimum,
    from the frequency-scaled start and from the large slow stroke (brief: 0.5 %; it agrees to ~1e-6)."""
    g = solve_nonlinear_gait(posture, "power", dynamics="bilinear", steady_velocity=True, amplitude_bound=10.0,
                             starts=("large-slow",))
    assert g.mean_cost == pytest.approx(paper.mean_cost, rel=1e-5)
    assert g.omega == pytest.approx(paper.omega, rel=1e-4)
    assert g.amplitude == pytest.approx(10.0, rel=1e-6)


def test_rules_amplitude_bound_gives_theorem1_yardstick(posture, paper):
    """The bilinear body's K = 1 yardstick: the bound carried by the rules (TaskRules.amplitude_bound = 10,
    the paper's ||theta_hat||^2 <= 10) is honoured like the argument, so Theorem 1's model returns the
    paper's optimum (same tolerances as above)."""
    g = solve_nonlinear_gait(posture, "power", dynamics="bilinear", steady_velocity=True,
                             rules=TaskRules(amplitude_bound=10.0), starts=("frequency-scaled",))
    assert g.amplitude_bound == 10.0
    assert g.mean_cost == pytest.approx(paper.mean_cost, rel=1e-5)
    assert g.omega == pytest.approx(paper.omega, rel=1e-4)
    assert g.amplitude == pytest.approx(10.0, rel=1e-6)


def test_default_rules_optimum_beats_every_known_gait(posture, default_optimum):
    g = default_optimum
    assert g.v_mean[0] == pytest.approx(-0.1, rel=1e-3) and abs(g.v_mean[1]) < 1e-6 and abs(g.rho) < 1e-6
    # known gaits at -100 mm/s under the same rules (issue 10): crude search 0.660 mW, residual PPO
    # 0.98 mW, amplitude+frequency-scaled paper gait 1.04 mW, frequency-scaled 1.36 mW
    assert g.mean_cost < 0.660e-3
    rules = TaskRules()
    assert g.peak_joint_angle <= rules.joint_limit + 1e-9
    # clearance is checked on a 2048-point grid: the optimiser's continuous minimum may dip between samples
    # by O(1e-9 m) only
    assert g.min_clearance >= rules.clearance_for(posture.body) * (1 - 1e-6)
    t = np.linspace(0.0, g.period, 400, endpoint=False)
    assert min_clearance(Chain(posture.body), g.theta(t)).min() >= rules.clearance_for(posture.body) * (1 - 1e-6)
    assert g.kkt_residual < KKT_TOLERANCE


def test_paper_bound_10_no_worse_than_crude_search(posture):
    g = solve_nonlinear_gait(posture, "power", starts=START, amplitude_bound=10.0)
    assert g.amplitude <= 10.0 * (1 + 1e-6)
    assert g.mean_cost <= 1.33e-3
    assert g.kkt_residual < KKT_TOLERANCE


def test_theta_methods_are_consistent(default_optimum):
    g = default_optimum
    t = np.linspace(0.0, g.period, 7)
    h = 1e-6
    fd = (g.theta(t + h) - g.theta(t - h)) / (2 * h)
    assert np.allclose(fd, g.dtheta(t), rtol=0, atol=1e-6 * np.abs(g.dtheta(t)).max())
    fd2 = (g.dtheta(t + h) - g.dtheta(t - h)) / (2 * h)
    assert np.allclose(fd2, g.ddtheta(t), rtol=0, atol=1e-5 * np.abs(g.ddtheta(t)).max())
    assert np.allclose(g.joint_angles(t), g.theta(t) @ Chain(BodyParams()).B, atol=1e-12)


def test_unreachable_target_and_unactuated_joints(posture):
    with pytest.raises(UnreachableTargetError, match="target_speed"):
        solve_nonlinear_gait(posture, "power", target_speed=-1.0, amplitude_bound=2.0, starts=START, max_iter=20)
    odd = make_posture("u", BodyParams(actuated="odd"), -0.1)
    with pytest.raises(GaitError, match="every joint actuated"):
        solve_nonlinear_gait(odd, "power")
