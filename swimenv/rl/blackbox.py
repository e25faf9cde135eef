"""A black-box baseline on the per-stroke gait interface (issue 12): CMA-ES (the ``cma`` package)
over one constant gait action, i.e. an open-loop gait that the env's tracking layer realises
stroke after stroke (in the spirit of Raffin et al. 2024: open-loop oscillators tuned by CMA-ES).

Each generation evaluates its ``popsize`` candidates as the bodies of one native vector env
(``action_mode="gait"``, autoreset off), one episode each from the same seed (common random
numbers), and tells CMA-ES the negated episode returns. The search starts from the zero action
(no stroke at the nominal frequency), not from a known optimum, so it counts as learned from
scratch. The search state is pickled after every generation (atomically) into ``out``, so a killed
search resumes where it stopped; the result of every generation is appended to ``history.csv``.

The best action is finally measured on ``eval_episodes`` fresh episodes: the steady strokes' mean
velocity and mean cost (the first two strokes, the start-up, and a stroke cut by the time limit
are left out), weighted by their control periods.
"""

from __future__ import annotations

import csv
import json
import math
import os
import pickle
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["GaitSearchResult", "cmaes_gait_search", "measure_gait_action"]


@dataclass(frozen=True)
class GaitSearchResult:
    """The outcome of :func:`cmaes_gait_search` (SI units).

    :ivar generations: generations done in all (across resumes); :ivar evaluations: episodes run.
    :ivar best_action: the best constant gait action found (list, in [-1, 1]).
    :ivar best_return: its episode return during the search.
    :ivar v_x, mean_cost: steady-stroke mean velocity (m/s) and cost over the evaluation episodes.
    :ivar cost_ratio: mean_cost / c_ref (the paper's optimum's cost).
    :ivar omega: its frequency (rad/s); :ivar peak_phasor: its largest |phi_hat_j| (rad).
    :ivar terminated: evaluation episodes that ended by termination.
    :ivar seconds: wall time of all sittings.
    """

    env_id: str
    env_kwargs: dict
    generations: int
    evaluations: int
    best_action: list
    best_return: float
    v_x: float
    mean_cost: float
    cost_ratio: float
    omega: float
    peak_phasor: float
    terminated: int
    seconds: float


def _episodes(envs, actions: np.ndarray, seed: int, skip: int = 2):
    """Run one episode per body under constant actions; returns (returns, steady v_x, steady cost,
    terminated) per body."""
    N = actions.shape[0]
    envs.reset(seed=seed)
    ret = np.zeros(N)
    done = np.zeros(N, dtype=bool)
    term_any = np.zeros(N, dtype=bool)
    wv, wc, w = np.zeros(N), np.zeros(N), np.zeros(N)
    k = 0
    while not done.all():
        _, r, te, tr, info = envs.step(actions)
        live = ~done
        ret += np.where(live, r, 0.0)
        steady = live & (k >= skip) & ~te & ~tr
        st = info["steps"]
        wv += np.where(steady, info["v_x"] * st, 0.0)
        wc += np.where(steady, info["cost_rate"] * st, 0.0)
        w += np.where(steady, st, 0.0)
        term_any |= live & te
        ended = live & (te | tr)
        done |= te | tr
        k += 1
        if ended.any() and not done.all():
            # autoreset is off and an ended body may not be stepped: restart it; its later steps are ignored
            envs.reset(options={"reset_mask": ended})
    with np.errstate(invalid="ignore", divide="ignore"):
        return ret, np.where(w > 0, wv / w, np.nan), np.where(w > 0, wc / w, np.nan), term_any


def measure_gait_action(env_id: str, action, *, env_kwargs: dict | None = None, episodes: int = 4,
                        seed: int = 1000) -> dict:
    """Steady-stroke speed and cost of a constant gait action over ``episodes`` episodes (seeds
    ``seed``, ``seed + 1``, ...): mean return, v_x, mean cost, cost / c_ref, terminated count."""
    import gymnasium as gym

    import swimenv  # noqa: F401

    kw = {**(env_kwargs or {}), "action_mode": "gait"}
    envs = gym.make_vec(env_id, num_envs=int(episodes), vectorization_mode="vector_entry_point",
                        autoreset_mode="Disabled", **kw)
    a = np.tile(np.asarray(action, dtype=np.float32), (int(episodes), 1))
    ret, v, c, term = _episodes(envs, a, seed)
    c_ref = envs.unwrapped.core.model.c_ref
    envs.close()
    return {"return": float(np.mean(ret)), "v_x": float(np.nanmean(v)) if np.isfinite(v).any() else math.nan,
            "mean_cost": float(np.nanmean(c)) if np.isfinite(c).any() else math.nan,
            "cost_ratio": float(np.nanmean(c) / c_ref) if np.isfinite(c).any() else math.nan,
            "terminated": int(term.sum())}


def _same_env(a: dict | None, b: dict) -> bool:
    """Whether two kwargs dicts make the same env (defaults spelled out or not)."""
    from swimenv.envs.core import SwimmerConfig

    try:
        return SwimmerConfig.from_kwargs(**(a or {})) == SwimmerConfig.from_kwargs(**b)
    except (TypeError, ValueError):
        return False


def cmaes_gait_search(env_id: str, *, env_kwargs: dict | None = None, generations: int = 300, popsize: int = 16,
                      sigma0: float = 0.3, seed: int = 0, out: str | os.PathLike | None = None,
                      eval_episodes: int = 4, log=print, x0=None) -> GaitSearchResult:
    """CMA-ES over a constant gait action (module docstring); resumable through ``out``.

    :param env_id: a swimenv id; the env is made with ``action_mode="gait"``.
    :param env_kwargs: further env kwargs (cost, dynamics, gait_harmonics, ...).
    :param generations: total generations (a resumed search runs the missing ones).
    :param popsize: candidates per generation (bodies of the vector env), >= 4.
    :param sigma0: initial step size in action units, in (0, 1].
    :param seed: CMA-ES's seed; episode seeds are ``seed`` during the search.
    :param out: folder for ``es.pkl``, ``history.csv`` and ``result.json`` (None: nothing saved).
    :param eval_episodes: episodes of the final measurement.
    :param x0: the initial mean (an action; default the zero action), e.g. an earlier search's best
        action to refine it on longer episodes.
    """
    import cma
    import gymnasium as gym

    import swimenv  # noqa: F401

    for name, val, lo in (("generations", generations, 1), ("popsize", popsize, 4), ("eval_episodes", eval_episodes, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {val!r}")
    if not (isinstance(sigma0, (int, float)) and 0 < sigma0 <= 1):
        raise ValueError(f"sigma0 must be in (0, 1], got {sigma0!r}")
    kw = {**(env_kwargs or {}), "action_mode": "gait"}
    envs = gym.make_vec(env_id, num_envs=int(popsize), vectorization_mode="vector_entry_point",
                        autoreset_mode="Disabled", **kw)
    core = envs.unwrapped.core
    dim = core.l
    outp = Path(out) if out is not None else None
    state = {"generation": 0, "evaluations": 0, "seconds": 0.0, "best_return": -math.inf, "best_action": None}
    es = None
    if outp is not None:
        outp.mkdir(parents=True, exist_ok=True)
        ck = outp / "es.pkl"
        if ck.exists():
            try:
                with open(ck, "rb") as f:
                    saved = pickle.load(f)
                es, state = saved["es"], saved["state"]
            except Exception as exc:  # noqa: BLE001 - name the file and the fix
                raise ValueError(f"{ck} is unreadable ({type(exc).__name__}); delete it to restart the search") from exc
            if saved.get("env_id") != env_id or not _same_env(saved.get("env_kwargs"), kw) or saved.get("popsize") != popsize:
                raise ValueError(f"{ck} belongs to another search ({saved.get('env_id')}, {saved.get('env_kwargs')}, "
                                 f"popsize {saved.get('popsize')}); use another out folder")
            log(f"resumed at generation {state['generation']} from {ck}")
    start = np.zeros(dim) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if start.shape != (dim,) or not np.all(np.abs(start) <= 1.0):
        raise ValueError(f"x0 must be an action of {dim} entries in [-1, 1], got shape {start.shape}")
    if es is None:
        es = cma.CMAEvolutionStrategy(start, float(sigma0),
                                      {"popsize": int(popsize), "seed": int(seed) + 1, "bounds": [-1, 1], "verbose": -9})
    t_start = time.time()
    t_line = 0.0
    while state["generation"] < generations:
        X = np.asarray(es.ask())
        ret, v, c, _ = _episodes(envs, np.clip(X, -1, 1).astype(np.float32), int(seed))
        es.tell(list(X), list(-ret))
        g = state["generation"] = state["generation"] + 1
        state["evaluations"] += len(X)
        b = int(np.argmax(ret))
        if ret[b] > state["best_return"]:
            state["best_return"], state["best_action"] = float(ret[b]), np.clip(X[b], -1, 1).tolist()
        row = {"generation": g, "best_return": float(ret[b]), "mean_return": float(np.mean(ret)),
               "best_v_x": float(v[b]), "best_cost": float(c[b]), "sigma": float(es.sigma)}
        now = time.time()
        if outp is not None:
            hist = outp / "history.csv"
            new = not hist.exists()
            with open(hist, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)
            state["seconds"] += now - t_start
            t_start = now
            tmp = outp / "es.pkl.tmp"
            with open(tmp, "wb") as f:
                pickle.dump({"es": es, "state": state, "env_id": env_id, "env_kwargs": kw, "popsize": popsize}, f)
            os.replace(tmp, outp / "es.pkl")
        if now - t_line >= 10.0 or g == generations:
            t_line = now
            log(f"generation {g}/{generations}: best return {ret[b]:.1f} (v_x {1e3 * v[b]:.1f} mm/s, cost/c_ref "
                f"{c[b] / core.model.c_ref:.3f}), sigma {es.sigma:.3g}")
    if outp is None:
        state["seconds"] += time.time() - t_start
    envs.close()
    best = np.asarray(state["best_action"], dtype=float)
    m = measure_gait_action(env_id, best, env_kwargs=env_kwargs, episodes=eval_episodes)
    phi_hat, omega = core.gait_of(best[None])
    res = GaitSearchResult(env_id, kw, int(state["generation"]), int(state["evaluations"]), best.tolist(),
                           float(state["best_return"]), m["v_x"], m["mean_cost"], m["cost_ratio"], float(omega[0]),
                           float(np.abs(phi_hat).max()), m["terminated"], float(state["seconds"]))
    if outp is not None:
        tmp = outp / "result.json.tmp"
        tmp.write_text(json.dumps(asdict(res), indent=1))
        os.replace(tmp, outp / "result.json")
    return res
