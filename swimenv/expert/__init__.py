"""The expert: the optimal gait as a reference trajectory and the policy that holds it on the body.

* :mod:`swimenv.expert.reference`: the reference theta*(t), its exact inverse-dynamics feedforward and the
  speed-matched amplitude (pure numpy: no gymnasium, no torch; the envs' gait interface uses it too);
* :mod:`swimenv.expert.policy`: :class:`ExpertPolicy`, which tracks it through an env's own action
  interface (feedforward plus joint PD), and the optimal gaits it can track.
"""

from swimenv.expert.policy import (DEFAULT_KD, DEFAULT_KP, EXPERT_OPTIMAL_STARTS, ExpertPolicy, GaitReference,  # noqa: F401
                                   OptimalGaitReference, SpeedUnreachableError, _core_of, optimal_gait_of)
from swimenv.expert.reference import enforced_speed, feedforward_torque, ramped, speed_matched_scale

__all__ = ["ExpertPolicy", "GaitReference", "OptimalGaitReference", "SpeedUnreachableError", "DEFAULT_KP",
           "DEFAULT_KD", "optimal_gait_of", "EXPERT_OPTIMAL_STARTS", "feedforward_torque", "speed_matched_scale",
           "enforced_speed", "ramped"]
