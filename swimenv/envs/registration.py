"""Registration of the swimmer ids with Gymnasium (called by ``import swimenv``).

``gymnasium.make("swimenv/Jellyfish-v0")`` after ``import swimenv``, or without the import via
Gymnasium's ``module:id`` form, ``gymnasium.make("swimenv:swimenv/Jellyfish-v0")``; with rl-zoo,
``--gym-packages swimenv``. Both ids have a native vector env (``vector_entry_point``). The time
limit is part of the env (``episode_seconds``), so no ``max_episode_steps`` is registered.
"""

from __future__ import annotations

import gymnasium

__all__ = ["ENV_IDS", "register_envs"]

ENV_IDS: dict[str, dict] = {
    "swimenv/Jellyfish-v0": {"posture": "u", "target_speed": -0.1},
    "swimenv/Leech-v0": {"posture": "straight", "target_speed": -0.1},
}


def register_envs() -> None:
    """Register the ids (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="swimenv.envs.swimmer:SwimmerEnv",
            vector_entry_point="swimenv.envs.vector:SwimmerVectorEnv",
            kwargs=dict(kwargs),
        )
