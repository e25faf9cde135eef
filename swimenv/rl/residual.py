"""Residual RL on top of the expert: the env receives the expert's action plus a bounded correction.

:class:`ResidualVecEnv` wraps an SB3 ``VecEnv`` of our swimmer (torque or servo mode). At every
step it asks the expert (any object with SB3's ``predict(obs, state, episode_start,
deterministic)``) for its action ``a_e`` on the raw observation and sends

    a = clip(a_e + scale * clip(a_rl, -1, 1), -1, 1)

to the env, where ``a_rl`` in [-1, 1] is the agent's action. ``scale`` is the bound of the
correction as a fraction of each joint's action range (0.2 = up to 20% of the per-joint torque
limit in torque mode). PPO's Gaussian policy starts with a mean of about 0, so a fresh residual
agent starts as the expert. The agent's observation is the env's observation followed by the
expert's action (``include_expert_action``, on by default): the expert's action carries the gait
phase, which the body state alone gives only ambiguously.

With ``expert="hold"`` the base is no gait at all: a joint PD that holds the nominal posture (the
expert's gains, no stroke, no feedforward). That is the stabilising inner loop a torque-mode agent
trained from scratch needs (issue 20 item 4): raw torques of 1 % of the range as white noise end an
episode by self-contact within 0.3 s, because nothing restores a light link's angle; on the hold, noise
of 10 % of the range leaves the body near its posture for 2 s. The agent's correction (``scale`` 1:
the whole range) is then the stroke, learned from nothing.

The wrapper sits below VecNormalize (the expert needs raw observations). ``info["expert_action"]``
holds the expert part and ``info["residual_action"]`` the applied correction, both in action units.

Imports stable-baselines3 (the RL layer); the expert itself is pure numpy.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

__all__ = ["ResidualVecEnv", "make_expert_for"]


def make_expert_for(env, matched: bool | str = "auto"):
    """The expert for ``env`` (a swimenv env, native vector env or SB3-adapted VecEnv).

    :param matched: True = speed-matched, False = the paper's gait, ``"auto"`` = speed-matched on
        the nonlinear body and the paper's gait on the bilinear one (where it is optimal and
        already reaches the target speed), ``"hold"`` = no gait: the expert's joint PD holding the
        nominal posture (amplitude scale 0, no feedforward).
    """
    from swimenv.expert import ExpertPolicy, _core_of

    if matched == "hold":
        kw = {"scale": 0.0, "feedforward": False}
        try:
            return ExpertPolicy.from_env(env, **kw)
        except TypeError:
            envs = getattr(env, "envs", None)
            if not envs:
                raise
            return ExpertPolicy.from_env(envs[0], **kw)

    if matched == "auto":
        try:
            dyn = _core_of(env).cfg.dynamics
        except TypeError:
            envs = getattr(env, "envs", None)
            dyn = _core_of(envs[0]).cfg.dynamics if envs else "nonlinear"
        if dyn == "bilinear":
            return ExpertPolicy.from_env(env, matched=False)
        try:
            return ExpertPolicy.from_env(env, matched=True)
        except ValueError as exc:  # e.g. the target speed is out of reach of any amplitude scale
            import warnings

            warnings.warn(f"residual expert: speed-matched expert unavailable ({exc}); using the paper's gait",
                          stacklevel=2)
            return ExpertPolicy.from_env(env, matched=False)

    try:
        return ExpertPolicy.from_env(env, matched=matched)
    except TypeError:
        envs = getattr(env, "envs", None)  # SB3 DummyVecEnv of single swimmer envs
        if not envs:
            raise
        return ExpertPolicy.from_env(envs[0], matched=matched)


class ResidualVecEnv(VecEnvWrapper):
    """Expert action + bounded learned correction (see the module docstring).

    :param venv: the SB3 VecEnv of the swimmer (raw observations, Box action space in [-1, 1]).
    :param expert: the base policy (``predict(obs, state, episode_start, deterministic=True)``), or
        ``"matched"`` / ``"plain"`` / ``"auto"`` / ``"hold"``: the speed-matched / paper's expert built for
        ``venv``'s env, ``auto`` = matched on nonlinear and plain on bilinear dynamics, ``hold`` = a PD
        that holds the nominal posture, no gait (the form used by ``vec_env_wrapper`` entries of
        ``baselines/*.yml``, also by rl-zoo).
    :param scale: bound of the correction as a fraction of the action range, in (0, 2].
    :param include_expert_action: append the expert's action to the observation.
    """

    def __init__(self, venv: VecEnv, expert="auto", scale: float = 0.2, include_expert_action: bool = True) -> None:
        if isinstance(expert, str):
            if expert not in ("matched", "plain", "auto", "hold"):
                raise ValueError(f"residual expert must be 'matched', 'plain', 'auto' or 'hold', got {expert!r}")
            expert = make_expert_for(venv, matched={"matched": True, "plain": False, "auto": "auto",
                                                    "hold": "hold"}[expert])
        if not (np.isfinite(scale) and 0 < scale <= 2):
            raise ValueError(f"residual scale must be in (0, 2], got {scale!r}")
        act = venv.action_space
        if not isinstance(act, spaces.Box):
            raise ValueError("ResidualVecEnv needs a Box action space")
        self._low = act.low.astype(np.float64)
        self._high = act.high.astype(np.float64)
        self._half = 0.5 * (self._high - self._low)
        obs_space = venv.observation_space
        self.include_expert_action = bool(include_expert_action)
        if self.include_expert_action:
            obs_space = spaces.Box(
                low=np.concatenate([obs_space.low, act.low]).astype(np.float32),
                high=np.concatenate([obs_space.high, act.high]).astype(np.float32),
                dtype=np.float32,
            )
        action_space = spaces.Box(-1.0, 1.0, shape=act.shape, dtype=np.float32)
        super().__init__(venv, observation_space=obs_space, action_space=action_space)
        self.expert = expert
        self.scale = float(scale)
        self._state = None
        self._expert_action = np.zeros((venv.num_envs,) + act.shape, dtype=np.float64)

    # ---------------------------------------------------------------- helpers
    def _expert(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        a, self._state = self.expert.predict(obs, state=self._state, episode_start=starts, deterministic=True)
        a = np.asarray(a, dtype=np.float64).reshape(self._expert_action.shape)
        return np.clip(a, self._low, self._high)

    def _augment(self, obs: np.ndarray, a_e: np.ndarray) -> np.ndarray:
        if not self.include_expert_action:
            return obs
        return np.concatenate([obs, a_e.astype(obs.dtype, copy=False)], axis=-1).astype(np.float32)

    # ---------------------------------------------------------------- VecEnv API
    def reset(self):
        obs = self.venv.reset()
        self._state = None
        self._expert_action = self._expert(obs, np.ones(self.num_envs, dtype=bool))
        return self._augment(obs, self._expert_action)

    def step_async(self, actions: np.ndarray) -> None:
        a_rl = np.clip(np.asarray(actions, dtype=np.float64).reshape(self._expert_action.shape), -1.0, 1.0)
        self._correction = self.scale * a_rl * self._half
        a = np.clip(self._expert_action + self._correction, self._low, self._high)
        self._applied_expert = self._expert_action
        self.venv.step_async(a.astype(np.float32))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            info["expert_action"] = self._applied_expert[i].copy()
            info["residual_action"] = self._correction[i].copy()
            term = info.get("terminal_observation")
            if term is not None:  # bootstrap on the terminal state with the last expert action
                info["terminal_observation"] = self._augment(np.asarray(term)[None], self._applied_expert[i][None])[0]
        # obs after an episode end is already the reset observation: restart the expert there
        self._expert_action = self._expert(obs, np.asarray(dones, dtype=bool))
        return self._augment(obs, self._expert_action), rewards, dones, infos
