"""The task's shape rules (swimenv.model.contact): segment distances checked against brute force,
known geometry, invariances, and the envelope-theorem gradient against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swimenv.model.body import BodyParams
from swimenv.model.chain import Chain
from swimenv.model.contact import (TaskRules, _closest, default_contact_clearance, max_joint_angle, min_clearance,
                                   non_adjacent_pairs, segment_distances)
from swimenv.model.posture import make_posture


@pytest.fixture(scope="module")
def chain():
    return Chain(BodyParams())


def _brute(p0, p1, q0, q1, m=801):
    s = np.linspace(0, 1, m)
    P = p0[None] + s[:, None] * (p1 - p0)[None]
    Q = q0[None] + s[:, None] * (q1 - q0)[None]
    return np.sqrt(((P[:, None] - Q[None]) ** 2).sum(-1)).min()


def test_closest_points_against_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p0, p1, q0, q1 = rng.normal(size=(4, 2))
        d, s, t = _closest(p0[0], p0[1], *(p1 - p0), q0[0], q0[1], *(q1 - q0))
        # a grid of 801 points per segment resolves the distance to (step)^2-order, << 1e-3
        assert d <= _brute(p0, p1, q0, q1) + 1e-12
        assert d == pytest.approx(_brute(p0, p1, q0, q1), abs=2e-3 * np.linalg.norm(p1 - p0 + q1 - q0))
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        # the returned parameters realise the distance
        gap = p0 + s * (p1 - p0) - q0 - t * (q1 - q0)
        assert np.hypot(*gap) == pytest.approx(d, rel=1e-12, abs=1e-15)


def test_known_geometry_parallel_and_crossing():
    f = np.float64
    # parallel unit segments 0.3 apart, overlapping: distance 0.3
    d, _, _ = _closest(*map(f, (0.0, 0.0, 1.0, 0.0, 0.5, 0.3, 1.0, 0.0)))
    assert d == pytest.approx(0.3, abs=1e-15)
    # crossing segments: distance 0
    d, s, t = _closest(*map(f, (-1.0, 0.0, 2.0, 0.0, 0.0, -1.0, 0.0, 2.0)))
    assert d == pytest.approx(0.0, abs=1e-15) and s == pytest.approx(0.5) and t == pytest.approx(0.5)
    # collinear, end to end with a gap of 0.25
    d, s, t = _closest(*map(f, (0.0, 0.0, 1.0, 0.0, 1.25, 0.0, 1.0, 0.0)))
    assert d == pytest.approx(0.25, abs=1e-15) and s == 1.0 and t == 0.0


def test_pairs_and_straight_chain(chain):
    n = chain.n
    pairs = non_adjacent_pairs(n)
    assert len(pairs) == (n - 1) * (n - 2) // 2 and np.all(pairs[:, 1] >= pairs[:, 0] + 2)
    # straight chain: the closest non-adjacent links are i, i + 2, one link length (2 l) apart
    straight = np.zeros(n)
    two_l = 2 * chain.l_i[0]
    assert min_clearance(chain, straight)[0] == pytest.approx(two_l, rel=1e-12)
    assert max_joint_angle(chain, straight)[0] == 0.0


def test_u_posture_is_admissible_and_a_folded_body_is_not(chain):
    post = make_posture("u", BodyParams(), -0.1)
    c = default_contact_clearance(BodyParams())
    assert c == pytest.approx(0.1073 / 36, rel=1e-9)  # half a link length, 2.98 mm
    # the U curves gently: the closest non-adjacent links are neighbours-but-one, ~ one link length
    # (2 c) apart, well clear of the rule
    assert min_clearance(chain, post.eta)[0] == pytest.approx(2 * c, rel=1e-3)
    # a hairpin: the second half folded back onto the first -> links overlap (distance ~ 0)
    theta = np.where(np.arange(chain.n) < chain.n // 2, 0.0, math.pi)
    assert min_clearance(chain, theta)[0] < 1e-12


def test_invariance_rotation_and_relabelling(chain):
    rng = np.random.default_rng(1)
    theta = rng.normal(scale=0.8, size=(16, chain.n))
    d0 = min_clearance(chain, theta)
    # a rigid rotation of the whole body
    assert np.allclose(min_clearance(chain, theta + 0.7), d0, rtol=1e-12, atol=1e-15)
    # head-tail relabelling (uniform links): reverse the link order and turn every link by pi
    assert np.allclose(min_clearance(chain, theta[:, ::-1] + math.pi), d0, rtol=1e-12, atol=1e-15)


def test_envelope_gradient_matches_finite_differences(chain):
    """d d_ij / d theta from the returned (s, t) at fixed parameters (envelope theorem) equals the
    central difference of the distance itself where the closest points are unique."""
    rng = np.random.default_rng(2)
    theta = make_posture("u", BodyParams(), -0.1).eta + rng.normal(scale=0.3, size=chain.n)
    sd = segment_distances(chain, theta)
    k = int(np.argmin(sd.d[0]))
    i, j = sd.pairs[k]
    s, t = sd.s[0, k], sd.t[0, k]

    def gap(th):
        xs, ys = chain.joint_positions(th[None])
        p = np.array([xs[0, i] + s * (xs[0, i + 1] - xs[0, i]), ys[0, i] + s * (ys[0, i + 1] - ys[0, i])])
        q = np.array([xs[0, j] + t * (xs[0, j + 1] - xs[0, j]), ys[0, j] + t * (ys[0, j + 1] - ys[0, j])])
        return np.hypot(*(p - q))

    h = 1e-6
    for m in range(chain.n):
        e = np.zeros(chain.n)
        e[m] = h
        fd_true = (segment_distances(chain, theta + e).d[0, k] - segment_distances(chain, theta - e).d[0, k]) / (2 * h)
        fd_fixed = (gap(theta + e) - gap(theta - e)) / (2 * h)
        # central differences are accurate to O(h^2 * d''') ~ 1e-12 m/rad here; 1e-8 absorbs rounding
        assert fd_fixed == pytest.approx(fd_true, abs=1e-8)


def test_rules_validation():
    assert TaskRules().clearance_for(BodyParams()) == pytest.approx(default_contact_clearance(BodyParams()))
    assert TaskRules(contact_clearance=0.0).clearance_for(BodyParams()) == 0.0
    with pytest.raises(ValueError, match="joint_limit"):
        TaskRules(joint_limit=4.0)
    with pytest.raises(ValueError, match="contact_clearance"):
        TaskRules(contact_clearance=-1e-3)
    with pytest.raises(ValueError, match="theta"):
        segment_distances(Chain(BodyParams()), np.zeros(5))
