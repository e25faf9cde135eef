"""Resuming a training run: what OUT holds, the checkpoint to continue from, and the logs cut back to it.

:func:`swimenv.rl.train.train` calls, in order:

1. :func:`inspect_run` (read only): run.json, the checkpoints and what could not be read; a run in
   OUT without ``resume`` is a :class:`RunExistsError`; a resume with other arguments than the
   run's (env id, algorithm, mode, seed, noise, env kwargs) is refused.
2. :func:`finished_result`: a finished run (result.json at the budget) is not retrained.
3. :func:`load_checkpoint`: the newest checkpoint whose files are complete (model, statistics, the
   replay buffer of an off-policy algorithm), falling back to the older one with a note that names
   the damaged file; no usable checkpoint is a :class:`~swimenv.rl.records.RecordError`.
4. :func:`record_history`: the changes between sessions that run.json keeps (the RK4 step).
5. :func:`rewind_logs`: the learning curve, the best model and the training-episode logs cut back to
   the checkpoint (or cleared for a run that starts at step 0).

Replay buffers (off-policy checkpoints): ``checkpoints/step_<N>.replay_buffer.pkl``, SB3's
``save_replay_buffer`` through a temporary file, fsync and os.replace, written before the record,
which gives its name and size (:func:`save_replay_buffer`, :func:`check_replay_buffer`).

Best models: ``best/step_<N>.*`` for each new best evaluation not yet covered by a checkpoint, and
``best/model.zip`` (:func:`prune_best`, :func:`restore_best`).
"""

from __future__ import annotations

import inspect
import json
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from swimenv.rl.records import (
    RecordError,
    _jsonable,
    check_checkpoint,
    checkpoint_candidates,
    check_eval_csv,
    read_json_record,
    stats_path_for,
    trim_monitors,
    truncate_csv,
    write_json_atomic,
)

__all__ = [
    "APPLIED_ON_RESUME",
    "RUN_RECORDS",
    "RunExistsError",
    "RunRecords",
    "Rewound",
    "check_replay_buffer",
    "apply_hyper_changes",
    "check_logs",
    "discard_run",
    "finished_result",
    "hyper_changes",
    "inspect_run",
    "load_checkpoint",
    "prune_best",
    "prune_replay_buffers",
    "record_history",
    "restore_best",
    "rewind_logs",
    "save_replay_buffer",
]

_IDENTITY = ("env_id", "algo", "mode", "seed")  # a resume must give the run's own
# the files and folders of a run (what --restart removes; any of them without run.json is damage)
RUN_RECORDS = ("run.json", "checkpoints", "eval.csv", "best", "monitor", "tb", "model.zip", "model.vecnormalize.pkl",
               "result.json", "bc.zip", "bc.vecnormalize.pkl")
# hyperparameters a resume from a checkpoint may change: they act on the loaded model or the trainer
# (the budget, the evaluation and checkpoint schedule; learning_rate: see apply_hyper_changes); every other
# is built into the model (its networks, buffers, normalisation, noise) and is refused
APPLIED_ON_RESUME = ("n_timesteps", "eval_freq", "save_freq", "n_eval_episodes", "learning_rate")
# not compared: the entry's name; the env kwargs (compared whole, as the bodies are made); the trainer's
# settings (they act by construction, and run.json records their values of the latest session)
_NOT_COMPARED = ("key", "algo_kwargs", "env_kwargs", "n_timesteps", "eval_freq", "save_freq", "n_eval_episodes")


class RunExistsError(ValueError):
    """OUT already holds a run and --resume was not given."""


# ---------------------------------------------------------------------------- replay buffers
_BUFFER_SUFFIX = ".replay_buffer.pkl"


def save_replay_buffer(model, path: Path) -> dict:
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


def prune_replay_buffers(ck_dir: Path, oldest_kept: int | None) -> None:
    """Delete the replay buffers of checkpoints older than ``oldest_kept`` (pruned with them)."""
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


def prune_best(best_dir: Path, oldest_checkpoint: int | None) -> None:
    """Keep the newest best <= the oldest kept checkpoint (a fallback may resume there) and all later."""
    if oldest_checkpoint is None:
        return
    files = _best_files(best_dir)
    covered = [n for n, _ in files if n <= oldest_checkpoint]
    for n in covered[:-1]:
        _remove_best(best_dir, n)


def restore_best(best_dir: Path, upto: int) -> tuple[float, int | None]:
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



# ---------------------------------------------------------------------------- the run in OUT
@dataclass(frozen=True)
class RunRecords:
    """What OUT holds, read before anything is written.

    :ivar out: the run directory. :ivar old: its run.json (on a resume), else None.
    :ivar candidates: its checkpoints, newest first (:func:`~swimenv.rl.records.checkpoint_candidates`).
    :ivar notes: what could not be read (said before training). :ivar has_run: OUT holds a run.
    :ivar resume: the run is resumed. :ivar restart: the run in OUT is discarded, training starts at 0.
    :ivar hyper_changes: hyperparameters that differ from run.json's, ``{name: {"from": a, "to": b}}``
        (only those of :data:`APPLIED_ON_RESUME` get this far on a resume from a checkpoint).
    """

    out: Path
    old: dict | None
    candidates: tuple
    notes: list = field(default_factory=list)
    has_run: bool = False
    resume: bool = False
    restart: bool = False
    hyper_changes: dict = field(default_factory=dict)


def _present_records(out: Path) -> list[str]:
    return [name for name in RUN_RECORDS if (out / name).exists()]


def hyper_changes(old: dict, new: dict) -> dict:
    """The hyperparameters whose values differ between two ``Hyperparams.to_json()`` records, by name
    (the algorithm's kwargs by their own names): ``{name: {"from": old, "to": new}}`` (None: unset).
    The budget and the evaluation / checkpoint schedule are not compared (they act on the trainer)."""
    def flat(rec: dict) -> dict:
        rec = json.loads(json.dumps(_jsonable(rec or {})))
        out = {k: v for k, v in rec.items() if k not in _NOT_COMPARED}
        out.update(rec.get("algo_kwargs") or {})
        return out

    a, b = flat(old), flat(new)
    return {k: {"from": a.get(k), "to": b.get(k)} for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def inspect_run(out: Path, run_info: dict, *, resume: bool, restart: bool = False) -> RunRecords:
    """Read OUT (nothing is written) and refuse what cannot be resumed truly.

    :param out: the run directory. :param run_info: the record this call would write (run.json).
    :param resume: continue the run in OUT. :param restart: discard the run in OUT (its records, see
        :data:`RUN_RECORDS`) and train from step 0.
    :raises RunExistsError: OUT holds a run and neither ``resume`` nor ``restart`` is given.
    :raises RecordError: run.json unreadable, or missing beside the other records.
    :raises ValueError: a resume with other arguments than the run's; ``resume`` and ``restart`` together.
    """
    out = Path(out)
    if resume and restart:
        raise ValueError("--resume continues the run in --out, --restart discards it: give one of them")
    run_path = out / "run.json"
    cands, notes = checkpoint_candidates(out)
    present = _present_records(out)
    has_run = bool(present) or bool(cands) or bool(notes)
    if has_run and not resume and not restart:
        raise RunExistsError(f"{out} already holds a training run; pass --resume to continue it, --restart to "
                             "discard it, or choose another --out")
    if restart or not resume:
        return RunRecords(out=out, old=None, candidates=(), has_run=has_run, restart=restart)
    old, changes = None, {}
    fix = f"restore it, or pass --restart to train {out} from step 0"
    if run_path.exists():
        old = read_json_record(run_path, fix)
        for k in _IDENTITY:
            if old.get(k) != run_info[k]:
                raise ValueError(f"--resume: {out} was trained with {k}={old.get(k)!r}, not {run_info[k]!r} "
                                 "(resume with the same arguments, or choose another --out)")
        if old.get("noise", "white") != run_info["noise"]:  # runs from before --noise explored with white noise
            raise ValueError(f"--resume: {out} was trained with noise={old.get('noise', 'white')!r}, not "
                             f"{run_info['noise']!r} (resume with the same arguments, or choose another --out)")
        if _jsonable(old.get("env_kwargs")) != _jsonable(run_info["env_kwargs"]):
            raise ValueError(f"--resume: {out} was trained with env kwargs {old.get('env_kwargs')}, "
                             f"not {run_info['env_kwargs']}")
        changes = hyper_changes(old.get("hyperparams") or {}, run_info["hyperparams"])
    elif present or cands:
        raise RecordError(f"{run_path}: missing beside {', '.join(present) or 'the checkpoints'} in {out}; {fix}")
    return RunRecords(out=out, old=old, candidates=tuple(cands), notes=list(notes), has_run=has_run, resume=True,
                      hyper_changes=changes)


def finished_result(rr: RunRecords, n_timesteps: int, log: Callable[[str], None]) -> dict | None:
    """result.json of a resumed run that has reached ``n_timesteps`` (it is not retrained), else None."""
    out = rr.out
    result_path = out / "result.json"
    if not (rr.resume and result_path.exists() and (out / "model.zip").is_file()):
        return None
    try:
        res = read_json_record(result_path, "")
        if int(res["num_timesteps"]) >= n_timesteps:
            return res
    except (RecordError, KeyError, TypeError, ValueError):
        log(f"{result_path} is unreadable: finishing the run from its last checkpoint")
    return None


def load_checkpoint(rr: RunRecords, *, need_stats: bool, off_policy: bool,
                    load: Callable[[dict], Any]) -> tuple[Any, dict | None]:
    """The model of the newest usable checkpoint of a resumed run, and its record; ``(None, None)``
    when there is none to resume (a fresh run, or one stopped before its first checkpoint).

    A checkpoint is usable when its files are complete (:func:`~swimenv.rl.records.check_checkpoint`,
    and :func:`check_replay_buffer` off-policy) and ``load(record)`` returns its model; an unusable
    one adds a note naming why to ``rr.notes`` and the older one is tried.

    :param rr: from :func:`inspect_run`. :param need_stats: the run normalises (statistics needed).
    :param off_policy: the algorithm keeps a replay buffer. :param load: record -> model.
    :raises RecordError: no usable checkpoint although the run has checkpoints (names the file), or
        its checkpoints folder is missing.
    :raises ValueError: a changed hyperparameter a loaded model cannot take (one line naming it).
    """
    out, cands, notes = rr.out, rr.candidates, rr.notes
    ck_dir = out / "checkpoints"
    if not rr.resume:
        return None, None
    if not cands:
        if notes:
            raise RecordError(f"{notes[0]}; no valid checkpoint in {ck_dir}: restore it, or pass --restart to "
                              f"train {out} from step 0")
        if rr.old is not None and not ck_dir.is_dir():  # made before run.json: a missing one was removed
            raise RecordError(f"{ck_dir}: missing beside {out / 'run.json'} (deleted or moved); restore it, or "
                              f"pass --restart to train {out} from step 0")
        return None, None
    for name, ch in rr.hyper_changes.items():
        if name not in APPLIED_ON_RESUME:
            raise ValueError(f"--resume: hyperparameter {name} is {ch['to']!r} (--hyper or the entry), {out} was "
                             f"trained with {ch['from']!r}, and a loaded model cannot take a new {name}: resume "
                             f"with --hyper {name}={json.dumps(ch['from'])}, or --restart "
                             f"(changeable on resume: {', '.join(APPLIED_ON_RESUME)})")
    for i, rec in enumerate(cands):
        why = check_checkpoint(rec, need_stats)
        if why is None and off_policy:
            why = check_replay_buffer(rec, ck_dir)
        if why is None:
            try:
                model = load(rec)
            except Exception as exc:  # noqa: BLE001 - a damaged archive fails in many ways
                msg = str(exc).splitlines()[0][:120] if str(exc) else ""
                why = f"{rec['model']}: cannot be loaded ({type(exc).__name__}: {msg})"
            else:
                if int(model.num_timesteps) == int(rec["num_timesteps"]):
                    return model, rec
                why = (f"{rec['record']}: records {rec['num_timesteps']} steps, its model {Path(rec['model']).name} "
                       f"holds {int(model.num_timesteps)}")
        nxt = cands[i + 1] if i + 1 < len(cands) else None
        if nxt is None:
            raise RecordError(f"{why}; no other valid checkpoint in {ck_dir}: restore it, or pass --restart to "
                              f"train {out} from step 0")
        notes.append(f"checkpoint at {rec['num_timesteps']} steps unusable ({why}); "
                     f"falling back to the older one at {nxt['num_timesteps']} steps")
    raise AssertionError("unreachable")  # pragma: no cover


def record_history(rr: RunRecords, run_info: dict, ck: dict | None, warn: Callable[[str], None]) -> None:
    """Carry the history that run.json keeps across sessions into ``run_info``: the changes of the
    env's RK4 step (servo: 1 ms -> 0.25 ms), each with the step count it took effect at."""
    old = rr.old
    if not rr.resume or old is None:
        return
    if "rk4_step" in run_info and old.get("rk4_step") != run_info["rk4_step"]:
        changes = list(old.get("rk4_step_changes", []))
        changes.append({"at_timesteps": ck["num_timesteps"] if ck else 0, "from": old.get("rk4_step"),
                        "to": run_info["rk4_step"]})
        run_info["rk4_step_changes"] = changes
        warn(f"--resume: {rr.out} was trained with RK4 step {old.get('rk4_step') or 'unrecorded'}, "
             f"continues with {run_info['rk4_step']:.3g} s")
    elif old.get("rk4_step_changes"):
        run_info["rk4_step_changes"] = old["rk4_step_changes"]
    history = list(old.get("hyperparam_changes", [])) if ck is not None else []
    if ck is not None and rr.hyper_changes:
        history.append({"at_timesteps": int(ck["num_timesteps"]), "changes": rr.hyper_changes})
        warn(f"--resume: {rr.out} continues with " + ", ".join(
            f"{k}={c['to']!r} (was {c['from']!r})" for k, c in rr.hyper_changes.items()))
    if history:
        run_info["hyperparam_changes"] = history


def apply_hyper_changes(model: Any, changes: dict) -> None:
    """Give a loaded model the changed hyperparameters it can take (:data:`APPLIED_ON_RESUME`): a new
    ``learning_rate`` (a number or ``lin_<x>``; None: the algorithm's default) becomes its schedule,
    which SB3 applies to every optimiser at each update. The others act on the trainer, not the model.
    """
    if "learning_rate" in changes:
        from swimenv.rl.config import parse_schedule

        to = changes["learning_rate"]["to"]
        if to is None:
            to = inspect.signature(type(model).__init__).parameters["learning_rate"].default
        model.learning_rate = parse_schedule(to)
        model._setup_lr_schedule()


def check_logs(rr: RunRecords, ck: dict | None) -> None:
    """Before anything is written: the learning curve of a run resumed from ``ck`` must be readable and
    hold the checkpoint's evaluations (:func:`~swimenv.rl.records.check_eval_csv`).

    :raises RecordError: eval.csv damaged, or missing while the checkpoint records evaluations.
    """
    if ck is None:
        return
    path = rr.out / "eval.csv"
    n = ck.get("evaluations")
    why = check_eval_csv(path, int(ck["num_timesteps"]), None if n is None else int(n))
    if why is not None:
        raise RecordError(f"{path}: {why}; restore it, or pass --restart to train {rr.out} from step 0")


def discard_run(out: Path) -> list[str]:
    """Remove the records of the run in ``out`` (:data:`RUN_RECORDS` only: nothing else in the folder);
    returns what was removed."""
    removed = []
    for name in RUN_RECORDS:
        p = Path(out) / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
        else:
            continue
        removed.append(name)
    return removed


@dataclass(frozen=True)
class Rewound:
    """Where a session starts, once the logs are cut back to its checkpoint.

    :ivar start: env steps of the checkpoint (0: a fresh start). :ivar wall_before: wall time of the
        earlier sessions (s). :ivar best: the best evaluation's mean reward so far (-inf: none).
    :ivar best_at: its step. :ivar next_eval: the step of the next evaluation.
    :ivar evaluations: evaluations so far.
    """

    start: int
    wall_before: float
    best: float
    best_at: int | None
    next_eval: int
    evaluations: int


def rewind_logs(rr: RunRecords, ck: dict | None, eval_freq: int, log: Callable[[str], None]) -> Rewound:
    """Cut eval.csv, best/ and monitor/ back to the checkpoint ``ck`` resumed from; with no checkpoint,
    remove the earlier session's outputs (eval.csv, result.json, model.zip, monitor/, best/, tb/)."""
    out = rr.out
    mon_dir = out / "monitor"
    if ck is not None:
        S = int(ck["num_timesteps"])
        log(f"resuming {out} from the checkpoint at {S} steps ({Path(ck['model']).name})")
        if "monitor" in ck:
            trim_monitors(mon_dir, ck.get("monitor"))
        truncate_csv(out / "eval.csv", S)
        best, best_at = restore_best(out / "best", S)
        if best == -math.inf and ck.get("best_mean_reward") is not None and (out / "best" / "model.zip").is_file():
            best = float(ck["best_mean_reward"])  # a run from before best/ kept its history
        next_eval = (S // eval_freq + 1) * eval_freq if eval_freq > 0 else 0
        return Rewound(S, float(ck.get("wall_seconds") or 0.0), best, best_at, next_eval,
                       int(ck.get("evaluations") or 0))
    if rr.resume and rr.has_run:
        log(f"{out} has no checkpoint yet (stopped before its first one): training from step 0 (the "
            "evaluations and training episodes of that session are discarded with its work)")
    elif rr.resume:
        log(f"{out}: nothing to resume, starting a new run")
    for p in (out / "eval.csv", out / "result.json", out / "model.zip", out / "model.vecnormalize.pkl"):
        if p.exists():
            p.unlink()
    for d in (mon_dir, out / "best", out / "tb"):
        if d.is_dir():
            shutil.rmtree(d)
    return Rewound(0, 0.0, -math.inf, None, eval_freq, 0)
