"""The globally optimal harmonic gait: Lemma 1, Lemma 2, Theorem 1, Pareto bound (paper Sec. III).

For a bilinear model (eq. 3) at a nominal posture with v_o = v_x e_1 and a Table I cost Pi_o:

* Lemma 1 / eq. (7), with B_a the actuated columns of B and u = T r (T = I, or the basis of
  mirror-symmetric torques for the symmetric reduction)::

      P_w = (v_x Lam_1 + K + j w D - w^2 J)^{-1} B_a T,
      X_w = [P_w; T]* Pi(jw) [P_w; T],
      Y_w = P_w* (j (w / v_x)(Lam_1 - Lam_1^T) - 2 C_1) P_w / (4 a_1).

  (v_o in Y is the scalar v_x, docs/physics.md §3 item 6.)  With theta_hat = P q the velocity
  constraint of eq. (6) in phasor form, (2 a_1 + theta_hat* C_1 theta_hat) v_x +
  Re[(jw theta_hat)* Lam_1 theta_hat] = 0, is exactly q* Y_w q = 1.
* Lemma 2 at fixed w: lambda(w) = max{lambda : X_w - lambda Y_w >= 0}.
* Theorem 1: gamma = min_w lambda(w), found by a batched sweep over a log-spaced grid followed
  by a root search of d lambda / d w = q*(X' - lambda Y')q (Hellmann-Feynman) in the bracketing
  grid cell, to a relative frequency tolerance ``omega_rtol``.
* Pareto amplitude bound (Sec. III-C): Pi = (1 - beta) Pi_amp + beta Pi_o with Pi_amp the
  perturbation row of Table I, so ||theta_hat||^2 = q* P*P q. Dividing by beta, the problem is
  X_w + eps P*P with eps = (1 - beta) / beta; the optimal amplitude is d gamma / d eps, which is
  nonincreasing in eps (gamma is concave in eps). We find the largest beta (smallest eps) whose
  optimum satisfies ||theta_hat||^2 <= bound by a bracketed search on log eps = -log(beta / (1 -
  beta)) (beta sits within 1e-4..1e-6 of 1, docs/physics.md §5), keeping the feasible side of
  the bracket, so a jump of the optimum to another branch is never taken.

Numerics: the sweep and the refinement never form P, X, Y in the q coordinates. They work in an
orthonormal basis W(w) of the reachable link-angle subspace {theta : Nc^T M(w) theta = 0}
(:meth:`GaitProblem.whitened`), where ||theta_hat||^2 = |c|^2 and the pair is congruent to (X, Y).
For spring-free bodies (the straight chain, K = 0) P is badly conditioned at low w (cond ~ 1e9
at 0.05 rad/s for 50 links) and P*QP there spans ~1e19 in magnitude: its small eigenvalues are
rounding noise, and whitening them with R^-1 (P = QR) produced spurious feasible zero-cost gaits.

Conventions (docs/physics.md §2): z* Pi z = 2 x time average, so mean_cost = z* Pi_o z / 2.
"""

from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from swimenv.costs import Cost, get_cost
from swimenv.gait.lemma import (
    AmplitudeBoundError,
    GaitError,
    InfeasibleConstraintError,
    SymmetryError,
    UnboundedObjectiveError,
    hermitian_part,
    lemma2,
)

__all__ = [
    "DEFAULT_GRID_POINTS",
    "DEFAULT_OMEGA_RANGE",
    "GaitProblem",
    "GaitSolution",
    "clear_cache",
    "mirror_map",
    "pareto_curve",
    "phasor_constraint_residual",
    "solve_gait",
]

DEFAULT_OMEGA_RANGE = (0.05, 2000.0)  # rad/s, swept on a log grid
DEFAULT_GRID_POINTS = 160


def _H(M: np.ndarray) -> np.ndarray:
    """Conjugate transpose over the last two axes."""
    return np.conj(np.swapaxes(M, -1, -2))


def _rmul(A: np.ndarray, V: np.ndarray) -> np.ndarray:
    """A @ V for a real matrix A (m, n) and a complex batch V (N, n, k), as one real GEMM per
    batch element on the interleaved (re, im) parts of V."""
    V = np.ascontiguousarray(V, dtype=complex)
    return np.ascontiguousarray(np.matmul(A, V.view(np.float64))).view(np.complex128)


def _cmul(A: np.ndarray, V: np.ndarray) -> np.ndarray:
    """A @ V for a constant (nonzero) complex matrix A, using real GEMMs for its nonzero parts."""
    re, im = np.real(A), np.imag(A)
    if not np.any(im):
        return _rmul(np.ascontiguousarray(re), V)
    out = 1j * _rmul(np.ascontiguousarray(im), V)
    return out + _rmul(np.ascontiguousarray(re), V) if np.any(re) else out


# ---------------------------------------------------------------------------------- symmetry
def mirror_map(eta: np.ndarray, *, atol: float = 1e-9) -> np.ndarray | None:
    """The mirror about the x axis as a map of link-angle perturbations, or None.

    Reflecting a planar chain about the x axis maps an absolute link angle theta to -theta;
    traversing the reflected chain from its other end reverses the link order and the link
    direction (adds pi). So link n+1-i of the mirror image has angle pi - theta_i, and the
    nominal posture is mirror symmetric iff eta_{n+1-i} = pi - eta_i (mod 2 pi) for all i (the U
    posture: eta_i linear from pi - 0.068 to 0.068). The perturbation then maps as
    vartheta_{n+1-i} -> -vartheta_i, i.e. S = -(reversal permutation). Joint angles map as
    phi_{n-j} -> phi_j and joint torques as u_{n-j} -> u_j (S B = B R_joints).

    :param eta: nominal link angles (n,).
    :returns: S (n, n) or None when eta has no such symmetry.
    """
    eta = np.asarray(eta, dtype=float)
    d = eta + eta[::-1] - np.pi
    d = (d + np.pi) % (2 * np.pi) - np.pi
    if np.max(np.abs(d)) > atol:
        return None
    return -np.eye(eta.shape[0])[::-1]


def _symmetric_torque_basis(bm, S: np.ndarray) -> np.ndarray:
    """Orthonormal basis T (l, r) of actuated torques q with R_a q = q (mirror-invariant)."""
    chain = bm.chain
    act = list(chain.body.actuated)
    nj = chain.n - 1
    mirror_of = {j: nj - 1 - j for j in act}
    if any(m not in mirror_of for m in mirror_of.values()):
        raise SymmetryError(
            "symmetric reduction needs a mirror-symmetric set of actuated joints (joint j and joint n - j, "
            f"1-based); got {[j + 1 for j in act]}")
    pos = {j: k for k, j in enumerate(act)}
    cols = []
    for j in act:
        m = mirror_of[j]
        if m < j:
            continue
        c = np.zeros(len(act))
        if m == j:
            c[pos[j]] = 1.0
        else:
            c[pos[j]] = c[pos[m]] = 1.0 / np.sqrt(2.0)
        cols.append(c)
    T = np.stack(cols, axis=1)
    # Check the model is mirror-equivariant: S B_a T = B_a T and S M(w) S = M(w), S C_1 S = C_1,
    # S Lam_1 S = Lam_1 (then P, X, Y all commute with the mirror).
    Ba = chain.B_act
    checks = {
        "B_a": (S @ Ba @ T, Ba @ T),
        "K + v_x Lam_1": (S @ (bm.K + bm.v_o[0] * bm.Lam[0]) @ S, bm.K + bm.v_o[0] * bm.Lam[0]),
        "D": (S @ bm.D @ S, bm.D),
        "J": (S @ bm.J @ S, bm.J),
        "C_1": (S @ bm.Cq[0] @ S, bm.Cq[0]),
        "Lam_1": (S @ bm.Lam[0] @ S, bm.Lam[0]),
    }
    for name, (a, b) in checks.items():
        if np.max(np.abs(a - b)) > 1e-7 * (np.max(np.abs(b)) + 1e-300):
            raise SymmetryError(f"the bilinear model is not mirror symmetric ({name} changes under the mirror); "
                                "the symmetric reduction needs a symmetric body and posture")
    return T


# ---------------------------------------------------------------------------------- the problem
class GaitProblem:
    """Eq. (7) for one bilinear model, cost and torque basis, evaluated for batches of omega.

    :param bm: a :class:`~swimenv.model.bilinear.BilinearModel`.
    :param cost: a Table I cost (name or :class:`~swimenv.costs.Cost`).
    :param symmetric: restrict to mirror-symmetric gaits (symmetric reduction of Sec. III-C).
    """

    def __init__(self, bm, cost: str | Cost, *, symmetric: bool = False) -> None:
        self.bm = bm
        self.cost = get_cost(cost)
        chain = bm.chain
        self.chain = chain
        n = chain.n
        self.n = n
        v_x = float(bm.v_o[0])
        if not (np.isfinite(v_x) and v_x != 0.0):
            raise InfeasibleConstraintError(f"the nominal speed v_x must be nonzero, got {v_x} m/s (eq. 7 divides by v_x)")
        if abs(float(bm.v_o[1])) > 1e-12 * abs(v_x):
            raise GaitError(f"v_o must lie along the x axis (v_o = v_x e_1), got {bm.v_o}")
        a1 = float(bm.a[0])
        if not a1 > 0:
            raise GaitError(f"a_1 = {a1:.3g} must be positive (drag along the swimming direction)")
        self.v_x, self.a1 = v_x, a1
        self.S = mirror_map(bm.eta)
        la = chain.B_act.shape[1]
        if symmetric:
            if self.S is None:
                raise SymmetryError("the nominal posture is not mirror symmetric about the x axis "
                                    "(need eta_{n+1-i} = pi - eta_i, e.g. the U posture); a straight chain's only "
                                    "mirror-symmetric gait is zero")
            T = _symmetric_torque_basis(bm, self.S)
        else:
            T = np.eye(la)
        self.symmetric = bool(symmetric)
        self.T = T
        self.r = T.shape[1]
        self.Bq = chain.B_act @ T
        self.K0 = v_x * bm.Lam[0] + bm.K  # eq. (7): v_x Lam_1 + K
        self.D = bm.D
        self.J = bm.J
        C1 = 0.5 * (bm.Cq[0] + bm.Cq[0].T)
        Lam1 = bm.Lam[0]
        # Y numerator Q(w) = Q0 + w Q1 (eq. 7), divided by 4 a_1.
        self.Q0 = -2.0 * C1 / (4 * a1)
        self.Q1 = 1j * (Lam1 - Lam1.T) / v_x / (4 * a1)
        self.C1, self.Lam1 = C1, Lam1
        # Pi(jw) of Table I is a polynomial of degree <= 2 in w: extract its coefficients exactly.
        p0, p1, pm = (self.cost.pi(chain, w) for w in (0.0, 1.0, -1.0))
        c1 = 0.5 * (p1 - pm)
        c2 = 0.5 * (p1 + pm) - p0
        p3 = self.cost.pi(chain, 3.0)
        if np.max(np.abs(p0 + 3 * c1 + 9 * c2 - p3)) > 1e-12 * (np.max(np.abs(p3)) + 1e-300):
            raise GaitError(f"cost {self.cost.name!r}: Pi(jw) is not a polynomial of degree <= 2 in w")
        E = np.zeros((n + la, n + self.r))
        E[:n, :n] = np.eye(n)
        E[n:, n:] = T
        self.Pi = [E.T @ c @ E for c in (p0, c1, c2)]  # coefficients of w^0, w^1, w^2
        # The amplitude-orthonormal basis (see :meth:`whitened`): Nc spans the orthogonal
        # complement of range(B_a T); theta_hat = P q for some q iff Nc^T M(w) theta_hat = 0.
        Ub, sb, _ = np.linalg.svd(self.Bq)
        if sb[-1] <= 1e-12 * sb[0]:
            raise GaitError("the actuated joint torques B_a T must be linearly independent")
        self.Nc = Ub[:, self.r:]
        self.Bq_pinv = np.linalg.pinv(self.Bq)
        self._NK, self._ND, self._NJ = (self.Nc.T @ A for A in (self.K0, self.D, self.J))
        if np.any(np.real(self.Q1)):
            raise GaitError("internal: Q1 must be purely imaginary")
        # nonzero blocks (tt, tu, uu) of each coefficient of Pi (w^0, w^1, w^2), None when zero
        self._pi_blocks = []
        for Ck in self.Pi:
            blks = (Ck[:n, :n], Ck[:n, n:], Ck[n:, n:])
            self._pi_blocks.append(tuple(np.ascontiguousarray(b) if np.any(b) else None for b in blks))

    # ------------------------------------------------------------------ eq. (7), batched
    def _blocks(self, w: np.ndarray, order: int):
        """Blocks (tt, tu, uu) of Pi(jw) (order 0) or dPi/dw (order 1) as (N, ., .) arrays or None
        (zero blocks skipped; ut = tu* since Pi is Hermitian)."""
        n = self.n
        out = []
        for sl in ((slice(None, n), slice(None, n)), (slice(None, n), slice(n, None)), (slice(n, None), slice(n, None))):
            acc = None
            for k, C in enumerate(self.Pi):
                blk = C[sl]
                if k < order or not np.any(blk):
                    continue
                c = w**k if order == 0 else k * w ** (k - 1)
                term = c[:, None, None] * blk[None]
                acc = term if acc is None else acc + term
            out.append(acc)
        return out

    def _M(self, w: np.ndarray) -> np.ndarray:
        w3 = w[:, None, None]
        return self.K0[None] + 1j * w3 * self.D[None] - (w3 * w3) * self.J[None]

    def whitened(self, omega) -> dict:
        """Eq. (7) in amplitude-orthonormal coordinates, for a batch of frequencies.

        The link-angle phasors reachable with torques u = T q form the r-dimensional subspace
        S(w) = P_w C^r = {theta : Nc^T M(w) theta = 0} (M(w) = v_x Lam_1 + K + j w D - w^2 J, Nc
        an orthonormal basis of range(B_a T)^perp). With W(w) an orthonormal basis of S(w)
        (from a QR of (Nc^T M)^*) and G(w) = (B_a T)^+ M W, write theta_hat = W c, q = G c. Then
        ||theta_hat||^2 = c* c (A = I exactly), and the pair of Lemma 1 is congruent (q = G c)
        to::

            Xt = [W; G]* Pi(jw) [W; G],   Yt = W* (j (w / v_x)(Lam_1 - Lam_1^T) - 2 C_1) W / (4 a_1).

        Nothing here inverts M, so nothing depends on the conditioning of P: forming P*QP in the
        q coordinates (entries ~ ||P||^2, e.g. 1e27 at 0.05 rad/s for a 50-link straight chain,
        where cond(P) ~ 1e9) leaves the small eigenvalues of Y as rounding noise, and whitening
        with R^-1 (P = QR) amplifies that noise into spurious feasible "gaits".

        :param omega: frequencies (N,) in rad/s.
        :returns: dict with ``omega``, ``W`` (N, n, r), ``G`` (N, r, r), ``X``
            and ``Y`` (N, r, r) Hermitian.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        w3 = w[:, None, None]
        m = self.n - self.r
        C = self._NK[None] + 1j * w3 * self._ND[None] - (w3 * w3) * self._NJ[None]
        Qc, _ = np.linalg.qr(_H(C), mode="complete")
        W = np.ascontiguousarray(Qc[:, :, m:])
        WH = np.ascontiguousarray(_H(W))
        # M W and the constant-matrix products as real GEMMs on the (re, im) pairs of W
        KW, DW, JW = (_rmul(A, W) for A in (self.K0, self.D, self.J))
        MW = KW + 1j * w3 * DW - (w3 * w3) * JW
        G = _rmul(self.Bq_pinv, MW)
        X = np.zeros((w.shape[0], self.r, self.r), dtype=complex)
        for k, (tt, tu, uu) in enumerate(self._pi_blocks):
            c = w3**k
            if tt is not None:
                X = X + c * (WH @ _cmul(tt, W))
            if tu is not None:
                Gx = c * (WH @ _cmul(tu, G))
                X = X + Gx + _H(Gx)
            if uu is not None:
                X = X + c * (_H(G) @ _cmul(uu, G))
        Y = WH @ (_rmul(self.Q0, W) + 1j * w3 * _rmul(np.imag(self.Q1), W))
        return {"omega": w, "W": W, "G": G, "X": hermitian_part(X), "Y": hermitian_part(Y)}

    def forms(self, omega: float, theta: np.ndarray, q: np.ndarray, M: np.ndarray | None = None) -> dict:
        """The quadratic forms of eq. (7) at one gait (theta_hat, q) and their w-derivatives.

        x = z* Pi z (z = [theta; q]), y = theta* Q(w) theta, a = |theta|^2. The derivatives follow
        the gait along the smooth family theta(w) in S(w) with d theta perpendicular to S(w)
        (d theta = -C^+ C' theta, C = Nc^T M) and q(w) = (B_a T)^+ M theta(w); by the envelope
        theorem any smooth parametrisation of S(w) gives d lambda / d w = dx + eps da - lambda dy
        at the optimum (Hellmann-Feynman), without inverting M.
        """
        w = float(omega)
        if M is None:
            M = self._M(np.array([w]))[0]
        dM = 1j * self.D - 2 * w * self.J
        C = self._NK + 1j * w * self._ND - w * w * self._NJ
        dC = 1j * self._ND - 2 * w * self._NJ
        dth = -np.linalg.lstsq(C, dC @ theta, rcond=None)[0]
        dq = self.Bq_pinv @ (dM @ theta + M @ dth)
        wa = np.array([w])
        tt, tu, uu = (None if b is None else b[0] for b in self._blocks(wa, 0))
        tt1, tu1, uu1 = (None if b is None else b[0] for b in self._blocks(wa, 1))

        def quad(tt, tu, uu, a1, b1, a2, b2):  # Re [a1; b1]* Pi [a2; b2]
            r = 0.0
            if tt is not None:
                r += np.conj(a1) @ tt @ a2
            if tu is not None:
                r += np.conj(a1) @ tu @ b2 + np.conj(b1) @ np.conj(tu.T) @ a2
            if uu is not None:
                r += np.conj(b1) @ uu @ b2
            return float(np.real(r))

        Qw = self.Q0 + w * self.Q1
        x = quad(tt, tu, uu, theta, q, theta, q)
        dx = 2 * quad(tt, tu, uu, dth, dq, theta, q) + quad(tt1, tu1, uu1, theta, q, theta, q)
        y = float(np.real(np.conj(theta) @ Qw @ theta))
        dy = float(2 * np.real(np.conj(dth) @ Qw @ theta) + np.real(np.conj(theta) @ self.Q1 @ theta))
        a = float(np.real(np.conj(theta) @ theta))
        da = float(2 * np.real(np.conj(dth) @ theta))
        return {"x": x, "dx": dx, "y": y, "dy": dy, "a": a, "da": da}

    def evaluate(self, omega, *, derivatives: bool = False) -> dict:
        """P, X, Y, A = P*P (and their w-derivatives) for a batch of frequencies, in the q
        coordinates of eq. (7) as written. Reference only: for ill-conditioned P (soft or
        spring-free postures at low frequency) these lose all accuracy; the solver uses
        :meth:`whitened` and :meth:`forms`.

        :param omega: frequencies (N,) in rad/s.
        :param derivatives: also return dP, dX, dY, dA (d/dw).
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        N = w.shape[0]
        w3 = w[:, None, None]
        M = self.K0[None] + 1j * w3 * self.D[None] - (w3 * w3) * self.J[None]
        P = np.linalg.solve(M, np.broadcast_to(self.Bq.astype(complex), (N,) + self.Bq.shape))
        PH = _H(P)
        tt, tu, uu = self._blocks(w, 0)

        def form(U, UH, V, tt, tu, uu):
            # [U; I]* Pi [V; I] = U* tt V + U* tu + tu* V + uu  (Lemma 1)
            r = np.zeros((N, self.r, self.r), dtype=complex)
            if tt is not None:
                r = r + UH @ (tt @ V)
            if tu is not None:
                r = r + UH @ tu + _H(tu) @ V
            if uu is not None:
                r = r + uu
            return r

        X = form(P, PH, P, tt, tu, uu)
        Q0P = self.Q0 @ P
        Q1P = self.Q1 @ P
        Y = PH @ (Q0P + w3 * Q1P)  # eq. (7)
        A = PH @ P  # ||theta_hat||^2 = q* A q (Pi_amp)
        out = {"omega": w, "P": P, "X": hermitian_part(X), "Y": hermitian_part(Y), "A": hermitian_part(A)}
        if derivatives:
            dM = 1j * self.D[None] - 2 * w3 * self.J[None]
            dP = -np.linalg.solve(M, dM @ P)
            dPH = _H(dP)
            # d/dw [P; I]* Pi [P; I] = 2 Herm([dP; 0]* Pi [P; I]) + [P; I]* Pi' [P; I]
            G = np.zeros((N, self.r, self.r), dtype=complex)
            if tt is not None:
                G = G + dPH @ (tt @ P)
            if tu is not None:
                G = G + dPH @ tu
            dX = G + _H(G) + form(P, PH, P, *self._blocks(w, 1))
            GY = dPH @ (Q0P + w3 * Q1P)
            dY = GY + _H(GY) + PH @ Q1P
            GA = dPH @ P
            dA = GA + _H(GA)
            out.update(dP=dP, dX=hermitian_part(dX), dY=hermitian_part(dY), dA=hermitian_part(dA))
        return out


# ---------------------------------------------------------------------------------- sweep grid
class _Grid:
    """The omega grid with everything that does not depend on eps precomputed.

    In the amplitude-orthonormal coordinates of :meth:`GaitProblem.whitened` (theta_hat = W c,
    ||theta_hat||^2 = |c|^2) the scalarised pair is (Xt + eps I, Yt); diagonalising
    Xt = U diag(s) U* and Z = U* Yt U gives, whenever s + eps > 0 (X + eps A > 0), lambda =
    1 / mu_max with mu_max the largest eigenvalue of diag(s + eps)^-1/2 Z diag(s + eps)^-1/2
    (Lemma 2, definite case): one batched Hermitian eigenvalue call per eps.
    """

    def __init__(self, prob: GaitProblem, omega: np.ndarray) -> None:
        self.prob = prob
        self.omega = omega
        self.x = np.log(omega)
        ev = prob.whitened(omega)
        self.s, U = np.linalg.eigh(ev["X"])
        self.Z = hermitian_part(_H(U) @ ev["Y"] @ U)
        self.s_scale = np.max(np.abs(self.s), axis=1)
        self._mu_amp = None

    def _z_extremes(self) -> np.ndarray:
        """Smallest and largest eigenvalues of Z (= of Yt) per grid point, shape (N, 2)."""
        if self._mu_amp is None:
            wz = np.linalg.eigvalsh(self.Z)
            self._mu_amp = np.stack([wz[:, 0], wz[:, -1]], axis=1)
        return self._mu_amp

    @property
    def mu_amp(self) -> np.ndarray:
        """Amplitude-only problem (eps -> infinity): least ||theta_hat||^2 at w is 1 / mu_amp(w)."""
        return self._z_extremes()[:, 1]

    def infeasible(self, idx: np.ndarray) -> np.ndarray:
        """Lemma 2's feasibility test at grid indices: Y has no eigenvalue above its rounding level
        (the test :func:`lemma2` applies), so lambda = +inf for every eps."""
        ze = self._z_extremes()[idx]
        return ze[:, 1] <= 1e3 * np.finfo(float).eps * np.max(np.abs(ze), axis=1)

    def merged(self, other: _Grid) -> tuple[_Grid, np.ndarray]:
        """The union of two grids (sorted by omega, duplicates dropped) and the index map into
        the concatenation [self, other]."""
        g = object.__new__(_Grid)
        g.prob = self.prob
        om = np.concatenate([self.omega, other.omega])
        order = np.argsort(om, kind="stable")
        keep = np.concatenate([[True], np.diff(om[order]) > 1e-14 * om[order][1:]])
        order = order[keep]
        for name in ("omega", "x", "s", "Z", "s_scale"):
            setattr(g, name, np.concatenate([getattr(self, name), getattr(other, name)])[order])
        g._mu_amp = None
        return g, order

    def lam(self, eps: float, idx: np.ndarray | None = None) -> np.ndarray:
        """lambda(w) of the pair (X + eps A, Y) on the grid (or at grid indices ``idx``): +inf where
        infeasible, -inf where unbounded (then only the first unbounded point is certified and the
        rest may be skipped)."""
        if idx is None:
            idx = np.arange(self.omega.shape[0])
        d = self.s[idx] + eps
        pd = d[:, 0] > 1e-12 * (self.s_scale[idx] + abs(eps))
        lam = np.empty(idx.shape[0])
        if pd.any():
            r = 1.0 / np.sqrt(d[pd])
            Mt = self.Z[idx[pd]] * (r[:, :, None] * r[:, None, :])
            mu = np.linalg.eigvalsh(Mt)[:, -1]
            lam[pd] = np.where(mu > 0, 1.0 / np.where(mu > 0, mu, 1.0), np.inf)
        nd = np.flatnonzero(~pd)
        if nd.size:
            lam[nd] = self._lam_indefinite(idx[nd], d[nd])
        return lam

    def _lam_indefinite(self, idx: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Lemma 2 for indefinite X + eps A (batched): for a definite pencil (some X - l1 Y > 0),
        lambda_o is the smallest real generalized eigenvalue of positive type (q*Yq > 0); the
        candidate is verified by the semidefiniteness of X - lambda_o Y, and a failure is settled
        by the general :func:`lemma2`."""
        out = np.full(idx.shape[0], np.nan)
        inf_ = self.infeasible(idx)
        if inf_.any():  # settle the infeasible points here (lemma2 would raise for each of them)
            res = np.full(idx.shape[0], np.inf)
            ok = np.flatnonzero(~inf_)
            if ok.size:
                res[ok] = self._lam_indefinite(idx[ok], d[ok])
            return res
        Z = self.Z[idx]
        Dm = np.zeros_like(Z)
        k = np.arange(Z.shape[1])
        Dm[:, k, k] = d
        try:
            lam_k, V = np.linalg.eig(np.linalg.solve(Z, Dm))
        except np.linalg.LinAlgError:
            lam_k = V = None
        if lam_k is not None:
            typ = np.real(np.einsum("bki,bkl,bli->bi", np.conj(V), Z, V))
            scale = np.max(np.abs(d), axis=1)[:, None] / np.max(np.abs(Z), axis=(1, 2))[:, None]
            real = np.abs(np.imag(lam_k)) <= 1e-8 * (np.abs(lam_k) + scale)
            cand = np.where(real & (typ > 0), np.real(lam_k), np.inf)
            lo = np.min(cand, axis=1)
            ok = np.isfinite(lo)
            if ok.any():
                W = Dm[ok] - lo[ok][:, None, None] * Z[ok]
                wmin = np.linalg.eigvalsh(W)[:, 0]
                tol = 1e-9 * (np.max(np.abs(d[ok]), axis=1) + np.abs(lo[ok]) * np.max(np.abs(Z[ok]), axis=(1, 2)))
                good = wmin >= -tol
                sel = np.flatnonzero(ok)[good]
                out[sel] = lo[sel]
        for j in np.flatnonzero(np.isnan(out)):
            try:
                out[j] = lemma2(np.diag(d[j]).astype(complex), Z[j]).lam
            except InfeasibleConstraintError:
                out[j] = np.inf
            except UnboundedObjectiveError:
                out[j] = -np.inf
                break  # the eps-problem is unbounded; no need to look further
        out[np.isnan(out)] = -np.inf
        return out


@dataclass(frozen=True)
class _Point:
    omega: float
    lam: float
    dlam: float
    q: np.ndarray
    theta: np.ndarray
    amp: float
    at_edge: bool = False


def _point(prob: GaitProblem, omega: float, eps: float) -> _Point:
    """Lemma 2 for the scalarised pair at one frequency, with d lambda / d omega (lambda = +inf
    where the velocity constraint is infeasible)."""
    try:
        return _point_raw(prob, omega, eps)
    except InfeasibleConstraintError:
        return _Point(float(omega), np.inf, np.nan, None, None, np.nan)


def _point_raw(prob: GaitProblem, omega: float, eps: float) -> _Point:
    # Amplitude-orthonormal coordinates theta_hat = W c (GaitProblem.whitened): A = I.
    ev = prob.whitened([omega])
    Xt = ev["X"][0] + eps * np.eye(prob.r)
    Yt = ev["Y"][0]
    c = None
    try:
        L = np.linalg.cholesky(Xt)
        Li = np.linalg.inv(L)
        w, V = np.linalg.eigh(hermitian_part(Li @ Yt @ _H(Li)))
        if w[-1] <= 0:
            raise InfeasibleConstraintError(f"velocity constraint infeasible at omega = {omega:.6g} rad/s")
        # X > 0: every vector of the top eigenspace has q*Yq > 0 (also when it is repeated)
        lam = 1.0 / w[-1]
        c = _H(Li) @ V[:, -1]
    except np.linalg.LinAlgError:
        pass
    if c is None:  # indefinite X: the general Lemma 2
        res = lemma2(Xt, Yt)
        lam, c = res.lam, res.q
    c = c / np.sqrt(np.real(np.conj(c) @ Yt @ c))
    theta = ev["W"][0] @ c
    q = ev["G"][0] @ c
    f = prob.forms(omega, theta, q)
    dlam = f["dx"] + eps * f["da"] - lam * f["dy"]  # Hellmann-Feynman (q*Yq = 1)
    return _Point(float(omega), float(lam), float(dlam), q, theta, float(np.real(np.conj(c) @ c)))


def _parabola(x: np.ndarray, lam: np.ndarray, i: int):
    """Vertex offset from x[i], estimated minimum and curvature of the parabola through the
    points i-1, i, i+1 (any spacing)."""
    x0, x1, x2 = x[i - 1], x[i], x[i + 1]
    y0, y1, y2 = lam[i - 1], lam[i], lam[i + 1]
    d01, d12 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    c2 = (d12 - d01) / (x2 - x0)  # half the curvature
    if not (np.isfinite(c2) and c2 > 0):
        return 0.0, y1, np.nan
    slope1 = d01 + c2 * (x1 - x0)  # derivative at x1
    off = -slope1 / (2 * c2)
    return off, y1 - slope1**2 / (4 * c2), 2 * c2


def _refine(prob: GaitProblem, grid: _Grid, lam_g: np.ndarray, eps: float, rtol: float,
            exact: np.ndarray | None = None) -> _Point:
    """Theorem 1's line search: the grid's local minima, most promising first (by the parabola
    through their neighbours), refined to stationary points of lambda(w); a further minimum is
    refined only when its estimate could beat the best refined value."""
    finite = np.isfinite(lam_g)
    if not finite.any() and np.all(lam_g == np.inf):
        raise InfeasibleConstraintError(
            "the velocity constraint is infeasible at every swept frequency: Y_w has no positive eigenvalue "
            f"for omega in [{grid.omega[0]:.3g}, {grid.omega[-1]:.3g}] rad/s (Lemma 2)")
    if np.any(lam_g == -np.inf):
        i = int(np.flatnonzero(lam_g == -np.inf)[0])
        raise UnboundedObjectiveError(
            f"the objective is unbounded below at omega = {grid.omega[i]:.4g} rad/s: no lambda with X - lambda Y >= 0 "
            "(Lemma 2); bound the amplitude")
    lam_c = np.where(finite, lam_g, np.inf)
    N = lam_c.shape[0]
    left = np.concatenate([[np.inf], lam_c[:-1]])
    right = np.concatenate([lam_c[1:], [np.inf]])
    is_min = (lam_c <= left) & (lam_c <= right) & finite
    if exact is not None:  # only exact values with exact neighbours (lower bounds elsewhere)
        ex = np.asarray(exact, dtype=bool)
        exl = np.concatenate([[True], ex[:-1]])
        exr = np.concatenate([ex[1:], [True]])
        is_min &= ex & exl & exr
    minima = np.flatnonzero(is_min)
    x = grid.x
    est = np.array([_parabola(x, lam_c, i)[1] if 0 < i < N - 1 else lam_c[i] for i in minima])
    order = np.argsort(est)
    best = None
    for k in order[:4]:
        if best is not None and est[k] > best.lam + 1e-3 * abs(best.lam):
            break
        p = _refine_cell(prob, grid, lam_c, int(minima[k]), eps, rtol)
        if best is None or p.lam < best.lam:
            best = p
    return best


def _refine_cell(prob: GaitProblem, grid: _Grid, lam_c: np.ndarray, i: int, eps: float, rtol: float) -> _Point:
    """Root of g(x) = d lambda / d log w near grid minimum i: Newton from the parabola's vertex,
    then secant steps, safeguarded by bisection inside the cell [x_{i-1}, x_{i+1}]."""
    x = grid.x
    N = x.shape[0]
    if i == 0 or i == N - 1:
        p = _point(prob, float(np.exp(x[i])), eps)
        if (i == 0 and p.dlam >= 0) or (i == N - 1 and p.dlam <= 0):
            return _Point(p.omega, p.lam, p.dlam, p.q, p.theta, p.amp, at_edge=True)
        i = min(max(i, 1), N - 2)
    off, _, curv = _parabola(x, lam_c, i)
    xl, xh = x[i - 1], x[i + 1]  # g(xl) < 0 < g(xh) presumed, checked lazily
    x0 = float(np.clip(x[i] + off, xl + 1e-3 * (x[i] - xl), xh - 1e-3 * (xh - x[i])))
    p0 = _point(prob, float(np.exp(x0)), eps)
    g0 = p0.omega * p0.dlam
    if np.isfinite(curv) and curv > 0:
        x1 = x0 - g0 / curv
    else:
        x1 = x0 - np.sign(g0) * 0.1 * (xh - xl)
    for _ in range(40):
        if g0 < 0:
            xl = max(xl, x0)
        elif g0 > 0:
            xh = min(xh, x0)
        else:
            return p0
        if not (xl < x1 < xh):
            x1 = 0.5 * (xl + xh)
        p1 = _point(prob, float(np.exp(x1)), eps)
        g1 = p1.omega * p1.dlam
        if abs(x1 - x0) < rtol or g1 == 0:
            return p1
        x2 = x1 - g1 * (x1 - x0) / (g1 - g0) if g1 != g0 else 0.5 * (xl + xh)
        if abs(x2 - x1) < rtol:  # the next step would be below the tolerance: accept
            return p1
        x0, g0, p0 = x1, g1, p1
        x1 = x2
    return p0


# ---------------------------------------------------------------------------------- result
@dataclass(frozen=True)
class GaitSolution:
    """The optimal harmonic gait (Theorem 1 with the Pareto amplitude bound).

    Phasor convention x(t) = Re[x_hat e^{j omega t}]; all values SI.

    :ivar cost: Table I cost name.
    :ivar omega: optimal frequency omega_o (rad/s); :ivar period: 2 pi / omega_o (s).
    :ivar mean_cost: time average of the Table I integrand over a period (SI units of the cost).
    :ivar lam: lambda_o of the scalarised problem Pi = (1 - beta) Pi_amp + beta Pi_o, i.e.
        (1 - beta) ||theta_hat||^2 + 2 beta mean_cost.
    :ivar beta: the Pareto weight; :ivar one_minus_beta: 1 - beta (kept exactly, beta ~ 1).
    :ivar amplitude_sq: ||theta_hat||^2 (rad^2); :ivar amplitude_bound: the bound (None: none).
    :ivar bound_active: True when the bound determined beta (beta < 1).
    :ivar torque_phasor: q_o, actuated joint torques (l,) (N m).
    :ivar theta_phasor: theta_hat = P q_o, link-angle perturbation phasors (n,) (rad).
    :ivar eta: nominal posture (n,); :ivar speed: v_x (m/s).
    :ivar symmetric: the symmetric reduction was imposed.
    :ivar mirror_symmetric: the gait equals its mirror image about the x axis at every instant.
    :ivar lam_curve_omega, lam_curve: the lambda(omega) curve of the final scalarised problem on
        the sweep grid (same units as ``lam``); +inf where the constraint is infeasible.
    :ivar constraint_residual: relative residual of the phasor form of eq. (5).
    :ivar solve_seconds: wall time of the solve.
    """

    cost: str
    omega: float
    period: float
    mean_cost: float
    lam: float
    beta: float
    one_minus_beta: float
    amplitude_sq: float
    amplitude_bound: float | None
    bound_active: bool
    torque_phasor: np.ndarray
    theta_phasor: np.ndarray
    eta: np.ndarray
    speed: float
    actuated: tuple
    symmetric: bool
    mirror_symmetric: bool
    lam_curve_omega: np.ndarray = field(repr=False)
    lam_curve: np.ndarray = field(repr=False)
    constraint_residual: float = 0.0
    solve_seconds: float = 0.0

    @property
    def q_o(self) -> np.ndarray:
        """Alias of :attr:`torque_phasor`."""
        return self.torque_phasor

    @property
    def log_beta_odds(self) -> float:
        """log(beta / (1 - beta)) (inf when the bound is inactive)."""
        return float(np.log(self.beta) - np.log(self.one_minus_beta)) if self.one_minus_beta > 0 else np.inf

    def _phase(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.exp(1j * self.omega * t)[:, None]

    def u(self, t) -> np.ndarray:
        """Torques u(t) = Re[q_o e^{j w t}], shape (T, l)."""
        return np.real(self._phase(t) * self.torque_phasor)

    def du(self, t) -> np.ndarray:
        """Torque rates, shape (T, l)."""
        return np.real(1j * self.omega * self._phase(t) * self.torque_phasor)

    def vartheta(self, t) -> np.ndarray:
        """Perturbation Re[theta_hat e^{j w t}], shape (T, n)."""
        return np.real(self._phase(t) * self.theta_phasor)

    def theta(self, t) -> np.ndarray:
        """Absolute link angles eta + Re[theta_hat e^{j w t}], shape (T, n)."""
        return self.eta + self.vartheta(t)

    def dtheta(self, t) -> np.ndarray:
        """Link angular rates, shape (T, n)."""
        return np.real(1j * self.omega * self._phase(t) * self.theta_phasor)

    def ddtheta(self, t) -> np.ndarray:
        """Link angular accelerations, shape (T, n)."""
        return np.real(-(self.omega**2) * self._phase(t) * self.theta_phasor)

    @property
    def joint_phasor(self) -> np.ndarray:
        """phi_hat = B^T theta_hat, joint-angle phasors (n-1,) (Fig. 3)."""
        return self.theta_phasor[:-1] - self.theta_phasor[1:]


def phasor_constraint_residual(bm, omega: float, theta_hat: np.ndarray) -> float:
    """Relative residual of the phasor form of eq. (5):
    ((2 a_1 + th* C_1 th) v_x + Re[(j w th)* Lam_1 th]) / |2 a_1 v_x|."""
    th = np.asarray(theta_hat, dtype=complex)
    a1, v_x = float(bm.a[0]), float(bm.v_o[0])
    C1, L1 = bm.Cq[0], bm.Lam[0]
    r = (2 * a1 + np.real(np.conj(th) @ C1 @ th)) * v_x + np.real(np.conj(1j * omega * th) @ L1 @ th)
    return float(abs(r) / abs(2 * a1 * v_x))


# ---------------------------------------------------------------------------------- solver
class _Solver:
    def __init__(self, prob: GaitProblem, omega_range, grid_points: int, omega_rtol: float) -> None:
        lo, hi = (float(x) for x in omega_range)
        if not (0 < lo < hi and np.isfinite(hi)):
            raise ValueError(f"omega_range must satisfy 0 < low < high < inf, got {omega_range}")
        if int(grid_points) < 8:
            raise ValueError(f"grid_points must be >= 8, got {grid_points}")
        self.prob = prob
        self.grid = _Grid(prob, np.geomspace(lo, hi, int(grid_points)))
        self.rtol = omega_rtol
        self.evals = 0
        self.history: list = []  # (eps, lambda lower bounds on the grid, index of the optimum)
        self.prune = True

    def at(self, eps: float) -> tuple[_Point, np.ndarray]:
        self.evals += 1
        lam_g = self.grid_lam(eps)
        p = _refine(self.prob, self.grid, lam_g, eps, self.rtol, self.exact)
        self.history.append((eps, lam_g, int(np.argmin(np.abs(self.grid.x - np.log(p.omega))))))
        return p, lam_g

    def grid_lam(self, eps: float, margin: float = 2e-3) -> np.ndarray:
        """lambda on the grid, exactly where it can matter and as a lower bound elsewhere.

        For each w, lambda(w, eps) is concave and nondecreasing in eps (a minimum of affine
        functions of eps with slopes q*Aq >= 0). So the chord between two earlier evaluations
        eps_a < eps < eps_b (themselves exact or lower bounds) bounds it from below, and so does
        the value at eps_a alone. Points whose bound exceeds the current minimum (plus a margin)
        cannot hold the optimum and are not evaluated.
        """
        N = self.grid.omega.shape[0]
        lower = [h for h in self.history if h[0] < eps]
        upper = [h for h in self.history if h[0] > eps]
        if not self.prune or not lower:
            self.exact = np.ones(N, dtype=bool)
            return self.grid.lam(eps)
        a = max(lower, key=lambda h: h[0])
        if upper:
            b = min(upper, key=lambda h: h[0])
            f = (eps - a[0]) / (b[0] - a[0])
            with np.errstate(invalid="ignore"):
                LB = np.where(np.isfinite(a[1]) & np.isfinite(b[1]), a[1] + f * (b[1] - a[1]),
                              np.where(np.isposinf(a[1]), np.inf, -np.inf))
            seeds = {a[2], b[2]}
        else:
            LB = a[1].copy()
            seeds = {a[2]}
        val = LB.copy()
        done = np.zeros(N, dtype=bool)
        todo = np.zeros(N, dtype=bool)
        for s0 in seeds:
            todo[max(s0 - 3, 0):s0 + 4] = True
        todo &= ~np.isposinf(LB)  # infeasible at this w for every eps
        while todo.any():
            idx = np.flatnonzero(todo)
            val[idx] = self.grid.lam(eps, idx)
            done |= todo
            if np.any(val[idx] == -np.inf):
                break
            fin = val[done & np.isfinite(val)]
            m = float(np.min(fin)) if fin.size else np.inf
            todo = ~done & (LB < m + margin * abs(m))
            if not todo.any():
                # neighbours of near-optimal points must be exact for the refinement's parabola
                near = np.flatnonzero(done & (val <= m + margin * abs(m)))
                nb = np.unique(np.clip(np.concatenate([near - 1, near + 1]), 0, N - 1))
                todo[nb] = True
                todo &= ~done & ~np.isposinf(LB)
        self.exact = done | np.isposinf(LB)
        return val

    def safe_amp(self, eps: float):
        """Amplitude of the eps-optimum, inf when the eps-problem is unbounded."""
        try:
            p, lam_g = self.at(eps)
        except UnboundedObjectiveError:
            return np.inf, None, None
        return p.amp, p, lam_g


def _pareto(sol: _Solver, bound: float, amp_rtol: float):
    """Smallest eps (largest beta) whose optimum has ||theta_hat||^2 <= bound.

    The optimal amplitude a(eps) = d gamma / d eps is nonincreasing (gamma(eps) = min_w lambda is
    concave), so h(t) = log(a / bound) with t = log eps = -log(beta / (1 - beta)) is nonincreasing
    with at most jumps (a change of branch). Secant steps in (t, h) find a bracket, Brent's method
    its root; the returned point is always on the feasible side (a <= bound), the feasible
    evaluation with the smallest eps, so a jump to another branch is never taken.
    """
    g = sol.grid
    evals: list = []  # (t, h, point, lam_grid)

    def h(a):
        return float(np.log(a / bound)) if np.isfinite(a) else np.inf

    def run(t):
        for r in evals:
            if r[0] == t:
                return r
        a, p, lam_g = sol.safe_amp(float(np.exp(t)))
        rec = (t, h(a), p, lam_g)
        evals.append(rec)
        return rec

    def feasible():
        f = [r for r in evals if r[1] <= 0]
        return min(f, key=lambda r: r[0]) if f else None

    # First guess: eps ~ the cost per unit amplitude of the gaits near the frequency where the
    # amplitude is cheapest (g.s: eigenvalues of X relative to A), a few times smaller.
    i = int(np.argmin(np.abs(g.x - 0.5 * (g.x[0] + g.x[-1]))))
    t = float(np.log(max(np.median(np.abs(g.s[i])), 1e-300)))
    checked_beta1 = False
    for _ in range(80):
        rec = run(t)
        ht = rec[1]
        f = feasible()
        inf_ = [r for r in evals if r[1] > 0]
        if f is not None and inf_:
            break
        if f is None and len(evals) >= 2:
            mu = g.mu_amp
            if not np.any(mu > 0):
                raise InfeasibleConstraintError(
                    "the velocity constraint is infeasible at every swept frequency (Y_w has no positive eigenvalue)")
            amp_min = float(1.0 / np.max(mu))  # eps -> infinity: least amplitude reaching the speed
            if amp_min > bound:
                raise AmplitudeBoundError(
                    f"amplitude bound ||theta_hat||^2 <= {bound:g} is unreachable: reaching v_x = {sol.prob.v_x:g} "
                    f"m/s needs at least ||theta_hat||^2 = {amp_min:.4g} rad^2 "
                    f"(at omega = {g.omega[np.argmax(mu)]:.4g} rad/s)")
        if f is not None and not checked_beta1:
            checked_beta1 = True
            a0, p0, lam0 = sol.safe_amp(0.0)  # beta = 1: is the bound active at all?
            if a0 <= bound:
                return 0.0, p0, lam0
        step = -8.0 if ht <= 0 else 8.0
        fin = [r for r in evals if np.isfinite(r[1])]
        if len(fin) >= 2 and fin[-1][1] != fin[-2][1]:
            (ta, ha), (tb, hb) = fin[-2][:2], fin[-1][:2]
            sct = -hb * (tb - ta) / (hb - ha)
            if sct * step > 0:
                step = float(np.clip(1.3 * sct, -25.0, 25.0))
                step = step if abs(step) > 0.05 else 0.05 * np.sign(step)
        t = t + step
    else:  # pragma: no cover
        raise AmplitudeBoundError(f"could not bracket the Pareto weight for ||theta_hat||^2 <= {bound:g}")
    # Root of h in [tl, th]: secant (Illinois) steps while both ends are finite, bisection
    # otherwise; stop when the amplitude is within amp_rtol below the bound, or the bracket is
    # narrower than 1e-9 in log eps (a jump between branches: keep the feasible side).
    lo = max((r for r in evals if r[1] > 0), key=lambda r: r[0])
    hi = feasible()
    tl, hl, th, hh = lo[0], lo[1], hi[0], hi[1]
    side = 0
    for _ in range(200):
        if hh > np.log1p(-amp_rtol) or th - tl < 1e-9:
            break
        if np.isfinite(hl) and hl > hh:
            t = th - hh * (th - tl) / (hh - hl)
            t = min(max(t, tl + 1e-3 * (th - tl)), th - 1e-3 * (th - tl))
        else:
            t = 0.5 * (tl + th)
        _, ht, _, _ = run(t)
        if ht > 0:
            tl, hl = t, ht
            if side == -1:
                hh *= 0.5
            side = -1
        else:
            th, hh = t, ht
            if side == 1 and np.isfinite(hl):
                hl *= 0.5
            side = 1
    t_best, _, p, lam_g = feasible()
    return float(np.exp(t_best)), p, lam_g


_CACHE: OrderedDict = OrderedDict()
_CACHE_MAX = 64
_BILINEAR_CACHE: OrderedDict = OrderedDict()


def clear_cache() -> None:
    """Forget cached solutions and bilinear models."""
    _CACHE.clear()
    _BILINEAR_CACHE.clear()


def _model_key(bm) -> tuple:
    """Cache key of a bilinear model: its body, posture, speed and a digest of its coefficients."""
    h = hashlib.sha1()
    for a in (bm.J, bm.D, bm.K, bm.Lam, bm.C0, bm.C1, bm.C2, bm.E0):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return (bm.chain.body.cache_key(), bm.eta.tobytes(), bm.v_o.tobytes(), h.hexdigest())


def _as_bilinear(model):
    from swimenv.model.bilinear import BilinearModel, bilinearize
    from swimenv.model.posture import NominalPosture

    if isinstance(model, BilinearModel):
        return model
    if isinstance(model, NominalPosture):
        key = (model.body.cache_key(), model.eta.tobytes(), model.velocity.tobytes())
        bm = _BILINEAR_CACHE.get(key)
        if bm is None:
            bm = bilinearize(model)
            _BILINEAR_CACHE[key] = bm
            while len(_BILINEAR_CACHE) > _CACHE_MAX:
                _BILINEAR_CACHE.popitem(last=False)
        return bm
    raise TypeError(f"expected a NominalPosture or a BilinearModel, got {type(model).__name__}")


def solve_gait(model, cost: str | Cost, *, amplitude_bound: float | None = 10.0, symmetric: bool = False,
               omega_range: tuple[float, float] = DEFAULT_OMEGA_RANGE, grid_points: int = DEFAULT_GRID_POINTS,
               omega_rtol: float = 1e-9, amplitude_rtol: float = 1e-8, verify: bool = True,
               use_cache: bool = True) -> GaitSolution:
    """The globally optimal harmonic gait of the bilinear model (Theorem 1 + Pareto bound).

    :param model: a :class:`~swimenv.model.posture.NominalPosture` (bilinearised, cached) or a
        :class:`~swimenv.model.bilinear.BilinearModel`.
    :param cost: Table I cost name (``power``, ``bending_rate``, ``torque_rate``, ...).
    :param amplitude_bound: hard bound on ||theta_hat||^2 (rad^2) imposed through the Pareto
        weight beta (Sec. III-C); None solves the unbounded problem (beta = 1).
    :param symmetric: restrict to gaits mirror symmetric about the x axis (Sec. III-C).
    :param omega_range: (low, high) rad/s of the frequency sweep (log grid).
    :param grid_points: points of the sweep grid.
    :param omega_rtol: relative tolerance of the refined omega_o (the stationarity root search).
    :param amplitude_rtol: relative tolerance of ||theta_hat||^2 = bound when the bound is active.
    :param verify: re-check the optimum on a 4-fold finer grid near the near-optimal cells (two
        minima closer than the grid spacing) and repeat the search there if it moves.
    :param use_cache: reuse a previous result for the same body, posture, speed, cost, bound,
        symmetry and sweep settings.
    :raises InfeasibleConstraintError: the speed is unreachable at every frequency.
    :raises UnboundedObjectiveError: the objective has no lower bound (e.g. power without bound).
    :raises AmplitudeBoundError: even the least-amplitude gait violates the bound.
    :raises SymmetryError: symmetric reduction requested for an asymmetric posture/body.
    """
    cost = get_cost(cost)
    if amplitude_bound is not None:
        amplitude_bound = float(amplitude_bound)
        if not (np.isfinite(amplitude_bound) and amplitude_bound > 0):
            raise ValueError(f"amplitude_bound must be a number > 0 (rad^2) or None, got {amplitude_bound!r}")
    bm = _as_bilinear(model)
    key = (_model_key(bm), cost.name, amplitude_bound,
           bool(symmetric), tuple(float(x) for x in omega_range), int(grid_points), omega_rtol, amplitude_rtol,
           bool(verify))
    if use_cache and key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    t0 = time.perf_counter()
    prob = GaitProblem(bm, cost, symmetric=symmetric)
    sol = _Solver(prob, omega_range, grid_points, omega_rtol)
    for _attempt in range(4):
        if amplitude_bound is None:
            eps = 0.0
            p, lam_g = sol.at(0.0)
        else:
            eps, p, lam_g = _pareto(sol, amplitude_bound, amplitude_rtol)
        if not verify:
            lam_g = sol.grid.lam(eps)
            break
        # Verification: subdivide the cells near the optimum (within 1 %) 4-fold; a minimum the
        # coarse grid did not resolve (two minima within a cell) would show up here, and then the
        # search is repeated on the finer grid.
        lam_full = sol.grid.lam(eps)
        fin = np.isfinite(lam_full)
        m = float(np.min(lam_full[fin]))
        near = np.flatnonzero(fin & (lam_full <= m + 1e-2 * abs(m)))
        near = near[np.argsort(lam_full[near])][:6]
        xs = sol.grid.x
        cells = np.unique(np.concatenate([near - 1, near]))
        cells = cells[(cells >= 0) & (cells < xs.size - 1)]
        pts = np.concatenate([np.linspace(xs[k], xs[k + 1], 5)[1:-1] for k in cells])
        fine = _Grid(prob, np.exp(pts))
        merged, order = sol.grid.merged(fine)
        lam_m = np.concatenate([lam_full, fine.lam(eps)])[order]
        pm = _refine(prob, merged, lam_m, eps, sol.rtol)
        lam_g = lam_m
        better = pm.lam < p.lam - 1e-9 * abs(p.lam) and abs(np.log(pm.omega / p.omega)) > 1e-6
        sol.grid = merged
        if not better:
            break
        sol.history.clear()
    if p.at_edge:
        raise GaitError(
            f"the optimum lies at the edge of the swept range omega in [{omega_range[0]:g}, {omega_range[1]:g}] "
            f"rad/s (omega = {p.omega:.4g}); widen omega_range or bound the amplitude")
    res = _finish(bm, prob, p, eps, lam_g, sol.grid.omega, amplitude_bound, time.perf_counter() - t0)
    if not res.mean_cost > 0:
        # Every Table I cost is >= 0 for a gait that swims (the fluid dissipates power, the others
        # are squares), so a mean cost <= 0 is a numerical breakdown, not an optimum: with large
        # amplitude bounds the Pareto weight 1 - beta falls to ~1e-6 and the optimum's cost is lost
        # in rounding (power: -1.4 mW at a bound of 1e3 rad^2, -1.05 W at 1e12; +0.99 mW at 10).
        raise GaitError(
            f"the solver broke down at amplitude bound {amplitude_bound} rad^2: its optimum has mean {cost.name} "
            f"cost {res.mean_cost:.3g} <= 0, impossible for a swimming gait; use a smaller amplitude bound "
            "(the paper's is 10 rad^2)")
    if use_cache:
        _CACHE[key] = res
        while len(_CACHE) > _CACHE_MAX:
            _CACHE.popitem(last=False)
    return res


def _finish(bm, prob: GaitProblem, p: _Point, eps: float, lam_g, grid_omega, bound, seconds) -> GaitSolution:
    chain = bm.chain
    q_full = prob.T @ p.q
    theta_hat = p.theta
    z = np.concatenate([theta_hat, q_full])
    Pi = prob.cost.pi(chain, p.omega)
    two_mean = float(np.real(np.conj(z) @ Pi @ z))
    if not np.all(np.isfinite(z)) or not np.isfinite(two_mean):
        raise GaitError("the solver produced a non-finite gait")  # never let NaN reach a result
    beta = 1.0 / (1.0 + eps)
    one_minus = eps / (1.0 + eps)
    amp = float(np.real(np.conj(theta_hat) @ theta_hat))
    S = prob.S
    mirror = bool(S is not None and np.linalg.norm(S @ theta_hat - theta_hat) <= 1e-6 * np.linalg.norm(theta_hat))
    return GaitSolution(
        cost=prob.cost.name,
        omega=p.omega,
        period=2 * np.pi / p.omega,
        mean_cost=0.5 * two_mean,
        lam=beta * p.lam,
        beta=beta,
        one_minus_beta=one_minus,
        amplitude_sq=amp,
        amplitude_bound=bound,
        bound_active=eps > 0,
        torque_phasor=q_full,
        theta_phasor=theta_hat,
        eta=np.asarray(bm.eta, dtype=float).copy(),
        speed=float(bm.v_o[0]),
        actuated=tuple(chain.body.actuated),
        symmetric=prob.symmetric,
        mirror_symmetric=mirror,
        lam_curve_omega=np.asarray(grid_omega).copy(),
        lam_curve=beta * np.asarray(lam_g),
        constraint_residual=phasor_constraint_residual(bm, p.omega, theta_hat),
        solve_seconds=seconds,
    )


def pareto_curve(model, cost: str | Cost, bounds, *, symmetric: bool = False, **kw) -> dict:
    """Optimal mean cost versus amplitude bound (the Pareto front of Sec. III-C).

    :param bounds: amplitude bounds ||theta_hat||^2 to solve for.
    :returns: dict of arrays ``bound``, ``amplitude_sq``, ``mean_cost``, ``omega``, ``one_minus_beta``
        (NaN where the bound is unreachable or the optimum leaves the swept frequency range).
    """
    out = {k: [] for k in ("bound", "amplitude_sq", "mean_cost", "omega", "one_minus_beta")}
    for b in bounds:
        try:
            s = solve_gait(model, cost, amplitude_bound=float(b), symmetric=symmetric, **kw)
            vals = (b, s.amplitude_sq, s.mean_cost, s.omega, s.one_minus_beta)
        except GaitError:  # unreachable bound, or an optimum off the swept range
            vals = (b, np.nan, np.nan, np.nan, np.nan)
        for k, v in zip(out, vals):
            out[k].append(v)
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}
