"""A PPO policy with a linear path from the env's clock to the action mean, started at a random stroke (issue 20).

With ``phase_clock`` the observation ends in sin psi, cos psi of a clock psi = omega_c t. A policy whose mean is a
linear map of these two entries commands a one-harmonic stroke at the clock's frequency; through the servo that
is a gait. The mean speed is quadratic in the stroke (v ~ B^H Q B, the paper's eigenproblem), so at B = 0 (SB3's
initial policy: orthogonal init, gain 0.01 on the action layer) the expected return's gradient in B vanishes: the
zero-stroke saddle. :class:`ClockStrokePolicy` adds that map explicitly,

    mean(obs) = action_net(latent_pi(obs)) + B [s_1, s_2]^T,      B in R^(l x 2), trainable,

with [s_1, s_2] the observation's last two entries as the policy sees them (after VecNormalize: ~sqrt(2) sin psi,
sqrt(2) cos psi), and B drawn at random with entries of standard deviation ``stroke_init`` (in action units:
each joint's initial set-point stroke then has an amplitude of about 2 ``stroke_init`` of its range; random
phases across joints). So the initial policy strokes at the clock's frequency with a random shape, off the
saddle, where the gradient in B is ~ Q B: no expert, no demonstration and no optimum in the loop. B is drawn
from torch's generator, which SB3 seeds with the run's seed.

Use it with ``--env-kwarg phase_clock=...`` and ``--hyper policy=swimenv.rl.clock_policy:ClockStrokePolicy``
(its kwarg ``stroke_init`` in ``policy_kwargs``), in torque or servo mode, where the clock's two entries end the
observation (in oscillator mode the oscillator's state follows them). Continuous (Box) actions only; gSDE is
refused (its noise is built on the latent features alone).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

__all__ = ["ClockStrokePolicy", "CLOCK_DIMS"]

CLOCK_DIMS = 2  # sin, cos of the clock: the observation's last two entries (swimenv.envs.swimmer)


class ClockStrokePolicy(ActorCriticPolicy):
    """SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` plus a trainable linear clock path
    to the action mean, drawn at random (module docstring).

    :param stroke_init: standard deviation of the clock path's initial weights, in action units, >= 0
        (0: the path starts at zero, SB3's saddle).
    :param args, kwargs: those of :class:`~stable_baselines3.common.policies.ActorCriticPolicy`.
    :raises ValueError: a negative or non-finite ``stroke_init``, gSDE, non-Box actions, or an observation whose
        last two entries are not bounded by +-1 (no ``phase_clock``).
    """

    def __init__(self, *args: Any, stroke_init: float = 0.05, **kwargs: Any) -> None:
        stroke_init = float(stroke_init)
        if not (stroke_init >= 0 and stroke_init < float("inf")):
            raise ValueError(f"stroke_init must be a finite number >= 0 (action units), got {stroke_init!r}")
        if kwargs.get("use_sde"):
            raise ValueError("ClockStrokePolicy does not support gSDE (use_sde=True): use white noise")
        self.stroke_init = stroke_init
        self._clock: th.Tensor | None = None
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError(f"ClockStrokePolicy needs continuous (Box) actions, got {self.action_space}")
        space = self.observation_space
        if (len(space.shape) != 1 or space.shape[0] < CLOCK_DIMS + 1
                or not (np.all(space.high[-CLOCK_DIMS:] == 1.0) and np.all(space.low[-CLOCK_DIMS:] == -1.0))):
            raise ValueError("ClockStrokePolicy needs an observation that ends in the clock's sin, cos (bounds -1, 1): "
                             f"make the env with phase_clock in torque or servo mode (got {space})")
        act_dim = int(self.action_space.shape[0])
        self.clock_net = nn.Linear(CLOCK_DIMS, act_dim, bias=False)
        with th.no_grad():
            self.clock_net.weight.normal_(0.0, self.stroke_init)
        # the optimiser was built over the parameters before clock_net existed: rebuild it over all of them
        self.optimizer = self.optimizer_class(self.parameters(), lr=self._lr_at_build, **self.optimizer_kwargs)

    def _build(self, lr_schedule) -> None:
        self._lr_at_build = lr_schedule(1)
        super()._build(lr_schedule)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(stroke_init=self.stroke_init)
        return data

    def extract_features(self, obs, features_extractor=None):
        """The features of SB3's policy; the clock's two entries are kept for the action mean."""
        self._keep_clock(obs)
        if features_extractor is None:
            return super().extract_features(obs)
        return super().extract_features(obs, features_extractor)

    def get_distribution(self, obs):
        """SB3's (which bypasses :meth:`extract_features`), with the clock's entries kept first."""
        self._keep_clock(obs)
        return super().get_distribution(obs)

    def _keep_clock(self, obs) -> None:
        pre = obs if isinstance(obs, th.Tensor) else th.as_tensor(obs)
        self._clock = pre[..., -CLOCK_DIMS:].float()

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor):
        mean_actions = self.action_net(latent_pi)
        if self._clock is not None:
            mean_actions = mean_actions + self.clock_net(self._clock)
        return self.action_dist.proba_distribution(mean_actions, self.log_std)
