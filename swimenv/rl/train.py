"""Train an SB3 agent on a swimmer env: resumable, checkpointed atomically, evaluated in SI units.

``train(env_id, mode=..., ...)`` (and ``swimenv train``) builds

    native vector env (gymnasium.make_vec, vector_entry_point)  -> SB3 VecEnv adapter
      -> [residual mode: ResidualVecEnv, expert + bounded correction]  -> VecMonitor  -> VecNormalize

trains with the hyperparameters of ``baselines/<algo>.yml`` (rl-zoo format, entry ``<id>:<mode>``
or ``<id>``, see :mod:`swimenv.rl.config`), and writes the records of :mod:`swimenv.rl.records`
into ``OUT`` (run.json, checkpoints/, best/, eval.csv, monitor/, tb/, model.zip, result.json).
Nothing is written before every argument has been checked (env kwargs by building the envs,
hyperparameter names against the algorithm's signature).

Checkpoints are taken between rollouts (after a rollout's update, before the next rollout), so
a checkpoint holds exactly the work done and a resumed run takes the same rollouts as an
uninterrupted one: it ends at the same step count however often it was killed. One is taken
at the first rollout boundary after ``save_freq`` env steps or ``save_seconds`` of wall time
(default 300 s) since the last, and one at the end. SIGTERM or SIGINT lets the current rollout
finish, checkpoints, and stops (:class:`TrainingInterrupted`); a second signal stops at once.
The two newest checkpoints are kept.

``resume=True`` continues from the newest checkpoint whose files are complete and whose record
agrees with them (its step count is that of its file names and of its model's own
``num_timesteps``); if the newest is damaged it says so and falls back to the older one. It never
restarts silently and never rebuilds a record: a record that cannot be read (run.json, a checkpoint
with no valid fallback, a damaged eval.csv or one that lacks the checkpoint's evaluations, a deleted
checkpoints/ folder, records without their run.json) is a :class:`RecordError` that names the file
and the fix; ``restart=True`` (``--restart``) discards the run's records explicitly and trains
from step 0. The checkpoints/ folder is made before run.json, so a run stopped before its first
checkpoint has an empty one: it restarts from step 0 with a line that says so. The learning curve
(eval.csv), the evaluation schedule (every ``eval_freq`` env steps of the run, counted over all
sessions; 0 = no evaluation), the best model and the training-episode logs are cut back to the
checkpoint resumed from and continue from there; a finished run is not retrained (a run killed after
its final model but before result.json is finished without training).

Hyperparameters on resume (:mod:`swimenv.rl.resume`): the budget and the evaluation / checkpoint
schedule may change; a new ``learning_rate`` is applied to the loaded model (its schedule, which SB3
gives every optimiser at each update) and recorded in run.json (``hyperparam_changes``: the step and
the old and new values); any other changed hyperparameter (``n_steps``, ``buffer_size``, the
networks ...) is built into the model and refused with one line naming it. Saved models carry no
``tensorboard_log`` (the machine's absolute folder); a resume passes its own.

torch runs with one thread (``torch.set_num_threads(1)``); set ``OPENBLAS_NUM_THREADS=1`` before
numpy is imported (the ``swimenv train`` command does).

Algorithms (``algo``): ``ppo``, and the off-policy ``sac``, ``td3`` (SB3), ``tqc``, ``crossq``
(sb3-contrib), with ``baselines/<algo>.yml``. Exploration (``noise``, :mod:`swimenv.rl.noise`):
``white`` (the algorithm's own), ``pink`` (SAC / TQC / CrossQ / TD3) or ``gsde`` (PPO / SAC / TQC);
an unsupported pair is refused before anything is written, and a resume with another noise is refused.

Off-policy checkpoints also hold the replay buffer, ``checkpoints/step_<N>.replay_buffer.pkl``
(SB3's ``save_replay_buffer``, written through a temporary file, fsync and os.replace, before the
record; the record gives its name and size, and a checkpoint whose buffer is missing or of
another size is not complete). A resume loads it (``load_replay_buffer``), so a killed off-policy
run continues with the transitions it had collected, its optimisers, entropy coefficient and
target networks (all in the model archive). Restored exactly: the networks, optimiser states,
``num_timesteps``, the buffer and its position, the normalization statistics. Not restored
exactly: the state of the exploration noise (pink sequences, TD3's action noise, gSDE's matrix:
drawn afresh from generators seeded by (seed, steps)), the RNG states of torch / numpy, and the
envs (a resumed run starts new episodes; SB3 marks the buffer's last transition as an episode end),
so a resumed off-policy run is statistically, not bitwise, the same as an uninterrupted one. The
checkpoint callback fires at each rollout start, which for an off-policy algorithm is every
``train_freq`` vector steps; it saves only when ``save_freq`` steps or ``save_seconds`` have passed.

Loading a checkpoint or model unpickles it: resume and evaluate only runs you trust.

Rooms: :func:`train` is a pipeline of the named steps below; the names of the algorithms and modes
live in :mod:`swimenv.rl.registry`, the callbacks and the signal handling in
:mod:`swimenv.rl.callbacks`, resuming (the records in OUT, the checkpoint to continue from, the replay
buffers, the logs cut back) in :mod:`swimenv.rl.resume`, the records' formats in
:mod:`swimenv.rl.records`. The names this module exported before the split are re-exported here.
"""

from __future__ import annotations

import inspect
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swimenv.rl.callbacks import (
    SignalTrap,
    TrainingInterrupted,
    callback_classes,
    progress_callback,
    stderr_line,
)
from swimenv.rl.config import Hyperparams, check_hyper_ranges, load_hyperparams
from swimenv.rl.evaluate import TRANSIENT_SECONDS
from swimenv.rl.noise import apply_policy_noise, check_noise, episode_steps, init_actor, noise_algo_kwargs
from swimenv.rl.records import (
    EVAL_CSV_FIELDS,
    KEEP_CHECKPOINTS,
    RecordError,
    latest_checkpoint,
    make_venv,
    mode_env_kwargs,
    monitor_files,
    save_pair,
    wrap_mode,
    write_json_atomic,
)
from swimenv.rl.records import core_of_venv as _core_of_venv
from swimenv.rl.registry import ALGOS, DEFAULT_ALGO, DEFAULT_MODE, DEFAULT_NOISE, DEMOS_ALGO, DEMOS_MODE, \
    MODES, OFF_POLICY_ALGOS, check_algo, check_mode
from swimenv.rl.resume import (
    RunExistsError,
    RunRecords,
    apply_hyper_changes,
    check_logs,
    check_replay_buffer,
    discard_run,
    finished_result,
    inspect_run,
    load_checkpoint,
    record_history,
    rewind_logs,
)

__all__ = [
    "ALGOS",
    "MODES",
    "SAVE_SECONDS",
    "RecordError",
    "RunExistsError",
    "TrainResult",
    "TrainSpec",
    "TrainingInterrupted",
    "latest_checkpoint",
    "make_venv",
    "train",
    "wrap_mode",
]

SAVE_SECONDS = 300.0  # default wall-time checkpoint interval (s)
_ = (  # re-exported for the callers of this module from before the split
    EVAL_CSV_FIELDS, KEEP_CHECKPOINTS, OFF_POLICY_ALGOS, check_replay_buffer, _core_of_venv, SignalTrap)


@dataclass(frozen=True)
class TrainResult:
    """What a training call did.

    :ivar out_dir: the run directory. :ivar model_path: the final model (.zip), relative to ``out_dir``
        in result.json. :ivar num_timesteps: env steps trained in total. :ivar session_timesteps: in
        this call. :ivar seconds: wall time of this call's learning. :ivar total_seconds: over all
        sessions. :ivar steps_per_second: session_timesteps / seconds. :ivar resumed: continued a checkpoint.
    """

    out_dir: str
    model_path: str
    num_timesteps: int
    session_timesteps: int
    seconds: float
    total_seconds: float
    steps_per_second: float
    resumed: bool
    already_done: bool = False


@dataclass(frozen=True)
class TrainSpec:
    """A training call's arguments, checked (step 1 of :func:`train`); nothing has been written.

    :ivar env_id, algo, mode, noise, seed: as given. :ivar hp: the entry with its overrides.
    :ivar env_kwargs: the env kwargs the bodies are made with. :ivar eval_freq, save_freq, save_seconds,
        n_eval, transient: the schedule of evaluations and checkpoints. :ivar algo_kwargs: the algorithm's
        kwargs (schedules resolved; the noise's are added when the envs are built). :ivar policy_kwargs:
        resolved, or None. :ivar gamma: the discount (VecNormalize's too). :ivar run_info: the record
        for run.json. :ivar demos, demos_dataset, bc_kwargs: behaviour cloning before learning.
    """

    env_id: str
    algo: str
    mode: str
    noise: str
    seed: int
    hp: Hyperparams
    env_kwargs: dict
    eval_freq: int
    save_freq: int
    save_seconds: float
    n_eval: int
    transient: float
    algo_kwargs: dict
    policy_kwargs: dict | None
    gamma: float
    run_info: dict
    demos: str | os.PathLike | None = None
    demos_dataset: str | None = None
    bc_kwargs: dict | None = None

    @property
    def Algo(self):
        """The algorithm's class."""
        return ALGOS[self.algo]


@dataclass(frozen=True)
class _Envs:
    """The training bodies (``mon``: VecMonitor, below VecNormalize), the evaluation bodies, and the
    noise's settings (``noise_kw``: :func:`~swimenv.rl.noise.noise_algo_kwargs`' keywords)."""

    mon: Any
    eval_venv: Any
    seq_len: int
    noise_kw: dict


# ---------------------------------------------------------------------------- hyperparameters
def resolve_hyperparams(env_id: str, mode: str, *, algo: str = DEFAULT_ALGO, config: str | None = None,
                        timesteps: int | None = None, n_envs: int | None = None,
                        overrides: dict | None = None, cost: str | None = None) -> Hyperparams:
    """The YAML entry for ``env_id`` / ``mode`` / ``cost`` (see :func:`load_hyperparams`) with overrides."""
    hp = load_hyperparams(env_id, mode, config, algo, cost=cost)
    ch: dict[str, Any] = dict(overrides or {})
    if timesteps is not None:
        ch["n_timesteps"] = int(timesteps)
    if n_envs is not None:
        ch["n_envs"] = int(n_envs)
    return hp.with_overrides(**ch) if ch else hp


def check_algo_kwargs(Algo, algo_kwargs: dict) -> None:
    """Refuse hyperparameter names the algorithm does not take (one line naming them)."""
    params = inspect.signature(Algo.__init__).parameters
    reserved = {"self", "policy", "env", "seed", "tensorboard_log", "verbose", "policy_kwargs", "device"}
    allowed = sorted(k for k in params if k not in reserved and params[k].kind is not inspect.Parameter.VAR_KEYWORD)
    bad = sorted(set(algo_kwargs) - set(allowed))
    if bad:
        fields = sorted(f for f in Hyperparams.__dataclass_fields__ if f not in ("key", "algo_kwargs"))
        raise ValueError(f"unknown hyperparameter(s) {', '.join(bad)} for {Algo.__name__} "
                         f"(entry fields: {', '.join(fields)}; algorithm: {', '.join(allowed)})")


def resolve_policy(name: str):
    """SB3's policy alias (``MlpPolicy``) as is, or the class ``module:Class`` of a swimenv module (e.g.
    ``swimenv.rl.clock_policy:ClockStrokePolicy``).

    :raises ValueError: a ``module:Class`` outside ``swimenv`` or one that does not import (one line).
    """
    if ":" not in name:
        return name
    import importlib

    mod, _, cls = name.partition(":")
    if not (mod == "swimenv" or mod.startswith("swimenv.")) or not cls:
        raise ValueError(f"policy {name!r}: give an SB3 alias (MlpPolicy) or a swimenv class as module:Class, "
                         "e.g. swimenv.rl.clock_policy:ClockStrokePolicy")
    try:
        return getattr(importlib.import_module(mod), cls)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"policy {name!r} does not import: {exc}") from None


def _check_int(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


# ---------------------------------------------------------------------------- training
def train(env_id: str, *, mode: str = DEFAULT_MODE, algo: str = DEFAULT_ALGO, cost: str | None = None,
          dynamics: str | None = None, timesteps: int | None = None, seed: int = 0, out: str | os.PathLike,
          resume: bool = False, n_envs: int | None = None, config: str | None = None,
          env_overrides: dict | None = None, hyper_overrides: dict | None = None,
          eval_freq: int | None = None, save_freq: int | None = None, save_seconds: float = SAVE_SECONDS,
          n_eval_episodes: int | None = None, transient: float | None = None, progress_bar: bool = False,
          verbose: int = 0, device: str = "cpu", log: Callable[[str], None] | None = None,
          progress: Callable[[int, int], None] | None = None, progress_seconds: float = 2.0,
          noise: str = DEFAULT_NOISE, init_from_demos: str | os.PathLike | None = None,
          demos_dataset: str | None = None, bc_kwargs: dict | None = None, restart: bool = False) -> TrainResult:
    """Train (or resume) one agent; see the module docstring for the outputs.

    :param env_id: Gymnasium id. :param mode: a training mode of :data:`~swimenv.rl.registry.MODES`.
    :param algo: an algorithm of the registry. :param noise: ``white`` | ``pink`` | ``gsde`` (the pair with
        ``algo`` must be supported, :mod:`swimenv.rl.noise`). :param seed: the run's seed.
    :param cost, dynamics: env kwargs (None: the entry's / env's default).
    :param timesteps: budget (None: the entry's ``n_timesteps``). :param n_envs: bodies per batch.
    :param config: the YAML (None: ``baselines/<algo>.yml``). :param out: the run directory.
    :param resume: continue the run in ``out`` from its newest usable checkpoint. :param restart: discard it.
    :param env_overrides: further env kwargs. :param hyper_overrides: entry fields or algorithm kwargs.
    :param eval_freq: evaluate every N env steps of the run (None: the entry's; 0: never).
    :param save_freq, save_seconds: checkpoint at the first rollout boundary N env steps or this many
        seconds (default 300) after the last. :param n_eval_episodes: episodes per evaluation.
    :param transient: seconds left out of the metrics (None: ``TRANSIENT_SECONDS``).
    :param progress_bar, verbose, device: SB3's. :param log: the one-line notes (default stderr).
    :param progress, progress_seconds: ``progress(num_timesteps, n_timesteps)`` at most this often.
    :param init_from_demos, demos_dataset, bc_kwargs: clone the expert's demonstrations (a Minari datasets
        folder, :func:`swimenv.rl.bc.init_from_demos`) into the fresh torque-mode PPO policy; not on a
        resume from a checkpoint; recorded in run.json, the cloned policy saved as ``OUT/bc.zip``.
    :raises RunExistsError: OUT holds a run and ``resume`` is False.
    :raises RecordError: a record in OUT cannot be read (the message names it and the fix).
    :raises TrainingInterrupted: SIGTERM / SIGINT: checkpointed at the end of the rollout, stopped.
    """
    log = log or stderr_line
    import torch

    torch.set_num_threads(1)
    spec = check_arguments(env_id, mode=mode, algo=algo, cost=cost, dynamics=dynamics, timesteps=timesteps,
                           seed=seed, n_envs=n_envs, config=config, env_overrides=env_overrides,
                           hyper_overrides=hyper_overrides, eval_freq=eval_freq, save_freq=save_freq,
                           save_seconds=save_seconds, n_eval_episodes=n_eval_episodes, transient=transient,
                           noise=noise, init_from_demos=init_from_demos, demos_dataset=demos_dataset,
                           bc_kwargs=bc_kwargs, verbose=verbose, log=log)
    rr = inspect_run(Path(out), spec.run_info, resume=resume, restart=restart)
    done = finished_result(rr, spec.hp.n_timesteps, log)
    if done is not None:
        return _already_done(rr.out, done)
    envs = build_envs(spec)
    model, ck = build_model(spec, envs, rr, device=device, verbose=verbose)
    cloned = _bootstrap_from_demos(model, ck is None, rr.old, spec.run_info, spec.demos, spec.demos_dataset,
                                   spec.bc_kwargs, spec.env_id, spec.seed)
    eval_venv = normalize_eval_env(spec, envs)
    session = write_records(spec, rr, ck, model, envs, cloned=cloned, log=log)
    cbs = make_callbacks(spec, rr.out, session, eval_venv, progress, progress_seconds, progress_bar)
    return learn(spec, rr.out, model, envs, eval_venv, session, cbs, resumed=ck is not None)


# ---------------------------------------------------------------------------- the steps of train()
MAX_TIMESTEPS = 10**10  # swimenv train --timesteps: ~2 months at 2k steps/s


def check_arguments(env_id: str, *, mode: str, algo: str, cost: str | None, dynamics: str | None,
                    timesteps: int | None, seed: int, n_envs: int | None, config: str | None,
                    env_overrides: dict | None, hyper_overrides: dict | None, eval_freq: int | None,
                    save_freq: int | None, save_seconds: float, n_eval_episodes: int | None,
                    transient: float | None, noise: str, init_from_demos, demos_dataset: str | None,
                    bc_kwargs: dict | None, verbose: int, log: Callable[[str], None]) -> TrainSpec:
    """Step 1: every argument checked, before anything is written (see :func:`train` for them).

    :raises ValueError: one line naming the bad argument.
    """
    check_algo(algo)
    check_noise(algo, noise)
    if isinstance(verbose, bool) or verbose not in (0, 1, 2):
        raise ValueError(f"--verbose must be 0, 1 or 2 (SB3's verbosity), got {verbose!r}")
    if init_from_demos is not None and (algo != DEMOS_ALGO or mode != DEMOS_MODE):
        raise ValueError(f"--init-from-demos clones the expert into a {DEMOS_MODE}-mode {DEMOS_ALGO.upper()} policy "
                         f"(--algo {DEMOS_ALGO} --mode {DEMOS_MODE}), got --algo {algo} --mode {mode}")
    if init_from_demos is not None and noise != DEFAULT_NOISE:
        raise ValueError(f"--init-from-demos sets the Gaussian policy's log_std: --noise {DEFAULT_NOISE}, got {noise}")
    if init_from_demos is not None:
        from swimenv.rl.bc import find_dataset

        find_dataset(init_from_demos, demos_dataset)  # the folder and the dataset exist (checked again on loading)
    elif demos_dataset is not None or bc_kwargs:
        raise ValueError("--demos-dataset and --bc apply with --init-from-demos only")
    check_mode(mode)
    hp = resolve_hyperparams(env_id, mode, algo=algo, config=config, timesteps=timesteps, n_envs=n_envs,
                             overrides=hyper_overrides, cost=cost)
    if not 1 <= hp.n_timesteps <= MAX_TIMESTEPS:
        raise ValueError(f"--timesteps must be in [1, {MAX_TIMESTEPS:.0e}] (about two months at 2k steps/s), "
                         f"got {hp.n_timesteps}")
    _check_int("n_envs", hp.n_envs, 1)
    check_hyper_ranges(hp)
    implied = mode_env_kwargs(mode)["action_mode"]
    for where, kw in (("--env-kwarg", env_overrides or {}), (f"the entry {hp.key!r}'s env_kwargs", hp.env_kwargs)):
        if env_id.startswith("swimenv/") and "action_mode" in kw and kw["action_mode"] != implied:
            raise ValueError(f"{where} action_mode={kw['action_mode']!r} contradicts --mode {mode} (which acts "
                             f"through action_mode={implied!r}): choose the mode with --mode, not action_mode")
    for flag, val in (("cost", cost), ("dynamics", dynamics)):
        if val is not None and env_id.startswith("swimenv/") and (env_overrides or {}).get(flag, val) != val:
            raise ValueError(f"--env-kwarg {flag}={env_overrides[flag]!r} contradicts --{flag} {val}: give it once")
    env_kwargs = {**hp.env_kwargs, **mode_env_kwargs(mode)}
    if cost is not None:
        env_kwargs["cost"] = cost
    if dynamics is not None:
        env_kwargs["dynamics"] = dynamics
    env_kwargs.update(env_overrides or {})
    if not env_id.startswith("swimenv/"):  # stand-in envs (tests of the plumbing) take no swimmer kwargs
        env_kwargs = dict(env_overrides or {})
    eval_freq = _check_int("--eval-freq (0 = no evaluation)", eval_freq if eval_freq is not None else hp.eval_freq, 0)
    save_freq = _check_int("--save-freq", save_freq if save_freq is not None else hp.save_freq, 1)
    n_eval = _check_int("--eval-episodes", n_eval_episodes if n_eval_episodes is not None else hp.n_eval_episodes, 1)
    save_seconds = float(save_seconds)
    if not save_seconds > 0:
        raise ValueError(f"--save-seconds must be > 0, got {save_seconds}")
    transient = TRANSIENT_SECONDS if transient is None else float(transient)
    if not (math.isfinite(transient) and transient >= 0):
        raise ValueError(f"transient must be >= 0 s, got {transient}")
    Algo = ALGOS[algo]
    algo_kwargs = hp.resolved_algo_kwargs()
    check_algo_kwargs(Algo, algo_kwargs)
    if noise == "gsde" and "sde_sample_freq" not in algo_kwargs:
        log(f"--noise gsde: no sde_sample_freq in the entry {hp.key!r}: SB3's default -1 (resampled once per rollout)")
    run_info = {"env_id": env_id, "algo": algo, "noise": noise, "mode": mode, "seed": int(seed),
                "env_kwargs": env_kwargs,
                "hyperparams": hp.to_json(), "eval_freq": eval_freq, "save_freq": save_freq,
                "save_seconds": save_seconds, "n_eval_episodes": n_eval, "transient": transient}
    if env_id.startswith("swimenv/"):
        from swimenv.envs.core import SwimmerConfig

        run_info["rk4_step"] = SwimmerConfig.rk4_step_of({**hp.env_kwargs, **env_kwargs})  # it trains with
    return TrainSpec(env_id=env_id, algo=algo, mode=mode, noise=noise, seed=int(seed), hp=hp, env_kwargs=env_kwargs,
                     eval_freq=eval_freq, save_freq=save_freq, save_seconds=save_seconds, n_eval=n_eval,
                     transient=transient, algo_kwargs=algo_kwargs, policy_kwargs=hp.resolved_policy_kwargs() or None,
                     gamma=float(algo_kwargs.get("gamma", 0.99)), run_info=run_info, demos=init_from_demos,
                     demos_dataset=demos_dataset, bc_kwargs=bc_kwargs)


def _already_done(out: Path, res: dict) -> TrainResult:
    """The result of a finished run (its result.json), resumed again: nothing is trained."""
    res = {k: res[k] for k in TrainResult.__dataclass_fields__ if k in res}
    res.update(out_dir=str(out), model_path=str(out / "model.zip"), already_done=True)
    return TrainResult(**res)


def build_envs(spec: TrainSpec) -> _Envs:
    """Step 3: the training and evaluation bodies (validates the env kwargs by building them), and the
    algorithm kwargs of the noise (added to ``spec.algo_kwargs``)."""
    from stable_baselines3.common.vec_env import VecMonitor

    hp = spec.hp
    venv = make_venv(spec.env_id, hp.n_envs, spec.seed, spec.env_kwargs)
    venv = wrap_mode(venv, spec.mode, hp.vec_env_wrapper)
    mon = VecMonitor(venv)  # its file is opened once everything has checked out
    eval_venv = VecMonitor(wrap_mode(make_venv(spec.env_id, spec.n_eval, spec.seed + 10_000, spec.env_kwargs),
                                     spec.mode, hp.vec_env_wrapper))
    seq_len = hp.noise_seq_len or episode_steps(venv, _core_of_venv(venv)) or 1000
    n_actions = int(np.prod(venv.action_space.shape))
    noise_kw = dict(hp=hp, n_actions=n_actions, n_envs=hp.n_envs, seq_len=seq_len, seed=spec.seed)
    spec.algo_kwargs.update(noise_algo_kwargs(spec.algo, spec.noise, **noise_kw))
    return _Envs(mon=mon, eval_venv=eval_venv, seq_len=seq_len, noise_kw=noise_kw)


def build_model(spec: TrainSpec, envs: _Envs, rr: RunRecords, *, device: str, verbose: int):
    """Step 4: the model of the newest usable checkpoint (a resume), else a new one; ``(model, record)``.

    :raises ValueError: hyperparameter values the algorithm refuses (one line).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    Algo, hp, out = spec.Algo, spec.hp, rr.out
    off_policy = spec.algo in OFF_POLICY_ALGOS

    def load(rec: dict):
        v = envs.mon
        if hp.normalize:
            v = VecNormalize.load(rec["vecnormalize"], envs.mon)
            v.training = True
        model = Algo.load(rec["model"], env=v, device=device, tensorboard_log=str(out / "tb"), verbose=verbose)
        n = int(rec["num_timesteps"])
        if off_policy:
            model.load_replay_buffer(str(out / "checkpoints" / Path(rec["replay_buffer"]).name))
            if "action_noise" in spec.algo_kwargs:  # fresh noise state (not restored, see the docstring)
                model.action_noise = noise_algo_kwargs(spec.algo, spec.noise, **envs.noise_kw,
                                                       num_timesteps=n)["action_noise"]
        apply_policy_noise(model, spec.algo, spec.noise, n_envs=hp.n_envs, seq_len=envs.seq_len, seed=spec.seed,
                           num_timesteps=n)
        apply_hyper_changes(model, rr.hyper_changes)  # the changed values it can take (the others were refused)
        return model

    model, ck = load_checkpoint(rr, need_stats=bool(hp.normalize), off_policy=off_policy, load=load)
    if model is not None:
        return model, ck
    v = VecNormalize(envs.mon, gamma=spec.gamma, **hp.normalize_kwargs) if hp.normalize else envs.mon
    try:
        model = Algo(resolve_policy(hp.policy), v, seed=spec.seed, tensorboard_log=str(out / "tb"), verbose=verbose,
                     policy_kwargs=spec.policy_kwargs, device=device, **spec.algo_kwargs)
    except (TypeError, ValueError, AssertionError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"bad hyperparameters for {Algo.__name__}: {msg[:300]}") from None
    if off_policy:  # near-zero initial mean action, small sd (swimenv.rl.noise.init_actor)
        init_actor(model, (spec.policy_kwargs or {}).get("log_std_init"))
    apply_policy_noise(model, spec.algo, spec.noise, n_envs=hp.n_envs, seq_len=envs.seq_len, seed=spec.seed)
    return model, None


def normalize_eval_env(spec: TrainSpec, envs: _Envs):
    """The evaluation bodies under VecNormalize (observations only; statistics synced from training)."""
    if not spec.hp.normalize:
        return envs.eval_venv
    from stable_baselines3.common.vec_env import VecNormalize

    norm_kw = {k: v for k, v in spec.hp.normalize_kwargs.items() if k not in ("norm_reward", "training")}
    return VecNormalize(envs.eval_venv, gamma=spec.gamma, training=False, norm_reward=False, **norm_kw)


def write_records(spec: TrainSpec, rr: RunRecords, ck: dict | None, model, envs: _Envs, *, cloned: bool,
                  log: Callable[[str], None]) -> dict:
    """Step 5: the first write: run.json, bc.zip, the logs cut back to the checkpoint, this session's
    monitor file; returns the session's state shared by the callbacks."""
    from stable_baselines3.common.monitor import ResultsWriter

    out = rr.out
    check_logs(rr, ck)
    for n in rr.notes:
        log(n)
    record_history(rr, spec.run_info, ck, lambda m: warnings.warn(m, stacklevel=4))
    out.mkdir(parents=True, exist_ok=True)
    if rr.restart and rr.has_run:
        log(f"--restart: removed {', '.join(discard_run(out))} of the run in {out}; training from step 0")
    (out / "checkpoints").mkdir(exist_ok=True)  # before run.json: from then on a missing one was removed
    write_json_atomic(out / "run.json", spec.run_info)
    if cloned:  # the cloned policy before fine-tuning (swimenv evaluate --policy OUT/bc.zip)
        save_pair(model, model.get_vec_normalize_env(), out / "bc.zip")
    rw = rewind_logs(rr, ck, spec.eval_freq, log)
    mon_dir = out / "monitor"
    mon_dir.mkdir(exist_ok=True)
    k = max([i for i, _ in monitor_files(mon_dir)], default=-1) + 1
    mon = envs.mon
    env_spec = getattr(mon.venv, "spec", None)
    mon.results_writer = ResultsWriter(str(mon_dir / f"{k}"), header={"t_start": mon.t_start,
                                       "env_id": str(getattr(env_spec, "id", spec.env_id))})
    return {"t0": time.perf_counter(), "wall_before": rw.wall_before,
            "best_mean_reward": None if rw.best == -math.inf else rw.best, "best_timesteps": rw.best_at,
            "next_eval": rw.next_eval, "monitor": mon, "signal": None, "evaluations": rw.evaluations,
            "best": rw.best}


def make_callbacks(spec: TrainSpec, out: Path, run_state: dict, eval_venv, progress, progress_seconds: float,
                   progress_bar: bool) -> tuple:
    """Step 6: the checkpoint callback and the list of all callbacks (evaluation, progress)."""
    from stable_baselines3.common.callbacks import ProgressBarCallback

    Ckpt, SaveBest, PhysEval = callback_classes()
    ckpt = Ckpt(out, spec.save_freq, spec.save_seconds, run_state)
    core = _core_of_venv(eval_venv)
    n_joints = int(core.n - 1) if core is not None else int(eval_venv.observation_space.shape[0])
    ev = PhysEval(eval_venv, every=spec.eval_freq, n_eval_episodes=spec.n_eval,
                  callback_on_new_best=SaveBest(out, run_state), deterministic=True, verbose=0,
                  best_model_save_path=None, log_path=None, csv_path=out / "eval.csv", run_state=run_state,
                  target_speed=float(core.cfg.target_speed) if core is not None else float("nan"),
                  dt=float(core.dt) if core is not None else 1.0, transient=spec.transient, n_joints=n_joints)
    ev.best_mean_reward = run_state.pop("best")
    cbs = [ckpt, ev]
    if progress is not None:
        cbs.append(progress_callback(progress, spec.hp.n_timesteps, progress_seconds))
    if progress_bar:
        cbs.append(ProgressBarCallback())
    return ckpt, cbs


def learn(spec: TrainSpec, out: Path, model, envs: _Envs, eval_venv, run_state: dict, callbacks: tuple, *,
          resumed: bool) -> TrainResult:
    """Step 7: learn the rest of the budget, checkpoint, save the final model and result.json."""
    from stable_baselines3.common.callbacks import CallbackList

    ckpt, cbs = callbacks
    mon = envs.mon
    start_steps = int(model.num_timesteps)
    remaining = spec.hp.n_timesteps - start_steps
    t0 = time.perf_counter()
    run_state["t0"] = t0
    try:
        with SignalTrap(run_state):
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=CallbackList(cbs), reset_num_timesteps=not resumed,
                            tb_log_name=spec.algo, progress_bar=False)
    except BaseException:
        mon.results_writer.close()
        raise
    seconds = time.perf_counter() - t0
    if remaining > 0:  # (else the checkpoint resumed from is the final one)
        ckpt.save()
    final = out / "model.zip"
    save_pair(model, model.get_vec_normalize_env(), final)
    session = int(model.num_timesteps) - start_steps
    wall_before = run_state["wall_before"]
    res = TrainResult(out_dir=str(out), model_path=str(final), num_timesteps=int(model.num_timesteps),
                      session_timesteps=session, seconds=seconds, total_seconds=wall_before + seconds,
                      steps_per_second=session / seconds if seconds > 0 and session > 0 else float("nan"),
                      resumed=resumed)
    write_json_atomic(out / "result.json", {**asdict(res), "out_dir": ".", "model_path": final.name})  # relative
    mon.results_writer.close()
    model.get_env().close()
    eval_venv.close()
    return res


def _bootstrap_from_demos(model, fresh: bool, old: dict | None, run_info: dict, demos, dataset_id: str | None,
                          bc_kwargs: dict | None, env_id: str, seed: int) -> bool:
    """Behaviour cloning of a fresh model (True if it ran); on a resume from a checkpoint, the earlier record."""
    if old is not None and bool(old.get("init_from_demos")) != (demos is not None):
        raise ValueError(f"--resume: the run was {'' if old.get('init_from_demos') else 'not '}initialised from "
                         "demonstrations; resume with the same --init-from-demos")
    if demos is None:
        return False
    if not fresh and old is not None:
        run_info["init_from_demos"], run_info["bc"] = old["init_from_demos"], old.get("bc")
        return False
    from swimenv.rl.bc import init_from_demos

    res = init_from_demos(model, demos, env_id, dataset_id=dataset_id, seed=seed, **(bc_kwargs or {}))
    run_info["init_from_demos"] = os.path.relpath(demos)
    run_info["bc"] = {**asdict(res), "settings": dict(bc_kwargs or {})}
    return True
