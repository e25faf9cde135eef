"""The gait costs of Table I, each defined once with its two views.

* :meth:`Cost.pi` gives Pi(j omega), the Hermitian weight of the frequency-domain quadratic form
  used by the solver (eq. 7): for a harmonic gait with phasors z = [theta_hat; u_hat],
  ``z* Pi(j omega) z = 2 * (time average of the integrand)`` (docs/physics.md §2).
* :meth:`Cost.integrand` gives the instantaneous integrand in the time domain, used by the
  environment's reward: for a batch of deviations vartheta = theta - eta, their rates, torques
  u and torque rates.

Rows (names used in the CLI, env and configs), with phi = W vartheta = B^T vartheta the joint
deflections and B_a the columns of B of the actuated joints:

=================  =========================  ==============================  ===========
name               integrand                  Pi(j omega)                     unit
=================  =========================  ==============================  ===========
perturbation       |vartheta|^2               [I 0; 0 0]                      rad^2
joint_deflection   |phi|^2                    [W^T W 0; 0 0]                  rad^2
bending_rate       |phi_dot|^2                [w^2 W^T W 0; 0 0]              rad^2/s^2
torque             |u|^2                      [0 0; 0 I]                      N^2 m^2
torque_rate        |u_dot|^2                  [0 0; 0 w^2 I]                  N^2 m^2/s^2
power              theta_dot^T B_a u          1/2 [0 -j w B_a; j w B_a^T 0]   W
=================  =========================  ==============================  ===========
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swimenv.model.chain import Chain

__all__ = ["Cost", "COSTS", "COST_NAMES", "get_cost"]


@dataclass(frozen=True)
class Cost:
    """One row of Table I.

    :ivar name: the identifier used everywhere (``"power"``, ...).
    :ivar quantity: the paper's name of the row.
    :ivar unit: SI unit of the mean cost.
    """

    name: str
    quantity: str
    unit: str

    # -------------------------------------------------------------- frequency domain
    def pi(self, chain: Chain, omega) -> np.ndarray:
        """Pi(j omega) of Table I, shape omega.shape + (n + l, n + l), complex Hermitian.

        :param chain: the model (gives W = B^T and the actuated columns B_a).
        :param omega: frequency in rad/s, scalar or array.
        """
        w = np.asarray(omega, dtype=float)
        n, la = chain.n, chain.B_act.shape[1]
        d = n + la
        out = np.zeros(w.shape + (d, d), dtype=complex)
        W = chain.B.T
        WtW = W.T @ W
        w2 = (w * w)[..., None, None]
        if self.name == "perturbation":
            out[..., :n, :n] = np.eye(n)
        elif self.name == "joint_deflection":
            out[..., :n, :n] = WtW
        elif self.name == "bending_rate":
            out[..., :n, :n] = w2 * WtW
        elif self.name == "torque":
            out[..., n:, n:] = np.eye(la)
        elif self.name == "torque_rate":
            out[..., n:, n:] = w2 * np.eye(la)
        elif self.name == "power":
            jw = 1j * w[..., None, None]
            out[..., :n, n:] = -0.5 * jw * chain.B_act
            out[..., n:, :n] = 0.5 * jw * chain.B_act.T
        else:  # pragma: no cover - guarded by get_cost
            raise ValueError(self.name)
        return out

    # -------------------------------------------------------------- time domain
    def integrand(self, chain: Chain, vartheta, dvartheta, u, du) -> np.ndarray:
        """Instantaneous integrand of Table I for a batch, shape (N,).

        :param vartheta: deviation theta - eta, (N, n) (rad).
        :param dvartheta: its rate theta_dot, (N, n) (rad/s).
        :param u: actuated joint torques, (N, l) (N m).
        :param du: torque rates, (N, l) (N m/s); only ``torque_rate`` reads it.
        """
        name = self.name
        if name == "perturbation":
            return np.sum(vartheta * vartheta, axis=-1)
        if name == "joint_deflection":
            phi = vartheta[..., :-1] - vartheta[..., 1:]
            return np.sum(phi * phi, axis=-1)
        if name == "bending_rate":
            dphi = dvartheta[..., :-1] - dvartheta[..., 1:]
            return np.sum(dphi * dphi, axis=-1)
        if name == "torque":
            return np.sum(u * u, axis=-1)
        if name == "torque_rate":
            return np.sum(du * du, axis=-1)
        if name == "power":
            return np.sum((dvartheta @ chain.B_act) * u, axis=-1)
        raise ValueError(name)  # pragma: no cover


COSTS: dict[str, Cost] = {
    c.name: c
    for c in (
        Cost("perturbation", "Perturbation from eta", "rad^2"),
        Cost("joint_deflection", "Joint deflection", "rad^2"),
        Cost("bending_rate", "Bending rate", "rad^2/s^2"),
        Cost("torque", "Input torque", "N^2 m^2"),
        Cost("torque_rate", "Input torque rate", "N^2 m^2/s^2"),
        Cost("power", "Input power", "W"),
    )
}
COST_NAMES: tuple[str, ...] = tuple(COSTS)


def get_cost(name: str | Cost) -> Cost:
    """Look a cost up by name.

    :raises ValueError: for an unknown name, listing the valid ones.
    """
    if isinstance(name, Cost):
        return name
    try:
        return COSTS[str(name)]
    except KeyError:
        raise ValueError(f"unknown cost {name!r}; valid costs are: {', '.join(COST_NAMES)}") from None
