"""experiments/stroke_scale.py: an open-loop clock agent's stroke scaled and re-timed. Its loop against the
evaluation's, the scale's and the ramp's effect, the weights restored, and the errors."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from conftest import experiment_script  # noqa: E402

ss = experiment_script("stroke_scale")

ENV = {"control_dt": 0.0125, "phase_clock": 20.0, "episode_seconds": 3.0}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A run folder of a tiny open-loop clock agent (64 steps of PPO), with a stroke large enough to swim."""
    from swimenv.rl.train import train

    out = tmp_path_factory.mktemp("open") / "run"
    train("swimenv/Jellyfish-v0", mode="servo", cost="power", dynamics="nonlinear", timesteps=64, seed=0,
          out=out, n_envs=2, env_overrides=ENV, eval_freq=0,
          hyper_overrides={"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                           "policy": "swimenv.rl.clock_policy:ClockStrokePolicy",
                           "policy_kwargs": "dict(log_std_init=-3.5, stroke_init=0.15, feedback=False)"})
    return out


def test_its_loop_at_scale_1_is_the_evaluation(run):
    """At s = 1 without a ramp the probe plays what evaluate_policy_spec plays: the same speed and cost (the same
    deterministic episodes, seeds 1000-), to rounding."""
    from swimenv.rl.evaluate import evaluate_policy_spec

    model, info, stats = ss.load_open_loop(run)
    p = ss.play(model, info, stats, scale=1.0, ramp=0.0, transient=0.5, episodes=2)
    ev = evaluate_policy_spec(str(run), episodes=2, seed=1000, transient=0.5)
    assert ev["terminated_rate"] == 0.0 and p.ended_at is None and p.n_ended == 0
    assert p.v_x == pytest.approx(ev["v_x"], rel=1e-9, abs=1e-12)
    assert p.cost == pytest.approx(ev["mean_cost"], rel=1e-9)
    assert 0.0 < p.closest < 0.02  # links of a 6 cm body, apart


def test_no_stroke_does_not_swim_and_the_weights_come_back(run):
    """s = 0 is the constant set point alone: no stroke, so next to no speed (the bias's posture change only) and
    a cost far below the stroke's. The model's clock path is the same after the probe."""
    model, info, stats = ss.load_open_loop(run)
    w0 = model.policy.clock_net.weight.detach().clone()
    still = ss.play(model, info, stats, scale=0.0, ramp=0.0, transient=0.5, episodes=1)
    moving = ss.play(model, info, stats, scale=1.0, ramp=0.0, transient=0.5, episodes=1)
    assert abs(still.v_x) < 0.05 * abs(moving.v_x) + 1e-5
    assert still.cost < 0.1 * moving.cost
    assert bool((model.policy.clock_net.weight == w0).all())


def test_the_ramp_changes_only_the_start(run):
    """A start ramp well inside the transient leaves the steady stroke: the joints settle on the same periodic
    orbit, so the cost and the closest links over 1.5-3 s agree to 1e-4 (a probe: 1e-7). The speed v_x does not
    (this random stroke turns, and the ramp shifts its heading: v_x -27.2 against -22.3 mm/s)."""
    model, info, stats = ss.load_open_loop(run)
    a = ss.play(model, info, stats, scale=1.0, ramp=0.0, transient=1.5, episodes=1)
    b = ss.play(model, info, stats, scale=1.0, ramp=0.25, transient=1.5, episodes=1)
    assert b.cost == pytest.approx(a.cost, rel=1e-4)
    assert b.closest == pytest.approx(a.closest, rel=1e-4)
    assert b.ramp == 0.25 and a.ramp == 0.0 and b.omega == 20.0
    # a ramp over the whole window does change it: the stroke is smaller there
    c = ss.play(model, info, stats, scale=1.0, ramp=3.0, transient=1.5, episodes=1)
    assert c.cost < 0.9 * a.cost


@pytest.mark.parametrize("kw, match", [({"scale": -1.0}, "scale"), ({"omega": 0.0}, "omega"),
                                       ({"ramp": -0.1}, "ramp"), ({"episodes": 0}, "episodes")])
def test_bad_arguments(run, kw, match):
    model, info, stats = ss.load_open_loop(run)
    with pytest.raises(ValueError, match=match):
        ss.play(model, info, stats, **kw)


def test_a_feedback_policy_is_refused(tmp_path):
    from swimenv.rl.train import train

    out = tmp_path / "fb"
    train("swimenv/Jellyfish-v0", mode="servo", cost="power", dynamics="nonlinear", timesteps=32, seed=0, out=out,
          n_envs=2, env_overrides=ENV, eval_freq=0, hyper_overrides={"n_steps": 16, "batch_size": 32, "n_epochs": 1})
    with pytest.raises(ValueError, match="feedback=False"):
        ss.load_open_loop(out)


def test_cli_errors(capsys):
    for argv, msg in ((["--episodes", "0"], "--episodes"), (["--scales", "-1"], "--scales"),
                      (["--omegas", "0"], "--omegas"), (["--runs", "no/such/run"], "no run folder")):
        with pytest.raises(SystemExit) as e:
            ss.parse_args(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert ss.parse_args(["--scales", "1", "1.2"]).scales == (1.0, 1.2)
    assert np.isclose(ss.Config().ramp, 0.5)
