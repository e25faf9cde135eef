"""The batched simulation core shared by :class:`~swimenv.envs.swimmer.SwimmerEnv` (N = 1) and
:class:`~swimenv.envs.vector.SwimmerVectorEnv` (N bodies).

Everything that decides a trajectory lives here, computed for all N bodies as one numpy
computation: integration (fixed-step RK4, ``substeps`` steps per control period), the servo
PD loop, the reward, divergence detection, observations. The Gymnasium classes only validate
actions, hold random generators and package results, so the single env and the vector env give
identical trajectories for the same seeds.

The validated kwargs live in :mod:`swimenv.envs.config` (:class:`SwimmerConfig`), the derived model
and its cache in :mod:`swimenv.envs.model_cache` (:func:`build_model`); their names are re-exported
here so the old import paths keep working. The layering is config <- model_cache <- core.

Imports gymnasium nothing, torch nothing: only numpy and the physics.
"""

from __future__ import annotations

import math

import numpy as np

from swimenv.costs import get_cost
from swimenv.envs.config import (  # noqa: F401  (re-exported: the old import paths keep working)
    ACTION_MODES,
    BACKENDS,
    DEFAULT_CONTROL_DT,
    DYNAMICS,
    KWARG_BOUNDS,
    MAX_RK4_STEP,
    SwimmerConfig,
    _short,
    numba_available,
)
from swimenv.envs.model_cache import _MODEL_CACHE, SwimmerModel, _gait_reference, build_model  # noqa: F401
from swimenv.model.contact import min_clearance

__all__ = ["SwimmerConfig", "SwimmerModel", "SwimmerCore", "CoreProperties", "build_model", "DEFAULT_CONTROL_DT",
           "MAX_RK4_STEP", "OBS_NAMES"]

# The dense batched solve is faster for small batches, the banded O(n) one from ~16 bodies on
# (benchmarks/bench_env.py); both agree to rounding (~1e-14).
FAST_SOLVE_MIN_BATCH = 16

# The reward's speed average is a critically damped second-order average of the per-period mean
# velocity (two exponential averages in cascade, each with time constant tau / 2, so its mean delay
# is tau) with tau = ``speed_tau``, by default this many nominal gait periods: 0.95 s for the
# Jellyfish power gait, 2.4 s for the Leech. A periodic gait of frequency w keeps a ripple of
# ~ (2 / (w tau))^2 of its speed swing: 1/89 at half the nominal frequency. A first-order average
# with the same tau keeps 1/19 and lets the half-frequency power gait pay a speed term of 0.86% of
# its cost term; this one 0.04% (tests/test_env_rules.py). The old boxcar over one *nominal* period
# swung by 24.5 mm/s under a 25 rad/s gait.
SPEED_TAU_PERIODS = 6.0


# ---------------------------------------------------------------------------- observation layout
def obs_names(n_links: int, clock: bool) -> list[str]:
    names = [f"dphi_{j + 1}" for j in range(n_links - 1)]
    names += [f"dtheta_{i + 1}" for i in range(n_links)]
    names += ["v_par", "v_lat", "vbar_par", "vbar_lat", "heading"]
    if clock:
        names += ["clock_sin", "clock_cos"]
    return names


OBS_NAMES = obs_names(18, False)


def speed_average_step(vbar: np.ndarray, inner: np.ndarray, v_step: np.ndarray, alpha: float):
    """One control period of the reward's speed average: two exponential stages in cascade,
    ``inner <- inner + alpha (v_step - inner)``, ``vbar <- vbar + alpha (inner - vbar)``.
    Returns the new ``(vbar, inner)``."""
    inner = inner + alpha * (v_step - inner)
    return vbar + alpha * (inner - vbar), inner


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------------------- the batched core
_STATE_FIELDS = ("y", "t", "steps", "vbar_last", "vbar_inner", "com0", "prev_u", "prev_u_valid", "diverged", "contact",
                 "amp_exceeded")
_AMPLITUDE_FIELDS = ("amp_ring", "amp_sum", "amp_sumsq", "amplitude")  # only with an amplitude bound
AMPLITUDE_INFO_KEYS = ("amplitude", "amplitude_exceeded")  # info keys of the amplitude rule (only when it is on)

class SwimmerCore:
    """N swimmers stepped as one batched computation.

    State layout per body (float64): ``y = [theta (n), theta_dot (n), com (2), v (2)]``, the same
    for both dynamics (the bilinear model is evaluated at vartheta = theta - eta).
    """

    def __init__(self, cfg: SwimmerConfig, num_envs: int) -> None:
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self._setup()

    # ----------------------------------------------------------------- (re)build derived state
    def _setup(self) -> None:
        cfg = self.cfg
        self.model = m = build_model(cfg)
        ch = m.chain
        self.chain = ch
        self.n = n = ch.n
        self.l = ch.B_act.shape[1]
        self.eta = m.posture.eta.copy()
        self.v_o = m.posture.velocity.copy()
        self.phi_eta = self.eta @ ch.B  # (n-1,)
        self.phi_eta_a = self.eta @ ch.B_act  # (l,)
        self.B_a = ch.B_act
        self.B_aT = np.ascontiguousarray(ch.B_act.T)
        self.cost = get_cost(cfg.cost)
        self.dt = cfg.control_dt
        self.h = cfg.rk4_step
        self.max_steps = max(1, int(round(cfg.episode_seconds / cfg.control_dt)))
        self.direction = np.array([math.copysign(1.0, cfg.target_speed), 0.0])
        self.target = abs(cfg.target_speed)
        # the speed average's two cascaded exponential stages, each exact for a velocity held at its
        # period mean: alpha = 1 - exp(-dt / (tau / 2))
        # (speed_tau_periods nominal periods, SPEED_TAU_PERIODS by default; the -v1 ids pass speed_tau = 1 s)
        self.speed_tau = cfg.speed_tau if cfg.speed_tau is not None else cfg.speed_tau_periods * m.gait_period
        self.speed_alpha = -math.expm1(-2.0 * cfg.control_dt / self.speed_tau)
        # self-contact: non-adjacent links closer than this end the episode (0 disables)
        self.clearance = cfg.rules.clearance_for(ch.body)
        self._min_clearance = lambda theta: min_clearance(ch, theta)  # (k, n) -> (k,); a backend may swap it
        self.clock_omega = None
        if cfg.phase_clock == "gait":
            self.clock_omega = m.gait_omega
        elif cfg.phase_clock is not None:
            self.clock_omega = float(cfg.phase_clock)
        self.obs_dim = (n - 1) + n + 5 + (2 if self.clock_omega is not None else 0)
        hi = np.concatenate([
            np.full(n - 1, 2 * np.pi), np.full(n, cfg.max_rate), np.full(4, cfg.max_speed), [np.pi],
            np.ones(2) if self.clock_omega is not None else np.zeros(0),
        ])
        self.obs_high = hi.astype(np.float32)
        self._obs_low = -self.obs_high
        # per-component noise scale: rad, omega_gait rad/s, |v_target| m/s, rad, 1
        sc = np.concatenate([
            np.ones(n - 1), np.full(n, m.gait_omega), np.full(4, self.target), [1.0],
            np.ones(2) if self.clock_omega is not None else np.zeros(0),
        ])
        self.obs_noise_scale = cfg.obs_noise * sc
        self.limits = m.torque_limits.astype(float)
        self.servo_range = m.servo_range.astype(float)
        if cfg.dynamics == "bilinear":
            bm = m.bilinear
            eta = self.eta

            def acc(theta, dtheta, v, u):
                return bm.accelerations(theta - eta, dtheta, v, u)
        else:
            acc = ch.accelerations
            if self.num_envs >= FAST_SOLVE_MIN_BATCH:
                try:  # O(n) banded solve (swimenv/model/fast.py): faster than the dense solve for big batches
                    from swimenv.model.fast import accelerations_fast

                    def acc(theta, dtheta, v, u):
                        return accelerations_fast(ch, theta, dtheta, v, u)
                except ImportError:  # pragma: no cover
                    pass
        self._acc = acc
        self._finish = self._observe_c = None  # the compiled bookkeeping (set by _compiled_step)
        self._kernel = self._compiled_step() if cfg.backend == "numba" else None
        N = self.num_envs
        self.y = np.zeros((N, 2 * n + 4))
        self.t = np.zeros(N)
        self.steps = np.zeros(N, dtype=np.int64)
        self.vbar_last = np.zeros((N, 2))
        self.vbar_inner = np.zeros((N, 2))  # the average's first stage
        self.com0 = np.zeros((N, 2))
        self.prev_u = np.zeros((N, self.l))
        self.prev_u_valid = np.zeros(N, dtype=bool)
        self.diverged = np.zeros(N, dtype=bool)
        self.contact = np.zeros(N, dtype=bool)
        # the amplitude rule (cfg.amplitude_bound, TaskRules.amplitude_bound; docs/reward.md): the boxcar
        # mean A_t = 2 (mean |vartheta|^2 - |mean vartheta|^2) over the last W = amplitude_steps control-step
        # samples of vartheta = theta - eta, from a ring of those samples and their running sums (summed
        # afresh at every turn of the ring, so the running sums never drift), allocated only with a bound:
        # N x W x n floats, 144 kB a body at the defaults (1 s of 1 ms periods, 18 links)
        self.amplitude_bound = cfg.amplitude_bound
        self.amp_exceeded = np.zeros(N, dtype=bool)
        if self.amplitude_bound is not None:
            self.amplitude_steps = W = cfg.amplitude_steps
            self.amp_ring = np.zeros((N, W, n))
            self.amp_sum = np.zeros((N, n))
            self.amp_sumsq = np.zeros(N)
            self.amplitude = np.full(N, np.nan)  # rad^2, NaN until the window is full
        else:
            self.amplitude_steps = 0

    def __getstate__(self):
        d = self.__dict__.copy()
        for k in ("model", "chain", "_acc", "cost", "_min_clearance", "_kernel", "_finish", "_observe_c"):
            d.pop(k, None)
        return d

    def __setstate__(self, d):
        state = {k: d[k] for k in _STATE_FIELDS + _AMPLITUDE_FIELDS if k in d}
        self.cfg = d["cfg"]
        self.num_envs = d["num_envs"]
        self._setup()
        self.__dict__.update(state)

    # ----------------------------------------------------------------- reset
    def reset_bodies(self, idx: np.ndarray, rngs, from_rest: bool = False) -> None:
        """Reset the bodies ``idx`` (int array) drawing noise from ``rngs`` (one Generator per index)."""
        n, cfg = self.n, self.cfg
        s = cfg.reset_noise
        for k, i in enumerate(idx):
            rng = rngs[k]
            theta = self.eta + s * rng.uniform(-1.0, 1.0, n)
            dtheta = np.zeros(n)
            if from_rest:
                v = np.zeros(2)
            else:
                v = self.v_o * (1.0 + s * rng.uniform(-1.0, 1.0))
            y = np.concatenate([theta, dtheta, np.zeros(2), v])
            self.y[i] = y
            self.t[i] = 0.0
            self.steps[i] = 0
            self.diverged[i] = False
            self.contact[i] = False
            self.com0[i] = 0.0
            self.vbar_last[i] = v  # a past that moved at the initial velocity
            self.vbar_inner[i] = v
            self.prev_u[i] = 0.0
            self.prev_u_valid[i] = False  # the first step has no torque rate
            self.amp_exceeded[i] = False
            if self.amplitude_bound is not None:  # an empty window
                self.amp_ring[i] = 0.0
                self.amp_sum[i] = 0.0
                self.amp_sumsq[i] = 0.0
                self.amplitude[i] = np.nan

    # ----------------------------------------------------------------- the amplitude rule
    def ended(self) -> np.ndarray:
        """(N,) bool: the bodies whose episode a rule has ended (divergence, self-contact, amplitude)."""
        return self.diverged | self.contact | self.amp_exceeded

    def amplitude_info(self) -> dict:
        """The amplitude rule's info arrays (N,) (``amplitude`` rad^2, NaN before the window is full;
        ``amplitude_exceeded``), or an empty dict when the env has no bound."""
        if self.amplitude_bound is None:
            return {}
        return dict(zip(AMPLITUDE_INFO_KEYS, (self.amplitude.copy(), self.amp_exceeded.copy())))

    def _amplitude_step(self, theta: np.ndarray, alive: np.ndarray, check: np.ndarray) -> np.ndarray:
        """Add the control step's end link angles ``theta`` (N, n) of the ``alive`` bodies (just stepped:
        ``steps`` counts this sample) to the amplitude window and update ``amplitude``; returns (N,) bool,
        the bodies among ``check`` whose full window (``steps >= amplitude_steps``) exceeds the bound
        (they are marked ``amp_exceeded``)."""
        W = self.amplitude_steps
        steps = self.steps
        bound = self.amplitude_bound
        if self.num_envs == 1:  # the single env: 1-d dot products (its step pays per numpy call)
            if not alive[0]:
                return np.zeros(1, dtype=bool)
            cnt = int(steps[0])
            p = (cnt - 1) % W
            x = theta[0] - self.eta
            slot = self.amp_ring[0, p]  # views
            s1 = self.amp_sum[0]
            s1 += x
            s1 -= slot
            self.amp_sumsq[0] += float(x @ x) - float(slot @ slot)
            slot[...] = x
            if p == W - 1:  # a whole turn of the ring: the sums afresh
                self._amplitude_resum(slice(None))
            if cnt < W:
                return np.zeros(1, dtype=bool)
            a = 2.0 * (float(self.amp_sumsq[0]) / W - float(s1 @ s1) / (W * W))
            self.amplitude[0] = a
            over = np.array([bool(check[0]) and a > bound])
            self.amp_exceeded |= over
            return over
        if alive.all() and steps.min() == steps.max():  # a vector env's bodies in step: one slot of the ring
            cnt = int(steps[0])
            p = (cnt - 1) % W
            x = theta - self.eta
            slot = self.amp_ring[:, p]  # a view
            self.amp_sum += x - slot
            self.amp_sumsq += (x * x).sum(axis=1) - (slot * slot).sum(axis=1)
            slot[...] = x
            if p == W - 1:
                self._amplitude_resum(slice(None))
            if cnt < W:
                return np.zeros(self.num_envs, dtype=bool)
            mean = self.amp_sum / W
            self.amplitude[:] = 2.0 * (self.amp_sumsq / W - (mean * mean).sum(axis=1))
            over = check & (self.amplitude > bound)
            self.amp_exceeded |= over
            return over
        rows = np.flatnonzero(alive)
        if rows.size:
            x = theta[rows] - self.eta
            cnt = self.steps[rows]
            pos = (cnt - 1) % W
            old = self.amp_ring[rows, pos]  # zeros while the window fills
            self.amp_ring[rows, pos] = x
            self.amp_sum[rows] += x - old
            self.amp_sumsq[rows] += np.einsum("ij,ij->i", x, x) - np.einsum("ij,ij->i", old, old)
            turned = rows[pos == W - 1]
            if turned.size:  # a whole turn of the ring: the sums afresh
                self._amplitude_resum(turned)
            mean = self.amp_sum[rows] / W
            a = 2.0 * (self.amp_sumsq[rows] / W - np.einsum("ij,ij->i", mean, mean))
            self.amplitude[rows] = np.where(cnt >= W, a, np.nan)
        with np.errstate(invalid="ignore"):
            over = check & (self.amplitude > bound)  # NaN (window not full) compares False
        self.amp_exceeded |= over
        return over

    def _amplitude_resum(self, rows) -> None:
        """The running sums of the bodies ``rows`` summed afresh from their ring (no drift)."""
        ring = self.amp_ring[rows]
        self.amp_sum[rows] = ring.sum(axis=1)
        self.amp_sumsq[rows] = np.einsum("iwj,iwj->i", ring, ring)

    # ----------------------------------------------------------------- dynamics
    def _deriv(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        n = self.n
        theta, dtheta, v = y[:, :n], y[:, n:2 * n], y[:, 2 * n + 2:]
        dd, dv = self._acc(theta, dtheta, v, u)
        return np.concatenate([dtheta, dd, v, dv], axis=1)

    def _servo(self, y: np.ndarray, setpoint: np.ndarray) -> np.ndarray:
        n = self.n
        phi = y[:, :n] @ self.B_a
        dphi = y[:, n:2 * n] @ self.B_a
        u = self.cfg.servo_kp * (setpoint - phi) - self.cfg.servo_kd * dphi
        return np.clip(u, -self.limits, self.limits)

    @staticmethod
    def _finite(y: np.ndarray) -> np.ndarray:
        if np.isfinite(y).all():
            return y
        return np.where(np.isfinite(y), y, 0.0)

    def _rk4(self, y, h, u, setpoint, quad=None):
        """One RK4 step of length ``h`` under a held torque ``u`` or the servo toward ``setpoint``.

        ``quad(y, u)`` -> tuple of (N,) or (N, k) arrays: integrands evaluated at the four RK4
        stages with the torque applied there and combined with RK4's weights, i.e. the step of the
        augmented ODE dQ/dt = quad(y, u(y)). Returns ``y_new`` (and the stage averages of ``quad``
        over the step, when given). A trapezoid over the substep ends misses the servo's fast
        transients (its closed-loop time constant, 0.65 ms, is below the 1 ms step).
        """
        servo = setpoint is not None
        f = self._deriv
        u1 = self._servo(y, setpoint) if servo else u
        k1 = f(y, u1)
        y2 = self._finite(y + 0.5 * h * k1)
        u2 = self._servo(y2, setpoint) if servo else u
        k2 = f(y2, u2)
        y3 = self._finite(y + 0.5 * h * k2)
        u3 = self._servo(y3, setpoint) if servo else u
        k3 = f(y3, u3)
        y4 = self._finite(y + h * k3)
        u4 = self._servo(y4, setpoint) if servo else u
        k4 = f(y4, u4)
        y_new = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if quad is None:
            return y_new
        stages = [(y, u1), (y2, u2), (y3, u3), (y4, u4)]
        vals = [quad(ys, us) for ys, us in stages]
        out = tuple(None if vals[0][j] is None else
                    (vals[0][j] + 2.0 * vals[1][j] + 2.0 * vals[2][j] + vals[3][j]) / 6.0
                    for j in range(len(vals[0])))
        return y_new, out

    def _bad(self, y: np.ndarray) -> np.ndarray:
        n, cfg = self.n, self.cfg
        fin = np.isfinite(y).all(axis=1)
        with np.errstate(invalid="ignore"):
            rate = np.abs(y[:, n:2 * n]).max(axis=1) > cfg.max_rate
            v = y[:, 2 * n + 2:]
            speed = (v * v).sum(axis=1) > cfg.max_speed ** 2
            phi = y[:, :n - 1] - y[:, 1:n]
            bend = np.abs(phi).max(axis=1) > cfg.joint_limit
        return ~fin | rate | speed | bend

    def _compiled_step(self):
        """The numba control step bound to this core's constants (swimenv.model.compiled)."""
        from swimenv.model import compiled as cm

        cfg, m, ch = self.cfg, self.model, self.chain
        vec = cm.pack_chain(ch, self.eta)
        if cfg.dynamics == "bilinear":
            mats, C1, C2, E0, C0 = cm.pack_bilinear(m.bilinear)
        else:  # unused by the nonlinear kernel; the same array types keep one compiled signature
            mats, C1, C2, E0, C0 = np.zeros((5, 1, 1)), np.zeros((2, 2, 1)), np.zeros((2, 2, 1, 1)), np.zeros((1, 2)), \
                np.zeros((2, 2))
        act = np.asarray(ch.body.actuated, dtype=np.int64)
        jl = np.array([self.limits, self.servo_range, self.phi_eta_a], dtype=float)
        sc = np.array([DYNAMICS.index(cfg.dynamics), 1 if cfg.action_mode == "servo" else 0,
                       cm.COST_CODES[cfg.cost], cfg.substeps, self.h, self.dt, cfg.servo_kp, cfg.servo_kd,
                       cfg.max_rate, cfg.max_speed, cfg.joint_limit, ch.mass], dtype=float)
        consts = (vec, mats, C1, C2, E0, C0, act, jl, sc)
        kernel = cm.control_step
        def asc(x):  # C-contiguous writeable float64: the one compiled signature (no recompilation)
            if x.dtype == np.float64 and x.flags.c_contiguous and x.flags.writeable:  # as it comes (cheap)
                return x
            return np.require(x, dtype=float, requirements=("C", "W"))

        def step(y0, action, alive, prev_u, prev_valid):
            return kernel(y0, asc(action), alive, prev_u, prev_valid, *consts)

        vec_clear = vec

        def clearance(theta):
            return cm.min_clearance(asc(theta), vec_clear)

        self._min_clearance = clearance
        # the bookkeeping after the substep loop and the observation, one compiled call each
        sgn = float(self.direction[0])
        fsc = np.array([self.dt, self.speed_alpha, sgn, self.clearance, self.target, cfg.w_cost, cfg.w_speed,
                        m.c_ref, cfg.reward_floor, self.max_steps, 1.0 if cfg.speed_penalty == "exact" else 0.0,
                        cfg.speed_warmup], dtype=float)
        finish_kernel, observe_kernel = cm.finish_step, cm.observe

        def finish(y0, y, alive, div_now, cost_rate):
            return finish_kernel(y0, y, alive, div_now, self.vbar_last, self.vbar_inner, self.com0, vec, fsc,
                                 asc(cost_rate), self.t, self.steps)

        phi_eta = np.ascontiguousarray(self.phi_eta, dtype=float)
        scale = np.ascontiguousarray(self.obs_noise_scale, dtype=float)
        hi = np.ascontiguousarray(self.obs_high)
        clock = 0.0 if self.clock_omega is None else float(self.clock_omega)
        no_noise = np.zeros((0, 0))

        def observe(y, vb, t, noise=None):
            return observe_kernel(y, vb, t, phi_eta, vec, no_noise if noise is None else noise, scale, hi, sgn, clock)

        self._finish = finish
        self._observe_c = observe
        return step

    def _substeps_numpy(self, y0, action, alive, prev_u, prev_valid):
        """The substep loop of :meth:`step` in numpy (the reference the compiled kernel is tested
        against). Returns ``(y, prev_u, prev_u_valid, diverged_now, (power, positive_power,
        cost_rate))``; bodies not ``alive`` keep y0, prev_u and prev_u_valid.

        The torque rate (cost ``torque_rate``) is taken on the RK4 grid with the torque held
        piecewise: ubar_s the RK4-stage-weighted mean torque of substep s, du_s = (ubar_s -
        ubar_{s-1}) / h with ubar_{-1} the previous period's last one (0 right after a reset), and
        the period's cost the mean over its substeps of |du_s|^2.
        """
        cfg, n, N = self.cfg, self.n, self.num_envs
        S, h, dt = cfg.substeps, self.h, self.dt
        if cfg.action_mode == "torque":
            u = action * self.limits
            setpoint = None
        else:
            u = None
            setpoint = self.phi_eta_a + action * self.servo_range
        cost_fn = self.cost.integrand
        ch = self.chain
        y = y0
        div_now = np.zeros(N, dtype=bool)
        need_du = cfg.cost == "torque_rate"
        zeros_u = np.zeros((N, self.l))

        def integrands(yy, uu):
            th, dth = yy[:, :n], yy[:, n:2 * n]
            c = cost_fn(ch, th - self.eta, dth, uu, zeros_u) if not need_du else None
            per_joint = (dth @ self.B_a) * uu
            return c, per_joint.sum(axis=1), np.maximum(per_joint, 0.0).sum(axis=1), uu

        # averages over the control period of the cost integrand, the joint power, the positive
        # joint power and the torque: each the RK4 step of the augmented ODE dQ/dt = g(y, u(y))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            acc_c = 0.0
            acc_p = acc_pp = 0.0
            u_last, valid = prev_u, prev_valid
            for _ in range(S):
                y_new, (c1, p1, pp1, u1) = self._rk4(y, h, u, setpoint, integrands)
                bad = self._bad(y_new) & ~div_now
                if bad.any():
                    div_now |= bad
                y = np.where(div_now[:, None], y, y_new)
                if need_du:  # the rate of the substep-mean torque on the RK4 grid
                    du = np.where(valid[:, None], (u1 - u_last) / h, 0.0)
                    c1 = cost_fn(ch, y[:, :n] - self.eta, y[:, n:2 * n], u1, du)
                    valid = np.ones(N, dtype=bool)
                acc_c = acc_c + c1
                acc_p = acc_p + p1
                acc_pp = acc_pp + pp1
                u_last = u1
            power = acc_p / S
            pos_power = acc_pp / S
            if cfg.action_mode == "torque":
                # exact mean power of a held torque: u . (phi(t+dt) - phi(t)) / dt
                power = ((y[:, :n] - y0[:, :n]) @ self.B_a * u).sum(axis=1) / dt
            cost_rate = power if cfg.cost == "power" else acc_c / S
        # commit only active bodies
        keep = ~alive
        if keep.any():
            y = np.where(keep[:, None], y0, y)
            div_now &= alive
        prev_u = np.where(alive[:, None], u_last, prev_u)
        return y, prev_u, prev_valid | alive, div_now, (power, pos_power, cost_rate)

    def _finish_numpy(self, y0, y, alive, div_now):
        """The bookkeeping of :meth:`step` after the substep loop, numpy (compiled twin:
        ``swimenv.model.compiled.finish_step``): the self-contact check, the period's mean velocity,
        the speed average, the distance and the heading. Updates ``contact``, ``vbar_last`` and
        ``vbar_inner``; returns ``(contact_now, v_step, vbar, distance, heading)``."""
        N, n, dt = self.num_envs, self.n, self.dt
        contact_now = np.zeros(N, dtype=bool)
        all_alive = bool(alive.all())
        if self.clearance > 0.0:
            check = alive & ~div_now
            if all_alive and check.all():  # every body (the single env's usual step): no gather
                contact_now = self._min_clearance(y[:, :n]) < self.clearance
            else:
                check = np.flatnonzero(check)
                if check.size:
                    contact_now[check] = self._min_clearance(y[check, :n]) < self.clearance
            self.contact = self.contact | contact_now
        com = y[:, 2 * n:2 * n + 2]
        v_step = (com - y0[:, 2 * n:2 * n + 2]) / dt  # exact mean velocity over the period
        # the reward's speed average (frequency-neutral, where the old one-nominal-period boxcar was
        # not): w <- w + alpha (v_step - w), vbar <- vbar + alpha (w - vbar)
        vbar, inner = speed_average_step(self.vbar_last, self.vbar_inner, v_step, self.speed_alpha)
        if not all_alive:  # the bodies not stepped keep their average
            inner = np.where(alive[:, None], inner, self.vbar_inner)
            vbar = np.where(alive[:, None], vbar, self.vbar_last)
        self.vbar_inner = inner
        self.vbar_last = vbar
        dist = (com - self.com0) @ self.direction
        return contact_now, v_step, vbar, dist, self.heading()

    def _reward_numpy(self, vbar, cost_rate, div_now, contact_now):
        """The reward of a control period and the episode's end, numpy (compiled twin:
        ``swimenv.model.compiled.finish_step``, which must change with it; tests/test_backend.py
        compares them). Returns ``(reward, terminated, truncated)``."""
        cfg = self.cfg
        v_target = self.direction * self.target
        err = (vbar - v_target) / self.target
        with np.errstate(over="ignore", invalid="ignore"):
            sq = (err * err).sum(axis=1)
            # the speed term: quadratic (v0), or the exact penalty |v̄ - v*| / |v*| (v1, docs/reward.md),
            # counted for the control periods that end after the warm-up ``speed_warmup``
            pen = np.sqrt(sq) if cfg.speed_penalty == "exact" else sq
            if cfg.speed_warmup > 0.0:
                pen = np.where(self.t > cfg.speed_warmup + 1e-9, pen, 0.0)
            r = -cfg.w_cost * cost_rate / self.model.c_ref - cfg.w_speed * pen
        r = np.where(np.isfinite(r), r, -cfg.reward_floor)
        r = np.maximum(r, -cfg.reward_floor)
        terminated = div_now | contact_now
        remaining = self.max_steps - self.steps + 1  # includes this step
        r = np.where(terminated, -cfg.reward_floor * remaining, r)
        truncated = (self.steps >= self.max_steps) & ~terminated
        return r, terminated, truncated

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> dict:
        """Advance all bodies by one control period under actions in [-1, 1] (N, l), float64,
        already validated and clipped. Bodies with ``active == False`` are not advanced (their
        results are garbage the caller discards).

        Returns a dict of (N,) arrays: reward, terminated, truncated, and the info quantities.
        """
        dt = self.dt
        y0 = self.y
        dead = self.diverged | self.contact
        if self.amplitude_bound is not None:
            dead = dead | self.amp_exceeded
        alive = ~dead if active is None else (active & ~dead)
        # the substep loop: RK4 with the servo at every stage, the stage-weighted integrals, the
        # divergence guard (compiled: swimenv.model.compiled.control_step; numpy: _substeps_numpy)
        step_fn = self._substeps_numpy if self._kernel is None else self._kernel
        y, self.prev_u, self.prev_u_valid, div_now, (power, pos_power, cost_rate) = step_fn(
            y0, action, alive, self.prev_u, self.prev_u_valid)
        self.y = y
        self.diverged = self.diverged | div_now
        self.steps = self.steps + alive
        self.t = self.steps * dt
        # self-contact (the task's rule, swimenv.model.contact): non-adjacent link segments closer than
        # the clearance at the end of the period end the episode like a divergence
        if self._finish is not None:  # compiled: contact, mean velocity, speed average, distance, heading, reward
            contact_now, v_step, vbar, inner, dist, heading, r, terminated, truncated = self._finish(
                y0, y, alive, div_now, cost_rate)
            if self.clearance > 0.0:
                self.contact = self.contact | contact_now
            self.vbar_inner = inner
            self.vbar_last = vbar
        else:
            contact_now, v_step, vbar, dist, heading = self._finish_numpy(y0, y, alive, div_now)
            r, terminated, truncated = self._reward_numpy(vbar, cost_rate, div_now, contact_now)
        if self.amplitude_bound is not None:
            # the amplitude rule, after both backends' bookkeeping: a window mean above the bound ends the
            # episode like a self-contact (the same penalty: -reward_floor x the steps left, this one included)
            amp_now = self._amplitude_step(y[:, :self.n], alive, alive & ~div_now)
            if amp_now.any():
                remaining = self.max_steps - self.steps + 1
                r = np.where(amp_now, -self.cfg.reward_floor * remaining, r)
                terminated = terminated | amp_now
                truncated = truncated & ~terminated
        if not math.isfinite(np.add.reduce(cost_rate)):  # a NaN or inf entry (cheaper than isfinite().all())
            cost_rate = np.where(np.isfinite(cost_rate), cost_rate, np.nan)
        info = {
            "cost_rate": cost_rate,
            "v_x": v_step[:, 0],
            "v_y": v_step[:, 1],
            "power": power,
            "positive_power": pos_power,
            "distance": dist,
            "heading": heading,
            "diverged": self.diverged.copy(),
            "self_contact": self.contact.copy(),
            "time": self.t.copy(),
        }
        if self.amplitude_bound is not None:
            info.update(self.amplitude_info())
        return {"reward": r, "terminated": terminated, "truncated": truncated, "vbar": vbar, "info": info}

    # ----------------------------------------------------------------- observation
    def heading(self) -> np.ndarray:
        """The heading error (N,): the mean link angle minus the nominal one, wrapped to [-pi, pi)."""
        # np.add.reduce(x) / n is what x.mean() computes, without mean()'s Python layer
        return _wrap(np.add.reduce(self.y[:, :self.n] - self.eta, axis=1) / self.n)

    def vbar(self) -> np.ndarray:
        """The reward's speed average (N, 2), global frame: a second-order exponential average of the
        period-mean velocity with mean delay ``speed_tau`` (default 6 nominal gait periods)."""
        return self.vbar_last

    def observe(self, rngs=None, idx: np.ndarray | None = None) -> np.ndarray:
        """Observations float32, clipped to the bounds, never NaN: (N, obs_dim), or the rows
        ``idx`` only. ``rngs`` (one Generator per row) draw the observation noise."""
        # written into one buffer with out= (a handful of numpy calls: the single env's step pays
        # for each call, not for the 40 numbers), or by one compiled call (backend "numba")
        n = self.n
        if idx is None:
            y, vb, t = self.y, self.vbar_last, self.t
        else:
            rows = np.asarray(idx)
            y, vb, t = self.y[rows], self.vbar_last[rows], self.t[rows]
        if self._observe_c is not None:
            noise = None
            if rngs is not None and self.cfg.obs_noise > 0:
                noise = np.stack([rng.standard_normal(self.obs_dim) for rng in rngs])
            return self._observe_c(y, vb, t, noise)
        th = y[:, :n]
        obs = np.empty((y.shape[0], self.obs_dim))
        dphi = obs[:, :n - 1]
        np.subtract(th[:, :-1], th[:, 1:], out=dphi)
        np.subtract(dphi, self.phi_eta, out=dphi)
        obs[:, n - 1:2 * n - 1] = y[:, n:2 * n]
        # along / across the target direction d = (s, 0), s = +-1: v . d = s v_x and v . d_perp = s v_y
        # (d_perp = (0, s)), exactly
        s = self.direction[0]
        np.multiply(y[:, 2 * n + 2:], s, out=obs[:, 2 * n - 1:2 * n + 1])
        np.multiply(vb, s, out=obs[:, 2 * n + 1:2 * n + 3])
        obs[:, 2 * n + 3] = _wrap(np.add.reduce(th - self.eta, axis=1) / n)  # the heading
        if self.clock_omega is not None:
            ph = self.clock_omega * t
            obs[:, 2 * n + 4] = np.sin(ph)
            obs[:, 2 * n + 5] = np.cos(ph)
        if rngs is not None and self.cfg.obs_noise > 0:
            noise = np.stack([rng.standard_normal(self.obs_dim) for rng in rngs])
            obs = obs + noise * self.obs_noise_scale
        if not np.isfinite(obs).all():
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        out = obs.astype(np.float32)
        np.maximum(out, self._obs_low, out=out)  # np.clip(out, -hi, hi)
        np.minimum(out, self.obs_high, out=out)
        return out


class CoreProperties:
    """Read-only views of a :class:`SwimmerCore` shared by the single and the vector env."""

    core: SwimmerCore

    @property
    def model(self) -> SwimmerModel:
        """The derived model (posture, chain, gait solution, c_ref, limits); see :class:`SwimmerModel`."""
        return self.core.model

    @property
    def torque_limits(self) -> np.ndarray:
        """Per actuated joint torque limits (N m) that scale a torque action of +-1."""
        return self.core.limits.copy()

    @property
    def servo_range(self) -> np.ndarray:
        """Per actuated joint set-point range (rad) that scales a servo action of +-1."""
        return self.core.servo_range.copy()

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self.core.dt
