"""IPOPT on the collocation programme (swimenv.gait.ipopt_solver): KKT points, admissibility, the SLSQP
optimum reproduced, and an independent simulation of a returned optimum.

The solves share module fixtures (nonlinear Jellyfish power at -0.1 m/s, K = 1 from the
frequency-scaled start: ~40 s on a shared core). The K = 2 solve (continuation from K = 1) takes ~6 min
on the shared machine: its tests run with SWIMENV_SLOW=1.
"""

import os

import numpy as np
import pytest
from forced_gait import computed_torque

from swimenv.gait.ipopt_solver import KKT_TARGET, admissibility, solve_gait_ipopt
from swimenv.gait.lemma import GaitError
from swimenv.model import BodyParams, make_posture, simulate
from swimenv.model.contact import TaskRules, min_clearance

# experiments/results/nonlinear_optimum.json: SLSQP's K = 1 optimum (KKT 3.2e-6), the rules' defaults
SLSQP_K1_COST = 0.6512e-3  # W (0.6512 mW, 4 digits as published)
SLSQP_K1_OMEGA = 25.03  # rad/s


@pytest.fixture(scope="module")
def posture():
    return make_posture("u", BodyParams(), -0.1)


@pytest.fixture(scope="module")
def k1(posture):
    return solve_gait_ipopt(posture, "power", harmonics=1, starts=("frequency-scaled",))


@pytest.fixture(scope="module")
def k2(posture, k1):
    return solve_gait_ipopt(posture, "power", harmonics=2, initial=[k1], perturbed_starts=0)


SLOW = pytest.mark.skipif(not os.environ.get("SWIMENV_SLOW"), reason="K = 2 solve (~6 min): SWIMENV_SLOW=1")


@pytest.mark.parametrize("which", ["k1", pytest.param("k2", marks=SLOW)])
def test_kkt_point_and_admissible(request, posture, which):
    sol = request.getfixturevalue(which)
    g = sol.gait
    assert sol.kkt_residual <= KKT_TARGET, sol.kkt_residual
    assert sol.dual_infeasibility <= 1e-8 and sol.complementarity <= 1e-8
    assert g.v_mean[0] == pytest.approx(-0.1, rel=1e-9)  # the speed constraint (IPOPT constr_viol_tol 1e-12)
    rules = TaskRules()
    c = rules.clearance_for(posture.body)
    for samples in (400, 2048, 4001):  # 4001: instants the solver never used
        a = admissibility(posture, g.joint_phasors, rules, samples)
        assert a.admissible, (samples, a)
    # the optimum sits on the clearance rule: the margin the rows carry is small
    assert g.min_clearance == pytest.approx(c, rel=1e-3)
    assert sol.rule_margin < 1e-3
    assert sol.converged


def test_k1_agrees_with_slsqp(k1):
    """SLSQP's K = 1 optimum (0.6512 mW at omega 25.03): published to 4 digits, so 1e-4 relative; IPOPT's
    rows carry a margin s <= 1e-3 on the clearance, which moves the cost by less than that (measured
    1e-5 between s = 1e-9 and s = 1.6e-4)."""
    assert k1.mean_cost == pytest.approx(SLSQP_K1_COST, rel=1.5e-4)
    assert k1.omega == pytest.approx(SLSQP_K1_OMEGA, rel=2e-3)
    assert k1.gait.peak_joint_angle < TaskRules().joint_limit


@SLOW
def test_k2_no_worse_than_k1(k1, k2):
    """The K = 2 search contains K = 1's optimum and starts there: issue 17's 0.566 mW at omega 24.3."""
    assert k2.mean_cost <= k1.mean_cost * (1 + 1e-9)
    assert k2.mean_cost == pytest.approx(0.566e-3, rel=5e-3)


def test_speed_multiplier_matches_finite_difference(posture, k1):
    """dC*/dv_target from the multiplier against a re-solve at -0.101 m/s (continuation from the optimum):
    the difference quotient carries O(dv) curvature, ~1 % at dv = 1 %."""
    v2 = -0.101
    p2 = make_posture("u", BodyParams(), v2)
    s2 = solve_gait_ipopt(p2, "power", target_speed=v2, initial=[("K=1 optimum", k1.gait.joint_phasors,
                                                                  k1.omega * v2 / -0.1)])
    fd = (s2.mean_cost - k1.mean_cost) / (v2 - (-0.1))
    assert k1.speed_multiplier < 0  # faster in -x costs more
    assert k1.speed_multiplier == pytest.approx(fd, rel=2e-2)


@pytest.mark.parametrize("which", ["k1", pytest.param("k2", marks=SLOW)])
def test_independent_simulation_of_the_optimum(request, posture, which):
    """The full chain integrated by the env's RK4 (swimenv.model.simulate) with its joints forced onto the
    optimum's phi(t) by computed torque; heading and velocity free. Over the fifth period, its mean v_x
    and its mean input power theta_dot^T B_a u must be the optimiser's."""
    g = request.getfixturevalue(which).gait
    from swimenv.model import Chain

    ch = Chain(posture.body)
    torque = computed_torque(ch, g.phi_eta, g.joint_phasors, g.omega)

    th0, dth0 = g.theta(0.0)[0], g.dtheta(0.0)[0]
    y0 = np.concatenate([th0, dth0, [0.0, 0.0], g.velocity(0.0)[0]])[None]
    T = g.period
    periods, steps = 5, 800
    traj = simulate(ch, y0, periods * T, dt=T / steps, torque=torque)
    n = ch.n
    last = traj.t >= (periods - 1) * T - 1e-12
    yl = traj.y[last, 0]
    vx = yl[:-1, 2 * n + 2].mean()  # equispaced samples over one period (the end point dropped)
    u = np.concatenate([torque(t, yl[i:i + 1]) for i, t in enumerate(traj.t[last][:-1])])
    power = np.mean(np.sum((yl[:-1, n:2 * n] @ ch.B_act) * u, axis=1))
    # RK4 at 800 steps a period, tracking error ~1e-6 rad: 1e-3 of the speed and of the power
    assert vx == pytest.approx(g.v_mean[0], rel=1e-3)
    assert power == pytest.approx(g.mean_cost, rel=1e-3)
    # and the simulated body keeps the rules (env's geometry) over that period
    assert min_clearance(ch, yl[:, :n]).min() >= TaskRules().clearance_for(posture.body) * (1 - 1e-3)


def test_frequency_bounds(posture, k1):
    """``omega_bounds=(w, w)``: the least-cost gait at a fixed frequency. At w = omega* it is the free
    optimum; on either side it costs more, by the same second-order amount to O(dw^3) (C(w* +- dw) - C* =
    C2 dw^2 / 2 +- C3 dw^3 / 6 with C2, C3 the derivatives in w: the two sides agree to about dw / w* = 10 %
    here), and the bound counts as an active constraint, so each is a certified KKT point."""
    w0 = k1.omega
    start = [("K=1 optimum", k1.gait.joint_phasors, w0)]
    at = solve_gait_ipopt(posture, "power", initial=start, omega_bounds=(w0, w0))
    assert at.mean_cost == pytest.approx(k1.mean_cost, rel=1e-7) and at.omega == w0
    rise = []
    for w in (0.9 * w0, 1.1 * w0):
        s = solve_gait_ipopt(posture, "power", initial=start, omega_bounds=(w, w))
        assert s.omega == pytest.approx(w, rel=1e-12)
        assert s.kkt_residual <= KKT_TARGET and s.admissible_2048.admissible
        rise.append(s.mean_cost - k1.mean_cost)
    assert min(rise) > 0
    assert rise[0] == pytest.approx(rise[1], rel=0.35)
    with pytest.raises(ValueError, match="omega_bounds"):
        solve_gait_ipopt(posture, "power", omega_bounds=(30.0, 20.0))


def test_restart_from_an_uncertified_end(posture, k1):
    """An end stopped by ``max_iter`` is solved again from itself (``restarts``): from a start 3 % off in
    amplitude and 5 % in frequency, 30 iterations a round stopped at KKT 3e-2 with ``restarts=0`` in one
    measurement (and certified in another run: the iterates depend on the BLAS threads), and one restart
    from that end reached the K = 1 optimum at 9.7e-8. Whichever the first solve does, ``restarts=1``
    must return a certified point at the optimum's cost (1e-7), and it restarts exactly when the
    first solve stopped uncertified (its start's name and its two recorded ends say so)."""
    start = [("near the optimum", 1.03 * k1.gait.joint_phasors, 0.95 * k1.omega)]
    stopped = solve_gait_ipopt(posture, "power", initial=start, max_iter=30, restarts=0)
    again = solve_gait_ipopt(posture, "power", initial=start, max_iter=30, restarts=1)
    assert again.kkt_residual <= KKT_TARGET and again.admissible_2048.admissible
    assert again.mean_cost == pytest.approx(k1.mean_cost, rel=1e-7)
    if stopped.kkt_residual > KKT_TARGET:
        assert "end (KKT" in again.start and len(again.starts) == 2
    else:
        assert again.start == stopped.start and len(again.starts) == 1


def test_bad_input(posture):
    with pytest.raises(ValueError, match="harmonics"):
        solve_gait_ipopt(posture, "power", harmonics=0)
    with pytest.raises(ValueError, match="amplitude_bound"):
        solve_gait_ipopt(posture, "power", amplitude_bound=-1.0)
    with pytest.raises(ValueError, match="restarts"):
        solve_gait_ipopt(posture, "power", restarts=-1)
    with pytest.raises(ValueError, match="unknown starts"):
        solve_gait_ipopt(posture, "power", starts=("sideways",))
    with pytest.raises(ValueError, match="mu_strategy must be 'adaptive' or 'monotone'"):
        solve_gait_ipopt(posture, "power", mu_strategy="probing")
    for bad in ({"theta_max_fact": [0.1]}, {3: 0.1}, {"max_soc": True}, [("tol", 1e-8)]):
        with pytest.raises(ValueError, match="ipopt_options must be a dict"):
            solve_gait_ipopt(posture, "power", ipopt_options=bad)
    for bad in (0.0, -5.0, np.inf, (), (200.0, -1.0), "200", True):
        with pytest.raises(ValueError, match="aggregate_rho must be > 0, a sequence"):
            solve_gait_ipopt(posture, "power", aggregate_rho=bad)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="lean_rows must be an integer >= 0"):
            solve_gait_ipopt(posture, "power", lean_rows=bad)
    with pytest.raises(ValueError, match="cover_margin must be >= 0"):
        solve_gait_ipopt(posture, "power", cover_margin=-1.0)
    with pytest.raises(GaitError):
        solve_gait_ipopt(make_posture("u", BodyParams(actuated="odd"), -0.1), "power")
    with pytest.raises(ValueError, match="amplitude_bound"):
        TaskRules(amplitude_bound=0.0)
    assert TaskRules(amplitude_bound=10).amplitude_bound == 10.0 and TaskRules().amplitude_bound is None


def test_broken_rules_get_rows_at_their_deepest_instants_only(posture):
    """After a round that ended folded, :meth:`_DenseRules.add_broken` constrains each broken pair (and joint side)
    at the deepest local minima in time of its distance (at most two, with two instants either side), not at every
    instant that breaks the rule: the latter put 18,638 rows into a K = 3 power solve and made each IPOPT
    iteration 34x slower. Here the K = 1 optimum's stroke x 1.3 breaks 50 pairs at 2,016 of their instants and
    joints at some instants; measured: 392 clearance rows."""
    import json

    from swimenv.costs import get_cost
    from swimenv.gait.ipopt_solver import _DenseRules, _Programme
    from swimenv.gait.periodic import PeriodicProblem
    from swimenv.model.chain import Chain
    from swimenv.model.contact import segment_distances

    from conftest import REPO

    rec = json.loads((REPO / "experiments" / "results" / "convergence_in_k.json").read_text())
    row = [r for r in rec["cells"]["Jellyfish/power"]["rows"] if r["K"] == 1][0]
    ph = 1.3 * np.array([[complex(a, b) for a, b in r] for r in row["joint_phasors"]])  # a stroke that folds
    prob = PeriodicProblem(Chain(posture.body), posture.eta, get_cost("power"), harmonics=1, points=25)
    prog = _Programme(prob, -0.1, TaskRules(joint_limit=2.0), None, False, 128, omega_scale=row["omega"],
                      cost_scale=1e-3)
    rows = _DenseRules(prog, 256, 0.3)
    rows.add_broken(prob.join(ph, row["omega"]))
    dev = rows.phi_dev(ph, rows.tau_c)
    d = segment_distances(prog.chain, prob.eta + dev @ prog.P_phi.T).d  # (256 instants, pairs)
    m = np.rint(rows.c_tau / (2 * np.pi) * 256).astype(int) % 256
    for q, bound, inst, col, most in ((d, rows.c, m, rows.c_pair, 10),
                                      (-np.abs(prob.phi_eta + dev), -rows.jl,
                                       np.rint(rows.j_tau / (2 * np.pi) * 256).astype(int) % 256, rows.j_idx, 20)):
        below = q < bound
        broken = np.nonzero(below.any(axis=0))[0]
        assert below.sum() > 50 and broken.size >= 2  # broken over whole intervals
        centres = {}
        for mm, cc in zip(inst.tolist(), col.tolist()):
            centres.setdefault(cc, set()).add(mm)
        assert set(centres) == set(broken.tolist())  # every broken column, and only those, has rows
        for cc, ms in centres.items():
            deepest = int(np.argmin(q[:, cc]))
            assert {(deepest + o) % 256 for o in range(-2, 3)} <= ms  # the deepest instant, with its neighbours
            assert len(ms) <= most  # two minima x five instants (a joint: on either side)
        assert inst.size < below.sum()
    assert 300 < rows.c_tau.size < 500  # measured 392, against 2,016 broken instants


def test_mu_strategy_and_ipopt_options_reach_ipopt():
    """On a 6-link straight body (~1 s a solve): ``ipopt_options`` overrides the solver's own iteration limit (two
    iterations a round end nowhere admissible), and
    the monotone barrier from a small ``mu_init`` reaches the same certified K = 1 optimum as the adaptive one."""
    small = make_posture("straight", BodyParams(n_links=6), -0.1)
    kw = dict(harmonics=1, starts=("frequency-scaled",), restarts=0)
    ref = solve_gait_ipopt(small, "power", **kw)
    assert ref.kkt_residual <= KKT_TARGET and ref.iterations > 10
    from swimenv.gait.nonlinear import UnreachableTargetError

    with pytest.raises(UnreachableTargetError):  # two iterations a round end nowhere admissible
        solve_gait_ipopt(small, "power", ipopt_options={"max_iter": 2}, **kw)
    mono = solve_gait_ipopt(small, "power", mu_strategy="monotone", mu_init=1e-6, **kw)
    assert mono.kkt_residual <= KKT_TARGET
    assert mono.mean_cost == pytest.approx(ref.mean_cost, rel=1e-6) and mono.omega == pytest.approx(ref.omega, rel=1e-5)
