"""Lemma 2 (min q*Xq s.t. q*Yq = 1) against brute-force minimisation on small Hermitian pairs."""

import numpy as np
import pytest
from scipy.optimize import minimize

from swimenv.gait.lemma import (
    GaitError,
    InfeasibleConstraintError,
    UnboundedObjectiveError,
    lemma2,
)


def _herm(rng, l, definite=None):
    A = rng.standard_normal((l, l)) + 1j * rng.standard_normal((l, l))
    H = 0.5 * (A + A.conj().T)
    if definite == "pos":
        H = A @ A.conj().T + 0.1 * np.eye(l)
    return H


def _unitary(rng, l):
    Q, _ = np.linalg.qr(rng.standard_normal((l, l)) + 1j * rng.standard_normal((l, l)))
    return Q


def _brute_force(X, Y, rng, starts=12):
    """min of the Rayleigh-like ratio q*Xq / q*Yq over q*Yq > 0 by multi-start local search."""
    l = X.shape[0]

    def ratio(x):
        q = x[:l] + 1j * x[l:]
        y = np.real(q.conj() @ Y @ q)
        if y <= 1e-12 * np.real(q.conj() @ q):
            return 1e12
        return np.real(q.conj() @ X @ q) / y

    best = np.inf
    for _ in range(starts):
        x0 = rng.standard_normal(2 * l)
        if ratio(x0) >= 1e12:
            continue
        res = minimize(ratio, x0, method="BFGS", options={"gtol": 1e-10})
        best = min(best, res.fun)
    return best


def _null_cone_min(X, Y, rng, starts=10):
    """min q*Xq / |q|^2 over the null cone q*Yq = 0 (negative => objective unbounded, Finsler)."""
    l = X.shape[0]

    def split(x):
        return x[:l] + 1j * x[l:]

    def f(x):
        q = split(x)
        return np.real(q.conj() @ X @ q) / np.real(q.conj() @ q)

    def g(x):
        q = split(x)
        return np.real(q.conj() @ Y @ q) / np.real(q.conj() @ q)

    best = np.inf
    for _ in range(starts):
        res = minimize(f, rng.standard_normal(2 * l), method="SLSQP", constraints=[{"type": "eq", "fun": g}],
                       options={"ftol": 1e-12, "maxiter": 500})
        if res.success and abs(g(res.x)) < 1e-8:
            best = min(best, res.fun)
    return best


def _assert_optimal(X, Y, res):
    q = res.q
    assert np.real(q.conj() @ Y @ q) == pytest.approx(1.0, rel=1e-9)
    assert res.objective == pytest.approx(res.lam, rel=1e-7, abs=1e-9)
    # X - lam Y >= 0, and no larger lambda keeps it semidefinite.
    scale = np.abs(np.linalg.eigvalsh(X)).max() + abs(res.lam) * np.abs(np.linalg.eigvalsh(Y)).max()
    assert np.linalg.eigvalsh(X - res.lam * Y)[0] >= -1e-8 * scale
    assert np.linalg.eigvalsh(X - (res.lam + 1e-4 * (1 + abs(res.lam))) * Y)[0] < 0


@pytest.mark.parametrize("seed", range(12))
def test_lemma2_matches_brute_force_positive_definite_X(seed):
    rng = np.random.default_rng(seed)
    l = 2 + seed % 3
    X = _herm(rng, l, "pos")
    Y = _herm(rng, l)
    if np.linalg.eigvalsh(Y)[-1] <= 0:
        Y = -Y
    res = lemma2(X, Y)
    _assert_optimal(X, Y, res)
    assert res.lam == pytest.approx(_brute_force(X, Y, rng), rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("seed", range(12))
def test_lemma2_indefinite_X_bounded_or_unbounded(seed):
    """Indefinite X: either Lemma 2 returns the brute-force minimum, or it says unbounded and the
    brute force finds arbitrarily negative values."""
    rng = np.random.default_rng(100 + seed)
    l = 2 + seed % 3
    # X = X0 + c Y with X0 > 0 is bounded (lambda = c + ...) and indefinite for suitable c.
    Y = _herm(rng, l)
    if np.linalg.eigvalsh(Y)[-1] <= 0:
        Y = -Y
    if seed % 2 == 0:
        X = _herm(rng, l, "pos") - 3.0 * Y
    else:
        X = _herm(rng, l)
    try:
        res = lemma2(X, Y)
    except UnboundedObjectiveError:
        assert _null_cone_min(X, Y, rng) < -1e-6
        return
    assert _null_cone_min(X, Y, rng) > -1e-9
    _assert_optimal(X, Y, res)
    assert res.lam == pytest.approx(_brute_force(X, Y, rng), rel=1e-6, abs=1e-8)


def test_lemma2_indefinite_X_example_is_exercised():
    rng = np.random.default_rng(7)
    Y = np.diag([1.0, -1.0, 0.5])
    X0 = _herm(rng, 3, "pos")
    X = X0 - 2.0 * Y
    w = np.linalg.eigvalsh(X)
    assert w[0] < 0 < w[-1]
    res = lemma2(X, Y)
    _assert_optimal(X, Y, res)
    assert res.lam == pytest.approx(_brute_force(X, Y, rng), rel=1e-6)


def test_infeasible_when_Y_negative_semidefinite():
    rng = np.random.default_rng(3)
    X = _herm(rng, 3, "pos")
    Y = -_herm(rng, 3, "pos")
    with pytest.raises(InfeasibleConstraintError, match="largest eigenvalue of Y"):
        lemma2(X, Y)
    with pytest.raises(InfeasibleConstraintError):
        lemma2(X, np.zeros((3, 3)))
    assert issubclass(InfeasibleConstraintError, GaitError) and issubclass(GaitError, ValueError)


def test_unbounded_example():
    # q*Yq = |q1|^2 = 1 and q*Xq = 2 Re(q1* q2): unbounded below.
    X = np.array([[0.0, 1.0], [1.0, 0.0]])
    Y = np.diag([1.0, 0.0])
    with pytest.raises(UnboundedObjectiveError, match="unbounded"):
        lemma2(X, Y)
    # X negative definite on the cone q*Yq > 0 reaching infinity: X = -I, Y = diag(1, -1).
    with pytest.raises(UnboundedObjectiveError):
        lemma2(-np.eye(2), np.diag([1.0, -1.0]))


@pytest.mark.parametrize("seed", range(4))
def test_repeated_eigenvalue_with_nonpositive_eigenvectors(seed):
    """lambda_o = 1 has a two-dimensional eigenspace containing vectors with q*Yq <= 0."""
    rng = np.random.default_rng(seed)
    T = _unitary(rng, 3)
    X = T.conj().T @ np.diag([1.0, -1.0, 5.0]) @ T
    Y = T.conj().T @ np.diag([1.0, -1.0, 1.0]) @ T
    res = lemma2(X, Y)
    assert res.lam == pytest.approx(1.0, rel=1e-8)
    assert res.multiplicity == 2
    _assert_optimal(X, Y, res)
    assert res.lam == pytest.approx(_brute_force(X, Y, rng), rel=1e-6)


def test_repeated_eigenvalue_definite_pencil():
    rng = np.random.default_rng(11)
    T = _unitary(rng, 4)
    X = T.conj().T @ np.diag([1.0, 1.0, 4.0, 2.0]) @ T
    Y = T.conj().T @ np.diag([1.0, 1.0, 1.0, -1.0]) @ T
    res = lemma2(X, Y)
    assert res.lam == pytest.approx(1.0, rel=1e-10)
    assert res.multiplicity == 2
    _assert_optimal(X, Y, res)


def test_bad_input():
    with pytest.raises(ValueError, match="Hermitian"):
        lemma2(np.array([[1.0, 2.0], [0.0, 1.0]]), np.eye(2))
    with pytest.raises(ValueError, match="finite"):
        lemma2(np.array([[np.nan, 0], [0, 1.0]]), np.eye(2))
    with pytest.raises(ValueError, match="shape"):
        lemma2(np.eye(2), np.eye(3))
