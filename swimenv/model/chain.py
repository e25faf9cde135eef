"""Kinematics and the nonlinear equations of motion (1) of the planar n-link chain.

Notation follows the paper's appendix (with the typos of docs/physics.md §3 fixed):

* ``theta`` (n,) absolute link angles, ``v`` (2,) velocity of the centre of mass.
* A, B (n x (n-1)): ``A.T`` sums neighbouring entries, ``B.T`` differences them, so
  ``phi = B.T @ theta`` are the joint angles theta_i - theta_{i+1} and ``B @ u`` maps joint
  torques to link torques (+u_i on link i, -u_i on link i+1).
* Link centres: ``x = e x_c - F cos(theta)``, ``y = e y_c - F sin(theta)`` with
  F = M^-1 B (B^T M^-1 B)^-1 A^T L, so link velocities are ``E v + L_theta theta_dot`` with
  L_theta = [F S; -F C].
* Kinetic energy: 1/2 m |v|^2 + 1/2 theta_dot^T J_theta theta_dot with
  J_theta = J + S H S + C H C, H = F^T M F = L A (B^T M^-1 B)^-1 A^T L.
* Fluid (resistive force theory, gamma(x) = Gamma x): link-local velocities
  R_theta theta_dot + N_theta v = [Omega_theta (L_theta theta_dot + E v); theta_dot] and
  Gamma = diag(C_t, C_n, C_n L^2 / 3).

Every dynamics function takes a leading batch axis: ``theta`` of shape (N, n) etc. They work
with complex arrays too (only analytic numpy functions are used), which the bilinear
derivation uses for complex-step differentiation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swimenv.model.body import BodyParams

__all__ = ["Chain", "FluidForces", "as_batch"]


def as_batch(name: str, x, width: int, *, allow_complex: bool = False) -> np.ndarray:
    """Validate an array of shape (width,) or (N, width) and return it as (N, width).

    :raises ValueError: wrong shape or non-finite entries, naming the argument.
    """
    arr = np.asarray(x)
    if not allow_complex or not np.iscomplexobj(arr):
        arr = np.asarray(arr, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


@dataclass(frozen=True)
class FluidForces:
    """Resistive fluid forces on every link (forces the fluid exerts *on* the body are minus these).

    ``tangential`` and ``normal`` are the link-local drag forces C_t v_t and C_n v_n (N),
    ``fx``/``fy`` the same drag expressed in the global frame, ``torque`` the rotational drag
    C_n L^2/3 theta_dot on each link (N m), ``on_theta`` the generalized drag R^T Gamma (R
    theta_dot + N v) and ``on_v`` the total drag N^T Gamma (...) on the centre of mass, and
    ``power`` the power dissipated by the fluid (W), all with a leading batch axis.
    """

    tangential: np.ndarray
    normal: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    torque: np.ndarray
    on_theta: np.ndarray
    on_v: np.ndarray
    power: np.ndarray


class Chain:
    """The constant matrices of the appendix for one body, and the batched model functions.

    :param body: the body parameters (:class:`BodyParams`).
    """

    def __init__(self, body: BodyParams) -> None:
        if not isinstance(body, BodyParams):
            raise TypeError(f"body must be a BodyParams, got {type(body).__name__}")
        self.body = body
        n = body.n_links
        self.n = n
        A = np.zeros((n, n - 1))
        B = np.zeros((n, n - 1))
        for i in range(n - 1):
            A[i, i] = A[i + 1, i] = 1.0
            B[i, i], B[i + 1, i] = 1.0, -1.0
        self.A, self.B = A, B
        self.B_act = B[:, list(body.actuated)]  # maps actuated joint torques to link torques
        self.m_i = body.link_masses
        self.mass = float(body.link_masses.sum())
        self.l_i = body.half_lengths
        Minv = np.diag(1.0 / self.m_i)
        L = np.diag(self.l_i)
        T = B.T @ Minv @ B  # tridiagonal (n-1)x(n-1)
        self.F = Minv @ B @ np.linalg.solve(T, A.T @ L)
        self.H = L @ A @ np.linalg.solve(T, A.T @ L)
        self.J = body.inertias.copy()
        self.ct = body.c_tangential.copy()
        self.cn = body.c_normal.copy()
        self.cr = body.c_normal * self.l_i**2 / 3.0  # rotational drag of a rod of length 2 l_i
        self.K = B @ np.diag(body.joint_stiffness) @ B.T  # k_theta = B K_J B^T theta
        self.D = B @ np.diag(body.joint_damping) @ B.T  # d = B D_J B^T theta_dot
        self.Gamma = np.concatenate([self.ct, self.cn, self.cr])

    # ------------------------------------------------------------------ kinematics
    def link_positions(self, theta, com=None) -> tuple[np.ndarray, np.ndarray]:
        """Link centre positions x, y of shape (N, n) for link angles and centre of mass (N, 2)."""
        theta = np.atleast_2d(theta)
        com = np.zeros((theta.shape[0], 2)) if com is None else np.atleast_2d(com)
        x = com[:, :1] - np.cos(theta) @ self.F.T
        y = com[:, 1:2] - np.sin(theta) @ self.F.T
        return x, y

    def link_velocities(self, theta, dtheta, v) -> tuple[np.ndarray, np.ndarray]:
        """Link centre velocities (N, n) each: E v + L_theta theta_dot."""
        s, c = np.sin(theta), np.cos(theta)
        xd = v[:, :1] + (s * dtheta) @ self.F.T
        yd = v[:, 1:2] - (c * dtheta) @ self.F.T
        return xd, yd

    def joint_positions(self, theta, com=None) -> tuple[np.ndarray, np.ndarray]:
        """Positions of the n + 1 link end points (tail of link 1 ... head of link n), (N, n+1)."""
        theta = np.atleast_2d(theta)
        x, y = self.link_positions(theta, com)
        c, s = np.cos(theta), np.sin(theta)
        xs = np.concatenate([x - self.l_i * c, x[:, -1:] + self.l_i[-1] * c[:, -1:]], axis=1)
        ys = np.concatenate([y - self.l_i * s, y[:, -1:] + self.l_i[-1] * s[:, -1:]], axis=1)
        return xs, ys

    def mass_matrix(self, theta) -> np.ndarray:
        """J_theta = J + S H S + C H C, shape (N, n, n)."""
        s, c = np.sin(theta), np.cos(theta)
        Jt = self.H * (c[:, :, None] * c[:, None, :] + s[:, :, None] * s[:, None, :])
        idx = np.arange(self.n)
        Jt[:, idx, idx] += self.J
        return Jt

    def coriolis(self, theta, dtheta) -> np.ndarray:
        """G_theta applied to theta_dot squared: (S H C - C H S) theta_dot^2, shape (N, n)."""
        s, c = np.sin(theta), np.cos(theta)
        w = dtheta * dtheta
        return s * ((c * w) @ self.H.T) - c * ((s * w) @ self.H.T)

    def fluid(self, theta, dtheta, v) -> FluidForces:
        """Resistive forces for a batch of states (gamma(x) = Gamma x)."""
        s, c = np.sin(theta), np.cos(theta)
        xd, yd = self.link_velocities(theta, dtheta, v)
        vt = c * xd + s * yd
        vn = -s * xd + c * yd
        ft = self.ct * vt
        fn = self.cn * vn
        tq = self.cr * dtheta
        fx = c * ft - s * fn
        fy = s * ft + c * fn
        on_theta = s * (fx @ self.F) - c * (fy @ self.F) + tq
        on_v = np.stack([fx.sum(axis=1), fy.sum(axis=1)], axis=1)
        power = (ft * vt + fn * vn + tq * dtheta).sum(axis=1)
        return FluidForces(ft, fn, fx, fy, tq, on_theta, on_v, power)

    def spring_torque(self, theta) -> np.ndarray:
        """k_theta = B K_J B^T theta (rest angles straight), shape (N, n)."""
        return theta @ self.K.T

    def damping_torque(self, dtheta) -> np.ndarray:
        """d = B D_J B^T theta_dot, shape (N, n)."""
        return dtheta @ self.D.T

    def joint_torque(self, u) -> np.ndarray:
        """B u for actuated joint torques u (N, n_actuated), shape (N, n)."""
        return u @ self.B_act.T

    # ------------------------------------------------------------------ dynamics, eq. (1)
    def accelerations(self, theta, dtheta, v, u=None) -> tuple[np.ndarray, np.ndarray]:
        """Batched nonlinear equations of motion (1): return (theta_ddot, v_dot).

        J_theta theta_ddot + G_theta theta_dot^2 + d + k + R^T Gamma (R theta_dot + N v) = B u,
        m v_dot + N^T Gamma (R theta_dot + N v) = 0.

        Inputs are not validated here (this is the hot path); use :meth:`check_state` at a
        boundary. Shapes: theta, dtheta (N, n), v (N, 2), u (N, n_actuated) or None.
        """
        rhs, f = self.applied_torque(theta, dtheta, v, u)
        ddtheta = np.linalg.solve(self.mass_matrix(theta), rhs[..., None])[..., 0]
        dv = -f.on_v / self.mass
        return ddtheta, dv

    def applied_torque(self, theta, dtheta, v, u=None) -> tuple[np.ndarray, FluidForces]:
        """Everything in eq. (1), first row, but the inertia: B u - G theta_dot^2 - d - k - R^T Gamma (...).

        Returns the (N, n) generalized torque that J_theta theta_ddot must equal, and the fluid forces.
        """
        f = self.fluid(theta, dtheta, v)
        rhs = -self.coriolis(theta, dtheta) - f.on_theta
        if self.body.joint_stiffness.any():
            rhs = rhs - self.spring_torque(theta)
        if self.body.joint_damping.any():
            rhs = rhs - self.damping_torque(dtheta)
        if u is not None:
            rhs = rhs + self.joint_torque(u)
        return rhs, f

    def inverse_dynamics(self, theta, dtheta, ddtheta, v) -> tuple[np.ndarray, np.ndarray]:
        """Torques that realise a prescribed motion: the left side of eq. (1), first row.

        Returns ``(tau, u)``: the link torques tau = J_theta theta_ddot + G theta_dot^2 + d + k +
        R^T Gamma (R theta_dot + N v), shape (N, n), and the actuated joint torques u (N, l) that
        best produce them, u = pinv(B_a) tau (exact when tau lies in the range of B_a, e.g. for a
        mirror-symmetric gait with all joints actuated).
        """
        tau = np.einsum("bij,bj->bi", self.mass_matrix(theta), ddtheta) - self.applied_torque(theta, dtheta, v)[0]
        u = tau @ self.B_act_pinv.T
        return tau, u

    @property
    def B_act_pinv(self) -> np.ndarray:
        """Moore-Penrose pseudo-inverse of B_a, shape (l, n)."""
        if not hasattr(self, "_B_act_pinv"):
            self._B_act_pinv = np.linalg.pinv(self.B_act)
        return self._B_act_pinv

    def energy(self, theta, dtheta, v) -> np.ndarray:
        """Mechanical energy: kinetic (links + centre of mass) plus spring potential, (N,)."""
        Jt = self.mass_matrix(theta)
        kin = 0.5 * np.einsum("bi,bij,bj->b", dtheta, Jt, dtheta) + 0.5 * self.mass * (v * v).sum(axis=1)
        pot = 0.5 * np.einsum("bi,ij,bj->b", theta, self.K, theta)
        return kin + pot

    def input_power(self, dtheta, u) -> np.ndarray:
        """Power delivered by the joint torques, theta_dot^T B u, shape (N,)."""
        return (dtheta * self.joint_torque(u)).sum(axis=1)

    def positive_input_power(self, dtheta, u) -> np.ndarray:
        """Joint power counted without regeneration: sum_j max(phi_dot_j u_j, 0), shape (N,)."""
        per_joint = (dtheta @ self.B_act) * u
        return np.maximum(per_joint, 0.0).sum(axis=1)

    def dissipated_power(self, theta, dtheta, v) -> np.ndarray:
        """Power dissipated by the fluid and the joint dampers (>= 0), shape (N,)."""
        p = self.fluid(theta, dtheta, v).power
        if self.body.joint_damping.any():
            p = p + (dtheta * self.damping_torque(dtheta)).sum(axis=1)
        return p

    # ------------------------------------------------------------------ validation helper
    def check_state(self, theta, dtheta, v, u=None):
        """Validate and batch a state; returns (theta, dtheta, v, u) as 2-D float arrays."""
        theta = as_batch("theta", theta, self.n)
        dtheta = as_batch("dtheta", dtheta, self.n)
        v = as_batch("v", v, 2)
        nb = {theta.shape[0], dtheta.shape[0], v.shape[0]}
        if u is not None:
            u = as_batch("u", u, self.body.n_actuated)
            nb.add(u.shape[0])
        if len(nb - {1}) > 1:
            raise ValueError(f"theta, dtheta, v and u must share one batch size, got {sorted(nb)}")
        N = max(nb)
        theta, dtheta, v = (np.broadcast_to(a, (N, a.shape[1])).copy() for a in (theta, dtheta, v))
        if u is not None:
            u = np.broadcast_to(u, (N, u.shape[1])).copy()
        return theta, dtheta, v, u
