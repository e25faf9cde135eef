"""The one place that names the RL layer's algorithms, training modes and exploration noises.

Every other module (:mod:`swimenv.rl.records`, :mod:`swimenv.rl.config`, :mod:`swimenv.rl.train`,
:mod:`swimenv.rl.noise`, :mod:`swimenv.rl.evaluate`, the ``swimenv train`` command) imports the names
from here instead of spelling them; adding an algorithm or a mode is an edit of this file (and of
``baselines/<algo>.yml``).

* **Algorithms** (``--algo``): ``ppo`` (on-policy), ``sac``, ``td3`` (Stable-Baselines3), ``tqc``,
  ``crossq`` (sb3-contrib), off-policy (they keep a replay buffer, saved with their checkpoints).
  :data:`ALGOS` maps a name to its class, imported on first use (``ALGOS["sac"]``).
* **Training modes** (``--mode``): how the agent acts on the env, and the env's ``action_mode`` it
  implies (:data:`MODE_ACTION_MODE`): ``torque`` (joint torques), ``servo`` (servo set points),
  ``residual`` (a bounded torque correction to the expert's, :class:`swimenv.rl.residual.ResidualVecEnv`),
  ``gait`` (one stroke's joint phasors and frequency per decision), ``oscillator`` (per-joint amplitudes and
  phase offsets and one frequency of a continuous oscillator, every decision: ``action_mode="oscillator"``).
* **Exploration noises** (``--noise``): ``white``, ``pink``, ``gsde``, and the pairs with the
  algorithms that are supported (:data:`SUPPORTED_NOISES`), with the reason for each refused pair.

This module imports nothing heavy (no torch, no SB3: the classes are imported on use), so the CLI's
``--help`` can use it.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "ALGOS",
    "ALGO_NAMES",
    "DEFAULT_ALGO",
    "DEFAULT_MODE",
    "DEFAULT_NOISE",
    "DEMOS_ALGO",
    "DEMOS_MODE",
    "MODES",
    "MODE_ACTION_MODE",
    "NOISES",
    "OFF_POLICY_ALGOS",
    "RESIDUAL_MODE",
    "PINK_ACTION_NOISE_ALGOS",
    "PINK_ALGOS",
    "SUPPORTED_NOISES",
    "TUNE_MODES",
    "check_algo",
    "check_mode",
    "mode_env_kwargs",
    "unsupported_noise_reason",
]

# ---------------------------------------------------------------------------- algorithms
_ALGO_PATHS: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "tqc": ("sb3_contrib", "TQC"),
    "crossq": ("sb3_contrib", "CrossQ"),
}
ALGO_NAMES: tuple[str, ...] = tuple(_ALGO_PATHS)
OFF_POLICY_ALGOS: tuple[str, ...] = ("sac", "td3", "tqc", "crossq")  # keep a replay buffer
DEFAULT_ALGO = "ppo"


class _LazyAlgos(dict):
    """Algorithm name -> SB3 class, imported on first use (``ALGOS["sac"]``); ``ALGOS.names()``."""

    @staticmethod
    def names() -> tuple[str, ...]:
        return ALGO_NAMES

    def __contains__(self, key) -> bool:
        return key in _ALGO_PATHS

    def __missing__(self, key):
        if key not in _ALGO_PATHS:
            raise KeyError(f"unknown algorithm {key!r} (supported: {', '.join(ALGO_NAMES)})")
        mod, name = _ALGO_PATHS[key]
        cls = getattr(importlib.import_module(mod), name)
        self[key] = cls
        return cls


ALGOS: dict[str, Any] = _LazyAlgos()


def check_algo(algo: str, flag: str = "--algo") -> str:
    """``algo`` if it is a known algorithm name.

    :param algo: the name given. :param flag: how the caller names the argument (in the message).
    :raises ValueError: one line naming ``flag`` and the known names.
    """
    if algo not in ALGOS:
        raise ValueError(f"{flag} must be one of {', '.join(ALGO_NAMES)}, got {algo!r}")
    return algo


# ---------------------------------------------------------------------------- training modes
MODE_ACTION_MODE: dict[str, str] = {"torque": "torque", "servo": "servo", "residual": "torque", "gait": "gait",
                                   "oscillator": "oscillator"}
MODES: tuple[str, ...] = tuple(MODE_ACTION_MODE)
DEFAULT_MODE = "torque"
RESIDUAL_MODE = "residual"  # the mode whose env gets the expert wrapper (ResidualVecEnv)
TUNE_MODES: tuple[str, ...] = ("torque", "servo")  # rl-zoo's tuner makes plain Gymnasium envs
DEMOS_ALGO, DEMOS_MODE = "ppo", "torque"  # behaviour cloning fills a torque-mode PPO policy


def check_mode(mode: str, flag: str = "--mode") -> str:
    """``mode`` if it is a known training mode.

    :param mode: the name given. :param flag: how the caller names the argument (in the message).
    :raises ValueError: one line naming ``flag`` and the known modes.
    """
    if mode not in MODE_ACTION_MODE:
        raise ValueError(f"{flag} must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def mode_env_kwargs(mode: str) -> dict:
    """The env kwargs a training mode implies (servo agents act through the servo, gait agents through
    the per-stroke gait interface, torque and residual agents set torques).

    :raises ValueError: an unknown mode.
    """
    if mode not in MODE_ACTION_MODE:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    return {"action_mode": MODE_ACTION_MODE[mode]}


# ---------------------------------------------------------------------------- exploration noises
NOISES: tuple[str, ...] = ("white", "pink", "gsde")
DEFAULT_NOISE = "white"
SUPPORTED_NOISES: dict[str, tuple[str, ...]] = {
    "ppo": ("white", "gsde"),
    "sac": ("white", "pink", "gsde"),
    "td3": ("white", "pink"),
    "tqc": ("white", "pink", "gsde"),
    "crossq": ("white", "pink"),
}
PINK_ALGOS: tuple[str, ...] = ("sac", "tqc", "crossq")  # stochastic actors whose action_dist is replaced
PINK_ACTION_NOISE_ALGOS: tuple[str, ...] = ("td3",)  # deterministic actors: pink action noise added
_UNSUPPORTED_WHY = {
    ("ppo", "pink"): "PPO's likelihood ratio needs actions drawn from its own white Gaussian policy",
    ("td3", "gsde"): "TD3's actor is deterministic (gSDE perturbs a stochastic actor's weights)",
    ("crossq", "gsde"): "sb3-contrib's CrossQ does not support gSDE",
}
assert set(SUPPORTED_NOISES) == set(ALGO_NAMES) and set(PINK_ALGOS) | set(PINK_ACTION_NOISE_ALGOS) | set(OFF_POLICY_ALGOS) <= set(ALGO_NAMES)


def unsupported_noise_reason(algo: str, noise: str) -> str:
    """Why the pair ``(algo, noise)`` is refused (``"not implemented"`` when no reason is recorded)."""
    return _UNSUPPORTED_WHY.get((algo, noise), "not implemented")
