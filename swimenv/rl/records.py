"""The records of a training run, and the parts of a run that training and evaluation share.

:mod:`swimenv.rl.train` writes these records and :mod:`swimenv.rl.evaluate` reads them; both import
this module and neither imports the other.

Records (all paths inside a record are relative to the run directory ``OUT`` or its
``checkpoints/`` folder, never absolute):

    checkpoints/                           made before run.json (a missing one was removed)
    run.json                               what was trained (env id, kwargs, mode, seed, hyperparameters,
                                           the hyperparameters changed on resume and when)
    checkpoints/step_<N>.zip               model                 } written in this order, each through
    checkpoints/step_<N>.vecnormalize.pkl  normalization stats   } a temporary file, fsync and
    checkpoints/step_<N>.json              the checkpoint record } os.replace; the record marks the
    checkpoints/latest.json                copy of the newest record } checkpoint complete
    best/step_<N>.zip (+ .vecnormalize.pkl, .json)  best evaluations not yet covered by a checkpoint
    best/model.zip (+ .vecnormalize.pkl)            the best evaluation of the run so far
    eval.csv                               learning curve (one row per evaluation, fsync'd)
    monitor/<k>.monitor.csv                training episodes, one file per session
    result.json                            written when the budget is reached

A checkpoint record holds ``num_timesteps``, the file names, the wall time, the best evaluation,
and the size of the session's monitor file at that moment, so a resume can cut every log back to
the checkpoint. :func:`checkpoint_candidates` lists the checkpoints newest first (from their own
records, ``latest.json``, or for runs written before the records existed, the file names), and
says what it could not read (a record whose step count is not its file name's is not read; in a
run with records, a model without its record is a checkpoint cut off by a kill, not a checkpoint).
:func:`check_eval_csv` says whether a learning curve can be continued from a checkpoint.

Models are saved without SB3's ``tensorboard_log`` (the writing machine's absolute folder).

Loading a model or its statistics unpickles them (Stable-Baselines3 archives hold pickled
objects): load only files you trust.
"""

from __future__ import annotations

import csv
import importlib
import json
import os
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from swimenv.rl.registry import ALGOS, MODES, OFF_POLICY_ALGOS, RESIDUAL_MODE, mode_env_kwargs

__all__ = [
    "ALGOS",
    "EVAL_CSV_FIELDS",
    "KEEP_CHECKPOINTS",
    "MODES",
    "OFF_POLICY_ALGOS",
    "RecordError",
    "append_csv",
    "check_eval_csv",
    "checkpoint_candidates",
    "core_of_venv",
    "latest_checkpoint",
    "make_venv",
    "mode_env_kwargs",
    "read_json_record",
    "save_pair",
    "stats_path_for",
    "truncate_csv",
    "wrap_mode",
    "write_json_atomic",
]

KEEP_CHECKPOINTS = 2
MAX_BODIES = 4096  # bodies in one vector env (training batch or evaluation episodes at once)
EVAL_CSV_FIELDS = ("timesteps", "wall_seconds", "mean_reward", "std_reward", "mean_cost", "v_x", "abs_v_y",
                   "positive_power", "gait_frequency", "success_rate", "diverged_rate")
_STEP_RE = re.compile(r"^step_(\d+)\.(zip|json)$")


class RecordError(ValueError):
    """A record of a run cannot be read; the message names the file and the fix (one line)."""


# ---------------------------------------------------------------------------- envs
def make_venv(env_id: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    """An SB3 VecEnv of ``n_envs`` bodies: for swimenv ids the native batched vector env through
    :func:`swimenv.rl.vec_adapter.make_sb3_vec_env` (one batched call steps all bodies); for other
    Gymnasium ids (stand-ins in tests) SB3's DummyVecEnv of single envs.

    :raises ValueError: an unknown env id (one line), bad env kwargs, ``n_envs`` < 1.
    """
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)

    env_kwargs = dict(env_kwargs or {})
    n_envs = int(n_envs)
    if not 1 <= n_envs <= MAX_BODIES:
        raise ValueError(f"the number of bodies (n_envs, --n-envs, --episodes, --eval-episodes) must be in "
                         f"[1, {MAX_BODIES}], got {n_envs}")
    if env_id not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("swimenv/"))
        raise ValueError(f"unknown env id {env_id!r} (swimenv ids: {known})")
    try:
        if env_id.startswith("swimenv/"):
            from swimenv.rl.vec_adapter import make_sb3_vec_env

            venv = make_sb3_vec_env(env_id, num_envs=n_envs, seed=None, **env_kwargs)
        else:
            from stable_baselines3.common.vec_env import DummyVecEnv

            venv = DummyVecEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(n_envs)])
    except TypeError as exc:  # unknown or mistyped env kwargs: the env's message names them
        raise ValueError(str(exc).splitlines()[0] if str(exc) else f"bad env kwargs {env_kwargs}") from None
    venv.seed(int(seed))
    return venv


def core_of_venv(venv) -> Any:
    """The batched simulation core behind a swimenv env (single, vector, SB3 adapter, wrapped), or
    None for other envs (the stand-ins of the tests)."""
    seen: set[int] = set()
    todo = [venv]
    while todo:
        env = todo.pop(0)
        if env is None or id(env) in seen:
            continue
        seen.add(id(env))
        for obj in (env, getattr(env, "unwrapped", None)):
            core = getattr(obj, "core", None)
            if core is not None:
                return core
        todo += [getattr(env, attr, None) for attr in ("venv", "env", "vector_env")]
    return None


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
    if mode == RESIDUAL_MODE and not any(name.endswith("ResidualVecEnv") for name, _ in specs):
        specs.append(("swimenv.rl.residual.ResidualVecEnv", {}))
    for name, kw in specs:
        cls = _import_dotted(name)
        venv = cls.from_venv(venv, **kw) if hasattr(cls, "from_venv") else cls(venv, **kw)
    return venv


# ---------------------------------------------------------------------------- JSON
def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def write_json_atomic(path: str | os.PathLike, data) -> None:
    """Write JSON via a temporary file, fsync and os.replace (a reader never sees a partial file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "w") as fh:
        json.dump(_jsonable(data), fh, indent=1, allow_nan=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_json_record(path: str | os.PathLike, fix: str) -> dict:
    """A JSON object from ``path``.

    :param fix: what the user can do about a bad file (goes into the message).
    :raises RecordError: unreadable, not JSON, or not an object; the message names ``path`` and ``fix``.
    """
    path = Path(path)
    try:
        with open(path) as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise RecordError(f"{path}: missing; {fix}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordError(f"{path}: unreadable ({exc}); {fix}") from None
    except json.JSONDecodeError as exc:
        raise RecordError(f"{path}: not valid JSON ({exc}); {fix}") from None
    if not isinstance(data, dict):
        raise RecordError(f"{path}: expected a JSON object, got {type(data).__name__}; {fix}")
    return data


# ---------------------------------------------------------------------------- models
def stats_path_for(model_path: Path) -> Path:
    """The normalization statistics saved beside a model ``X.zip``: ``X.vecnormalize.pkl``."""
    model_path = Path(model_path)
    stem = model_path.name[: -len(".zip")] if model_path.name.endswith(".zip") else model_path.name
    return model_path.with_name(stem + ".vecnormalize.pkl")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def save_model_atomic(model, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as fh:
        # without tensorboard_log: SB3 would store the writing machine's absolute log folder in the
        # archive's data (a resume passes its own to Algo.load, an evaluation needs none)
        model.save(fh, exclude=["tensorboard_log"])
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def save_vecnormalize_atomic(vecnorm, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as fh:
        pickle.dump(vecnorm, fh)  # exactly what VecNormalize.save does (the wrapped venv is dropped)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def save_pair(model, vecnorm, model_path: Path) -> None:
    """Model and its normalization statistics side by side (stats first: the model marks completion)."""
    if vecnorm is not None:
        save_vecnormalize_atomic(vecnorm, stats_path_for(model_path))
    save_model_atomic(model, model_path)
    _fsync_dir(Path(model_path).parent)


def check_model_file(path: Path) -> str | None:
    """None if ``path`` is a complete SB3 archive (a zip whose members all pass their CRC), else why not."""
    path = Path(path)
    if not path.is_file():
        return "missing"
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        return f"not a complete zip archive ({type(exc).__name__})"
    if bad is not None:
        return f"corrupt member {bad}"
    if "data" not in names:
        return "not a Stable-Baselines3 model (no 'data' member)"
    return None


def check_stats_file(path: Path) -> str | None:
    """None if ``path`` unpickles to VecNormalize statistics, else why not (unpickles: trusted files only)."""
    path = Path(path)
    if not path.is_file():
        return "missing"
    try:
        with open(path, "rb") as fh:
            obj = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - a corrupt pickle fails in many ways
        return f"not readable normalization statistics ({type(exc).__name__})"
    if not hasattr(obj, "obs_rms"):
        return f"not VecNormalize statistics (a {type(obj).__name__})"
    return None


# ---------------------------------------------------------------------------- checkpoints
def checkpoint_record_path(ck_dir: Path, n: int) -> Path:
    return Path(ck_dir) / f"step_{int(n):010d}.json"


def checkpoint_candidates(out: str | os.PathLike) -> tuple[list[dict], list[str]]:
    """The checkpoints of a run, newest first, and notes on the records that could not be read.

    Each candidate is its record with absolute ``model`` / ``vecnormalize`` paths and ``record``
    (the file it came from). The files themselves are not checked here (see :func:`check_checkpoint`).
    """
    ck_dir = Path(out) / "checkpoints"
    notes: list[str] = []
    if not ck_dir.is_dir():
        return [], notes
    by_step: dict[int, dict] = {}
    zips: dict[int, Path] = {}
    records = 0
    for f in ck_dir.iterdir():
        m = _STEP_RE.match(f.name)
        if not m:
            continue
        n = int(m.group(1))
        if m.group(2) == "zip":
            zips[n] = f
            continue
        records += 1
        try:
            rec = read_json_record(f, "")
            int(rec["num_timesteps"]), str(rec["model"])
            _check_record_steps(rec, n)
        except (RecordError, KeyError, TypeError, ValueError) as exc:
            notes.append(f"{f}: unreadable checkpoint record ({str(exc).split('; ')[0].split(': ', 1)[-1]})")
            continue
        by_step[n] = {**rec, "record": str(f)}
    latest = ck_dir / "latest.json"
    if latest.exists():
        records += 1
        try:
            rec = read_json_record(latest, "")
            n = int(rec["num_timesteps"])
            m = re.match(r"^step_(\d+)\.zip$", Path(str(rec["model"])).name)
            _check_record_steps(rec, int(m.group(1)) if m else n)
            by_step.setdefault(n, {**rec, "record": str(latest)})
        except (RecordError, KeyError, TypeError, ValueError) as exc:
            notes.append(f"{latest}: unreadable ({str(exc).split('; ')[0].split(': ', 1)[-1]})")
    for n, z in zips.items():
        # runs written before per-checkpoint records: the file names say the step. In a run with records,
        # a model without its record is a checkpoint cut off by a kill (the record marks it complete)
        if n not in by_step and records == 0:
            st = stats_path_for(z)
            by_step[n] = {"num_timesteps": n, "model": z.name, "vecnormalize": st.name if st.exists() else None,
                          "record": str(z), "inferred": True}
    out_list = []
    for n in sorted(by_step, reverse=True):
        rec = dict(by_step[n])
        rec["num_timesteps"] = int(rec["num_timesteps"])
        rec["model"] = str(ck_dir / Path(rec["model"]).name)
        rec["vecnormalize"] = str(ck_dir / Path(rec["vecnormalize"]).name) if rec.get("vecnormalize") else None
        out_list.append(rec)
    return out_list, notes


def _check_record_steps(rec: dict, n: int) -> None:
    """A checkpoint record's step count must be the one its file names say (``step_<n>``)."""
    if int(rec["num_timesteps"]) != n:
        raise ValueError(f"it records num_timesteps {rec['num_timesteps']}, its files are those of step {n}")


def check_checkpoint(rec: dict, need_stats: bool = True) -> str | None:
    """None if the checkpoint's files are complete, else why not (names the bad file)."""
    why = check_model_file(Path(rec["model"]))
    if why:
        return f"{rec['model']}: {why}"
    if need_stats:
        if not rec.get("vecnormalize"):
            return f"{rec['model']}: no normalization statistics beside it"
        why = check_stats_file(Path(rec["vecnormalize"]))
        if why:
            return f"{rec['vecnormalize']}: {why}"
    return None


def latest_checkpoint(out: str | os.PathLike) -> dict | None:
    """The record of the newest complete checkpoint of a run (absolute paths), or None."""
    cands, _ = checkpoint_candidates(out)
    for rec in cands:
        if check_model_file(Path(rec["model"])) is None:
            return rec
    return None


def prune_checkpoints(ck_dir: Path, keep: int = KEEP_CHECKPOINTS) -> int | None:
    """Delete all but the ``keep`` newest checkpoints; returns the oldest step kept."""
    steps = sorted({int(m.group(1)) for f in Path(ck_dir).iterdir() if (m := _STEP_RE.match(f.name))})
    kept = steps[-keep:]
    for n in steps[:-keep]:
        base = Path(ck_dir) / f"step_{n:010d}"
        for suffix in (".json", ".zip", ".vecnormalize.pkl"):  # the record first: no record, no checkpoint
            try:
                Path(str(base) + suffix).unlink()
            except FileNotFoundError:
                pass
    return kept[0] if kept else None


# ---------------------------------------------------------------------------- CSV logs
def append_csv(path: Path, row: dict, fields=EVAL_CSV_FIELDS) -> None:
    """Append one row (header first if the file is new), flushed and fsync'd."""
    path = Path(path)
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        if new:
            w.writeheader()
        w.writerow({k: ("" if row.get(k) is None else row[k]) for k in fields})
        fh.flush()
        os.fsync(fh.fileno())


def read_eval_rows(path: Path) -> list[dict]:
    """The complete rows of an eval.csv (a line cut off by a kill is skipped; the columns of a file
    written before a column was added are kept, the new ones read as missing)."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        for r in reader:
            try:
                r["timesteps"] = int(float(r["timesteps"]))
                float(r["mean_reward"])
            except (KeyError, TypeError, ValueError):
                continue
            if None in r or any(r.get(k) is None for k in reader.fieldnames or ()):
                continue  # too many or too few fields
            rows.append(r)
    return rows


def check_eval_csv(path: Path, upto: int, evaluations: int | None = None) -> str | None:
    """None if ``path`` is a learning curve a resume from the checkpoint at ``upto`` steps can continue,
    else why not (one phrase).

    Every newline-terminated line after the header must be a row of the header's fields with a numeric
    ``timesteps`` (increasing) and ``mean_reward``; the last line may be cut off (a kill while writing
    it) and is dropped. ``evaluations``, the checkpoint's count (None: not recorded), must be the number
    of rows up to ``upto``; a missing file is fine only when that count is 0 or unknown.
    """
    path = Path(path)
    if not path.exists():
        return f"missing, the checkpoint at {upto} steps records {evaluations} evaluations" if evaluations else None
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        return f"unreadable ({type(exc).__name__})"
    lines = text.split("\n")[:-1]  # the complete lines (a cut-off last one is dropped)
    if not lines:
        return f"holds no complete line, the checkpoint at {upto} steps records {evaluations} evaluations" \
            if evaluations else None
    header = next(csv.reader([lines[0]]))
    if header[:1] != ["timesteps"] or "mean_reward" not in header or not set(header) <= set(EVAL_CSV_FIELDS):
        return f"not a learning curve (header {lines[0][:60]!r}; expected {','.join(EVAL_CSV_FIELDS[:3])},...)"
    prev, n_upto = -1, 0
    for i, line in enumerate(lines[1:], start=2):
        cells = next(csv.reader([line]), [])
        row = dict(zip(header, cells))
        try:
            t = int(float(row["timesteps"]))
            float(row["mean_reward"])
        except (KeyError, ValueError):
            t = None
        if t is None or len(cells) != len(header):
            return f"line {i} is not a row of the learning curve ({line[:40]!r})"
        if t <= prev:
            return f"line {i}: timesteps {t} after {prev} (not increasing)"
        prev = t
        n_upto += t <= upto
    if evaluations is not None and n_upto != evaluations:
        return f"holds {n_upto} evaluations up to step {upto}, the checkpoint records {evaluations}"
    return None


def truncate_csv(path: Path, max_timesteps: int) -> list[dict]:
    """Keep the learning-curve rows up to ``max_timesteps`` (the checkpoint resumed from); returns them."""
    path = Path(path)
    if not path.exists():
        return []
    keep = [r for r in read_eval_rows(path) if r["timesteps"] <= max_timesteps]
    tmp = _tmp(path)
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=EVAL_CSV_FIELDS)
        w.writeheader()
        for r in keep:
            w.writerow({k: r.get(k, "") for k in EVAL_CSV_FIELDS})
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return keep


def monitor_files(mon_dir: Path) -> list[tuple[int, Path]]:
    """(session index, file) of ``monitor/<k>.monitor.csv``, by index."""
    out = []
    for f in Path(mon_dir).glob("*.monitor.csv"):
        head = f.name.split(".", 1)[0]
        if head.isdigit():
            out.append((int(head), f))
    return sorted(out)


def trim_monitors(mon_dir: Path, mark: dict | None) -> None:
    """Cut the training-episode logs back to a checkpoint's ``monitor`` mark ``{"file", "bytes"}``:
    later sessions' files are deleted, the marked file is truncated to its size then. ``None``
    (a checkpoint without a mark, or none at all) deletes every file."""
    mon_dir = Path(mon_dir)
    if not mon_dir.is_dir():
        return
    keep_k = None
    if mark and mark.get("file"):
        head = str(mark["file"]).split(".", 1)[0]
        keep_k = int(head) if head.isdigit() else None
    for k, f in monitor_files(mon_dir):
        if keep_k is not None and k < keep_k:
            continue
        if keep_k is not None and k == keep_k:
            size = int(mark.get("bytes") or 0)
            if f.stat().st_size > size:
                with open(f, "r+b") as fh:
                    fh.truncate(size)
            continue
        f.unlink()
