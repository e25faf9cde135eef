"""Train an SB3 agent (PPO) on a swimmer env: resumable, checkpointed atomically, evaluated in SI units.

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

``resume=True`` continues from the newest checkpoint whose files are complete; if the newest is
damaged it says so and falls back to the older one. It never restarts silently: a record that
cannot be read (run.json, a checkpoint with no valid fallback) is a :class:`RecordError` that names
the file and the fix; a run stopped before its first checkpoint restarts from step 0 with a line
that says so. The learning curve (eval.csv), the evaluation schedule (every ``eval_freq`` env
steps of the run, counted over all sessions; 0 = no evaluation), the best model and the
training-episode logs are cut back to the checkpoint resumed from and continue from there; a
finished run is not retrained (a run killed after its final model but before result.json is
finished without training).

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
"""

from __future__ import annotations

import inspect
import math
import os
import shutil
import signal
import sys
import threading
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swimenv.rl.config import Hyperparams, load_hyperparams
from swimenv.rl.evaluate import TRANSIENT_SECONDS, episode_metrics, gait_phasors, summarize
from swimenv.rl.noise import apply_policy_noise, check_noise, episode_steps, init_actor, noise_algo_kwargs
from swimenv.rl.records import (
    ALGOS,
    EVAL_CSV_FIELDS,
    OFF_POLICY_ALGOS,
    KEEP_CHECKPOINTS,
    MODES,
    RecordError,
    _jsonable,
    append_csv,
    check_checkpoint,
    checkpoint_candidates,
    checkpoint_record_path,
    latest_checkpoint,
    make_venv,
    mode_env_kwargs,
    monitor_files,
    prune_checkpoints,
    read_json_record,
    save_pair,
    stats_path_for,
    trim_monitors,
    truncate_csv,
    wrap_mode,
    write_json_atomic,
)

__all__ = [
    "ALGOS",
    "MODES",
    "SAVE_SECONDS",
    "RecordError",
    "RunExistsError",
    "TrainResult",
    "TrainingInterrupted",
    "latest_checkpoint",
    "make_venv",
    "train",
    "wrap_mode",
]

SAVE_SECONDS = 300.0  # default wall-time checkpoint interval (s)
_ = (EVAL_CSV_FIELDS, KEEP_CHECKPOINTS, mode_env_kwargs)  # re-exported for callers of this module


class _BufferMissing(Exception):
    """An off-policy checkpoint without its complete replay buffer (falls back to the older one)."""


class RunExistsError(ValueError):
    """OUT already holds a run and --resume was not given."""


class TrainingInterrupted(Exception):
    """Training stopped on SIGTERM / SIGINT after checkpointing at the end of a rollout.

    :ivar signum: the signal. :ivar num_timesteps: steps in the checkpoint. :ivar out_dir: the run.
    """

    def __init__(self, signum: int, num_timesteps: int, out_dir: str) -> None:
        self.signum = int(signum)
        self.num_timesteps = int(num_timesteps)
        self.out_dir = out_dir
        name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else str(signum)
        super().__init__(f"stopped by {name} at {num_timesteps} steps, checkpoint saved; continue with --resume")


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


def _stderr(msg: str) -> None:
    print(f"swimenv train: {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- callbacks
def _callbacks():
    """Callback classes (defined lazily: they subclass SB3's)."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class RolloutCheckpointCallback(BaseCallback):
        """Checkpoints between rollouts (by steps, by wall time, on a signal), atomically, with a
        per-checkpoint record; stops after checkpointing when a signal arrived."""

        def __init__(self, out: Path, save_freq: int, save_seconds: float, run_state: dict,
                     keep: int = KEEP_CHECKPOINTS):
            super().__init__()
            self.out = out
            self.dir = out / "checkpoints"
            self.save_freq = int(save_freq)
            self.save_seconds = float(save_seconds)
            self.keep = keep
            self.run_state = run_state
            self._last_steps = 0
            self._last_time = 0.0

        def _on_training_start(self) -> None:
            self._last_steps = self.num_timesteps
            self._last_time = time.perf_counter()

        def _on_rollout_start(self) -> None:
            # here the previous rollout has been collected *and* learnt from: a consistent state
            if self.num_timesteps == self._last_steps:
                return
            sig = self.run_state.get("signal")
            due = (self.num_timesteps - self._last_steps >= self.save_freq
                   or time.perf_counter() - self._last_time >= self.save_seconds)
            if due or sig is not None:
                self.save()
            if sig is not None:
                raise TrainingInterrupted(sig, self.num_timesteps, str(self.out))

        def _on_step(self) -> bool:
            return True

        def save(self) -> None:
            self.dir.mkdir(parents=True, exist_ok=True)
            n = int(self.num_timesteps)
            mp = self.dir / f"step_{n:010d}.zip"
            vn = self.model.get_vec_normalize_env()
            buf = _save_replay_buffer(self.model, self.dir / f"step_{n:010d}.replay_buffer.pkl")
            save_pair(self.model, vn, mp)
            rs = self.run_state
            mon = rs.get("monitor")
            mark = None
            if mon is not None and mon.results_writer is not None:
                fh = mon.results_writer.file_handler
                fh.flush()
                os.fsync(fh.fileno())
                mark = {"file": Path(fh.name).name, "bytes": int(os.path.getsize(fh.name))}
            rec = {"num_timesteps": n, "model": mp.name, "vecnormalize": stats_path_for(mp).name if vn else None,
                   "best_mean_reward": rs.get("best_mean_reward"), "best_timesteps": rs.get("best_timesteps"),
                   "next_eval": rs.get("next_eval"), "evaluations": rs.get("evaluations", 0),
                   "wall_seconds": rs["wall_before"] + (time.perf_counter() - rs["t0"]),
                   "monitor": mark, "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S"), **buf}
            write_json_atomic(checkpoint_record_path(self.dir, n), rec)  # marks the checkpoint complete
            write_json_atomic(self.dir / "latest.json", rec)
            self._last_steps = n
            self._last_time = time.perf_counter()
            oldest = prune_checkpoints(self.dir, self.keep)
            _prune_replay_buffers(self.dir, oldest)
            _prune_best(self.out / "best", oldest)

    class SaveBestCallback(BaseCallback):
        """Called by EvalCallback on a new best: save model + stats atomically into OUT/best."""

        def __init__(self, out: Path, run_state: dict):
            super().__init__()
            self.dir = out / "best"
            self.run_state = run_state

        def _on_step(self) -> bool:
            n = int(self.num_timesteps)
            vn = self.model.get_vec_normalize_env()
            reward = float(self.parent.best_mean_reward)
            save_pair(self.model, vn, self.dir / f"step_{n:010d}.zip")
            write_json_atomic(self.dir / f"step_{n:010d}.json", {"num_timesteps": n, "mean_reward": reward})
            save_pair(self.model, vn, self.dir / "model.zip")
            write_json_atomic(self.dir / "best.json", {"num_timesteps": n, "mean_reward": reward,
                                                       "model": "model.zip"})
            self.run_state["best_mean_reward"] = reward
            self.run_state["best_timesteps"] = n
            return True

    class PhysicsEvalCallback(EvalCallback):
        """EvalCallback on the run's step schedule (every ``every`` env steps of the run, counted
        across sessions), recording the physical metrics of each evaluation (eval.csv, TensorBoard)."""

        def __init__(self, *args, every: int, csv_path: Path, run_state: dict, target_speed: float, dt: float,
                     transient: float, n_joints: int, **kwargs):
            super().__init__(*args, eval_freq=0, **kwargs)
            self.every = int(every)
            self.csv_path = csv_path
            self.run_state = run_state
            self.target_speed = target_speed
            self.dt = dt
            self.transient = transient
            self.n_joints = n_joints
            self._buf: dict[int, dict] = {}
            self._eps: list = []

        def _log_success_callback(self, locals_, globals_) -> None:
            super()._log_success_callback(locals_, globals_)
            i, info = locals_["i"], locals_["info"]
            b = self._buf.setdefault(i, {k: [] for k in ("cost_rate", "v_x", "v_y", "heading", "power",
                                                         "positive_power", "reward", "phi")})
            for k in ("cost_rate", "v_x", "v_y", "heading", "power", "positive_power"):
                b[k].append(float(info.get(k, np.nan)))
            if "steps" in info:  # gait mode: a step is a stroke of info["steps"] control periods
                b.setdefault("steps", []).append(float(info["steps"]))
                b.setdefault("omega", []).append(float(info.get("omega", np.nan)))
                b.setdefault("action", []).append(np.asarray(locals_["actions"][i], dtype=float))
            b["reward"].append(float(locals_["reward"]))
            env = self.eval_env
            raw = env.get_original_obs() if hasattr(env, "get_original_obs") else locals_["new_observations"]
            phi = np.asarray(raw[i][: self.n_joints], dtype=float)
            if locals_["done"] and b["phi"]:
                phi = b["phi"][-1]  # the obs after a done is the next episode's first
            b["phi"].append(phi)
            if locals_["done"]:
                tr = {k: np.asarray(v, dtype=float) for k, v in b.items() if k != "phi"}
                tr["phi"] = np.asarray(b["phi"]).reshape(-1, self.n_joints)
                tr["diverged"] = bool(info.get("diverged", False))
                tr["self_contact"] = bool(info.get("self_contact", False))
                if "action" in tr:
                    tr["phasor"] = gait_phasors(_core_of_venv(self.eval_env), tr.pop("action"))
                self._eps.append(episode_metrics(tr, self.dt, self.target_speed, self.transient))
                del self._buf[i]

        def _on_step(self) -> bool:
            rs = self.run_state
            evaluating = self.every > 0 and self.num_timesteps >= rs["next_eval"]
            self.eval_freq = 1 if evaluating else 0  # EvalCallback evaluates when n_calls % eval_freq == 0
            if evaluating:
                self._buf, self._eps = {}, []
            cont = super()._on_step()
            if evaluating:
                rs["next_eval"] = (int(self.num_timesteps) // self.every + 1) * self.every
                rs["evaluations"] = rs.get("evaluations", 0) + 1
                s = summarize(self._eps) if self._eps else {}
                rew = [e.episode_reward for e in self._eps] or [self.last_mean_reward]
                row = {"timesteps": int(self.num_timesteps),
                       "wall_seconds": rs["wall_before"] + (time.perf_counter() - rs["t0"]),
                       "mean_reward": float(np.mean(rew)), "std_reward": float(np.std(rew))}
                for k in EVAL_CSV_FIELDS[4:]:
                    row[k] = s.get(k)
                append_csv(self.csv_path, row)
                for k in ("mean_cost", "v_x", "positive_power", "gait_frequency", "success_rate"):
                    if s.get(k) is not None:
                        self.logger.record(f"eval/{k}", s[k])
                self.logger.dump(self.num_timesteps)
            return cont

    return RolloutCheckpointCallback, SaveBestCallback, PhysicsEvalCallback


# ---------------------------------------------------------------------------- replay buffers
_BUFFER_SUFFIX = ".replay_buffer.pkl"


def _save_replay_buffer(model, path: Path) -> dict:
    """An off-policy model's replay buffer beside its checkpoint, atomically; the record's fields."""
    if getattr(model, "replay_buffer", None) is None:
        return {}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        model.save_replay_buffer(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return {"replay_buffer": path.name, "replay_buffer_bytes": int(path.stat().st_size),
            "replay_buffer_size": int(model.replay_buffer.size())}


def check_replay_buffer(rec: dict, ck_dir: Path) -> str | None:
    """None if the checkpoint's replay buffer is complete (present, of the recorded size), else why not."""
    name = rec.get("replay_buffer")
    if not name:
        return f"{rec['model']}: no replay buffer recorded beside it (an off-policy checkpoint needs one)"
    path = Path(ck_dir) / Path(name).name
    if not path.is_file():
        return f"{path}: missing"
    if rec.get("replay_buffer_bytes") is not None and path.stat().st_size != int(rec["replay_buffer_bytes"]):
        return f"{path}: {path.stat().st_size} bytes, the record says {rec['replay_buffer_bytes']} (incomplete)"
    return None


def _prune_replay_buffers(ck_dir: Path, oldest_kept: int | None) -> None:
    if oldest_kept is None:
        return
    for f in Path(ck_dir).glob(f"step_*{_BUFFER_SUFFIX}"):
        try:
            n = int(f.name[len("step_"):len("step_") + 10])
        except ValueError:
            continue
        if n < oldest_kept:
            f.unlink(missing_ok=True)


def _best_files(best_dir: Path) -> list[tuple[int, Path]]:
    out = []
    if best_dir.is_dir():
        for f in best_dir.glob("step_*.json"):
            try:
                out.append((int(f.stem.split("_")[1]), f))
            except (IndexError, ValueError):
                continue
    return sorted(out)


def _remove_best(best_dir: Path, n: int) -> None:
    base = best_dir / f"step_{n:010d}"
    for suffix in (".json", ".zip", ".vecnormalize.pkl"):
        try:
            Path(str(base) + suffix).unlink()
        except FileNotFoundError:
            pass


def _prune_best(best_dir: Path, oldest_checkpoint: int | None) -> None:
    """Keep the newest best <= the oldest kept checkpoint (a fallback may resume there) and all later."""
    if oldest_checkpoint is None:
        return
    files = _best_files(best_dir)
    covered = [n for n, _ in files if n <= oldest_checkpoint]
    for n in covered[:-1]:
        _remove_best(best_dir, n)


def _restore_best(best_dir: Path, upto: int) -> tuple[float, int | None]:
    """Cut the best model back to the evaluations up to step ``upto``; returns (best reward, its step)."""
    files = _best_files(best_dir)
    for n, _ in files:
        if n > upto:
            _remove_best(best_dir, n)
    for n, f in reversed([x for x in files if x[0] <= upto]):
        try:
            rec = read_json_record(f, "")
            src = best_dir / f"step_{n:010d}.zip"
            if not src.is_file():
                raise RecordError(f"{src}: missing")
        except RecordError:
            _remove_best(best_dir, n)
            continue
        for a, b in ((src, best_dir / "model.zip"), (stats_path_for(src), stats_path_for(best_dir / "model.zip"))):
            if a.is_file():
                tmp = b.with_name(f".{b.name}.tmp{os.getpid()}")
                shutil.copyfile(a, tmp)
                os.replace(tmp, b)
        write_json_atomic(best_dir / "best.json", {"num_timesteps": n, "mean_reward": rec.get("mean_reward"),
                                                   "model": "model.zip"})
        return float(rec.get("mean_reward", -math.inf)), n
    if not files and (best_dir / "model.zip").is_file() and not (best_dir / "best.json").exists():
        return -math.inf, None  # a run from before best/ kept its history: leave its best model alone
    for name in ("model.zip", "model.vecnormalize.pkl", "best.json"):
        try:
            (best_dir / name).unlink()
        except FileNotFoundError:
            pass
    return -math.inf, None


# ---------------------------------------------------------------------------- signals
class _SignalTrap:
    """SIGTERM / SIGINT -> ``state["signal"]`` (checkpoint at the end of the rollout); the second
    signal restores the previous handler and re-raises it (stop at once)."""

    def __init__(self, state: dict) -> None:
        self.state = state
        self.old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.state.get("signal") is not None:
            self.restore()
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            os.kill(os.getpid(), signum)
            return
        self.state["signal"] = signum
        _stderr(f"{signal.Signals(signum).name}: finishing the current rollout, then checkpointing "
                "(send it again to stop at once)")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGTERM, signal.SIGINT):
                self.old[s] = signal.signal(s, self._handler)
        return self

    def restore(self) -> None:
        for s, h in self.old.items():
            signal.signal(s, h)
        self.old = {}

    def __exit__(self, *exc):
        self.restore()
        return False


# ---------------------------------------------------------------------------- hyperparameters
def resolve_hyperparams(env_id: str, mode: str, *, algo: str = "ppo", config: str | None = None,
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


def _check_int(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


# ---------------------------------------------------------------------------- training
def train(env_id: str, *, mode: str = "torque", algo: str = "ppo", cost: str | None = None,
          dynamics: str | None = None, timesteps: int | None = None, seed: int = 0, out: str | os.PathLike,
          resume: bool = False, n_envs: int | None = None, config: str | None = None,
          env_overrides: dict | None = None, hyper_overrides: dict | None = None,
          eval_freq: int | None = None, save_freq: int | None = None, save_seconds: float = SAVE_SECONDS,
          n_eval_episodes: int | None = None, transient: float | None = None, progress_bar: bool = False,
          verbose: int = 0, device: str = "cpu", log: Callable[[str], None] | None = None,
          progress: Callable[[int, int], None] | None = None, progress_seconds: float = 2.0,
          noise: str = "white", init_from_demos: str | os.PathLike | None = None,
          demos_dataset: str | None = None, bc_kwargs: dict | None = None) -> TrainResult:
    """Train (or resume) one agent; see the module docstring for the outputs.

    :param env_id: Gymnasium id (``swimenv/Jellyfish-v0`` ...).
    :param mode: ``torque`` | ``servo`` | ``residual`` | ``gait`` (the per-stroke gait interface).
    :param cost, dynamics: env kwargs (None: the entry's / env's default).
    :param timesteps: budget (None: the entry's ``n_timesteps``).
    :param env_overrides: further env kwargs (e.g. ``episode_seconds``).
    :param hyper_overrides: hyperparameter overrides (entry fields or algorithm kwargs).
    :param eval_freq: evaluate every N env steps of the run (None: the entry's; 0: never).
    :param save_freq: checkpoint at the first rollout boundary N env steps after the last (None: the entry's).
    :param save_seconds: ... or this many seconds of wall time after it (default 300).
    :param log: where the one-line notes go (resume source, fallbacks); default stderr.
    :param progress: called as ``progress(num_timesteps, n_timesteps)`` at most every
        ``progress_seconds`` of wall time while learning (progress lines of a caller).
    :param noise: exploration, ``white`` | ``pink`` | ``gsde`` (:mod:`swimenv.rl.noise`; the pair with
        ``algo`` must be supported).
    :param init_from_demos: a Minari datasets folder (``swimenv demos --out``): clone the expert into the
        freshly built torque-mode PPO policy before learning (:func:`swimenv.rl.bc.init_from_demos`: the
        VecNormalize statistics, the actor, the critic, log_std); not on a resume from a checkpoint,
        which holds the cloned-then-tuned policy. Recorded in run.json (``init_from_demos``, ``bc``);
        the cloned policy is saved as ``bc.zip`` in OUT.
    :param demos_dataset: the dataset id, if the folder holds several.
    :param bc_kwargs: behaviour-cloning settings (:func:`swimenv.rl.bc.clone_into`, over ``BC_DEFAULTS``).
    :raises RunExistsError: OUT holds a run and ``resume`` is False.
    :raises RecordError: a record in OUT cannot be read (the message names it and the fix).
    :raises TrainingInterrupted: SIGTERM / SIGINT: checkpointed at the end of the rollout, stopped.
    """
    log = log or _stderr
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import CallbackList, ProgressBarCallback
    from stable_baselines3.common.monitor import ResultsWriter
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    out = Path(out)
    # ---- 1. every argument, before anything is written
    if algo not in ALGOS:
        raise ValueError(f"--algo must be one of {', '.join(ALGOS.names())}, got {algo!r}")
    check_noise(algo, noise)
    if init_from_demos is not None and (algo != "ppo" or mode != "torque"):
        raise ValueError(f"--init-from-demos clones the expert into a torque-mode PPO policy (--algo ppo --mode torque), "
                         f"got --algo {algo} --mode {mode}")
    if init_from_demos is not None and noise != "white":
        raise ValueError(f"--init-from-demos sets the Gaussian policy's log_std: --noise white, got {noise}")
    if init_from_demos is not None:
        from swimenv.rl.bc import find_dataset

        find_dataset(init_from_demos, demos_dataset)  # the folder and the dataset exist (checked again on loading)
    elif demos_dataset is not None or bc_kwargs:
        raise ValueError("--demos-dataset and --bc apply with --init-from-demos only")
    if mode not in MODES:
        raise ValueError(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
    hp = resolve_hyperparams(env_id, mode, algo=algo, config=config, timesteps=timesteps, n_envs=n_envs,
                             overrides=hyper_overrides, cost=cost)
    if hp.n_timesteps < 1:
        raise ValueError(f"--timesteps must be >= 1, got {hp.n_timesteps}")
    _check_int("n_envs", hp.n_envs, 1)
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
    policy_kwargs = hp.resolved_policy_kwargs() or None
    gamma = float(algo_kwargs.get("gamma", 0.99))

    if noise == "gsde" and "sde_sample_freq" not in algo_kwargs:
        log(f"--noise gsde: no sde_sample_freq in the entry {hp.key!r}: SB3's default -1 (resampled once per rollout)")
    run_info = {"env_id": env_id, "algo": algo, "noise": noise, "mode": mode, "seed": int(seed),
                "env_kwargs": env_kwargs,
                "hyperparams": hp.to_json(), "eval_freq": eval_freq, "save_freq": save_freq,
                "save_seconds": save_seconds, "n_eval_episodes": n_eval, "transient": transient}
    if env_id.startswith("swimenv/"):
        from swimenv.envs.core import SwimmerConfig

        run_info["rk4_step"] = SwimmerConfig.rk4_step_of({**hp.env_kwargs, **env_kwargs})  # it trains with

    # ---- 2. what OUT holds (read only)
    run_path, result_path = out / "run.json", out / "result.json"
    cands, notes = checkpoint_candidates(out)
    has_run = run_path.exists() or bool(cands) or bool(notes)
    if has_run and not resume:
        raise RunExistsError(f"{out} already holds a training run; pass --resume to continue it or choose another --out")
    old = None
    if resume and run_path.exists():
        old = read_json_record(run_path, f"restore it, or delete {out} to train from scratch")
        for k in ("env_id", "algo", "mode", "seed"):
            if old.get(k) != run_info[k]:
                raise ValueError(f"--resume: {out} was trained with {k}={old.get(k)!r}, not {run_info[k]!r} "
                                 "(resume with the same arguments, or choose another --out)")
        if old.get("noise", "white") != noise:  # runs from before --noise explored with white noise
            raise ValueError(f"--resume: {out} was trained with noise={old.get('noise', 'white')!r}, not {noise!r} "
                             "(resume with the same arguments, or choose another --out)")
        if _jsonable(old.get("env_kwargs")) != _jsonable(env_kwargs):
            raise ValueError(f"--resume: {out} was trained with env kwargs {old.get('env_kwargs')}, not {env_kwargs}")
    elif resume and cands:
        raise RecordError(f"{run_path}: missing beside the checkpoints in {out / 'checkpoints'}; restore it, "
                          f"or delete {out} to train from scratch")
    if resume and result_path.exists() and (out / "model.zip").is_file():
        try:
            res = read_json_record(result_path, "")
            if int(res["num_timesteps"]) >= hp.n_timesteps:
                res = {k: res[k] for k in TrainResult.__dataclass_fields__ if k in res}
                res.update(out_dir=str(out), model_path=str(out / "model.zip"), already_done=True)
                return TrainResult(**res)
        except (RecordError, KeyError, TypeError, ValueError):
            log(f"{result_path} is unreadable: finishing the run from its last checkpoint")

    # ---- 3. the envs and the model (validates the env kwargs and the hyperparameter values)
    venv = make_venv(env_id, hp.n_envs, seed, env_kwargs)
    venv = wrap_mode(venv, mode, hp.vec_env_wrapper)
    mon = VecMonitor(venv)  # its file is opened once everything has checked out
    eval_venv = VecMonitor(wrap_mode(make_venv(env_id, n_eval, seed + 10_000, env_kwargs), mode, hp.vec_env_wrapper))
    seq_len = hp.noise_seq_len or episode_steps(venv, _core_of_venv(venv)) or 1000
    n_actions = int(np.prod(venv.action_space.shape))
    noise_kw = dict(hp=hp, n_actions=n_actions, n_envs=hp.n_envs, seq_len=seq_len, seed=int(seed))
    algo_kwargs.update(noise_algo_kwargs(algo, noise, **noise_kw))
    off_policy = algo in OFF_POLICY_ALGOS
    ck = None
    model = None
    if resume and cands:
        need_stats = bool(hp.normalize)
        for i, rec in enumerate(cands):
            why = check_checkpoint(rec, need_stats)
            if why is None:
                try:
                    v = mon
                    if need_stats:
                        v = VecNormalize.load(rec["vecnormalize"], mon)
                        v.training = True
                    if off_policy:
                        why = check_replay_buffer(rec, out / "checkpoints")
                        if why is not None:
                            raise _BufferMissing(why)
                    model = Algo.load(rec["model"], env=v, device=device, tensorboard_log=str(out / "tb"),
                                      verbose=verbose)
                    if off_policy:
                        model.load_replay_buffer(str(out / "checkpoints" / Path(rec["replay_buffer"]).name))
                        if "action_noise" in algo_kwargs:  # fresh noise state (not restored, see the docstring)
                            model.action_noise = noise_algo_kwargs(algo, noise, **noise_kw,
                                                                   num_timesteps=int(rec["num_timesteps"]))["action_noise"]
                    apply_policy_noise(model, algo, noise, n_envs=hp.n_envs, seq_len=seq_len, seed=int(seed),
                                       num_timesteps=int(rec["num_timesteps"]))
                    ck = rec
                    break
                except _BufferMissing as exc:
                    why = str(exc)
                except Exception as exc:  # noqa: BLE001 - a damaged archive fails in many ways
                    why = f"{rec['model']}: cannot be loaded ({type(exc).__name__}: {str(exc).splitlines()[0][:120] if str(exc) else ''})"
            nxt = cands[i + 1] if i + 1 < len(cands) else None
            if nxt is not None:
                notes.append(f"checkpoint at {rec['num_timesteps']} steps unusable ({why}); "
                             f"falling back to the older one at {nxt['num_timesteps']} steps")
            else:
                raise RecordError(f"{why}; no other valid checkpoint in {out / 'checkpoints'}: restore it, or delete "
                                  f"{out / 'checkpoints'} to retrain from step 0")
    elif resume and notes:
        raise RecordError(f"{notes[0]}; no valid checkpoint in {out / 'checkpoints'}: restore it, or delete "
                          f"{out / 'checkpoints'} to retrain from step 0")
    if model is None:
        v = VecNormalize(mon, gamma=gamma, **hp.normalize_kwargs) if hp.normalize else mon
        try:
            model = Algo(hp.policy, v, seed=int(seed), tensorboard_log=str(out / "tb"), verbose=verbose,
                         policy_kwargs=policy_kwargs, device=device, **algo_kwargs)
        except (TypeError, ValueError, AssertionError) as exc:
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"bad hyperparameters for {Algo.__name__}: {msg[:300]}") from None
        if off_policy:  # near-zero initial mean action, small sd (swimenv.rl.noise.init_actor)
            init_actor(model, (policy_kwargs or {}).get("log_std_init"))
        apply_policy_noise(model, algo, noise, n_envs=hp.n_envs, seq_len=seq_len, seed=int(seed))
    cloned = _bootstrap_from_demos(model, ck is None, old, run_info, init_from_demos, demos_dataset, bc_kwargs,
                                   env_id, int(seed))
    venv = model.get_env()
    if hp.normalize:
        norm_kw = {k: v for k, v in hp.normalize_kwargs.items() if k not in ("norm_reward", "training")}
        eval_venv = VecNormalize(eval_venv, gamma=gamma, training=False, norm_reward=False, **norm_kw)

    # ---- 4. write: run.json, then the logs cut back to the checkpoint
    for n in notes:
        log(n)
    if resume and old is not None:
        if "rk4_step" in run_info and old.get("rk4_step") != run_info["rk4_step"]:
            # the env's default integrator step changed (servo: 1 ms -> 0.25 ms); keep the history
            changes = list(old.get("rk4_step_changes", []))
            changes.append({"at_timesteps": ck["num_timesteps"] if ck else 0, "from": old.get("rk4_step"),
                            "to": run_info["rk4_step"]})
            run_info["rk4_step_changes"] = changes
            warnings.warn(f"--resume: {out} was trained with RK4 step {old.get('rk4_step') or 'unrecorded'}, "
                          f"continues with {run_info['rk4_step']:.3g} s", stacklevel=2)
        elif old.get("rk4_step_changes"):
            run_info["rk4_step_changes"] = old["rk4_step_changes"]
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run_path, run_info)
    if cloned:  # the cloned policy before fine-tuning (swimenv evaluate --policy OUT/bc.zip)
        save_pair(model, model.get_vec_normalize_env(), out / "bc.zip")
    mon_dir = out / "monitor"
    wall_before, best, best_at = 0.0, -math.inf, None
    if ck is not None:
        S = int(ck["num_timesteps"])
        log(f"resuming {out} from the checkpoint at {S} steps ({Path(ck['model']).name})")
        wall_before = float(ck.get("wall_seconds") or 0.0)
        if "monitor" in ck:
            trim_monitors(mon_dir, ck.get("monitor"))
        truncate_csv(out / "eval.csv", S)
        best, best_at = _restore_best(out / "best", S)
        if best == -math.inf and ck.get("best_mean_reward") is not None and (out / "best" / "model.zip").is_file():
            best = float(ck["best_mean_reward"])  # a run from before best/ kept its history
        next_eval = (S // eval_freq + 1) * eval_freq if eval_freq > 0 else 0
    else:
        S = 0
        if resume and has_run:
            log(f"{out} has no checkpoint yet (stopped before its first one): training from step 0")
        elif resume:
            log(f"{out}: nothing to resume, starting a new run")
        for p in (out / "eval.csv", result_path, out / "model.zip", out / "model.vecnormalize.pkl"):
            if p.exists():
                p.unlink()
        for d in (mon_dir, out / "best", out / "tb"):
            if d.is_dir():
                shutil.rmtree(d)
        next_eval = eval_freq
    mon_dir.mkdir(exist_ok=True)
    k = max([i for i, _ in monitor_files(mon_dir)], default=-1) + 1
    env_spec = getattr(mon.venv, "spec", None)
    mon.results_writer = ResultsWriter(str(mon_dir / f"{k}"), header={"t_start": mon.t_start,
                                       "env_id": str(getattr(env_spec, "id", env_id))})

    # ---- 5. learn
    run_state = {"t0": time.perf_counter(), "wall_before": wall_before,
                 "best_mean_reward": None if best == -math.inf else best, "best_timesteps": best_at,
                 "next_eval": next_eval, "monitor": mon, "signal": None,
                 "evaluations": int(ck.get("evaluations") or 0) if ck else 0}
    Ckpt, SaveBest, PhysEval = _callbacks()
    ckpt = Ckpt(out, save_freq, save_seconds, run_state)
    core = _core_of_venv(eval_venv)
    n_joints = int(core.n - 1) if core is not None else int(eval_venv.observation_space.shape[0])
    ev = PhysEval(eval_venv, every=eval_freq, n_eval_episodes=n_eval,
                  callback_on_new_best=SaveBest(out, run_state), deterministic=True, verbose=0,
                  best_model_save_path=None, log_path=None, csv_path=out / "eval.csv", run_state=run_state,
                  target_speed=float(core.cfg.target_speed) if core is not None else float("nan"),
                  dt=float(core.dt) if core is not None else 1.0, transient=transient, n_joints=n_joints)
    ev.best_mean_reward = best
    cbs = [ckpt, ev]
    if progress is not None:
        cbs.append(_progress_callback(progress, hp.n_timesteps, progress_seconds))
    if progress_bar:
        cbs.append(ProgressBarCallback())
    start_steps = int(model.num_timesteps)
    remaining = hp.n_timesteps - start_steps
    t0 = time.perf_counter()
    run_state["t0"] = t0
    try:
        with _SignalTrap(run_state):
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=CallbackList(cbs), reset_num_timesteps=ck is None,
                            tb_log_name=algo, progress_bar=False)
    except BaseException:
        mon.results_writer.close()
        raise
    seconds = time.perf_counter() - t0
    if remaining > 0:  # (else the checkpoint resumed from is the final one)
        ckpt.save()
    vn = model.get_vec_normalize_env()
    final = out / "model.zip"
    save_pair(model, vn, final)
    session = int(model.num_timesteps) - start_steps
    res = TrainResult(out_dir=str(out), model_path=str(final), num_timesteps=int(model.num_timesteps),
                      session_timesteps=session, seconds=seconds, total_seconds=wall_before + seconds,
                      steps_per_second=session / seconds if seconds > 0 and session > 0 else float("nan"),
                      resumed=ck is not None)
    write_json_atomic(result_path, {**asdict(res), "out_dir": ".", "model_path": final.name})  # relative paths
    mon.results_writer.close()
    venv.close()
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


def _progress_callback(fn: Callable[[int, int], None], total: int, every: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._last = -math.inf

        def _on_step(self) -> bool:
            now = time.perf_counter()
            if now - self._last >= every:
                self._last = now
                fn(int(self.num_timesteps), int(total))
            return True

    return Progress()


def _core_of_venv(venv):
    try:
        from swimenv.expert import _core_of

        return _core_of(venv)
    except Exception:  # noqa: BLE001
        return None
