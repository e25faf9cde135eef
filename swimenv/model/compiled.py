"""The compiled twin of the simulation core's control step (numba), beside the numpy reference.

One kernel call advances N bodies by one control period: the ``S`` RK4 substeps, the servo PD at
every RK4 stage, the RK4-stage-weighted integrals of the cost integrand, the joint power, the
positive joint power and the torque, and the divergence guard with freezing, exactly as
:meth:`swimenv.envs.core.SwimmerCore.step` (numpy) does them, for both dynamics:

* the nonlinear eq. (1) (:class:`swimenv.model.chain.Chain`) with its structure used rather than
  dense algebra: F = M^-1 B T^-1 A^T L and H = L A T^-1 A^T L are never formed, their mat-vecs are
  an O(n) solve with the constant tridiagonal T = B^T M^-1 B (factored once, LDL^T), and the
  theta_ddot solve is the Woodbury form of :mod:`swimenv.model.fast` (a banded SPD system of
  half-bandwidth 3 in the joint constraint forces, Cholesky-factored per body in O(n));
  one sin/cos per link per stage (the 36 distinct values at n = 18);
* the bilinear eq. (3) (:class:`swimenv.model.bilinear.BilinearModel`): dense mat-vecs with its
  coefficients (they are dense), the stiffness K = B K_J B^T as the tridiagonal it is.

Also compiled: the inverse dynamics (the left side of eq. (1), first row, and of eq. (3)) that the
expert's feedforward calls every step, and the self-contact clearance of
:mod:`swimenv.model.contact` (the smallest distance between non-adjacent link segments).

Everything is ``@njit(cache=True)``: a second process loads the machine code from
``__pycache__`` instead of compiling. ``error_model="numpy"`` gives IEEE results (a NaN, not an
exception) where the numpy code would produce them, so a diverging body is detected the same way.
Imports numpy and numba only; the numpy code stays the readable reference and the tests compare
the two (``tests/test_backend.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["COST_CODES", "pack_chain", "pack_bilinear", "control_step", "derivative", "inverse_dynamics_nonlinear",
           "inverse_dynamics_bilinear", "reference_states", "min_clearance", "finish_step", "observe"]

_JIT = dict(cache=True, error_model="numpy", boundscheck=False, nogil=True)

COST_CODES = {"perturbation": 0, "joint_deflection": 1, "bending_rate": 2, "torque": 3, "torque_rate": 4,
              "power": 5}

# rows of the per-link constant table ``vec`` (n columns; per-joint rows use the first n-1 or n-2)
_INVM, _L, _INVJ, _CT, _CN, _CR, _W, _KJ, _DJ, _TC, _TINVD, _TDIAG, _TOFF, _ETA, _E00, _E01, _J = range(17)
_NROWS = 17


def pack_chain(chain, eta) -> np.ndarray:
    """The constant table of a :class:`~swimenv.model.chain.Chain` for the kernels, (17, n) float64.

    :param chain: the body's model.
    :param eta: the nominal link angles (n,) (the bilinear model's expansion point; the nonlinear
        kernel reads only the chain rows).
    """
    n = chain.n
    m = chain.m_i
    v = np.zeros((_NROWS, n))
    v[_INVM] = 1.0 / m
    v[_L] = chain.l_i
    v[_INVJ] = 1.0 / chain.J
    v[_J] = chain.J
    v[_CT], v[_CN], v[_CR] = chain.ct, chain.cn, chain.cr
    v[_W] = chain.l_i ** 2 / chain.J
    v[_KJ, :n - 1] = chain.body.joint_stiffness
    v[_DJ, :n - 1] = chain.body.joint_damping
    # T = B^T M^-1 B, tridiagonal (n-1)x(n-1): diagonal and the off-diagonal T[k, k+1]
    tdiag = 1.0 / m[:-1] + 1.0 / m[1:]
    toff = -1.0 / m[1:-1]
    v[_TDIAG, :n - 1] = tdiag
    v[_TOFF, :n - 2] = toff
    # LDL^T of T: d_0 = T_00, c_k = T[k, k+1] / d_k, d_{k+1} = T_{k+1,k+1} - c_k T[k, k+1]
    d = np.empty(n - 1)
    c = np.empty(max(n - 2, 0))
    d[0] = tdiag[0]
    for k in range(n - 2):
        c[k] = toff[k] / d[k]
        d[k + 1] = tdiag[k + 1] - c[k] * toff[k]
    v[_TC, :n - 2] = c
    v[_TINVD, :n - 1] = 1.0 / d
    v[_ETA] = eta
    return v


def pack_bilinear(bm):
    """The coefficients of a :class:`~swimenv.model.bilinear.BilinearModel` for the kernels.

    Returns ``(mats, C1, C2, E0, C0)``: mats = the transposes of (J^-1, D, Lam_1, Lam_2, J)
    stacked (5, n, n) (so that a mat-vec runs over contiguous columns), C1 (2, 2, n), C2 (2, 2, n, n)
    or, when it is diagonal in its last two axes (each link's drag depends on its own angle),
    its diagonal as (2, 2, n, 1); E0 (n, 2), C0 (2, 2); fresh C-contiguous float64 arrays.
    """
    mats = np.array(np.stack([bm._Jinv.T, bm.D.T, bm.Lam[0].T, bm.Lam[1].T, bm.J.T]), dtype=float, order="C")
    n = bm.C2.shape[-1]
    diag = np.einsum("pqkk->pqk", bm.C2)
    if np.array_equal(bm.C2, np.einsum("pqk,km->pqkm", diag, np.eye(n))):
        C2 = np.array(diag[..., None], dtype=float, order="C")
    else:
        C2 = np.array(bm.C2, dtype=float, order="C")
    return (mats, np.array(bm.C1, dtype=float, order="C"), C2, np.array(bm.E0, dtype=float, order="C"),
            np.array(bm.C0, dtype=float, order="C"))


# ----------------------------------------------------------------------------- structured products
@njit(**_JIT)
def _tri_solve2(vec, r1, r2, nj):
    """Solve T q = r for two right-hand sides in place (LDL^T of the constant tridiagonal T)."""
    tc = vec[_TC]
    ti = vec[_TINVD]
    for k in range(1, nj):
        r1[k] -= tc[k - 1] * r1[k - 1]
        r2[k] -= tc[k - 1] * r2[k - 1]
    r1[nj - 1] *= ti[nj - 1]
    r2[nj - 1] *= ti[nj - 1]
    for k in range(nj - 2, -1, -1):
        r1[k] = r1[k] * ti[k] - tc[k] * r1[k + 1]
        r2[k] = r2[k] * ti[k] - tc[k] * r2[k + 1]


@njit(**_JIT)
def _AtL2(vec, x1, x2, r1, r2, n):
    """r = A^T L x (r_k = l_k x_k + l_{k+1} x_{k+1}) for two vectors."""
    l_ = vec[_L]
    for k in range(n - 1):
        r1[k] = l_[k] * x1[k] + l_[k + 1] * x1[k + 1]
        r2[k] = l_[k] * x2[k] + l_[k + 1] * x2[k + 1]


@njit(**_JIT)
def _LA2(vec, q1, q2, o1, o2, n):
    """o = L A q ((A q)_i = q_{i-1} + q_i, q_{-1} = q_{n-1} = 0) for two vectors."""
    l_ = vec[_L]
    o1[0] = l_[0] * q1[0]
    o2[0] = l_[0] * q2[0]
    for i in range(1, n - 1):
        o1[i] = l_[i] * (q1[i - 1] + q1[i])
        o2[i] = l_[i] * (q2[i - 1] + q2[i])
    o1[n - 1] = l_[n - 1] * q1[n - 2]
    o2[n - 1] = l_[n - 1] * q2[n - 2]


@njit(**_JIT)
def _F2(vec, x1, x2, o1, o2, r1, r2, n):
    """o = F x, F = M^-1 B T^-1 A^T L, for two vectors ((B q)_i = q_i - q_{i-1})."""
    _AtL2(vec, x1, x2, r1, r2, n)
    _tri_solve2(vec, r1, r2, n - 1)
    im = vec[_INVM]
    o1[0] = r1[0] * im[0]
    o2[0] = r2[0] * im[0]
    for i in range(1, n - 1):
        o1[i] = (r1[i] - r1[i - 1]) * im[i]
        o2[i] = (r2[i] - r2[i - 1]) * im[i]
    o1[n - 1] = -r1[n - 2] * im[n - 1]
    o2[n - 1] = -r2[n - 2] * im[n - 1]


@njit(**_JIT)
def _FT2(vec, x1, x2, o1, o2, r1, r2, n):
    """o = F^T x = L A T^-1 B^T M^-1 x for two vectors."""
    im = vec[_INVM]
    for k in range(n - 1):
        r1[k] = x1[k] * im[k] - x1[k + 1] * im[k + 1]
        r2[k] = x2[k] * im[k] - x2[k + 1] * im[k + 1]
    _tri_solve2(vec, r1, r2, n - 1)
    _LA2(vec, r1, r2, o1, o2, n)


@njit(**_JIT)
def _H2(vec, x1, x2, o1, o2, r1, r2, n):
    """o = H x, H = L A T^-1 A^T L, for two vectors."""
    _AtL2(vec, x1, x2, r1, r2, n)
    _tri_solve2(vec, r1, r2, n - 1)
    _LA2(vec, r1, r2, o1, o2, n)


@njit(**_JIT)
def _applied_nl(vec, th, dth, vx, vy, s, c, rhs, wk, n):
    """Eq. (1), first row, without inertia and input: rhs = -G theta_dot^2 - d - k - R^T Gamma (...).

    Fills s, c (sin, cos of theta) and rhs (n,); returns the total drag on the centre of mass
    (sum fx, sum fy). ``wk`` is scratch of at least 10 rows of n.
    """
    a1, a2, f1, f2, r1, r2, fx, fy, g1, g2 = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8], wk[9]
    for i in range(n):
        s[i] = math.sin(th[i])
        c[i] = math.cos(th[i])
        a1[i] = s[i] * dth[i]
        a2[i] = c[i] * dth[i]
    # link velocities E v + L_theta theta_dot: xd = vx + F (s dth), yd = vy - F (c dth)
    _F2(vec, a1, a2, f1, f2, r1, r2, n)
    ct, cn, cr = vec[_CT], vec[_CN], vec[_CR]
    sfx = 0.0
    sfy = 0.0
    for i in range(n):
        xd = vx + f1[i]
        yd = vy - f2[i]
        vt = c[i] * xd + s[i] * yd
        vn = -s[i] * xd + c[i] * yd
        ft = ct[i] * vt
        fn = cn[i] * vn
        fx[i] = c[i] * ft - s[i] * fn
        fy[i] = s[i] * ft + c[i] * fn
        sfx += fx[i]
        sfy += fy[i]
    _FT2(vec, fx, fy, g1, g2, r1, r2, n)  # on_theta = s F^T fx - c F^T fy + cr dth
    for i in range(n):
        w = dth[i] * dth[i]
        a1[i] = c[i] * w
        a2[i] = s[i] * w
    _H2(vec, a1, a2, f1, f2, r1, r2, n)  # Coriolis: s H (c w) - c H (s w)
    for i in range(n):
        on_theta = s[i] * g1[i] - c[i] * g2[i] + cr[i] * dth[i]
        rhs[i] = -(s[i] * f1[i] - c[i] * f2[i]) - on_theta
    # springs and dampers, k = B K_J B^T theta, d = B D_J B^T theta_dot: (B t)_i = t_i - t_{i-1}
    kj, dj = vec[_KJ], vec[_DJ]
    prev = 0.0
    for k in range(n - 1):
        t = kj[k] * (th[k] - th[k + 1]) + dj[k] * (dth[k] - dth[k + 1])
        rhs[k] -= t - prev
        prev = t
    rhs[n - 1] += prev
    return sfx, sfy


@njit(**_JIT)
def _joint_torque(u, act, rhs, n):
    """rhs += B_a u ((B x)_i = x_i - x_{i-1} over the actuated joints)."""
    for a in range(act.shape[0]):
        j = act[a]
        rhs[j] += u[a]
        rhs[j + 1] -= u[a]


@njit(**_JIT)
def _cpq(C0, C1, C2, vt, p, q, n):
    """Entry (p, q) of C_vt = C0 + C1 . vt + vt^T C2 vt (eq. 3)."""
    acc = C0[p, q]
    if C2.shape[3] == 1:  # C2 diagonal in (k, m), stored as C2[p, q, k, 0] (pack_bilinear)
        for k in range(n):
            acc += (C1[p, q, k] + C2[p, q, k, 0] * vt[k]) * vt[k]
        return acc
    for k in range(n):
        row = 0.0
        for m in range(n):
            row += C2[p, q, k, m] * vt[m]
        acc += (C1[p, q, k] + row) * vt[k]
    return acc


@njit(**_JIT)
def _deriv_bl(vec, mats, C1, C2, E0, C0, mass, act, y, u, dy, wk, n):
    """dy = f(y, u) of eq. (3) for one body:
    J vt_ddot = -D vt_dot - K vt - L_vt v + B u,  m v_dot = -(E_vt^T vt_dot + C_vt v)."""
    th = y[0:n]
    dth = y[n:2 * n]
    vx = y[2 * n + 2]
    vy = y[2 * n + 3]
    vt, rhs, lv0, lv1, ddv = wk[0], wk[1], wk[2], wk[3], wk[4]
    eta, kj = vec[_ETA], vec[_KJ]
    for i in range(n):
        vt[i] = th[i] - eta[i]
    # mats holds the transposes (pack_bilinear): column k of a matrix is the row mats[., k]
    JinvT, DT, Lam0T, Lam1T = mats[0], mats[1], mats[2], mats[3]
    for i in range(n):
        lv0[i] = 0.0
        lv1[i] = 0.0
        ddv[i] = 0.0
    for k in range(n):
        xk = vt[k]
        dk = dth[k]
        for i in range(n):
            lv0[i] += Lam0T[k, i] * xk
            lv1[i] += Lam1T[k, i] * xk
            ddv[i] += DT[k, i] * dk
    for i in range(n):
        rhs[i] = -ddv[i] - (lv0[i] * vx + lv1[i] * vy)
    prev = 0.0
    for k in range(n - 1):
        t = kj[k] * (vt[k] - vt[k + 1])
        rhs[k] -= t - prev
        prev = t
    rhs[n - 1] += prev
    _joint_torque(u, act, rhs, n)
    for i in range(n):
        dy[n + i] = 0.0
    for k in range(n):
        rk = rhs[k]
        for i in range(n):
            dy[n + i] += JinvT[k, i] * rk
    e0 = 0.0
    e1 = 0.0
    for i in range(n):
        e0 += (E0[i, 0] + lv0[i]) * dth[i]
        e1 += (E0[i, 1] + lv1[i]) * dth[i]
    for i in range(n):
        dy[i] = dth[i]
    dy[2 * n] = vx
    dy[2 * n + 1] = vy
    dy[2 * n + 2] = -(e0 + _cpq(C0, C1, C2, vt, 0, 0, n) * vx + _cpq(C0, C1, C2, vt, 0, 1, n) * vy) / mass
    dy[2 * n + 3] = -(e1 + _cpq(C0, C1, C2, vt, 1, 0, n) * vx + _cpq(C0, C1, C2, vt, 1, 1, n) * vy) / mass


# ----------------------------------------------------------------------------- eq. (1) for a block of bodies
# The nonlinear derivative's O(n) recurrences (the tridiagonal solves, the banded Cholesky) are
# serial chains; one body leaves the core waiting on their latency. BLK bodies go through them
# together (arrays (n, BLK), the body index innermost), so the chains run side by side in SIMD lanes.
# The block's width nb <= BLK is a run-time argument: a single env's body goes through alone
# (padding it to BLK bodies made 7/8 of its kernel time, issue 19).
BLK = 8


@njit(**_JIT)
def _tri_solve2_b(vec, r1, r2, nj, nb):
    tc = vec[_TC]
    ti = vec[_TINVD]
    for k in range(1, nj):
        t = tc[k - 1]
        for b in range(nb):
            r1[k, b] -= t * r1[k - 1, b]
            r2[k, b] -= t * r2[k - 1, b]
    t = ti[nj - 1]
    for b in range(nb):
        r1[nj - 1, b] *= t
        r2[nj - 1, b] *= t
    for k in range(nj - 2, -1, -1):
        t = ti[k]
        t2 = tc[k]
        for b in range(nb):
            r1[k, b] = r1[k, b] * t - t2 * r1[k + 1, b]
            r2[k, b] = r2[k, b] * t - t2 * r2[k + 1, b]


@njit(**_JIT)
def _AtL2_b(vec, x1, x2, r1, r2, n, nb):
    l_ = vec[_L]
    for k in range(n - 1):
        la, lb = l_[k], l_[k + 1]
        for b in range(nb):
            r1[k, b] = la * x1[k, b] + lb * x1[k + 1, b]
            r2[k, b] = la * x2[k, b] + lb * x2[k + 1, b]


@njit(**_JIT)
def _LA2_b(vec, q1, q2, o1, o2, n, nb):
    l_ = vec[_L]
    for b in range(nb):
        o1[0, b] = l_[0] * q1[0, b]
        o2[0, b] = l_[0] * q2[0, b]
    for i in range(1, n - 1):
        li = l_[i]
        for b in range(nb):
            o1[i, b] = li * (q1[i - 1, b] + q1[i, b])
            o2[i, b] = li * (q2[i - 1, b] + q2[i, b])
    for b in range(nb):
        o1[n - 1, b] = l_[n - 1] * q1[n - 2, b]
        o2[n - 1, b] = l_[n - 1] * q2[n - 2, b]


@njit(**_JIT)
def _F2_b(vec, x1, x2, o1, o2, r1, r2, n, nb):
    """o = F x for two blocks of vectors (see _F2)."""
    _AtL2_b(vec, x1, x2, r1, r2, n, nb)
    _tri_solve2_b(vec, r1, r2, n - 1, nb)
    im = vec[_INVM]
    for b in range(nb):
        o1[0, b] = r1[0, b] * im[0]
        o2[0, b] = r2[0, b] * im[0]
    for i in range(1, n - 1):
        mi = im[i]
        for b in range(nb):
            o1[i, b] = (r1[i, b] - r1[i - 1, b]) * mi
            o2[i, b] = (r2[i, b] - r2[i - 1, b]) * mi
    for b in range(nb):
        o1[n - 1, b] = -r1[n - 2, b] * im[n - 1]
        o2[n - 1, b] = -r2[n - 2, b] * im[n - 1]


@njit(**_JIT)
def _FT2_b(vec, x1, x2, o1, o2, r1, r2, n, nb):
    """o = F^T x for two blocks of vectors."""
    im = vec[_INVM]
    for k in range(n - 1):
        ma, mb = im[k], im[k + 1]
        for b in range(nb):
            r1[k, b] = x1[k, b] * ma - x1[k + 1, b] * mb
            r2[k, b] = x2[k, b] * ma - x2[k + 1, b] * mb
    _tri_solve2_b(vec, r1, r2, n - 1, nb)
    _LA2_b(vec, r1, r2, o1, o2, n, nb)


@njit(**_JIT)
def _deriv_nl_b(vec, Y, U, act, DY, W, band, lam, v3, n, mass, nb):
    """DY = f(Y, U) of eq. (1) for the first nb <= BLK bodies (rows of Y (BLK, 2n+4), U (BLK, l)).

    J_theta theta_ddot + G_theta theta_dot^2 + d + k + R^T Gamma (R theta_dot + N v) = B u and
    m v_dot + N^T Gamma (...) = 0, with F and H applied as O(n) solves and theta_ddot by Woodbury
    (swimenv.model.fast): a banded SPD system of half-bandwidth 3, Cholesky with reciprocal pivots.
    Scratch: W (16, n, BLK), band (2(n-1), 4, BLK), lam (2(n-1), BLK), v3 (5, BLK).
    """
    th, dth, s, c, a1, a2, f1, f2 = W[0], W[1], W[2], W[3], W[4], W[5], W[6], W[7]
    r1, r2, fx, fy, g1, g2, rhs, dd = W[8], W[9], W[10], W[11], W[12], W[13], W[14], W[15]
    vx, vy, sfx, sfy, pv = v3[0], v3[1], v3[2], v3[3], v3[4]
    for b in range(nb):
        for i in range(n):
            th[i, b] = Y[b, i]
            dth[i, b] = Y[b, n + i]
        vx[b] = Y[b, 2 * n + 2]
        vy[b] = Y[b, 2 * n + 3]
    for i in range(n):
        for b in range(nb):
            s[i, b] = math.sin(th[i, b])
            c[i, b] = math.cos(th[i, b])
        for b in range(nb):
            a1[i, b] = s[i, b] * dth[i, b]
            a2[i, b] = c[i, b] * dth[i, b]
    # link velocities E v + L_theta theta_dot: xd = vx + F (s dth), yd = vy - F (c dth)
    _F2_b(vec, a1, a2, f1, f2, r1, r2, n, nb)
    ct, cn, cr = vec[_CT], vec[_CN], vec[_CR]
    for b in range(nb):
        sfx[b] = 0.0
        sfy[b] = 0.0
    for i in range(n):
        cti, cni = ct[i], cn[i]
        for b in range(nb):
            xd = vx[b] + f1[i, b]
            yd = vy[b] - f2[i, b]
            vt = c[i, b] * xd + s[i, b] * yd
            vn = -s[i, b] * xd + c[i, b] * yd
            ft = cti * vt
            fn = cni * vn
            fx[i, b] = c[i, b] * ft - s[i, b] * fn
            fy[i, b] = s[i, b] * ft + c[i, b] * fn
            sfx[b] += fx[i, b]
            sfy[b] += fy[i, b]
    _FT2_b(vec, fx, fy, g1, g2, r1, r2, n, nb)  # on_theta = s F^T fx - c F^T fy + cr dth
    for i in range(n):
        for b in range(nb):
            w = dth[i, b] * dth[i, b]
            a1[i, b] = c[i, b] * w
            a2[i, b] = s[i, b] * w
    # Coriolis s H (c w) - c H (s w), H = L A T^-1 A^T L
    _AtL2_b(vec, a1, a2, r1, r2, n, nb)
    _tri_solve2_b(vec, r1, r2, n - 1, nb)
    _LA2_b(vec, r1, r2, f1, f2, n, nb)
    for i in range(n):
        cri = cr[i]
        for b in range(nb):
            on_theta = s[i, b] * g1[i, b] - c[i, b] * g2[i, b] + cri * dth[i, b]
            rhs[i, b] = -(s[i, b] * f1[i, b] - c[i, b] * f2[i, b]) - on_theta
    # springs and dampers B K_J B^T theta + B D_J B^T theta_dot: (B t)_i = t_i - t_{i-1}
    kj, dj = vec[_KJ], vec[_DJ]
    for b in range(nb):
        pv[b] = 0.0
    for k in range(n - 1):
        kk, dk = kj[k], dj[k]
        for b in range(nb):
            t = kk * (th[k, b] - th[k + 1, b]) + dk * (dth[k, b] - dth[k + 1, b])
            rhs[k, b] -= t - pv[b]
            pv[b] = t
    for b in range(nb):
        rhs[n - 1, b] += pv[b]
    for a in range(act.shape[0]):  # + B_a u
        j = act[a]
        for b in range(nb):
            rhs[j, b] += U[b, a]
            rhs[j + 1, b] -= U[b, a]
    # theta_ddot = J_theta^-1 rhs by Woodbury: (W + U^T J^-1 U) lam = U^T J^-1 rhs, unknowns
    # interleaved per joint (lam_s,k, lam_c,k); lower band band[j, d] = A[j, j - d]
    m = 2 * (n - 1)
    wv, ij, l_ = vec[_W], vec[_INVJ], vec[_L]
    td, to = vec[_TDIAG], vec[_TOFF]
    for k in range(n - 1):
        j = 2 * k
        wa, wb, ia, ib, la, lb, tdk = wv[k], wv[k + 1], ij[k], ij[k + 1], l_[k], l_[k + 1], td[k]
        tok = to[k - 1] if k > 0 else 0.0
        for b in range(nb):
            s0, c0, s1, c1 = s[k, b], c[k, b], s[k + 1, b], c[k + 1, b]
            ws0 = wa * s0 * s0
            wc0 = wa * c0 * c0
            wsc0 = wa * s0 * c0
            band[j, 0, b] = tdk + ws0 + wb * s1 * s1
            band[j + 1, 0, b] = tdk + wc0 + wb * c1 * c1
            band[j + 1, 1, b] = wsc0 + wb * s1 * c1
            band[j, 3, b] = 0.0
            if k > 0:  # coupling to joint k-1 through link k
                band[j, 1, b] = wsc0
                band[j, 2, b] = tok + ws0
                band[j + 1, 2, b] = tok + wc0
                band[j + 1, 3, b] = wsc0
            else:
                band[j, 1, b] = 0.0
                band[j, 2, b] = 0.0
                band[j + 1, 2, b] = 0.0
                band[j + 1, 3, b] = 0.0
            z0 = la * rhs[k, b] * ia
            z1 = lb * rhs[k + 1, b] * ib
            lam[j, b] = s0 * z0 + s1 * z1
            lam[j + 1, b] = c0 * z0 + c1 * z1
    # Cholesky in band storage, L[j, j - d] = band[j, d], pivots kept as reciprocals
    for j in range(m):
        for b in range(nb):
            l3 = band[j, 3, b] * band[j - 3, 0, b] if j >= 3 else 0.0
            l2 = 0.0
            if j >= 2:
                l2 = band[j, 2, b]
                if j >= 3:
                    l2 -= l3 * band[j - 2, 1, b]
                l2 *= band[j - 2, 0, b]
            l1 = 0.0
            if j >= 1:
                l1 = band[j, 1, b]
                if j >= 3:
                    l1 -= l3 * band[j - 1, 2, b]
                if j >= 2:
                    l1 -= l2 * band[j - 1, 1, b]
                l1 *= band[j - 1, 0, b]
            band[j, 3, b] = l3
            band[j, 2, b] = l2
            band[j, 1, b] = l1
            band[j, 0, b] = 1.0 / math.sqrt(band[j, 0, b] - l3 * l3 - l2 * l2 - l1 * l1)
    for j in range(m):  # L x = b
        for b in range(nb):
            acc = lam[j, b]
            if j >= 1:
                acc -= band[j, 1, b] * lam[j - 1, b]
            if j >= 2:
                acc -= band[j, 2, b] * lam[j - 2, b]
            if j >= 3:
                acc -= band[j, 3, b] * lam[j - 3, b]
            lam[j, b] = acc * band[j, 0, b]
    for j in range(m - 1, -1, -1):  # L^T x = b
        for b in range(nb):
            acc = lam[j, b]
            if j + 1 < m:
                acc -= band[j + 1, 1, b] * lam[j + 1, b]
            if j + 2 < m:
                acc -= band[j + 2, 2, b] * lam[j + 2, b]
            if j + 3 < m:
                acc -= band[j + 3, 3, b] * lam[j + 3, b]
            lam[j, b] = acc * band[j, 0, b]
    # theta_ddot = z - J^-1 U lam, (A lam)_i = lam_{i-1} + lam_i
    for i in range(n):
        li, iji = l_[i], ij[i]
        for b in range(nb):
            als = 0.0
            alc = 0.0
            if i > 0:
                als += lam[2 * (i - 1), b]
                alc += lam[2 * (i - 1) + 1, b]
            if i < n - 1:
                als += lam[2 * i, b]
                alc += lam[2 * i + 1, b]
            dd[i, b] = rhs[i, b] * iji - li * (s[i, b] * als + c[i, b] * alc) * iji
    for b in range(nb):
        for i in range(n):
            DY[b, i] = dth[i, b]
            DY[b, n + i] = dd[i, b]
        DY[b, 2 * n] = vx[b]
        DY[b, 2 * n + 1] = vy[b]
        DY[b, 2 * n + 2] = -sfx[b] / mass
        DY[b, 2 * n + 3] = -sfy[b] / mass


@njit(**_JIT)
def _servo(y, sp, act, kp, kd, lim, u, n):
    """u = clip(kp (sp - phi_a) - kd phi_a_dot, -lim, lim) (NaN passes, as np.clip)."""
    for a in range(act.shape[0]):
        j = act[a]
        phi = y[j] - y[j + 1]
        dphi = y[n + j] - y[n + j + 1]
        x = kp * (sp[a] - phi) - kd * dphi
        if x > lim[a]:
            x = lim[a]
        elif x < -lim[a]:
            x = -lim[a]
        u[a] = x


@njit(**_JIT)
def _integrands(cost, y, u, eta, act, n):
    """(cost integrand (Table I, not torque_rate), joint power, positive joint power) at one state."""
    p = 0.0
    pp = 0.0
    for a in range(act.shape[0]):
        j = act[a]
        pj = (y[n + j] - y[n + j + 1]) * u[a]
        p += pj
        if pj > 0.0:
            pp += pj
    cval = 0.0
    if cost == 0:
        for i in range(n):
            d = y[i] - eta[i]
            cval += d * d
    elif cost == 1:
        for i in range(n - 1):
            d = (y[i] - eta[i]) - (y[i + 1] - eta[i + 1])
            cval += d * d
    elif cost == 2:
        for i in range(n - 1):
            d = y[n + i] - y[n + i + 1]
            cval += d * d
    elif cost == 3:
        for a in range(u.shape[0]):
            cval += u[a] * u[a]
    elif cost == 5:
        cval = p
    return cval, p, pp


@njit(**_JIT)
def _bad(y, n, max_rate, max_speed, joint_limit):
    """The divergence guard of SwimmerCore._bad for one state."""
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return True
    for i in range(n):
        if abs(y[n + i]) > max_rate:
            return True
    vx = y[2 * n + 2]
    vy = y[2 * n + 3]
    if vx * vx + vy * vy > max_speed * max_speed:
        return True
    for i in range(n - 1):
        if abs(y[i] - y[i + 1]) > joint_limit:
            return True
    return False


@njit(**_JIT)
def control_step(y0, action, alive, prev_u, prev_valid, vec, mats, C1, C2, E0, C0, act, jl, sc):
    """Advance N bodies by one control period (the substep loop of SwimmerCore.step, compiled).

    Bodies go in blocks of BLK (the last block, and a single body, as a shorter block: no padding);
    everything but the nonlinear derivative runs body by body. Each body's arithmetic is the same
    whatever the block's width, so a body's result does not depend on N or on its neighbours.

    :param y0: (N, 2n+4) states [theta, theta_dot, com, v] at the start of the period (not modified).
    :param action: (N, l) actions in [-1, 1].
    :param alive: (N,) bool, bodies to commit (the others keep y0, their prev_u and prev_valid).
    :param prev_u, prev_valid: (N, l) the last substep's mean torque of the previous period, (N,) bool.
    :param vec: :func:`pack_chain`; ``mats, C1, C2, E0, C0``: :func:`pack_bilinear` (any shapes for dyn 0).
    :param act: (l,) int64 actuated joint indices.
    :param jl: (3, l) torque limits, servo ranges, nominal actuated joint angles phi_eta_a.
    :param sc: float64 scalars [dyn (0 nonlinear, 1 bilinear), mode (0 torque, 1 servo), cost code,
        S, h, dt, kp, kd, max_rate, max_speed, joint_limit, mass].
    :returns: (y (N, 2n+4), prev_u (N, l), prev_valid (N,), diverged now (N,), out (3, N): mean joint
        power, mean positive joint power, cost rate), as SwimmerCore.step's numpy loop computes them.
    """
    N, ny = y0.shape
    n = (ny - 4) // 2
    l_ = act.shape[0]
    dyn = int(sc[0])
    mode = int(sc[1])
    cost = int(sc[2])
    S = int(sc[3])
    h, dt, kp, kd = sc[4], sc[5], sc[6], sc[7]
    max_rate, max_speed, joint_limit, mass = sc[8], sc[9], sc[10], sc[11]
    lim, srange, phi_eta_a = jl[0], jl[1], jl[2]
    eta = vec[_ETA]
    y_out = np.empty((N, ny))
    pu_out = prev_u.copy()
    pv_out = prev_valid.copy()
    div_out = np.zeros(N, dtype=np.bool_)
    out = np.empty((3, N))
    m = 2 * (n - 1)
    W = np.empty((16, n, BLK))
    band = np.empty((m, 4, BLK))
    lam = np.empty((m, BLK))
    v3 = np.empty((5, BLK))
    wk = np.empty((5, n))
    K = np.empty((4, BLK, ny))
    YB, YS, YN = np.empty((BLK, ny)), np.empty((BLK, ny)), np.empty((BLK, ny))
    US = np.empty((4, BLK, l_))
    UC, SP, UL = np.empty((BLK, l_)), np.empty((BLK, l_)), np.empty((BLK, l_))
    cst, pst, ppst = np.empty((4, BLK)), np.empty((4, BLK)), np.empty((4, BLK))
    div = np.zeros(BLK, dtype=np.bool_)
    valid = np.zeros(BLK, dtype=np.bool_)
    acc_c, acc_p, acc_pp = np.empty(BLK), np.empty(BLK), np.empty(BLK)
    ubar = np.empty(l_)
    half = 0.5 * h
    h6 = h / 6.0
    servo = mode == 1
    for b0 in range(0, N, BLK):
        nb = min(BLK, N - b0)
        for bb in range(nb):
            src = b0 + bb
            for a in range(l_):
                SP[bb, a] = phi_eta_a[a] + action[src, a] * srange[a]
                UC[bb, a] = action[src, a] * lim[a]
                UL[bb, a] = prev_u[src, a]
            for i in range(ny):
                YB[bb, i] = y0[src, i]
            div[bb] = False
            valid[bb] = prev_valid[src]
            acc_c[bb] = 0.0
            acc_p[bb] = 0.0
            acc_pp[bb] = 0.0
        for _s in range(S):
            for st in range(4):
                # the stage states: y, y + h/2 k1, y + h/2 k2, y + h k3 (non-finite entries -> 0)
                fac = h if st == 3 else half
                for bb in range(nb):
                    if st == 0:
                        for i in range(ny):
                            YS[bb, i] = YB[bb, i]
                    else:
                        for i in range(ny):
                            x = YB[bb, i] + fac * K[st - 1, bb, i]
                            YS[bb, i] = x if math.isfinite(x) else 0.0
                    if servo:
                        _servo(YS[bb], SP[bb], act, kp, kd, lim, US[st, bb], n)
                    else:
                        for a in range(l_):
                            US[st, bb, a] = UC[bb, a]
                if dyn == 0:
                    _deriv_nl_b(vec, YS, US[st], act, K[st], W, band, lam, v3, n, mass, nb)
                else:
                    for bb in range(nb):
                        _deriv_bl(vec, mats, C1, C2, E0, C0, mass, act, YS[bb], US[st, bb], K[st, bb], wk, n)
                for bb in range(nb):
                    cst[st, bb], pst[st, bb], ppst[st, bb] = _integrands(cost, YS[bb], US[st, bb], eta, act, n)
            for bb in range(nb):
                for i in range(ny):
                    YN[bb, i] = YB[bb, i] + h6 * (((K[0, bb, i] + 2.0 * K[1, bb, i]) + 2.0 * K[2, bb, i]) + K[3, bb, i])
                # stage-weighted means over the substep
                acc_p[bb] += (((pst[0, bb] + 2.0 * pst[1, bb]) + 2.0 * pst[2, bb]) + pst[3, bb]) / 6.0
                acc_pp[bb] += (((ppst[0, bb] + 2.0 * ppst[1, bb]) + 2.0 * ppst[2, bb]) + ppst[3, bb]) / 6.0
                for a in range(l_):
                    ubar[a] = (((US[0, bb, a] + 2.0 * US[1, bb, a]) + 2.0 * US[2, bb, a]) + US[3, bb, a]) / 6.0
                if cost == 4:
                    # torque rate on the RK4 grid: du_s = (ubar_s - ubar_{s-1}) / h, 0 right after a reset
                    r = 0.0
                    if valid[bb]:
                        for a in range(l_):
                            du = (ubar[a] - UL[bb, a]) / h
                            r += du * du
                    acc_c[bb] += r
                else:
                    acc_c[bb] += (((cst[0, bb] + 2.0 * cst[1, bb]) + 2.0 * cst[2, bb]) + cst[3, bb]) / 6.0
                for a in range(l_):
                    UL[bb, a] = ubar[a]
                valid[bb] = True
                if not div[bb]:
                    if _bad(YN[bb], n, max_rate, max_speed, joint_limit):
                        div[bb] = True
                    else:
                        for i in range(ny):
                            YB[bb, i] = YN[bb, i]
        for bb in range(nb):
            b = b0 + bb
            power = acc_p[bb] / S
            if not servo:  # exact mean power of a held torque: u . (phi(t+dt) - phi(t)) / dt
                pw = 0.0
                for a in range(l_):
                    j = act[a]
                    pw += ((YB[bb, j] - y0[b, j]) - (YB[bb, j + 1] - y0[b, j + 1])) * UC[bb, a]
                power = pw / dt
            out[0, b] = power
            out[1, b] = acc_pp[bb] / S
            out[2, b] = power if cost == 5 else acc_c[bb] / S
            if alive[b]:
                for i in range(ny):
                    y_out[b, i] = YB[bb, i]
                for a in range(l_):
                    pu_out[b, a] = UL[bb, a]
                pv_out[b] = True
                div_out[b] = div[bb]
            else:
                for i in range(ny):
                    y_out[b, i] = y0[b, i]
    return y_out, pu_out, pv_out, div_out, out


# ----------------------------------------------------------------------------- checks and the expert
@njit(**_JIT)
def derivative(y, u, vec, mats, C1, C2, E0, C0, act, dyn, mass):
    """The state derivatives (N, 2n+4) of eq. (1) (dyn 0, in blocks of BLK as in control_step) or
    eq. (3) (dyn 1) under torques u (N, l)."""
    N, ny = y.shape
    n = (ny - 4) // 2
    l_ = u.shape[1]
    out = np.empty((N, ny))
    W = np.empty((16, n, BLK))
    band = np.empty((2 * (n - 1), 4, BLK))
    lam = np.empty((2 * (n - 1), BLK))
    v3 = np.empty((5, BLK))
    wk = np.empty((5, n))
    Y, U, DY = np.empty((BLK, ny)), np.empty((BLK, l_)), np.empty((BLK, ny))
    if dyn == 1:
        for b in range(N):
            _deriv_bl(vec, mats, C1, C2, E0, C0, mass, act, y[b], u[b], out[b], wk, n)
        return out
    for b0 in range(0, N, BLK):
        nb = min(BLK, N - b0)
        for bb in range(nb):
            Y[bb] = y[b0 + bb]
            U[bb] = u[b0 + bb]
        _deriv_nl_b(vec, Y, U, act, DY, W, band, lam, v3, n, mass, nb)
        for bb in range(nb):
            out[b0 + bb] = DY[bb]
    return out


@njit(**_JIT)
def reference_states(t, eta, hat_re, hat_im, omega, ramp):
    """theta*, theta*_dot, theta*_ddot (N, n) of :class:`swimenv.expert.reference.GaitReference` at
    times t (N,): eta + s(t) Re[theta_hat e^{j omega t}] (the amplitude scale folded into the
    phasor), s the C^2 smootherstep over ``ramp`` seconds (ramp <= 0: no ramp)."""
    N = t.shape[0]
    n = eta.shape[0]
    th, dth, ddth = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    w2 = omega * omega
    for b in range(N):
        co = math.cos(omega * t[b])
        si = math.sin(omega * t[b])
        s, ds, dds = 1.0, 0.0, 0.0
        if ramp > 0.0:
            x = min(max(t[b] / ramp, 0.0), 1.0)
            s = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
            ds = 30.0 * x * x * (1.0 - x) ** 2 / ramp
            dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (ramp * ramp)
        for i in range(n):
            g = hat_re[i] * co - hat_im[i] * si  # Re[theta_hat e^{j w t}]
            dg = -omega * (hat_re[i] * si + hat_im[i] * co)
            ddg = -w2 * g
            th[b, i] = eta[i] + s * g
            dth[b, i] = ds * g + s * dg
            ddth[b, i] = dds * g + 2.0 * ds * dg + s * ddg
    return th, dth, ddth


@njit(**_JIT)
def inverse_dynamics_nonlinear(theta, dtheta, ddtheta, v, vec, pinv):
    """Actuated joint torques pinv(B_a) tau (N, l) with tau the left side of eq. (1), first row:
    J_theta theta_ddot + G theta_dot^2 + d + k + R^T Gamma (R theta_dot + N v)."""
    N, n = theta.shape
    l_ = pinv.shape[0]
    u = np.empty((N, l_))
    wk = np.empty((13, n))
    s, c, rhs, tau = wk[10], wk[11], wk[12], np.empty(n)
    a1, a2, h1, h2 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    r1, r2 = np.empty(n), np.empty(n)
    Jd = vec[_J]
    for b in range(N):
        _applied_nl(vec, theta[b], dtheta[b], v[b, 0], v[b, 1], s, c, rhs, wk, n)
        dd = ddtheta[b]
        for i in range(n):
            a1[i] = s[i] * dd[i]
            a2[i] = c[i] * dd[i]
        _H2(vec, a1, a2, h1, h2, r1, r2, n)  # J_theta x = J x + S H S x + C H C x
        for i in range(n):
            tau[i] = Jd[i] * dd[i] + s[i] * h1[i] + c[i] * h2[i] - rhs[i]
        for a in range(l_):
            acc = 0.0
            for i in range(n):
                acc += pinv[a, i] * tau[i]
            u[b, a] = acc
    return u


@njit(**_JIT)
def inverse_dynamics_bilinear(vt, dvt, ddvt, v, mats, kj, pinv):
    """Actuated joint torques pinv(B_a) (J vt_ddot + D vt_dot + K vt + L_vt v) (N, l), eq. (3)."""
    N, n = vt.shape
    l_ = pinv.shape[0]
    u = np.empty((N, l_))
    tau = np.empty(n)
    DT, Lam0T, Lam1T, JT = mats[1], mats[2], mats[3], mats[4]
    for b in range(N):
        for i in range(n):
            tau[i] = 0.0
        for k in range(n):
            a_, d_, l0, l1 = ddvt[b, k], dvt[b, k], vt[b, k] * v[b, 0], vt[b, k] * v[b, 1]
            for i in range(n):
                tau[i] += JT[k, i] * a_ + DT[k, i] * d_ + (Lam0T[k, i] * l0 + Lam1T[k, i] * l1)
        prev = 0.0
        for k in range(n - 1):
            t = kj[k] * (vt[b, k] - vt[b, k + 1])
            tau[k] += t - prev
            prev = t
        tau[n - 1] -= prev
        for a in range(l_):
            acc = 0.0
            for i in range(n):
                acc += pinv[a, i] * tau[i]
            u[b, a] = acc
    return u


@njit(**_JIT)
def _clearance_body(theta, vec, xs, ys, cx, cy, r1, r2, cs, sn, n):
    """The smallest distance between non-adjacent link segments of one shape theta (n,)."""
    l_ = vec[_L]
    for i in range(n):
        cs[i] = math.cos(theta[i])
        sn[i] = math.sin(theta[i])
    # link centres x = -F cos(theta), y = -F sin(theta) (centre of mass at the origin)
    _F2(vec, cs, sn, cx, cy, r1, r2, n)
    for i in range(n):
        xs[i] = -cx[i] - l_[i] * cs[i]
        ys[i] = -cy[i] - l_[i] * sn[i]
    xs[n] = -cx[n - 1] + l_[n - 1] * cs[n - 1]
    ys[n] = -cy[n - 1] + l_[n - 1] * sn[n - 1]
    best = np.inf  # the smallest squared distance: sqrt is monotonic and correctly rounded, so
    # sqrt(min d^2) is min sqrt(d^2) exactly, with one sqrt instead of one per pair
    for i in range(n):
        for j in range(i + 2, n):
            p0x, p0y = xs[i], ys[i]
            d1x, d1y = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
            q0x, q0y = xs[j], ys[j]
            d2x, d2y = xs[j + 1] - xs[j], ys[j + 1] - ys[j]
            rx, ry = p0x - q0x, p0y - q0y
            a = d1x * d1x + d1y * d1y
            e = d2x * d2x + d2y * d2y
            f = d2x * rx + d2y * ry
            cc = d1x * rx + d1y * ry
            bb = d1x * d2x + d1y * d2y
            den = a * e - bb * bb
            s = 0.0
            if den > 1e-14 * a * e:
                s = min(max((bb * f - cc * e) / den, 0.0), 1.0)
            t = (bb * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-cc / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((bb - cc) / a, 0.0), 1.0)
            dx = p0x + s * d1x - (q0x + t * d2x)
            dy = p0y + s * d1y - (q0y + t * d2y)
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
    return math.sqrt(best)


@njit(**_JIT)
def min_clearance(theta, vec):
    """Smallest distance between non-adjacent link segments (links i, j >= i + 2), (N,) in m: the
    twin of :func:`swimenv.model.contact.min_clearance` (inf for n < 3)."""
    N, n = theta.shape
    out = np.empty(N)
    xs = np.empty(n + 1)
    ys = np.empty(n + 1)
    cx, cy = np.empty(n), np.empty(n)
    r1, r2 = np.empty(n), np.empty(n)
    cs, sn = np.empty(n), np.empty(n)
    for b in range(N):
        out[b] = _clearance_body(theta[b], vec, xs, ys, cx, cy, r1, r2, cs, sn, n)
    return out


# ----------------------------------------------------------------------------- the env's bookkeeping
# What SwimmerCore.step does after the substep loop (SwimmerCore._finish_numpy and _reward_numpy)
# and SwimmerCore.observe, body by body in one call each (the single env's step paid ~60 numpy
# calls for them, issue 19). Same arithmetic as the numpy code, in the same order, except the
# heading's mean: a sequential sum here, numpy's pairwise one there (they differ by ~1 ulp).
# A change of the reward in SwimmerCore._reward_numpy must be made here too (tests/test_backend.py
# compares the two).
@njit(**_JIT)
def _heading(y, b, eta, n):
    acc = 0.0
    for i in range(n):
        acc += y[b, i] - eta[i]
    return (acc / n + math.pi) % (2.0 * math.pi) - math.pi


@njit(**_JIT)
def finish_step(y0, y, alive, div_now, vbar_last, vbar_inner, com0, vec, sc, cost_rate, t, steps):
    """The bookkeeping of a control period for N bodies after :func:`control_step`, and the reward.

    :param y0, y: (N, 2n+4) states at the start and the end of the period.
    :param alive: (N,) bool, the bodies stepped; ``div_now`` (N,) bool, those that diverged in it.
    :param vbar_last, vbar_inner: (N, 2) the speed average's two stages before the period.
    :param com0: (N, 2) the centres of mass at the reset.
    :param vec: :func:`pack_chain`.
    :param sc: float64 scalars [dt, alpha (the speed average's), s (the target direction's sign, +-1),
        clearance (m; 0: no self-contact check), |target speed|, w_cost, w_speed, c_ref, reward_floor,
        max_steps, speed penalty (0 quadratic, 1 exact), speed_warmup (s)].
    :param cost_rate: (N,) the period's mean cost (control_step's); ``t`` (N,) the time at its end;
        ``steps`` (N,) int64 the steps taken, this one included.
    :returns: (contact now (N,) bool: stepped, not diverged, and closer than the clearance;
        v_step (N, 2) the period's mean velocity; vbar, inner (N, 2) the speed average's stages
        (the old ones for bodies not stepped); distance along the target direction since the reset
        (N,); heading (N,); reward (N,); terminated (N,) bool; truncated (N,) bool).
    """
    N, ny = y.shape
    n = (ny - 4) // 2
    dt, alpha, sgn, clearance = sc[0], sc[1], sc[2], sc[3]
    target, w_cost, w_speed, c_ref, floor = sc[4], sc[5], sc[6], sc[7], sc[8]
    max_steps, exact, warmup = int(sc[9]), sc[10] > 0.5, sc[11]
    vt0 = sgn * target  # v_target = (s, 0) |target speed|
    vt1 = 0.0 * target
    eta = vec[_ETA]
    reward = np.empty(N)
    terminated = np.zeros(N, dtype=np.bool_)
    truncated = np.zeros(N, dtype=np.bool_)
    contact = np.zeros(N, dtype=np.bool_)
    v_step = np.empty((N, 2))
    vbar = np.empty((N, 2))
    inner = np.empty((N, 2))
    dist = np.empty(N)
    heading = np.empty(N)
    xs = np.empty(n + 1)
    ys = np.empty(n + 1)
    cx, cy = np.empty(n), np.empty(n)
    r1, r2 = np.empty(n), np.empty(n)
    cs, sn = np.empty(n), np.empty(n)
    for b in range(N):
        if clearance > 0.0 and alive[b] and not div_now[b] and n >= 3:
            d = _clearance_body(y[b, :n], vec, xs, ys, cx, cy, r1, r2, cs, sn, n)
            contact[b] = d < clearance
        for k in range(2):
            v = (y[b, 2 * n + k] - y0[b, 2 * n + k]) / dt  # exact mean velocity over the period
            v_step[b, k] = v
            if alive[b]:  # w <- w + alpha (v_step - w), vbar <- vbar + alpha (w - vbar)
                w = vbar_inner[b, k] + alpha * (v - vbar_inner[b, k])
                inner[b, k] = w
                vbar[b, k] = vbar_last[b, k] + alpha * (w - vbar_last[b, k])
            else:
                inner[b, k] = vbar_inner[b, k]
                vbar[b, k] = vbar_last[b, k]
        dist[b] = (y[b, 2 * n] - com0[b, 0]) * sgn  # (com - com0) . (s, 0)
        heading[b] = _heading(y, b, eta, n)
        # the reward (SwimmerCore._reward_numpy): -w_cost c / c_ref - w_speed pen(|vbar - v*|^2 / |v*|^2)
        e0 = (vbar[b, 0] - vt0) / target
        e1 = (vbar[b, 1] - vt1) / target
        pen = e0 * e0 + e1 * e1
        if exact:
            pen = math.sqrt(pen)
        if warmup > 0.0 and not t[b] > warmup + 1e-9:
            pen = 0.0
        r = -w_cost * cost_rate[b] / c_ref - w_speed * pen
        if not math.isfinite(r):
            r = -floor
        r = max(r, -floor)
        term = div_now[b] or contact[b]
        if term:  # the rest of the episode at the floor, this step included
            r = -floor * (max_steps - steps[b] + 1)
        reward[b] = r
        terminated[b] = term
        truncated[b] = steps[b] >= max_steps and not term
    return contact, v_step, vbar, inner, dist, heading, reward, terminated, truncated


@njit(**_JIT)
def observe(y, vbar, t, phi_eta, vec, noise, scale, hi, sgn, clock):
    """The observations (N, obs_dim) float32 of SwimmerCore.observe: joint angles minus nominal,
    link rates, velocity and speed average along / across the target direction (sign ``sgn``), the
    heading, and sin / cos of ``clock`` t (``clock`` <= 0: none); plus ``noise`` (N, obs_dim) times
    ``scale`` (noise of shape (0, 0): none); non-finite entries 0, clipped to +-``hi``."""
    N, ny = y.shape
    n = (ny - 4) // 2
    m = hi.shape[0]
    eta = vec[_ETA]
    out = np.empty((N, m), dtype=np.float32)
    row = np.empty(m)
    noisy = noise.shape[0] > 0
    for b in range(N):
        for j in range(n - 1):
            row[j] = (y[b, j] - y[b, j + 1]) - phi_eta[j]
        for i in range(n):
            row[n - 1 + i] = y[b, n + i]
        row[2 * n - 1] = y[b, 2 * n + 2] * sgn
        row[2 * n] = y[b, 2 * n + 3] * sgn
        row[2 * n + 1] = vbar[b, 0] * sgn
        row[2 * n + 2] = vbar[b, 1] * sgn
        row[2 * n + 3] = _heading(y, b, eta, n)
        if clock > 0.0:
            ph = clock * t[b]
            row[2 * n + 4] = math.sin(ph)
            row[2 * n + 5] = math.cos(ph)
        for j in range(m):
            x = row[j]
            if noisy:
                x = x + noise[b, j] * scale[j]
            if not math.isfinite(x):
                x = 0.0
            xf = np.float32(x)
            if xf < -hi[j]:
                xf = -hi[j]
            elif xf > hi[j]:
                xf = hi[j]
            out[b, j] = xf
    return out
