"""The single swimmer environment, :class:`SwimmerEnv` (``swimenv/Jellyfish-v1``, ``swimenv/Leech-v1``; ``-v0``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from swimenv.envs.core import CoreProperties, SwimmerConfig
from swimenv.envs.gait_mode import make_core
from swimenv.envs.render import RENDER_MODES, SwimmerRenderer

__all__ = ["SwimmerEnv", "validate_actions"]


class ActionTypeError(TypeError, ValueError):
    """An action of the wrong type (complex, strings, a masked array, objects): a ``TypeError``, and a
    ``ValueError`` as every other bad action is, so callers that catch ``ValueError`` keep working."""


_REAL_KINDS = frozenset("iuf")


def validate_actions(action, shape: tuple[int, ...], what: str | None = None) -> np.ndarray:
    """Actions as float64 of exactly ``shape`` (never reshaped), clipped to [-1, 1].

    Only real numbers are actions: a float or integer array (or a list of Python numbers). Complex
    values (whose imaginary part would be dropped), strings (``"0.5"``), booleans, objects and
    masked arrays (whose mask would be dropped) are refused.

    :param what: how the expected shape comes about (the action mode and its sizes), for the message.
    :raises ActionTypeError: (a ``TypeError`` and a ``ValueError``) not an array of real numbers.
    :raises ValueError: another shape (a transposed batch too), or a NaN / infinite entry.
    """
    shape = tuple(shape)
    if type(action) is np.ndarray and action.dtype.kind == "f":  # the common case, checked cheaply
        a = action
    else:
        if isinstance(action, np.ma.MaskedArray):
            raise ActionTypeError(f"action must be a plain array of real numbers of shape {shape}, got a masked "
                                  "array (its mask would be ignored): pass np.ma.filled(action, fill) instead")
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):  # ragged nesting
            raise ActionTypeError(f"action must be an array of real numbers of shape {shape}, got "
                                  f"{type(action).__name__}") from None
        if a.dtype.kind not in _REAL_KINDS:
            kind = {"c": "complex numbers (the imaginary part would be dropped)", "U": "strings", "S": "bytes",
                    "b": "booleans", "O": "Python objects"}.get(a.dtype.kind, f"dtype {a.dtype}")
            raise ActionTypeError(f"action must be an array of real numbers (float or int) of shape {shape}, "
                                  f"got {kind}")
    if a.shape != shape:
        extra = f" for {what}" if what else ""
        raise ValueError(f"action must have shape {shape}{extra}, got {a.shape}")
    a = a.astype(np.float64)  # a copy: the caller's array is never touched
    m = np.maximum.reduce(np.abs(a), axis=None)  # NaN if any entry is NaN
    if not m < np.inf:
        raise ValueError("action contains NaN or infinite values")
    if m > 1.0:  # np.clip(a, -1, 1), only when needed
        np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)
    return a


def action_shape_note(config, core) -> str:
    """Where an env's action size comes from, for shape errors: the action mode and its sizes."""
    mode = config.action_mode
    if mode == "gait":
        K, nj = int(config.gait_harmonics), int(getattr(core, "n_joints_actuated", 0))
        return (f"action_mode='gait' (2 K l + 1 = {core.l} entries: gait_harmonics K = {K}, l = {nj} joints, "
                "one decision per stroke)")
    if mode in ("torque", "servo"):
        return f"action_mode={mode!r} (one entry per actuated joint: {core.l})"
    return f"action_mode={mode!r} ({core.l} entries)"


def validate_seed(seed, n: int | None = None) -> None:
    """``seed``: None or an int >= 0 (or, for a vector env of ``n`` bodies, a list of ``n`` of them).

    :raises TypeError: another type. :raises ValueError: a negative seed or a list of the wrong length.
    """
    def one(x):
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
            raise TypeError(f"seed must be None or an int >= 0{' (or a list of ints)' if n else ''}, "
                            f"got {type(x).__name__}")
        if x < 0:
            raise ValueError(f"seed must be >= 0, got {x}")

    if seed is None:
        return
    if n is not None and isinstance(seed, (list, tuple, np.ndarray)):
        if len(seed) != n:
            raise ValueError(f"seed must be an int or a list of {n} seeds, got {len(seed)}")
        for x in seed:
            one(x)
        return
    one(seed)


def validate_options(options, allowed: tuple[str, ...]) -> dict[str, Any]:
    """``options``: None or a dict with keys in ``allowed``; ``from_rest`` must be a bool.

    :raises TypeError: not a dict, or ``from_rest`` not a bool. :raises ValueError: an unknown key.
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be None or a dict, got {type(options).__name__}")
    bad = sorted(str(k) for k in options if k not in allowed)
    if bad:
        raise ValueError(f"unknown reset option(s) {bad}; allowed: {list(allowed)}")
    fr = options.get("from_rest", False)
    if not isinstance(fr, (bool, np.bool_)):
        raise TypeError(f"options['from_rest'] must be a bool, got {fr!r}")
    return dict(options)


def _scalar_info(info: dict, i: int) -> dict[str, Any]:
    """Entry ``i`` of each (N,) info array as a Python bool (bool arrays) or float (the rest)."""
    out = {}
    for k, v in info.items():
        x = v.item(i)
        out[k] = x if x.__class__ is bool else float(x)
    return out


class SwimmerEnv(CoreProperties, gym.Env[np.ndarray, np.ndarray]):
    r"""
    ## Description

    A planar chain of ``n_links`` rigid links (default 18: the medium-size leech of Blair & Iwasaki,
    "A further result on the optimal harmonic gait for locomotion of mechanical rectifier systems",
    appendix: 1.1 g, 107.3 mm) swimming in a resistive-force fluid, eq. (1) of the paper, with
    springs in the joints that hold a nominal posture at the nominal velocity (eq. 2). Torques at
    the actuated joints must produce a gait that swims at the target velocity ``target_speed``
    along the x axis while minimising a Table I cost (input power by default). The globally optimal
    harmonic gait for the bilinear approximation, eq. (3), is known (:mod:`swimenv.gait`), and
    scales the reward.

    * ``swimenv/Jellyfish-v0``: the paper's case study, the "U" posture (link angles from
      pi - 0.068 to 0.068 rad), two arms pushing a central body, target v_x = -0.1 m/s.
    * ``swimenv/Leech-v0``: the straight chain, undulatory swimming, target v_x = -0.1 m/s.
    * ``swimenv/Jellyfish-v1``, ``swimenv/Leech-v1``: the same bodies with the v1 reward and episode
      (see Version History).

    The body is open-loop unstable about the nominal posture (real eigenvalues up to ~+110 1/s
    for the U posture), so holding a gait needs fast feedback. ``benchmarks/control_period_study.py``
    drives the nonlinear env with the tracking expert through this interface: a torque held over
    0.5 or 1 ms holds the power gait (tracking error ~1e-4 rad, -69.6 mm/s, 0.66 mW), 2 ms diverged
    after 52 ms (the Leech wobbled at 2 ms and diverged at 5 ms), 5 ms after 20 ms; in servo mode 2,
    5 and 10 ms all held it. Defaults: torque 1 ms with 1 ms RK4 steps (as accurate as 0.125 ms
    for the expert: speed and power agree to 4 digits); servo 5 ms with 0.25 ms RK4 steps: the
    servo's PD runs inside the integrator and closes a fast loop (eigenvalue -1.5e3 1/s), which a
    policy that jumps its set points excites; 1 ms steps got such a policy's power wrong by up to
    its sign, 0.25 ms agree with 62.5 us to ~2% (``benchmarks/servo_integration_study.py``).
    Raising ``servo_kp`` or ``servo_kd`` needs more ``substeps``.

    ## Action Space

    ``Box(-1, 1, (l,), float32)`` with l the number of actuated joints (17 by default).

    * ``action_mode="torque"`` (default): joint torque u_j = a_j * torque_limit_j, held constant
      over the control period. The per-joint limits are ``torque_margin`` (3) times the peak
      |u_j| of the inverse-dynamics torque along the optimal gait theta*(t) at v = v_o (or of the
      solver's bilinear torque, whichever is larger; floored at 5% of the largest joint's), so a
      tracking expert never clips. Read them from ``env.unwrapped.torque_limits`` (N m).
    * ``action_mode="servo"``: joint-angle set points phi_sp,j = phi_eta,j + a_j * servo_range_j
      (relative to the nominal joint angles) for a PD servo that runs inside the integrator at
      every RK4 stage: u = clip(kp (phi_sp - phi) - kd phi_dot, -limit, limit), kp = ``servo_kp``
      = 3e-5 N m/rad, kd = ``servo_kd`` = 9e-8 N m s/rad. ``servo_range`` is ``servo_margin`` (2)
      times the peak set-point offset an expert needs to produce the optimal gait,
      |phi* - phi_eta + (u_ff + kd phi*_dot)/kp| (``env.unwrapped.servo_range``, rad).
      **The recommended interface for RL from scratch** (issue 20 item 3): servo set points every 12.5 ms
      (``control_dt=0.0125``, the longest period that still carries the optimum) on ``-v0`` with a 0.25 s
      speed average (``speed_tau=0.25``) and 6 s episodes (``episode_seconds=6``), PPO with set-point noise
      sd 0.05 of the range: ``baselines/ppo-servo-12ms.yml``, the study's ``servo-12ms`` agent, the
      screening's lever ``o-tau-sd3`` (``benchmarks/rl_screening.py``; baselines/README.md). It swims on
      target in 2 of 3 seeds on both bodies, at 2.5-4.6x the K = 1 optimum's power on the Jellyfish and
      1.2-1.5x on the Leech (3M steps); on ``-v1`` the same setting did not learn (one seed).

    * ``action_mode="gait"``: one decision per gait period (:mod:`swimenv.envs.gait_mode`).
      ``Box(-1, 1, (2 K l + 1,))``, K = ``gait_harmonics``: the next period's joint phasors
      phi_hat_k,j = A (a[k, j] + i a[K + k, j]) (A = ``gait_amplitude``, default the joint limit) and
      frequency omega = omega* ``gait_omega_range``^a[-1] (omega* the paper's optimum's, default range
      omega*/4 .. 4 omega*). For 2 pi / omega (whole 1 ms control periods) the joints follow
      phi_eta + sum_k Re[phi_hat_k e^{i k omega tau}], realised by a tracking layer that is part of
      the interface, like the servo's PD: the expert's law (inverse-dynamics feedforward of the env's
      model at the measured velocity and heading, plus joint PD, held over each 1 ms period and
      clipped at the torque limits); the first decision after a reset ramps up smoothly. The reward
      of a decision is the sum of its control periods' rewards (an episode's return is that of its
      trajectory); ``info`` holds their means plus ``steps``, ``omega`` and ``clip_fraction``. Needs
      every joint actuated. The paper's optimal gaits lie inside the action space; commanding the
      paper's gait on the bilinear body gives the solver's speed and cost to 0.4% (tests/test_gait_mode.py).
    * ``action_mode="oscillator"``: a policy-driven oscillator (the CPG-RL idea; :mod:`swimenv.envs.oscillator`),
      one decision every ``control_dt`` (default 20 ms, a whole number of 2 ms tracking periods).
      ``Box(-1, 1, (2 l + 1,))`` (35 by default); the env integrates one phase psi continuously
      (psi += omega h, no jump when omega changes) and commands phi*_j = phi_eta,j + s(t) A_j sin(psi + delta_j)
      (s: a smooth ramp over the first nominal period after a reset), tracked by the servo (PD inside the
      integrator, 0.25 ms RK4 steps) with the inverse-dynamics feedforward of the env's model as its set-point
      shift (``osc_tracking="feedforward"``, default; ``"servo"``: the plain servo on phi*):

      | Index        | Action (a in [-1, 1])                                      | a = -1              | a = 0         | a = 1     |
      |--------------|------------------------------------------------------------|---------------------|---------------|-----------|
      | 0 … l-1      | amplitude A_j = A_0 (A_max / A_0)^a (rad)                   | A_0^2/A_max (3.5 mrad) | A_0 = 0.1 rad | A_max = 0.9 pi |
      | l … 2l-1     | phase offset delta_j = -2 pi j / l + pi a (rad)             | -pi off the wave    | a travelling wave of one body length | +pi off |
      | 2l           | frequency omega = w_min (w_max / w_min)^((a + 1)/2) (rad/s) | w_min = 5           | 22.4          | w_max = 100 |

      (A_max = ``osc_amplitude``, A_0 = ``osc_amplitude_zero``, [w_min, w_max] = [``osc_omega_min``,
      ``osc_omega_max``].) a = 0 is that wave at 0.1 rad and 22.4 rad/s: held, the Leech swims -56 mm/s
      and the Jellyfish +1 mm/s, no self-contact; no stroke (the zero-stroke saddle, where the return's
      gradient in the policy mean vanishes) is outside the action space. The K = 1 gait
      phi_eta + Re[phi_hat e^{i omega t}] is A = |phi_hat|, delta = arg phi_hat + pi/2
      (``oscillator_action_of_gait``): the K = 1 optimum held constant swims within 0.2% of the
      optimiser's speed and cost on both bodies (tests/test_oscillator_mode.py). The reward of a
      decision is the mean of its 2 ms periods' rewards (~ -1 at the optimum); ``info`` adds
      ``omega`` and ``phase``. The feedforward needs every joint actuated.

    Out-of-range actions are clipped to [-1, 1]; a NaN or infinite action raises ``ValueError``.

    ## Observation Space

    ``Box(float32)`` of shape ``(2n + 4,)`` (40 for n = 18), or ``(2n + 6,)`` with ``phase_clock``,
    SI units, every entry clipped to its bound (so never outside the space, never NaN):

    | Index            | Observation                                                         | Min      | Max     |
    |------------------|---------------------------------------------------------------------|----------|---------|
    | 0 … n-2          | joint angles relative to nominal, phi_j - phi_eta,j (rad)            | -2 pi    | 2 pi    |
    | n-1 … 2n-2       | link angular velocities theta_dot_i (rad/s)                          | -max_rate| max_rate|
    | 2n-1, 2n         | centre-of-mass velocity along / across the target direction (m/s)   | -max_speed | max_speed |
    | 2n+1, 2n+2       | the same, averaged over ~``speed_tau`` (see Rewards): the reward's v̄  | -max_speed | max_speed |
    | 2n+3             | heading error: mean link angle minus nominal, wrapped (rad)         | -pi      | pi      |
    | 2n+4, 2n+5       | sin, cos of ``phase_clock`` x time (only with ``phase_clock``)      | -1       | 1       |

    In oscillator mode 2 l + 3 entries follow (after the clock, if any), noise-free:

    | Index (from k = end of the above) | Observation                                | Min    | Max     |
    |-----------------------------------|--------------------------------------------|--------|---------|
    | k, k+1                            | sin psi, cos psi of the oscillator's phase | -1     | 1       |
    | k+2 … k+l+1                       | amplitudes A_j now (rad)                   | -A_max | A_max   |
    | k+l+2 … k+2l+1                    | phase offsets delta_j now, wrapped (rad)   | -pi    | pi      |
    | k+2l+2                            | frequency omega now (rad/s)                | -w_max | w_max   |

    "Along the target direction" is positive when swimming the right way (for the default
    target -0.1 m/s it is -v_x); "across" is the component rotated +90 degrees from it.
    ``obs_noise`` adds Gaussian noise of standard deviation ``obs_noise`` times a per-entry scale
    (1 rad, the gait frequency in rad/s, |target_speed|, 1 rad, 1).

    ## Rewards

    Each step (one control period dt):

        r = -w_cost * c̄ / c_ref - w_speed * |v̄ - v_target|^2 / |v_target|^2      (speed_penalty="quadratic", v0)
        r = -w_cost * c̄ / c_ref - w_speed * |v̄ - v_target| / |v_target|        (speed_penalty="exact", v1)

    the speed term counted only for control periods that end after ``speed_warmup`` (0 in v0, 2 s in
    v1). The exact penalty makes the speed-constrained optimum the reward's maximiser when w_speed
    exceeds the constraint's Lagrange multiplier mu = |v*| dC*/dv / c_ref (of the K = 1 optimum: 1.35 to
    12.7 over the study's six nonlinear cells). Its default (``w_speed=None``) is 3 mu of the cell
    (``swimenv.envs.config.EXACT_W_SPEED``: 4.1 Jellyfish power ... 38.2 Leech torque rate; 38.2 for any
    other set-up): the speed term counts for 4 of a v1 episode's 6 s, so the return weighs it 2 mu
    (docs/reward.md). The quadratic penalty of weight 50 puts the maximiser ~mu/100 below the target
    (1.4% on Jellyfish power, 13% on Leech torque rate).

    * c̄: the Table I integrand of ``cost`` averaged over the control period (integrated with the
      trajectory by RK4, i.e. at its stages with its weights; exact for power under a held torque;
      for ``torque_rate`` see below);
    * c_ref: the optimal mean cost of the globally optimal gait for this body, cost and target
      speed (``swimenv.gait.solve_gait``, amplitude bound 10, computed once and cached);
    * v̄: the centre-of-mass velocity averaged by two exponential stages in cascade (a critically
      damped second-order average with mean delay ``speed_tau``, default 6 nominal gait periods,
      6 x 2 pi/omega* = 0.95 s for the Jellyfish power gait): w <- w + alpha (v_step - w),
      v̄ <- v̄ + alpha (w - v̄), alpha = 1 - exp(-2 dt/tau), v_step the exact mean velocity of the
      control period; both stages start at the initial velocity. The average is frequency-neutral: a
      periodic gait on target on average pays a speed term below 1% of its cost term at any
      frequency from 1/2 to 2x the nominal one (tests/test_env_rules.py), so the reward ranks gaits
      of any frequency by their cost, as the nonlinear optimiser does; v_target = (target_speed, 0).

    Torque rate (``cost="torque_rate"``), measured alike in both action modes: on the RK4 grid
    with the torque held piecewise over each RK4 step h. With ū_s the RK4-stage-weighted mean
    torque of substep s, du_s = (ū_s - ū_{s-1}) / h (ū_{-1} the last substep's of the previous
    period; 0 for the first substep after a reset), and c̄ is the mean of |du_s|^2 over the
    period's substeps. In torque mode (one 1 ms RK4 step per period) this is the change of the
    held torque over dt; in servo mode (twenty 0.25 ms steps) it sees the torque's motion inside
    the period.

    Defaults w_cost = 1, w_speed = 50 (quadratic; exact: 3 mu): on the bilinear body the cost grows about linearly with
    the speed at a fixed gait shape, so the reward's optimum lies at ~99% of the target speed with
    the minimum cost there, where r ≈ -1 per step. The reward is a Python float.

    Each step's reward is clipped below at -``reward_floor`` (r_max = 100). A divergence
    terminates the episode with reward -r_max x (number of steps left in the episode, this one
    included), which is at least as bad as any possible remainder of the episode: ending an
    episode early never pays (discounted or not).

    ``info`` (floats, SI): ``cost_rate`` (c̄), ``v_x``, ``v_y`` (mean over the control period),
    ``power`` (mean net joint power theta_dot^T B_a u, W), ``positive_power`` (joint work counted
    without regeneration, sum_j max(phi_dot_j u_j, 0), W), ``distance`` (displacement along the
    target direction since the reset, m), ``heading`` (rad), ``diverged`` (bool), ``self_contact``
    (bool), ``time`` (s); with an ``amplitude_bound``, ``amplitude`` (rad^2, NaN until the window is full)
    and ``amplitude_exceeded`` (bool).

    ## Starting State

    The nominal posture eta plus uniform noise in ±``reset_noise`` (0.01 rad) on every link
    angle, at rest in shape (theta_dot = 0), moving at the nominal velocity v_o times
    (1 ± ``reset_noise``). ``reset(options={"from_rest": True})`` starts with v = 0 instead.

    ## Episode End

    1. Termination (``info["diverged"] = True``): a non-finite state, a link angular velocity
       above ``max_rate`` (500 rad/s; the optimal gaits stay below ~50), a centre-of-mass speed
       above ``max_speed`` (1 m/s, ten times the target), or a joint bent past ``joint_limit``
       (0.9 pi rad, where neighbouring links would fold onto each other). The state is frozen at
       its last finite value, so the observation is finite.
    2. Termination (``info["self_contact"] = True``), with the same penalty: at the end of a control
       period two non-adjacent links (segments i, j with j >= i + 2, the links' centre lines) are
       closer than ``contact_clearance`` (default half a link length, 2.98 mm for the leech body):
       the body would pass through itself. The same rule, in both dynamics (the bilinear state is
       the same link angles), constrains the nonlinear gait optimiser
       (:class:`swimenv.model.contact.TaskRules` defines both rules once).
    3. Termination (``info["amplitude_exceeded"] = True``), with the same penalty, only with an
       ``amplitude_bound`` (the -v1 bilinear env's default, the paper's ||theta_hat||^2 <= 10 rad^2): the
       stroke's amplitude A_t = 2 (mean |vartheta|^2 - |mean vartheta|^2) (rad^2), the boxcar mean over the
       control-step samples of vartheta = theta - eta of the last ``amplitude_window`` seconds (1 s;
       ``round(amplitude_window / control_dt)`` samples; the whole body's rotation counts), exceeds the bound.
       It is checked once the window is full (t >= ``amplitude_window``); for a harmonic gait over whole
       periods it is ||theta_hat||^2 exactly, otherwise it ripples by up to ||theta_hat||^2 (|D(2 w)| +
       2 |D(w)|^2), D the window's Dirichlet kernel (2.7 % at 40 rad/s; the paper's power gait ripples
       -0.4 % ... +0.05 %, so a gait exactly on the bound is ended: keep a margin). ``info["amplitude"]`` is
       A_t (NaN before the window is full). The same bound constrains the gait optimisers (docs/reward.md).
    4. Truncation: ``episode_seconds`` (2 s, ~12 periods of the power gait) of simulated time.

    After an episode has ended (terminated or truncated), ``step()`` raises ``RuntimeError``
    until ``reset()`` is called, as it does before the first ``reset()`` (Gymnasium leaves
    stepping an ended episode undefined; here it is refused rather than continued with frozen
    time). The vector env resets ended sub-envs itself (``autoreset_mode``).

    ## Arguments

    ```python
    >>> import gymnasium as gym, swimenv
    >>> env = gym.make("swimenv/Jellyfish-v0", cost="bending_rate", dynamics="bilinear")
    >>> env = gym.make("swimenv:swimenv/Leech-v0")   # imports swimenv itself (module:id form)
    ```

    | Parameter         | Type          | Default       | Description |
    |-------------------|---------------|---------------|-------------|
    | `cost`            | str           | `"power"`     | Table I cost: perturbation, joint_deflection, bending_rate, torque, torque_rate, power |
    | `target_speed`    | float         | `-0.1`        | signed target v_x (m/s); also the nominal speed of the posture's springs |
    | `dynamics`        | str           | `"nonlinear"` | `"nonlinear"`: eq. (1); `"bilinear"`: eq. (3), the model the optimal gait is optimal for (actual v in L_vartheta v) |
    | `n_links`         | int           | `18`          | number of links (leech totals divided evenly) |
    | `actuated`        | str / list    | `"all"`       | actuated joints: "all", "odd", "even", "1,5,9" (1-based) or 0-based indices |
    | `action_mode`     | str           | `"torque"`    | `"torque"`, `"servo"` or `"gait"` (see Action Space) |
    | `control_dt`      | float         | 1e-3 / 5e-3   | control period (s), default 1 ms for torque, 5 ms for servo |
    | `substeps`        | int           | ceil(dt/h)    | RK4 steps per control period, h = 1 ms torque, 0.25 ms servo (1 and 20 at the default dt) |
    | `episode_seconds` | float         | `2.0`         | time limit (s) |
    | `torque_margin`   | float         | `3.0`         | torque limit / expert's peak torque |
    | `torque_limit`    | float / list  | `None`        | explicit per-joint limits (N m), overriding the margin |
    | `w_cost`, `w_speed` | float       | `1`, `None`   | reward weights; `w_speed` None = 50 (quadratic) or 3 mu (exact) |
    | `reward_floor`    | float         | `100`         | r_max: per-step reward floor and divergence penalty rate |
    | `obs_noise`       | float         | `0`           | relative observation noise |
    | `phase_clock`     | float / "gait"| `None`        | add sin/cos of a clock at this frequency (rad/s); "gait" = the optimal gait's |
    | `reset_noise`     | float         | `0.01`        | initial noise (rad, relative speed) |
    | `servo_kp`, `servo_kd`, `servo_margin` | float | 3e-5, 9e-8, 2 | servo gains and set-point range margin |
    | `joint_limit`, `max_rate`, `max_speed` | float | 0.9 pi, 500, 1 | divergence limits |
    | `contact_clearance` | float       | `None`        | self-contact rule (m): smallest distance of non-adjacent links; None = half a link length, 0 = off |
    | `amplitude_bound` | float / str   | `None` (v1: `"paper"`) | amplitude rule (rad^2): the windowed 2 mean \|vartheta - mean vartheta\|^2 may not exceed it (the paper's \|\|theta_hat\|\|^2 <= 10); `"paper"` = 10 with `dynamics="bilinear"`, None (no rule) with `"nonlinear"` |
    | `amplitude_window` | float        | `1.0`         | the amplitude rule's boxcar window (s), checked once it is full |
    | `speed_tau`       | float         | `None`        | time constant of the reward's speed average (s); None = `speed_tau_periods` nominal gait periods (v1: 1 s) |
    | `speed_tau_periods` | float       | `6`           | the average's mean delay in nominal gait periods when `speed_tau` is None, in [1e-2, 1e3] |
    | `speed_penalty`   | str           | `"quadratic"` | `"quadratic"` (v0) or `"exact"` (v1): see Rewards; `w_speed` None = 50 / 3 mu |
    | `speed_warmup`    | float         | `0`           | the speed term counts after this time (s), in [0, 1e4] (v1: 2) |
    | `osc_amplitude`, `osc_amplitude_zero` | float | `None`, `0.1` | oscillator mode: A_max (None = `joint_limit`) and the amplitude of a = 0 (rad), 0 < A_0 < A_max <= 2 pi |
    | `osc_omega_min`, `osc_omega_max` | float | `5`, `100` | oscillator mode: frequency range (rad/s), in [1e-2, 1e4], min < max |
    | `osc_tracking`    | str           | `"feedforward"` | oscillator mode: `"feedforward"` (servo + inverse-dynamics set-point shift) or `"servo"` (the plain servo) |
    | `gait_harmonics`  | int           | `1`           | gait mode: harmonics K per decision, 1..8 |
    | `gait_amplitude`  | float         | `None`        | gait mode: bound A on each phasor component (rad), in (0, 2 pi]; None = `joint_limit` |
    | `gait_omega_range` | float        | `4`           | gait mode: frequency range factor F, omega in [omega*/F, F omega*], F in (1, 100] |
    | `gait_center`     | str           | `"zero"`      | gait mode: what a = 0 commands: "zero" (no stroke) or "paper" (the paper's optimal gait: phasors relative to it) |
    | `c_ref`, `gait_omega` | float     | `None`        | override the solver's optimal mean cost / frequency (with `torque_limit`, the solver is not called) |
    | `backend`         | str           | `None`        | `"numba"`: the compiled control step (:mod:`swimenv.model.compiled`, default when numba imports); `"numpy"`: the reference code; they agree to ~1e-11 |
    | `render_mode`     | str           | `None`        | `"rgb_array"` (and `"human"` where a display exists) |

    Every argument is checked at ``make()``: a value outside its range raises ``ValueError`` naming
    the argument and its range (``swimenv.envs.config.KWARG_BOUNDS``); a value of the wrong type
    (``b"1"``, ``np.True_``, ``1j``, an array for a scalar or a string) raises
    ``swimenv.envs.config.SwimmerArgumentTypeError``, a ``TypeError`` that is also a ``ValueError``.
    The ranges keep a step bounded in time and memory and every reward and info finite:

    | Parameter | Allowed | Parameter | Allowed |
    |-----------|---------|-----------|---------|
    | `posture` | "u", "straight" | `n_links` | int in [2, 100] |
    | `target_speed` | 1e-3 <= abs(v) <= 1 m/s, below `max_speed` | `substeps` | int in [1, 1000] |
    | `control_dt` | [1e-5, 0.1] s | `episode_seconds` | [control_dt, 1e4] s |
    | `torque_margin` | (0, 1e3] | `torque_limit` | (0, 1] N m, scalar or one per actuated joint |
    | `w_cost`, `w_speed` | [0, 1e6] | `reward_floor` | (0, 1e6] |
    | `obs_noise` | [0, 10] | `reset_noise` | [0, 1] |
    | `servo_kp` | (0, 1] N m/rad | `servo_kd` | [0, 1] N m s/rad |
    | `servo_margin` | (0, 100] | `joint_limit` | (0, pi] rad |
    | `max_rate` | (0, 1e4] rad/s | `max_speed` | (0, 100] m/s |
    | `phase_clock` | None, "gait", [1e-2, 1e4] rad/s | `c_ref` | None or [1e-30, 1e30] |
    | `gait_omega` | None or [1e-2, 1e4] rad/s | `cost`, `dynamics`, `action_mode` | the names above |
    | `contact_clearance` | None or [0, 1] m | `speed_tau` | None or [1e-4, 1e3] s |
    | `gait_harmonics` | int in [1, 8] | `gait_amplitude` | None or (0, 2 pi] rad |
    | `gait_omega_range` | (1, 100] | `gait_center` | "zero", "paper" |
    | `amplitude_bound` | None, "paper", (0, 1e3] rad^2 | `amplitude_window` | (0, 1e4] s; with a bound [control_dt, episode_seconds], <= 1e5 control periods |
    | `num_envs` (vector env) | int in [1, 65536] | `backend` | None, "numba", "numpy" |

    The largest sizes stay within memory and minutes: ``make`` + ``reset`` with ``n_links = 100``
    take 3.4 s of CPU (the gait solve; 6.8 s wall on a loaded 2-core machine) and a step milliseconds;
    the first env of a fresh install compiles the numba kernels once for every size (~20 s of CPU, at
    its first step; later processes load them from ``__pycache__``). ``num_envs = 65536`` bodies of
    100 links hold 1.0 GB and step (torque) in ~12 s on one core (``benchmarks/bench_env.py``); the amplitude
    rule adds a ring of ``amplitude_window / control_dt`` x ``n_links`` floats a body (144 kB at the defaults: 9.4 GB
    for 65536 bodies) and ~24 us to the single env's step (50 -> 74 us). ``num_envs`` is bounded in the native vector
    env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, the default for these ids);
    Gymnasium's ``"sync"`` / ``"async"`` modes build one single env per sub-env themselves.

    ``reset(seed=...)`` takes None or an int >= 0 (the vector env also a list of them, one per
    body), ``reset(options=...)`` None or a dict with ``from_rest`` (a bool; the vector env also
    ``reset_mask``, a bool array); anything else raises ``TypeError`` / ``ValueError``. An action
    must have exactly the action space's shape (a vector env's (N, l), never reshaped) and hold
    real numbers (float or int): complex values, strings, booleans, objects and masked arrays
    raise ``swimenv.envs.swimmer.ActionTypeError`` (a ``TypeError`` and a ``ValueError``); a shape
    error names the action mode and the sizes the shape comes from.

    With rl-zoo: ``python -m rl_zoo3.train --algo ppo --env swimenv/Jellyfish-v0
    --gym-packages swimenv`` (the package registers its ids on import).

    ## Vectorized environment

    A native vector env steps all N bodies as one batched computation (one compiled kernel call
    per step with ``backend="numba"``, batched numpy with ``"numpy"``), with the same
    trajectories as N single envs seeded ``seed, seed + 1, ...``:

    ```python
    >>> envs = gym.make_vec("swimenv/Jellyfish-v0", num_envs=256, vectorization_mode="vector_entry_point")
    >>> envs = gym.make_vec("swimenv/Jellyfish-v0", num_envs=4, vectorization_mode="sync")
    ```

    For Stable-Baselines3, :class:`swimenv.rl.vec_adapter.SB3VecEnvAdapter` presents it as an SB3
    ``VecEnv``.

    ## Version History

    * v0: the quadratic speed penalty (w_speed 50) on a speed average of 6 nominal gait periods, counted
      from t = 0, 2 s episodes. (Within v0 the speed average became the second-order one and the
      self-contact rule was added.) The study's committed runs (``experiments/runs``) are v0, so v0 stays.
    * v1 (issue 20 item 2, issue 18 item 5): ``speed_penalty="exact"`` (w_speed 3 mu: the reward's
      maximiser is the constrained optimum), ``speed_tau=1`` s, ``speed_warmup=2`` s, ``episode_seconds=6``:
      a periodic gait's return is that of its steady strokes (the speed term of the Jellyfish power K = 1
      optimum over the episode is 1.2% of its cost term, 0.7% at steady state; with the exact penalty from
      t = 0 on the 6-period average it would be 9.9%). Along the
      optimal cost-speed curve at 0.9 ... 1.1 x the target the mean reward peaks on target in every
      cell (tests/test_reward_v1.py, docs/reward.md). The observation, actions and dynamics are v0's.
      The bilinear body carries the paper's amplitude bound by default (``amplitude_bound="paper"``: 10 rad^2
      with ``dynamics="bilinear"``, none with ``"nonlinear"``; issue 17 item 4): eq. (3)'s cost has no
      minimiser at the target without it, with it the bilinear env's least-cost gait exists (``expert-optimal``).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = SwimmerConfig.from_kwargs(**kwargs)
        self.core = make_core(self.config, 1)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (self.core.l,), dtype=np.float32)
        hi = self.core.obs_high
        self.observation_space = spaces.Box(-hi, hi, dtype=np.float32)
        self._renderer: SwimmerRenderer | None = None
        self._from_rest = False
        self._needs_reset = True
        self._action_shape = (self.core.l,)
        self._action_note = action_shape_note(self.config, self.core)

    # ----------------------------------------------------------------- properties for experts / evaluation
    @property
    def time(self) -> float:
        """Simulated time since the reset (s)."""
        return float(self.core.t[0])

    @property
    def state(self) -> np.ndarray:
        """A copy of the physical state [theta (n), theta_dot (n), com (2), v (2)] (float64)."""
        return self.core.y[0].copy()

    # ----------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        validate_seed(seed)
        options = validate_options(options, ("from_rest",))
        super().reset(seed=None if seed is None else int(seed))
        self._from_rest = bool(options.get("from_rest", False))
        self.core.reset_bodies(np.array([0]), [self.np_random], from_rest=self._from_rest)
        self._needs_reset = False
        obs = self.core.observe([self.np_random])[0]
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return obs, self._reset_info()

    def _reset_info(self) -> dict[str, Any]:
        c = self.core
        n = c.n
        v = c.y[0, 2 * n + 2:]
        info = {"cost_rate": 0.0, "v_x": float(v[0]), "v_y": float(v[1]), "power": 0.0, "positive_power": 0.0,
                "distance": 0.0, "heading": float(c.heading()[0]), "diverged": False, "self_contact": False,
                "time": 0.0}
        info.update(_scalar_info(c.amplitude_info(), 0))  # the amplitude rule's keys (when it is on)
        if hasattr(c, "reset_info_extra"):  # gait mode's keys
            info.update({k: float(x[0]) for k, x in c.reset_info_extra().items()})
        return info

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(): the episode has not started or has ended "
                               "(terminated or truncated)")
        a = validate_actions(action, self._action_shape, self._action_note)
        out = self.core.step(a[None])
        obs = self.core.observe([self.np_random])[0]
        info = _scalar_info(out["info"], 0)
        if self.render_mode == "human":
            self.render()
        term, trunc = bool(out["terminated"][0]), bool(out["truncated"][0])
        self._needs_reset = term or trunc  # stepping an ended episode raises (call reset())
        return obs, float(out["reward"][0]), term, trunc, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode. "
                            'Pass render_mode="rgb_array" to gym.make.')
            return None
        if self._renderer is None:
            self._renderer = SwimmerRenderer(self.core, human=self.render_mode == "human",
                                             fps=self.metadata["render_fps"])
        frame = self._renderer.draw(0)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None
        return d
