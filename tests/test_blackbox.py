"""The CMA-ES baseline on the gait interface (issue 12): resumable search records, and the final
measurement checked on a gait whose speed and cost are known."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("cma")

from swimenv.envs.gait_mode import gait_action  # noqa: E402
from swimenv.rl.blackbox import cmaes_gait_search, measure_gait_action  # noqa: E402

KW = {"dynamics": "bilinear", "episode_seconds": 0.3}


def test_measurement_of_the_paper_gait():
    """The paper's gait commanded every stroke on eq. (3): the measured steady speed and cost are the
    solver's (2%: the period is rounded to whole control periods; see tests/test_gait_mode.py)."""
    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", dynamics="bilinear")
    core = env.unwrapped.core
    g = core.model.gait
    a = gait_action(np.asarray(g.theta_phasor) @ core.inner.B_a, g.omega, amplitude=core.cfg.gait_amplitude,
                    omega_ref=core.omega_ref, omega_range=core.cfg.gait_omega_range)
    m = measure_gait_action("swimenv/Jellyfish-v0", a, env_kwargs={"dynamics": "bilinear", "episode_seconds": 1.0},
                            episodes=1)
    assert m["terminated"] == 0
    assert m["v_x"] == pytest.approx(-0.1, rel=0.02)
    assert m["cost_ratio"] == pytest.approx(1.0, rel=0.02)


def test_search_writes_records_and_resumes(tmp_path):
    lines = []
    r1 = cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs=KW, generations=1, popsize=4, out=tmp_path,
                           eval_episodes=1, log=lines.append)
    assert r1.generations == 1 and r1.evaluations == 4
    r2 = cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs=KW, generations=2, popsize=4, out=tmp_path,
                           eval_episodes=1, log=lines.append)
    assert any(line.startswith("resumed at generation 1") for line in lines)
    assert r2.generations == 2 and r2.evaluations == 8
    assert r2.best_return >= r1.best_return  # the best so far is carried across the resume
    with open(tmp_path / "history.csv") as f:
        gens = [int(row["generation"]) for row in csv.DictReader(f)]
    assert gens == [1, 2]
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["generations"] == 2 and len(saved["best_action"]) == 35
    assert np.all(np.abs(saved["best_action"]) <= 1.0)
    # a folder of another search is refused, not overwritten
    with pytest.raises(ValueError, match="another search"):
        cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs={**KW, "cost": "torque"}, generations=3, popsize=4,
                          out=tmp_path, eval_episodes=1, log=lines.append)
    (tmp_path / "es.pkl").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="unreadable"):
        cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs=KW, generations=3, popsize=4, out=tmp_path,
                          eval_episodes=1, log=lines.append)


def test_search_starts_at_x0_and_refuses_a_bad_one(tmp_path):
    """``x0`` is the initial mean: after one generation of sigma 1e-3 the mean stays within a few
    sigma of it (CMA-ES moves the mean by at most ~sigma per generation), far from the zero action."""
    import pickle


    env = gym.make("swimenv/Jellyfish-v0", action_mode="gait", **KW)
    dim = env.unwrapped.core.l
    x0 = np.full(dim, 0.3)
    cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs=KW, generations=1, popsize=4, sigma0=1e-3, seed=0,
                      out=tmp_path / "s", eval_episodes=1, log=lambda m: None, x0=x0)
    with open(tmp_path / "s" / "es.pkl", "rb") as f:
        es = pickle.load(f)["es"]
    assert np.max(np.abs(es.mean - x0)) < 5e-3
    with pytest.raises(ValueError, match="x0"):
        cmaes_gait_search("swimenv/Jellyfish-v0", env_kwargs=KW, generations=1, popsize=4, x0=np.zeros(3),
                          log=lambda m: None)
