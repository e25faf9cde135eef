"""The shape rules as constraint rows (swimenv.gait.rule_rows): the KS aggregate's bounds and exact gradient, the
cover rows, and the aggregate first round of solve_gait_ipopt reaching the certified optimum.

The gait is the bending-rate K = 3 optimum of the Jellyfish (experiments/results/convergence_in_k.json), a
gait whose links come close to each other: its pairs reach the clearance rule.
"""

import json

import numpy as np
import pytest
from conftest import REPO

from swimenv.costs import get_cost
from swimenv.gait.ipopt_solver import KKT_TARGET, _Programme, solve_gait_ipopt
from swimenv.gait.periodic import PeriodicProblem
from swimenv.gait.rule_rows import _AggregateRules, _DenseRules
from swimenv.model import BodyParams, make_posture
from swimenv.model.chain import Chain
from swimenv.model.contact import TaskRules, segment_distances


@pytest.fixture(scope="module")
def bending_k3():
    post = make_posture("u")
    rec = json.loads((REPO / "experiments" / "results" / "convergence_in_k.json").read_text())
    row = [r for r in rec["cells"]["Jellyfish/bending_rate"]["rows"] if r["K"] == 3][0]
    ph = np.array([[complex(a, b) for a, b in r] for r in row["joint_phasors"]])
    prob = PeriodicProblem(Chain(post.body), post.eta, get_cost("power"), harmonics=3, points=49)
    prog = _Programme(prob, -0.1, TaskRules(), None, False, 128, omega_scale=row["omega"], cost_scale=1e-3)
    return prog, prob.join(ph, row["omega"]), ph


@pytest.mark.parametrize("rho", [50.0, 200.0])
def test_aggregate_is_a_conservative_soft_minimum(bending_k3, rho):
    """Each clearance row lies in [min_m g_m - log(M)/rho, min_m g_m] (the KS bounds), one row per pair and per
    joint side; the joint rows likewise against the joint angles' extremes."""
    prog, p, ph = bending_k3
    agg = _AggregateRules(prog, 256, rho)
    v, _ = agg.values(p, False)
    n_pairs = prog.pairs.shape[0]
    assert v.shape == (2 * prog.prob.l + n_pairs,) == (agg.n_rows,)
    dev = prog._phi_at(ph, agg.tau, 0)
    d = segment_distances(prog.chain, prog.prob.eta + dev @ prog.P_phi.T).d
    gmin = ((d - agg.c) / agg.lmean).min(axis=0)
    phi = prog.prob.phi_eta + dev
    jmin = np.concatenate([((agg.jl - phi) / prog.joint_limit).min(axis=0),
                           ((agg.jl + phi) / prog.joint_limit).min(axis=0)])
    for ks, true in ((v[2 * prog.prob.l:], gmin), (v[:2 * prog.prob.l], jmin)):
        assert np.all(ks <= true + 1e-14)
        assert np.all(ks >= true - np.log(256) / rho - 1e-14)
    assert gmin.min() < 0.05  # the gait's closest pair is near the rule: the rows are not all slack


def test_aggregate_gradient_matches_finite_differences(bending_k3):
    """The softmax-weighted gradient (envelope theorem through the closest points) against central differences
    along a random direction: relative error ~1e-8 measured (h = 1e-6; the distance is smooth away from
    crossings)."""
    prog, p, _ = bending_k3
    agg = _AggregateRules(prog, 256, 200.0)
    _, G = agg.values(p, True)
    dp = np.random.default_rng(0).standard_normal(p.size)
    dp[-1] = 0.0  # the rules do not depend on the frequency
    h = 1e-6
    fd = (agg.values(p + h * dp, False)[0] - agg.values(p - h * dp, False)[0]) / (2 * h)
    assert np.max(np.abs(fd - G @ dp)) <= 1e-6 * np.max(np.abs(G @ dp))
    assert np.all(G[:, -1] == 0.0)


def test_cover_rows_reach_every_pair_within_the_cover(bending_k3):
    """With ``cover_margin``, every pair whose distance comes within the cover of the rule has rows at its deepest
    instant (two either side), on top of the near-contact rows; without it, only the latter."""
    prog, p, ph = bending_k3
    near = _DenseRules(prog, 256, 0.3)
    near.select(p)
    cover = _DenseRules(prog, 256, 0.3, cover_margin=3.0)
    cover.select(p)
    dev = prog._phi_at(ph, cover.tau_c, 0)
    d = segment_distances(prog.chain, prog.prob.eta + dev @ prog.P_phi.T).d
    within = np.nonzero(d.min(axis=0) < cover.c + cover.cover_margin)[0]
    assert set(cover.c_pair.tolist()) == set(within.tolist())
    assert len(set(near.c_pair.tolist())) < within.size  # the cover reaches pairs the near rows leave out
    m = np.rint(cover.c_tau / (2 * np.pi) * 256).astype(int) % 256
    for c in within:
        deepest = int(np.argmin(d[:, c]))
        got = set(m[cover.c_pair == c].tolist())
        assert {(deepest + o) % 256 for o in range(-2, 3)} <= got


def test_aggregate_first_round_reaches_the_certified_optimum():
    """On a 6-link straight body: the aggregate first round (or two, at rising sharpness), then the exchange on the
    exact rows, returns the same certified K = 1 power optimum as the plain solve (cost within 1e-6 relative, KKT
    <= 1e-6)."""
    small = make_posture("straight", BodyParams(n_links=6), -0.1)
    kw = dict(harmonics=1, starts=("frequency-scaled",), restarts=0)
    ref = solve_gait_ipopt(small, "power", **kw)
    for rho, rounds in ((200.0, 2), ((200.0, 2000.0), 3)):
        agg = solve_gait_ipopt(small, "power", aggregate_rho=rho, **kw)
        assert ref.kkt_residual <= KKT_TARGET and agg.kkt_residual <= KKT_TARGET
        assert agg.admissible_2048.admissible
        assert agg.mean_cost == pytest.approx(ref.mean_cost, rel=1e-6)
        assert agg.rounds >= rounds  # the aggregate rounds and at least one exact round


def test_lean_rows_keep_each_near_pair_at_its_deepest_instants(bending_k3):
    """``lean=3``: a pair near contact keeps rows at its deepest instants (three either side) only: the same pairs
    as the full selection, with fewer rows (measured here: 233 -> 101 clearance rows, 13 pairs; at the K = 3 power
    gait from the aggregate rounds 1,118 -> 284)."""
    prog, p, ph = bending_k3
    full = _DenseRules(prog, 256, 0.6)
    full.select(p)
    lean = _DenseRules(prog, 256, 0.6, lean=3)
    lean.select(p)
    assert set(lean.c_pair.tolist()) == set(full.c_pair.tolist())
    assert lean.c_tau.size < 0.5 * full.c_tau.size
    dev = prog._phi_at(ph, lean.tau_c, 0)
    d = segment_distances(prog.chain, prog.prob.eta + dev @ prog.P_phi.T).d
    m = np.rint(lean.c_tau / (2 * np.pi) * 256).astype(int) % 256
    for c in set(lean.c_pair.tolist()):
        deepest = int(np.argmin(d[:, c]))
        got = set(m[lean.c_pair == c].tolist())
        assert {(deepest + o) % 256 for o in range(-3, 4)} <= got and len(got) <= 14
    np.testing.assert_array_equal(lean.j_tau, full.j_tau)  # the joint rows are unchanged
