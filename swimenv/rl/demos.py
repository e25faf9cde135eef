"""Expert demonstrations as a Minari dataset (issue 12), the Farama standard for offline RL.

:func:`record_demos` runs the expert (:class:`swimenv.expert.ExpertPolicy`) on ``episodes``
bodies of the native vector env at once and writes every episode, from its reset to its end, with
minari's :func:`minari.create_dataset_from_buffers`. Other agents load it with
``minari.load_dataset(dataset_id)`` (with ``MINARI_DATASETS_PATH`` pointing at the folder), and
``dataset.recover_environment()`` rebuilds the env with the same kwargs.

Why not ``minari.DataCollector``: it steps one single env and needs jax for its buffers (minari's
``create`` extra, ~600 MB); the batched vector env records K episodes in one pass and the episode
buffers are built from arrays directly. Episode ``i`` is the one a single env seeded ``seed + i``
produces (the vector env's seeding), and the buffer records that seed.

Imports gymnasium, minari and the expert; no torch.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["DemoResult", "record_demos", "EXPERT_GAITS", "default_dataset_id"]

EXPERT_GAITS = ("paper", "matched", "optimal")
_INFO_KEYS = ("cost_rate", "v_x", "v_y", "power", "positive_power", "distance", "heading", "time")


@dataclass(frozen=True)
class DemoResult:
    """What :func:`record_demos` wrote.

    :ivar dataset_id: the Minari id (load with ``minari.load_dataset``).
    :ivar path: the folder to set as ``MINARI_DATASETS_PATH`` (relative to the working directory).
    :ivar episodes: episodes recorded; :ivar steps: transitions in all.
    :ivar mean_return: mean undiscounted episode return; :ivar mean_v_x: mean period velocity over
        the episodes' second half (m/s); :ivar terminated: episodes that ended by termination.
    """

    dataset_id: str
    path: str
    episodes: int
    steps: int
    mean_return: float
    mean_v_x: float
    terminated: int


def default_dataset_id(env_id: str, cost: str, dynamics: str, mode: str, gait: str) -> str:
    """``swimenv/<env>-<dynamics>-<mode>-<cost>/expert-<gait>-v0`` (Minari's namespace/env/name-version)."""
    name = env_id.split("/")[-1].split("-v")[0].lower()
    return f"swimenv/{name}-{dynamics}-{mode}-{cost.replace('_', '')}/expert-{gait}-v0"


def _make_expert(envs, gait: str):
    from swimenv.expert import ExpertPolicy

    if gait == "paper":
        return ExpertPolicy.from_env(envs)
    if gait == "matched":
        return ExpertPolicy.from_env(envs, matched=True, best_effort=True)
    try:
        return ExpertPolicy.from_env(envs, gait="optimal")
    except TypeError as exc:  # an expert without the nonlinear optimum
        raise ValueError(f"gait='optimal' needs the nonlinear-optimum expert ({exc})") from exc


def record_demos(env_id: str, episodes: int, out: str | os.PathLike, *, gait: str = "paper", seed: int = 0,
                 env_kwargs: dict | None = None, dataset_id: str | None = None,
                 overwrite: bool = False) -> DemoResult:
    """Record ``episodes`` expert episodes of ``env_id`` into a Minari dataset under ``out``.

    :param env_id: a swimenv id (``swimenv/Jellyfish-v0``, ``swimenv/Leech-v0``).
    :param episodes: number of episodes, 1..4096 (stepped as one batch).
    :param out: the datasets folder (``MINARI_DATASETS_PATH``); created if missing.
    :param gait: ``paper`` (the paper's optimum tracked), ``matched`` (amplitude-matched to the
        target speed, fastest scale where out of reach) or ``optimal`` (the optimum of the env's
        dynamics under its rules).
    :param seed: episode i is seeded ``seed + i``.
    :param env_kwargs: env kwargs (``cost``, ``dynamics``, ``action_mode``, ...), stored in the dataset.
    :param dataset_id: the Minari id; default :func:`default_dataset_id`.
    :param overwrite: replace an existing dataset of that id (otherwise an existing one is an error).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or not 1 <= episodes <= 4096:
        raise ValueError(f"episodes must be an integer in 1..4096, got {episodes!r}")
    if gait not in EXPERT_GAITS:
        raise ValueError(f"gait must be one of {EXPERT_GAITS}, got {gait!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    import gymnasium as gym

    import swimenv  # noqa: F401  (registers the ids)

    if env_id not in gym.registry or not env_id.startswith("swimenv/"):
        raise ValueError(f"env_id must be a swimenv id "
                         f"({', '.join(k for k in gym.registry if k.startswith('swimenv/'))}), got {env_id!r}")
    kw = dict(env_kwargs or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(out.resolve())  # minari's folder, for this call only
    try:
        return _record(env_id, int(episodes), out, gait, int(seed), kw, dataset_id, overwrite)
    finally:
        if previous is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def _record(env_id: str, episodes: int, out: Path, gait: str, seed: int, kw: dict, dataset_id: str | None,
            overwrite: bool) -> DemoResult:
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    envs = gym.make_vec(env_id, num_envs=int(episodes), vectorization_mode="vector_entry_point", **kw)
    core = envs.unwrapped.core
    cfg = core.cfg
    did = dataset_id or default_dataset_id(env_id, cfg.cost, cfg.dynamics, cfg.action_mode, gait)
    if did in minari.list_local_datasets():
        if not overwrite:
            raise ValueError(f"dataset {did!r} exists in {out}; pass overwrite=True (--overwrite) or another id")
        minari.delete_dataset(did)
    expert = _make_expert(envs, gait)
    N, T = int(episodes), core.max_steps
    obs, info = envs.reset(seed=int(seed))
    obs_buf = np.zeros((T + 1, N, obs.shape[1]), dtype=np.float32)
    act_buf = np.zeros((T, N, core.l), dtype=np.float32)
    rew = np.zeros((T, N))
    term = np.zeros((T, N), dtype=bool)
    trunc = np.zeros((T, N), dtype=bool)
    infos = {k: np.zeros((T + 1, N)) for k in _INFO_KEYS}
    flags = {k: np.zeros((T + 1, N), dtype=bool) for k in ("diverged", "self_contact")}
    obs_buf[0] = obs
    for k in _INFO_KEYS:
        infos[k][0] = info[k]
    for k in flags:
        flags[k][0] = info[k]
    length = np.full(N, T)
    done = np.zeros(N, dtype=bool)
    starts = np.ones(N, dtype=bool)
    for t in range(T):
        a, _ = expert.predict(obs, episode_start=starts)
        starts[:] = False
        obs, r, te, tr, info = envs.step(a)
        act_buf[t], rew[t], term[t], trunc[t], obs_buf[t + 1] = a, r, te, tr, obs
        for k in _INFO_KEYS:
            infos[k][t + 1] = info[k]
        for k in flags:
            flags[k][t + 1] = info[k]
        ended = (te | tr) & ~done
        length[ended] = t + 1
        done |= te | tr
        if done.all():
            break
    buffers = []
    for i in range(N):
        L = int(length[i])
        ep_info = {k: infos[k][: L + 1, i] for k in _INFO_KEYS}
        ep_info.update({k: flags[k][: L + 1, i] for k in flags})
        buffers.append(EpisodeBuffer(id=i, seed=int(seed) + i, observations=obs_buf[: L + 1, i],
                                     actions=act_buf[:L, i], rewards=rew[:L, i], terminations=term[:L, i],
                                     truncations=trunc[:L, i], infos=ep_info))
    single = gym.make(env_id, **kw)
    import warnings

    with warnings.catch_warnings():  # minari asks for an e-mail and an eval env; the env is its own eval env
        warnings.filterwarnings("ignore", message=".*(author_email|eval_env).*", category=UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id=did, buffer=buffers, env=single, algorithm_name=f"swimenv.expert.ExpertPolicy(gait={gait!r})",
            author="swimenv", code_permalink="swimenv demos",
            description=(f"{N} episodes of the swimenv expert ({gait} gait) on {env_id} with {kw or 'default kwargs'}; "
                         f"episode i is seeded {seed} + i; infos hold the env's per-step info"),
            requirements=["swimenv"])
    single.close()
    envs.close()
    half = np.array([infos["v_x"][max(1, int(length[i]) // 2): int(length[i]) + 1, i].mean() for i in range(N)])
    rets = np.array([rew[: int(length[i]), i].sum() for i in range(N)])
    return DemoResult(did, os.path.relpath(out), N, int(length.sum()), float(rets.mean()),
                      float(np.mean(half)) if np.all(np.isfinite(half)) else math.nan, int(term.any(axis=0).sum()))
