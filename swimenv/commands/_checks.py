"""Input checks shared by the ``swimenv`` subcommands: each raises :class:`ValueError` with one line
that names the flag and its allowed range (``swimenv.cli.main`` prints it and exits 2).

The bounds keep every command within memory and minutes on a laptop; each command states its
bounds in its ``--help``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["int_in", "float_in", "swimenv_env_id", "merge_env_flags", "writable_file", "writable_dir",
           "episode_steps", "MAX_BODY_STEPS"]

# Evaluations and demonstrations keep every step of every episode in memory: at most this many
# body-steps (episodes x steps per episode) per call (~0.5 GB and a few minutes at n = 18).
MAX_BODY_STEPS = 2_000_000


def int_in(flag: str, value, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi], else ValueError naming ``flag``.

    :param flag: the option, e.g. ``--links``.
    :param value: the parsed value.
    :param lo: smallest allowed value; :param hi: largest.
    """
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{flag} must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def float_in(flag: str, value, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    """``value`` as a finite float in [lo, hi] (or (lo, hi] with ``lo_open``), else ValueError naming ``flag``.

    :param flag: the option; :param value: the parsed value.
    :param lo: lower bound; :param hi: upper bound; :param lo_open: exclude ``lo``.
    :param unit: unit for the message (``s``, ``rad/s`` ...).
    """
    u = f" {unit}" if unit else ""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (lo < value if lo_open else lo <= value) and value <= hi
    if not ok:
        lb = "(" if lo_open else "["
        raise ValueError(f"{flag} must be a finite number in {lb}{lo:g}, {hi:g}]{u}, got {value!r}")
    return float(value)


def swimenv_env_id(env_id: str, flag: str = "--env") -> str:
    """``env_id`` if it is a registered swimenv id (``swimenv/...``), else ValueError listing them.

    The commands drive swimenv bodies (``env.unwrapped.core``); other Gymnasium ids are refused here
    rather than failing deep inside with a traceback.
    """
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)

    known = [k for k in gym.registry if k.startswith("swimenv/")]
    if env_id in known:
        return env_id
    what = "not a swimenv env" if env_id in gym.registry else "unknown env id"
    raise ValueError(f"{flag} {env_id!r}: {what}; this command takes a swimenv id ({', '.join(known)})")


def merge_env_flags(kwargs: dict, **flags) -> dict:
    """Merge the dedicated flags (``--cost``, ``--dynamics``, ``--mode`` ...) into the ``--env-kwarg`` dict.

    A flag and an ``--env-kwarg`` that set the same env kwarg to different values contradict each
    other: refused (neither wins silently).

    :param kwargs: the parsed ``--env-kwarg KEY=VALUE`` pairs.
    :param flags: ``env_kwarg_name=(flag_name, value)``; a value of None means the flag was not given.
    """
    out = dict(kwargs)
    for key, (flag, val) in flags.items():
        if val is None:
            continue
        if key in out and out[key] != val:
            raise ValueError(f"{flag} {val} contradicts --env-kwarg {key}={out[key]}: give one of them")
        out[key] = val
    return out


def _check_dir_writable(d: Path, flag: str, what: str) -> None:
    # the nearest existing ancestor must be a writable directory (the rest is created)
    p = d
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if not p.is_dir():
        raise ValueError(f"{flag} {what}: {p} is not a directory")
    if not os.access(p, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {what}: the folder {p} is not writable")


def writable_file(path: str | os.PathLike, flag: str) -> Path:
    """Check, before any work is done, that ``path`` can be written (its folder exists or can be created).

    :param path: the output file; :param flag: the option naming it.
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{flag} {path}: is a directory, expected a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{flag} {path}: the file is not writable")
    _check_dir_writable(p.parent if str(p.parent) else Path("."), flag, str(path))
    return p


def writable_dir(path: str | os.PathLike, flag: str) -> Path:
    """Check, before any work is done, that the folder ``path`` exists and is writable or can be created."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{flag} {path}: exists and is not a directory")
    _check_dir_writable(p, flag, str(path))
    return p


def episode_steps(env_id: str, env_kwargs: dict) -> int:
    """Control steps of one episode of ``env_id`` with ``env_kwargs`` (the env validates the kwargs)."""
    import gymnasium as gym

    env = gym.make(env_id, **env_kwargs)
    try:
        return int(env.unwrapped.core.max_steps)
    finally:
        env.close()
