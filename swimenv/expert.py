"""The expert: the globally optimal harmonic gait, held on the (unstable) body by feedback and
acting through an environment's own action interface.

Both the nonlinear and the bilinear body are open-loop unstable about the U posture
(DESIGN.md section 5), so the optimal torque u(t) = Re[q_o e^{jwt}] alone does not hold the gait.
The expert tracks theta*(t) = eta + s(t) Re[a theta_hat e^{jwt}] (:class:`GaitReference`):

    u = u_ff(t + dt/2) + kp (phi*(t) - phi) + kd (phi*_dot(t) - phi_dot),

with u_ff the exact inverse dynamics of the env's model along theta* at the *measured* velocity
(eq. 1 or eq. 3; the measured v in L_vartheta v matters on the bilinear body, DESIGN.md section 7),
evaluated at the middle of the control period because the torque is held over it, and joint
PD on phi = B^T theta. Gains (study in ``benchmarks/expert_gain_study.py``, README):
kp = 3e-5 N m/rad, kd = 9e-8 N m s/rad. In ``servo`` mode the same law is expressed as the
servo's set point, phi_set = phi* + (u_ff + kd phi*_dot) / kp, so the env's PD produces it.

``ExpertPolicy.predict`` has the signature of a Stable-Baselines3 model's, so evaluation treats
the expert and a trained agent alike. The expert reads only the observation (it reconstructs
the link angles from the joint angles and the heading) and keeps its own clock, reset by
``episode_start``.

The *speed-matched* expert (``matched=True``) scales the gait amplitude by one scalar, found
by root-finding the enforced-gait speed of the env's body (eq. 1 for the nonlinear env, eq. 3
for the bilinear one), so that the body swims at the target speed (the paper's gait makes only
~ -70 mm/s on the nonlinear body; on the bilinear body the scale is ~1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swimenv.expert_core import GaitReference, SpeedUnreachableError, feedforward_torque, speed_matched_scale

__all__ = ["ExpertPolicy", "GaitReference", "SpeedUnreachableError", "DEFAULT_KP", "DEFAULT_KD"]

DEFAULT_KP = 3e-5  # N m / rad
DEFAULT_KD = 9e-8  # N m s / rad


def _core_of(env) -> Any:
    """The batched simulation core behind a swimenv env (single, vector, or wrapped)."""
    for obj in (env, getattr(env, "unwrapped", None)):
        core = getattr(obj, "core", None)
        if core is not None:
            return core
    # SB3 VecEnv adapter or gymnasium wrappers that hide .unwrapped
    for attr in ("venv", "env", "vector_env"):
        inner = getattr(env, attr, None)
        if inner is not None and inner is not env:
            try:
                return _core_of(inner)
            except TypeError:
                pass
    raise TypeError(f"ExpertPolicy needs a swimenv environment (with a .core), got {type(env).__name__}")


class ExpertPolicy:
    """Feedforward + PD tracking of the optimal gait, as a policy over an env's observations.

    :param core: the env's :class:`~swimenv.envs.core.SwimmerCore` (use :meth:`from_env`).
    :param matched: scale the gait amplitude so that the env's body (nonlinear or bilinear) reaches the target speed.
    :param kp: joint PD stiffness (N m/rad).
    :param kd: joint PD damping (N m s/rad).
    :param ramp_periods: start-up ramp of the gait amplitude, in periods.
    :param scale: explicit amplitude scale (overrides ``matched``).
    :param feedforward: include the inverse-dynamics feedforward (False: PD tracking only, for
        studies).
    :param best_effort: with ``matched=True``, when no scale reaches the target speed (for the
        U posture's power and torque-rate gaits the nonlinear body peaks near -87 mm/s), use the
        fastest scale instead of raising :class:`SpeedUnreachableError`; ``reached_target`` then
        is False.
    """

    def __init__(self, core, *, matched: bool = False, kp: float = DEFAULT_KP, kd: float = DEFAULT_KD,
                 ramp_periods: float = 1.0, scale: float | None = None, best_effort: bool = False,
                 feedforward: bool = True) -> None:
        for name, val in (("kp", kp), ("kd", kd), ("ramp_periods", ramp_periods)):
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        m = core.model
        if m.gait is None:
            raise ValueError("the env was built without a gait solution (explicit c_ref/gait_omega/torque_limit); "
                             "the expert needs the solver's gait: leave those arguments unset")
        self.core = core
        self.cfg = core.cfg
        self.chain = m.chain
        self.model = m.bilinear if self.cfg.dynamics == "bilinear" else m.chain
        self.kp, self.kd = float(kp), float(kd)
        self.feedforward = bool(feedforward)
        self.matched = bool(matched)
        gait = m.gait
        self.reached_target = None
        if scale is None:
            scale = 1.0
            if matched:
                try:
                    scale = speed_matched_scale(
                        self.chain, m.posture.eta, gait.theta_phasor, gait.omega, self.cfg.target_speed,
                        model=m.bilinear if self.cfg.dynamics == "bilinear" else None)
                    self.reached_target = True
                except SpeedUnreachableError as exc:
                    if not best_effort:
                        raise
                    scale, self.reached_target = exc.best_scale, False
        self.scale = float(scale)
        self.ref = GaitReference(m.posture.eta.copy(), np.asarray(gait.theta_phasor, dtype=complex),
                                 float(gait.omega), self.scale, float(ramp_periods))
        self.dt = float(self.cfg.control_dt)
        n = self.chain.n
        # reconstruct vartheta from phi - phi_eta (n-1 values) and the heading (mean of vartheta)
        Bt = self.chain.B.T
        self._rec = np.linalg.inv(np.vstack([Bt, np.full((1, n), 1.0 / n)]))
        self.clock = np.zeros(core.num_envs)

    @classmethod
    def from_env(cls, env, **kwargs) -> ExpertPolicy:
        """Build the expert for a swimenv env (single, native vector, wrapped or SB3-adapted).

        :param env: the environment.
        :param kwargs: see :class:`ExpertPolicy`.
        """
        return cls(_core_of(env), **kwargs)

    def reset(self, idx=None) -> None:
        """Restart the gait clock (all bodies, or the indices ``idx``)."""
        if idx is None:
            self.clock[:] = 0.0
        else:
            self.clock[idx] = 0.0

    # ------------------------------------------------------------------ the control law
    def torque(self, t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint torques (N, l) of the tracking law at clock times t (N,) for full states."""
        B_a = self.chain.B_act
        th_r, dth_r, _ = self.ref.at(t)
        u_ff = feedforward_torque(self.model, self.ref, t + 0.5 * self.dt, v) if self.feedforward else 0.0
        return u_ff + self.kp * ((th_r - theta) @ B_a) + self.kd * ((dth_r - dtheta) @ B_a)

    def _state_from_obs(self, obs: np.ndarray):
        core = self.core
        n = self.chain.n
        obs = np.asarray(obs, dtype=float)
        dphi = obs[:, : n - 1]
        dtheta = obs[:, n - 1 : 2 * n - 1]
        v_par, v_lat = obs[:, 2 * n - 1], obs[:, 2 * n]
        heading = obs[:, 2 * n + 3]
        d = core.direction
        dperp = np.array([-d[1], d[0]])
        v = v_par[:, None] * d + v_lat[:, None] * dperp
        vt = np.concatenate([dphi, heading[:, None]], axis=1) @ self._rec.T
        return core.eta + vt, dtheta, v

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Actions in [-1, 1] for observations (obs_dim,) or (N, obs_dim), SB3-style.

        :param observation: the env's observation(s).
        :param state: ignored (the expert keeps its own clock); returned unchanged.
        :param episode_start: (N,) bools; True restarts that body's gait clock.
        :param deterministic: ignored (the expert is deterministic).
        :returns: (action, state) with action of shape (l,) or (N, l), float32.
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        obs2 = obs[None] if single else obs
        N = obs2.shape[0]
        if self.clock.shape[0] != N:
            self.clock = np.zeros(N)
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool).reshape(-1)
            self.clock[es] = 0.0
        theta, dtheta, v = self._state_from_obs(obs2)
        t = self.clock.copy()
        u = self.torque(t, theta, dtheta, v)
        if self.cfg.action_mode == "torque":
            act = u / self.core.limits
        else:
            th_r, dth_r, _ = self.ref.at(t + 0.5 * self.dt)
            B_a = self.chain.B_act
            u_ff = feedforward_torque(self.model, self.ref, t + 0.5 * self.dt, v) if self.feedforward else 0.0
            kp, kd = self.cfg.servo_kp, self.cfg.servo_kd
            setpoint = th_r @ B_a + (u_ff + kd * (dth_r @ B_a)) / kp
            act = (setpoint - self.core.phi_eta_a) / self.core.servo_range
        self.clock = self.clock + self.dt
        act = np.clip(act, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state
