"""The validated configuration of the swimmer envs: every keyword argument, its type and its range.

:class:`SwimmerConfig` checks each kwarg once at ``make()`` (``ValueError``/``TypeError`` naming the
argument and its allowed range, :data:`KWARG_BOUNDS`); the per-mode timing defaults and the named
choices (action modes, dynamics, backends) live here too. Imports numpy and the physics only (no
gymnasium, no torch); nothing here imports the derived model or the batched core.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from swimenv.costs import COST_NAMES
from swimenv.model.body import parse_actuated
from swimenv.model.contact import TaskRules

__all__ = ["SwimmerConfig", "SwimmerArgumentTypeError", "KWARG_BOUNDS", "DEFAULT_CONTROL_DT", "MAX_RK4_STEP", "ACTION_MODES", "DYNAMICS",
           "BACKENDS", "numba_available", "PAPER_AMPLITUDE_BOUND"]

# Defaults per action mode, chosen from benchmarks/control_period_study.py (README): a torque held
# over 1 ms with the expert's feedback refreshed every period holds the optimal gait (2 ms wobbles or
# diverges, 5 ms diverges); the servo holds it at 5 ms. RK4 steps of 1 ms are indistinguishable from
# 0.125 ms for the expert (tracking error, speed and power to 4 digits), so the default substeps keep
# the RK4 step at <= MAX_RK4_STEP[action_mode]. The servo needs shorter steps: its PD closes a fast,
# overdamped loop (fastest closed-loop eigenvalue -1.53e3 1/s with the default gains, both
# dynamics), which a policy that jumps its set points excites; at 1 ms (lambda*h = -1.5) the power
# of such a policy was wrong by up to a sign (benchmarks/servo_integration_study.py), at 0.25 ms
# (lambda*h = -0.38) it agrees with 62.5 us to ~2%.
# the gait mode (swimenv/envs/gait_mode.py) tracks its commanded gait with torques held over 1 ms
# the oscillator mode (swimenv/envs/oscillator.py) decides every 20 ms and tracks with the servo at 0.25 ms
DEFAULT_CONTROL_DT = {"torque": 1e-3, "servo": 5e-3, "gait": 1e-3, "oscillator": 2e-2}  # s
MAX_RK4_STEP = {"torque": 1e-3, "servo": 2.5e-4, "gait": 1e-3, "oscillator": 2.5e-4}  # s

ACTION_MODES = ("torque", "servo", "gait", "oscillator")
SPEED_PENALTIES = ("quadratic", "exact")
# w_speed when not given: 50 for the quadratic penalty (v0). For the exact penalty (v1) 3 mu, mu = |v*| dC*/dv
# / c_ref the speed constraint's Lagrange multiplier of the cell's K = 1 optimum (posture, cost; the default
# body, target -0.1 m/s), rounded up to 0.1: in a v1 episode the speed term counts for (6 - 2) / 6 of the
# steps, so the return's weight, 2 mu, is twice the multiplier (docs/reward.md, tests/test_reward_v1.py).
# Any other set-up gets the largest, DEFAULT_W_SPEED["exact"].
EXACT_W_SPEED = {("u", "power"): 4.1, ("u", "bending_rate"): 7.1, ("u", "torque_rate"): 10.1,
                 ("straight", "power"): 6.7, ("straight", "bending_rate"): 7.7, ("straight", "torque_rate"): 38.2}
DEFAULT_W_SPEED = {"quadratic": 50.0, "exact": 38.2}


def default_w_speed(penalty: str, posture: str, cost: str, target_speed: float, n_links: int) -> float:
    """w_speed when it is not given (see :data:`EXACT_W_SPEED`)."""
    if penalty == "exact" and target_speed == -0.1 and n_links == 18:
        return EXACT_W_SPEED.get((posture, cost), DEFAULT_W_SPEED["exact"])
    return DEFAULT_W_SPEED[penalty]
DYNAMICS = ("nonlinear", "bilinear")
# the amplitude rule (issue 17 item 4): the paper's ||theta_hat||^2 <= 10 (rad^2), the allowed bounds, and the
# largest window in control periods (the ring of link angles holds N x window x n_links floats)
PAPER_AMPLITUDE_BOUND = 10.0
AMPLITUDE_BOUND_RANGE = (0.0, 1e3)
MAX_AMPLITUDE_SAMPLES = 100_000
BACKENDS = ("numba", "numpy")


def numba_available() -> bool:
    """Whether the compiled backend (``swimenv.model.compiled``, numba) imports."""
    try:
        import swimenv.model.compiled  # noqa: F401
    except ImportError:  # pragma: no cover - numba is a core dependency
        return False
    return True


# Allowed ranges of the numeric kwargs (closed, in SI units; stated in the SwimmerEnv docstring).
# They keep make() and step() bounded in time and memory and every reward and info finite:
# n_links and substeps bound the work per step, control_dt and episode_seconds the steps per
# episode (<= 1e9), reward_floor x steps stays below 1e15, torque_margin / torque_limit and
# the gains keep torques and powers finite.
KWARG_BOUNDS: dict[str, tuple[float, float]] = {
    "target_speed": (1e-3, 1.0),  # |v| in m/s
    "n_links": (2, 100),
    "control_dt": (1e-5, 0.1),
    "substeps": (1, 1000),
    "episode_seconds": (1e-5, 1e4),
    "torque_margin": (0.0, 1e3),
    "torque_limit": (0.0, 1.0),
    "w_cost": (0.0, 1e6),
    "w_speed": (0.0, 1e6),
    "reward_floor": (0.0, 1e6),
    "obs_noise": (0.0, 10.0),
    "reset_noise": (0.0, 1.0),
    "servo_kp": (0.0, 1.0),
    "servo_kd": (0.0, 1.0),
    "servo_margin": (0.0, 100.0),
    "joint_limit": (0.0, math.pi),
    "max_rate": (0.0, 1e4),
    "max_speed": (0.0, 100.0),
    "phase_clock": (1e-2, 1e4),
    "c_ref": (1e-30, 1e30),
    "gait_omega": (1e-2, 1e4),
    "speed_tau_periods": (1e-2, 1e3),
    "speed_warmup": (0.0, 1e4),  # s
    "osc_amplitude": (0.0, 2 * math.pi),  # rad
    "osc_amplitude_zero": (0.0, 2 * math.pi),  # rad
    "osc_omega_min": (1e-2, 1e4),  # rad/s
    "osc_omega_max": (1e-2, 1e4),
}


class SwimmerArgumentTypeError(TypeError, ValueError):
    """A swimmer env argument of the wrong type (``b'1'``, ``np.True_``, ``1j``, an array for a
    scalar, ...). A ``TypeError``, and a ``ValueError`` too, so code that catches the env's
    ``ValueError`` for bad arguments keeps catching it."""


def real_scalar(v) -> float | None:
    """``float(v)`` for a real number (int, float, numpy integer / floating, or a 0-d array of
    those); None for anything else: bool, ``np.bool_``, complex, str, bytes, arrays, objects."""
    if isinstance(v, np.ndarray):
        if v.ndim != 0 or v.dtype.kind not in "iuf":
            return None
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


def _short(v) -> str:
    """A value for an error message, cut to 80 characters (an array prints its type and shape)."""
    if isinstance(v, np.ndarray):
        return f"an array of shape {v.shape}"
    r = repr(v)
    r = r if len(r) <= 80 else r[:77] + "..."
    t = type(v).__name__
    return r if t in ("int", "float", "str", "NoneType") else f"{r} ({t})"


@dataclass(frozen=True)
class SwimmerConfig:
    """All keyword arguments of the swimmer envs, validated (see the env docstring for meanings)."""

    posture: str = "u"
    target_speed: float = -0.1
    cost: str = "power"
    dynamics: str = "nonlinear"
    n_links: int = 18
    actuated: Any = "all"
    action_mode: str = "torque"
    control_dt: float | None = None
    substeps: int | None = None
    episode_seconds: float = 2.0
    torque_margin: float = 3.0
    torque_limit: Any = None
    w_cost: float = 1.0
    w_speed: float | None = None
    reward_floor: float = 100.0
    obs_noise: float = 0.0
    phase_clock: Any = None
    reset_noise: float = 0.01
    servo_kp: float = 3e-5
    servo_kd: float = 9e-8
    servo_margin: float = 2.0
    joint_limit: float = 0.9 * math.pi
    max_rate: float = 500.0
    max_speed: float = 1.0
    c_ref: float | None = None
    gait_omega: float | None = None
    contact_clearance: float | None = None
    speed_tau: float | None = None
    gait_harmonics: int = 1
    gait_amplitude: float | None = None
    gait_omega_range: float = 4.0
    gait_center: str = "zero"
    speed_penalty: str = "quadratic"
    speed_tau_periods: float = 6.0
    speed_warmup: float = 0.0
    osc_amplitude: float | None = None
    osc_amplitude_zero: float = 0.1
    osc_omega_min: float = 5.0
    osc_omega_max: float = 100.0
    osc_tracking: str = "feedforward"
    amplitude_bound: Any = None
    amplitude_window: float = 1.0
    backend: str | None = None

    def __post_init__(self) -> None:
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        # Every kwarg is checked for its type and its range (KWARG_BOUNDS, stated in the env
        # docstring): the bounds keep make() and step() finite in time, memory and value.
        B = KWARG_BOUNDS

        def choice(name, options, lower=False):
            v = getattr(self, name)
            if not isinstance(v, str):
                raise SwimmerArgumentTypeError(f"{name} must be a string, one of {', '.join(map(repr, options))}, "
                                               f"got {_short(v)}")
            if (v.lower() if lower else v) not in options:
                raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {_short(v)}")
            return v.lower() if lower else v

        def num(name, value=None, *, optional=False, allow_zero=False):
            v = getattr(self, name) if value is None else value
            if v is None and optional:
                return None
            lo, hi = B[name]
            rng = f"[{lo:g}, {hi:g}]" if allow_zero or lo > 0 else f"({lo:g}, {hi:g}]"
            x = real_scalar(v)
            if x is None:
                raise SwimmerArgumentTypeError(f"{name} must be a real number in {rng}, got {_short(v)}")
            if not (math.isfinite(x) and lo <= x <= hi and (x > 0 or allow_zero or lo > 0)):
                raise ValueError(f"{name} must be a finite number in {rng}, got {_short(v)}")
            return x

        def integer(name, value):
            lo, hi = B[name]
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise SwimmerArgumentTypeError(f"{name} must be an integer in [{lo}, {hi}], got {_short(value)}")
            if not lo <= value <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {_short(value)}")
            return int(value)

        s("posture", choice("posture", ("u", "straight"), lower=True))
        choice("cost", tuple(COST_NAMES))
        choice("dynamics", DYNAMICS)
        choice("action_mode", ACTION_MODES)
        if self.backend is not None and not isinstance(self.backend, str):
            raise SwimmerArgumentTypeError(f"backend must be one of {BACKENDS} or None, got {_short(self.backend)}")
        lo_v, hi_v = B["target_speed"]
        v = self.target_speed
        ts = real_scalar(v)
        if ts is None:
            raise SwimmerArgumentTypeError(f"target_speed must be a real signed speed with {lo_v:g} <= |v| <= "
                                           f"{hi_v:g} m/s, got {_short(v)}")
        if not (math.isfinite(ts) and lo_v <= abs(ts) <= hi_v):
            raise ValueError(f"target_speed must be a signed speed with {lo_v:g} <= |v| <= {hi_v:g} m/s, got {_short(v)}")
        s("target_speed", ts)
        s("n_links", integer("n_links", self.n_links))
        a = self.actuated
        if not (a is None or isinstance(a, str) or (isinstance(a, (list, tuple, np.ndarray)) and np.ndim(a) == 1
                                                      and all(isinstance(i, (int, np.integer))
                                                              and not isinstance(i, (bool, np.bool_)) for i in a))):
            raise SwimmerArgumentTypeError(f"actuated must be 'all', 'odd', 'even', '1,5,9' (1-based) or a list of 0-based "
                             f"joint indices, got {_short(a)}")
        s("actuated", parse_actuated(a, self.n_links))
        dt = DEFAULT_CONTROL_DT[self.action_mode] if self.control_dt is None else num("control_dt")
        s("control_dt", dt)
        if self.substeps is None:
            # RK4 steps of at most MAX_RK4_STEP (the studies' choice) at any control period
            s("substeps", max(1, int(math.ceil(dt / MAX_RK4_STEP[self.action_mode] - 1e-9))))
        s("substeps", integer("substeps", self.substeps))
        for name in ("episode_seconds", "torque_margin", "reward_floor", "servo_kp", "servo_margin", "joint_limit",
                     "max_rate", "max_speed"):
            s(name, num(name))
        # the reward's speed term (issue 20): quadratic (v0) or exact penalty; w_speed None = its default
        s("speed_penalty", choice("speed_penalty", SPEED_PENALTIES))
        if self.w_speed is None:
            s("w_speed", default_w_speed(self.speed_penalty, self.posture, self.cost, self.target_speed, self.n_links))
        for name in ("w_cost", "w_speed", "obs_noise", "reset_noise", "servo_kd"):
            s(name, num(name, allow_zero=True))
        for name in ("speed_tau_periods", "speed_warmup"):
            s(name, num(name, allow_zero=name == "speed_warmup"))
        if self.episode_seconds < dt:
            raise ValueError(f"episode_seconds ({self.episode_seconds}) must be at least one control period ({dt})")
        if abs(self.target_speed) >= self.max_speed:
            raise ValueError(f"max_speed ({self.max_speed} m/s) must exceed |target_speed| ({abs(self.target_speed)})")
        if self.torque_limit is not None:
            lim = self.torque_limit
            lo, hi = B["torque_limit"]
            msg = (f"torque_limit must be a value in ({lo:g}, {hi:g}] N m or one per actuated joint "
                   f"({len(self.actuated)}), got {_short(lim)}")
            if isinstance(lim, np.ma.MaskedArray) or (real_scalar(lim) is None and not (
                    isinstance(lim, (list, tuple, np.ndarray)) and np.ndim(lim) == 1
                    and all(real_scalar(x) is not None for x in lim))):
                raise SwimmerArgumentTypeError(msg)
            lim = np.asarray(lim, dtype=float)
            if lim.ndim == 0:
                lim = np.full(len(self.actuated), float(lim))
            if lim.shape != (len(self.actuated),) or not np.all(np.isfinite(lim)) or np.any(lim <= lo) \
                    or np.any(lim > hi):
                raise ValueError(msg)
            s("torque_limit", tuple(float(x) for x in lim))
        pc = self.phase_clock
        if pc is None or pc is False:
            s("phase_clock", None)
        elif pc is True or (isinstance(pc, str) and pc == "gait"):
            s("phase_clock", "gait")
        else:
            s("phase_clock", num("phase_clock"))
        for name in ("c_ref", "gait_omega"):
            s(name, num(name, optional=True))
        for name in ("contact_clearance", "speed_tau"):  # their ranges are checked below
            v = getattr(self, name, None)
            if v is not None and real_scalar(v) is None:
                raise SwimmerArgumentTypeError(f"{name} must be a real number or None, got {_short(v)}")

        # the task's rules (shared with the gait optimisers, swimenv.model.contact.TaskRules)
        if self.contact_clearance is not None:
            cc = self.contact_clearance
            s("contact_clearance", TaskRules(contact_clearance=real_scalar(cc)).contact_clearance)
        if self.speed_tau is not None:
            tau = self.speed_tau
            tau = real_scalar(tau)
            if not (math.isfinite(tau) and 1e-4 <= tau <= 1e3):
                raise ValueError(f"speed_tau must be a time constant in [1e-4, 1e3] s or None, got {_short(tau)}")
            s("speed_tau", tau)
        # the paper's amplitude bound (TaskRules.amplitude_bound): None, "paper" (10 rad^2 on the bilinear
        # body, none on the nonlinear one; the -v1 ids' default) or a bound in (0, 1e3] rad^2
        ab = self.amplitude_bound
        lo_a, hi_a = AMPLITUDE_BOUND_RANGE
        ab_msg = (f"amplitude_bound must be None, 'paper' ({PAPER_AMPLITUDE_BOUND:g} rad^2 with dynamics='bilinear', "
                  f"None with 'nonlinear') or a bound in ({lo_a:g}, {hi_a:g}] rad^2, got {_short(ab)}")
        if isinstance(ab, str):
            if ab != "paper":
                raise ValueError(ab_msg)
            s("amplitude_bound", PAPER_AMPLITUDE_BOUND if self.dynamics == "bilinear" else None)
        elif ab is not None:
            ab_x = real_scalar(ab)
            if ab_x is None:
                raise SwimmerArgumentTypeError(ab_msg)
            if not (math.isfinite(ab_x) and lo_a < ab_x <= hi_a):
                raise ValueError(ab_msg)
            s("amplitude_bound", ab_x)
        aw = self.amplitude_window
        aw_x = real_scalar(aw)
        aw_msg = (f"amplitude_window must be a time in [control_dt, episode_seconds] s = [{dt:g}, "
                  f"{self.episode_seconds:g}] s, at most {MAX_AMPLITUDE_SAMPLES:g} control periods, got {_short(aw)}")
        if aw_x is None:
            raise SwimmerArgumentTypeError(aw_msg)
        if not (math.isfinite(aw_x) and 0 < aw_x <= KWARG_BOUNDS["episode_seconds"][1]):
            raise ValueError(aw_msg)
        if self.amplitude_bound is not None and not (
                dt * (1 - 1e-9) <= aw_x <= self.episode_seconds * (1 + 1e-12) and aw_x / dt <= MAX_AMPLITUDE_SAMPLES):
            raise ValueError(aw_msg + f" (the amplitude rule is on, amplitude_bound={self.amplitude_bound:g}: a shorter "
                             "amplitude_window, or amplitude_bound=None)")
        s("amplitude_window", aw_x)

        # the per-stroke gait interface (action_mode="gait", swimenv.envs.gait_mode)
        k = self.gait_harmonics
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise SwimmerArgumentTypeError(f"gait_harmonics must be an integer in 1..8, got {_short(k)}")
        if not 1 <= k <= 8:
            raise ValueError(f"gait_harmonics must be an integer in 1..8, got {k!r}")
        s("gait_harmonics", int(k))
        amp = self.joint_limit if self.gait_amplitude is None else self.gait_amplitude
        amp_x = real_scalar(amp)
        amp_msg = (f"gait_amplitude must be a real phasor bound in (0, 2 pi] rad or None (the joint limit), "
                   f"got {_short(self.gait_amplitude)}")
        if amp_x is None:
            raise SwimmerArgumentTypeError(amp_msg)
        if not (math.isfinite(amp_x) and 0 < amp_x <= 2 * math.pi):
            raise ValueError(amp_msg)
        s("gait_amplitude", amp_x)
        fr = self.gait_omega_range
        fr_x = real_scalar(fr)
        if fr_x is None:
            raise SwimmerArgumentTypeError(f"gait_omega_range must be a real factor in (1, 100], got {_short(fr)}")
        if not (math.isfinite(fr_x) and 1 < fr_x <= 100):
            raise ValueError(f"gait_omega_range must be a factor in (1, 100], got {fr!r}")
        s("gait_omega_range", fr_x)
        gc = self.gait_center
        if not isinstance(gc, str) or gc not in ("zero", "paper"):
            err = ValueError if isinstance(gc, str) else SwimmerArgumentTypeError
            raise err(f"gait_center must be the string 'zero' (a = 0 is no stroke) or 'paper' (a = 0 is the paper's "
                      f"optimal gait), got {_short(gc)}")

        # the policy-driven oscillator (action_mode="oscillator", swimenv.envs.oscillator)
        amp_default = self.osc_amplitude is None
        s("osc_amplitude", num("osc_amplitude", min(self.joint_limit, 2 * math.pi) if amp_default else None))
        for name in ("osc_amplitude_zero", "osc_omega_min", "osc_omega_max"):
            s(name, num(name))
        if self.action_mode == "oscillator" and not self.osc_amplitude_zero < self.osc_amplitude:
            raise ValueError(f"osc_amplitude_zero ({self.osc_amplitude_zero} rad) must be below osc_amplitude "
                             f"({self.osc_amplitude} rad{', the joint_limit' if amp_default else ''})")
        if not self.osc_omega_min < self.osc_omega_max:
            raise ValueError(f"osc_omega_min ({self.osc_omega_min}) must be below osc_omega_max ({self.osc_omega_max}) rad/s")
        s("osc_tracking", choice("osc_tracking", ("feedforward", "servo")))

        # the simulation backend (issue 9): the compiled control step whenever numba imports
        if self.backend is None:
            s("backend", "numba" if numba_available() else "numpy")
        elif self.backend not in BACKENDS:  # a string (checked above)
            raise ValueError(f"backend must be one of {BACKENDS} or None, got {self.backend!r}")
        elif self.backend == "numba" and not numba_available():  # pragma: no cover
            raise ValueError("backend='numba' needs numba (pip install numba); use backend='numpy'")

    @classmethod
    def from_kwargs(cls, **kwargs) -> SwimmerConfig:
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kwargs) - names)
        if bad:
            raise TypeError(f"unknown swimmer env argument(s) {bad}; valid: {sorted(names)}")
        return cls(**kwargs)

    @property
    def rk4_step(self) -> float:
        """The integrator step, s: ``control_dt / substeps``."""
        return self.control_dt / self.substeps

    @classmethod
    def rk4_step_of(cls, env_kwargs: dict) -> float:
        """The RK4 step an env made with ``env_kwargs`` integrates with (only the timing arguments
        ``action_mode``, ``control_dt``, ``substeps`` matter; the rest is ignored)."""
        return cls.from_kwargs(**{k: v for k, v in env_kwargs.items()
                                  if k in ("action_mode", "control_dt", "substeps")}).rk4_step

    @property
    def rules(self) -> TaskRules:
        """The task's shape rules of this env (joint limit, self-contact clearance, amplitude bound)."""
        return TaskRules(joint_limit=min(self.joint_limit, math.pi), contact_clearance=self.contact_clearance,
                         amplitude_bound=self.amplitude_bound)

    @property
    def amplitude_steps(self) -> int:
        """The amplitude rule's window in control periods, ``round(amplitude_window / control_dt)`` (>= 1)."""
        return max(1, int(round(self.amplitude_window / self.control_dt)))

    def model_key(self) -> tuple:
        """The fields that determine the derived model (posture, gait, limits)."""
        return (self.posture, self.target_speed, self.cost, self.dynamics, self.n_links, self.actuated,
                self.torque_margin, self.torque_limit, self.servo_kp, self.servo_kd, self.servo_margin,
                self.c_ref, self.gait_omega)

    def as_kwargs(self) -> dict:
        return asdict(self)
