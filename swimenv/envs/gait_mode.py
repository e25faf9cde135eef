"""The per-stroke gait interface, ``action_mode="gait"`` (issue 12): one decision per gait period.

An action a in [-1, 1]^(2 K l + 1) sets the next period's K-harmonic joint phasors and frequency:

    phi_hat_k,j = c_k,j + A * (a[k, j] + i a[K + k, j])   (k = 1..K, j = 1..l; (K, l) row-major; A = gait_amplitude,
                                                   by default the joint limit 0.9 pi: no admissible gait is cut off)
    omega       = omega* * gait_omega_range ** a[-1]                 (omega* the paper's optimum's)

with the centre c = 0 (``gait_center="zero"``: a = 0 is no stroke) or the paper's optimal gait's
joint phasors in its first harmonic (``gait_center="paper"``: a = 0 is the paper's gait at its
frequency, an initial policy of the bilinear model's optimum, not of the env's dynamics'),

and the next ``T = 2 pi / omega`` seconds (rounded to whole control periods of 1 ms) follow

    phi*(tau) = phi_eta + s(tau) sum_k Re[phi_hat_k e^{i k omega tau}],   tau in [0, T),

realised by a **tracking layer**, part of the interface as the servo's PD is of servo mode: at
every 1 ms control period the joint torque is the inverse-dynamics feedforward of the env's own
model (eq. 1 or eq. 3) along phi* at the middle of the period with the measured velocity and
heading, plus joint PD (the expert's law and gains, :mod:`swimenv.expert`), held over the period
and clipped to the torque limits. The tracking layer knows nothing of the optimum: it realises
whatever gait it is given. s(tau) is a smooth start-up ramp over the first decision after a reset
(the body starts at rest in shape); later decisions start at phase 0 of their own gait, so a
change of gait between strokes is a step the PD absorbs.

The reward of a decision is the sum of the torque-mode rewards of its control periods, so an
episode's return is that of the trajectory it produced, whatever the frequencies chosen. Its
``info`` holds the period means (``cost_rate``, ``v_x``, ``v_y``, ``power``, ``positive_power``),
the end state's ``distance``, ``heading``, ``diverged``, ``self_contact``, ``time``, and
``steps`` (control periods in the decision), ``omega`` (commanded) and ``clip_fraction`` (share of
torque entries at a limit).

Every joint must be actuated (the phasors command all joint angles). The optimal harmonic gaits
(the paper's and the nonlinear optimum) lie inside the default action space (tests/test_gait_mode.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swimenv.envs.core import SwimmerConfig, SwimmerCore
from swimenv.expert.reference import feedforward_torque, ramped

__all__ = ["GaitModeCore", "make_core", "gait_action", "gait_from_action", "TRACKING_KP", "TRACKING_KD"]

TRACKING_KP = 3e-5  # N m / rad: the expert's gains (benchmarks/expert_gain_study.py)
TRACKING_KD = 9e-8  # N m s / rad


def make_core(cfg: SwimmerConfig, num_envs: int):
    """The simulation core of an env: :class:`GaitModeCore` for ``action_mode="gait"``,
    :class:`~swimenv.envs.oscillator.OscillatorModeCore` for ``"oscillator"``, else
    :class:`~swimenv.envs.core.SwimmerCore`."""
    if cfg.action_mode == "gait":
        return GaitModeCore(cfg, num_envs)
    if cfg.action_mode == "oscillator":  # the policy-driven oscillator (swimenv.envs.oscillator)
        from swimenv.envs.oscillator import OscillatorModeCore

        return OscillatorModeCore(cfg, num_envs)
    return SwimmerCore(cfg, num_envs)


def gait_from_action(action: np.ndarray, K: int, n_joints: int, amplitude: float, omega_ref: float,
                     omega_range: float, center=None) -> tuple[np.ndarray, np.ndarray]:
    """(phi_hat (N, K, l) complex, omega (N,)) of actions (N, 2 K l + 1) in [-1, 1] (module docstring);
    ``center`` (K, l) complex: the phasors of a = 0 (None: zero)."""
    a = np.asarray(action, dtype=float)
    kl = K * n_joints
    re = a[:, :kl].reshape(-1, K, n_joints)
    im = a[:, kl:2 * kl].reshape(-1, K, n_joints)
    ph = amplitude * (re + 1j * im)
    if center is not None:
        ph = ph + np.asarray(center, dtype=complex)[None]
    return ph, omega_ref * omega_range ** a[:, -1]


def gait_action(phi_hat, omega: float, *, amplitude: float, omega_ref: float, omega_range: float,
                center=None) -> np.ndarray:
    """The action (2 K l + 1,) that commands joint phasors ``phi_hat`` ((K, l) or (l,)) at ``omega``
    (relative to ``center``, the phasors of a = 0, if given); raises ``ValueError`` when the gait lies
    outside the action space."""
    ph = np.atleast_2d(np.asarray(phi_hat, dtype=complex))
    if center is not None:
        c = np.zeros_like(ph)
        cc = np.atleast_2d(np.asarray(center, dtype=complex))
        c[: cc.shape[0]] = cc[: ph.shape[0]]
        ph = ph - c
    a = np.concatenate([ph.real.ravel(), ph.imag.ravel()]) / amplitude
    w = math.log(omega / omega_ref) / math.log(omega_range)
    out = np.append(a, w)
    if np.max(np.abs(out)) > 1.0 + 1e-12:
        raise ValueError(f"the gait lies outside the action space (largest |a| = {np.max(np.abs(out)):.3g}): "
                         f"raise gait_amplitude (now {amplitude} rad) or gait_omega_range (now {omega_range})")
    return np.clip(out, -1.0, 1.0)


class GaitModeCore:
    """N swimmers with the per-stroke gait interface: a torque-mode :class:`SwimmerCore` (1 ms
    control periods) driven by the tracking layer (module docstring). It offers the core's
    interface to the envs (``step``, ``observe``, ``reset_bodies``, the state arrays); ``l`` is the
    action dimension 2 K l_joints + 1 and ``n_joints_actuated`` the joints'."""

    def __init__(self, cfg: SwimmerConfig, num_envs: int) -> None:
        if cfg.action_mode != "gait":
            raise ValueError(f"GaitModeCore needs action_mode='gait', got {cfg.action_mode!r}")
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.inner = SwimmerCore(dataclasses.replace(cfg, action_mode="torque"), self.num_envs)
        inner = self.inner
        if inner.l != inner.n - 1:
            raise ValueError(f"action_mode='gait' needs every joint actuated (actuated='all'); this body has "
                             f"{inner.l} of {inner.n - 1} joints actuated")
        self.K = int(cfg.gait_harmonics)
        self.n_joints_actuated = inner.l
        self.l = 2 * self.K * inner.l + 1
        self.amplitude = float(cfg.gait_amplitude)
        self.omega_range = float(cfg.gait_omega_range)
        self.omega_ref = float(inner.model.gait_omega)
        # the phasors of a = 0: none, or the paper's optimum's (first harmonic; its theta phasor on the joints)
        self.center = np.zeros((self.K, inner.l), dtype=complex)
        if cfg.gait_center == "paper":
            g = inner.model.gait
            if g is None:
                raise ValueError("gait_center='paper' needs the paper's gait solution (this env was built "
                                 "with explicit c_ref / gait_omega / torque_limit)")
            self.center[0] = np.asarray(g.theta_phasor) @ inner.B_a
        self.tracking = inner.model.bilinear if cfg.dynamics == "bilinear" else inner.model.chain
        n = inner.n
        self._rec = np.linalg.inv(np.vstack([inner.chain.B.T, np.full((1, n), 1.0 / n)]))
        self.ramp_pending = np.ones(self.num_envs, dtype=bool)

    def __getattr__(self, name):  # the state arrays and helpers of the inner core
        if name in ("inner", "__setstate__", "__getstate__"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    # ----------------------------------------------------------------- the interface used by the envs
    def reset_bodies(self, idx: np.ndarray, rngs, from_rest: bool = False) -> None:
        self.inner.reset_bodies(idx, rngs, from_rest=from_rest)
        self.ramp_pending[np.asarray(idx, dtype=int)] = True

    def observe(self, rngs=None, idx=None) -> np.ndarray:
        return self.inner.observe(rngs, idx)

    def heading(self) -> np.ndarray:
        return self.inner.heading()

    def vbar(self) -> np.ndarray:
        return self.inner.vbar()

    def reset_info_extra(self) -> dict:
        """The gait mode's own info keys at a reset (N,) each: no decision yet."""
        z = np.zeros(self.num_envs)
        return {"steps": z.copy(), "omega": np.full(self.num_envs, self.omega_ref), "clip_fraction": z.copy()}

    def gait_of(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(phi_hat (N, K, l), omega (N,)) commanded by actions (N, 2 K l + 1)."""
        return gait_from_action(action, self.K, self.n_joints_actuated, self.amplitude, self.omega_ref,
                                self.omega_range, self.center)

    def _reference(self, phi_hat, omega, tau, ramp_T):
        """phi*, phi*_dot, phi*_ddot (N, l) at per-body phase times tau (N,)."""
        k = np.arange(1, self.K + 1)
        e = phi_hat * np.exp(1j * (k[None, :] * (omega * tau)[:, None]))[:, :, None]  # (N, K, l)
        kw = (k[None, :] * omega[:, None])[:, :, None]
        g, dg, ddg = ramped(tau, ramp_T, np.real(e).sum(axis=1), np.real(1j * kw * e).sum(axis=1),
                            np.real(-(kw ** 2) * e).sum(axis=1))
        return self.inner.phi_eta_a + g, dg, ddg

    def _torque(self, phi_hat, omega, tau, ramp_T):
        inner = self.inner
        n, dt = inner.n, inner.dt
        y = inner.y
        theta, dtheta, v = y[:, :n], y[:, n:2 * n], y[:, 2 * n + 2:]
        heading = (theta - inner.eta).mean(axis=1)
        phi_r, dphi_r, _ = self._reference(phi_hat, omega, tau, ramp_T)
        # the feedforward at the middle of the period (the torque is held over it)
        phm, dphm, ddphm = self._reference(phi_hat, omega, tau + 0.5 * dt, ramp_T)
        rec = self._rec
        th_m = inner.eta + np.concatenate([phm - inner.phi_eta_a, heading[:, None]], axis=1) @ rec.T
        dth_m = np.concatenate([dphm, np.zeros((len(tau), 1))], axis=1) @ rec.T
        ddth_m = np.concatenate([ddphm, np.zeros((len(tau), 1))], axis=1) @ rec.T
        ref = _FixedReference(th_m, dth_m, ddth_m)
        u_ff = feedforward_torque(self.tracking, ref, tau, v)
        B_a = inner.B_a
        return u_ff + TRACKING_KP * (phi_r - theta @ B_a) + TRACKING_KD * (dphi_r - dtheta @ B_a)

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> dict:
        """One decision: each active body follows its commanded gait for one of its periods."""
        inner, N = self.inner, self.num_envs
        dt = inner.dt
        phi_hat, omega = self.gait_of(action)
        steps = np.maximum(1, np.rint(2 * np.pi / omega / dt)).astype(np.int64)
        live = np.ones(N, dtype=bool) if active is None else np.asarray(active, dtype=bool).copy()
        live &= ~inner.ended()  # divergence, self-contact, the amplitude rule
        ramp_T = np.where(self.ramp_pending & live, steps * dt, 0.0)
        self.ramp_pending &= ~live
        reward = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        sums = {k: np.zeros(N) for k in ("cost_rate", "v_x", "v_y", "power", "positive_power")}
        taken = np.zeros(N, dtype=np.int64)
        clipped = np.zeros(N)
        last_info = None
        for m in range(int(steps.max())):
            act_now = live & (m < steps) & ~terminated & ~truncated
            if not act_now.any():
                break
            tau = m * dt * np.ones(N)
            u = self._torque(phi_hat, omega, tau, ramp_T)
            a = u / inner.limits
            clipped += np.where(act_now, (np.abs(a) >= 1.0).mean(axis=1), 0.0)
            out = inner.step(np.clip(a, -1.0, 1.0), active=act_now)
            r, info = out["reward"], out["info"]
            reward += np.where(act_now, r, 0.0)
            for k in sums:
                sums[k] += np.where(act_now, info[k], 0.0)
            taken += act_now
            terminated |= act_now & out["terminated"]
            truncated |= act_now & out["truncated"]
            last_info = info
        cnt = np.maximum(taken, 1)
        info = {k: sums[k] / cnt for k in sums}
        if last_info is None:  # no body was live (all dead or inactive)
            n = inner.n
            last_info = {"distance": (inner.y[:, 2 * n:2 * n + 2] - inner.com0) @ inner.direction,
                         "heading": inner.heading(), "diverged": inner.diverged.copy(),
                         "self_contact": inner.contact.copy(), "time": inner.t.copy(), **inner.amplitude_info()}
        for k in ("distance", "heading", "diverged", "self_contact", "time", *inner.amplitude_info()):
            info[k] = last_info[k]
        info["steps"] = taken.astype(float)
        info["omega"] = omega
        info["clip_fraction"] = clipped / cnt
        return {"reward": reward, "terminated": terminated, "truncated": truncated & ~terminated,
                "vbar": inner.vbar(), "info": info}


class _FixedReference:
    """A reference whose ``at`` returns precomputed (theta, theta_dot, theta_ddot) (for feedforward_torque)."""

    def __init__(self, th, dth, ddth) -> None:
        self._v = (th, dth, ddth)

    def at(self, t):
        return self._v
