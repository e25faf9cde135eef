"""The zero-stroke saddle as a Gaussian policy sees it (issue 20): the expected return of held oscillator
actions drawn around a centre with an isotropic standard deviation sigma.

A PPO policy whose mean is a held action mu and whose exploration is isotropic (SB3's diagonal Gaussian with
one log-std start for every action) climbs the gradient of J(mu, sigma) = E[R(mu + sigma eps)]. If J falls as
sigma grows at every sigma, the gradient in sigma shrinks the exploration, and with a mean speed quadratic
in the stroke the gradient in mu vanishes at no stroke: the policy settles there. CMA-ES (the study's
search) keeps the best samples instead, whose return can rise while the mean return falls. This script
measures both on the nonlinear Jellyfish's oscillator interface (``swimenv/Jellyfish-v1``, power, 100 ms
decisions, 6 s episodes: the screening's lever ``i-osc-100``), for two centres: a = 0 (a 0.1 rad travelling
wave at 22.4 rad/s, the policy's start) and the K = 1 optimum (``tests/data/reward_v1_curve.json``).

    python experiments/saddle_probe.py          # ~3 min on one core; writes experiments/results/saddle_probe.{json,md}
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import swimenv  # noqa: E402,F401 - registers the envs
from swimenv.envs.oscillator import oscillator_action_of_gait  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Config:
    """The probe.

    :param env_id: Gymnasium id. :param control_dt: decision period, s.
    :param sigmas: isotropic action standard deviations (action units; the action range is [-1, 1]).
    :param samples: held actions drawn per (centre, sigma); one 6 s episode each.
    :param seed: the draws' seed (the same draws eps for every sigma and centre).
    :param fast_speed: a sample "swims" when its mean v_x after the warm-up is below this (m/s).
    :param out: results stem.
    """

    env_id: str = "swimenv/Jellyfish-v1"
    control_dt: float = 0.1
    sigmas: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4)
    samples: int = 48
    seed: int = 0
    fast_speed: float = -0.05
    out: Path = REPO / "experiments" / "results" / "saddle_probe"


def held_returns(cfg: Config, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Episode return, mean v_x after the 2 s warm-up, ended early, ended by self-contact (not by the
    divergence guard, which counts the joint limit), of each held action (N, 35)."""
    n = len(actions)
    envs = gym.make_vec(cfg.env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        action_mode="oscillator", control_dt=cfg.control_dt)
    envs.reset(seed=cfg.seed)
    ret, alive = np.zeros(n), np.ones(n, dtype=bool)
    ended = np.zeros(n, dtype=bool)
    contact = np.zeros(n, dtype=bool)
    vs: list[np.ndarray] = []
    t = 0.0
    while alive.any():
        _, r, term, trunc, info = envs.step(actions.astype(np.float32))
        t += cfg.control_dt
        ret += np.where(alive, r, 0.0)
        if t > 2.0 + 1e-9:
            vs.append(np.where(alive, info["v_x"], np.nan))
        ended |= alive & term
        contact |= alive & term & np.asarray(info["self_contact"], dtype=bool)
        alive &= ~(term | trunc)
    envs.close()
    with np.errstate(all="ignore"):
        v = np.nanmean(np.array(vs), axis=0) if vs else np.full(n, np.nan)
    return ret, v, ended, contact


def main(cfg: Config = Config()) -> None:
    data = json.loads((REPO / "tests" / "data" / "reward_v1_curve.json").read_text())
    g = next(x for x in data["cells"]["Jellyfish/power/nonlinear"]["gaits"] if x["factor"] == 1.0)
    spec = gym.make(cfg.env_id, action_mode="oscillator").unwrapped.core.spec
    opt = oscillator_action_of_gait(np.array(g["phasor_re"]) + 1j * np.array(g["phasor_im"]), g["omega"], spec)
    centres = {"a = 0": np.zeros(spec.action_dim), "K = 1 optimum": opt}
    eps = np.random.default_rng(cfg.seed).standard_normal((cfg.samples, spec.action_dim))
    rows = []
    for name, mu in centres.items():
        for s in cfg.sigmas:
            acts = np.clip(mu + s * eps, -1.0, 1.0) if s > 0 else mu[None]
            R, v, ended, contact = held_returns(cfg, acts)
            rows.append({"centre": name, "sigma": s, "samples": len(acts), "mean_return": float(R.mean()),
                         "sd_return": float(R.std()), "best_return": float(R.max()),
                         "best_v_x": float(v[np.argmax(R)]), "ended_early": float(ended.mean()),
                         "self_contact": float(contact.mean()),
                         "swims": float(np.mean(v < cfg.fast_speed))})
            print(rows[-1], flush=True)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    conf = {k: (str(v.relative_to(REPO)) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()}
    cfg.out.with_suffix(".json").write_text(json.dumps({"config": conf, "rows": rows}, indent=1))
    lines = ["# The zero-stroke saddle as a Gaussian policy sees it", "",
             f"`python experiments/saddle_probe.py`: {cfg.env_id}, oscillator interface, decisions every "
             f"{cfg.control_dt * 1e3:.0f} ms, 6 s episodes; held actions clip(mu + sigma eps) with the same "
             f"{cfg.samples} standard-normal draws eps for every centre and sigma. Return of a 6 s episode "
             "(the env's reward, per decision summed); v_x the mean after the 2 s warm-up; \"swims\": share of "
             f"samples with v_x < {cfg.fast_speed * 1e3:.0f} mm/s.", "",
             "| centre | sigma | mean return | sd | best return | best sample's v_x (mm/s) | ended early | by self-contact | swims |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['centre']} | {r['sigma']:g} | {r['mean_return']:.1f} | {r['sd_return']:.1f} | "
                     f"{r['best_return']:.1f} | {r['best_v_x'] * 1e3:.1f} | {r['ended_early']:.2f} | {r['self_contact']:.2f} | {r['swims']:.2f} |")
    cfg.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
