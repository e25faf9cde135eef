"""The callbacks of a training run (:func:`swimenv.rl.train.train`), and its signal handling.

* ``RolloutCheckpointCallback``: checkpoints between rollouts (after a rollout's update, before the
  next rollout), by env steps, by wall time, or on a signal; atomically, with a per-checkpoint record
  (:mod:`swimenv.rl.records`) and, for an off-policy algorithm, the replay buffer
  (:mod:`swimenv.rl.resume`); keeps the newest ``KEEP_CHECKPOINTS``.
* ``SaveBestCallback``: the best evaluation's model and statistics into ``OUT/best``.
* ``PhysicsEvalCallback``: SB3's ``EvalCallback`` on the run's step schedule (every ``every`` env
  steps of the run, counted across sessions), writing the physical metrics of each evaluation
  (eval.csv, TensorBoard).
* :func:`progress_callback`: a caller's progress function, at most every ``every`` seconds.
* :class:`SignalTrap`: SIGTERM / SIGINT -> checkpoint at the end of the rollout, then
  :class:`TrainingInterrupted`; a second signal stops at once.

The SB3 subclasses are defined on first use (:func:`callback_classes`): importing this module does
not import torch.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swimenv.rl.evaluate import episode_metrics, gait_phasors, summarize
from swimenv.rl.records import (
    EVAL_CSV_FIELDS,
    KEEP_CHECKPOINTS,
    append_csv,
    checkpoint_record_path,
    core_of_venv,
    prune_checkpoints,
    save_pair,
    stats_path_for,
    write_json_atomic,
)
from swimenv.rl.resume import prune_best, prune_replay_buffers, save_replay_buffer

__all__ = ["SignalTrap", "TrainingInterrupted", "callback_classes", "progress_callback", "stderr_line"]


def stderr_line(msg: str) -> None:
    """One note of ``swimenv train`` on stderr (the default ``log`` of a training)."""
    print(f"swimenv train: {msg}", file=sys.stderr, flush=True)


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


# ---------------------------------------------------------------------------- SB3 callbacks
def callback_classes():
    """The callback classes ``(RolloutCheckpointCallback, SaveBestCallback, PhysicsEvalCallback)``,
    defined on first use (they subclass SB3's, which imports torch)."""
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
            buf = save_replay_buffer(self.model, self.dir / f"step_{n:010d}.replay_buffer.pkl")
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
            prune_replay_buffers(self.dir, oldest)
            prune_best(self.out / "best", oldest)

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
                tr["amplitude_exceeded"] = bool(info.get("amplitude_exceeded", False))
                if "action" in tr:
                    tr["phasor"] = gait_phasors(core_of_venv(self.eval_env), tr.pop("action"))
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



def progress_callback(fn: Callable[[int, int], None], total: int, every: float):
    """An SB3 callback calling ``fn(num_timesteps, total)`` at most every ``every`` seconds of wall time.

    :param fn: the caller's progress function. :param total: the run's budget. :param every: seconds.
    """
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


# ---------------------------------------------------------------------------- signals
class SignalTrap:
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
        stderr_line(f"{signal.Signals(signum).name}: finishing the current rollout, then checkpointing "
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
