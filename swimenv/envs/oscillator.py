r"""The policy-driven oscillator interface, ``action_mode="oscillator"`` (issue 20; the CPG-RL idea of
Bellegarda & Ijspeert, "CPG-RL: Learning Central Pattern Generators for Quadruped Locomotion", 2022).

Every decision (``control_dt``, default 20 ms, a whole number of 2 ms tracking periods) the action
a in [-1, 1]^(2 l + 1) (l actuated joints) sets the oscillator's parameters for the next decision:

    A_j     = A_0 (A_max / A_0)^a[j]                      amplitude (rad), in [A_0^2 / A_max, A_max]
    delta_j = -2 pi j / l + pi a[l + j]                   phase offset (rad), j = 0 .. l-1
    omega   = w_min * (w_max / w_min)^((a[2 l] + 1) / 2)  frequency (rad/s), in [w_min, w_max]

with A_max = ``osc_amplitude`` (default the joint limit 0.9 pi = 2.83 rad), A_0 = ``osc_amplitude_zero``
(0.1 rad), [w_min, w_max] = [``osc_omega_min``, ``osc_omega_max``] = [5, 100] rad/s (the optimal
K = 1 gaits of the study's cells are at 10-30 rad/s, the paper's at 12-84). The env integrates one phase
for the whole body continuously, psi(t + h) = psi(t) + omega h (psi = 0 at a reset; a change of
frequency bends the phase, it never jumps), and the joints are commanded

    phi*_j(t) = phi_eta_j + s(t) A_j sin(psi(t) + delta_j),                       (the oscillator)

s(t) a C^2 start-up ramp from 0 to 1 over the first nominal gait period after a reset
(:func:`swimenv.expert.reference.ramped`). A and delta are held over a decision (a change is a step of
the commanded angles that the tracking absorbs). The K = 1 gait phi_eta + Re[phi_hat e^{i omega t}] is
the action with A_j = |phi_hat_j|, delta_j = arg(phi_hat_j) + pi / 2 (:func:`oscillator_action_of_gait`).

**What a = 0 commands**: a travelling wave of one body length, head to tail (delta_j = -2 pi j / l),
of 0.1 rad on every joint at omega = sqrt(w_min w_max) = 22.4 rad/s. Held, it swims the Leech at
-56 mm/s (the target's way) for ~1x c_ref and the Jellyfish at +1 mm/s for 0.17 c_ref, without
self-contact (means over 2-4 s; the same wave at 0.2 rad: -107 and -7 mm/s; all joints in phase at
0.2 rad end by self-contact within 0.9 s). So a = 0 is off the zero-stroke saddle. No stroke (A = 0), where the
expected return's gradient in the policy mean vanishes (the mean speed is quadratic in the stroke),
is not in the action space; its nearest point is a = -1 on every amplitude (A_0^2 / A_max = 3.5 mrad).

**Tracking** (part of the interface, like the servo's PD in servo mode): the servo of servo mode, a PD
inside the integrator at every RK4 stage of 0.25 ms steps, u = clip(kp (phi_set - phi) - kd phi_dot,
+-limit) (``servo_kp``, ``servo_kd``), with its set point refreshed every 2 ms (:data:`TRACK_DT`) at
the middle of the tracking period (the K = 1 optimum's speed and cost agree with 1 ms refreshes to
0.1%; 5 ms is 0.5% off):

* ``osc_tracking="feedforward"`` (default): phi_set = phi* + (u_ff + kd phi*_dot) / kp, u_ff the
  inverse-dynamics torque of the env's own model (eq. 1 or eq. 3) for the commanded joint motion at
  the measured velocity, heading and heading rate, with the body's rotation left free
  (:meth:`OscillatorModeCore.feedforward_torque`; the expert's law and gains expressed as the servo's
  set point, :mod:`swimenv.expert`). The tracking knows nothing of the optimum: it realises whatever
  oscillation it is given, so the optimal K = 1 gaits lie in the action space (tests/test_oscillator_mode.py).
* ``osc_tracking="servo"``: phi_set = phi* (the plain servo). On the Leech the first harmonic of the
  expert's set point then swims the K = 1 power optimum to 0.1% in speed and 0.3% in power; on the
  Jellyfish the nonlinear fluid torque needs set-point harmonics (up to 1.2x the fundamental at
  joints 6 and 12) and a mean offset (0.34 rad at the centre joint) that one oscillator cannot
  command: that set point swims at -31 mm/s instead of -100 (docs/reward.md, "oscillator").

Reward: the mean of the 2 ms tracking periods' rewards (the torque/servo-mode reward of each period,
so a decision's reward is ~ -1 at the optimum, like a servo step; a termination pays the periods left,
divided alike: ending early never pays). ``info`` holds the period means (``cost_rate``, ``v_x``,
``v_y``, ``power``, ``positive_power``), the end state's ``distance``, ``heading``, ``diverged``,
``self_contact``, ``time``, and ``omega`` (commanded, rad/s) and ``phase`` (psi mod 2 pi at the end).

Observation: the env's observation (:class:`~swimenv.envs.swimmer.SwimmerEnv`) followed by
sin psi, cos psi, A (l, rad), delta (l, rad, wrapped to [-pi, pi)) and omega (rad/s) of the oscillator now (before a
decision: its last command; after a reset: the a = 0 values). These entries carry no noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swimenv.envs.core import SwimmerConfig, SwimmerCore
from swimenv.expert.reference import ramped

__all__ = ["OscillatorModeCore", "oscillator_from_action", "oscillator_action", "oscillator_action_of_gait",
           "TRACK_DT", "OscillatorSpec"]

TRACK_DT = 2e-3  # s: the tracking period (the servo's set point is refreshed at its middle)
RAMP_PERIODS = 1.0  # the start-up ramp, in nominal gait periods


@dataclasses.dataclass(frozen=True)
class OscillatorSpec:
    """The action scaling of the oscillator (module docstring).

    :ivar n_joints: l; :ivar amplitude: A_max (rad); :ivar amplitude_zero: A_0, the amplitude of a = 0 (rad);
    :ivar omega_min, omega_max: the frequency range (rad/s).
    """

    n_joints: int
    amplitude: float
    amplitude_zero: float
    omega_min: float
    omega_max: float

    @classmethod
    def of(cls, cfg: SwimmerConfig, n_joints: int) -> OscillatorSpec:
        """The spec of an env config."""
        return cls(int(n_joints), float(cfg.osc_amplitude), float(cfg.osc_amplitude_zero),
                   float(cfg.osc_omega_min), float(cfg.osc_omega_max))

    @property
    def action_dim(self) -> int:
        return 2 * self.n_joints + 1

    @property
    def amplitude_min(self) -> float:
        """The smallest amplitude, A_0^2 / A_max (rad): a = -1."""
        return self.amplitude_zero ** 2 / self.amplitude

    @property
    def phase_zero(self) -> np.ndarray:
        """The phase offsets of a = 0 (l,): a travelling wave of one body length, -2 pi j / l."""
        return -2.0 * np.pi * np.arange(self.n_joints) / self.n_joints


def oscillator_from_action(action: np.ndarray, spec: OscillatorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (N, l) rad, delta (N, l) rad, omega (N,) rad/s) of actions (N, 2 l + 1) in [-1, 1]."""
    a = np.asarray(action, dtype=float)
    l = spec.n_joints
    A = spec.amplitude_zero * (spec.amplitude / spec.amplitude_zero) ** a[:, :l]
    delta = spec.phase_zero + np.pi * a[:, l:2 * l]
    omega = spec.omega_min * (spec.omega_max / spec.omega_min) ** ((a[:, 2 * l] + 1.0) / 2.0)
    return A, delta, omega


def oscillator_action(A, delta, omega: float, spec: OscillatorSpec, *, clip_amplitude: bool = False) -> np.ndarray:
    """The action (2 l + 1,) of amplitudes ``A`` (l,) rad, phase offsets ``delta`` (l,) rad (any value:
    delta - delta_0 is wrapped to [-pi, pi)) and frequency ``omega`` rad/s.

    :param clip_amplitude: raise amplitudes below A_0^2 / A_max to it (an error of at most 3.5 mrad by
        default on those joints) instead of refusing them.
    :raises ValueError: an amplitude above A_max (or below A_0^2 / A_max without ``clip_amplitude``), or a
        frequency outside [w_min, w_max].
    """
    A = np.asarray(A, dtype=float)
    lo = spec.amplitude_min
    if np.any(A > spec.amplitude * (1 + 1e-12)) or (not clip_amplitude and np.any(A < lo * (1 - 1e-12))):
        raise ValueError(f"amplitudes must lie in [{lo:.4g}, {spec.amplitude:.4g}] rad (osc_amplitude_zero^2 / "
                         f"osc_amplitude, osc_amplitude), got [{A.min():.4g}, {A.max():.4g}]")
    if not spec.omega_min * (1 - 1e-12) <= omega <= spec.omega_max * (1 + 1e-12):
        raise ValueError(f"omega must lie in [{spec.omega_min:g}, {spec.omega_max:g}] rad/s (osc_omega_min, "
                         f"osc_omega_max), got {omega:.4g}")
    A = np.maximum(A, lo)
    a_amp = np.log(A / spec.amplitude_zero) / math.log(spec.amplitude / spec.amplitude_zero)
    d = (np.asarray(delta, dtype=float) - spec.phase_zero + np.pi) % (2 * np.pi) - np.pi
    a_w = 2.0 * math.log(omega / spec.omega_min) / math.log(spec.omega_max / spec.omega_min) - 1.0
    return np.clip(np.concatenate([a_amp, d / np.pi, [a_w]]), -1.0, 1.0)


def oscillator_action_of_gait(joint_phasor, omega: float, spec: OscillatorSpec, **kwargs) -> np.ndarray:
    """The action that commands the one-harmonic gait phi_eta + Re[phi_hat e^{i omega t}]:
    A = |phi_hat|, delta = arg(phi_hat) + pi / 2 (Re[z e^{i x}] = |z| sin(x + arg z + pi / 2))."""
    ph = np.asarray(joint_phasor, dtype=complex)
    return oscillator_action(np.abs(ph), np.angle(ph) + np.pi / 2, omega, spec, **kwargs)


class OscillatorModeCore:
    """N swimmers with the oscillator interface: a servo-mode :class:`SwimmerCore` with 2 ms control
    periods of 0.25 ms RK4 steps, whose set points the oscillator and the tracking produce (module
    docstring). It offers the core's interface to the envs (``step``, ``observe``, ``reset_bodies``,
    the state arrays); ``l`` is the action dimension 2 l_joints + 1."""

    def __init__(self, cfg: SwimmerConfig, num_envs: int) -> None:
        if cfg.action_mode != "oscillator":
            raise ValueError(f"OscillatorModeCore needs action_mode='oscillator', got {cfg.action_mode!r}")
        self.cfg = cfg
        self.num_envs = N = int(num_envs)
        n_track = int(round(cfg.control_dt / TRACK_DT))
        if n_track < 1 or abs(n_track * TRACK_DT - cfg.control_dt) > 1e-9:
            raise ValueError(f"control_dt must be a whole number of {TRACK_DT * 1e3:g} ms tracking periods in "
                             f"oscillator mode ({TRACK_DT:g}, {2 * TRACK_DT:g}, ..., 0.1 s), got {cfg.control_dt}")
        self.n_track = n_track
        if cfg.substeps % n_track:
            raise ValueError(f"substeps must be a multiple of control_dt / {TRACK_DT * 1e3:g} ms = {n_track} in oscillator mode "
                             f"(RK4 steps per decision), got {cfg.substeps}")
        inner_cfg = dataclasses.replace(cfg, action_mode="servo", control_dt=TRACK_DT,
                                        substeps=cfg.substeps // n_track)
        self.inner = inner = SwimmerCore(inner_cfg, N)
        self.n_joints_actuated = lj = inner.l
        self.feedforward = cfg.osc_tracking == "feedforward"
        if self.feedforward and lj != inner.n - 1:
            raise ValueError(f"osc_tracking='feedforward' needs every joint actuated (actuated='all'); this body has "
                             f"{lj} of {inner.n - 1} joints actuated (use osc_tracking='servo')")
        self.spec = OscillatorSpec.of(cfg, lj)
        self.l = self.spec.action_dim
        self.dt = cfg.control_dt
        self.max_steps = int(math.ceil(inner.max_steps / n_track))
        self.ramp_time = RAMP_PERIODS * inner.model.gait_period
        n = inner.n
        self._rec = np.linalg.inv(np.vstack([inner.chain.B.T, np.full((1, n), 1.0 / n)]))
        zero = oscillator_from_action(np.zeros((1, self.l)), self.spec)
        self._A0, self._d0, self._w0 = zero[0][0], zero[1][0], float(zero[2][0])
        self.psi = np.zeros(N)
        self.A = np.tile(self._A0, (N, 1))
        self.delta = np.tile(self._d0, (N, 1))
        self.omega = np.full(N, self._w0)
        self.obs_dim = inner.obs_dim + 2 + 2 * lj + 1
        self.obs_high = np.concatenate([inner.obs_high, np.ones(2), np.full(lj, self.spec.amplitude),
                                        np.full(lj, np.pi), [self.spec.omega_max]]).astype(np.float32)

    def __getattr__(self, name):  # the state arrays and helpers of the inner core
        if name in ("inner", "__setstate__", "__getstate__"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def tracking_model(self):
        """The model whose inverse dynamics the feedforward uses (the env's own: eq. 1 or eq. 3)."""
        m = self.inner.model
        return m.bilinear if self.cfg.dynamics == "bilinear" else m.chain

    # ----------------------------------------------------------------- the interface used by the envs
    def reset_bodies(self, idx: np.ndarray, rngs, from_rest: bool = False) -> None:
        self.inner.reset_bodies(idx, rngs, from_rest=from_rest)
        idx = np.asarray(idx, dtype=int)
        self.psi[idx] = 0.0
        self.A[idx] = self._A0
        self.delta[idx] = self._d0
        self.omega[idx] = self._w0

    def observe(self, rngs=None, idx=None) -> np.ndarray:
        base = self.inner.observe(rngs, idx)
        rows = slice(None) if idx is None else np.asarray(idx)
        psi = self.psi[rows]
        delta = (self.delta[rows] + np.pi) % (2 * np.pi) - np.pi
        extra = np.concatenate([np.sin(psi)[:, None], np.cos(psi)[:, None], self.A[rows], delta,
                                self.omega[rows][:, None]], axis=1)
        obs = np.concatenate([base, extra.astype(np.float32)], axis=1)
        return np.clip(obs, -self.obs_high, self.obs_high)

    def heading(self) -> np.ndarray:
        return self.inner.heading()

    def vbar(self) -> np.ndarray:
        return self.inner.vbar()

    def reset_info_extra(self) -> dict:
        """The oscillator's own info keys at a reset (N,) each."""
        return {"omega": self.omega.copy(), "phase": np.mod(self.psi, 2 * np.pi)}

    def reference(self, t: np.ndarray, psi: np.ndarray):
        """phi*, phi*_dot, phi*_ddot (N, l) at body times t (N,) and oscillator phases psi (N,)."""
        w = self.omega[:, None]
        x = psi[:, None] + self.delta
        g = self.A * np.sin(x)
        dg = self.A * w * np.cos(x)
        ddg = -self.A * w * w * np.sin(x)
        g, dg, ddg = ramped(t, self.ramp_time, g, dg, ddg)
        return self.inner.phi_eta_a + g, dg, ddg

    def setpoint(self, t: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """The servo's set point (N, l) for the tracking period centred on body time t, phase psi."""
        inner = self.inner
        phi, dphi, ddphi = self.reference(t, psi)
        if not self.feedforward:
            return phi
        u_ff = self.feedforward_torque(phi, dphi, ddphi)
        kp, kd = inner.cfg.servo_kp, inner.cfg.servo_kd
        return phi + (u_ff + kd * dphi) / kp  # eq. of swimenv.expert: the servo then applies u_ff + PD

    def feedforward_torque(self, phi, dphi, ddphi) -> np.ndarray:
        """Inverse dynamics of the env's model for commanded joint motion (phi, dphi, ddphi) (N, l) from
        the measured state: the body's free rotation is not prescribed.

        The link angles are eta + P (phi - phi_eta) + alpha 1 with the measured heading alpha and rate
        alpha_dot; the rotation's acceleration alpha_ddot is the one the dynamics gives: with
        tau_0 = J theta_ddot_0 + (the rest of eq. 1 / eq. 3, first row) at alpha_ddot = 0, the joint
        torques only act in range(B) = 1^perp (1^T B = 0), so J 1 alpha_ddot + tau_0 must be orthogonal
        to 1: alpha_ddot = -1^T tau_0 / 1^T J 1, and u = pinv(B_a) (tau_0 + J 1 alpha_ddot), exact."""
        inner = self.inner
        n = inner.n
        y = inner.y
        theta, dtheta, v = y[:, :n], y[:, n:2 * n], y[:, 2 * n + 2:]
        rec = self._rec  # [phi - phi_eta, heading] -> vartheta: its last column is 1
        heading = (theta - inner.eta).mean(axis=1)
        th = inner.eta + np.concatenate([phi - inner.phi_eta_a, heading[:, None]], axis=1) @ rec.T
        dth = np.concatenate([dphi, dtheta.mean(axis=1, keepdims=True)], axis=1) @ rec.T
        ddth = np.concatenate([ddphi, np.zeros((theta.shape[0], 1))], axis=1) @ rec.T
        m = self.tracking_model
        if self.cfg.dynamics == "bilinear":
            vt = th - m.eta
            tau0 = ddth @ m.J.T + dth @ m.D.T + vt @ m.K.T + np.einsum("inm,bm,bi->bn", m.Lam, vt, v)
            J1 = np.broadcast_to(m.J.sum(axis=1), tau0.shape)
        else:
            Jt = m.mass_matrix(th)
            tau0 = np.einsum("bij,bj->bi", Jt, ddth) - m.applied_torque(th, dth, v)[0]
            J1 = Jt.sum(axis=2)
        acc = -tau0.sum(axis=1) / J1.sum(axis=1)
        tau = tau0 + J1 * acc[:, None]
        return tau @ inner.chain.B_act_pinv.T

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> dict:
        """One decision: set the oscillator's parameters of the active bodies, then ``n_track`` tracking
        periods of :data:`TRACK_DT`."""
        inner, N = self.inner, self.num_envs
        live = np.ones(N, dtype=bool) if active is None else np.asarray(active, dtype=bool).copy()
        live &= ~inner.ended()  # divergence, self-contact, the amplitude rule
        A, delta, omega = oscillator_from_action(action, self.spec)
        self.A = np.where(live[:, None], A, self.A)
        self.delta = np.where(live[:, None], delta, self.delta)
        self.omega = np.where(live, omega, self.omega)
        reward = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        sums = {k: np.zeros(N) for k in ("cost_rate", "v_x", "v_y", "power", "positive_power")}
        taken = np.zeros(N, dtype=np.int64)
        last_info = None
        h = TRACK_DT
        for _ in range(self.n_track):
            act_now = live & ~terminated & ~truncated
            if not act_now.any():
                break
            sp = self.setpoint(inner.t + 0.5 * h, self.psi + 0.5 * h * self.omega)
            a = (sp - inner.phi_eta_a) / inner.servo_range  # the servo mode's action (not clipped: the PD's torque is)
            out = inner.step(a, active=act_now)
            info = out["info"]
            reward += np.where(act_now, out["reward"], 0.0)
            for k in sums:
                sums[k] += np.where(act_now, info[k], 0.0)
            taken += act_now
            self.psi = np.where(act_now, self.psi + h * self.omega, self.psi)  # continuous phase
            terminated |= act_now & out["terminated"]
            truncated |= act_now & out["truncated"]
            last_info = info
        self.psi = np.mod(self.psi, 2 * np.pi)
        cnt = np.maximum(taken, 1)
        info = {k: sums[k] / cnt for k in sums}
        if last_info is None:  # no body was live
            n = inner.n
            last_info = {"distance": (inner.y[:, 2 * n:2 * n + 2] - inner.com0) @ inner.direction,
                         "heading": inner.heading(), "diverged": inner.diverged.copy(),
                         "self_contact": inner.contact.copy(), "time": inner.t.copy(), **inner.amplitude_info()}
        for k in ("distance", "heading", "diverged", "self_contact", "time", *inner.amplitude_info()):
            info[k] = last_info[k]
        info["omega"] = self.omega.copy()
        info["phase"] = self.psi.copy()
        return {"reward": reward / self.n_track, "terminated": terminated, "truncated": truncated & ~terminated,
                "vbar": inner.vbar(), "info": info}
