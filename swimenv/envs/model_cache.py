"""The derived model of a swimmer env, cached: posture, chain, the optimal gait's reference values
(c_ref, omega) and the action scaling (torque limits, servo ranges).

:func:`build_model` derives it once per :meth:`SwimmerConfig.model_key` (the expensive part of
``make()``: the posture solve and the optimal gait) and keeps it in a process-wide cache.
Imports numpy and the physics only; depends on :mod:`swimenv.envs.config`, never on the core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from swimenv.envs.config import SwimmerConfig
from swimenv.model.body import BodyParams
from swimenv.model.chain import Chain
from swimenv.model.posture import make_posture

__all__ = ["SwimmerModel", "build_model"]


@dataclass(frozen=True, eq=False)
class SwimmerModel:
    """What the envs derive once per body / cost / speed (cached): the posture, the dynamics,
    the optimal gait's reference values and the action scaling.

    :ivar c_ref: optimal mean Table I cost (solver), the reward's cost scale.
    :ivar gait_omega: optimal gait frequency (rad/s); :ivar gait_period: 2 pi / omega (s).
    :ivar torque_limits: per actuated joint (N m): ``torque_margin`` x the peak |u| of the
        inverse-dynamics torque along the optimal gait theta*(t) at v = v_o (and of the solver's
        bilinear torque), floored at 5% of the largest.
    :ivar servo_range: per actuated joint (rad): ``servo_margin`` x the peak of the set-point
        offset the expert needs, |phi* - phi_eta + (u_ff + kd phi*_dot) / kp|.
    """

    posture: Any
    chain: Chain
    bilinear: Any
    gait: Any
    c_ref: float
    gait_omega: float
    gait_period: float
    torque_limits: np.ndarray
    servo_range: np.ndarray
    feedforward_peak: np.ndarray


_MODEL_CACHE: dict[tuple, SwimmerModel] = {}


def _gait_reference(posture, chain, gait, n_samples: int = 256):
    """theta*, theta*_dot, theta*_ddot and the inverse-dynamics torque along one period."""
    T = gait.period
    t = np.arange(n_samples) * (T / n_samples)
    th, dth, ddth = gait.theta(t), gait.dtheta(t), gait.ddtheta(t)
    v = np.broadcast_to(posture.velocity, (n_samples, 2))
    _, u_id = chain.inverse_dynamics(th, dth, ddth, v)
    u_bl = np.asarray(gait.u(t))
    return th, dth, u_id, u_bl


def build_model(cfg: SwimmerConfig) -> SwimmerModel:
    """Derive (or fetch from the cache) the model for a config."""
    key = cfg.model_key()
    hit = _MODEL_CACHE.get(key)
    if hit is not None:
        return hit
    body = BodyParams(n_links=cfg.n_links, actuated=cfg.actuated)
    posture = make_posture(cfg.posture, body, cfg.target_speed)
    chain = Chain(posture.body)
    bilinear = None
    if cfg.dynamics == "bilinear":
        from swimenv.model.bilinear import bilinearize

        bilinear = bilinearize(posture)
    need_gait = cfg.c_ref is None or cfg.gait_omega is None or cfg.torque_limit is None
    gait = None
    n_act = len(cfg.actuated)
    ff_peak = np.full(n_act, np.nan)
    servo_range = np.full(n_act, np.nan)
    if need_gait:
        from swimenv.gait import solve_gait

        try:
            gait = solve_gait(posture, cfg.cost, amplitude_bound=10.0)
        except (ValueError, ArithmeticError) as exc:  # GaitError and friends are ValueErrors
            raise ValueError(
                f"no optimal gait for cost {cfg.cost!r} on this body ({exc}); the env needs the optimal mean "
                "cost to scale the reward: pass c_ref=..., gait_omega=... and torque_limit=... explicitly"
            ) from exc
    c_ref = cfg.c_ref if cfg.c_ref is not None else float(gait.mean_cost)
    if not (math.isfinite(c_ref) and c_ref > 0):
        raise ValueError(f"the optimal mean cost c_ref must be > 0 to scale the reward, got {c_ref}")
    omega = cfg.gait_omega if cfg.gait_omega is not None else float(gait.omega)
    if gait is not None:
        th, dth, u_id, u_bl = _gait_reference(posture, chain, gait)
        ff_peak = np.maximum(np.max(np.abs(u_id), axis=0), np.max(np.abs(u_bl), axis=0))
        B_a = chain.B_act
        phi_eta = posture.eta @ B_a
        off = th @ B_a - phi_eta + (u_id + cfg.servo_kd * (dth @ B_a)) / cfg.servo_kp
        peak = np.max(np.abs(off), axis=0)
        servo_range = cfg.servo_margin * np.maximum(peak, 0.05 * peak.max())
    if cfg.torque_limit is not None:
        limits = np.asarray(cfg.torque_limit, dtype=float)
    else:
        limits = cfg.torque_margin * np.maximum(ff_peak, 0.05 * ff_peak.max())
    if np.any(~np.isfinite(servo_range)):
        # no gait available (explicit c_ref / omega / limits): a set-point range of 1 rad
        servo_range = np.ones(n_act)
    for a in (limits, servo_range, ff_peak):
        a.flags.writeable = False
    model = SwimmerModel(posture, chain, bilinear, gait, c_ref, omega, 2 * math.pi / omega, limits,
                         servo_range, ff_peak)
    _MODEL_CACHE[key] = model
    return model
