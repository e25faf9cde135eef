"""A test helper: the full chain forced onto a prescribed K-harmonic joint-angle gait by computed torque
(the independent check of the gait optimisers, tests/test_nonlinear_gait.py and tests/test_ipopt_solver.py)."""

from __future__ import annotations

import numpy as np


def computed_torque(ch, phi_eta, phasors, omega, kp: float = 4e4, kd: float = 400.0):
    """``torque(t, y)`` for :func:`swimenv.model.simulate`: the joint torques that make the chain's joint angles
    obey phi_ddot = phi*_ddot + kp (phi* - phi) + kd (phi*_dot - phi_dot), with phi*(t) = phi_eta +
    sum_k Re[phasors_k e^{i k omega t}], from eq. (1) (``Chain.applied_torque`` and ``Chain.mass_matrix``); the
    heading and the velocity stay free. One body (y of shape (1, 3 n + 2))."""
    ph = np.atleast_2d(np.asarray(phasors, dtype=complex))
    k = np.arange(1, ph.shape[0] + 1)
    Bt = ch.B.T

    def shape(t):
        e = np.exp(1j * omega * t * k)
        return (phi_eta + np.real(e @ ph), np.real((1j * k * omega * e) @ ph),
                np.real((-(k * omega) ** 2 * e) @ ph))

    def torque(t, y):
        n = ch.n
        th, dth, v = y[:, :n], y[:, n:2 * n], y[:, 2 * n + 2:]
        f, df, ddf = shape(t)
        a = ddf + kp * (f - th @ Bt.T) + kd * (df - dth @ Bt.T)
        rhs, _ = ch.applied_torque(th, dth, v)
        Jt = ch.mass_matrix(th)
        G = Bt @ np.linalg.solve(Jt[0], ch.B_act)  # B^T J^-1 B_a
        b0 = Bt @ np.linalg.solve(Jt[0], rhs[0])
        return np.linalg.solve(G, a[0] - b0)[None]

    return torque
