"""Evaluate a policy (the expert, the speed-matched expert, or a trained agent) on a swimmer env.

All episodes run at once in the native vector env (one body per episode, seeds ``seed + i``),
each until its first end (time limit or divergence). Every metric is computed per episode over
the window **after the start-up transient** (``transient`` seconds, default
:data:`TRANSIENT_SECONDS` = 0.5 s: about 3 periods of the optimal gaits (omega = 30-84 rad/s,
period 0.07-0.21 s), including the expert's one-period amplitude ramp, and more than 20 times
the body's velocity relaxation time m / (2 a_1) ~ 0.02 s), then reported as mean and sd over
episodes:

=====================  =======================================================================
key                    meaning (SI units)
=====================  =======================================================================
``mean_cost``          time mean of the Table I integrand ``info["cost_rate"]`` (W for power,
                       rad^2/s^2 for bending rate, N^2 m^2/s^2 for torque rate)
``v_x``                mean velocity along x (m/s, signed; the target is ``target_speed``)
``abs_v_y``            |mean lateral velocity| (m/s): net sideways drift, 0 for a straight swimmer
``heading_drift``      (heading at the end - heading at the start of the window) / window (rad/s)
``cost_of_transport``  mean_cost / |v_x| (J/m for power)
``success_rate``       fraction of episodes that did not diverge and have |v_x - v_t| <= 5% |v_t|
``gait_frequency``     dominant angular frequency of the joint angles (rad/s), from the summed
                       power spectrum of all joints (Hann window, zero-padded FFT, refined by a
                       local maximisation of the spectrum)
``joint_amplitudes``   per joint (list of n - 1): amplitude of the joint angle's harmonic at the
                       gait frequency (rad), i.e. |phi_hat_j| with phi = Re[phi_hat e^{jwt}]
``positive_power``     mean positive joint power, work counted without regeneration (W)
=====================  =======================================================================

Each has a ``*_sd`` twin (population sd over episodes; for ``joint_amplitudes`` a list). Extra
keys: ``joint_phases`` (rad, relative to the joint of largest amplitude, unwrapped along the
body), ``net_power`` (mean joint power of Table I, W), ``diverged_rate``, ``self_contact_rate``
(episodes ended by the env's self-contact rule), ``amplitude_exceeded_rate`` (by the amplitude rule of an
env with an ``amplitude_bound``), ``terminated_rate`` (by any of the three), ``episode_reward``,
``episodes``, ``transient``, ``window``, ``target_speed``, ``env_id``, ``env_kwargs``, ``policy``,
``control_dt`` and ``rk4_step`` (the integrator step the metrics were measured with, s).
Episodes that end (diverge or touch themselves) before the end of the transient contribute NaN
to the physical metrics (the means skip them) and count as failures.

**Gait mode** (``action_mode="gait"``, one step per stroke of its own length): a step's info holds
the means over its ``steps`` control periods, so every mean is weighted by ``steps``, the
transient is counted in time (the strokes that start after it), ``gait_frequency`` is the
time-weighted commanded frequency and ``joint_amplitudes`` / ``joint_phases`` are those of the
time-weighted commanded first-harmonic joint phasors (the tracking layer realises them to ~1e-3 rad,
tests/test_gait_mode.py): one sample per stroke has no spectrum to take.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swimenv.rl.records import ALGOS, _jsonable, latest_checkpoint, make_venv, wrap_mode, write_json_atomic
from swimenv.rl.registry import DEFAULT_ALGO, DEFAULT_MODE

__all__ = [
    "TRANSIENT_SECONDS",
    "ConstantGaitPolicy",
    "EpisodeMetrics",
    "PolicyLoadError",
    "Rollout",
    "episode_metrics",
    "evaluate_policy_spec",
    "gait_phasors",
    "gait_search_result",
    "gait_spectrum",
    "run_episodes",
    "summarize",
    "write_json_atomic",
]

TRANSIENT_SECONDS = 0.5
SUCCESS_TOLERANCE = 0.05


class PolicyLoadError(ValueError):
    """A policy file is missing, unreadable or not a model (one-line message)."""


# ---------------------------------------------------------------------------- metrics
def gait_spectrum(phi: np.ndarray, dt: float, omega_hint: float | None = None) -> tuple[float, np.ndarray]:
    """Dominant angular frequency of joint angles phi (T, J) and their complex harmonics there.

    :returns: (omega, phi_hat) with phi(t) ~ mean + Re[phi_hat e^{j omega t}] (t from the window start).
    """
    phi = np.asarray(phi, dtype=float)
    T = phi.shape[0]
    if T < 8 or not np.all(np.isfinite(phi)):
        return float("nan"), np.full(phi.shape[1], np.nan, dtype=complex)
    x = phi - phi.mean(axis=0)
    win = np.hanning(T)
    nfft = 1 << int(math.ceil(math.log2(8 * T)))
    spec = np.fft.rfft(x * win[:, None], n=nfft, axis=0)
    power = (np.abs(spec) ** 2).sum(axis=1)
    omegas = 2 * np.pi * np.fft.rfftfreq(nfft, d=dt)
    # ignore the DC lobe (below ~1.5 cycles per window)
    lo = 1.5 * 2 * np.pi / (T * dt)
    power[omegas < lo] = 0.0
    if not np.any(power > 0):
        return float("nan"), np.zeros(phi.shape[1], dtype=complex)
    k = int(np.argmax(power))
    t = np.arange(T) * dt

    def harmonics(w):
        e = np.exp(-1j * w * t) * win
        return 2.0 * (e @ x) / win.sum()

    def obj(w):
        return -float(np.sum(np.abs(harmonics(w)) ** 2))

    from scipy.optimize import minimize_scalar

    dw = omegas[1] - omegas[0]
    w0 = omegas[k]
    res = minimize_scalar(obj, bounds=(max(w0 - 2 * dw, lo), w0 + 2 * dw), method="bounded",
                          options={"xatol": 1e-4 * max(w0, 1.0)})
    w = float(res.x) if res.success else float(w0)
    return w, harmonics(w)


@dataclass(frozen=True)
class EpisodeMetrics:
    """Per-episode metrics after the start-up transient (see the module docstring)."""

    mean_cost: float
    v_x: float
    abs_v_y: float
    heading_drift: float
    cost_of_transport: float
    success: bool
    gait_frequency: float
    joint_amplitudes: np.ndarray
    joint_phases: np.ndarray
    positive_power: float
    net_power: float
    diverged: bool
    episode_reward: float
    length: float
    self_contact: bool = False
    amplitude_exceeded: bool = False


def episode_metrics(trace: dict, dt: float, target_speed: float, transient: float = TRANSIENT_SECONDS) -> EpisodeMetrics:
    """Metrics of one episode from its per-step trace.

    :param trace: arrays over the steps of the episode: ``cost_rate``, ``v_x``, ``v_y``, ``heading``,
        ``power``, ``positive_power``, ``reward`` (T,), ``phi`` (T, J) joint angles, ``diverged`` (bool).
    """
    if trace.get("steps") is not None:
        return _stroke_metrics(trace, dt, target_speed, transient)
    T = len(trace["v_x"])
    k0 = int(round(transient / dt))
    diverged = bool(trace.get("diverged", False))
    contact = bool(trace.get("self_contact", False))
    amp_x = bool(trace.get("amplitude_exceeded", False))
    J = np.asarray(trace["phi"]).shape[1]
    reward = float(np.sum(trace["reward"]))
    if T - k0 < 2:
        nan = float("nan")
        return EpisodeMetrics(nan, nan, nan, nan, nan, False, nan, np.full(J, np.nan), np.full(J, np.nan),
                              nan, nan, diverged, reward, T * dt, contact, amp_x)
    sl = slice(k0, T)
    mc = float(np.mean(trace["cost_rate"][sl]))
    vx = float(np.mean(trace["v_x"][sl]))
    vy = float(np.mean(trace["v_y"][sl]))
    hd = np.unwrap(np.asarray(trace["heading"][sl], dtype=float))
    drift = float((hd[-1] - hd[0]) / ((T - k0 - 1) * dt))
    cot = mc / abs(vx) if vx != 0 else float("inf")
    ok = not (diverged or contact or amp_x) and abs(vx - target_speed) <= SUCCESS_TOLERANCE * abs(target_speed)
    w, ph = gait_spectrum(np.asarray(trace["phi"])[sl], dt)
    amp = np.abs(ph)
    phase = _relative_phases(ph) if np.all(np.isfinite(ph)) else np.full(J, np.nan)
    return EpisodeMetrics(mc, vx, abs(vy), drift, cot, bool(ok), w, amp, phase,
                          float(np.mean(trace["positive_power"][sl])), float(np.mean(trace["power"][sl])),
                          diverged, reward, T * dt, contact, amp_x)


def _relative_phases(ph: np.ndarray) -> np.ndarray:
    """Phases of harmonics ``ph`` (J,) relative to the largest, unwrapped along the body."""
    amp = np.abs(ph)
    if not (np.all(np.isfinite(ph)) and amp.max() > 0):
        return np.full(ph.shape, np.nan)
    ref = int(np.argmax(amp))
    phase = np.unwrap(np.angle(ph * np.exp(-1j * np.angle(ph[ref]))))
    return phase - phase[ref]


def _stroke_metrics(trace: dict, dt: float, target_speed: float, transient: float) -> EpisodeMetrics:
    """:func:`episode_metrics` of a gait-mode episode: one trace entry per stroke of ``steps``
    control periods (``dt`` each), means weighted by ``steps``; the window holds the strokes that
    start at or after ``transient``. ``trace["phasor"]`` (T, J) complex: commanded joint phasors."""
    w = np.asarray(trace["steps"], dtype=float)
    T = len(w)
    diverged = bool(trace.get("diverged", False))
    contact = bool(trace.get("self_contact", False))
    amp_x = bool(trace.get("amplitude_exceeded", False))
    J = np.asarray(trace["phi"]).shape[1]
    reward = float(np.sum(trace["reward"]))
    t_end = np.cumsum(w) * dt
    length = float(t_end[-1]) if T else 0.0
    sel = (t_end - w * dt >= transient - 1e-9 * dt) & (w > 0)
    nan = float("nan")
    if sel.sum() < 2:
        return EpisodeMetrics(nan, nan, nan, nan, nan, False, nan, np.full(J, np.nan), np.full(J, np.nan),
                              nan, nan, diverged, reward, length, contact, amp_x)
    ww = w[sel] / w[sel].sum()

    def mean(key):
        return float(np.asarray(trace[key], dtype=float)[sel] @ ww)

    mc, vx, vy = mean("cost_rate"), mean("v_x"), mean("v_y")
    hd = np.unwrap(np.asarray(trace["heading"], dtype=float))
    i0 = int(np.argmax(sel))
    h0 = hd[i0 - 1] if i0 > 0 else hd[0]  # heading at the window's start (end of the stroke before)
    span = float(w[sel].sum() * dt)
    drift = float((hd[sel][-1] - h0) / span)
    cot = mc / abs(vx) if vx != 0 else float("inf")
    ok = not (diverged or contact or amp_x) and abs(vx - target_speed) <= SUCCESS_TOLERANCE * abs(target_speed)
    omega = mean("omega") if "omega" in trace else nan
    if trace.get("phasor") is not None:
        ph = np.asarray(trace["phasor"])[sel].T @ ww
        amp, phase = np.abs(ph), _relative_phases(ph)
    else:
        amp, phase = np.full(J, np.nan), np.full(J, np.nan)
    return EpisodeMetrics(mc, vx, abs(vy), drift, cot, bool(ok), omega, amp, phase, mean("positive_power"),
                          mean("power"), diverged, reward, length, contact, amp_x)


def gait_phasors(core, actions) -> np.ndarray:
    """The commanded first-harmonic joint phasors (T, J) of gait-mode actions (T, A), or None when
    ``core`` is not a gait-mode core."""
    if not hasattr(core, "gait_of") or actions is None or len(actions) == 0:
        return None
    a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
    return core.gait_of(a)[0][:, 0, :]


def _msd(vals) -> tuple[Any, Any]:
    a = np.asarray(vals, dtype=float)
    if a.ndim == 1:
        f = a[np.isfinite(a)]
        if f.size == 0:
            return None, None
        return float(f.mean()), float(f.std())
    good = np.all(np.isfinite(a), axis=1)
    if not good.any():
        return None, None
    return a[good].mean(axis=0).tolist(), a[good].std(axis=0).tolist()


def summarize(episodes: list[EpisodeMetrics]) -> dict:
    """Mean and sd over episodes, with the JSON keys of the module docstring (None where undefined)."""
    out: dict[str, Any] = {}
    for key in ("mean_cost", "v_x", "abs_v_y", "heading_drift", "cost_of_transport", "gait_frequency",
                "positive_power", "net_power", "episode_reward"):
        vals = [getattr(e, key) for e in episodes]
        vals = [v if np.isfinite(v) else np.nan for v in vals]
        out[key], out[f"{key}_sd"] = _msd(vals)
    s = np.array([float(e.success) for e in episodes])
    out["success_rate"], out["success_rate_sd"] = float(s.mean()), float(s.std())
    out["joint_amplitudes"], out["joint_amplitudes_sd"] = _msd([e.joint_amplitudes for e in episodes])
    out["joint_phases"], out["joint_phases_sd"] = _msd([e.joint_phases for e in episodes])
    d = np.array([float(e.diverged) for e in episodes])
    out["diverged_rate"] = float(d.mean())
    # episodes ended by self-contact (the env's second termination rule), and by either
    c = np.array([float(e.self_contact) for e in episodes])
    out["self_contact_rate"] = float(c.mean())
    # episodes ended by the amplitude rule (only envs with an amplitude_bound)
    out["amplitude_exceeded_rate"] = float(np.mean([float(e.amplitude_exceeded) for e in episodes]))
    out["terminated_rate"] = float(np.mean([float(e.diverged or e.self_contact or e.amplitude_exceeded)
                                            for e in episodes]))
    out["episodes"] = len(episodes)
    return out


# ---------------------------------------------------------------------------- rollouts
@dataclass
class Rollout:
    """Per-episode traces of a batch of episodes (arrays over steps, one dict per episode)."""

    traces: list[dict]
    dt: float
    target_speed: float
    env_kwargs: dict = field(default_factory=dict)


class _Recorder:
    """Collects per-env step data until each env's first episode end."""

    KEYS = ("cost_rate", "v_x", "v_y", "heading", "power", "positive_power")

    def __init__(self, n: int, n_joints: int) -> None:
        self.n = n
        self.J = n_joints
        self.buf = [{k: [] for k in self.KEYS + ("reward", "phi", "steps", "omega", "action")} for _ in range(n)]
        self.done = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        self.contact = np.zeros(n, dtype=bool)
        self.amplitude = np.zeros(n, dtype=bool)

    def add(self, raw_obs_before: np.ndarray, rewards, dones, infos, actions=None) -> None:
        for i in range(self.n):
            if self.done[i]:
                continue
            b = self.buf[i]
            info = infos[i]
            for k in self.KEYS:
                b[k].append(float(info.get(k, np.nan)))
            if "steps" in info:  # gait mode: one stroke per step
                b["steps"].append(float(info["steps"]))
                b["omega"].append(float(info.get("omega", np.nan)))
                if actions is not None:
                    b["action"].append(np.asarray(actions[i], dtype=float))
            b["reward"].append(float(rewards[i]))
            # joint angles at the end of the step: the next observation, or the terminal one
            if dones[i] and info.get("terminal_observation") is not None:
                nxt = np.asarray(info["terminal_observation"])
            else:
                nxt = raw_obs_before[i]
            b["phi"].append(np.asarray(nxt[: self.J], dtype=float))
            if dones[i]:
                self.done[i] = True
                self.diverged[i] = bool(info.get("diverged", False))
                self.contact[i] = bool(info.get("self_contact", False))
                self.amplitude[i] = bool(info.get("amplitude_exceeded", False))

    def traces(self) -> list[dict]:
        out = []
        for i, b in enumerate(self.buf):
            tr = {k: np.asarray(v, dtype=float) for k, v in b.items() if k not in ("phi", "steps", "omega", "action")}
            tr["phi"] = np.asarray(b["phi"], dtype=float).reshape(-1, self.J)
            if b["steps"]:
                tr["steps"], tr["omega"] = np.asarray(b["steps"]), np.asarray(b["omega"])
                tr["action"] = np.asarray(b["action"]) if b["action"] else None
            tr["diverged"] = bool(self.diverged[i])
            tr["self_contact"] = bool(self.contact[i])
            tr["amplitude_exceeded"] = bool(self.amplitude[i])
            out.append(tr)
        return out


def run_episodes(policy, venv, *, raw_obs_fn=None, deterministic: bool = True, max_steps: int | None = None) -> list[dict]:
    """Run one episode per env of an SB3 VecEnv with ``policy.predict`` and return the traces.

    :param raw_obs_fn: returns the un-normalised observation after a step (VecNormalize's
        ``get_original_obs``); default: the observation itself.
    """
    n = venv.num_envs
    n_joints = _n_joints(venv)
    rec = _Recorder(n, n_joints)
    obs = venv.reset()
    state = None
    starts = np.ones(n, dtype=bool)
    steps = 0
    while not rec.done.all():
        action, state = policy.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        obs, rewards, dones, infos = venv.step(action)
        raw = raw_obs_fn() if raw_obs_fn is not None else obs
        rec.add(np.asarray(raw), rewards, dones, infos, actions=action)
        starts = np.asarray(dones, dtype=bool)
        steps += 1
        if max_steps is not None and steps >= max_steps:
            break
    return rec.traces()


def _n_joints(venv) -> int:
    core = _core(venv)
    if core is not None:
        return int(core.n - 1)
    return int(venv.observation_space.shape[0])


def _core(env):
    try:
        from swimenv.expert import _core_of

        return _core_of(env)
    except Exception:  # noqa: BLE001 - any env without a swimmer core
        return None


# ---------------------------------------------------------------------------- policy specs
class ConstantGaitPolicy:
    """An open-loop gait-interface policy: the same gait action every stroke (e.g. the result of
    :func:`swimenv.rl.blackbox.cmaes_gait_search`), with SB3's ``predict`` signature."""

    def __init__(self, action) -> None:
        self.action = np.clip(np.asarray(action, dtype=np.float32).ravel(), -1.0, 1.0)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        return np.tile(self.action, (len(obs), 1)), state


def gait_search_result(path: Path) -> dict | None:
    """The record of a black-box gait search (``result.json`` with ``best_action``) in folder
    ``path``, or None when ``path`` holds none (a training run, a model file)."""
    f = Path(path) / "result.json"
    if not (Path(path).is_dir() and f.is_file() and not (Path(path) / "run.json").exists()):
        return None
    try:
        rec = json.loads(f.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PolicyLoadError(f"cannot read {f}: {exc}") from None
    if not isinstance(rec, dict) or "best_action" not in rec:
        return None
    return rec


def find_run_dir(path: Path) -> Path | None:
    """The training run directory (holding run.json) of a model path, if any."""
    for cand in [path] + list(path.parents)[:3]:
        if (cand / "run.json").is_file():
            return cand
    return None


def resolve_model_path(spec: str) -> tuple[Path, Path | None, Path | None]:
    """(model.zip, vecnormalize.pkl or None, run dir or None) for a PATH policy spec.

    ``spec`` is a model ``.zip`` or a training output directory (its final ``model.zip``, else the
    best model, else the last checkpoint).
    """
    p = Path(spec)
    if not p.exists():
        raise FileNotFoundError(f"policy file not found: {spec}")
    if p.is_dir():
        cands = [p / "model.zip", p / "best" / "model.zip"]
        ck = latest_checkpoint(p)
        if ck is not None:
            cands.append(Path(ck["model"]))
        model = next((c for c in cands if c.is_file()), None)
        if model is None:
            raise FileNotFoundError(f"no model in {spec} (expected model.zip, best/model.zip or a checkpoint)")
    else:
        model = p
    stats = model.with_name(model.name[: -len(".zip")] + ".vecnormalize.pkl") if model.name.endswith(".zip") \
        else model.with_name(model.name + ".vecnormalize.pkl")
    return model, (stats if stats.is_file() else None), find_run_dir(model.parent)


def load_run_info(run_dir: Path | None) -> dict:
    if run_dir is None:
        return {}
    try:
        with open(run_dir / "run.json") as fh:
            return json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise PolicyLoadError(f"cannot read {run_dir / 'run.json'}: {exc}") from None


def load_sb3_model(model_path: Path, algo: str = DEFAULT_ALGO, device: str = "cpu"):
    """Load an SB3 model, turning every failure into a one-line :class:`PolicyLoadError`."""
    import zipfile

    if not model_path.is_file():
        raise FileNotFoundError(f"policy file not found: {model_path}")
    if not zipfile.is_zipfile(model_path):
        raise PolicyLoadError(f"cannot load policy {model_path}: not a Stable-Baselines3 model (not a zip archive)")
    try:
        return ALGOS[algo].load(str(model_path), device=device)
    except Exception as exc:  # noqa: BLE001 - corrupt archives fail in many ways
        msg = str(exc).splitlines()[0] if str(exc) else ""
        raise PolicyLoadError(f"cannot load policy {model_path}: {type(exc).__name__}: {msg[:200]}") from None


def evaluate_policy_spec(policy: str, env_id: str | None = None, *, episodes: int = 8, seed: int = 0,
                         env_overrides: dict | None = None, transient: float = TRANSIENT_SECONDS,
                         deterministic: bool = True, return_traces: bool = False,
                         optimal_kwargs: dict | None = None) -> dict:
    """Evaluate ``expert``, ``expert-matched``, ``expert-optimal``, ``expert-optimal-K``, a trained model
    PATH (model .zip or run folder) or a black-box gait search's folder (its best constant gait action, see
    :class:`ConstantGaitPolicy`); returns the summary dict.

    :param env_id: the env id (default: the run's, for a PATH policy).
    :param env_overrides: env kwargs that override the run's (``cost``, ``dynamics`` ...).
    :param return_traces: also return the per-episode traces under ``"traces"`` (not JSON-able).
    :param optimal_kwargs: ``expert-optimal-K`` only (required there): the arguments of
        :func:`swimenv.expert.optimal_gait_of` that name its gait, e.g. ``{"harmonics": 3, "solver": "ipopt"}``.
    """
    import os as _os

    _os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if not (np.isfinite(transient) and transient >= 0):
        raise ValueError(f"transient must be >= 0 s, got {transient}")
    overrides = dict(env_overrides or {})
    if (policy == "expert-optimal-K") != (optimal_kwargs is not None):
        raise ValueError("optimal_kwargs (the gait's harmonics and solver) go with policy 'expert-optimal-K' only")
    if policy in ("expert", "expert-matched", "expert-optimal", "expert-optimal-K"):
        if env_id is None:
            raise ValueError("--env is required for the expert")
        from swimenv.expert import ExpertPolicy

        env_kwargs = overrides
        venv = make_venv(env_id, episodes, seed, env_kwargs)
        # the speed-matched expert falls back to the fastest amplitude when the target is out of
        # reach (the U posture's power gait peaks near -87 mm/s); the summary says so
        if policy == "expert-optimal-K":  # a K-harmonic optimum of the env's own dynamics and rules
            agent = ExpertPolicy.from_env(venv, gait="optimal", optimal_kwargs=dict(optimal_kwargs))
        else:
            agent = (ExpertPolicy.from_env(venv, gait="optimal") if policy == "expert-optimal"  # the env's own optimum
                     else ExpertPolicy.from_env(venv, matched=(policy == "expert-matched"), best_effort=True))
        raw_fn = None
        mode = env_kwargs.get("action_mode", "torque")
    elif (search := gait_search_result(Path(policy))) is not None:
        # a black-box gait search's result: its best constant action, on the env it was searched on
        env_id = env_id or search.get("env_id")
        kw = dict(search.get("env_kwargs") or {})
        if overrides.get("action_mode", "gait") != "gait":
            raise ValueError(f"{policy} holds a gait-interface action; it cannot act with "
                             f"action_mode={overrides['action_mode']!r}")
        env_kwargs = {**kw, **overrides, "action_mode": "gait"}
        agent = ConstantGaitPolicy(search["best_action"])
        venv = make_venv(env_id, episodes, seed, env_kwargs)
        raw_fn = None
        mode = "gait"
        if agent.action.shape != venv.action_space.shape:
            raise PolicyLoadError(f"{policy}: its action has {agent.action.size} entries, the env takes "
                                  f"{venv.action_space.shape[0]} (gait_harmonics?)")
    else:
        model_path, stats_path, run_dir = resolve_model_path(policy)
        info = load_run_info(run_dir)
        env_id = env_id or info.get("env_id")
        if env_id is None:
            raise ValueError(f"--env is required: no run.json next to {model_path}")
        trained = info.get("env_kwargs", {}).get("action_mode")
        if "action_mode" in overrides and trained is not None and overrides["action_mode"] != trained:
            raise ValueError(f"policy {model_path} was trained with action_mode={trained!r} (mode "
                             f"{info.get('mode')!r}); it cannot act with action_mode={overrides['action_mode']!r} "
                             "(--mode applies to the expert; drop it for a trained policy)")
        env_kwargs = {**info.get("env_kwargs", {}), **overrides}
        mode = info.get("mode", DEFAULT_MODE)
        agent = load_sb3_model(model_path, info.get("algo", DEFAULT_ALGO))
        venv = make_venv(env_id, episodes, seed, env_kwargs)
        venv = wrap_mode(venv, mode, info.get("hyperparams", {}).get("vec_env_wrapper", []))
        raw_fn = None
        if stats_path is not None:
            venv = load_vecnormalize(stats_path, venv)
            raw_fn = venv.get_original_obs
        if agent.observation_space.shape != venv.observation_space.shape:
            raise PolicyLoadError(f"policy {model_path} expects observations of shape {agent.observation_space.shape}, "
                                  f"the env gives {venv.observation_space.shape}")
    core = _core(venv)
    dt = float(core.dt) if core is not None else 1.0
    target = float(core.cfg.target_speed) if core is not None else float("nan")
    if core is not None and int(round(transient / dt)) > core.max_steps - 2:
        venv.close()
        raise ValueError(f"--transient {transient:g} s leaves no window in the {core.max_steps * dt:g} s episode: "
                         f"use a transient below {(core.max_steps - 2) * dt:g} s or a longer episode_seconds")
    traces = run_episodes(agent, venv, raw_obs_fn=raw_fn, deterministic=deterministic)
    venv.close()
    for tr in traces:  # gait mode: the commanded joint phasors of each stroke
        if tr.get("action") is not None:
            tr["phasor"] = gait_phasors(core, tr["action"])
    eps = [episode_metrics(tr, dt, target, transient) for tr in traces]
    out = summarize(eps)
    out.update(policy=policy, env_id=env_id, mode=mode, env_kwargs=_jsonable(env_kwargs), transient=transient,
               window=max(0.0, float(np.mean([e.length for e in eps])) - transient), target_speed=target,
               control_dt=dt, seed=seed)
    if core is not None:
        out["rk4_step"] = float(core.h)  # the integrator step the metrics were measured with
    if policy in ("expert", "expert-matched"):
        out["amplitude_scale"] = agent.scale
        out["matched_reached_target"] = agent.reached_target
    if core is not None:
        out["expert_reference"] = {"gait_omega": float(core.model.gait_omega), "c_ref": float(core.model.c_ref)}
    if return_traces:
        out["traces"] = traces
    return out


def load_vecnormalize(path: Path, venv):
    """VecNormalize statistics for evaluation (frozen, raw rewards), with one-line errors."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        vn = VecNormalize.load(str(path), venv)
    except Exception as exc:  # noqa: BLE001
        raise PolicyLoadError(f"cannot load normalization statistics {path}: {type(exc).__name__}: "
                              f"{str(exc).splitlines()[0][:200] if str(exc) else ''}") from None
    vn.training = False
    vn.norm_reward = False
    return vn
