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

With ``feedback=False`` the action mean is the clock path alone plus a trainable constant,

    mean(obs) = b + B [s_1, s_2]^T,      b in R^l,

an open-loop one-harmonic gait at the clock's frequency (the paper's class: with v ~ B^H Q B and the power
~ B^H P B, the least-cost stroke at that frequency is the paper's generalised eigenvector of (Q, P), and the
return's gradient in B is a combination of Q B and P B, zero only at B = 0 and along eigenvectors). The action layer's weight is
set to zero and frozen, so the body's state does not reach the action; the value function still sees the whole
observation.

With gSDE (``use_sde=True``) the exploration noise is built on the clock instead of on the latent features:
eps = [s_1, s_2] Theta, Theta in R^(2 x l) drawn every ``sde_sample_freq`` decisions (-1: once a rollout), so the
noise is itself a random one-harmonic stroke held for that time, a perturbation in the space of strokes whose
effect on the return is a whole stroke's, not one decision's (the per-decision white noise's signal on the mean
speed is that of one set point). The sd parameter ``log_std`` is then 2 x l (``full_std``) or 2 x 1.

Use it with ``--env-kwarg phase_clock=...`` and ``--hyper policy=swimenv.rl.clock_policy:ClockStrokePolicy``
(its kwarg ``stroke_init`` in ``policy_kwargs``), in torque or servo mode, where the clock's two entries end the
observation (in oscillator mode the oscillator's state follows them). Continuous (Box) actions only; with gSDE,
``squash_output`` and ``use_expln`` are refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

__all__ = ["ClockStrokePolicy", "CLOCK_DIMS"]

CLOCK_DIMS = 2  # sin, cos of the clock: the observation's last two entries (swimenv.envs.swimmer)


class ClockStrokePolicy(ActorCriticPolicy):
    """SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` plus a trainable linear clock path
    to the action mean, drawn at random (module docstring).

    :param stroke_init: standard deviation of the clock path's initial weights, in action units, >= 0
        (0: the path starts at zero, SB3's saddle).
    :param feedback: False: the action layer's weight is zero and frozen, so the mean is its bias plus the clock
        path (an open-loop harmonic gait, module docstring); True (default): SB3's feedback mean plus the path.
    :param args, kwargs: those of :class:`~stable_baselines3.common.policies.ActorCriticPolicy`.
    :raises ValueError: a negative or non-finite ``stroke_init``, a ``feedback`` that is not a bool, gSDE with
        ``squash_output`` or ``use_expln``, non-Box actions, or an observation whose last two entries are not
        bounded by +-1 (no ``phase_clock``).
    """

    def __init__(self, *args: Any, stroke_init: float = 0.05, feedback: bool = True, **kwargs: Any) -> None:
        stroke_init = float(stroke_init)
        if not isinstance(feedback, (bool, np.bool_)):
            raise ValueError(f"feedback must be True or False, got {feedback!r}")
        self.feedback = bool(feedback)
        if not (stroke_init >= 0 and stroke_init < float("inf")):
            raise ValueError(f"stroke_init must be a finite number >= 0 (action units), got {stroke_init!r}")
        if kwargs.get("use_sde") and (kwargs.get("squash_output") or kwargs.get("use_expln")):
            raise ValueError("ClockStrokePolicy's gSDE on the clock takes neither squash_output nor use_expln: "
                             "leave them False")
        self.stroke_init = stroke_init
        self._clock: th.Tensor | None = None
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, (DiagGaussianDistribution, StateDependentNoiseDistribution)):
            raise ValueError(f"ClockStrokePolicy needs continuous (Box) actions, got {self.action_space}")
        space = self.observation_space
        if (len(space.shape) != 1 or space.shape[0] < CLOCK_DIMS + 1
                or not (np.all(space.high[-CLOCK_DIMS:] == 1.0) and np.all(space.low[-CLOCK_DIMS:] == -1.0))):
            raise ValueError("ClockStrokePolicy needs an observation that ends in the clock's sin, cos (bounds -1, 1): "
                             f"make the env with phase_clock in torque or servo mode (got {space})")
        act_dim = int(self.action_space.shape[0])
        if isinstance(self.action_dist, StateDependentNoiseDistribution):  # the noise's features: the clock
            full = self.action_dist.full_std
            self.log_std = nn.Parameter(th.ones(CLOCK_DIMS, act_dim if full else 1) * self.log_std_init)
            self.action_dist.latent_sde_dim = CLOCK_DIMS
        self.clock_net = nn.Linear(CLOCK_DIMS, act_dim, bias=False)
        with th.no_grad():
            self.clock_net.weight.normal_(0.0, self.stroke_init)
            if not self.feedback:  # open loop: only the action layer's bias and the clock path set the mean
                self.action_net.weight.zero_()
        if not self.feedback:
            self.action_net.weight.requires_grad_(False)
        # the optimiser was built over the parameters before clock_net existed: rebuild it over all of them (a
        # frozen action-layer weight gets no gradient, so Adam leaves it at zero)
        self.optimizer = self.optimizer_class(self.parameters(), lr=self._lr_at_build, **self.optimizer_kwargs)

    def _build(self, lr_schedule) -> None:
        self._lr_at_build = lr_schedule(1)
        super()._build(lr_schedule)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(stroke_init=self.stroke_init, feedback=self.feedback)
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
        if isinstance(self.action_dist, StateDependentNoiseDistribution):
            if self._clock is None:
                raise RuntimeError("ClockStrokePolicy: the clock was not kept before the action distribution")
            return self.action_dist.proba_distribution(mean_actions, self.log_std, self._clock)
        return self.action_dist.proba_distribution(mean_actions, self.log_std)
