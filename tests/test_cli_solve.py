"""The ``swimenv solve`` and ``swimenv table2`` commands."""

import json

import pytest

from swimenv.cli import main


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_solve_json_keys(capsys):
    rc, out, _ = _run(capsys, ["solve", "--cost", "torque_rate", "--json"])
    assert rc == 0
    d = json.loads(out)
    for key in ("omega", "period", "mean_cost", "beta", "amplitude_sq", "mirror_symmetric", "v_bilinear",
                "v_nonlinear", "torque_phasor", "theta_phasor", "solve_seconds"):
        assert key in d
    assert d["omega"] == pytest.approx(83.9, rel=0.01)
    assert d["mirror_symmetric"] is False
    assert len(d["torque_phasor"]) == 17 and len(d["theta_phasor"]) == 18 and len(d["theta_phasor"][0]) == 2
    assert d["v_bilinear"] == pytest.approx(-0.1003, rel=0.05)
    assert d["v_nonlinear"] == pytest.approx(-0.0674, rel=0.05)
    assert 0 < d["solve_seconds"] < 5


def test_solve_options_and_text_output(capsys):
    rc, out, _ = _run(capsys, ["solve", "--cost", "power", "--symmetric", "--actuated", "all",
                               "--amplitude-bound", "5"])
    assert rc == 0 and "omega =" in out and "mirror symmetric: True" in out
    rc, out, _ = _run(capsys, ["solve", "--posture", "straight", "--links", "10", "--cost", "bending_rate",
                               "--actuated", "odd", "--json"])
    d = json.loads(out)
    assert rc == 0 and len(d["torque_phasor"]) == 5 and d["actuated"] == [1, 3, 5, 7, 9]


@pytest.mark.parametrize("argv, match", [
    (["solve", "--cost", "speed"], "valid costs are: perturbation"),
    (["solve", "--amplitude-bound", "0.001"], "unreachable"),
    (["solve", "--amplitude-bound", "none"], "unbounded"),
    (["solve", "--posture", "straight", "--symmetric"], "mirror symmetric"),
    (["solve", "--amplitude-bound", "-2"], "amplitude-bound"),
    (["solve", "--actuated", "0,40"], "actuated"),
])
def test_solve_errors_one_line_exit_2(capsys, argv, match):
    rc, _out, err = _run(capsys, argv)
    assert rc == 2
    assert match in err and err.count("\n") == 1 and err.startswith("swimenv solve: error:")


def test_table2_json(capsys):
    rc, out, _ = _run(capsys, ["table2", "--json"])
    assert rc == 0
    rows = json.loads(out)
    assert [r["cost"] for r in rows] == ["power", "bending_rate", "torque_rate"]
    for r in rows:
        assert r["omega"] == pytest.approx(r["paper_omega"], rel=0.01)
        assert r["v_nonlinear"] == pytest.approx(r["paper_v_nonlinear"], rel=0.05)
        assert r["v_bilinear"] == pytest.approx(r["paper_v_bilinear"], rel=0.05)
        assert "solve_seconds" in r and "mirror_symmetric" in r
    rc, out, _ = _run(capsys, ["table2"])
    assert rc == 0 and "paper" in out and "torque_rate" in out
