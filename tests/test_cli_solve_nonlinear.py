"""``swimenv solve --model nonlinear``."""

import json

import pytest

from swimenv.cli import main


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_solve_nonlinear_json(capsys):
    # one start keeps the test short (every start ends at the same gait: experiments/nonlinear_optimum.py)
    rc, out, _ = _run(capsys, ["solve", "--model", "nonlinear", "--cost", "power", "--starts", "frequency-scaled",
                               "--json"])
    assert rc == 0
    d = json.loads(out)
    # today's keys are kept
    for key in ("cost", "posture", "links", "speed", "actuated", "amplitude_bound", "symmetric", "omega", "period",
                "mean_cost", "lam", "beta", "one_minus_beta", "bound_active", "amplitude_sq", "mirror_symmetric",
                "constraint_residual", "v_bilinear", "v_nonlinear", "vy_bilinear", "vy_nonlinear", "torque_phasor",
                "theta_phasor", "solve_seconds"):
        assert key in d, key
    assert d["model"] == "nonlinear" and d["harmonics"] == 1
    assert len(d["joint_phasors"]) == 1 and len(d["joint_phasors"][0]) == 17 and len(d["joint_phasors"][0][0]) == 2
    # the periodic-mean velocity of the optimised gait meets the target to 0.1 %
    assert d["v_nonlinear"] == pytest.approx(-0.1, rel=1e-3)
    assert d["mean_cost"] < 0.660e-3  # below the crude search of issue 10
    assert d["kkt_residual"] < 1e-4 and d["solve_seconds"] > 0
    assert d["amplitude_bound"] is None  # off by default for this model


def test_solve_bilinear_has_new_keys(capsys):
    rc, out, _ = _run(capsys, ["solve", "--json"])
    d = json.loads(out)
    assert rc == 0 and d["model"] == "bilinear" and d["harmonics"] == 1 and d["kkt_residual"] is None
    assert len(d["joint_phasors"][0]) == 17


def test_solve_nonlinear_text(capsys):
    rc, out, _ = _run(capsys, ["solve", "--model", "nonlinear", "--amplitude-bound", "10", "--starts",
                               "frequency-scaled"])
    assert rc == 0 and "least-cost power gait" in out and "KKT residual" in out


@pytest.mark.parametrize("argv, match", [
    # a stroke of ||theta_hat||^2 <= 0.01 does not reach -0.1 m/s within 10 SLSQP steps
    (["solve", "--model", "nonlinear", "--amplitude-bound", "0.01", "--starts", "frequency-scaled", "--max-iter", "10"],
     "target_speed"),
    (["solve", "--model", "nonlinear", "--starts", "sideways"], "unknown starts"),
    (["solve", "--model", "nonlinear", "--actuated", "odd"], "every joint actuated"),
    (["solve", "--model", "nonlinear", "--harmonics", "0"], "--harmonics"),
    (["solve", "--model", "nonlinear", "--joint-limit", "4"], "--joint-limit"),
    (["solve", "--harmonics", "3"], "--model nonlinear"),
])
def test_solve_nonlinear_errors_one_line_exit_2(capsys, argv, match):
    rc, _out, err = _run(capsys, argv)
    assert rc == 2
    assert match in err and err.count("\n") == 1
