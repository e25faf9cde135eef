"""The periodic motion of a body whose joint angles are prescribed: the rotation and the velocity
that eq. (1) (or the bilinear eq. (3)) gives a K-harmonic shape, solved directly over one period,
with exact derivatives of period averages by the implicit function theorem.

Shape. The joint angles are phi(t) = phi_eta + sum_k Re[phi_hat_k e^{j k tau}], tau = omega t.
The link angles are theta = eta + vartheta_s(tau) + alpha(t) 1, with vartheta_s = P_phi (phi -
phi_eta) the deviation of zero link mean (``P_phi``: the first n - 1 columns of
[B^T; 1^T / n]^-1, the env's heading convention: the heading is the mean of theta - eta) and
alpha(t) the rotation of the whole body, which the dynamics decide.

Nonlinear model, eq. (1). The joint torques are internal (1^T B = 0), so the moment balance is
1^T (J_theta theta_ddot + G theta_dot^2 + R^T Gamma (R theta_dot + N v)) = 0 (springs and dampers
drop out, 1^T B = 0) and the force balance m v_dot + N^T Gamma (R theta_dot + N v) = 0. Both are
invariant under a rotation of the whole body (theta -> theta + c 1, v -> R(c) v). In the frame
turning with alpha, with r = alpha_dot and v = R(alpha) w:

    1^T tau(theta_s, theta_dot_s + r 1, theta_ddot_s + r_dot 1, w) = 0,
    m (w_dot + r J2 w) + f_v(theta_s, theta_dot_s + r 1, w) = 0,         J2 = [[0, -1], [1, 0]],

with tau the inverse dynamics (:meth:`Chain.inverse_dynamics`) and f_v the drag on the centre of
mass. r and w are T-periodic for any periodic shape: 3 periodic unknown functions. The mean turning
rate rho = mean(r) is zero for a body that swims straight; then alpha = alpha_tilde (zero mean,
the nominal heading) and the world velocity is R(alpha_tilde) w.

Bilinear model, eq. (3). It is linearised about eta, so it is not rotation invariant: the unknowns
are alpha(t) itself (periodic) and v(t), from 1^T tau_3 = 0 with tau_3 = J vartheta_ddot + D
vartheta_dot + K vartheta + L_vartheta v and m v_dot + E_vartheta^T vartheta_dot + C_vartheta v = 0.

Discretisation: Fourier collocation (spectral differentiation) on M equispaced points of one period
(M odd, so no Nyquist mode). The residual is solved by Newton's method; its Jacobian comes from
local Jacobians of the model's functions taken by complex step (exact to rounding: the Chain and
the bilinear model are analytic in their inputs). A period average Phi(x, p) of the solution x(p)
has the exact gradient dPhi/dp = Phi_p - lambda^T F_p with F_x^T lambda = Phi_x^T (adjoint).

Imports numpy and scipy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from swimenv.costs import Cost, get_cost
from swimenv.gait.lemma import GaitError
from swimenv.model.bilinear import BilinearModel
from swimenv.model.chain import Chain

__all__ = ["DYNAMICS", "HarmonicShape", "PeriodicProblem", "PeriodicState", "PeriodicSolveError",
           "spectral_derivative", "spectral_antiderivative", "reconstruction_matrix"]

DYNAMICS = ("nonlinear", "bilinear")
_CS = 1e-30  # complex step
_J2 = np.array([[0.0, -1.0], [1.0, 0.0]])
_STALL_OK = 1e-8  # residual (relative to the drag scale) accepted when Newton can reduce it no further


class PeriodicSolveError(GaitError):
    """Newton's method found no periodic solution for this shape."""


def spectral_derivative(M: int) -> np.ndarray:
    """d/dtau on M (odd) equispaced points of [0, 2 pi): the Fourier differentiation matrix."""
    if M % 2 == 0:
        raise ValueError(f"M must be odd, got {M}")
    h = 2 * np.pi / M
    k = np.arange(M)
    diff = k[:, None] - k[None, :]
    with np.errstate(divide="ignore"):
        D = 0.5 * (-1.0) ** diff / np.sin(diff * h / 2)
    D[k, k] = 0.0
    return D


def spectral_antiderivative(M: int) -> np.ndarray:
    """The zero-mean antiderivative on M (odd) points: S f has mean 0 and D S f = f - mean(f)."""
    kk = np.fft.fftfreq(M, 1.0 / M)
    mult = np.zeros(M, dtype=complex)
    nz = kk != 0
    mult[nz] = 1.0 / (1j * kk[nz])
    E = np.fft.fft(np.eye(M), axis=0)
    return np.real(np.fft.ifft(mult[:, None] * E, axis=0))


def reconstruction_matrix(n: int) -> np.ndarray:
    """P_phi (n, n-1): link deviations of zero mean from joint deviations (phi - phi_eta)."""
    B = np.zeros((n, n - 1))
    for i in range(n - 1):
        B[i, i], B[i + 1, i] = 1.0, -1.0
    R = np.linalg.inv(np.vstack([B.T, np.full((1, n), 1.0 / n)]))
    return R[:, : n - 1]


@dataclass(frozen=True)
class HarmonicShape:
    """phi(tau) = phi_eta + sum_k Re[phi_hat_k e^{j k tau}] sampled on M points, with its tau-derivatives.

    :ivar phasors: (K, l) complex joint phasors; :ivar tau: (M,) grid.
    :ivar dev, d1, d2: (M, l) phi - phi_eta and its first and second tau-derivatives.
    """

    phasors: np.ndarray
    tau: np.ndarray
    dev: np.ndarray
    d1: np.ndarray
    d2: np.ndarray

    @classmethod
    def sample(cls, phasors: np.ndarray, tau: np.ndarray) -> HarmonicShape:
        ph = np.atleast_2d(np.asarray(phasors, dtype=complex))
        k = np.arange(1, ph.shape[0] + 1)
        e = np.exp(1j * np.outer(tau, k))  # (M, K)
        dev = np.real(e @ ph)
        d1 = np.real((1j * k * e) @ ph)
        d2 = np.real((-(k**2) * e) @ ph)
        return cls(ph, np.asarray(tau), dev, d1, d2)


@dataclass(frozen=True)
class PeriodicState:
    """The periodic solution for one shape and frequency (see the module docstring).

    :ivar x: the collocation unknowns: (r or alpha (M), w_x (M), w_y (M)).
    :ivar alpha: (M,) rotation of the whole body (nonlinear: zero-mean alpha_tilde; bilinear: alpha).
    :ivar rate: (M,) alpha_dot (rad/s); :ivar rho: mean turning rate (rad/s, 0 for the bilinear model).
    :ivar v: (M, 2) centre-of-mass velocity in the world frame (m/s); :ivar v_mean: (2,).
    :ivar theta, dtheta, ddtheta: (M, n) link angles, rates, accelerations (world frame).
    :ivar tau_link: (M, n) link torques of the inverse dynamics; :ivar u: (M, l) joint torques.
    :ivar residual: max |F| of the collocation residual, relative to the drag scale.
    :ivar newton_iterations: Newton steps taken.
    """

    x: np.ndarray
    alpha: np.ndarray
    rate: np.ndarray
    rho: float
    v: np.ndarray
    v_mean: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    tau_link: np.ndarray
    u: np.ndarray
    residual: float
    newton_iterations: int


class PeriodicProblem:
    """The collocation problem for one model, cost and grid (see the module docstring).

    The optimiser's parameters are p = (Re phi_hat (K, l), Im phi_hat (K, l), omega), flattened.

    :param chain: the nonlinear model (its body; all joints must be actuated).
    :param eta: nominal link angles (n,).
    :param cost: Table I cost.
    :param harmonics: K >= 1.
    :param points: M, collocation points per period (odd; even values are rounded up).
    :param dynamics: ``"nonlinear"`` (eq. 1) or ``"bilinear"`` (eq. 3, needs ``bilinear``).
    :param bilinear: the :class:`BilinearModel` for ``dynamics="bilinear"``.
    :param steady_velocity: hold v constant over the period and impose only the period-mean force
        balance (the model behind Theorem 1: L_vartheta v_o in eq. (3)'s first row and the mean of its
        second row, eq. (5)); default False, the full periodic velocity.
    :raises GaitError: for unactuated joints (not supported: their angles would follow the dynamics).
    """

    def __init__(self, chain: Chain, eta, cost: str | Cost, *, harmonics: int = 1, points: int = 65,
                 dynamics: str = "nonlinear", bilinear: BilinearModel | None = None,
                 steady_velocity: bool = False) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        if dynamics == "bilinear" and bilinear is None:
            raise ValueError("dynamics='bilinear' needs the BilinearModel (bilinear=...)")
        n = chain.n
        if chain.body.n_actuated != n - 1:
            raise GaitError(
                f"the nonlinear gait optimiser needs every joint actuated (got {chain.body.n_actuated} of {n - 1}): "
                "unactuated joints would follow the dynamics, which this optimiser does not model")
        K = int(harmonics)
        if K < 1:
            raise ValueError(f"harmonics must be an integer >= 1, got {harmonics!r}")
        M = int(points) | 1
        if M < 4 * K + 1:
            raise ValueError(f"points must be >= 4 K + 1 = {4 * K + 1}, got {points}")
        self.chain, self.n, self.l, self.K, self.M = chain, n, n - 1, K, M
        self.eta = np.asarray(eta, dtype=float).copy()
        self.phi_eta = self.eta @ chain.B
        self.cost = get_cost(cost)
        self.dynamics = dynamics
        self.bm = bilinear
        self.nonlinear = dynamics == "nonlinear"
        self.steady = bool(steady_velocity)
        self.tau = 2 * np.pi * np.arange(M) / M
        self.D = spectral_derivative(M)
        self.D2 = self.D @ self.D
        self.S = spectral_antiderivative(M)
        self.P_phi = reconstruction_matrix(n)
        self.Pinv = chain.B_act_pinv
        k = np.arange(1, K + 1)
        self.k = k
        self.cos = np.cos(np.outer(self.tau, k))  # (M, K)
        self.sin = np.sin(np.outer(self.tau, k))
        self.mass = chain.mass
        self.n_params = 2 * K * self.l + 1
        # scale of the residual: drag of the body at 0.1 m/s (N) and its moment (N m)
        self._fscale = float(np.sum(chain.cn)) * 0.1
        self._mscale = self._fscale * float(np.sum(chain.l_i))

    # ------------------------------------------------------------------ parameters
    def split(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(phasors (K, l) complex, omega) from the flat parameter vector."""
        p = np.asarray(p, dtype=float)
        Kl = self.K * self.l
        ph = (p[:Kl] + 1j * p[Kl:2 * Kl]).reshape(self.K, self.l)
        return ph, float(p[-1])

    def join(self, phasors, omega: float) -> np.ndarray:
        """Flat parameter vector from phasors (K', l) (K' <= K, padded with zeros) and omega."""
        ph = np.zeros((self.K, self.l), dtype=complex)
        src = np.atleast_2d(np.asarray(phasors, dtype=complex))
        kk = min(self.K, src.shape[0])
        ph[:kk] = src[:kk]
        return np.concatenate([ph.real.ravel(), ph.imag.ravel(), [float(omega)]])

    def shape(self, p: np.ndarray) -> HarmonicShape:
        return HarmonicShape.sample(self.split(p)[0], self.tau)

    # ------------------------------------------------------------------ the model's local functions
    def _local(self, theta, dtheta, ddtheta, v):
        """Link torques tau (N, n) of the inverse dynamics and drag on the centre of mass f_v (N, 2)."""
        if self.nonlinear:
            ch = self.chain
            tau = np.einsum("bij,bj->bi", ch.mass_matrix(theta), ddtheta) - ch.applied_torque(theta, dtheta, v)[0]
            fv = ch.fluid(theta, dtheta, v).on_v
            return tau, fv
        bm = self.bm
        vt = theta - bm.eta
        tau = ddtheta @ bm.J.T + dtheta @ bm.D.T + vt @ bm.K.T + np.einsum("inm,bm,bi->bn", bm.Lam, vt, v)
        fv = np.einsum("bni,bn->bi", bm.E(vt), dtheta) + np.einsum("bij,bj->bi", bm.C(vt), v)
        return tau, fv

    def _local_jac(self, Z: tuple, dirs: np.ndarray):
        """Derivatives of (tau, f_v) at the M points Z = (theta, dtheta, ddtheta, v) along directions
        dirs (q, 3n+2) by complex step: returns (q, M, n) and (q, M, 2)."""
        n, M = self.n, self.M
        q = dirs.shape[0]
        base = np.concatenate(Z, axis=1)  # (M, 3n+2)
        if not self.nonlinear:
            pert = base[None, :, :] + 1j * _CS * dirs[:, None, :]
            pert = pert.reshape(q * M, 3 * n + 2)
            tau, fv = self._local(pert[:, :n], pert[:, n:2 * n], pert[:, 2 * n:3 * n], pert[:, 3 * n:])
            return np.imag(tau).reshape(q, M, n) / _CS, np.imag(fv).reshape(q, M, 2) / _CS
        # eq. (1): tau = J_theta(theta) theta_ddot - applied(theta, theta_dot, v). The inertia term is
        # linear in theta_ddot, so complex mass matrices are needed only along directions that move theta.
        ch = self.chain
        th, ddth = Z[0], Z[2]
        Jt = ch.mass_matrix(th)  # (M, n, n) real
        dtau = np.einsum("mij,qj->qmi", Jt, dirs[:, 2 * n:3 * n])
        pert = (base[None, :, :] + 1j * _CS * dirs[:, None, :]).reshape(q * M, 3 * n + 2)
        app, fl = ch.applied_torque(pert[:, :n], pert[:, n:2 * n], pert[:, 3 * n:])
        dtau -= np.imag(app).reshape(q, M, n) / _CS
        mv = np.flatnonzero(np.any(dirs[:, :n] != 0.0, axis=1))
        if mv.size:
            thc = (th[None] + 1j * _CS * dirs[mv, None, :n]).reshape(mv.size * M, n)
            dJ = np.imag(np.einsum("bij,bj->bi", ch.mass_matrix(thc), np.tile(ddth, (mv.size, 1)))) / _CS
            dtau[mv] += dJ.reshape(mv.size, M, n)
        return dtau, np.imag(fl.on_v).reshape(q, M, 2) / _CS

    # ------------------------------------------------------------------ kinematics of the unknowns
    def _kin(self, sh: HarmonicShape, omega: float, x: np.ndarray):
        """Local inputs Z = (theta, dtheta, ddtheta, v) of the model at the M points."""
        M = self.M
        a, w = x[:M], np.stack([x[M:2 * M], x[2 * M:]], axis=1)
        P = self.P_phi
        th = self.eta + sh.dev @ P.T
        dth = omega * (sh.d1 @ P.T)
        ddth = omega**2 * (sh.d2 @ P.T)
        if self.nonlinear:
            r = a
            dth = dth + r[:, None]
            ddth = ddth + (omega * (self.D @ r))[:, None]
        else:
            th = th + a[:, None]
            dth = dth + (omega * (self.D @ a))[:, None]
            ddth = ddth + (omega**2 * (self.D2 @ a))[:, None]
        return th, dth, ddth, w

    def residual(self, sh: HarmonicShape, omega: float, x: np.ndarray) -> np.ndarray:
        """The collocation residual F (3M,): moment balance, then the two force balances."""
        M = self.M
        Z = self._kin(sh, omega, x)
        tau, fv = self._local(*Z)
        w = Z[3]
        f = fv + self.mass * omega * (self.D @ w)
        if self.nonlinear:
            f = f + self.mass * x[:M, None] * (w @ _J2.T)
        if self.steady:  # v constant: the mean force balance and w_m - w_{m-1} = 0
            f = np.concatenate([f.mean(axis=0, keepdims=True), self.mass * omega * np.diff(w, axis=0)], axis=0)
        return np.concatenate([tau.sum(axis=1) / self._mscale, f[:, 0] / self._fscale, f[:, 1] / self._fscale])

    def _steady_rows(self, J: np.ndarray) -> np.ndarray:
        """Replace each force block's M rows by their mean (the first row); the others are set by the caller."""
        M = self.M
        J = J.copy()
        for c in range(2):
            blk = J[(1 + c) * M:(2 + c) * M]
            J[(1 + c) * M] = blk.mean(axis=0)
            J[(1 + c) * M + 1:(2 + c) * M] = 0.0
        return J

    def jacobian_x(self, sh: HarmonicShape, omega: float, x: np.ndarray) -> np.ndarray:
        """dF/dx (3M, 3M), from complex-step local Jacobians along the unknowns' directions."""
        n, M = self.n, self.M
        Z = self._kin(sh, omega, x)
        dirs = np.zeros((5, 3 * n + 2))
        dirs[0, :n] = 1.0  # theta += 1
        dirs[1, n:2 * n] = 1.0  # dtheta += 1
        dirs[2, 2 * n:3 * n] = 1.0  # ddtheta += 1
        dirs[3, 3 * n] = 1.0
        dirs[4, 3 * n + 1] = 1.0
        if self.nonlinear:
            dirs = dirs[1:]
        dt, df = self._local_jac(Z, dirs)
        Y = np.concatenate([dt.sum(axis=2, keepdims=True) / self._mscale, df / self._fscale], axis=2)  # (q, M, 3)
        J = np.zeros((3, M, 3, M))
        D, D2 = self.D, self.D2
        I = np.eye(M)
        if self.nonlinear:
            Y1, Y2, Yv = Y[0], Y[1], Y[2:]
            ablk = Y1.T[:, :, None] * I[None] + omega * Y2.T[:, :, None] * D[None]
        else:
            Y0, Y1, Y2, Yv = Y[0], Y[1], Y[2], Y[3:]
            ablk = (Y0.T[:, :, None] * I[None] + omega * Y1.T[:, :, None] * D[None]
                    + omega**2 * Y2.T[:, :, None] * D2[None])
        J[:, :, 0, :] = ablk
        for j in range(2):
            J[:, :, 1 + j, :] = Yv[j].T[:, :, None] * I[None]
        sc = self.mass / self._fscale
        for c in range(2):
            J[1 + c, :, 1 + c, :] += sc * omega * D
        if self.nonlinear:
            r = x[:M]
            w = np.stack([x[M:2 * M], x[2 * M:]], axis=1)
            J2w = w @ _J2.T  # (M, 2)
            for c in range(2):
                J[1 + c, :, 0, :] += sc * np.diag(J2w[:, c])
                for j in range(2):
                    if _J2[c, j] != 0.0:
                        J[1 + c, :, 1 + j, :] += sc * _J2[c, j] * np.diag(r)
        J = J.reshape(3 * M, 3 * M)
        if self.steady:
            J = self._steady_rows(J)
            Dm = np.zeros((M - 1, M))
            Dm[np.arange(M - 1), np.arange(1, M)] = 1.0
            Dm[np.arange(M - 1), np.arange(M - 1)] = -1.0
            for c in range(2):
                J[(1 + c) * M + 1:(2 + c) * M, (1 + c) * M:(2 + c) * M] = sc * omega * Dm
        return J

    def initial_guess(self, v0) -> np.ndarray:
        M = self.M
        v0 = np.asarray(v0, dtype=float)
        return np.concatenate([np.zeros(M), np.full(M, v0[0]), np.full(M, v0[1])])

    def solve(self, p: np.ndarray, x0: np.ndarray | None = None, *, tol: float = 1e-11,
              max_iter: int = 30) -> tuple[np.ndarray, tuple]:
        """Newton's method on F(x) = 0 for parameters p; returns (x, (lu, piv) of F_x at x).

        :raises PeriodicSolveError: no convergence.
        """
        sh = self.shape(p)
        omega = self.split(p)[1]
        x = self.initial_guess([-0.1, 0.0]) if x0 is None else np.array(x0, dtype=float)
        F = self.residual(sh, omega, x)
        for it in range(max_iter):  # noqa: B007 - read after the loop (newton_iterations)
            Jx = self.jacobian_x(sh, omega, x)
            lu = sla.lu_factor(Jx, check_finite=False)
            dx = sla.lu_solve(lu, F, check_finite=False)
            if not np.all(np.isfinite(dx)):
                raise PeriodicSolveError("Newton's method met a singular Jacobian")
            nF = np.max(np.abs(F))
            step = 1.0
            for _ in range(12):  # backtracking: accept the first step that reduces max |F|
                xn = x - step * dx
                Fn = self.residual(sh, omega, xn)
                if np.all(np.isfinite(Fn)) and np.max(np.abs(Fn)) < max(nF, tol):
                    break
                step *= 0.5
            else:
                if nF < _STALL_OK:  # rounding floor reached: converged as far as double precision allows
                    break
                raise PeriodicSolveError(f"Newton's method stalled at residual {nF:.3g}")
            x, F = xn, Fn
            if nF < tol:
                break
        else:
            F = self.residual(sh, omega, x)
            if np.max(np.abs(F)) > 1e3 * tol:
                raise PeriodicSolveError(f"no periodic solution: residual {np.max(np.abs(F)):.3g} after {max_iter} "
                                         "Newton steps")
        Jx = self.jacobian_x(sh, omega, x)
        self.newton_iterations = it + 1
        return x, sla.lu_factor(Jx, check_finite=False)

    # ------------------------------------------------------------------ the solution and its averages
    def state(self, p: np.ndarray, x: np.ndarray) -> PeriodicState:
        sh = self.shape(p)
        omega = self.split(p)[1]
        M = self.M
        Z = self._kin(sh, omega, x)
        tau, _ = self._local(*Z)
        u = tau @ self.Pinv.T
        th, dth, ddth, w = Z
        if self.nonlinear:
            r = x[:M]
            rho = float(r.mean())
            alpha = (self.S @ r) / omega
            c, s = np.cos(alpha), np.sin(alpha)
            v = np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1]], axis=1)
            th = th + alpha[:, None]
        else:
            alpha = x[:M].copy()
            r = omega * (self.D @ alpha)
            rho = 0.0
            v = w
        F = self.residual(sh, omega, x)
        return PeriodicState(x=x.copy(), alpha=alpha, rate=r, rho=rho, v=v, v_mean=v.mean(axis=0), theta=th,
                             dtheta=dth, ddtheta=ddth, tau_link=tau, u=u, residual=float(np.max(np.abs(F))),
                             newton_iterations=getattr(self, "newton_iterations", 0))

    def functionals(self, p: np.ndarray, x: np.ndarray, lu, *, gradient: bool = True):
        """Period averages and their exact gradients with respect to p.

        Returns ``values`` (dict: cost, vx, vy, rho, amplitude) and, with ``gradient``, ``grads``
        (dict of (n_params,) arrays). ``amplitude`` is 2 mean |vartheta - mean vartheta|^2 with
        vartheta = theta - eta the link deviations, rotation included (= sum_k |vartheta_hat_k|^2,
        the paper's ||theta_hat||^2 for one harmonic).
        """
        n, l, M = self.n, self.l, self.M
        sh = self.shape(p)
        omega = self.split(p)[1]
        Z = self._kin(sh, omega, x)
        th, dth, ddth, w = Z
        tau, fv = self._local(*Z)
        u = tau @ self.Pinv.T
        du = omega * (self.D @ u)
        vt_s = sh.dev @ self.P_phi.T  # (M, n) link deviation of the shape
        if self.nonlinear:
            r = x[:M]
            alpha = (self.S @ r) / omega
            vt = vt_s + alpha[:, None]
        else:
            alpha = x[:M]
            vt = th - self.eta
        # ---- values
        g = self.cost.integrand(self.chain, vt, dth, u, du)
        cost = float(g.mean())
        if self.nonlinear:
            c, s = np.cos(alpha), np.sin(alpha)
            vw = np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1]], axis=1)
            rho = float(r.mean())
        else:
            vw = w
            rho = 0.0
        vbar = vw.mean(axis=0)
        dvt = vt - vt.mean(axis=0)
        amp = float(2.0 * np.mean(np.sum(dvt * dvt, axis=1)))
        values = {"cost": cost, "vx": float(vbar[0]), "vy": float(vbar[1]), "rho": rho, "amplitude": amp}
        if not gradient:
            return values, None
        names = ("cost", "vx", "vy", "rho", "amplitude")
        R = len(names)
        nz = 3 * n + 2
        S = np.zeros((R, M, nz))  # sensitivity of each functional to the local inputs Z_m
        s_alpha = np.zeros((R, M))  # nonlinear: to alpha_tilde_m
        x_explicit = np.zeros((R, 3 * M))
        w_explicit = np.zeros(R)  # d/d omega, explicit
        # -- cost: integrand gradient by complex step over (vartheta, dtheta, u, du)
        q = 2 * n + 2 * l
        E = np.eye(q)
        base = np.concatenate([vt, dth, u, du], axis=1)
        pert = (base[None] + 1j * _CS * E[:, None, :]).reshape(q * M, q)
        gg = np.imag(self.cost.integrand(self.chain, pert[:, :n], pert[:, n:2 * n], pert[:, 2 * n:2 * n + l],
                                         pert[:, 2 * n + l:])).reshape(q, M).T / _CS / M  # (M, q)
        g_vt, g_dth, g_u, g_du = gg[:, :n], gg[:, n:2 * n], gg[:, 2 * n:2 * n + l], gg[:, 2 * n + l:]
        ubar = g_u + omega * (self.D.T @ g_du)  # (M, l): total sensitivity to u_m
        taubar = ubar @ self.Pinv  # (M, n): to tau_m
        w_explicit[0] += float(np.sum(g_du * (self.D @ u)))
        # dtheta sensitivity is direct; vartheta: for the bilinear model vartheta = theta - eta (Z's
        # theta); for the nonlinear one vartheta = vartheta_s + alpha_tilde
        S[0, :, n:2 * n] += g_dth
        S[0, :, :n] += g_vt
        if self.nonlinear:
            s_alpha[0] += g_vt.sum(axis=1)
        # tau's local Jacobian (all 3n+2 directions)
        dtau, dfv = self._local_jac(Z, np.eye(nz))  # (nz, M, n), (nz, M, 2)
        S[0] += np.einsum("mi,zmi->mz", taubar, dtau)
        # -- velocity
        if self.nonlinear:
            S[1, :, 3 * n] = c / M
            S[1, :, 3 * n + 1] = -s / M
            S[2, :, 3 * n] = s / M
            S[2, :, 3 * n + 1] = c / M
            s_alpha[1] = (-s * w[:, 0] - c * w[:, 1]) / M
            s_alpha[2] = (c * w[:, 0] - s * w[:, 1]) / M
            x_explicit[3, :M] = 1.0 / M
        else:
            S[1, :, 3 * n] = 1.0 / M
            S[2, :, 3 * n + 1] = 1.0 / M
        # -- amplitude
        S[4, :, :n] = 4.0 * dvt / M
        if self.nonlinear:
            s_alpha[4] = 4.0 * dvt.sum(axis=1) / M
        Phi_x, Phi_p = self._zmap(S, sh, omega, x)
        Phi_x += x_explicit
        Phi_p[:, -1] += w_explicit
        if self.nonlinear:  # alpha_tilde = S r / omega
            Phi_x[:, :M] += (s_alpha @ self.S) / omega
            Phi_p[:, -1] += -(s_alpha @ alpha) / omega
        # residual's parameter Jacobian: rows local in m
        Sf = np.zeros((3, M, M, nz))
        idx = np.arange(M)
        Sf[0, idx, idx] = np.einsum("zmi->mz", dtau) / self._mscale
        Sf[1, idx, idx] = dfv[:, :, 0].T / self._fscale
        Sf[2, idx, idx] = dfv[:, :, 1].T / self._fscale
        _, F_p = self._zmap(Sf.reshape(3 * M, M, nz), sh, omega, x)
        wv = np.stack([x[M:2 * M], x[2 * M:]], axis=1)
        F_p[M:2 * M, -1] += self.mass * (self.D @ wv[:, 0]) / self._fscale
        F_p[2 * M:, -1] += self.mass * (self.D @ wv[:, 1]) / self._fscale
        if self.steady:
            F_p = self._steady_rows(F_p)
            for c in range(2):
                F_p[(1 + c) * M + 1:(2 + c) * M, -1] = self.mass * np.diff(wv[:, c]) / self._fscale
        lam = sla.lu_solve(lu, Phi_x.T, trans=1, check_finite=False)  # F_x^T lam = Phi_x^T
        grad = Phi_p - lam.T @ F_p
        return values, {nm: grad[i] for i, nm in enumerate(names)}

    def _zmap(self, S: np.ndarray, sh: HarmonicShape, omega: float, x: np.ndarray):
        """Chain rule from local sensitivities S (R, M, 3n+2) to (d/dx (R, 3M), d/dp (R, n_params))."""
        n, l, M, K = self.n, self.l, self.M, self.K
        R = S.shape[0]
        Sth, Sdth, Sddth, Sv = S[:, :, :n], S[:, :, n:2 * n], S[:, :, 2 * n:3 * n], S[:, :, 3 * n:]
        dx = np.zeros((R, 3 * M))
        s1 = Sth.sum(axis=2)
        s2 = Sdth.sum(axis=2)
        s3 = Sddth.sum(axis=2)
        if self.nonlinear:
            dx[:, :M] = s2 + omega * (s3 @ self.D)
        else:
            dx[:, :M] = s1 + omega * (s2 @ self.D) + omega**2 * (s3 @ self.D2)
        dx[:, M:2 * M] = Sv[:, :, 0]
        dx[:, 2 * M:] = Sv[:, :, 1]
        P = self.P_phi
        Q0 = Sth @ P  # (R, M, l)
        Q1 = omega * (Sdth @ P)
        Q2 = omega**2 * (Sddth @ P)
        k = self.k
        C, Sn = self.cos, self.sin
        # phi_dev = sum_k a_k cos - b_k sin; d1 = sum -k a sin - k b cos; d2 = -k^2 (a cos - b sin)
        da = (np.einsum("rml,mk->rkl", Q0, C) - np.einsum("rml,mk->rkl", Q1, Sn * k)
              - np.einsum("rml,mk->rkl", Q2, C * k**2))
        db = (-np.einsum("rml,mk->rkl", Q0, Sn) - np.einsum("rml,mk->rkl", Q1, C * k)
              + np.einsum("rml,mk->rkl", Q2, Sn * k**2))
        d_om = np.einsum("rmi,mi->r", Sdth, sh.d1 @ P.T) + np.einsum("rmi,mi->r", Sddth, 2 * omega * (sh.d2 @ P.T))
        a = x[:M]
        if self.nonlinear:
            d_om += s3 @ (self.D @ a)
        else:
            d_om += s2 @ (self.D @ a) + s3 @ (2 * omega * (self.D2 @ a))
        dp = np.concatenate([da.reshape(R, K * l), db.reshape(R, K * l), d_om[:, None]], axis=1)
        return dx, dp
