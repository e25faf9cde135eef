"""Nominal postures, eq. (2): a shape that keeps its form and heading without input at v_o.

A nominal posture eta at velocity v_o = v_x e_1 must satisfy (eq. 2)

    R_eta^T Gamma N_eta v_o + k_eta = 0,      N_eta^T Gamma N_eta v_o  parallel to e_1,

with k_eta = B K_J B^T eta. Given eta and v_o we solve the first condition for the joint
stiffness K_J (one entry per joint, least squares over the n equations) and report both
residuals. A posture for which no non-negative stiffness exists is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swimenv.model.body import BodyParams
from swimenv.model.chain import Chain

__all__ = ["NominalPosture", "PostureError", "u_posture", "straight_posture", "nominal_posture", "POSTURES"]

POSTURES = ("u", "straight")


class PostureError(ValueError):
    """No positive joint stiffness makes the requested shape a nominal posture (eq. 2)."""


@dataclass(frozen=True, eq=False)
class NominalPosture:
    """A nominal posture and the body whose springs hold it.

    :ivar name: ``"u"`` or ``"straight"`` (or ``"custom"``).
    :ivar eta: nominal link angles, shape (n,), rad.
    :ivar velocity: nominal centre-of-mass velocity v_o, shape (2,), m/s.
    :ivar body: the body with ``joint_stiffness`` = K_J solved from eq. (2).
    :ivar joint_stiffness: K_J, shape (n-1,), N m/rad.
    :ivar torque_residual: max |R^T Gamma N v_o + k_eta| (N m); ~0 when (2) holds exactly.
    :ivar relative_residual: torque_residual / max |R^T Gamma N v_o|.
    :ivar lateral_force: component of the total drag N^T Gamma N v_o normal to v_o (N).
    :ivar drag_force: total drag along v_o (N).
    """

    name: str
    eta: np.ndarray
    velocity: np.ndarray
    body: BodyParams
    joint_stiffness: np.ndarray
    torque_residual: float
    relative_residual: float
    lateral_force: float
    drag_force: float

    @property
    def speed(self) -> float:
        """Signed nominal speed v_x (m/s)."""
        return float(self.velocity[0])

    @property
    def joint_angles(self) -> np.ndarray:
        """Nominal joint angles phi = B^T eta, shape (n-1,)."""
        return self.eta[:-1] - self.eta[1:]


def _check_speed(speed: float) -> float:
    if not (np.isscalar(speed) and np.isfinite(speed)):
        raise ValueError(f"speed must be a finite number in m/s, got {speed!r}")
    return float(speed)


def nominal_posture(eta, speed: float, body: BodyParams | None = None, *, name: str = "custom",
                    rtol: float = 1e-8) -> NominalPosture:
    """Solve eq. (2) for the joint stiffness that holds the shape ``eta`` at v_o = (speed, 0).

    :param eta: nominal link angles, shape (n,).
    :param speed: signed v_x in m/s (the paper's case study: -0.1).
    :param body: the body (default: the leech with n = len(eta)); its stiffness is replaced.
    :param name: a label stored in the result.
    :param rtol: a joint whose nominal angle is below ``rtol`` (rad) counts as straight; it
        must then need no spring torque.
    :raises PostureError: when a joint would need a negative stiffness, or a straight joint
        would need a torque.
    """
    speed = _check_speed(speed)
    eta = np.asarray(eta, dtype=float)
    if body is None:
        body = BodyParams(n_links=eta.shape[0] if eta.ndim == 1 else 18)
    if eta.shape != (body.n_links,) or not np.all(np.isfinite(eta)):
        raise ValueError(f"eta must be a finite array of shape ({body.n_links},), got shape {eta.shape}")
    chain = Chain(body.with_(joint_stiffness=np.zeros(body.n_joints)))
    v = np.array([[speed, 0.0]])
    f = chain.fluid(eta[None], np.zeros((1, body.n_links)), v)
    r = f.on_theta[0]  # R^T Gamma N v_o
    # B w = -r with w = K_J phi: least squares over n equations in n-1 unknowns.
    w, *_ = np.linalg.lstsq(chain.B, -r, rcond=None)
    phi = eta[:-1] - eta[1:]
    scale = max(float(np.max(np.abs(r))), np.finfo(float).tiny)
    straight = np.abs(phi) < rtol
    if np.any(np.abs(w[straight]) > 1e-9 * scale):
        bad = np.flatnonzero(straight & (np.abs(w) > 1e-9 * scale)) + 1
        raise PostureError(f"joints {bad.tolist()} (1-based) are straight but would need a spring torque: "
                           "no stiffness makes this shape a nominal posture at this speed")
    k = np.zeros(body.n_joints)
    k[~straight] = w[~straight] / phi[~straight]
    if np.any(k < -1e-12 * (np.max(np.abs(k)) + 1e-300)):
        bad = (np.flatnonzero(k < 0) + 1).tolist()
        hint = (" Try the opposite swimming direction." if len(bad) == body.n_joints else
                " (The U posture with the paper's 0.068 rad end angle admits positive springs only for "
                "n <= 3 and 18 <= n <= 60 links (larger n not checked).)" if name == "u" else "")
        raise PostureError(
            f"no positive joint stiffness holds this posture at v_x = {speed} m/s: joints {bad} (1-based) "
            f"would need negative K_J (min {k.min():.3g} N m/rad).{hint}"
        )
    k = np.maximum(k, 0.0)
    held = body.with_(joint_stiffness=k)
    resid = chain.B @ (k * phi) + r
    drag = f.on_v[0]
    return NominalPosture(
        name=name,
        eta=eta.copy(),
        velocity=np.array([speed, 0.0]),
        body=held,
        joint_stiffness=k,
        torque_residual=float(np.max(np.abs(resid))),
        relative_residual=float(np.max(np.abs(resid)) / scale) if np.any(r) else 0.0,
        lateral_force=float(drag[1]),
        drag_force=float(drag[0]),
    )


def u_posture(body: BodyParams | None = None, speed: float = -0.1, end_angle: float = 0.068) -> NominalPosture:
    """The paper's "U" posture: eta_i linear from pi - end_angle to end_angle (Sec. IV).

    :param body: the body (default: the 18-link leech).
    :param speed: signed v_x in m/s (default -0.1, swimming to the left as in the paper).
    :param end_angle: eta_n in rad, in (0, pi/2).
    """
    body = BodyParams() if body is None else body
    if not (np.isfinite(end_angle) and 0 < end_angle < np.pi / 2):
        raise ValueError(f"end_angle must lie in (0, pi/2) rad, got {end_angle!r}")
    eta = np.linspace(np.pi - end_angle, end_angle, body.n_links)
    return nominal_posture(eta, speed, body, name="u")


def straight_posture(body: BodyParams | None = None, speed: float = -0.1) -> NominalPosture:
    """The straight chain eta = 0 along the x axis: nominal for any speed, with no springs."""
    body = BodyParams() if body is None else body
    return nominal_posture(np.zeros(body.n_links), speed, body, name="straight")


def make_posture(name: str, body: BodyParams | None = None, speed: float = -0.1) -> NominalPosture:
    """Build a named posture: ``"u"`` or ``"straight"``."""
    key = str(name).lower()
    if key == "u":
        return u_posture(body, speed)
    if key == "straight":
        return straight_posture(body, speed)
    raise ValueError(f"posture must be one of {POSTURES}, got {name!r}")


__all__.append("make_posture")
