"""Hyperparameter search with Optuna through rl-baselines3-zoo's optimiser (issue 13).

``swimenv tune`` is a thin layer over :class:`rl_zoo3.exp_manager.ExperimentManager` with
``optimize_hyperparameters=True``: rl-zoo's samplers (TPE by default), pruners (median on the
evaluation reward), its trial objective, its ``TrialEvalCallback`` and its Optuna storage handling
(any SQLAlchemy URL, or a ``.log`` path for Optuna's JournalStorage) are used as they are, so many
workers on many machines share one study by pointing at the same storage and study name.

What this layer adds, and why:

* **The entry.** rl-zoo keys its YAML by env id; ours is keyed ``id:mode:cost`` / ``id:mode`` /
  ``id`` (:func:`swimenv.rl.config.load_hyperparams`). The resolved entry of ``baselines/<algo>.yml``
  is written under the plain id into a small YAML in the run folder, with the mode's and cost's
  env kwargs, and rl-zoo reads that.
* **Two changes to rl-zoo's PPO search space** (a wrapper around its sampler; the sampled values
  and their names are rl-zoo's):
  - ``log_std_init`` of the entry is kept (rl-zoo's sampler replaces ``policy_kwargs`` whole):
    larger initial action noise spins the light links past 300 rad/s and kills every episode
    (``baselines/README.md``), so a trial without it measures nothing;
  - ``batch_size`` is kept in [64, rollout size ``n_steps x n_envs``]: SB3 truncates the last
    minibatch above the rollout, and rl-zoo's lower end (4) with its 20 epochs makes one trial of
    16k steps run for over 10 minutes here (an early `swimenv tune` run stalled on it).
* **The best trial as an entry** in our format (``<id>:<mode>:<cost>``, with ``policy_kwargs`` as a
  Python-expression string), ready for ``swimenv train --config FILE``.

Residual mode is refused: its expert wrapper needs the native vector env, and rl-zoo builds its
own ``DummyVecEnv`` of single envs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from swimenv.rl.config import default_config_path
from swimenv.rl.registry import TUNE_MODES

__all__ = ["TuneResult", "tune", "best_entry", "prepare_study", "train_command", "TUNE_MODES", "TUNE_BOUNDS"]

MIN_BATCH = 64  # smallest PPO minibatch a trial may use (module docstring)
WORKER_ID = f"{socket.gethostname()}:{os.getpid()}"
SQLITE_TIMEOUT = 60  # s that an SQLite worker waits for another's lock (_storage_url)
# Size bounds (stated in `swimenv tune --help`): trials, steps per trial and the DummyVecEnv of
# single envs that rl-zoo builds keep one worker within memory and a known time.
TUNE_BOUNDS = {"trials": (1, 1000), "timesteps": (1, 10_000_000), "n_jobs": (1, 8), "n_evaluations": (1, 100),
               "eval_episodes": (1, 100), "n_startup_trials": (0, 1000), "n_envs": (1, 64)}


@dataclass(frozen=True)
class TuneResult:
    """What a tuning worker leaves behind.

    :ivar study_name: the Optuna study (shared by all workers on the storage).
    :ivar storage: the storage URL (or JournalStorage path).
    :ivar n_trials: trials in the study when this worker finished (all workers').
    :ivar n_complete: of which complete (not pruned, not failed).
    :ivar best_number: the best trial's number; :ivar best_value: its last evaluation reward.
    :ivar entry_key: the key of the written entry, ``<id>:<mode>:<cost>``.
    :ivar entry: the best trial as a YAML entry (our rl-zoo format).
    :ivar config_out: where the entry was written (relative to the working directory).
    """

    study_name: str
    storage: str
    n_trials: int
    n_complete: int
    best_number: int | None
    best_value: float | None
    entry_key: str
    entry: dict = field(default_factory=dict)
    config_out: str | None = None


def _raw_entry(config: Path, env_id: str, mode: str, cost: str | None) -> tuple[str, dict]:
    """The raw YAML entry (anchors merged) that :func:`load_hyperparams` would use."""
    try:
        with open(config) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as exc:
        raise ValueError(f"{config}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{config}: not a text (YAML) file") from None
    if not isinstance(data, dict):
        raise ValueError(f"{config}: not an rl-zoo hyperparameter file (expected a mapping of env ids)")
    keys = ([f"{env_id}:{mode}:{cost}"] if cost else []) + [f"{env_id}:{mode}", env_id]
    for key in keys:
        if key in data:
            if not isinstance(data[key], dict):
                raise ValueError(f"{config}: entry {key!r} is not a mapping of hyperparameters")
            return key, dict(data[key])
    raise ValueError(f"{config} has no entry for {env_id} (looked up {', '.join(keys)})")


def _pk_string(policy_kwargs: dict) -> str:
    """policy_kwargs as the Python-expression string of our YAML files (``nn.Tanh`` names)."""
    def fmt(v):
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={fmt(x)}" for k, x in v.items()) + ")"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        if isinstance(v, type):
            return f"nn.{v.__name__}"
        return repr(v)
    return fmt(policy_kwargs)


def _base_log_std(raw: dict) -> float | None:
    pk = raw.get("policy_kwargs")
    if isinstance(pk, str):
        m = re.search(r"log_std_init\s*=\s*([-+0-9.eE]+)", pk)
        return float(m.group(1)) if m else None
    if isinstance(pk, dict) and "log_std_init" in pk:
        return float(pk["log_std_init"])
    return None


def _adjust(sampled: dict, log_std: float | None, n_envs: int) -> dict:
    """The two documented changes to rl-zoo's sampled PPO hyperparameters (module docstring)."""
    out = dict(sampled)
    if log_std is not None:
        out["policy_kwargs"] = {"log_std_init": log_std, **dict(out.get("policy_kwargs") or {})}
    if "batch_size" in out and "n_steps" in out:
        out["batch_size"] = int(min(max(out["batch_size"], MIN_BATCH), out["n_steps"] * n_envs))
    return out


def best_entry(study, algo: str, raw: dict, n_envs: int) -> dict:
    """The best trial of ``study`` as an entry: the base entry updated with the trial's
    hyperparameters (rl-zoo's converter of the sampled values, then :func:`_adjust`)."""
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER

    params = HYPERPARAMS_CONVERTER[algo](dict(study.best_trial.params))
    params = _adjust(params, _base_log_std(raw), n_envs)
    entry = dict(raw)
    for k, v in params.items():
        entry[k] = _pk_string(v) if k == "policy_kwargs" else (float(v) if isinstance(v, float) else v)
    return entry


@contextlib.contextmanager
def _patched_sampler(algo: str, log_std: float | None, n_envs: int):
    from rl_zoo3 import exp_manager

    original = exp_manager.HYPERPARAMS_SAMPLER[algo]

    def sampler(trial, n_actions, n_envs_, additional_args):
        trial.set_user_attr("worker", WORKER_ID)  # which worker (host:pid) ran the trial
        return _adjust(original(trial, n_actions, n_envs_, additional_args), log_std, n_envs)

    exp_manager.HYPERPARAMS_SAMPLER[algo] = sampler
    try:
        yield
    finally:
        exp_manager.HYPERPARAMS_SAMPLER[algo] = original


def _storage_url(storage: str) -> str:
    """rl-zoo takes SQLAlchemy URLs and JournalStorage paths ending in ``.log``.

    The URL's scheme must name an SQLAlchemy dialect that is installed (``bogus://x`` raised
    SQLAlchemy's NoSuchModuleError from inside rl-zoo after the env was built). An SQLite URL gets a
    60 s lock timeout (``?timeout=60``, pysqlite's connect argument) unless it sets one: workers that
    share the file wait for each other's writes instead of failing on "database is locked".
    """
    if not isinstance(storage, str) or not storage:
        raise ValueError(f"storage must be a non-empty string, got {storage!r}")
    if storage.endswith(".log"):
        return storage
    if "://" not in storage:
        raise ValueError(f"storage must be an SQLAlchemy URL (sqlite:///tune.db, postgresql://user@host/db) or a "
                         f"JournalStorage file ending in .log, got {storage!r}")
    import sqlalchemy.exc
    from sqlalchemy.engine import make_url

    try:
        url = make_url(storage)
    except sqlalchemy.exc.ArgumentError:
        raise ValueError(f"storage {storage!r} is not an SQLAlchemy URL (e.g. sqlite:///tune.db)") from None
    try:
        url.get_dialect()
    except sqlalchemy.exc.ArgumentError:  # NoSuchModuleError: no such dialect or driver
        raise ValueError(f"storage {storage!r}: unknown database scheme {url.drivername!r} (use sqlite:///FILE.db, "
                         "postgresql://..., mysql://... or a JournalStorage FILE.log)") from None
    if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
        folder = Path(url.database).expanduser().resolve().parent
        if not folder.is_dir():
            raise ValueError(f"storage {storage!r}: the folder {folder} does not exist")
        if "timeout" not in url.query:
            storage = url.update_query_dict({"timeout": str(SQLITE_TIMEOUT)}).render_as_string(hide_password=False)
    return storage


@contextlib.contextmanager
def _serial_waiting_trial_pops(url: str):
    """On an SQLite storage, take enqueued (WAITING) trials one worker at a time.

    SQLite has no ``SELECT ... FOR UPDATE``, so two workers that pop the queue at the same moment can
    both set the same WAITING trial to RUNNING; the second to finish it then fails with "Cannot tell a
    COMPLETE trial" (optuna issue #4621; seen here in 1 of 4 runs of ``tests/test_tune.py``). An
    exclusive ``fcntl`` lock on ``<database>.pop.lock`` around :meth:`optuna.study.Study._pop_waiting_trial_id`
    makes the read and the state change one step across processes. Other storages lock rows themselves.
    """
    from sqlalchemy.engine import make_url

    path = None
    if not url.endswith(".log"):
        u = make_url(url)
        if u.drivername.startswith("sqlite") and u.database and u.database != ":memory:":
            path = u.database + ".pop.lock"
    if path is None:
        yield
        return
    import fcntl

    import optuna

    orig = optuna.study.Study._pop_waiting_trial_id

    def pop(self):
        with open(path, "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                return orig(self)
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    optuna.study.Study._pop_waiting_trial_id = pop
    try:
        yield
    finally:
        optuna.study.Study._pop_waiting_trial_id = orig


def prepare_study(url: str, study: str, *, attempts: int = 10) -> None:
    """Create the storage's schema and the study (``load_if_exists=True``) before rl-zoo opens it.

    Two workers started at once on a fresh SQLite file both ran ``RDBStorage``'s schema creation
    and one died on it ("table ... already exists" / a UNIQUE constraint on the version table,
    optuna issues #1092, #4621). Here each worker retries the creation with a random back-off: the
    first creates the tables and the study, the others then find and load them. Optuna's
    JournalStorage (``.log``) locks its file itself and needs none of this.

    :param url: a checked storage URL (:func:`_storage_url`).
    :param study: the study name; :param attempts: tries before the error is raised.
    """
    if url.endswith(".log"):
        return
    import random
    import time

    import optuna
    import sqlalchemy.exc

    last: Exception | None = None
    for i in range(attempts):
        try:
            storage = optuna.storages.RDBStorage(url)
            # rl-zoo creates its study with direction="maximize" (the evaluation reward)
            optuna.create_study(study_name=study, storage=storage, direction="maximize", load_if_exists=True)
            storage.remove_session()
            storage.engine.dispose()
            return
        except (sqlalchemy.exc.OperationalError, sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError,
                optuna.exceptions.DuplicatedStudyError) as exc:
            last = exc
            time.sleep(0.1 + 0.4 * random.random() * (i + 1))
        except sqlalchemy.exc.DatabaseError as exc:  # not a race: e.g. "file is not a database"
            msg = str(exc.orig if getattr(exc, "orig", None) is not None else exc).splitlines()[0]
            raise ValueError(f"storage {url!r}: not a usable Optuna database ({msg[:200]})") from None
        except ImportError as exc:  # the dialect's driver (psycopg2, pymysql ...) is not installed
            raise ValueError(f"storage {url!r}: its database driver is not installed ({exc})") from None
    msg = str(last).splitlines()[0] if last is not None else ""
    raise ValueError(f"storage {url!r}: cannot create study {study!r} after {attempts} tries ({msg[:200]})")


def _check_hyper(key: str, raw: dict, hyper: dict, algo: str) -> None:
    """The entry with ``hyper`` (rl-zoo's fixed hyperparameters) checked as ``swimenv train`` checks
    it: each value in its range, each name one the algorithm takes, ``policy_kwargs`` a valid
    expression (``policy_kwargs=x`` raised a NameError inside rl-zoo's eval)."""
    from rl_zoo3.utils import ALGOS

    from swimenv.rl.config import check_hyper_ranges, entry_to_hyperparams
    from swimenv.rl.train import check_algo_kwargs

    try:
        hp = entry_to_hyperparams(key, {**raw, **hyper})
    except (ValueError, TypeError) as exc:
        bad = [k for k in hyper if k in str(exc)] or sorted(hyper) or ["the entry's values"]
        raise ValueError(f"entry {key!r} with --hyper {', '.join(bad)}: {exc}") from None
    check_hyper_ranges(hp)
    if algo in ALGOS:
        check_algo_kwargs(ALGOS[algo], hp.algo_kwargs)


def train_command(env_id: str, mode: str, cost: str, algo: str, config: str | os.PathLike) -> str:
    """The ``swimenv train`` command that uses a written entry: the entry is keyed
    ``<id>:<mode>:<cost>``, so train needs --env, --mode and --cost to find it (without --cost it
    looked up ``<id>:<mode>`` and failed), and --algo for the algorithm the entry was tuned for."""
    import shlex

    study = f"{env_id.split('/')[-1]}-{mode}-{cost}-{algo}"
    return (f"swimenv train --env {shlex.quote(env_id)} --mode {mode} --cost {cost} --algo {algo} "
            f"--config {shlex.quote(str(config))} --out runs/{study}")


def tune(env_id: str, *, cost: str | None = None, mode: str = "torque", algo: str = "ppo", trials: int = 10,
         timesteps: int = 100_000, storage: str = "sqlite:///tune.db", study_name: str | None = None,
         n_jobs: int = 1, n_evaluations: int = 4, eval_episodes: int = 2, n_startup_trials: int = 5,
         sampler: str = "tpe", pruner: str = "median", seed: int = 0, env_kwargs: dict | None = None,
         hyper: dict | None = None, config: str | os.PathLike | None = None, log_folder: str = "runs/tune",
         config_out: str | os.PathLike | None = None, verbose: int = 0) -> TuneResult:
    """Run ``trials`` Optuna trials of rl-zoo's optimiser on one swimmer env and write the study's
    best trial as a YAML entry.

    :param env_id: a registered swimenv id, e.g. ``swimenv/Jellyfish-v0``.
    :param cost: Table I cost (env kwarg), default the env's.
    :param mode: ``torque`` or ``servo`` (the env's action mode).
    :param algo: an algorithm with a ``baselines/<algo>.yml`` and an rl-zoo sampler (``ppo``).
    :param trials: trials this worker runs (others may add theirs to the same study).
    :param timesteps: env steps per trial.
    :param storage: SQLAlchemy URL or JournalStorage ``.log`` file; shared by all workers.
    :param study_name: the study (default ``<id>-<mode>-<cost>-<algo>``).
    :param n_jobs: parallel trials in this process (threads, as rl-zoo/Optuna run them).
    :param n_evaluations: evaluations per trial (the pruner's checkpoints).
    :param eval_episodes: episodes per evaluation.
    :param n_startup_trials: random trials before TPE takes over.
    :param sampler: ``tpe``, ``random``, ``cmaes`` (rl-zoo's names); :param pruner: ``median``,
        ``halving``, ``none``.
    :param env_kwargs: extra env kwargs; :param hyper: hyperparameters fixed for every trial
        (rl-zoo's ``--hyperparams``; sampled ones take precedence).
    :param config: the hyperparameter YAML (default ``baselines/<algo>.yml``).
    :param log_folder: rl-zoo's log folder (its reports land there).
    :param config_out: where to write the best entry (default ``<log_folder>/best_<study>.yml``).
    """
    if mode not in TUNE_MODES:
        raise ValueError(f"mode must be one of {TUNE_MODES} for tuning (residual needs the native vector env, "
                         f"which rl-zoo's optimiser does not build), got {mode!r}")
    for name, val in (("trials", trials), ("timesteps", timesteps), ("n_jobs", n_jobs),
                      ("n_evaluations", n_evaluations), ("eval_episodes", eval_episodes),
                      ("n_startup_trials", n_startup_trials)):
        lo, hi = TUNE_BOUNDS[name]
        if isinstance(val, bool) or not isinstance(val, int) or not lo <= val <= hi:
            raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {val!r}")
    if n_evaluations > timesteps:
        raise ValueError(f"n_evaluations ({n_evaluations}) must be at most timesteps ({timesteps}): one evaluation "
                         "every timesteps / n_evaluations steps")
    if hyper and "n_envs" in hyper:
        lo, hi = TUNE_BOUNDS["n_envs"]
        v = hyper["n_envs"]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ValueError(f"hyper n_envs must be an integer in [{lo}, {hi}] (rl-zoo steps a DummyVecEnv of "
                             f"single envs), got {v!r}")
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)

    if env_id not in gym.registry or not env_id.startswith("swimenv/"):
        raise ValueError(f"{'unknown env id' if env_id not in gym.registry else 'not a swimenv env'} {env_id!r}; "
                         f"swimenv registers {', '.join(k for k in gym.registry if k.startswith('swimenv/'))}")
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    if algo not in HYPERPARAMS_SAMPLER:
        raise ValueError(f"rl-zoo has no search space for algo {algo!r}; it has {sorted(HYPERPARAMS_SAMPLER)}")
    cfg_path = Path(config) if config is not None else default_config_path(algo)
    if not cfg_path.is_file():
        raise ValueError(f"no hyperparameter file {cfg_path} for algo {algo!r} (pass --config)")
    url = _storage_url(storage)
    key, raw = _raw_entry(cfg_path, env_id, mode, cost)
    _check_hyper(key, raw, hyper or {}, algo)
    kw = dict(raw.get("env_kwargs") or {})
    kw["action_mode"] = mode
    if cost is not None:
        kw["cost"] = cost
    kw.update(env_kwargs or {})
    # validate the env kwargs once, here, with the env's own messages
    gym.make(env_id, **kw).close()
    cost_name = kw.get("cost", "power")
    study = study_name or f"{env_id.split('/')[-1]}-{mode}-{cost_name}-{algo}"
    folder = Path(log_folder) / study
    folder.mkdir(parents=True, exist_ok=True)
    zoo_cfg = folder / "zoo_entry.yml"
    entry_for_zoo = {k: v for k, v in raw.items() if k != "env_kwargs"}
    entry_for_zoo["env_kwargs"] = kw
    with open(zoo_cfg, "w") as f:
        yaml.safe_dump({env_id: entry_for_zoo}, f, sort_keys=False)
    n_envs = int((hyper or {}).get("n_envs", raw.get("n_envs", 1)))

    import torch
    from rl_zoo3.exp_manager import ExperimentManager

    torch.set_num_threads(1)
    exp = ExperimentManager(
        argparse.Namespace(), algo, env_id, str(folder), tensorboard_log="", n_timesteps=int(timesteps),
        n_eval_episodes=int(eval_episodes), hyperparams=dict(hyper or {}) or None, env_kwargs=kw,
        optimize_hyperparameters=True, storage=url, study_name=study, n_trials=int(trials), n_jobs=int(n_jobs),
        sampler=sampler, pruner=pruner, n_startup_trials=int(n_startup_trials), n_evaluations=int(n_evaluations),
        seed=int(seed), verbose=int(verbose), no_optim_plots=True, device="cpu", config=str(zoo_cfg))
    prepare_study(url, study)
    with _patched_sampler(algo, _base_log_std(raw), n_envs), _serial_waiting_trial_pops(url):
        exp.setup_experiment()
        exp.hyperparameters_optimization()

    import optuna
    from optuna.trial import TrialState

    st = url
    if url.endswith(".log"):
        st = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(url))
    study_obj = optuna.load_study(study_name=study, storage=st)
    all_trials = study_obj.get_trials(deepcopy=False)
    complete = [t for t in all_trials if t.state == TrialState.COMPLETE]
    out_key = f"{env_id}:{mode}:{cost_name}"
    entry: dict[str, Any] = {}
    out_path = None
    best_number = best_value = None
    if complete:
        # the hyperparameters fixed with --hyper were the trials' too: the entry records them
        entry = best_entry(study_obj, algo, {**raw, **dict(hyper or {})}, n_envs)
        entry["env_kwargs"] = {k: v for k, v in kw.items() if k != "cost"}
        best_number, best_value = study_obj.best_trial.number, float(study_obj.best_value)
        out_path = Path(config_out) if config_out is not None else folder / f"best_{study}.yml"
        out_path.parent.mkdir(parents=True, exist_ok=True)
        header = (f"# Best trial {best_number} of Optuna study {study!r} (swimenv tune, rl-zoo's {sampler} sampler): "
                  f"last evaluation reward {best_value:.6g} after {timesteps} steps, {len(complete)} complete trials.\n"
                  f"# Based on entry {key!r} of {cfg_path.name}; use with:\n"
                  f"#   {train_command(env_id, mode, cost_name, algo, out_path)}\n")
        tmp = out_path.with_suffix(out_path.suffix + ".tmp")
        with open(tmp, "w") as f:
            f.write(header)
            yaml.safe_dump({out_key: entry}, f, sort_keys=False)
        os.replace(tmp, out_path)
    return TuneResult(study, storage, len(all_trials), len(complete), best_number, best_value, out_key, entry,
                      None if out_path is None else os.path.relpath(out_path))
