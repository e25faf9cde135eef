"""The bilinear approximation, eq. (3), derived from the nonlinear model by exact differentiation.

Around a nominal posture (eta, v_o) with vartheta = theta - eta (paper Sec. II-B):

    J vartheta_ddot + D vartheta_dot + K vartheta + L_vartheta v = B u,
    m v_dot + E_vartheta^T vartheta_dot + C_vartheta v = 0,                        eq. (3)

with J = J_eta, D = B D_J B^T + R_eta^T Gamma R_eta, K = B K_J B^T, E_theta := R_theta^T Gamma N_theta
(n x 2) and E_vartheta its first-order expansion E_0 + [Lam_1 vartheta, Lam_2 vartheta],
L_vartheta = E_vartheta - E_0 (so L_vartheta e_i = Lam_i vartheta), and C_vartheta the
second-order expansion of N_theta^T Gamma N_theta.

Nothing here is re-typed from the appendix (whose bilinear formulas are garbled, docs/physics.md
section 3 item 7). Every coefficient is a derivative of :class:`~swimenv.model.chain.Chain`'s
functions at eta:

* first derivatives (J, D, Lam_i, C1) by the complex-step method, exact to rounding:
  f'(x) d = Im f(x + i h d) / h with h = 1e-30;
* second derivatives (C2) by Cauchy's integral formula: the Taylor coefficient of
  t -> f(eta + t d) of order 2 is the discrete Fourier coefficient of f on a circle of radius r
  in the complex t plane, exact up to aliasing O(r^M) and rounding O(eps / r^2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swimenv.model.chain import Chain
from swimenv.model.posture import NominalPosture

__all__ = ["BilinearModel", "bilinearize", "taylor_coefficient"]

_CS_STEP = 1e-30  # complex-step size (no subtractive cancellation, any tiny value works)


def taylor_coefficient(f, x0: np.ndarray, directions: np.ndarray, order: int, *, radius: float = 0.1,
                       points: int = 16) -> np.ndarray:
    """Taylor coefficients c_k of t -> f(x0 + t d) for a batch of directions d (Cauchy's formula).

    c_k = (1 / M) sum_m f(x0 + r w^m d) w^{-k m} / r^k,  w = exp(2 pi i / M).

    :param f: batched analytic function, (P, n) complex -> (P, ...) complex.
    :param x0: expansion point (n,).
    :param directions: (Q, n) directions.
    :param order: k >= 0.
    :returns: (Q, ...) real coefficients (the imaginary part is rounding noise for real f).
    """
    M = int(points)
    phase = np.exp(2j * np.pi * np.arange(M) / M)  # (M,)
    Q, n = directions.shape
    pts = x0[None, None, :] + radius * phase[None, :, None] * directions[:, None, :]  # (Q, M, n)
    vals = f(pts.reshape(Q * M, n))
    vals = vals.reshape((Q, M) + vals.shape[1:])
    weights = phase ** (-order) / (M * radius**order)
    coef = np.tensordot(weights, vals, axes=([0], [1]))  # (Q, ...)
    return np.real(coef)


@dataclass(frozen=True, eq=False)
class BilinearModel:
    """Coefficients of eq. (3) and its batched right-hand side.

    :ivar chain: the nonlinear model the coefficients were derived from.
    :ivar eta: nominal link angles (n,); :ivar v_o: nominal velocity (2,); :ivar mass: m.
    :ivar J, D, K: (n, n) inertia, damping (fluid + joints) and stiffness of the shape equation.
    :ivar E0: E_0 = R_eta^T Gamma N_eta, (n, 2).
    :ivar Lam: (2, n, n), L_vartheta e_i = Lam[i] vartheta (Lam[0] is the paper's Lambda_1).
    :ivar C0, C1, C2: C_vartheta = C0 + C1 . vartheta + vartheta^T C2 vartheta with shapes
        (2, 2), (2, 2, n), (2, 2, n, n) (C2 symmetric in its last two axes).
    """

    chain: Chain
    eta: np.ndarray
    v_o: np.ndarray
    mass: float
    J: np.ndarray
    D: np.ndarray
    K: np.ndarray
    E0: np.ndarray
    Lam: np.ndarray
    C0: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    _Jinv: np.ndarray = field(repr=False, default=None)

    # eq. (5) notation: e_i^T C_vartheta e_1 = a_i + b_i^T vartheta + vartheta^T C_i vartheta
    @property
    def a(self) -> np.ndarray:
        """a_i, shape (2,)."""
        return self.C0[:, 0]

    @property
    def b(self) -> np.ndarray:
        """b_i, shape (2, n)."""
        return self.C1[:, 0, :]

    @property
    def Cq(self) -> np.ndarray:
        """C_i, shape (2, n, n)."""
        return self.C2[:, 0]

    @property
    def n(self) -> int:
        return self.chain.n

    def E(self, vartheta: np.ndarray) -> np.ndarray:
        """E_vartheta = E_0 + [Lam_1 vartheta, Lam_2 vartheta], batched (N, n, 2)."""
        return self.E0[None] + np.einsum("inm,bm->bni", self.Lam, vartheta)

    def C(self, vartheta: np.ndarray) -> np.ndarray:
        """C_vartheta, batched (N, 2, 2)."""
        return (self.C0[None] + np.einsum("ijk,bk->bij", self.C1, vartheta)
                + np.einsum("bk,ijkl,bl->bij", vartheta, self.C2, vartheta))

    def accelerations(self, vartheta, dvartheta, v, u=None) -> tuple[np.ndarray, np.ndarray]:
        """Batched eq. (3): (vartheta_ddot, v_dot) for (N, n), (N, n), (N, 2), (N, l) inputs.

        The actual v enters L_vartheta v (not v_o), as the paper writes it.
        """
        rhs = -(dvartheta @ self.D.T) - (vartheta @ self.K.T) - np.einsum("inm,bm,bi->bn", self.Lam, vartheta, v)
        if u is not None:
            rhs = rhs + u @ self.chain.B_act.T
        dd = rhs @ self._Jinv.T
        a = np.einsum("bni,bn->bi", self.E(vartheta), dvartheta)
        dv = -(a + np.einsum("bij,bj->bi", self.C(vartheta), v)) / self.mass
        return dd, dv

    def velocity_terms(self, theta: np.ndarray, dtheta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a, C) of m v_dot + a + C v = 0 from eq. (3), second row, for absolute angles theta.

        Pass as ``enforced_gait(..., terms=model.velocity_terms)``.
        """
        vt = theta - self.eta
        return np.einsum("bni,bn->bi", self.E(vt), dtheta), self.C(vt)


def bilinearize(posture: NominalPosture, *, radius: float = 0.1, points: int = 16) -> BilinearModel:
    """Derive eq. (3) at a nominal posture from the nonlinear model by exact differentiation.

    :param posture: the nominal posture (its ``body`` carries the springs K_J).
    :param radius, points: Cauchy-circle parameters for the second derivatives of C_theta.
    """
    if not isinstance(posture, NominalPosture):
        raise TypeError(f"posture must be a NominalPosture, got {type(posture).__name__}")
    chain = Chain(posture.body)
    n = chain.n
    eta = np.asarray(posture.eta, dtype=float)
    v_o = np.asarray(posture.velocity, dtype=float)
    eye = np.eye(n)
    units = np.eye(2)

    # J = J_eta
    J = chain.mass_matrix(eta[None])[0]
    # D = B D_J B^T + R^T Gamma R: the drag on theta is linear in theta_dot; its columns are the
    # responses to unit rates.
    D = chain.D + chain.fluid(np.tile(eta, (n, 1)), eye, np.zeros((n, 2))).on_theta.T
    K = chain.K.copy()

    def E_cols(theta):  # E_theta = R^T Gamma N (n x 2) for a batch of theta: (P, n, 2)
        P = theta.shape[0]
        z = np.zeros_like(theta)
        return np.stack([chain.fluid(theta, z, np.tile(units[i], (P, 1))).on_theta for i in range(2)], axis=2)

    def C_mat(theta):  # C_theta = N^T Gamma N (2 x 2) for a batch: (P, 2, 2)
        P = theta.shape[0]
        z = np.zeros_like(theta)
        return np.stack([chain.fluid(theta, z, np.tile(units[j], (P, 1))).on_v for j in range(2)], axis=2)

    E0 = E_cols(eta[None])[0]
    C0 = C_mat(eta[None])[0]
    # First derivatives by complex step: d/dtheta_k.
    pert = eta[None, :] + 1j * _CS_STEP * eye  # (n, n): row k perturbs theta_k
    dE = np.imag(E_cols(pert)) / _CS_STEP  # (k, n, i)
    Lam = np.transpose(dE, (2, 1, 0))  # Lam[i][:, k] = d(E e_i)/d theta_k
    dC = np.imag(C_mat(pert)) / _CS_STEP  # (k, i, j)
    C1 = np.transpose(dC, (1, 2, 0))
    # Second-order Taylor coefficients: c2(d) = d^T C2 d with C2 the symmetric form (half-Hessian).
    # Diagonal first (directions e_k); then probe with random directions whether the off-diagonal
    # part vanishes (each link's drag depends on its own angle only), and compute the pairs
    # e_k + e_l only when it does not: O(n) instead of O(n^2) evaluations for the chain.
    diag = taylor_coefficient(C_mat, eta, eye, 2, radius=radius, points=points)  # (n, 2, 2) = C2[k, k]
    C2 = np.zeros((2, 2, n, n))
    C2[:, :, np.arange(n), np.arange(n)] = np.transpose(diag, (1, 2, 0))
    probes = np.random.default_rng(0).standard_normal((4, n)) / np.sqrt(n)
    c2p = taylor_coefficient(C_mat, eta, probes, 2, radius=radius, points=points)
    pred = np.einsum("qk,kij,qk->qij", probes, diag, probes)
    scale = np.abs(diag).max() + np.finfo(float).tiny
    if np.abs(c2p - pred).max() > 1e-10 * scale:
        iu, ju = np.triu_indices(n, k=1)
        c2 = taylor_coefficient(C_mat, eta, eye[iu] + eye[ju], 2, radius=radius, points=points)
        off = 0.5 * (c2 - diag[iu] - diag[ju])  # C2[k, l] = C2[l, k]
        C2[:, :, iu, ju] = np.transpose(off, (1, 2, 0))
        C2[:, :, ju, iu] = np.transpose(off, (1, 2, 0))
    return BilinearModel(chain=chain, eta=eta.copy(), v_o=v_o.copy(), mass=chain.mass, J=J, D=D, K=K, E0=E0,
                         Lam=Lam, C0=C0, C1=C1, C2=C2, _Jinv=np.linalg.inv(J))
