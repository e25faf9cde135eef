"""A PPO policy whose initial action mean is a random constant: a random stroke for the per-stroke gait interface
(issue 20).

In ``action_mode="gait"`` an action is the next stroke's joint phasors and frequency (:mod:`swimenv.envs.gait_mode`),
a = 0 is no stroke, and the mean speed is quadratic in the stroke (v ~ B^H Q B, the paper's eigenproblem; v(-B) =
v(B), a half-period shift). SB3's initial policy (orthogonal init, gain 0.01 on the action layer, a zero bias) puts
its mean at a ~ 0: the zero-stroke saddle, where the expected return's gradient in the mean vanishes by that
symmetry. :class:`RandomStrokePolicy` draws the action layer's bias at random, entries of standard deviation
``stroke_init`` in action units, so the initial policy strokes with a random shape (and a frequency offset of
``gait_omega_range ** b``, b the last entry's bias), off the saddle, where the gradient in the mean is ~ Q B: no
expert, no demonstration and no optimum in the loop. The bias is drawn from torch's generator, which SB3 seeds with
the run's seed. Its weights (the state feedback) keep SB3's initialisation.

Use it with ``--hyper policy=swimenv.rl.stroke_policy:RandomStrokePolicy`` (its kwarg ``stroke_init`` in
``policy_kwargs``). It works for any Box action space (in servo or torque mode it is a random constant set point
or torque); the gait interface is what it is for.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = ["RandomStrokePolicy"]


class RandomStrokePolicy(ActorCriticPolicy):
    """SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` with the action layer's bias drawn at
    random (module docstring).

    :param stroke_init: standard deviation of the action layer's initial bias, in action units, >= 0 (0: SB3's
        zero bias, the saddle).
    :param args, kwargs: those of :class:`~stable_baselines3.common.policies.ActorCriticPolicy`.
    :raises ValueError: a negative or non-finite ``stroke_init``, or non-Box actions.
    """

    def __init__(self, *args: Any, stroke_init: float = 0.05, **kwargs: Any) -> None:
        stroke_init = float(stroke_init)
        if not (stroke_init >= 0 and stroke_init < float("inf")):
            raise ValueError(f"stroke_init must be a finite number >= 0 (action units), got {stroke_init!r}")
        self.stroke_init = stroke_init
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_space, spaces.Box):
            raise ValueError(f"RandomStrokePolicy needs continuous (Box) actions, got {self.action_space}")
        with th.no_grad():  # after SB3's init (which zeroes the bias); the optimiser already holds the parameter
            self.action_net.bias.normal_(0.0, self.stroke_init)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(stroke_init=self.stroke_init)
        return data
