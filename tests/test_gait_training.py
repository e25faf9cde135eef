"""Training and evaluating agents on the per-stroke gait interface (issue 12): ``--mode gait``,
stroke-weighted episode metrics, the commanded phasors as the gait's shape."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401
from swimenv.envs.gait_mode import gait_action
from swimenv.rl.evaluate import episode_metrics
from swimenv.rl.records import mode_env_kwargs

pytest.importorskip("stable_baselines3")

ENV = "swimenv/Jellyfish-v0"


def test_stroke_metrics_equal_the_per_period_metrics_of_the_expanded_trace():
    """A stroke's info holds means over its control periods; weighting the strokes by their
    lengths must give the plain time means of the same signal at 1 ms (exact up to rounding)."""
    rng = np.random.default_rng(0)
    dt = 1e-3
    steps = rng.integers(120, 260, size=14).astype(float)
    per = {k: [rng.normal(size=int(s)) for s in steps] for k in ("cost_rate", "v_x", "v_y", "power", "positive_power")}
    stroke = {k: np.array([v.mean() for v in per[k]]) for k in per}
    J = 3
    stroke.update(steps=steps, omega=2 * np.pi / (steps * dt), reward=np.zeros(len(steps)),
                  heading=np.zeros(len(steps)), phi=np.zeros((len(steps), J)),
                  phasor=np.tile(np.array([0.5, 1.0j, -0.25]), (len(steps), 1)))
    transient = float(steps[:3].sum() * dt)  # the window starts exactly at stroke 3
    m = episode_metrics(stroke, dt, -0.1, transient)
    for key, attr in (("cost_rate", "mean_cost"), ("v_x", "v_x"), ("power", "net_power"),
                      ("positive_power", "positive_power")):
        expanded = np.concatenate(per[key][3:])
        assert getattr(m, attr) == pytest.approx(expanded.mean(), rel=1e-12, abs=1e-12)
    # frequency: time-weighted commanded omega; amplitudes/phases of the commanded phasors
    assert m.gait_frequency == pytest.approx(np.sum(stroke["omega"][3:] * steps[3:]) / steps[3:].sum(), rel=1e-12)
    np.testing.assert_allclose(m.joint_amplitudes, [0.5, 1.0, 0.25], atol=1e-12)
    np.testing.assert_allclose(m.joint_phases, [-math.pi / 2, 0.0, math.pi / 2], atol=1e-12)
    assert m.length == pytest.approx(steps.sum() * dt)


def test_evaluating_the_paper_gait_on_the_gait_interface_agrees_with_the_stroke_measurement(tmp_path):
    """Two code paths: ``evaluate_policy_spec`` on a gait-search folder (SB3 adapter, transient
    0.5 s, stroke weights, :class:`ConstantGaitPolicy`) and the black-box measurement (native vector
    env, first two strokes skipped). On eq. (3) the paper's gait is periodic after the ramp, so both
    windows give the same speed and cost (to 0.5%: the windows differ by part of a stroke of the
    start-up); the reported joint amplitudes are the commanded phasors' moduli."""
    import json

    from swimenv.rl.blackbox import measure_gait_action
    from swimenv.rl.evaluate import evaluate_policy_spec

    kw = {"cost": "power", "dynamics": "bilinear", "episode_seconds": 1.5}
    env = gym.make(ENV, **kw, **mode_env_kwargs("gait"))
    core = env.unwrapped.core
    g = core.model.gait
    phi_hat = np.asarray(g.theta_phasor) @ core.inner.B_a
    a = gait_action(phi_hat, g.omega, amplitude=core.cfg.gait_amplitude, omega_ref=core.omega_ref,
                    omega_range=core.cfg.gait_omega_range)
    (tmp_path / "result.json").write_text(json.dumps({"env_id": ENV, "env_kwargs": {**kw, "action_mode": "gait"},
                                                      "best_action": a.tolist()}))
    res = evaluate_policy_spec(str(tmp_path), episodes=2, seed=3, return_traces=True)
    assert res["mode"] == "gait"
    tr = res["traces"][0]
    assert tr["steps"].min() >= 1 and tr["action"].shape == (len(tr["steps"]), a.size)
    ref = measure_gait_action(ENV, a, env_kwargs=kw, episodes=2, seed=3)
    assert res["v_x"] == pytest.approx(ref["v_x"], rel=5e-3)
    assert res["mean_cost"] == pytest.approx(ref["mean_cost"], rel=5e-3)
    np.testing.assert_allclose(res["joint_amplitudes"], np.abs(phi_hat), rtol=1e-5)  # float32 action
    assert res["gait_frequency"] == pytest.approx(g.omega, rel=1e-5)
    # the paper's operating point of eq. (3): its speed within 2% of the target
    assert res["v_x"] == pytest.approx(res["target_speed"], rel=0.02)
    # a policy that cannot act on the env is refused in one line
    with pytest.raises(ValueError, match="action_mode"):
        evaluate_policy_spec(str(tmp_path), episodes=1, env_overrides={"action_mode": "torque"})


def test_train_gait_mode_writes_stroke_weighted_evaluations(tmp_path):
    """``train(mode="gait")`` acts through action_mode="gait" and its learning-curve evaluation
    reports the commanded frequency (inside the action space's range) and a finite cost."""
    from swimenv.rl.records import read_eval_rows
    from swimenv.rl.train import train

    res = train(ENV, mode="gait", dynamics="bilinear", timesteps=64, seed=0, out=tmp_path / "run",
                n_envs=4, hyper_overrides={"n_steps": 16, "batch_size": 32, "n_epochs": 1},
                env_overrides={"episode_seconds": 1.0}, eval_freq=64, n_eval_episodes=2)
    assert res.num_timesteps == 64
    rows = read_eval_rows(tmp_path / "run" / "eval.csv")
    assert len(rows) == 1
    env = gym.make(ENV, action_mode="gait")
    core = env.unwrapped.core
    lo, hi = core.omega_ref / core.cfg.gait_omega_range, core.omega_ref * core.cfg.gait_omega_range
    w = float(rows[0]["gait_frequency"])
    assert lo <= w <= hi
    import json

    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["env_kwargs"]["action_mode"] == "gait" and run["mode"] == "gait"
