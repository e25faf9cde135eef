"""Train an SB3 agent (PPO) on a swimmer env: resumable, checkpointed atomically, evaluated in SI units.

``train(env_id, mode=..., ...)`` (and ``swimenv train``) builds

    native vector env (gymnasium.make_vec, vector_entry_point)  -> SB3 VecEnv adapter
      -> [residual mode: ResidualVecEnv, expert + bounded correction]  -> VecMonitor  -> VecNormalize

trains with the hyperparameters of ``baselines/<algo>.yml`` (rl-zoo format, entry ``<id>:<mode>``
or ``<id>``, see :mod:`swimenv.rl.config`), and writes into ``OUT``::

    run.json                      what was trained: env id, env kwargs, mode, seed, hyperparameters
    checkpoints/latest.json       -> the last checkpoint (written last, atomically)
    checkpoints/step_<N>.zip      model            } saved side by side, each through a temporary
    checkpoints/step_<N>.vecnormalize.pkl  stats    } file and os.replace (the two newest are kept)
    best/model.zip (+ .vecnormalize.pkl)    best deterministic evaluation so far
    model.zip (+ .vecnormalize.pkl)         the final model (at the end of the budget)
    eval.csv                      learning curve: reward and physical metrics of each evaluation
    monitor/<k>.monitor.csv       training episodes (one file per session)
    tb/                           TensorBoard logs (continued on resume)
    result.json                   written when the budget is reached: steps, wall time, steps/s

A run killed at any point leaves ``checkpoints/latest.json`` pointing at a complete checkpoint,
and logs that are flushed after every line. ``resume=True`` continues from it (same TensorBoard
run, same eval.csv, remaining budget only); a finished run is not retrained.

torch runs with one thread (``torch.set_num_threads(1)``); set ``OPENBLAS_NUM_THREADS=1`` before
numpy is imported (the ``swimenv train`` command does).
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import os
import pickle
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swimenv.rl.config import Hyperparams, load_hyperparams
from swimenv.rl.evaluate import _jsonable, episode_metrics, summarize, write_json_atomic

__all__ = [
    "ALGOS",
    "MODES",
    "RunExistsError",
    "TrainResult",
    "latest_checkpoint",
    "make_venv",
    "train",
    "wrap_mode",
]

MODES = ("torque", "servo", "residual")
KEEP_CHECKPOINTS = 2
EVAL_CSV_FIELDS = ("timesteps", "wall_seconds", "mean_reward", "std_reward", "mean_cost", "v_x", "abs_v_y",
                   "positive_power", "gait_frequency", "success_rate", "diverged_rate")


class _LazyAlgos(dict):
    def __missing__(self, key):
        if key == "ppo":
            from stable_baselines3 import PPO

            self[key] = PPO
            return PPO
        raise KeyError(f"unknown algorithm {key!r} (supported: ppo)")


ALGOS: dict[str, Any] = _LazyAlgos()


class RunExistsError(ValueError):
    """OUT already holds a run and --resume was not given."""


@dataclass(frozen=True)
class TrainResult:
    """What a training call did.

    :ivar out_dir: the run directory. :ivar model_path: the final model (.zip).
    :ivar num_timesteps: env steps trained in total. :ivar session_timesteps: in this call.
    :ivar seconds: wall time of this call's learning. :ivar total_seconds: over all sessions.
    :ivar steps_per_second: session_timesteps / seconds. :ivar resumed: continued a checkpoint.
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


# ---------------------------------------------------------------------------- environments
def make_venv(env_id: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    """An SB3 VecEnv of ``n_envs`` bodies: for swimenv ids the native batched vector env through
    :func:`swimenv.rl.vec_adapter.make_sb3_vec_env` (one batched call steps all bodies); for other
    Gymnasium ids (stand-ins in tests) SB3's DummyVecEnv of single envs."""
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)

    env_kwargs = dict(env_kwargs or {})
    n_envs = int(n_envs)
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if env_id.startswith("swimenv/"):
        from swimenv.rl.vec_adapter import make_sb3_vec_env

        venv = make_sb3_vec_env(env_id, num_envs=n_envs, seed=None, **env_kwargs)
    else:
        from stable_baselines3.common.vec_env import DummyVecEnv

        venv = DummyVecEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(n_envs)])
    venv.seed(int(seed))
    return venv


def _import_dotted(name: str):
    mod, _, attr = name.rpartition(".")
    if not mod:
        raise ValueError(f"wrapper {name!r} must be a dotted 'module.Class' name")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import wrapper {name!r}: {exc}") from None


def wrap_mode(venv, mode: str, wrappers=()):
    """Apply the entry's ``vec_env_wrapper`` list (residual mode: ResidualVecEnv, added if missing)."""
    specs = [tuple(w) for w in (wrappers or [])]
    if mode == "residual" and not any(name.endswith("ResidualVecEnv") for name, _ in specs):
        specs.append(("swimenv.rl.residual.ResidualVecEnv", {}))
    for name, kw in specs:
        cls = _import_dotted(name)
        venv = cls.from_venv(venv, **kw) if hasattr(cls, "from_venv") else cls(venv, **kw)
    return venv


def mode_env_kwargs(mode: str) -> dict:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    return {"action_mode": "servo" if mode == "servo" else "torque"}


# ---------------------------------------------------------------------------- atomic saving
def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def save_model_atomic(model, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as fh:
        model.save(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def save_vecnormalize_atomic(vecnorm, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as fh:
        pickle.dump(vecnorm, fh)  # exactly what VecNormalize.save does (the wrapped venv is dropped)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def stats_path_for(model_path: Path) -> Path:
    return model_path.with_name(model_path.name[: -len(".zip")] + ".vecnormalize.pkl")


def save_pair(model, vecnorm, model_path: Path) -> None:
    """Model and its normalization statistics side by side (stats first: the model marks completion)."""
    if vecnorm is not None:
        save_vecnormalize_atomic(vecnorm, stats_path_for(model_path))
    save_model_atomic(model, model_path)


def latest_checkpoint(out: str | os.PathLike) -> dict | None:
    """The record of the last complete checkpoint of a run (absolute paths), or None."""
    p = Path(out) / "checkpoints" / "latest.json"
    try:
        with open(p) as fh:
            rec = json.load(fh)
    except (OSError, json.JSONDecodeError):
        return None
    base = Path(out) / "checkpoints"
    rec["model"] = str(base / rec["model"])
    rec["vecnormalize"] = str(base / rec["vecnormalize"]) if rec.get("vecnormalize") else None
    if not Path(rec["model"]).is_file():
        return None
    return rec


# ---------------------------------------------------------------------------- callbacks
def _callbacks():
    """Callback classes (defined lazily: they subclass SB3's)."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class AtomicCheckpointCallback(BaseCallback):
        """CheckpointCallback with atomic writes, VecNormalize stats side by side, and a pointer file."""

        def __init__(self, out: Path, save_freq: int, run_state: dict, keep: int = KEEP_CHECKPOINTS):
            super().__init__()
            self.dir = out / "checkpoints"
            self.save_freq = max(1, int(save_freq))
            self.keep = keep
            self.run_state = run_state
            self._last = None

        def _on_training_start(self) -> None:
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last >= self.save_freq:
                self.save()
            return True

        def save(self) -> None:
            self.dir.mkdir(parents=True, exist_ok=True)
            n = int(self.num_timesteps)
            mp = self.dir / f"step_{n:010d}.zip"
            vn = self.model.get_vec_normalize_env()
            save_pair(self.model, vn, mp)
            rec = {"num_timesteps": n, "model": mp.name, "vecnormalize": stats_path_for(mp).name if vn else None,
                   "best_mean_reward": self.run_state.get("best_mean_reward"),
                   "wall_seconds": self.run_state["wall_before"] + (time.perf_counter() - self.run_state["t0"]),
                   "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S")}
            write_json_atomic(self.dir / "latest.json", rec)
            self._last = n
            # drop old checkpoints (never the one latest.json points at)
            olds = sorted(self.dir.glob("step_*.zip"))[: -self.keep]
            for f in olds:
                for g in (f, stats_path_for(f)):
                    try:
                        g.unlink()
                    except FileNotFoundError:
                        pass

    class SaveBestCallback(BaseCallback):
        """Called by EvalCallback on a new best: save model + stats atomically into OUT/best."""

        def __init__(self, out: Path, run_state: dict):
            super().__init__()
            self.path = out / "best" / "model.zip"
            self.run_state = run_state

        def _on_step(self) -> bool:
            save_pair(self.model, self.model.get_vec_normalize_env(), self.path)
            self.run_state["best_mean_reward"] = float(self.parent.best_mean_reward)
            return True

    class PhysicsEvalCallback(EvalCallback):
        """EvalCallback that also records the physical metrics of each evaluation (eval.csv, TensorBoard)."""

        def __init__(self, *args, csv_path: Path, run_state: dict, target_speed: float, dt: float,
                     transient: float, n_joints: int, **kwargs):
            super().__init__(*args, **kwargs)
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
                self._eps.append(episode_metrics(tr, self.dt, self.target_speed, self.transient))
                del self._buf[i]

        def _on_step(self) -> bool:
            evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if evaluating:
                self._buf, self._eps = {}, []
            cont = super()._on_step()
            if evaluating:
                s = summarize(self._eps) if self._eps else {}
                rew = [e.episode_reward for e in self._eps] or [self.last_mean_reward]
                row = {"timesteps": int(self.num_timesteps),
                       "wall_seconds": self.run_state["wall_before"] + (time.perf_counter() - self.run_state["t0"]),
                       "mean_reward": float(np.mean(rew)), "std_reward": float(np.std(rew))}
                for k in EVAL_CSV_FIELDS[4:]:
                    row[k] = s.get(k)
                append_csv(self.csv_path, row)
                for k in ("mean_cost", "v_x", "positive_power", "gait_frequency", "success_rate"):
                    if s.get(k) is not None:
                        self.logger.record(f"eval/{k}", s[k])
                self.logger.dump(self.num_timesteps)
            return cont

    return AtomicCheckpointCallback, SaveBestCallback, PhysicsEvalCallback


def append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=EVAL_CSV_FIELDS)
        if new:
            w.writeheader()
        w.writerow({k: ("" if row.get(k) is None else row[k]) for k in EVAL_CSV_FIELDS})
        fh.flush()
        os.fsync(fh.fileno())


def _truncate_csv(path: Path, max_timesteps: int) -> None:
    """Drop learning-curve rows written after the checkpoint we resume from."""
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    keep = [r for r in rows if r.get("timesteps") and int(float(r["timesteps"])) <= max_timesteps]
    if len(keep) == len(rows):
        return
    tmp = _tmp(path)
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=EVAL_CSV_FIELDS)
        w.writeheader()
        for r in keep:
            w.writerow({k: r.get(k, "") for k in EVAL_CSV_FIELDS})
    os.replace(tmp, path)


# ---------------------------------------------------------------------------- training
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


def train(env_id: str, *, mode: str = "torque", algo: str = "ppo", cost: str | None = None,
          dynamics: str | None = None, timesteps: int | None = None, seed: int = 0, out: str | os.PathLike,
          resume: bool = False, n_envs: int | None = None, config: str | None = None,
          env_overrides: dict | None = None, hyper_overrides: dict | None = None,
          eval_freq: int | None = None, save_freq: int | None = None, n_eval_episodes: int | None = None,
          transient: float | None = None, progress_bar: bool = False, verbose: int = 0,
          device: str = "cpu") -> TrainResult:
    """Train (or resume) one agent; see the module docstring for the outputs.

    :param env_id: Gymnasium id (``swimenv/Jellyfish-v0`` ...).
    :param mode: ``torque`` | ``servo`` | ``residual``.
    :param cost, dynamics: env kwargs (None: the entry's / env's default).
    :param timesteps: budget (None: the entry's ``n_timesteps``).
    :param env_overrides: further env kwargs (e.g. ``episode_seconds``).
    :param hyper_overrides: hyperparameter overrides (entry fields or algorithm kwargs).
    :param eval_freq, save_freq: in env steps (None: the entry's).
    """
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import CallbackList, ProgressBarCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    out = Path(out)
    if algo not in ("ppo",):
        raise ValueError(f"--algo must be ppo, got {algo!r}")
    hp = resolve_hyperparams(env_id, mode, algo=algo, config=config, timesteps=timesteps, n_envs=n_envs,
                             overrides=hyper_overrides, cost=cost)
    if hp.n_timesteps < 1:
        raise ValueError(f"--timesteps must be >= 1, got {hp.n_timesteps}")
    env_kwargs = {**hp.env_kwargs, **mode_env_kwargs(mode)}
    if cost is not None:
        env_kwargs["cost"] = cost
    if dynamics is not None:
        env_kwargs["dynamics"] = dynamics
    env_kwargs.update(env_overrides or {})
    if not env_id.startswith("swimenv/"):  # stand-in envs (tests of the plumbing) take no swimmer kwargs
        env_kwargs = dict(env_overrides or {})
    eval_freq = int(eval_freq if eval_freq is not None else hp.eval_freq)
    save_freq = int(save_freq if save_freq is not None else hp.save_freq)
    n_eval = int(n_eval_episodes if n_eval_episodes is not None else hp.n_eval_episodes)
    from swimenv.rl.evaluate import TRANSIENT_SECONDS

    transient = TRANSIENT_SECONDS if transient is None else float(transient)

    run_info = {"env_id": env_id, "algo": algo, "mode": mode, "seed": int(seed), "env_kwargs": env_kwargs,
                "hyperparams": hp.to_json(), "eval_freq": eval_freq, "save_freq": save_freq,
                "n_eval_episodes": n_eval, "transient": transient}
    if env_id.startswith("swimenv/"):
        from swimenv.envs.core import SwimmerConfig

        run_info["rk4_step"] = SwimmerConfig.rk4_step_of({**hp.env_kwargs, **env_kwargs})  # it trains with
    ck = latest_checkpoint(out)
    result_path = out / "result.json"
    if (ck is not None or (out / "run.json").exists()) and not resume:
        raise RunExistsError(f"{out} already holds a training run; pass --resume to continue it or choose another --out")
    if resume and (out / "run.json").exists():
        with open(out / "run.json") as fh:
            old = json.load(fh)
        for k in ("env_id", "algo", "mode", "seed"):
            if old.get(k) != run_info[k]:
                raise ValueError(f"--resume: {out} was trained with {k}={old.get(k)!r}, not {run_info[k]!r}")
        if _jsonable(old.get("env_kwargs")) != _jsonable(env_kwargs):
            raise ValueError(f"--resume: {out} was trained with env kwargs {old.get('env_kwargs')}, not {env_kwargs}")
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
    if resume and ck is not None and ck["num_timesteps"] >= hp.n_timesteps and (out / "model.zip").is_file():
        with open(result_path) as fh:
            res = json.load(fh)
        return TrainResult(**{**res, "already_done": True})
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "run.json", run_info)

    # ---- envs
    venv = make_venv(env_id, hp.n_envs, seed, env_kwargs)
    venv = wrap_mode(venv, mode, hp.vec_env_wrapper)
    mon_dir = out / "monitor"
    mon_dir.mkdir(exist_ok=True)
    k = len(list(mon_dir.glob("*.monitor.csv")))
    venv = VecMonitor(venv, filename=str(mon_dir / f"{k}"))
    eval_venv = VecMonitor(wrap_mode(make_venv(env_id, n_eval, seed + 10_000, env_kwargs), mode, hp.vec_env_wrapper))
    Algo = ALGOS[algo]
    algo_kwargs = hp.resolved_algo_kwargs()
    gamma = float(algo_kwargs.get("gamma", 0.99))
    resumed = False
    wall_before = 0.0
    best = -math.inf
    if resume and ck is not None:
        if hp.normalize:
            if not ck.get("vecnormalize"):
                raise ValueError(f"checkpoint {ck['model']} has no normalization statistics")
            venv = VecNormalize.load(ck["vecnormalize"], venv)
            venv.training = True
        model = Algo.load(ck["model"], env=venv, device=device, tensorboard_log=str(out / "tb"),
                          verbose=verbose)
        resumed = True
        wall_before = float(ck.get("wall_seconds") or 0.0)
        if ck.get("best_mean_reward") is not None:
            best = float(ck["best_mean_reward"])
        _truncate_csv(out / "eval.csv", int(ck["num_timesteps"]))
    else:
        if hp.normalize:
            venv = VecNormalize(venv, gamma=gamma, **hp.normalize_kwargs)
        model = Algo(hp.policy, venv, seed=int(seed), tensorboard_log=str(out / "tb"), verbose=verbose,
                     policy_kwargs=hp.resolved_policy_kwargs() or None, device=device, **algo_kwargs)
        if (out / "eval.csv").exists():
            (out / "eval.csv").unlink()
    if hp.normalize:
        norm_kw = {k: v for k, v in hp.normalize_kwargs.items() if k not in ("norm_reward", "training")}
        eval_venv = VecNormalize(eval_venv, gamma=gamma, training=False, norm_reward=False, **norm_kw)

    # ---- callbacks
    run_state = {"t0": time.perf_counter(), "wall_before": wall_before, "best_mean_reward": None if best == -math.inf else best}
    Ckpt, SaveBest, PhysEval = _callbacks()
    ckpt = Ckpt(out, save_freq, run_state)
    core = _core_of_venv(eval_venv)
    n_joints = int(core.n - 1) if core is not None else int(eval_venv.observation_space.shape[0])
    ev = PhysEval(eval_venv, n_eval_episodes=n_eval, eval_freq=max(1, eval_freq // hp.n_envs),
                  callback_on_new_best=SaveBest(out, run_state), deterministic=True, verbose=0,
                  best_model_save_path=None, log_path=None, csv_path=out / "eval.csv", run_state=run_state,
                  target_speed=float(core.cfg.target_speed) if core is not None else float("nan"),
                  dt=float(core.dt) if core is not None else 1.0, transient=transient, n_joints=n_joints)
    ev.best_mean_reward = best
    cbs = [ckpt, ev]
    if progress_bar:
        cbs.append(ProgressBarCallback())
    start_steps = int(model.num_timesteps)
    remaining = hp.n_timesteps - start_steps
    t0 = time.perf_counter()
    run_state["t0"] = t0
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(cbs), reset_num_timesteps=not resumed,
                        tb_log_name=algo, progress_bar=False)
    except KeyboardInterrupt:
        ckpt.save()
        raise
    seconds = time.perf_counter() - t0
    ckpt.save()
    vn = model.get_vec_normalize_env()
    final = out / "model.zip"
    save_pair(model, vn, final)
    session = int(model.num_timesteps) - start_steps
    res = TrainResult(out_dir=str(out), model_path=str(final), num_timesteps=int(model.num_timesteps),
                      session_timesteps=session, seconds=seconds, total_seconds=wall_before + seconds,
                      steps_per_second=session / seconds if seconds > 0 else float("nan"), resumed=resumed)
    write_json_atomic(result_path, asdict(res))
    venv.close()
    eval_venv.close()
    return res


def _core_of_venv(venv):
    try:
        from swimenv.expert import _core_of

        return _core_of(venv)
    except Exception:  # noqa: BLE001
        return None
