"""BodyParams and parse_actuated: the appendix's defaults and input validation."""

from __future__ import annotations

import numpy as np
import pytest

from swimenv.model import BodyParams, parse_actuated


def test_leech_defaults_follow_the_appendix():
    b = BodyParams()
    n, m, ell = 18, 1.1e-3, 0.1073
    assert b.n_links == n and b.n_joints == n - 1 and b.n_actuated == n - 1
    # Exact arithmetic of the appendix (docs/physics.md §3.4: l_i is the half-length); rtol 1e-15 is
    # a few ulps, the only error being float rounding of the same formulas.
    np.testing.assert_allclose(b.link_masses, m / n, rtol=1e-15)
    np.testing.assert_allclose(b.half_lengths, ell / (2 * n), rtol=1e-15)
    np.testing.assert_allclose(b.c_normal, 0.8 * ell / (2 * n), rtol=1e-15)
    np.testing.assert_allclose(b.c_tangential, 0.1 * ell / (2 * n), rtol=1e-15)
    np.testing.assert_allclose(b.inertias, (m / n) * (ell / (2 * n)) ** 2 / 3, rtol=1e-15)
    assert np.all(b.joint_damping == 0) and np.all(b.joint_stiffness == 0)
    assert b.actuated == tuple(range(n - 1))
    assert b.total_mass == pytest.approx(m, rel=1e-14)
    assert b.total_length == pytest.approx(ell, rel=1e-14)


def test_arrays_are_read_only_and_totals_follow_per_link_values():
    b = BodyParams(n_links=3, link_masses=[1.0, 2.0, 3.0], half_lengths=[0.1, 0.2, 0.3])
    assert b.total_mass == pytest.approx(6.0) and b.total_length == pytest.approx(1.2)
    with pytest.raises(ValueError):
        b.link_masses[0] = 5.0  # read-only array
    # with_ revalidates
    with pytest.raises(ValueError, match="link_masses"):
        b.with_(link_masses=[1.0, -2.0, 3.0])
    assert b.with_(joint_stiffness=[1.0, 2.0]).cache_key() != b.cache_key()
    assert BodyParams(n_links=3).cache_key() == BodyParams(n_links=3).cache_key()


@pytest.mark.parametrize("n", [1, 0, -3, 2.5, True, "18"])
def test_bad_n_links(n):
    with pytest.raises(ValueError, match="n_links"):
        BodyParams(n_links=n)


@pytest.mark.parametrize("field", ["link_masses", "half_lengths", "c_normal", "c_tangential", "inertias"])
@pytest.mark.parametrize("bad", [0.0, -1e-3, np.nan, np.inf])
def test_positive_per_link_fields_rejected(field, bad):
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: bad})
    arr = np.full(4, 1e-3)
    arr[2] = bad
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: arr})


@pytest.mark.parametrize("field", ["total_mass", "total_length"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_bad_totals(field, bad):
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: bad})


@pytest.mark.parametrize("field,size", [("joint_damping", 3), ("joint_stiffness", 3)])
def test_joint_fields_allow_zero_but_not_negative(field, size):
    BodyParams(n_links=4, **{field: np.zeros(size)})
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: [0.0, -1e-9, 0.0]})
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: [0.0, np.nan, 0.0]})


@pytest.mark.parametrize("field,shape", [
    ("link_masses", (3,)), ("link_masses", (5,)), ("half_lengths", (4, 1)), ("c_normal", (2, 2)),
    ("c_tangential", (3,)), ("inertias", (1,)), ("joint_damping", (4,)), ("joint_stiffness", (2,)),
])
def test_wrong_shapes_name_the_field(field, shape):
    with pytest.raises(ValueError, match=field):
        BodyParams(n_links=4, **{field: np.ones(shape) * 1e-3})


def test_parse_actuated_keywords():
    assert parse_actuated(None, 5) == (0, 1, 2, 3)
    assert parse_actuated("all", 5) == (0, 1, 2, 3)
    assert parse_actuated(" ALL ", 5) == (0, 1, 2, 3)
    assert parse_actuated("odd", 6) == (0, 2, 4)  # 1-based joints 1, 3, 5
    assert parse_actuated("even", 6) == (1, 3)  # 1-based joints 2, 4
    assert parse_actuated("1,5, 3", 6) == (0, 2, 4)  # 1-based, sorted
    assert parse_actuated([4, 0, 0], 6) == (0, 4)  # 0-based, deduplicated
    assert BodyParams(n_links=18, actuated="odd").n_actuated == 9


@pytest.mark.parametrize("spec", ["", "0", "6", "1,99", "foo", [], [5], [-1], "even"])
def test_parse_actuated_rejects(spec):
    # n_links = 6 has joints 1..5 (1-based) / 0..4 (0-based); "even" is fine there, so use n=2
    n = 2 if spec == "even" else 6
    with pytest.raises(ValueError, match="actuated"):
        parse_actuated(spec, n)
    with pytest.raises(ValueError, match="actuated"):
        BodyParams(n_links=n, actuated=spec)
