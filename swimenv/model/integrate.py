"""Time integration of the chain: fixed-step batched RK4, a solve_ivp reference path, and the
paper's "enforced gait" simulation (only the velocity equation integrated).

State layout (one row per body, leading batch axis): ``y = [theta (n), theta_dot (n), com (2), v (2)]``,
width 2n + 4. Helpers :func:`pack_state` / :func:`unpack_state` convert.

Default step: ``DEFAULT_DT = 2.5e-4`` s. The convergence study (``benchmarks/convergence.py``,
README) showed RK4's fourth order on the U posture at v_o with the paper's gait torques, and
that 0.25 ms keeps the relative error of theta after 0.1 s below 1e-6 while the body's fastest
linear modes (|lambda| up to ~150 1/s at the U posture) are far inside RK4's stability region.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from swimenv.model.chain import Chain

__all__ = [
    "DEFAULT_DT",
    "pack_state",
    "unpack_state",
    "state_derivative",
    "rk4_step",
    "Trajectory",
    "simulate",
    "simulate_reference",
    "EnforcedGait",
    "enforced_gait",
]

DEFAULT_DT = 2.5e-4  # s, from the convergence study (module docstring)

TorqueLike = np.ndarray | Callable[[float, np.ndarray], np.ndarray] | None


def pack_state(theta, dtheta, v, com=None) -> np.ndarray:
    """Stack (theta, theta_dot, com, v) into states of shape (N, 2n+4)."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    N = theta.shape[0]
    dtheta = np.broadcast_to(np.atleast_2d(np.asarray(dtheta, dtype=float)), theta.shape)
    v = np.broadcast_to(np.atleast_2d(np.asarray(v, dtype=float)), (N, 2))
    com = np.zeros((N, 2)) if com is None else np.broadcast_to(np.atleast_2d(np.asarray(com, dtype=float)), (N, 2))
    return np.concatenate([theta, dtheta, com, v], axis=1)


def unpack_state(y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split states (N, 2n+4) into views (theta, theta_dot, com, v)."""
    return y[:, :n], y[:, n : 2 * n], y[:, 2 * n : 2 * n + 2], y[:, 2 * n + 2 :]


def state_derivative(chain: Chain, y: np.ndarray, u: np.ndarray | None) -> np.ndarray:
    """dy/dt for states (N, 2n+4) under joint torques u (N, n_actuated) or None."""
    n = chain.n
    theta, dtheta, _, v = unpack_state(y, n)
    ddtheta, dv = chain.accelerations(theta, dtheta, v, u)
    return np.concatenate([dtheta, ddtheta, v, dv], axis=1)


def _torque(torque: TorqueLike, t: float, y: np.ndarray) -> np.ndarray | None:
    return torque(t, y) if callable(torque) else torque


def rk4_step(chain: Chain, y: np.ndarray, dt: float, torque: TorqueLike = None, t: float = 0.0) -> np.ndarray:
    """One classical RK4 step of size dt for a batch of states.

    :param torque: None, an array (N, n_actuated) held over the step, or a callable
        ``torque(t, y) -> (N, n_actuated)`` evaluated at each RK stage (a feedback law that runs
        inside the integrator, e.g. a PD servo).
    """
    k1 = state_derivative(chain, y, _torque(torque, t, y))
    y2 = y + 0.5 * dt * k1
    k2 = state_derivative(chain, y2, _torque(torque, t + 0.5 * dt, y2))
    y3 = y + 0.5 * dt * k2
    k3 = state_derivative(chain, y3, _torque(torque, t + 0.5 * dt, y3))
    y4 = y + dt * k3
    k4 = state_derivative(chain, y4, _torque(torque, t + dt, y4))
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class Trajectory:
    """A simulated batch of trajectories.

    :ivar t: sample times (T,), s.
    :ivar y: states (T, N, 2n+4); rows of a diverged body are frozen at their last finite state.
    :ivar diverged: (N,) bool, True where the state became non-finite or exceeded ``max_rate``.
    :ivar diverged_at: (N,) time of divergence (NaN where none).
    """

    t: np.ndarray
    y: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray

    def mean_velocity(self, n: int, t_from: float) -> np.ndarray:
        """Time average of v over samples with t >= t_from (trapezoid), shape (N, 2)."""
        sel = self.t >= t_from - 1e-12
        if sel.sum() < 2:
            raise ValueError(f"t_from={t_from} leaves fewer than two samples (t_end = {self.t[-1]})")
        v = self.y[sel][:, :, 2 * n + 2 :]
        tt = self.t[sel]
        return np.trapezoid(v, tt, axis=0) / (tt[-1] - tt[0])


def simulate(chain: Chain, y0: np.ndarray, t_final: float, dt: float = DEFAULT_DT, torque: TorqueLike = None,
             *, save_every: int = 1, max_rate: float = 1e4) -> Trajectory:
    """Integrate a batch with fixed-step RK4 from t = 0 to ``t_final``.

    Divergence (a non-finite state, or |theta_dot| > ``max_rate`` rad/s) is detected at every step;
    the affected body is flagged and frozen at its last finite state, so NaN never propagates.

    :param chain: the model.
    :param y0: initial states (N, 2n+4) (see :func:`pack_state`).
    :param t_final: end time in s (> 0).
    :param dt: RK4 step in s (> 0).
    :param torque: see :func:`rk4_step`; a callable receives the absolute time.
    :param save_every: store every k-th step.
    :param max_rate: angular-rate bound (rad/s) that counts as divergence.
    """
    y = np.array(np.atleast_2d(y0), dtype=float)
    if y.shape[1] != 2 * chain.n + 4:
        raise ValueError(f"y0 must have shape (N, {2 * chain.n + 4}), got {np.shape(y0)}")
    if not np.all(np.isfinite(y)):
        raise ValueError("y0 contains non-finite values")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be a finite time > 0 s, got {t_final!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite step > 0 s, got {dt!r}")
    if int(save_every) < 1:
        raise ValueError(f"save_every must be an integer >= 1, got {save_every!r}")
    steps = int(np.ceil(t_final / dt - 1e-9))
    N, n = y.shape[0], chain.n
    diverged = np.zeros(N, dtype=bool)
    diverged_at = np.full(N, np.nan)
    ts, ys = [0.0], [y.copy()]
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps):
            t = k * dt
            y_new = rk4_step(chain, y, dt, torque, t)
            bad = ~np.all(np.isfinite(y_new), axis=1) | (np.max(np.abs(y_new[:, n : 2 * n]), axis=1) > max_rate)
            bad &= ~diverged
            if bad.any():
                diverged |= bad
                diverged_at[bad] = t + dt
            y = np.where(diverged[:, None], y, y_new)
            if (k + 1) % save_every == 0 or k + 1 == steps:
                ts.append((k + 1) * dt)
                ys.append(y.copy())
    return Trajectory(np.asarray(ts), np.stack(ys), diverged, diverged_at)


def simulate_reference(chain: Chain, y0: np.ndarray, t_final: float, torque: TorqueLike = None, *,
                       method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12, t_eval=None):
    """Reference integration of one body with :func:`scipy.integrate.solve_ivp` (adaptive step).

    :param y0: one state (2n+4,) or (1, 2n+4).
    :param torque: None, an array (n_actuated,) or a callable ``torque(t, y[None]) -> (1, n_act)``.
    :returns: scipy's OdeResult (``.t``, ``.y`` of shape (2n+4, T)).
    """
    y0 = np.asarray(y0, dtype=float).reshape(-1)
    if y0.shape[0] != 2 * chain.n + 4:
        raise ValueError(f"y0 must have {2 * chain.n + 4} entries, got {y0.shape[0]}")

    def rhs(t, yy):
        Y = yy[None, :]
        u = _torque(torque, t, Y)
        if u is not None:
            u = np.atleast_2d(u)
        return state_derivative(chain, Y, u)[0]

    return solve_ivp(rhs, (0.0, t_final), y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)


# ---------------------------------------------------------------------- enforced gait
@dataclass(frozen=True)
class EnforcedGait:
    """Velocity under a prescribed shape theta(t) = eta + Re[theta_hat e^{j w t}].

    :ivar t: times over the simulated span (s).
    :ivar v: velocity (T, 2) from the initial velocity (m/s).
    :ivar mean_velocity: average of v over the last whole period of the simulation (m/s).
    :ivar periodic_mean_velocity: average of the exact periodic steady state (m/s), computed from
        the one-period monodromy matrix of the (linear) velocity equation, free of transients.
    :ivar periodic_t: times of one period of the periodic steady state.
    :ivar periodic_v: the periodic steady-state velocity over one period, (K+1, 2).
    """

    t: np.ndarray
    v: np.ndarray
    mean_velocity: np.ndarray
    periodic_mean_velocity: np.ndarray
    periodic_t: np.ndarray
    periodic_v: np.ndarray


VelocityTerms = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def nonlinear_velocity_terms(chain: Chain) -> VelocityTerms:
    """(a, C) of the velocity equation m v_dot + a + C v = 0 from eq. (1), second row:
    a = N^T Gamma R theta_dot and C = N^T Gamma N, for batches of (theta, theta_dot)."""

    def terms(theta, dtheta):
        N = theta.shape[0]
        zeros2 = np.zeros((N, 2))
        a = chain.fluid(theta, dtheta, zeros2).on_v
        ex = np.tile([1.0, 0.0], (N, 1))
        ey = np.tile([0.0, 1.0], (N, 1))
        zn = np.zeros_like(theta)
        C = np.stack([chain.fluid(theta, zn, ex).on_v, chain.fluid(theta, zn, ey).on_v], axis=2)
        return a, C

    return terms


def enforced_gait(chain: Chain, eta, theta_hat, omega: float, *, periods: float = 20.0,
                  steps_per_period: int = 2000, v0=None, terms: VelocityTerms | None = None) -> EnforcedGait:
    """The paper's enforced-gait simulation (docs/physics.md §3 item 9).

    theta(t) = eta + Re[theta_hat e^{j omega t}] is prescribed and only the velocity equation
    m v_dot + a(theta, theta_dot) + C(theta) v = 0 is integrated (RK4, fixed step).

    :param eta: nominal link angles (n,).
    :param theta_hat: complex link-angle phasor (n,).
    :param omega: gait frequency in rad/s (> 0).
    :param periods: simulated span in periods (>= 1).
    :param steps_per_period: RK4 steps per period (>= 16).
    :param v0: initial velocity (2,), default zero.
    :param terms: (a, C) provider; default :func:`nonlinear_velocity_terms` (eq. 1). The bilinear
        model's terms (eq. 3) come from :mod:`swimenv.model.bilinear`.
    """
    if not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"omega must be a finite frequency > 0 rad/s, got {omega!r}")
    if not periods >= 1:
        raise ValueError(f"periods must be >= 1, got {periods!r}")
    if int(steps_per_period) < 16:
        raise ValueError(f"steps_per_period must be >= 16, got {steps_per_period!r}")
    eta = np.asarray(eta, dtype=float)
    theta_hat = np.asarray(theta_hat, dtype=complex)
    if eta.shape != (chain.n,) or theta_hat.shape != (chain.n,):
        raise ValueError(f"eta and theta_hat must have shape ({chain.n},), got {eta.shape} and {theta_hat.shape}")
    terms = nonlinear_velocity_terms(chain) if terms is None else terms
    K = int(steps_per_period)
    T = 2 * np.pi / omega
    h = T / K
    # a and C are T-periodic: tabulate them once at the 2K half-step points of one period.
    tt = np.arange(2 * K + 1) * (h / 2)
    ph = np.exp(1j * omega * tt)
    th = eta + np.real(ph[:, None] * theta_hat)
    dth = np.real(1j * omega * ph[:, None] * theta_hat)
    a_tab, C_tab = terms(th, dth)
    m = chain.mass

    def one_period(v_init, homogeneous=False):
        a = np.zeros_like(a_tab) if homogeneous else a_tab

        def g(i, x):
            return -(a[i][:, None] + C_tab[i] @ x) / m

        v = v_init.copy()
        out = [v.copy()]
        for k in range(K):
            i0, i1, i2 = 2 * k, 2 * k + 1, 2 * k + 2
            k1 = g(i0, v)
            k2 = g(i1, v + 0.5 * h * k1)
            k3 = g(i1, v + 0.5 * h * k2)
            k4 = g(i2, v + h * k3)
            v = v + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(v.copy())
        return np.stack(out)  # (K+1, 2, M)

    # Monodromy: v(T) = Phi v(0) + w. Periodic steady state: v* = (I - Phi)^-1 w.
    Phi = one_period(np.eye(2), homogeneous=True)[-1]
    w = one_period(np.zeros((2, 1)))[-1][:, 0]
    v_star = np.linalg.solve(np.eye(2) - Phi, w)
    per = one_period(v_star[:, None])[:, :, 0]
    t_per = np.arange(K + 1) * h
    periodic_mean = np.trapezoid(per, t_per, axis=0) / T
    # Plain time simulation from v0 over the requested span.
    n_per = int(np.ceil(periods))
    v = np.zeros((2, 1)) if v0 is None else np.asarray(v0, dtype=float).reshape(2, 1)
    traj = [v[:, 0].copy()]
    for _ in range(n_per):
        seg = one_period(v)
        traj.extend(seg[1:, :, 0])
        v = seg[-1]
    v_tr = np.stack(traj)
    t_tr = np.arange(v_tr.shape[0]) * h
    last = v_tr[-(K + 1):]
    mean_last = np.trapezoid(last, t_tr[-(K + 1):], axis=0) / T
    return EnforcedGait(t_tr, v_tr, mean_last, periodic_mean, t_per, per)
