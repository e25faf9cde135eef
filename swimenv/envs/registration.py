"""Registration of the swimmer ids with Gymnasium (called by ``import swimenv``).

``gymnasium.make("swimenv/Jellyfish-v1")`` after ``import swimenv``, or without the import via
Gymnasium's ``module:id`` form, ``gymnasium.make("swimenv:swimenv/Jellyfish-v1")``; with rl-zoo,
``--gym-packages swimenv``. Every id has a native vector env (``vector_entry_point``). The time
limit is part of the env (``episode_seconds``), so no ``max_episode_steps`` is registered.

Versions (the env docstring's Version History):

* ``-v0``: the quadratic speed penalty, w_speed = 50, a speed average of 6 nominal gait periods,
  2 s episodes. The study's committed runs (``experiments/runs/*-v0``) are v0.
* ``-v1``: :data:`V1_REWARD`: the exact speed penalty w |v̄ - v*| / |v*| (w from the optimum's speed
  multiplier, docs/reward.md) on a speed average of mean delay 1 s, counted after a 2 s warm-up, in
  6 s episodes: the reward's maximiser is the constrained optimum and a periodic gait's return is that
  of its steady strokes (tests/test_reward_v1.py); and :data:`V1_RULES`: on the bilinear body the paper's
  amplitude bound ||theta_hat||^2 <= 10 rad^2 (``amplitude_bound="paper"``: 10 with ``dynamics="bilinear"``,
  none with ``"nonlinear"``), so that eq. (3)'s least-cost gait exists (issue 17 item 4). v0 has no bound.
"""

from __future__ import annotations

import gymnasium

__all__ = ["ENV_IDS", "V1_REWARD", "V1_RULES", "register_envs"]

# the v1 task's reward and episode (issue 20 item 2, issue 18 item 5; docs/reward.md)
V1_REWARD: dict = {"speed_penalty": "exact", "speed_tau": 1.0, "speed_warmup": 2.0, "episode_seconds": 6.0}
# the v1 task's rules beyond v0's (issue 17 item 4): the paper's amplitude bound on the bilinear body
V1_RULES: dict = {"amplitude_bound": "paper"}

ENV_IDS: dict[str, dict] = {
    "swimenv/Jellyfish-v0": {"posture": "u", "target_speed": -0.1},
    "swimenv/Leech-v0": {"posture": "straight", "target_speed": -0.1},
    "swimenv/Jellyfish-v1": {"posture": "u", "target_speed": -0.1, **V1_REWARD, **V1_RULES},
    "swimenv/Leech-v1": {"posture": "straight", "target_speed": -0.1, **V1_REWARD, **V1_RULES},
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
