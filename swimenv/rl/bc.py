"""Behaviour cloning of the expert into an SB3 actor-critic policy (issue 12, expert-bootstrapped RL).

:func:`load_demos` reads a Minari dataset written by ``swimenv demos --out DIR``
(:mod:`swimenv.rl.demos`); :func:`check_demos` refuses a dataset of another interface than the
training env's; :func:`clone_into` initialises a fresh PPO model from it:

1. **Normalisation through the agent's own VecNormalize.** The observation statistics
   (``obs_rms``) are set to the demo observations' mean and variance, and the return statistics
   (``ret_rms``) to those of the running discounted return VecNormalize itself accumulates,
   R_t = gamma R_{t-1} + r_t (reset at each episode start), at the PPO gamma. The policy then
   sees the demonstrations exactly as it will see its own rollouts, and the first PPO rollouts
   move these statistics only by their share of the count.
2. **Actor.** The Gaussian policy's mean is fitted to the expert's actions by minibatch MSE
   (Adam, linearly decaying step), on the normalised observations; whole episodes are held out
   to measure it. Then ``dagger_iterations`` DAgger rounds: bodies of the demos' env act with the
   expert's action with probability ``dagger_beta`` ** round and the policy's mean otherwise, every
   visited state is labelled with the expert's action, and the actor is refitted on the aggregate.
   Plain BC does not hold this open-loop unstable body (the feedback gains are not identified by
   states on the expert's orbit); the rounds put the states the clone drifts into in the data.
3. **Critic.** The value net is pre-fitted to the normalised discounted returns-to-go,
   G_t = sum_k gamma^k r_{t+k} / sqrt(ret_rms.var + eps), with the tail of a truncated episode
   bootstrapped as the stationary orbit's gamma^(T-t) rbar / (1 - gamma) (rbar: the mean
   normalised reward over the last gait period of the truncated episodes). PPO bootstraps time-limit
   truncations too (SB3 adds gamma V(s_T) on ``TimeLimit.truncated``), so the critic it trains
   is this infinite-horizon value; without the tail the target would depend on the time left,
   which the observation does not hold. Without a fitted critic the first advantages are noise
   and the first update undoes the cloned actor (the known pitfall of BC + PPO).
4. **Exploration.** ``log_std`` is set low (default -5: sd 0.0067 of each joint's torque
   range). ``baselines/ppo.yml`` measured why: an sd of e^-3.5 = 0.03 already spins the light links
   past the rate limit from scratch, and white torque noise is paid in the cost (on rate costs
   ~(sd/dt)^2: 51 x the optimum at e^-3.5, 3.8 x at e^-5); around a cloned gait any noise is a
   pure loss, so the fine-tuning starts nearly deterministic and PPO may raise it.

Why not the ``imitation`` package: imitation 1.0.1 (the newest) pins ``stable-baselines3~=2.2.1``
and ``gymnasium~=0.29``; swimenv runs SB3 2.9 and gymnasium 1.x. Its BC is an MSE / log-likelihood
fit of the policy, written here against SB3's policy in a few lines; it fits no critic.

The torque law of the expert depends on time (its gait reference), so a memoryless policy can
clone it only if the observation carries the reference's phase: record and train with
``phase_clock`` = the expert's gait frequency (:func:`expert_clock`). The env's clock is 0 at
reset, like the expert's reference time (reset by ``episode_start``), so the phases agree
(tests/test_bc.py checks it).

Imports torch, gymnasium and minari lazily; nothing from ``experiments``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "BC_DEFAULTS",
    "BCResult",
    "DEFAULT_LOG_STD",
    "DemoSet",
    "check_demos",
    "clone_into",
    "expert_clock",
    "find_dataset",
    "init_from_demos",
    "load_demos",
    "returns_to_go",
    "running_returns",
    "set_normalization",
]

DEFAULT_LOG_STD = -5.0  # log of the action noise sd after cloning (fraction of each joint's torque range)
# clone_into's settings for train(init_from_demos=...), measured on 32 expert-optimal demos of the nonlinear
# Jellyfish (README, "Expert-bootstrapped RL"): plain BC reproduces the held-out actions to an MSE of 1e-6
# (0.01% of their variance) yet every body touches itself within ~0.1 s (8 demos); after 4 DAgger rounds
# of 16 bodies 2 of 8 evaluation episodes still touch, after 8 none, at the expert's speed and cost.
BC_DEFAULTS: dict[str, Any] = {"epochs": 20, "value_epochs": 30, "dagger_iterations": 8, "dagger_episodes": 16,
                               "dagger_epochs": 10}
# env settings that define the observation, the action and the reward: a dataset must agree on them
MATCH_FIELDS = ("action_mode", "cost", "dynamics", "target_speed", "n_links", "control_dt", "w_cost", "w_speed",
                "reward_floor")


@dataclass(frozen=True)
class DemoSet:
    """Expert demonstrations, flattened over episodes.

    :ivar dataset_id: the Minari id. :ivar path: the datasets folder it was read from.
    :ivar env_id: the recorded env's id. :ivar env_kwargs: its kwargs (Minari's env spec).
    :ivar observations: (T, obs_dim) float32, the observation each action was taken in.
    :ivar actions: (T, l) float32, the expert's actions. :ivar rewards: (T,) float64.
    :ivar episode: (T,) int, the episode index of each step. :ivar terminated: (E,) bool, an
        episode ended by termination (divergence, self-contact) rather than the time limit.
    """

    dataset_id: str
    path: str
    env_id: str
    env_kwargs: dict
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode: np.ndarray
    terminated: np.ndarray

    @property
    def episodes(self) -> int:
        return int(self.terminated.shape[0])

    @property
    def starts(self) -> np.ndarray:
        """(T,) bool: the first step of each episode."""
        s = np.ones(self.episode.shape[0], dtype=bool)
        s[1:] = self.episode[1:] != self.episode[:-1]
        return s


@dataclass(frozen=True)
class BCResult:
    """What :func:`clone_into` did.

    :ivar dataset_id: the Minari id cloned. :ivar episodes: demo episodes; :ivar steps: transitions.
    :ivar train_episodes, heldout_episodes: the split (whole episodes).
    :ivar action_mse_train, action_mse_heldout: mean squared error of the policy mean against the
        expert's actions (normalised action units, averaged over joints).
    :ivar action_var_heldout: the variance of the expert's held-out actions (same units): the MSE of
        a constant policy, the scale of the MSEs.
    :ivar value_r2_train, value_r2_heldout: coefficient of determination of the value net on the
        normalised discounted returns-to-go.
    :ivar epochs, value_epochs: passes over the training split. :ivar log_std: the log_std set.
    :ivar gamma: the discount. :ivar return_scale: sqrt(ret_rms.var + eps), the reward scale set.
    :ivar dagger_iterations: DAgger rounds after the fit on the demos.
    :ivar dagger_survival: per round, the mean fraction of the episode the rollout bodies lasted
        (the last entry: the cloned policy alone, deterministic, after the last round).
    :ivar seconds: wall time.
    """

    dataset_id: str
    episodes: int
    steps: int
    train_episodes: int
    heldout_episodes: int
    action_mse_train: float
    action_mse_heldout: float
    action_var_heldout: float
    value_r2_train: float
    value_r2_heldout: float
    epochs: int
    value_epochs: int
    log_std: float
    gamma: float
    return_scale: float
    dagger_iterations: int
    dagger_survival: tuple
    seconds: float


# ---------------------------------------------------------------------------- the dataset
def expert_clock(env_id: str, **env_kwargs: Any) -> float:
    """The optimal expert's gait frequency (rad/s) for an env: the ``phase_clock`` to record and train with.

    :param env_id: a swimenv id. :param env_kwargs: its kwargs (``cost``, ``dynamics``, ...).
    """
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)
    from swimenv.expert import ExpertPolicy

    env = gym.make(env_id, **{k: v for k, v in env_kwargs.items() if k != "phase_clock"})
    try:
        return float(ExpertPolicy.from_env(env, gait="optimal").ref.omega)
    finally:
        env.close()


class _DatasetsPath:
    """MINARI_DATASETS_PATH set to a folder for the duration of a block (minari reads it at each call)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.previous: str | None = None

    def __enter__(self):
        self.previous = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(self.path.resolve())
        return self

    def __exit__(self, *exc):
        if self.previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = self.previous
        return False


def find_dataset(path: str | os.PathLike, dataset_id: str | None = None) -> str:
    """The id of the dataset to use in a datasets folder (``MINARI_DATASETS_PATH``).

    :param path: the folder given to ``swimenv demos --out``.
    :param dataset_id: required when the folder holds more than one dataset.
    :raises ValueError: no such folder, no dataset in it, an unknown id, or several datasets and no id.
    """
    import minari

    p = Path(path)
    if not p.is_dir():
        raise ValueError(f"--init-from-demos: no such folder {str(path)!r} (give the --out folder of swimenv demos)")
    with _DatasetsPath(p):
        ids = sorted(minari.list_local_datasets())
    if dataset_id is not None:
        if dataset_id not in ids:
            raise ValueError(f"--init-from-demos: no dataset {dataset_id!r} in {path} (it holds: {', '.join(ids) or 'none'})")
        return dataset_id
    if not ids:
        raise ValueError(f"--init-from-demos: {path} holds no Minari dataset (record one with swimenv demos --out {path})")
    if len(ids) > 1:
        raise ValueError(f"--init-from-demos: {path} holds {len(ids)} datasets ({', '.join(ids)}); name one with "
                         "--demos-dataset ID")
    return ids[0]


def load_demos(path: str | os.PathLike, dataset_id: str | None = None) -> DemoSet:
    """Read a Minari dataset of expert episodes (see :func:`find_dataset` for the choice of dataset).

    :param path: the datasets folder. :param dataset_id: the dataset, if the folder holds several.
    """
    import minari

    did = find_dataset(path, dataset_id)
    with _DatasetsPath(Path(path)):
        ds = minari.load_dataset(did)
        spec = ds.spec.env_spec
        obs, act, rew, epi, term = [], [], [], [], []
        for i, ep in enumerate(ds.iterate_episodes()):
            L = int(len(ep.actions))
            obs.append(np.asarray(ep.observations[:L], dtype=np.float32))  # the last one has no action
            act.append(np.asarray(ep.actions, dtype=np.float32))
            rew.append(np.asarray(ep.rewards, dtype=np.float64))
            epi.append(np.full(L, i))
            term.append(bool(np.any(ep.terminations)))
    if spec is None or not obs:
        raise ValueError(f"--init-from-demos: dataset {did!r} in {path} has no env spec or no episodes")
    return DemoSet(dataset_id=did, path=str(path), env_id=str(spec.id), env_kwargs=dict(spec.kwargs or {}),
                   observations=np.concatenate(obs), actions=np.concatenate(act), rewards=np.concatenate(rew),
                   episode=np.concatenate(epi), terminated=np.asarray(term, dtype=bool))


def check_demos(demos: DemoSet, env_id: str, core: Any, observation_shape: tuple[int, ...],
                action_shape: tuple[int, ...]) -> None:
    """Refuse demonstrations recorded on another interface than the training env's.

    :param demos: the dataset. :param env_id: the training env id.
    :param core: the training env's :class:`~swimenv.envs.core.SwimmerCore`.
    :param observation_shape, action_shape: the training env's spaces.
    :raises ValueError: naming the first mismatch (env id, a setting of :data:`MATCH_FIELDS`, the
        phase clock's frequency, the torque limits, the observation or action shape).
    """
    import gymnasium as gym

    import swimenv  # noqa: F401
    from swimenv.expert import _core_of

    where = f"--init-from-demos: dataset {demos.dataset_id!r}"
    if demos.env_id != env_id:
        raise ValueError(f"{where} was recorded on {demos.env_id}, the training env is {env_id}")
    if core.cfg.action_mode != "torque":
        raise ValueError(f"--init-from-demos clones into the torque interface: --mode torque, not {core.cfg.action_mode!r}")
    env = gym.make(demos.env_id, **demos.env_kwargs)
    try:
        dcore = _core_of(env)
        for f in MATCH_FIELDS:
            a, b = getattr(dcore.cfg, f), getattr(core.cfg, f)
            if a != b:
                raise ValueError(f"{where} was recorded with {f}={a!r}, the training env has {f}={b!r}")
        ca, cb = dcore.clock_omega, core.clock_omega
        if (ca is None) != (cb is None) or (ca is not None and not math.isclose(ca, cb, rel_tol=1e-9)):
            raise ValueError(f"{where} was recorded with a phase clock of {ca} rad/s, the training env has {cb} "
                             "(pass the same --env-kwarg phase_clock=...)")
        if not np.allclose(dcore.limits, core.limits, rtol=1e-9, atol=0):
            raise ValueError(f"{where} was recorded with other torque limits than the training env's "
                             "(torque_margin / torque_limit differ)")
        dshape = tuple(env.observation_space.shape)
    finally:
        env.close()
    for name, a, b in (("observation shape", tuple(demos.observations.shape[1:]), tuple(observation_shape)),
                       ("recorded env's observation shape", dshape, tuple(observation_shape)),
                       ("action shape", tuple(demos.actions.shape[1:]), tuple(action_shape))):
        if a != b:
            raise ValueError(f"{where} has {name} {a}, the training env has {b}")


# ---------------------------------------------------------------------------- returns
def running_returns(rewards: np.ndarray, starts: np.ndarray, gamma: float) -> np.ndarray:
    """VecNormalize's return statistic: R_t = gamma R_{t-1} + r_t, R restarting at each episode start.

    :param rewards: (T,). :param starts: (T,) bool, True at the first step of an episode. :param gamma: discount.
    """
    out = np.empty(len(rewards))
    R = 0.0
    for t, r in enumerate(rewards):
        R = (0.0 if starts[t] else gamma * R) + r
        out[t] = R
    return out


def returns_to_go(rewards: np.ndarray, gamma: float, tail_reward: float | None) -> np.ndarray:
    """Discounted returns-to-go of one episode, G_t = r_t + gamma G_{t+1}, with G_T = tail_reward / (1 - gamma)
    (a truncated episode continued on its stationary orbit) or 0 (``tail_reward`` None: it terminated).

    :param rewards: (T,). :param gamma: discount. :param tail_reward: the stationary reward per step, or None.
    """
    G = 0.0 if tail_reward is None else float(tail_reward) / (1.0 - gamma)
    out = np.empty(len(rewards))
    for t in range(len(rewards) - 1, -1, -1):
        G = rewards[t] + gamma * G
        out[t] = G
    return out


def _value_targets(demos: DemoSet, gamma: float, scale: float, tail_steps: int) -> np.ndarray:
    """Normalised returns-to-go; every truncated episode continued by the same stationary reward, the mean
    over the last ``tail_steps`` of all of them (the expert's episodes end on one periodic orbit, whose
    value does not depend on the episode: a per-episode estimate would only add its noise)."""
    out = np.empty(demos.rewards.shape[0])
    eps = [demos.rewards[demos.episode == i] / scale for i in range(demos.episodes)]
    ends = [r[-min(tail_steps, len(r)):] for r, te in zip(eps, demos.terminated) if not te]
    tail = float(np.mean(np.concatenate(ends))) if ends else None
    for i, r in enumerate(eps):
        out[demos.episode == i] = returns_to_go(r, gamma, None if demos.terminated[i] else tail)
    return out


def set_normalization(vecnorm: Any, demos: DemoSet, gamma: float) -> float:
    """Set a VecNormalize's obs_rms from the demo observations and its ret_rms from VecNormalize's own
    return statistic over the demos (:func:`running_returns` at ``gamma``); returns the reward scale
    sqrt(ret_rms.var + eps).

    :param vecnorm: the training env's VecNormalize (or None: nothing to set, scale 1).
    :param demos: the dataset. :param gamma: the PPO discount (VecNormalize's ``gamma``).
    """
    if vecnorm is None:
        return 1.0
    if not math.isclose(float(vecnorm.gamma), float(gamma), rel_tol=1e-12):
        raise ValueError(f"the VecNormalize's gamma {vecnorm.gamma} is not the algorithm's {gamma}")
    n = float(demos.observations.shape[0])
    if vecnorm.norm_obs:
        o = demos.observations.astype(np.float64)
        vecnorm.obs_rms.mean = o.mean(axis=0)
        vecnorm.obs_rms.var = o.var(axis=0)
        vecnorm.obs_rms.count = n
    if vecnorm.norm_reward:
        R = running_returns(demos.rewards, demos.starts, gamma)
        vecnorm.ret_rms.mean = np.asarray(R.mean())
        vecnorm.ret_rms.var = np.asarray(R.var())
        vecnorm.ret_rms.count = n
        return float(np.sqrt(vecnorm.ret_rms.var + vecnorm.epsilon))
    return 1.0


# ---------------------------------------------------------------------------- cloning
def _r2(pred: np.ndarray, target: np.ndarray) -> float:
    var = float(np.var(target))
    return float(1.0 - np.mean((pred - target) ** 2) / var) if var > 0 else float("nan")


def clone_into(model: Any, demos: DemoSet, *, epochs: int = 30, value_epochs: int = 30, batch_size: int = 256,
               learning_rate: float = 1e-3, heldout: float = 0.1, log_std: float = DEFAULT_LOG_STD, seed: int = 0,
               tail_periods: float = 1.0, action_weights: np.ndarray | None = None, dagger_iterations: int = 0,
               dagger_episodes: int = 16, dagger_epochs: int | None = None, dagger_beta: float = 0.5) -> BCResult:
    """Clone the demonstrations into a fresh SB3 actor-critic model (PPO / A2C ``MlpPolicy``), in place.

    Sets the model's VecNormalize statistics (:func:`set_normalization`), fits the action mean
    (MSE), pre-fits the value net on the normalised returns-to-go, and sets ``log_std``.

    :param model: the model, built on the training env (its VecNormalize, if any, is updated).
    :param demos: the dataset (checked against the env with :func:`check_demos` beforehand).
    :param epochs: passes of the actor fit over the training split.
    :param value_epochs: passes of the critic fit.
    :param batch_size: minibatch size. :param learning_rate: Adam's initial step (decays linearly to 0).
    :param heldout: fraction of whole episodes held out for the reported errors (at least one when
        there are two or more episodes; with one episode, the same fraction of its steps).
    :param log_std: the log action sd set after the fit (see the module docstring).
    :param seed: seed of the split and the minibatch order.
    :param tail_periods: gait periods at the end of an episode whose mean reward continues it.
    :raises ValueError: bad arguments.
    """
    import torch

    for name, val, lo in (("epochs", epochs, 1), ("value_epochs", value_epochs, 0), ("batch_size", batch_size, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {val!r}")
    if not 0.0 < heldout < 1.0:
        raise ValueError(f"heldout must be in (0, 1), got {heldout}")
    if not (math.isfinite(log_std) and -20.0 <= log_std <= 2.0):
        raise ValueError(f"log_std must be in [-20, 2], got {log_std}")
    if not (math.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
    t0 = time.perf_counter()
    torch.set_num_threads(1)
    policy = model.policy
    if not hasattr(policy, "log_std") or not hasattr(policy, "value_net"):
        raise ValueError(f"behaviour cloning needs a Gaussian actor-critic policy, got {type(policy).__name__}")
    gamma = float(model.gamma)
    vn = model.get_vec_normalize_env()
    scale = set_normalization(vn, demos, gamma)
    obs = vn.normalize_obs(demos.observations).astype(np.float32) if vn is not None else demos.observations
    core_dt, period_steps = _episode_clock(demos)
    tail_steps = max(1, int(round(tail_periods * period_steps)))
    targets = _value_targets(demos, gamma, scale, tail_steps).astype(np.float32)

    rng = np.random.default_rng(seed)
    E = demos.episodes
    if E >= 2:
        n_held = max(1, int(round(heldout * E)))
        held_eps = rng.choice(E, size=n_held, replace=False)
        held = np.isin(demos.episode, held_eps)
    else:
        n_held = 0
        held = np.zeros(demos.episode.shape[0], dtype=bool)
        held[rng.choice(held.size, size=max(1, int(round(heldout * held.size))), replace=False)] = True
    tr = ~held
    torch.manual_seed(seed)
    dev = policy.device
    X = torch.as_tensor(obs, device=dev)
    A = torch.as_tensor(demos.actions, device=dev)
    G = torch.as_tensor(targets, device=dev)
    idx_tr = np.flatnonzero(tr)

    def actor_mean(x):
        lat_pi, _ = policy.mlp_extractor(policy.extract_features(x, policy.pi_features_extractor))
        return policy.action_net(lat_pi)

    def value(x):
        _, lat_vf = policy.mlp_extractor(policy.extract_features(x, policy.vf_features_extractor))
        return policy.value_net(lat_vf).squeeze(-1)

    W = None if action_weights is None else torch.as_tensor(np.asarray(action_weights, dtype=np.float32), device=dev)

    def fit(fn, target, params, n_epochs, w=None):
        opt = torch.optim.Adam(params, lr=learning_rate)
        n_batches = max(1, math.ceil(idx_tr.size / batch_size))
        total = n_epochs * n_batches
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: max(0.0, 1.0 - k / total))
        policy.train()
        for _ in range(n_epochs):
            perm = rng.permutation(idx_tr)
            for b in range(n_batches):
                j = torch.as_tensor(perm[b * batch_size:(b + 1) * batch_size], device=dev)
                e2 = (fn(X[j]) - target[j]) ** 2
                loss = torch.mean(e2 * w if w is not None else e2)
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
        policy.eval()

    def predict(fn, mask):
        with torch.no_grad():
            return np.concatenate([fn(X[torch.as_tensor(c, device=dev)]).cpu().numpy()
                                   for c in np.array_split(np.flatnonzero(mask), max(1, int(mask.sum()) // 8192 + 1))])

    actor_params = (list(policy.pi_features_extractor.parameters()) + list(policy.mlp_extractor.policy_net.parameters())
                    + list(policy.action_net.parameters()))
    fit(actor_mean, A, actor_params, int(epochs), W)
    survival = []
    if dagger_iterations > 0:
        agg_obs, agg_act = [obs], [demos.actions]
        for it in range(int(dagger_iterations)):
            beta = float(dagger_beta) ** (it + 1)
            o_new, a_new, surv = _dagger_rollout(policy, vn, demos, dagger_episodes, beta, seed + 1 + it)
            survival.append(surv)
            agg_obs.append(o_new)
            agg_act.append(a_new)
            X = torch.as_tensor(np.concatenate(agg_obs), device=dev)
            A = torch.as_tensor(np.concatenate(agg_act), device=dev)
            idx_tr = np.concatenate([np.flatnonzero(tr), obs.shape[0] + np.arange(X.shape[0] - obs.shape[0])])
            fit(actor_mean, A, actor_params, int(dagger_epochs or epochs), W)
        X = torch.as_tensor(obs, device=dev)
        A = torch.as_tensor(demos.actions, device=dev)
        idx_tr = np.flatnonzero(tr)
        survival.append(_dagger_rollout(policy, vn, demos, dagger_episodes, 0.0, seed + 1 + int(dagger_iterations))[2])
    critic_params = (list(policy.vf_features_extractor.parameters()) + list(policy.mlp_extractor.value_net.parameters())
                     + list(policy.value_net.parameters()))
    if value_epochs > 0:
        with torch.no_grad():  # start the critic at the mean return: the fit is then of its variation only
            policy.value_net.bias.fill_(float(targets[tr].mean()))
        fit(value, G, critic_params, int(value_epochs))
    with torch.no_grad():
        policy.log_std.fill_(float(log_std))
    # the optimiser's moments belong to the random init: PPO starts its Adam afresh on the cloned weights
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=model.lr_schedule(1.0),
                                              **policy.optimizer_kwargs)

    a_tr, a_ho = predict(actor_mean, tr), predict(actor_mean, held)
    v_tr, v_ho = predict(value, tr), predict(value, held)
    acts, tg = demos.actions, targets
    return BCResult(
        dataset_id=demos.dataset_id, episodes=E, steps=int(demos.rewards.shape[0]),
        train_episodes=E - n_held, heldout_episodes=n_held,
        action_mse_train=float(np.mean((a_tr - acts[tr]) ** 2)),
        action_mse_heldout=float(np.mean((a_ho - acts[held]) ** 2)),
        action_var_heldout=float(np.mean(np.var(acts[held], axis=0))),
        value_r2_train=_r2(v_tr, tg[tr]), value_r2_heldout=_r2(v_ho, tg[held]),
        epochs=int(epochs), value_epochs=int(value_epochs), log_std=float(log_std), gamma=gamma,
        return_scale=float(scale), dagger_iterations=int(dagger_iterations), dagger_survival=tuple(survival),
        seconds=time.perf_counter() - t0)


def _episode_clock(demos: DemoSet) -> tuple[float, float]:
    """(control period, steps per gait period of the expert's clock) of the recorded env."""
    import gymnasium as gym

    import swimenv  # noqa: F401
    from swimenv.expert import _core_of

    env = gym.make(demos.env_id, **demos.env_kwargs)
    try:
        core = _core_of(env)
        omega = core.clock_omega if core.clock_omega is not None else core.model.gait_omega
        return float(core.dt), 2 * math.pi / float(omega) / float(core.dt)
    finally:
        env.close()


def _dagger_rollout(policy, vn, demos: DemoSet, episodes: int, beta: float, seed: int):
    """One DAgger round: ``episodes`` bodies of the demos' env, each step acting with the expert's action
    with probability ``beta`` and the policy's mean otherwise, every visited state labelled with the
    expert's action. Returns (normalised observations, expert actions, mean fraction of the episode
    lasted before the first end)."""
    import torch

    from swimenv.expert import ExpertPolicy
    from swimenv.rl.records import make_venv

    venv = make_venv(demos.env_id, int(episodes), int(seed), demos.env_kwargs)
    try:
        expert = ExpertPolicy.from_env(venv, gait="optimal")
        T = int(expert.core.max_steps)
        rng = np.random.default_rng(seed)
        o = venv.reset()
        start = np.ones(episodes, dtype=bool)
        alive = np.ones(episodes, dtype=bool)
        lasted = np.full(episodes, T)
        O, A = [], []
        for t in range(T):
            ae, _ = expert.predict(o, episode_start=start)
            on = vn.normalize_obs(o).astype(np.float32) if vn is not None else o.astype(np.float32)
            with torch.no_grad():
                ap = policy._predict(torch.as_tensor(on, device=policy.device), deterministic=True).cpu().numpy()
            O.append(on)
            A.append(ae)
            use = rng.random(episodes) < beta
            a = np.where(use[:, None], ae, np.clip(ap, -1.0, 1.0))
            o, _, dones, _ = venv.step(a)
            start = np.asarray(dones, dtype=bool)
            ended = start & alive
            lasted[ended] = t + 1
            alive &= ~start
        return np.concatenate(O), np.concatenate(A).astype(np.float32), float(np.mean(lasted) / T)
    finally:
        venv.close()


def init_from_demos(model: Any, path: str | os.PathLike, env_id: str, *, dataset_id: str | None = None,
                    seed: int = 0, **clone_kwargs: Any) -> BCResult:
    """Load, check and clone a dataset into a freshly built model on the training env (``train``'s hook).

    :param model: the fresh SB3 model (its env: the training VecNormalize over the swimmer vector env).
    :param path: the datasets folder (``swimenv demos --out``). :param env_id: the training env id.
    :param dataset_id: the dataset, if the folder holds several. :param seed: the cloning's seed.
    :param clone_kwargs: :func:`clone_into` settings over :data:`BC_DEFAULTS`.
    :raises ValueError: see :func:`find_dataset` and :func:`check_demos`; unknown settings.
    """
    import inspect

    from swimenv.expert import _core_of

    allowed = set(inspect.signature(clone_into).parameters) - {"model", "demos", "seed"}
    bad = sorted(set(clone_kwargs) - allowed)
    if bad:
        raise ValueError(f"unknown behaviour-cloning setting(s) {', '.join(bad)} (allowed: {', '.join(sorted(allowed))})")
    demos = load_demos(path, dataset_id)
    venv = model.get_env()
    check_demos(demos, env_id, _core_of(venv), tuple(venv.observation_space.shape), tuple(venv.action_space.shape))
    return clone_into(model, demos, seed=seed, **{**BC_DEFAULTS, **clone_kwargs})
