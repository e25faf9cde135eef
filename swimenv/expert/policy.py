"""The expert: the globally optimal harmonic gait, held on the (unstable) body by feedback and
acting through an environment's own action interface.

Both the nonlinear and the bilinear body are open-loop unstable about the U posture
(docs/physics.md §5), so the optimal torque u(t) = Re[q_o e^{jwt}] alone does not hold the gait.
The expert tracks theta*(t) = eta + s(t) Re[a theta_hat e^{jwt}] (:class:`GaitReference`):

    u = u_ff(t + dt/2) + kp (phi*(t) - phi) + kd (phi*_dot(t) - phi_dot),

with u_ff the exact inverse dynamics of the env's model along theta* at the *measured* velocity
(eq. 1 or eq. 3; the measured v in L_vartheta v matters on the bilinear body, docs/physics.md §7),
evaluated at the middle of the control period because the torque is held over it, and joint
PD on phi = B^T theta. Gains (study in ``benchmarks/expert_gain_study.py``, README):
kp = 3e-5 N m/rad, kd = 9e-8 N m s/rad. In ``servo`` mode the same law is expressed as the
servo's set point, phi_set = phi* + (u_ff + kd phi*_dot) / kp, so the env's PD produces it.

``ExpertPolicy.predict`` has the signature of a Stable-Baselines3 model's, so evaluation treats
the expert and a trained agent alike. The expert reads only the observation (it reconstructs
the link angles from the joint angles and the heading) and keeps its own clock, reset by
``episode_start``.

The *optimal* expert (``gait="optimal"``) tracks instead the least-cost periodic gait of the env's own
dynamics under the env's own rules (:func:`swimenv.gait.nonlinear.solve_nonlinear_gait`: eq. (1) on
the nonlinear env, eq. (3) on the bilinear one; the env's ``joint_limit``, ``contact_clearance`` and
``amplitude_bound``, the last of which gives eq. (3) its least-cost gait: the -v1 bilinear env's 10 rad^2):
theta*(t) = eta + s(t) (theta_opt(t) - eta), the K-harmonic joint angles with the periodic rotation
of the whole body. Its feedforward is the inverse dynamics along theta* shifted to the measured
heading, at the measured velocity (the nonlinear model is rotation invariant, so this is the
optimiser's torque on the periodic orbit), plus the same PD. The optimum is cached per process.

The *speed-matched* expert (``matched=True``) scales the gait amplitude by one scalar, found
by root-finding the enforced-gait speed of the env's body (eq. 1 for the nonlinear env, eq. 3
for the bilinear one), so that the body swims at the target speed (the paper's gait makes only
~ -70 mm/s on the nonlinear body; on the bilinear body the scale is ~1).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from swimenv.gait.lemma import GaitError
from swimenv.expert.reference import GaitReference, SpeedUnreachableError, feedforward_torque, speed_matched_scale

__all__ = ["ExpertPolicy", "GaitReference", "OptimalGaitReference", "SpeedUnreachableError", "DEFAULT_KP",
           "DEFAULT_KD", "optimal_gait_of", "EXPERT_OPTIMAL_STARTS"]

DEFAULT_KP = 3e-5  # N m / rad
DEFAULT_KD = 9e-8  # N m s / rad
# the optimiser's starts for the expert: every default start ends at the same gait for the three costs
# (experiments/nonlinear_optimum.py), so one start keeps the expert's set-up short
EXPERT_OPTIMAL_STARTS = ("frequency-scaled",)
OPTIMAL_MARGIN = 0.05  # the expert's safety margin on the rules (optimal_gait_of), rad and relative
# its relative margin on the amplitude bound (the -v1 bilinear env's 10 rad^2): on the bilinear Jellyfish the
# windowed amplitude of the tracked gait rises at most 0.2 % above the gait's (window ripple and tracking; measured
# for power, bending rate, torque rate, tests/test_amplitude_rule.py), while the optimum's cost grows fast as the
# bound shrinks (power: +1.1 % at 1 %, +5.5 % at 5 %; torque rate: +4 % and +24 %, SLSQP not converged)
OPTIMAL_AMPLITUDE_MARGIN = 0.01
STEER_TAU = 0.25  # s, time constant of the optimal expert's heading loop
STEER_RATE = 0.3  # rad/s, largest turning rate it commands
STEER_SHARE = 0.03  # largest phasor change of the heading loop, relative to the stroke


def _turning_direction(gait, core) -> np.ndarray | None:
    """Joint-phasor change (K, l) per unit mean turning rate (rad/s), of least norm: grad rho / |grad rho|^2,
    with grad rho the adjoint gradient of the periodic solution's mean turning rate at the gait."""
    from swimenv.gait.periodic import PeriodicProblem

    m = core.model
    prob = PeriodicProblem(m.chain, m.posture.eta, core.cfg.cost, harmonics=gait.harmonics, points=gait.tau.size)
    p = prob.join(gait.joint_phasors, gait.omega)
    x, lu = prob.solve(p)
    _, grads = prob.functionals(p, x, lu)
    g = grads["rho"][:-1]
    Kl = gait.harmonics * prob.l
    if not np.linalg.norm(g) > 1e-6:  # (rad/s per rad) e.g. one harmonic on the straight chain: rho = 0 identically
        return None
    d = g / float(g @ g)
    return (d[:Kl] + 1j * d[Kl:]).reshape(gait.harmonics, prob.l)


def optimal_gait_of(core, margin: float = 0.0, solver: str = "slsqp", amplitude_margin: float | None = None,
                    **kwargs):
    """The least-cost periodic gait of an env core's dynamics, cost, target speed and rules (cached).

    :param core: a :class:`~swimenv.envs.core.SwimmerCore`.
    :param margin: tighten the rules by this much: joint limit - margin (rad), clearance x (1 + margin),
        amplitude bound (the env's ``amplitude_bound``, if any) x (1 - amplitude_margin).
    :param amplitude_margin: the relative margin on the amplitude bound; None (default): ``margin``.
    :param solver: ``"slsqp"`` (:func:`~swimenv.gait.nonlinear.solve_nonlinear_gait`) or ``"ipopt"``
        (:func:`~swimenv.gait.ipopt_solver.solve_gait_ipopt`, which reaches its KKT point for K > 1 too; its
        ``initial`` gaits, e.g. the committed optimum of ``experiments/results/convergence_in_k.json``,
        make the solve with the margin a short one).
    :param kwargs: passed to the solver (e.g. ``harmonics``, ``initial``).
    """
    from swimenv.model.contact import TaskRules

    if solver not in ("slsqp", "ipopt"):
        raise ValueError(f"solver must be 'slsqp' or 'ipopt', got {solver!r}")
    cfg = core.cfg
    rules = getattr(cfg, "rules", None)
    if rules is None:
        rules = TaskRules(joint_limit=min(float(cfg.joint_limit), float(np.pi)),
                          contact_clearance=getattr(cfg, "contact_clearance", None))
    am = margin if amplitude_margin is None else float(amplitude_margin)
    if not (np.isfinite(am) and 0.0 <= am < 1.0):
        raise ValueError(f"amplitude_margin must be in [0, 1), got {amplitude_margin!r}")
    if margin or am:
        # the optimum sits on the clearance rule; tracking it with a PD leaves errors of ~1e-3 rad, so
        # the expert's gait keeps a small margin or the env's self-contact rule would end its episode
        body = core.model.posture.body
        # (and the amplitude bound x (1 - margin): the env checks it on a boxcar window that is rarely a whole
        # number of periods, where a gait on the bound ripples above it by ~1/(omega window), docs/reward.md)
        bound = rules.amplitude_bound
        rules = dataclasses.replace(rules, joint_limit=rules.joint_limit - margin,
                                    contact_clearance=rules.clearance_for(body) * (1.0 + margin),
                                    amplitude_bound=None if bound is None else bound * (1.0 - am))
    if solver == "ipopt":
        key = (id(core.model.posture), cfg.cost, cfg.target_speed, cfg.dynamics, rules,
               repr(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key not in _IPOPT_CACHE:
            from swimenv.gait.ipopt_solver import solve_gait_ipopt

            sol = solve_gait_ipopt(core.model.posture, cfg.cost, target_speed=cfg.target_speed,
                                   dynamics=cfg.dynamics, rules=rules, **kwargs)
            if not sol.converged:
                raise GaitError(f"the IPOPT solve of the expert's gait did not converge (KKT {sol.kkt_residual:.1e}, "
                                f"admissible {sol.admissible_2048.admissible}, status {sol.status})")
            _IPOPT_CACHE[key] = sol.gait
        return _IPOPT_CACHE[key]
    from swimenv.gait.nonlinear import solve_nonlinear_gait

    kw = {"starts": EXPERT_OPTIMAL_STARTS, **kwargs}
    return solve_nonlinear_gait(core.model.posture, cfg.cost, target_speed=cfg.target_speed, dynamics=cfg.dynamics,
                                rules=rules, **kw)


_IPOPT_CACHE: dict = {}


class OptimalGaitReference:
    """theta*(t) = eta + s(t) (theta_opt(t) - eta) for a :class:`~swimenv.gait.nonlinear.NonlinearGait`,
    with the start-up ramp s(t) of :class:`GaitReference`.

    :param gait: the optimiser's result; :param ramp_periods: ramp length in periods.
    """

    def __init__(self, gait, ramp_periods: float = 1.0) -> None:
        from swimenv.gait.periodic import reconstruction_matrix

        self.gait = gait
        self.eta = np.asarray(gait.eta, dtype=float)
        self.omega = float(gait.omega)
        self.ramp_periods = float(ramp_periods)
        self.P_phi = reconstruction_matrix(self.eta.shape[0])

    def heading(self, t) -> np.ndarray:
        """The reference's heading (mean of theta* - eta) at times t, (N,)."""
        return np.mean(self.at(t)[0] - self.eta, axis=1)

    def steered(self, t, dphasors: np.ndarray | None):
        """(theta*, theta*_dot, theta*_ddot) with joint phasors changed by dphasors (N, K, l) (held constant)."""
        th, dth, ddth = self.at(t)
        if dphasors is None:
            return th, dth, ddth
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.arange(1, dphasors.shape[1] + 1)
        e = np.exp(1j * self.omega * np.outer(t, k))  # (N, K)
        dphi = np.real(np.einsum("nk,nkl->nl", e, dphasors))
        ddphi = np.real(np.einsum("nk,nkl->nl", 1j * k * self.omega * e, dphasors))
        dddphi = np.real(np.einsum("nk,nkl->nl", -(k * self.omega) ** 2 * e, dphasors))
        P = self.P_phi
        return th + dphi @ P.T, dth + ddphi @ P.T, ddth + dddphi @ P.T

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    def at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta*, theta*_dot, theta*_ddot) at times t (N,), each (N, n)."""
        from swimenv.expert.reference import ramped

        t = np.atleast_1d(np.asarray(t, dtype=float))
        g = self.gait
        d0, d1, d2 = ramped(t, self.ramp_periods * self.period, g.theta(t) - self.eta, g.dtheta(t), g.ddtheta(t))
        return self.eta + d0, d1, d2

    def feedforward(self, model, t, theta, v, dphasors: np.ndarray | None = None) -> np.ndarray:
        """Joint torques (N, l): the inverse dynamics of ``model`` (a Chain, eq. 1, or a BilinearModel,
        eq. 3) along theta*(t) (steered by ``dphasors``) turned to the measured heading of ``theta`` (N, n),
        at velocity v (N, 2)."""
        from swimenv.model.bilinear import BilinearModel

        th, dth, ddth = self.steered(t, dphasors)
        v = np.atleast_2d(v)
        shift = np.mean(np.atleast_2d(theta) - th, axis=1, keepdims=True)
        th = th + shift
        if isinstance(model, BilinearModel):
            vt = th - model.eta
            tau = ddth @ model.J.T + dth @ model.D.T + vt @ model.K.T + np.einsum("inm,bm,bi->bn", model.Lam, vt, v)
            return tau @ model.chain.B_act_pinv.T
        _, u = model.inverse_dynamics(th, dth, ddth, v)
        return u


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
    :param gait: ``"paper"`` (the bilinear optimum of Theorem 1, default) or ``"optimal"`` (the
        least-cost periodic gait of the env's dynamics under the env's rules; ``matched`` and ``scale``
        do not apply).
    :param optimal_kwargs: extra arguments of :func:`optimal_gait_of` (e.g. ``{"harmonics": 3}``).
    """

    def __init__(self, core, *, matched: bool = False, kp: float = DEFAULT_KP, kd: float = DEFAULT_KD,
                 ramp_periods: float = 1.0, scale: float | None = None, best_effort: bool = False,
                 feedforward: bool = True, gait: str = "paper", optimal_kwargs: dict | None = None) -> None:
        for name, val in (("kp", kp), ("kd", kd), ("ramp_periods", ramp_periods)):
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
        if gait not in ("paper", "optimal"):
            raise ValueError(f"gait must be 'paper' or 'optimal', got {gait!r}")
        if gait == "optimal" and (matched or scale is not None):
            raise ValueError("gait='optimal' tracks the optimiser's gait at the target speed: matched and scale do not apply")
        self.gait = gait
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
        if self.gait == "optimal":
            self.optimal = optimal_gait_of(core, **{"margin": OPTIMAL_MARGIN, "amplitude_margin": OPTIMAL_AMPLITUDE_MARGIN,
                                                    **(optimal_kwargs or {})})
            self.ref = OptimalGaitReference(self.optimal, float(ramp_periods))
            self.reached_target = True
            self._turn = _turning_direction(self.optimal, core) if self.cfg.dynamics == "nonlinear" else None
        else:
            self.optimal = None
            self._turn = None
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
        dph = self._steer(t, theta)
        th_r, dth_r, _ = self._ref_at(t, dph)
        u_ff = self._ff(t + 0.5 * self.dt, theta, v, dph) if self.feedforward else 0.0
        return u_ff + self.kp * ((th_r - theta) @ B_a) + self.kd * ((dth_r - dtheta) @ B_a)

    def _ref_at(self, t, dph):
        if self.optimal is not None:
            return self.ref.steered(t, dph)
        return self.ref.at(t)

    def _ff(self, t, theta, v, dph=None):
        if self.optimal is not None:
            return self.ref.feedforward(self.model, t, theta, v, dph)
        return feedforward_torque(self.model, self.ref, t, v)

    def _steer(self, t, theta):
        """Heading loop of the optimal expert (None otherwise): the body's rotation is free and an
        asymmetric gait's start-up leaves a heading offset that costs speed along the target. A slow
        P loop commands a turning rate rho_cmd = -(heading - heading*(t)) / STEER_TAU (bounded by
        STEER_RATE) through the joint-phasor change of least norm that produces it, d rho / d phi_hat
        (the optimiser's exact gradient); it vanishes on the periodic orbit."""
        if self._turn is None:
            return None
        err = np.mean(theta - self.ref.eta, axis=1) - self.ref.heading(t)
        rate = np.clip(-err / STEER_TAU, -STEER_RATE, STEER_RATE)
        on = np.clip(t / self.ref.period - self.ref.ramp_periods, 0.0, 1.0)  # after the ramp, over one period
        dph = (on * rate)[:, None, None] * self._turn[None]
        # never change the stroke by more than STEER_SHARE of its size
        size = np.linalg.norm(dph.reshape(dph.shape[0], -1), axis=1)
        cap = STEER_SHARE * np.linalg.norm(self.optimal.joint_phasors)
        return dph * np.minimum(1.0, cap / np.maximum(size, 1e-300))[:, None, None]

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
            dph = self._steer(t, theta)
            th_r, dth_r, _ = self._ref_at(t + 0.5 * self.dt, dph)
            B_a = self.chain.B_act
            u_ff = self._ff(t + 0.5 * self.dt, theta, v, dph) if self.feedforward else 0.0
            kp, kd = self.cfg.servo_kp, self.cfg.servo_kd
            setpoint = th_r @ B_a + (u_ff + kd * (dth_r @ B_a)) / kp
            act = (setpoint - self.core.phi_eta_a) / self.core.servo_range
        self.clock = self.clock + self.dt
        act = np.clip(act, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state
