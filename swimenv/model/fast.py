"""An O(n) alternative to the dense theta_ddot solve of :meth:`Chain.accelerations` (not wired in).

The mass matrix has the structure (appendix, docs/physics.md §6)

    J_theta = J + S H S + C H C = J + U W^-1 U^T,   U = [S L A, C L A] (n x 2(n-1)),
    W = blockdiag(T, T),  T = B^T M^-1 B  (tridiagonal),

because H = L A T^-1 A^T L. The Woodbury identity gives

    J_theta^-1 r = z - J^-1 U lam,   z = J^-1 r,   (W + U^T J^-1 U) lam = U^T z.

The capacitance matrix W + U^T J^-1 U is symmetric positive definite and, with the unknowns
interleaved per joint as (lam_s,k, lam_c,k), banded with half-bandwidth 3 (2 x 2 blocks, block
tridiagonal: joint k couples only to joints k +- 1 through the links they share). Physically lam are
the joint constraint forces. All N bodies of a batch are stacked into one banded SPD system (the
blocks of different bodies do not couple) and solved by a single LAPACK banded Cholesky call
(``scipy.linalg.solveh_banded``): O(N n) work, no Python loop over links or bodies.

The right-hand side (Coriolis and fluid terms) is built exactly as in :meth:`Chain.accelerations`;
those dense products with H and F are O(n^2) per body but are matrix-matrix products over the batch
(BLAS 3) and are not the dominant cost at n <= 100 (see ``benchmarks/bench_model.py``).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solveh_banded

from swimenv.model.chain import Chain

__all__ = ["solve_mass_matrix", "accelerations_fast"]


def _constants(chain: Chain):
    cache = getattr(chain, "_fast_constants", None)
    if cache is None:
        m = chain.m_i
        Tdiag = 1.0 / m[:-1] + 1.0 / m[1:]  # T = B^T M^-1 B
        Toff = -1.0 / m[1:-1]  # T[k, k+1]
        w = chain.l_i**2 / chain.J  # l_i^2 / J_i
        cache = (Tdiag, Toff, w)
        chain._fast_constants = cache  # plain attribute on the instance; Chain is not frozen
    return cache


def solve_mass_matrix(chain: Chain, theta: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve J_theta x = rhs for a batch in O(N n): theta, rhs of shape (N, n); returns x (N, n)."""
    theta = np.asarray(theta, dtype=float)
    rhs = np.asarray(rhs, dtype=float)
    N, n = theta.shape
    Tdiag, Toff, w = _constants(chain)
    s, c = np.sin(theta), np.cos(theta)
    l_ = chain.l_i
    ws2, wc2, wsc = w * s * s, w * c * c, w * s * c  # (N, n)
    nj = n - 1
    # diagonal 2x2 block of joint k: T_kk I + sum_{i = k, k+1} w_i g_i g_i^T, g_i = (s_i, c_i)
    D00 = Tdiag + ws2[:, :-1] + ws2[:, 1:]
    D11 = Tdiag + wc2[:, :-1] + wc2[:, 1:]
    D01 = wsc[:, :-1] + wsc[:, 1:]
    # coupling block joint k -> k+1 (shared link k+1): T_{k,k+1} I + w_{k+1} g_{k+1} g_{k+1}^T
    E00 = Toff + ws2[:, 1:-1]
    E11 = Toff + wc2[:, 1:-1]
    E01 = wsc[:, 1:-1]  # symmetric block: E10 = E01
    # upper banded storage, u = 3: ab[3 + i - j, j] = a[i, j]; column index 2k + a (a = s, c)
    ab = np.zeros((4, N, nj, 2))
    ab[3, :, :, 0] = D00
    ab[3, :, :, 1] = D11
    ab[2, :, :, 1] = D01  # (2k, 2k+1)
    ab[2, :, 1:, 0] = E01  # (2k+1, 2k+2): E[1, 0]
    ab[1, :, 1:, 0] = E00  # (2k, 2k+2)
    ab[1, :, 1:, 1] = E11  # (2k+1, 2k+3)
    ab[0, :, 1:, 1] = E01  # (2k, 2k+3): E[0, 1]
    ab = ab.reshape(4, N * nj * 2)
    z = rhs / chain.J
    lz = l_ * z
    q = np.empty((N, nj, 2))
    q[:, :, 0] = s[:, :-1] * lz[:, :-1] + s[:, 1:] * lz[:, 1:]  # (S L A)^T z
    q[:, :, 1] = c[:, :-1] * lz[:, :-1] + c[:, 1:] * lz[:, 1:]  # (C L A)^T z
    lam = solveh_banded(ab, q.reshape(-1), lower=False, check_finite=False).reshape(N, nj, 2)
    # (A lam)_i = lam_{i-1} + lam_i with lam_{-1} = lam_{n-1} = 0
    Al = np.zeros((N, n, 2))
    Al[:, :-1] += lam
    Al[:, 1:] += lam
    U_lam = l_ * (s * Al[:, :, 0] + c * Al[:, :, 1])
    return z - U_lam / chain.J


def accelerations_fast(chain: Chain, theta, dtheta, v, u=None) -> tuple[np.ndarray, np.ndarray]:
    """Same as :meth:`Chain.accelerations` (eq. 1), with the theta_ddot solve done in O(n)."""
    rhs, f = chain.applied_torque(theta, dtheta, v, u)
    return solve_mass_matrix(chain, theta, rhs), -f.on_v / chain.mass
