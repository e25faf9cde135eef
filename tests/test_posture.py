"""Nominal postures, eq. (2): the paper's U posture and the straight chain."""

from __future__ import annotations

import numpy as np
import pytest

from swimenv.model import BodyParams, Chain, PostureError, make_posture, nominal_posture, straight_posture, u_posture

V_O = -0.1  # m/s, the paper's case study (swims to the left)


@pytest.fixture(scope="module")
def upost():
    return u_posture()


def test_u_posture_shape(upost):
    assert upost.name == "u"
    np.testing.assert_allclose(upost.eta, np.linspace(np.pi - 0.068, 0.068, 18), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(upost.velocity, [V_O, 0.0])
    assert upost.speed == V_O
    np.testing.assert_allclose(upost.joint_angles, (np.pi - 2 * 0.068) / 17, rtol=1e-12)


def test_u_posture_holds_eq2(upost):
    """(2) holds exactly by the mirror symmetry of the U (docs/physics.md §4): the residual is rounding only."""
    assert upost.relative_residual < 1e-10
    # recompute independently of the posture's own bookkeeping
    chain = Chain(upost.body)
    n = chain.n
    f = chain.fluid(upost.eta[None], np.zeros((1, n)), upost.velocity[None])
    resid = f.on_theta[0] + chain.spring_torque(upost.eta[None])[0]
    assert np.max(np.abs(resid)) < 1e-10 * np.max(np.abs(f.on_theta))
    # lateral force ~ 0 (symmetry): rounding of a sum of ~1e-4 N terms
    assert abs(upost.lateral_force) < 1e-12 * abs(upost.drag_force)
    assert abs(f.on_v[0, 1]) < 1e-12 * abs(f.on_v[0, 0])
    # drag on the body opposes the motion: the fluid pushes +x on a body moving -x
    assert upost.drag_force < 0 and f.on_v[0, 0] == pytest.approx(upost.drag_force, rel=1e-14)


def test_u_posture_coasts_without_input(upost):
    """At (eta, theta_dot = 0, v_o) with u = 0: no shape acceleration, only the deceleration of the drag."""
    chain = Chain(upost.body)
    n = chain.n
    ddth, dv = chain.accelerations(upost.eta[None], np.zeros((1, n)), upost.velocity[None], np.zeros((1, n - 1)))
    # theta_ddot = J^-1 * residual: compare to what the drag alone would cause without springs
    free, _ = Chain(upost.body.with_(joint_stiffness=np.zeros(n - 1))).accelerations(
        upost.eta[None], np.zeros((1, n)), upost.velocity[None])
    assert np.max(np.abs(ddth)) < 1e-10 * np.max(np.abs(free))
    assert np.max(np.abs(free)) > 1.0  # without springs the U would fold at > 1 rad/s^2
    np.testing.assert_allclose(dv[0], [-upost.drag_force / chain.mass, 0.0], rtol=1e-12, atol=1e-12 * abs(dv[0, 0]))


def test_u_posture_stiffness(upost):
    k = upost.joint_stiffness
    assert k.shape == (17,)
    np.testing.assert_array_equal(upost.body.joint_stiffness, k)
    assert np.all(k > 0)
    assert np.all((k > 1e-8) & (k < 5e-7))  # docs/physics.md §4: about 2e-8 ... 2e-7 N m/rad
    assert np.argmin(k) == 8  # joint 9 of 17, the centre
    # mirror symmetric springs
    np.testing.assert_allclose(k, k[::-1], rtol=1e-9)
    # drag coefficient a_1 = drag / |v| ~ 0.0239 N s/m (docs/physics.md §4), to 1 %
    a1 = abs(upost.drag_force) / abs(V_O)
    assert a1 == pytest.approx(0.0239, rel=0.01)


def test_stiffness_scales_with_speed(upost):
    """Drag is linear in v, so the springs that hold the U scale linearly with the speed."""
    faster = u_posture(speed=2 * V_O)
    np.testing.assert_allclose(faster.joint_stiffness, 2 * upost.joint_stiffness, rtol=1e-10)
    assert faster.drag_force == pytest.approx(2 * upost.drag_force, rel=1e-12)


def test_u_posture_opposite_speed_is_refused():
    """Swimming arms-first (+x) the drag would open the U: only negative springs would hold it.
    Checked: all 17 K_J come out negative there (min about -1.96e-7 N m/rad)."""
    with pytest.raises(PostureError, match="negative"):
        u_posture(speed=+0.1)
    assert issubclass(PostureError, ValueError)


@pytest.mark.parametrize("speed", [-0.1, 0.1, -0.37, 1e-4, 0.0])
def test_straight_posture_needs_no_springs(speed):
    s = straight_posture(speed=speed)
    assert s.name == "straight"
    assert np.all(s.joint_stiffness == 0)
    assert s.torque_residual == 0.0
    assert s.lateral_force == 0.0
    # tangential drag only: c_t * v summed over links
    b = s.body
    assert s.drag_force == pytest.approx(b.c_tangential.sum() * speed, rel=1e-12, abs=1e-300)


def test_u_posture_on_other_bodies():
    # Observed: with the fixed end angle 0.068 rad the U is held by positive springs for n = 3 and
    # n >= 18 but not for 4 <= n <= 12 (inner joints would need negative K_J); not a paper claim.
    with pytest.raises(PostureError):
        u_posture(BodyParams(n_links=6))
    for n in (3, 24, 30):
        p = u_posture(BodyParams(n_links=n))
        assert p.relative_residual < 1e-10
        assert np.all(p.joint_stiffness > 0)


def test_make_posture_and_errors():
    assert make_posture("U").name == "u"
    assert make_posture("straight").name == "straight"
    with pytest.raises(ValueError, match="posture"):
        make_posture("zigzag")
    with pytest.raises(ValueError, match="speed"):
        u_posture(speed=np.nan)
    with pytest.raises(ValueError, match="end_angle"):
        u_posture(end_angle=2.0)
    with pytest.raises(ValueError, match="end_angle"):
        u_posture(end_angle=0.0)
    with pytest.raises(ValueError, match="eta"):
        nominal_posture(np.zeros(5), -0.1, BodyParams(n_links=6))
    with pytest.raises(ValueError, match="eta"):
        nominal_posture(np.array([0.0, np.nan, 0.0]), -0.1)


def test_custom_posture_with_a_straight_joint_that_needs_torque_is_refused():
    # an L shape: a straight joint (0 rad) inside a bent body would need a torque no spring provides
    eta = np.array([0.0, 0.0, 0.0, 0.8, 1.6, 2.4])
    with pytest.raises(PostureError):
        nominal_posture(eta, -0.1, BodyParams(n_links=6))
