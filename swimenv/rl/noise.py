"""Exploration noise for ``swimenv train --noise white|pink|gsde``.

* ``white``: the algorithm's own exploration. SAC / TQC / CrossQ / PPO sample their Gaussian
  policy independently at every control step; TD3 adds the action noise of rl-zoo's
  ``noise_type`` / ``noise_std`` keys (``NormalActionNoise``, :func:`swimenv.rl.config.zoo_action_noise`).
* ``pink``: temporally correlated noise with power spectrum ~1/f (Eberhard et al., *Pink Noise
  Is All You Need*, ICLR 2023), from the ``pink-noise-rl`` package. SAC / TQC / CrossQ: the
  actor's squashed Gaussian keeps its mean and (learnt) sd, but the unit-variance white draw of the
  reparametrisation ``a = tanh(mu + sd eps)`` is replaced by one sample of a pink process per env
  and action dimension. TD3: ``PinkActionNoise`` of sd ``noise_std`` added to the deterministic
  action. PPO is refused: its likelihood ratio assumes that its actions were drawn from its own
  white Gaussian (the package says it does not fit PPO).
* ``gsde``: generalized state-dependent exploration (Raffin et al., CoRL 2021), SB3's
  ``use_sde=True``; the exploration matrix is resampled every ``sde_sample_freq`` steps (the
  YAML's, else SB3's default -1: once per rollout). PPO, SAC and TQC only (TD3 has no stochastic
  actor; sb3-contrib's CrossQ refuses gSDE).

Several envs (n_envs > 1). ``pink.PinkNoiseDist`` draws ONE noise vector per call and
broadcasts it over the batch, so with 16 envs all bodies would receive the same noise, and the
actor's training batches (``log_prob_from_params``, 256 states) would consume the same process
and cut the rollout's sequence into pieces. :class:`VecPinkNoiseDist` therefore holds one
independent pink process per env (shape ``(n_envs, action_dim, seq_len)``), uses it only for the
actions of the rollout (``actions_from_params`` on a batch of ``n_envs`` states), and keeps SAC's
white reparametrised sample for the losses, whose log-probabilities are those of the Gaussian
(as the package's authors answer for off-policy learning, martius-lab/pink-noise-rl#1). For TD3,
SB3 wraps an action noise into ``VectorizedActionNoise`` by deep copies, which would give every
env the same first pink sequence; :class:`VecPinkActionNoise` builds the per-env noises from
independent generators instead.

Not saved with a model or checkpoint (and so not restored exactly on ``--resume``): the state
of the pink processes (their pre-drawn sequence and position) and of the noise generators. A
resumed run draws fresh sequences from generators seeded by ``(seed, num_timesteps)``; the
statistics of the noise are unchanged. gSDE's exploration matrix is resampled at resume too.

This module imports numpy at import time, and torch, SB3 and ``pink`` lazily.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swimenv.rl.registry import (
    ALGO_NAMES,
    NOISES,
    PINK_ACTION_NOISE_ALGOS,
    PINK_ALGOS,
    SUPPORTED_NOISES,
    unsupported_noise_reason,
)

__all__ = [
    "NOISES",
    "SUPPORTED_NOISES",
    "apply_policy_noise",
    "check_noise",
    "episode_steps",
    "init_actor",
    "noise_algo_kwargs",
]



def supported_pairs() -> str:
    """The supported (algo, noise) pairs, as one line."""
    return "; ".join(f"{a}: {', '.join(n)}" for a, n in SUPPORTED_NOISES.items())


def check_noise(algo: str, noise: str) -> None:
    """Refuse an unsupported (algorithm, noise) pair.

    :param algo: algorithm name (``ppo`` | ``sac`` | ``td3`` | ``tqc`` | ``crossq``).
    :param noise: ``white`` | ``pink`` | ``gsde``.
    :raises ValueError: one line naming both, why, and the supported pairs.
    """
    if noise not in NOISES:
        raise ValueError(f"--noise must be one of {', '.join(NOISES)}, got {noise!r}")
    if algo not in SUPPORTED_NOISES:
        raise ValueError(f"--algo must be one of {', '.join(ALGO_NAMES)}, got {algo!r}")
    if noise not in SUPPORTED_NOISES[algo]:
        why = unsupported_noise_reason(algo, noise)
        raise ValueError(f"--noise {noise} is not supported with --algo {algo} ({why}); "
                         f"supported pairs: {supported_pairs()}")


def episode_steps(venv: Any, core: Any = None) -> int | None:
    """Control steps in one episode: ``core.max_steps`` (episode_seconds / control period) for a
    swimmer, else the first env's ``spec.max_episode_steps`` (stand-in envs); None if unknown."""
    if core is not None and getattr(core, "max_steps", None):
        return int(core.max_steps)
    v = venv
    while v is not None and not hasattr(v, "envs"):
        v = getattr(v, "venv", None)
    try:
        spec = v.envs[0].spec if v is not None else None
        if spec is not None and spec.max_episode_steps:
            return int(spec.max_episode_steps)
    except (AttributeError, IndexError):
        pass
    return None


def _rng(seed: int, stream: int, offset: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(stream), int(offset)])


def noise_algo_kwargs(algo: str, noise: str, *, hp: Any, n_actions: int, n_envs: int, seq_len: int,
                      seed: int, num_timesteps: int = 0) -> dict:
    """The algorithm kwargs the noise needs (``action_noise``, ``use_sde`` ...), given to the constructor.

    :param algo, noise: a pair accepted by :func:`check_noise`.
    :param hp: the :class:`swimenv.rl.config.Hyperparams` (``noise_type``, ``noise_std``, ``algo_kwargs``).
    :param n_actions: action dimension. :param n_envs: bodies stepped together.
    :param seq_len: pink-noise sequence length in control steps (the episode's).
    :param seed: run seed; :param num_timesteps: steps already trained (a resume draws new sequences).
    :raises ValueError: TD3 pink / rl-zoo noise without a positive ``noise_std``.
    """
    check_noise(algo, noise)
    from swimenv.rl.config import zoo_action_noise

    if noise == "gsde":
        return {"use_sde": True}
    if noise == "pink" and algo in PINK_ACTION_NOISE_ALGOS:
        sd = hp.noise_std
        if sd is None or not float(sd) > 0:
            raise ValueError(f"--noise pink with td3 needs noise_std > 0 in the entry {hp.key!r}, got {sd!r}")
        return {"action_noise": make_pink_action_noise(float(sd), seq_len, n_actions, n_envs, seed, num_timesteps)}
    if hp.noise_type is not None:  # rl-zoo's keys: the white action noise of TD3 (or any off-policy algo)
        return {"action_noise": zoo_action_noise(hp.noise_type, hp.noise_std, n_actions)}
    return {}


def make_pink_action_noise(sigma: float, seq_len: int, n_actions: int, n_envs: int, seed: int,
                           num_timesteps: int = 0):
    """TD3's pink noise: ``n_envs`` independent ``pink.PinkActionNoise`` of sd ``sigma`` (see the module doc)."""
    from pink import PinkActionNoise
    from stable_baselines3.common.noise import VectorizedActionNoise

    noises = [PinkActionNoise(sigma, int(seq_len), int(n_actions), rng=_rng(seed, i, num_timesteps))
              for i in range(int(n_envs))]
    if n_envs == 1:
        return noises[0]
    vec = VectorizedActionNoise(noises[0], int(n_envs))  # deep copies ...
    vec.noises = noises  # ... replaced by the independent ones
    return vec


def _pink_dist_class():
    import torch as th
    from pink import ColoredNoiseProcess, PinkNoiseDist

    class VecPinkNoiseDist(PinkNoiseDist):
        """``pink.PinkNoiseDist`` with one pink process per env, used for rollout actions only."""

        def __init__(self, seq_len: int, action_dim: int, n_envs: int, rng: np.random.Generator,
                     epsilon: float = 1e-6) -> None:
            super().__init__(seq_len, action_dim, rng=rng, epsilon=epsilon)
            self.n_envs = int(n_envs)
            self.gen = ColoredNoiseProcess(beta=1, size=(self.n_envs, action_dim, int(seq_len)), rng=rng)
            self._pink = False

        def sample(self) -> th.Tensor:
            mean = self.distribution.mean
            if self._pink and mean.ndim == 2 and mean.shape[0] == self.n_envs:
                eps = th.as_tensor(self.gen.sample(), dtype=mean.dtype, device=mean.device)
                self.gaussian_actions = mean + self.distribution.stddev * eps
                return th.tanh(self.gaussian_actions)
            # SB3's squashed Gaussian: white reparametrised sample (losses, or a batch not from the rollout)
            self.gaussian_actions = self.distribution.rsample()
            return th.tanh(self.gaussian_actions)

        def actions_from_params(self, mean_actions, log_std, deterministic: bool = False):
            self.proba_distribution(mean_actions, log_std)
            if deterministic:
                return self.mode()
            self._pink = True  # the actor's forward(): the behaviour policy
            try:
                return self.sample()
            finally:
                self._pink = False

        def log_prob_from_params(self, mean_actions, log_std):
            self.proba_distribution(mean_actions, log_std)
            action = self.sample()  # white: the Gaussian whose log-probability follows
            return action, self.log_prob(action, self.gaussian_actions)

        def __repr__(self) -> str:
            return f"VecPinkNoiseDist(n_envs={self.n_envs})"

    return VecPinkNoiseDist


def apply_policy_noise(model: Any, algo: str, noise: str, *, n_envs: int, seq_len: int, seed: int,
                       num_timesteps: int = 0) -> None:
    """Install the noise that lives in the policy (pink for SAC / TQC / CrossQ: the actor's
    ``action_dist``) on a built or loaded model; every other pair needs nothing here.

    :param model: the SB3 model. :param algo, noise: as :func:`check_noise`.
    :param n_envs: bodies stepped together. :param seq_len: sequence length in control steps.
    :param seed, num_timesteps: seed the per-env generators (fresh after a resume).
    :raises ValueError: the actor's distribution is not the squashed Gaussian pink noise replaces.
    """
    check_noise(algo, noise)
    if not (noise == "pink" and algo in PINK_ALGOS):
        return
    from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution

    actor = model.actor
    if type(actor.action_dist) is not SquashedDiagGaussianDistribution and \
            type(actor.action_dist).__name__ != "VecPinkNoiseDist":
        raise ValueError(f"--noise pink with --algo {algo}: the actor's distribution is "
                         f"{type(actor.action_dist).__name__}, not the squashed Gaussian pink noise replaces")
    dim = int(actor.action_dist.action_dim)
    actor.action_dist = _pink_dist_class()(int(seq_len), dim, int(n_envs), rng=_rng(seed, 10_000, num_timesteps))


def init_actor(model: Any, log_std_init: float | None, mean_gain: float | None = 0.01) -> None:
    """Start an off-policy actor near zero action with a small sd, as PPO's initial policy is.

    * ``mean_gain``: the weights and bias of the actor's last linear layer (SAC / TQC / CrossQ
      ``actor.mu``, TD3's last layer before its tanh) are scaled by it (PPO's action layer has an
      orthogonal init of gain 0.01). With SB3's default init the initial mean action is ~0.3 of
      the torque range and every torque-mode episode diverges within ~10 control steps.
    * ``log_std_init`` (SAC-style actors with a state-dependent log sd from a linear layer, not
      gSDE): that layer's weights are zeroed and its bias set to it. SB3 passes
      ``policy_kwargs.log_std_init`` to these actors but uses it only with gSDE; without this the
      initial sd is ~1 of the action range, far beyond what the torque-mode bodies survive
      (baselines/ppo.yml: random torques of 5-8% of the limit already diverge).

    Target networks are synchronised (TD3's ``actor_target``). No-op for PPO. Call it on a newly
    built model only (never on a loaded one).
    """
    actor = getattr(model, "actor", None)
    if actor is None:
        return
    import torch as th

    with th.no_grad():
        mu = getattr(actor, "mu", None)
        last = None
        if isinstance(mu, th.nn.Linear):
            last = mu
        elif isinstance(mu, th.nn.Module):
            lins = [m for m in mu.modules() if isinstance(m, th.nn.Linear)]
            last = lins[-1] if lins else None
        if last is not None and mean_gain is not None:
            last.weight.mul_(float(mean_gain))
            last.bias.mul_(float(mean_gain))
        layer = getattr(actor, "log_std", None)
        if log_std_init is not None and not getattr(actor, "use_sde", False) and isinstance(layer, th.nn.Linear):
            layer.weight.zero_()
            layer.bias.fill_(float(log_std_init))
        target = getattr(model, "actor_target", None)
        if target is not None:
            target.load_state_dict(actor.state_dict())
