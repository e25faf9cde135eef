"""``swimenv solve --model nonlinear``."""

import json

import pytest

from swimenv.cli import main


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


# A 6-link straight body keeps the solves short (3-4 s against ~40 s for the 18-link Jellyfish, whose
# K = 1 optimum tests/test_ipopt_solver.py checks against SLSQP's 0.6512 mW); one start, as every start
# ends at the same gait (experiments/nonlinear_optimum.py).
SMALL = ["--links", "6", "--posture", "straight", "--starts", "frequency-scaled"]


@pytest.fixture(scope="module")
def small_json():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["solve", "--model", "nonlinear", "--cost", "power", *SMALL, "--json"])
    return rc, json.loads(buf.getvalue())


def test_solve_nonlinear_json(small_json):
    rc, d = small_json
    assert rc == 0
    # today's keys are kept
    for key in ("cost", "posture", "links", "speed", "actuated", "amplitude_bound", "symmetric", "omega", "period",
                "mean_cost", "lam", "beta", "one_minus_beta", "bound_active", "amplitude_sq", "mirror_symmetric",
                "constraint_residual", "v_bilinear", "v_nonlinear", "vy_bilinear", "vy_nonlinear", "torque_phasor",
                "theta_phasor", "solve_seconds"):
        assert key in d, key
    assert d["model"] == "nonlinear" and d["harmonics"] == 1 and d["links"] == 6 and d["posture"] == "straight"
    assert len(d["joint_phasors"]) == 1 and len(d["joint_phasors"][0]) == 5 and len(d["joint_phasors"][0][0]) == 2
    # the periodic-mean velocity of the optimised gait meets the target to 0.1 %
    assert d["v_nonlinear"] == pytest.approx(-0.1, rel=1e-3)
    # the bar: a KKT point, admissible on 400 instants a period
    assert d["kkt_residual"] <= 1e-6 and d["admissible_400"] is True and d["solve_seconds"] > 0
    assert d["amplitude_bound"] is None and d["bound_active"] is False  # off by default for this model


def test_solve_bilinear_has_new_keys(capsys):
    rc, out, _ = _run(capsys, ["solve", "--json"])
    d = json.loads(out)
    assert rc == 0 and d["model"] == "bilinear" and d["harmonics"] == 1 and d["kkt_residual"] is None
    assert len(d["joint_phasors"][0]) == 17


def test_solve_nonlinear_text(capsys, small_json):
    """The text report with an amplitude bound the optimum does not reach (its ||theta_hat||^2 is 2.5 rad^2):
    the same KKT point as the unbounded JSON solve, so the printed cost and frequency are the JSON's."""
    _, d = small_json
    assert d["amplitude_sq"] < 10 * 0.9
    rc, out, _ = _run(capsys, ["solve", "--model", "nonlinear", "--amplitude-bound", "10", *SMALL])
    assert rc == 0 and "least-cost power gait" in out and "KKT residual" in out and "||theta_hat||^2 <= 10" in out
    cost = float(out.split("mean cost = ")[1].split()[0])
    omega = float(out.split("omega = ")[1].split()[0])
    # printed to 6 significant digits; IPOPT stops both solves at KKT <= 1e-6 (relative agreement ~1e-8)
    assert cost == pytest.approx(d["mean_cost"], rel=1e-5)
    assert omega == pytest.approx(d["omega"], rel=1e-5)


@pytest.mark.parametrize("argv, match", [
    # a stroke of ||theta_hat||^2 <= 0.01 does not reach -0.1 m/s within 10 IPOPT iterations
    (["solve", "--model", "nonlinear", "--amplitude-bound", "0.01", *SMALL, "--max-iter", "10"], "target_speed"),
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


def test_start_from_a_record_continues_in_k(small_json, tmp_path, capsys):
    """``--start-from`` a K = 1 record with ``--harmonics 2``: the record's gait padded with a zero second
    harmonic, solved alone. On this body no rule binds (peak joint 0.78 rad against 2.83, closest links
    17.9 mm against 8.9), and the K = 2 KKT point is the K = 1 optimum (measured: equal to 1e-15)."""
    _, d1 = small_json
    assert d1["peak_joint_angle"] < 0.5 * d1["joint_limit"] and d1["min_clearance"] > 1.5 * d1["contact_clearance"]
    f = tmp_path / "k1.json"
    f.write_text(json.dumps(d1))
    rc, out, _ = _run(capsys, ["solve", "--model", "nonlinear", "--links", "6", "--posture", "straight",
                               "--harmonics", "2", "--start-from", str(f), "--json"])
    d2 = json.loads(out)
    assert rc == 0 and d2["harmonics"] == 2 and len(d2["joint_phasors"]) == 2
    assert d2["kkt_residual"] <= 1e-6 and d2["admissible_400"] is True
    assert d2["mean_cost"] == pytest.approx(d1["mean_cost"], rel=1e-8)
    assert d2["start"].startswith("k1.json (K=1")


@pytest.mark.parametrize("content, extra, match", [
    (None, [], "cannot read a JSON object"),
    ("[1, 2]", [], "has no joint_phasors and omega"),
    ('{"joint_phasors": [[[0, 0]]], "omega": 20}', [], "has 1 joint phasors a harmonic; this body has 5 joints"),
    ('{"joint_phasors": [[[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]], [[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]], '
     '"omega": 20}', [], "has 2 harmonics, more than --harmonics 1"),
    ('{"joint_phasors": [[[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]], "omega": -1}', [], "omega must be"),
    ('{"joint_phasors": [["a", 0]], "omega": 20}', [], "rows of [re, im] pairs"),
    ('{"joint_phasors": [[[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]], "omega": 20}', ["--starts", "amplitude"],
     "exclude each other"),
])
def test_start_from_bad_files_one_line_exit_2(tmp_path, capsys, content, extra, match):
    f = tmp_path / "start.json"
    if content is not None:
        f.write_text(content)
    rc, _out, err = _run(capsys, ["solve", "--model", "nonlinear", "--links", "6", "--posture", "straight",
                                  "--start-from", str(f), *extra])
    assert rc == 2 and match in err and err.count("\n") == 1


def test_start_from_needs_the_nonlinear_model(tmp_path, capsys):
    rc, _out, err = _run(capsys, ["solve", "--start-from", str(tmp_path / "x.json")])
    assert rc == 2 and "--start-from applies only with --model nonlinear" in err


def test_homotopy_flags_reach_the_solver(small_json, tmp_path, capsys):
    """``--start-from`` with ``--mu-strategy monotone --aggregate-rho 200,2000`` (two aggregate rounds, then the
    exact rows, from a first barrier of 1e-6): the same certified K = 1 optimum as the plain solve."""
    _, d1 = small_json
    f = tmp_path / "k1.json"
    f.write_text(json.dumps(d1))
    rc, out, _ = _run(capsys, ["solve", "--model", "nonlinear", "--links", "6", "--posture", "straight",
                               "--start-from", str(f), "--mu-strategy", "monotone", "--aggregate-rho", "200,2000", "--lean-rows", "3",
                               "--json"])
    d = json.loads(out)
    assert rc == 0 and d["kkt_residual"] <= 1e-6 and d["admissible_400"] is True
    assert d["mean_cost"] == pytest.approx(d1["mean_cost"], rel=1e-6)


@pytest.mark.parametrize("argv, match", [
    (["solve", "--aggregate-rho", "200"], "--aggregate-rho applies only with --model nonlinear"),
    (["solve", "--mu-strategy", "monotone"], "--mu-strategy applies only with --model nonlinear"),
    (["solve", "--model", "nonlinear", *SMALL, "--aggregate-rho", "0"], "--aggregate-rho"),
    (["solve", "--model", "nonlinear", *SMALL, "--aggregate-rho", "nan"], "--aggregate-rho"),
    (["solve", "--model", "nonlinear", *SMALL, "--aggregate-rho", "200,big"], "--aggregate-rho must be numbers"),
    (["solve", "--model", "nonlinear", *SMALL, "--aggregate-rho", "200,-1"], "--aggregate-rho"),
    (["solve", "--model", "nonlinear", *SMALL, "--lean-rows", "-1"], "--lean-rows"),
    (["solve", "--lean-rows", "3"], "--lean-rows applies only with --model nonlinear"),
])
def test_homotopy_flags_bad_input_one_line_exit_2(capsys, argv, match):
    rc, _out, err = _run(capsys, argv)
    assert rc == 2 and match in err and err.count("\n") == 1
