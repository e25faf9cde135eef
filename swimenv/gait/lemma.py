"""Lemma 2: the nonconvex quadratic problem min q*Xq s.t. q*Yq = 1 for Hermitian X, Y.

Paper, Lemma 2: the constraint is feasible iff the largest eigenvalue of Y is positive; then the
objective is bounded below iff L = {lambda real : X - lambda Y >= 0} is nonempty, and the
minimum equals lambda_o = max L, a generalized eigenvalue of (X, Y). A minimiser is an
eigenvector q_o of the pair for lambda_o with q_o* Y q_o > 0, scaled to q_o* Y q_o = 1. When
lambda_o is repeated some eigenvectors may have q*Yq <= 0: we take the vector of its
eigenspace (the null space of X - lambda_o Y) that maximises q*Yq, which is positive whenever
the minimum is attained.

This module also defines the solver's exceptions (all subclasses of :class:`GaitError`, itself a
``ValueError`` so the CLI prints them as one line with exit code 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = [
    "AmplitudeBoundError",
    "GaitError",
    "InfeasibleConstraintError",
    "Lemma2Result",
    "SymmetryError",
    "UnboundedObjectiveError",
    "hermitian_part",
    "lemma2",
]


class GaitError(ValueError):
    """The optimal gait problem has no solution for the given data (base class)."""


class InfeasibleConstraintError(GaitError):
    """The velocity constraint q*Yq = 1 cannot be met: Y has no positive eigenvalue (Lemma 2)."""


class UnboundedObjectiveError(GaitError):
    """The objective is unbounded below on the constraint set: no lambda with X - lambda Y >= 0."""


class AmplitudeBoundError(GaitError):
    """No gait reaches the velocity within the amplitude bound ||theta_hat||^2 <= bound."""


class SymmetryError(GaitError):
    """The symmetric reduction was requested for a posture/body without mirror symmetry."""


@dataclass(frozen=True)
class Lemma2Result:
    """Solution of min q*Xq s.t. q*Yq = 1.

    :ivar lam: lambda_o, the minimum value (largest lambda with X - lambda Y >= 0).
    :ivar q: a minimiser, normalised so that q*Yq = 1, shape (l,).
    :ivar multiplicity: dimension of the eigenspace of lambda_o that was searched.
    :ivar objective: q*Xq evaluated at the returned q (equals ``lam`` up to rounding).
    """

    lam: float
    q: np.ndarray
    multiplicity: int
    objective: float


def hermitian_part(M: np.ndarray) -> np.ndarray:
    """(M + M*) / 2 over the last two axes."""
    M = np.asarray(M)
    return 0.5 * (M + np.conj(np.swapaxes(M, -1, -2)))


def _check_pair(X, Y) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X)
    Y = np.asarray(Y)
    if X.ndim != 2 or X.shape[0] != X.shape[1] or X.shape != Y.shape:
        raise ValueError(f"X and Y must be square matrices of one shape, got {X.shape} and {Y.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise ValueError("X and Y must be finite (no NaN or inf)")
    scale = max(np.max(np.abs(X)), np.max(np.abs(Y)), np.finfo(float).tiny)
    for name, M in (("X", X), ("Y", Y)):
        if np.max(np.abs(M - np.conj(M.T))) > 1e-8 * scale:
            raise ValueError(f"{name} must be Hermitian")
    return hermitian_part(X).astype(complex), hermitian_part(Y).astype(complex)


def lemma2(X, Y, *, rtol: float = 1e-9) -> Lemma2Result:
    """Solve min q*Xq s.t. q*Yq = 1 (Lemma 2) for Hermitian X, Y of shape (l, l).

    :param X: Hermitian objective matrix (may be indefinite).
    :param Y: Hermitian constraint matrix.
    :param rtol: relative tolerance for the semidefiniteness test of X - lambda Y, for deciding
        whether a generalized eigenvalue is real, and for the width of the eigenspace of lambda_o.
    :raises InfeasibleConstraintError: the largest eigenvalue of Y is not positive.
    :raises UnboundedObjectiveError: no real lambda makes X - lambda Y positive semidefinite (or
        the infimum is not attained).
    """
    X, Y = _check_pair(X, Y)
    wy = np.linalg.eigvalsh(Y)
    sy = max(float(np.max(np.abs(wy))), 0.0)
    # eigenvalues are accurate to ~eps ||Y||: a positive one above that is genuinely positive
    if sy == 0.0 or wy[-1] <= 1e3 * np.finfo(float).eps * sy:
        raise InfeasibleConstraintError(
            f"constraint q*Yq = 1 is infeasible: the largest eigenvalue of Y is {wy[-1]:.3g} <= 0 (Lemma 2)")
    wx = np.linalg.eigvalsh(X)
    sx = float(np.max(np.abs(wx)))
    if wx[0] > 1e-10 * sx:
        # Definite case X > 0: lambda_o = 1 / mu_max(X^-1/2 Y X^-1/2); every vector of the top
        # eigenspace has q*Yq = mu_max q*Xq > 0, so a repeated lambda_o needs no special care.
        w, V = np.linalg.eigh(X)
        S = V / np.sqrt(w)
        mu, U = np.linalg.eigh(hermitian_part(S.conj().T @ Y @ S))
        if mu[-1] <= 0:
            raise InfeasibleConstraintError(
                "constraint q*Yq = 1 is infeasible: Y has no positive eigenvalue (Lemma 2)")
        top = mu >= mu[-1] * (1 - 1e-9)
        q = S @ U[:, -1]
        q = q / np.sqrt(np.real(q.conj() @ Y @ q))
        return Lemma2Result(lam=float(1.0 / mu[-1]), q=q, multiplicity=int(top.sum()),
                            objective=float(np.real(q.conj() @ X @ q)))
    # Generalized eigenvalues of (X, Y), homogeneous form alpha / beta (beta = 0: infinite).
    ab = scipy.linalg.eigvals(X, Y, homogeneous_eigvals=True)
    alpha, beta = ab[0], ab[1]
    finite = np.abs(beta) > 1e-14 * np.abs(alpha) + np.finfo(float).tiny
    lam_all = alpha[finite] / beta[finite]
    # Real candidates (complex pairs never bound L, except when they merge at its single point).
    tol_im = 1e-6 * (np.abs(lam_all) + (sx / sy))
    cand = np.sort(np.real(lam_all[np.abs(np.imag(lam_all)) <= tol_im]))[::-1]

    def fmin(lam: float) -> float:
        return float(np.linalg.eigvalsh(X - lam * Y)[0])

    lam_o = None
    for lam in cand:
        if fmin(lam) >= -rtol * (sx + abs(lam) * sy) * 10:
            lam_o = float(lam)
            break
    if lam_o is None:
        raise UnboundedObjectiveError(
            "objective q*Xq is unbounded below on q*Yq = 1: no real lambda makes X - lambda Y positive "
            "semidefinite (Lemma 2)")
    # Polish lambda_o: find a strictly interior lambda_1 (X - lambda_1 Y > 0), then lambda_o =
    # lambda_1 + 1 / mu_max(X1^{-1/2} Y X1^{-1/2}) with Hermitian eigen-decompositions only.
    lam_o = _polish(X, Y, lam_o, cand, sx, sy, rtol)
    # Eigenspace of lambda_o: null space of X - lambda_o Y; pick its vector maximising q*Yq.
    w, V = np.linalg.eigh(X - lam_o * Y)
    ref = sx + abs(lam_o) * sy
    null = w <= max(1e3 * rtol * ref, w[0] + 1e3 * rtol * ref)
    N = V[:, null]
    wy_n, U = np.linalg.eigh(hermitian_part(N.conj().T @ Y @ N))
    if wy_n[-1] <= rtol * sy:
        raise UnboundedObjectiveError(
            f"the infimum lambda_o = {lam_o:.6g} of q*Xq on q*Yq = 1 is not attained: no eigenvector of "
            "lambda_o has q*Yq > 0 (Lemma 2)")
    q = N @ U[:, -1]
    q = q / np.sqrt(np.real(q.conj() @ Y @ q))
    obj = float(np.real(q.conj() @ X @ q))
    return Lemma2Result(lam=lam_o, q=q, multiplicity=int(N.shape[1]), objective=obj)


def _polish(X, Y, lam_o, cand, sx, sy, rtol) -> float:
    """Refine lambda_o through a strictly feasible shift when L has an interior."""
    below = [c for c in cand if c < lam_o - 1e-9 * (abs(lam_o) + sx / sy)]
    if below:
        trials = [0.5 * (lam_o + below[0]), lam_o - 1e-3 * (abs(lam_o - below[0]))]
    else:
        span = abs(lam_o) + sx / sy
        trials = [lam_o - span, lam_o - 10 * span]
    for lam1 in trials:
        X1 = X - lam1 * Y
        w, V = np.linalg.eigh(X1)
        if w[0] <= 1e3 * rtol * (sx + abs(lam1) * sy):
            continue
        S = V / np.sqrt(w)  # X1^{-1/2} up to a unitary factor
        mu = np.linalg.eigvalsh(hermitian_part(S.conj().T @ Y @ S))[-1]
        if mu > 0:
            return float(lam1 + 1.0 / mu)
    return lam_o
