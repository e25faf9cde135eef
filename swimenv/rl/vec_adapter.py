"""Present the native batched vector env as a Stable-Baselines3 ``VecEnv``.

SB3 cannot take a Gymnasium ``VectorEnv`` directly (its ``VecEnv`` has its own API: ``step_async``
/ ``step_wait``, ``dones``, a list of info dicts, ``terminal_observation``). This adapter steps all
bodies in one batched call of :class:`~swimenv.envs.vector.SwimmerVectorEnv` and translates:

* the vector env is switched to ``AutoresetMode.SAME_STEP`` (SB3's convention: a finished sub-env
  is reset at once, the returned observation is the new episode's first one, and the last
  observation of the old episode is in ``infos[i]["terminal_observation"]``);
* ``infos[i]`` holds the step's info values of body i as Python scalars (for a finished episode,
  those of its last step), plus ``TimeLimit.truncated`` (truncated and not terminated);
* ``seed()`` / ``set_options()`` apply at the next ``reset()``, sub-env i getting ``seed + i``
  (exactly like SB3's DummyVecEnv of single envs, so the same seed gives the same episodes);
* ``get_attr`` / ``env_method`` reach the (shared) vector env: the value is repeated per index.

    >>> import gymnasium as gym, swimenv
    >>> from swimenv.rl.vec_adapter import make_sb3_vec_env
    >>> venv = make_sb3_vec_env("swimenv/Jellyfish-v0", num_envs=4, seed=0, action_mode="servo")
    >>> from stable_baselines3 import PPO; PPO("MlpPolicy", venv).learn(256)

This is the only module of this layer's env plumbing that imports stable-baselines3.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

__all__ = ["SB3VecEnvAdapter", "make_sb3_vec_env"]


def _scalar(x):
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, np.generic):
        return x.item()
    return x


class SB3VecEnvAdapter(VecEnv):
    """An SB3 ``VecEnv`` over a Gymnasium vector env that supports ``SAME_STEP`` autoreset
    (our :class:`~swimenv.envs.vector.SwimmerVectorEnv`, or any vector env already in that mode).

    :param vector_env: the vector env (wrappers are looked through via ``.unwrapped``).
    """

    def __init__(self, vector_env) -> None:
        base = getattr(vector_env, "unwrapped", vector_env)
        mode = getattr(base, "autoreset_mode", None) or base.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            if hasattr(base, "autoreset_mode") and hasattr(base, "core"):
                base.autoreset_mode = AutoresetMode.SAME_STEP
                base.metadata = dict(base.metadata, autoreset_mode=AutoresetMode.SAME_STEP)
            else:
                raise ValueError(f"the vector env must use AutoresetMode.SAME_STEP for SB3, got {mode}")
        self.vector_env = vector_env
        self._base = base
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions: np.ndarray | None = None

    # ----------------------------------------------------------------- core API
    def reset(self) -> VecEnvObs:
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else [s if s is not None else None for s in seeds]
        if seed is not None and any(s is None for s in seed):
            # only some seeds given: draw the others
            rng = np.random.default_rng()
            seed = [int(s) if s is not None else int(rng.integers(2**31)) for s in seed]
        opts = self._options[0] if self._options and self._options[0] else None
        obs, info = self.vector_env.reset(seed=seed, options=opts)
        self.reset_infos = self._split_info(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rew, term, trunc, info = self.vector_env.step(self._actions)
        dones = np.logical_or(term, trunc)
        infos = self._split_info(info)
        if dones.any():
            final_obs = info.get("final_obs")
            final_info = info.get("final_info", {})
            last = self._split_info(final_info) if final_info else None
            for i in np.flatnonzero(dones):
                if last is not None:
                    infos[i] = last[i]
                if final_obs is not None:
                    infos[i]["terminal_observation"] = final_obs[i]
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, np.asarray(rew, dtype=np.float32), dones, infos

    def _split_info(self, info: dict) -> list[dict[str, Any]]:
        keys = [k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")]
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k in keys:
            vals = info[k]
            mask = info.get("_" + k)
            if isinstance(vals, np.ndarray) and vals.dtype != object:
                lst = vals.tolist()
            else:
                lst = [_scalar(v) for v in vals]
            for i in range(self.num_envs):
                if mask is None or mask[i]:
                    out[i][k] = lst[i]
        return out

    def close(self) -> None:
        self.vector_env.close()

    # ----------------------------------------------------------------- attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        n = len(list(self._get_indices(indices)))
        target = self._base
        if not hasattr(target, attr_name) and attr_name == "render_mode":
            return [None] * n
        return [getattr(target, attr_name)] * n

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self._base, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        n = len(list(self._get_indices(indices)))
        result = getattr(self._base, method_name)(*method_args, **method_kwargs)
        return [result] * n

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.vector_env.render())

    def __getstate__(self):
        return self.__dict__.copy()


def make_sb3_vec_env(env, num_envs: int = 1, seed: int | None = None, **kwargs) -> SB3VecEnvAdapter:
    """An SB3 VecEnv stepping all bodies in one batched call.

    :param env: a swimenv id (``"swimenv/Jellyfish-v0"``) or an existing vector env to adapt.
    :param num_envs: number of bodies (when ``env`` is an id).
    :param seed: seed for the first reset (sub-env i gets seed + i); None for random.
    :param kwargs: swimmer arguments (when ``env`` is an id).
    """
    if isinstance(env, str):
        import gymnasium as gym

        import swimenv  # noqa: F401  (registers the ids)

        env = gym.make_vec(env, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    elif kwargs:
        raise TypeError("env kwargs are only accepted together with an env id")
    venv = SB3VecEnvAdapter(env)
    if seed is not None:
        venv.seed(int(seed))
    return venv
