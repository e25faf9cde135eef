"""benchmarks/rl_screening.py: the lever table, the translated horizons, the batched ARS evaluation
(against sb3-contrib's own per-candidate policy), the CLI's errors and the report's curve reading."""

from __future__ import annotations

import importlib.util
from collections import deque
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scr():
    spec = importlib.util.spec_from_file_location("rl_screening", ROOT / "benchmarks" / "rl_screening.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["rl_screening"] = mod
    spec.loader.exec_module(mod)
    return mod


def _hyper(args: tuple[str, ...]) -> dict:
    return dict(args[i + 1].split("=", 1) for i, a in enumerate(args) if a in ("--hyper", "--env-kwarg"))


def test_lead_is_the_issue_command(scr):
    """Lever a is issue 20's command: servo, control_dt 0.02, gamma 0.96, gae_lambda 0.8, n_steps 64."""
    cmd = scr.train_command(scr.Config(), "a", 0)
    h = _hyper(tuple(cmd))
    assert h == {"control_dt": "0.02", "gamma": "0.96", "gae_lambda": "0.8", "n_steps": "64"}
    assert cmd[cmd.index("--mode") + 1] == "servo"
    assert cmd[cmd.index("--dynamics") + 1] == "nonlinear" and cmd[cmd.index("--cost") + 1] == "power"
    assert cmd[-1] == "experiments/runs/screening-v2/a/seed0"


@pytest.mark.parametrize("lever,dt", [("e-dt10", 0.01), ("e-dt30", 0.03)])
def test_translated_horizons(scr, lever, dt):
    """The control-period levers keep a's horizons in seconds: 1/(1-gamma) dt = 0.5 s,
    1/(1-gamma lambda) dt = 0.0862 s (a: 4.31 steps of 20 ms), rollout n_steps dt = 1.28 s."""
    h = _hyper(scr.LEVERS[lever].args)
    g, lam, n = float(h["gamma"]), float(h["gae_lambda"]), int(h["n_steps"])
    assert float(h["control_dt"]) == dt
    assert dt / (1 - g) == pytest.approx(0.5, rel=1e-3)
    a_adv = 0.02 / (1 - 0.96 * 0.8)
    assert dt / (1 - g * lam) == pytest.approx(a_adv, rel=5e-3)  # lambda rounded to 3 digits
    assert n * dt == pytest.approx(1.28, abs=dt / 2)


def test_batched_ars_matches_per_candidate_policy(scr):
    """BatchedARS's one-body-per-candidate returns equal those of sb3-contrib's LinearPolicy loaded
    with each candidate and run alone on the same seeded episode (Pendulum, 200 steps, no early end)."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Nop(BaseCallback):
        def _on_step(self):
            return True

    n_delta = 3
    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1") for _ in range(2 * n_delta)])
    model = scr._batched_ars()("LinearPolicy", venv, n_delta=n_delta, seed=0, device="cpu")
    rng = np.random.default_rng(1)
    w0 = model.policy.parameters_to_vector()
    cands = th.as_tensor(rng.normal(0, 0.5, (2 * n_delta, w0.size)), dtype=th.float32)
    model.ep_success_buffer = deque(maxlen=100)  # set by learn()'s setup, which this test skips
    cb = Nop()
    cb.init_callback(model)
    venv.seed(123)
    ret = model.evaluate_candidates(cands, cb, None).numpy()
    assert model.num_timesteps == 2 * n_delta * 200
    for i in range(2 * n_delta):
        pol = model.policy
        pol.load_from_vector(cands[i].numpy())
        env = gym.make("Pendulum-v1")
        obs, _ = env.reset(seed=123 + i)
        total, done = 0.0, False
        while not done:
            act, _ = pol.predict(obs[None], deterministic=True)
            obs, r, term, trunc, _ = env.step(act[0])
            total += r
            done = term or trunc
        assert ret[i] == pytest.approx(total, rel=1e-5)
    assert np.ptp(ret) > 1.0  # the candidates differ, so the check is not vacuous


def test_curve_trend(scr):
    """Gain toward the target (mm/s): mean of the last 3 evaluations' -v_x minus the 3 before."""
    rows = [{"v_x": v} for v in (-0.01, -0.02, -0.03, -0.04, -0.05, -0.06)]
    assert scr._curve_trend(rows) == pytest.approx(30.0)
    assert scr._curve_trend(rows[:5]) is None


@pytest.mark.parametrize("argv", [["--timesteps", "0", "--lever", "a"], ["--seed", "-1", "--lever", "a"], []])
def test_cli_errors(scr, argv, capsys):
    assert scr.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rl_screening:")


def test_final_evaluation_redone_when_trained_further(scr, tmp_path, monkeypatch):
    """A run resumed to a larger budget is evaluated again: the evaluation records the model's steps
    (result.json's num_timesteps) and is reused only for the same steps."""
    import json

    import swimenv.rl.evaluate as ev_mod

    cfg = scr.Config(runs=tmp_path)
    out = scr.run_dir(cfg, "a", 0)
    out.mkdir(parents=True)
    (out / "result.json").write_text(json.dumps({"num_timesteps": 300032}))
    calls = []

    def fake(policy, **kw):
        calls.append(policy)
        return {"v_x": -0.1, "mean_cost": 1e-3, "terminated_rate": 0.0}

    monkeypatch.setattr(ev_mod, "evaluate_policy_spec", fake)
    assert scr.final_evaluation(cfg, "a", 0)["trained_steps"] == 300032 and len(calls) == 1
    assert scr.final_evaluation(cfg, "a", 0)["trained_steps"] == 300032 and len(calls) == 1  # reused
    (out / "result.json").write_text(json.dumps({"num_timesteps": 1000448}))
    assert scr.final_evaluation(cfg, "a", 0)["trained_steps"] == 1000448 and len(calls) == 2  # redone


def test_the_stroke_in_decisions(scr, tmp_path):
    """The report's decisions per stroke: 2 pi / (omega dt), dt the run's control_dt or its mode's default."""
    import json
    import math

    floor = tmp_path / "floor.json"
    floor.write_text(json.dumps({"free": {"omega": 25.0}, "points": [{"omega": 60.0, "ratio": 1.5},
                                                                     {"omega": 70.0, "ratio": 1.7}]}))
    cfg = scr.Config(runs=tmp_path, results=tmp_path / "out" / "r", figure=tmp_path / "out" / "f.png",
                     frequency_floor=floor)
    for lever, kw, f in (("a", {"action_mode": "servo", "control_dt": 0.02}, 2 * math.pi / 0.1),
                         ("h-osc", {"action_mode": "oscillator"}, 22.4)):
        d = tmp_path / lever / "seed0"
        d.mkdir(parents=True)
        (d / "run.json").write_text(json.dumps({"env_kwargs": kw, "mode": kw["action_mode"]}))
        (d / "result.json").write_text(json.dumps({"num_timesteps": 1000, "total_seconds": 10.0}))
        (d / "evaluation.json").write_text(json.dumps({"v_x": -0.098, "mean_cost": 1e-3, "terminated_rate": 0.0,
                                                       "success_rate": 1.0, "gait_frequency": f}))
        (d / "eval.csv").write_text("timesteps,wall_seconds,mean_reward,std_reward,mean_cost,v_x\n")
    rows = {r["lever"]: r for r in scr.collect(cfg)}
    assert rows["a"]["seeds"][0]["decisions_per_stroke"] == pytest.approx(5.0, rel=1e-12)  # 100 ms / 20 ms
    assert rows["h-osc"]["seeds"][0]["control_dt"] == 0.02  # the oscillator's default decision period
    text = scr.write_table(cfg, list(rows.values()))
    table = text.split("decisions per stroke per seed |")[1]
    # 62.83 rad/s: floor 1.5 + 0.2 x 0.283 = 1.557; the agent's 1 mW / (1.557 x 0.653 mW) = 0.98
    assert "| a | 20 | 62.8 | 5.00 | 1.56 | 0.98 |" in table and "| h-osc |" not in table  # servo levers only
    # off the target speed (> 5 %) the shares would compare unlike speeds: dashes
    ev = d.parent.parent / "a" / "seed0" / "evaluation.json"
    ev.write_text(json.dumps({**json.loads(ev.read_text()), "v_x": -0.09}))
    table = scr.write_table(cfg, scr.collect(cfg)).split("decisions per stroke per seed |")[1]
    assert "| a | 20 | 62.8 | 5.00 | – | – |" in table


def test_frequency_floor_interpolates_inside_the_computed_frequencies_only(scr, tmp_path):
    """C*(omega) / C*: 1 at the free optimum, linear between the points, None outside them or without the file."""
    import json

    floor = tmp_path / "floor.json"
    floor.write_text(json.dumps({"free": {"omega": 25.0}, "points": [{"omega": 30.0, "ratio": 1.02},
                                                                     {"omega": 40.0, "ratio": 1.14}]}))
    cfg = scr.Config(frequency_floor=floor)
    assert scr.frequency_floor(cfg, 25.0) == pytest.approx(1.0)
    assert scr.frequency_floor(cfg, 27.5) == pytest.approx(1.01)
    assert scr.frequency_floor(cfg, 35.0) == pytest.approx(1.08)
    assert scr.frequency_floor(cfg, 40.0) == pytest.approx(1.14)
    assert scr.frequency_floor(cfg, 41.0) is None and scr.frequency_floor(cfg, 20.0) is None
    assert scr.frequency_floor(cfg, None) is None and scr.frequency_floor(cfg, float("nan")) is None
    assert scr.frequency_floor(scr.Config(frequency_floor=tmp_path / "missing.json"), 30.0) is None


def test_best_known_takes_the_least_certified_admissible_row(scr, tmp_path):
    """The best-known optimum over K: the least cost among rows with KKT <= 1e-6 that are admissible on 400
    instants (imported rows too); None for a missing cell or file."""
    import json

    rows = [{"K": 1, "cost": 6.5e-4, "kkt_residual": 1e-9, "admissible_400": True},
            {"K": 3, "cost": 4.6e-4, "kkt_residual": 8e-7, "admissible_400": True, "imported": True},
            {"K": 4, "cost": 4.0e-4, "kkt_residual": 3e-2, "admissible_400": True},  # not converged
            {"K": 5, "cost": 3.9e-4, "kkt_residual": 1e-8, "admissible_400": False}]  # breaks the rules
    conv = tmp_path / "conv.json"
    conv.write_text(json.dumps({"cells": {"Jellyfish/power": {"rows": rows}}}))
    cfg = scr.Config(convergence=conv)
    assert scr.best_known(cfg, "Jellyfish") == (4.6e-4, 3)
    assert scr.best_known(cfg, "Leech") is None
    assert scr.best_known(scr.Config(convergence=tmp_path / "missing.json"), "Jellyfish") is None


def test_best_figure_draws_the_highlighted_levers(scr, tmp_path):
    """draw_best_figure writes its PNG from the runs' eval.csv, the highlighted levers only."""
    import json

    runs = tmp_path / "runs"
    for lever in ("o-tau-sd3", "leech-o-tau-sd3-3m"):
        d = runs / lever / "seed0"
        d.mkdir(parents=True)
        (d / "eval.csv").write_text("timesteps,v_x,mean_cost\n20000,-0.01,1e-4\n40000,-0.05,4e-4\n")
    conv = tmp_path / "conv.json"
    conv.write_text(json.dumps({"cells": {"Jellyfish/power": {"rows": [
        {"K": 3, "cost": 4.6e-4, "kkt_residual": 1e-7, "admissible_400": True}]}}}))
    cfg = scr.Config(runs=runs, best_figure=tmp_path / "best.png", convergence=conv)
    rows = [{"lever": "o-tau-sd3", "optimum_cost": 6.53e-4,
             "seeds": [{"seed": 0, "v_x": -0.1, "mean_cost": 1.6e-3, "steps": 40000}]},
            {"lever": "leech-o-tau-sd3-3m", "optimum_cost": 1.447e-4,
             "seeds": [{"seed": 0, "v_x": None, "mean_cost": None, "steps": 40000}]}]
    scr.draw_best_figure(cfg, rows)
    assert (tmp_path / "best.png").stat().st_size > 10_000


def test_training_ended_early_survives_without_the_monitor_logs(scr, tmp_path):
    """The share is computed from the monitor logs (git-ignored) and kept in ``train_ended_early.json`` (committed),
    which a clone without the logs reads: here 2 of the last 5 episodes (the last 20 % of 25) are short."""
    run = tmp_path / "seed0"
    (run / "monitor").mkdir(parents=True)
    lens = [480] * 20 + [480, 100, 480, 37, 480]
    (run / "monitor" / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n'
                                                   + "".join(f"-1.0,{n},0.1\n" for n in lens))
    assert scr._training_ended_early(run) == pytest.approx(0.4)
    import shutil

    shutil.rmtree(run / "monitor")
    assert scr._training_ended_early(run) == pytest.approx(0.4)
    (run / scr.TRAIN_ENDED_EARLY).unlink()
    assert scr._training_ended_early(run) is None


def test_training_ended_early_is_unknown_on_the_gait_interface(scr, tmp_path):
    """One step a stroke: a gait run's episode lengths in steps follow its frequencies, so the share is None."""
    import json

    run = tmp_path / "seed0"
    (run / "monitor").mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"env_kwargs": {"action_mode": "gait"}, "mode": "gait"}))
    (run / "monitor" / "0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n' + "".join(f"-1.0,{n},0.1\n"
                                                                                      for n in [24, 23, 25, 24, 22]))
    assert scr._training_ended_early(run) is None
