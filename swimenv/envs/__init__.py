"""Gymnasium environments of the swimmer (imports gymnasium and numpy, never torch).

* :class:`SwimmerEnv`: one body (``gymnasium.make("swimenv/Jellyfish-v0")``).
* :class:`SwimmerVectorEnv`: N bodies as one batched computation
  (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).
* :mod:`swimenv.envs.config`: the validated kwargs (:class:`SwimmerConfig`, their bounds);
  :mod:`swimenv.envs.model_cache`: the derived model, cached (:func:`build_model`);
  :mod:`swimenv.envs.core`: the batched core both envs use; :mod:`swimenv.envs.render`: drawing.
* :mod:`swimenv.envs.gait_mode`, :mod:`swimenv.envs.oscillator`: the per-stroke gait and the policy-driven
  oscillator action modes.

Registered ids (after ``import swimenv``, or as ``"swimenv:swimenv/Jellyfish-v1"``):
``swimenv/Jellyfish-v1`` (U posture) and ``swimenv/Leech-v1`` (straight chain), the v1 reward
(docs/reward.md); ``-v0``: the reward of the study's committed runs.
"""

from swimenv.envs.core import SwimmerConfig, SwimmerCore, build_model
from swimenv.envs.registration import ENV_IDS, register_envs
from swimenv.envs.swimmer import SwimmerEnv
from swimenv.envs.vector import SwimmerVectorEnv

__all__ = ["SwimmerEnv", "SwimmerVectorEnv", "SwimmerConfig", "SwimmerCore", "build_model", "ENV_IDS",
           "register_envs"]
