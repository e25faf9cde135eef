"""The native vector env, :class:`SwimmerVectorEnv`: N swimmers stepped as one batched
computation (the ``vector_entry_point`` of ``swimenv/Jellyfish-v0`` and ``swimenv/Leech-v0``):
one call of the compiled control step (``backend="numba"``, the default when numba imports) or
batched numpy (``backend="numpy"``, the reference).

    >>> import gymnasium as gym, swimenv
    >>> envs = gym.make_vec("swimenv/Jellyfish-v0", num_envs=256, vectorization_mode="vector_entry_point")

Same physics, reward, observation and episode end as :class:`~swimenv.envs.swimmer.SwimmerEnv`
(see its docstring); sub-env i seeded with ``seed + i`` reproduces a single env seeded
``seed + i`` exactly. ``autoreset_mode`` is ``NEXT_STEP`` by default (Gymnasium's default: the
step after an episode ended resets that sub-env, ignores its action and returns reward 0);
``SAME_STEP`` resets at once and puts the last observation and info in ``info["final_obs"]`` /
``info["final_info"]`` (what the SB3 adapter uses). Autoresets reuse the ``options`` of the last
``reset`` call (e.g. ``from_rest``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from swimenv.envs.config import SwimmerArgumentTypeError
from swimenv.envs.core import CoreProperties, SwimmerConfig
from swimenv.envs.gait_mode import make_core
from swimenv.envs.render import SwimmerRenderer
from swimenv.envs.swimmer import action_shape_note, validate_actions, validate_options, validate_seed

__all__ = ["SwimmerVectorEnv", "MAX_NUM_ENVS"]

# The largest batch. Measured at 65,536 bodies (one process, loaded 2-core machine): n_links = 18,
# peak memory 0.44 GB, reset 7 s, a torque step 1.4-2 s; n_links = 100, 1.0 GB, a torque step 12 s
# (a servo step, 20 RK4 substeps, about 20x the kernel's share). 10**8 bodies would need ~30 GB (issue 19).
MAX_NUM_ENVS = 2 ** 16

_INFO_KEYS = ("cost_rate", "v_x", "v_y", "power", "positive_power", "distance", "heading", "diverged", "self_contact",
              "time")


class SwimmerVectorEnv(CoreProperties, VectorEnv):
    """N swimmers as one batched computation; see :class:`~swimenv.envs.swimmer.SwimmerEnv`.

    :param num_envs: number of bodies N, an integer in [1, MAX_NUM_ENVS] (65,536: peak memory
        0.44 GB at n_links = 18, 1.0 GB at n_links = 100, linear in N; a torque step of all of
        them 2 s and 12 s).
    :param autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (or their
        string values or names, in any case: ``"SameStep"``, ``"same_step"``); ``DISABLED`` leaves resets to the caller (``reset(options={"reset_mask": m})``),
        and, like the single env, ``step()`` raises ``RuntimeError`` while a sub-env's episode has
        ended and it has not been reset.
    :param render_mode: ``"rgb_array"``: ``render()`` returns a tuple of frames, one per sub-env.
    :param kwargs: the swimmer arguments (cost, dynamics, action_mode, backend, ...).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **kwargs: Any) -> None:
        if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)):
            raise SwimmerArgumentTypeError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}], got {num_envs!r} "
                                           f"({type(num_envs).__name__})")
        if not 1 <= num_envs <= MAX_NUM_ENVS:
            raise ValueError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}] (the bodies of one batched "
                             f"computation; memory grows linearly with it), got {num_envs!r}")
        if isinstance(autoreset_mode, AutoresetMode):
            mode = autoreset_mode
        else:
            names = {k: m for m in AutoresetMode for k in (m.value.lower(), m.name.lower(),
                                                          m.name.lower().replace("_", ""))}
            mode = names.get(autoreset_mode.lower()) if isinstance(autoreset_mode, str) else None
            if mode is None:
                raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]} (or an "
                                 f"AutoresetMode; any case, or its name), got {autoreset_mode!r}")
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.num_envs = int(num_envs)
        self.config = SwimmerConfig.from_kwargs(**kwargs)
        self.core = make_core(self.config, self.num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.core.l,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        hi = self.core.obs_high
        self.single_observation_space = spaces.Box(-hi, hi, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        self._from_rest = False
        self._renderer: SwimmerRenderer | None = None
        self._all_true = np.ones(self.num_envs, dtype=bool)
        self._action_shape = (self.num_envs, self.core.l)
        self._action_note = f"{self.num_envs} sub-envs, " + action_shape_note(self.config, self.core)

    # ----------------------------------------------------------------- seeding
    def _seed_rngs(self, seed, idx: np.ndarray) -> None:
        if self._rngs is None:
            self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        if seed is None:
            return
        if isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + int(i) for i in idx]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
            seeds = [int(seeds[int(i)]) for i in idx]
        for i, s in zip(idx, seeds):
            self._rngs[int(i)] = seeding.np_random(s)[0]

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Reset all sub-envs (or those of ``options["reset_mask"]``); ``seed`` may be an int
        (sub-env i gets seed + i) or a list of seeds. ``options["from_rest"]`` starts at v = 0."""
        validate_seed(seed, self.num_envs)
        options = validate_options(options, ("from_rest", "reset_mask"))
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = self._all_true
        else:
            mask = np.asarray(mask)
            if mask.dtype != bool or mask.shape != (self.num_envs,) or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) "
                                 "with at least one True")
        if isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        idx = np.flatnonzero(mask)
        self._seed_rngs(seed, idx)
        self._from_rest = bool(options.get("from_rest", False))
        rngs = [self._rngs[i] for i in idx]
        self.core.reset_bodies(idx, rngs, from_rest=self._from_rest)
        self._prev_done[idx] = False
        obs = self.core.observe(self._rngs)
        if self._renderer is not None:
            for i in idx:
                self._renderer.reset(int(i))
        return obs, self._reset_info()

    def _reset_info(self) -> dict[str, Any]:
        c = self.core
        n = c.n
        v = c.y[:, 2 * n + 2:]
        z = np.zeros(self.num_envs)
        info = {"cost_rate": z, "v_x": v[:, 0].copy(), "v_y": v[:, 1].copy(), "power": z.copy(),
                "positive_power": z.copy(), "distance": (c.y[:, 2 * n:2 * n + 2] - c.com0) @ c.direction,
                "heading": c.heading(), "diverged": c.diverged.copy(), "self_contact": c.contact.copy(),
                "time": c.t.copy(), **c.amplitude_info()}
        info.update(c.reset_info_extra() if hasattr(c, "reset_info_extra") else {})  # gait mode's keys
        return self._with_masks(info)

    def _with_masks(self, info: dict) -> dict:
        out = {}
        for k, v in info.items():
            out[k] = v
            out["_" + k] = self._all_true.copy()
        return out

    # ----------------------------------------------------------------- step
    def step(self, actions):
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        a = validate_actions(actions, self._action_shape, self._action_note)
        core = self.core
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._prev_done.any():
            # as the single env: an ended episode (terminated or truncated) is not stepped on
            ended = np.flatnonzero(self._prev_done)
            shown = ", ".join(map(str, ended[:10])) + (", ..." if ended.size > 10 else "")
            raise RuntimeError(f"sub-env(s) {shown} ended their episode (terminated or truncated) and "
                               "autoreset_mode is DISABLED: call reset(options={'reset_mask': mask}) for them "
                               "before step()")
        if mode == AutoresetMode.NEXT_STEP:
            resetting = self._prev_done.copy()
            active = ~resetting
            out = core.step(a, active=active if resetting.any() else None)
            reward, term, trunc = out["reward"], out["terminated"], out["truncated"]
            info = out["info"]
            if resetting.any():
                idx = np.flatnonzero(resetting)
                core.reset_bodies(idx, [self._rngs[i] for i in idx], from_rest=self._from_rest)
                reward = np.where(resetting, 0.0, reward)
                term = term & ~resetting
                trunc = trunc & ~resetting
                ri = self._reset_info()
                info = {k: np.where(resetting, ri[k], v) for k, v in info.items()}
                if self._renderer is not None:
                    for i in idx:
                        self._renderer.reset(int(i))
            obs = core.observe(self._rngs)
            self._prev_done = term | trunc
            return obs, reward, term, trunc, self._with_masks(info)
        out = core.step(a)
        reward, term, trunc, info = out["reward"], out["terminated"], out["truncated"], out["info"]
        obs = core.observe(self._rngs)
        done = term | trunc
        if mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            final_info = {k: v.copy() for k, v in info.items()}
            final_info = {**{k: v for k, v in final_info.items()}, **{"_" + k: done.copy() for k in final_info}}
            core.reset_bodies(idx, [self._rngs[i] for i in idx], from_rest=self._from_rest)
            sub = core.observe([self._rngs[i] for i in idx], idx=idx)
            obs[idx] = sub
            ri = self._reset_info()
            info = {k: np.where(done, ri[k], v) for k, v in info.items()}
            info = self._with_masks(info)
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
            if self._renderer is not None:
                for i in idx:
                    self._renderer.reset(int(i))
            return obs, reward, term, trunc, info
        if mode == AutoresetMode.DISABLED:
            self._prev_done = done  # step() refuses until these are reset
        return obs, reward, term, trunc, self._with_masks(info)

    # ----------------------------------------------------------------- render / close
    def render(self):
        if self.render_mode is None:
            logger.warn('You are calling render method without specifying any render mode; '
                        'pass render_mode="rgb_array".')
            return None
        if self._renderer is None:
            self._renderer = SwimmerRenderer(self.core)
        return tuple(self._renderer.draw(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_renderer"] = None
        return d

    def __repr__(self) -> str:
        sid = self.spec.id if getattr(self, "spec", None) is not None else "Swimmer"
        return f"SwimmerVectorEnv({sid}, num_envs={self.num_envs})"
