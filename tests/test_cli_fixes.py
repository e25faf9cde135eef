"""The rules behind issue 19's CLI fixes, checked independently of the messages (the probe table,
tests/test_cli_probe.py, checks those): the model-range limits of `swimenv simulate`, the RK4 step
bound it blames, figures that never overwrite, and flags that act rather than being ignored."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from swimenv.cli import main
from swimenv.commands import figures as figures_cmd
from swimenv.commands.simulate import MAX_RATE, check_enforced_gait, max_rk4_step
from swimenv.model import BodyParams, Chain, make_posture, pack_state


def test_peak_joint_angle_rule_against_sampled_time():
    # check_enforced_gait's closed form |d eta| + |d theta_hat| is the max over t of the joint angle:
    # sampled on 20001 points of one period, the peak agrees to 1e-6 rad; a gait just past pi is refused
    rng = np.random.default_rng(3)
    post = make_posture("u", BodyParams(), -0.1)
    th = 0.2 * (rng.standard_normal(18) + 1j * rng.standard_normal(18))
    t = np.linspace(0, 2 * np.pi, 20001)
    phi = np.diff(post.eta)[None] + np.real(np.diff(th)[None] * np.exp(1j * t)[:, None])
    sampled = np.max(np.abs(phi))
    closed = np.max(np.abs(np.diff(post.eta)) + np.abs(np.diff(th)))
    assert sampled == pytest.approx(closed, abs=1e-6)
    scale = np.pi / closed
    check_enforced_gait(post.eta, th * 0.999 * scale, 1.0, "x")  # bends a joint just below pi: accepted ...
    with pytest.raises(ValueError, match="past pi"):
        check_enforced_gait(post.eta, th * 1.3 * scale, 1.0, "x")  # ... and past it: refused
    # the rate rule: omega x max |theta_hat_i| against the env's 500 rad/s
    w = MAX_RATE / np.max(np.abs(th))
    check_enforced_gait(post.eta, th, 0.99 * w, "x")
    with pytest.raises(ValueError, match="rad/s"):
        check_enforced_gait(post.eta, th, 1.01 * w, "x")


def test_rk4_step_bound_matches_the_design_notes_eigenvalues():
    # DESIGN.md (pitfalls): linearised about the U posture at v_o, n = 18, eigenvalue magnitudes up to
    # ~150 1/s. max_rk4_step's finite-difference Jacobian gives 148.8 1/s, i.e. --dt <= 6.7 ms.
    post = make_posture("u", BodyParams(), -0.1)
    chain = Chain(post.body)
    h, lam = max_rk4_step(chain, pack_state(post.eta, np.zeros(18), post.velocity))
    assert lam == pytest.approx(150.0, rel=0.03)
    assert h == pytest.approx(1 / lam)
    # RK4's stability polynomial at lambda h = -1 (the bound) is inside the unit disc, at -3 outside
    R = lambda z: 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24  # noqa: E731
    assert abs(R(-1.0)) < 1 and abs(R(1j * 1.0)) <= 1 and abs(R(-3.0)) > 1


def test_simulate_inside_the_range_still_answers(capsys):
    # the paper's regime (40 rad/s, 0.3 rad) passes every new check and gives the same mean velocity
    assert main(["simulate", "--json", "--periods", "2"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["diverged"] is False and -0.2 < d["periodic_mean_velocity"][0] < 0.2
    # a torque run whose --dt is inside RK4's range and the gait period's twentieth is run
    assert main(["simulate", "--json", "--mode", "torque", "--periods", "1", "--dt", "5e-4",
                 "--amplitude", "1e-7", "--omega", "80"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["dt"] == 5e-4 and d["diverged"] is False


def test_figures_default_is_a_new_folder(tmp_path, monkeypatch, capsys):
    written = []

    def fake(out, pareto_points=14):
        os.makedirs(out, exist_ok=True)
        written.append(out)
        return [os.path.join(out, "fig3_gaits.png")]

    monkeypatch.setattr(figures_cmd, "write_figures", fake)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "figures").mkdir()  # e.g. a previous run's, or the repo's own folder
    assert main(["figures"]) == 0
    assert main(["figures"]) == 0
    assert written == ["figures-2", "figures-3"]  # never an existing folder
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "fig3_gaits.png").write_bytes(b"tracked")
    assert main(["figures", "--out", "docs"]) == 2  # refused: it holds the figures
    assert main(["figures", "--out", "docs", "--force"]) == 0  # asked for: regenerated
    assert written[-1] == "docs"


def test_evaluate_mode_flag_acts(capsys):
    # --mode servo alone is applied (the env runs servo set points); with a contradicting
    # --env-kwarg it is refused (the probe), never silently overridden
    argv = ["evaluate", "--policy", "expert", "--env", "swimenv/Jellyfish-v0", "--episodes", "1", "--json",
            "--env-kwarg", "episode_seconds=0.6", "--transient", "0.1"]
    assert main([*argv, "--mode", "servo"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mode"] == "servo" and d["env_kwargs"]["action_mode"] == "servo"


@pytest.mark.parametrize("command,flag,bound", [
    ("simulate", "--links", "2..100"), ("simulate", "--omega", "10000]"), ("simulate", "--periods", "1..1000"),
    ("simulate", "--dt", "1/|lambda_max|"), ("solve", "--links", "2..100"), ("solve", "--harmonics", "1..8"),
    ("solve", "--max-iter", "1..5000"), ("render", "--seconds", "(0, 60]"), ("render", "--size", "4096"),
    ("evaluate", "--episodes", "1..4096"), ("demos", "--episodes", "1..4096"), ("tune", "--trials", "1..1000"),
    ("tune", "--timesteps", "1..1e+07"), ("tune", "--hyper", "n_envs 1..64"), ("figures", "--pareto-points", "2..100"),
])
def test_help_states_each_size_bound(command, flag, bound):
    from swimenv.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    action = next(a for a in sub.choices[command]._actions if flag in a.option_strings)
    assert bound in " ".join(action.help.split()), (command, flag, action.help)


def test_a_bug_is_one_line_and_exit_1(monkeypatch, capsys):
    import swimenv.commands.table2 as table2

    def broken(args):
        raise RuntimeError("something inside\nbroke")

    monkeypatch.setattr(table2, "run", broken)
    monkeypatch.delenv("SWIMENV_TRACEBACK", raising=False)
    assert main(["table2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["swimenv table2: internal error: RuntimeError: something inside; broke (please report it; "
                   "SWIMENV_TRACEBACK=1 shows the traceback)"]
    monkeypatch.setenv("SWIMENV_TRACEBACK", "1")
    with pytest.raises(RuntimeError, match="broke"):
        main(["table2"])
