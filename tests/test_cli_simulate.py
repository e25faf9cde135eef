"""`swimenv simulate`, run in-process through swimenv.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swimenv.cli import main
from swimenv.model import Chain, enforced_gait, u_posture

COMMON_KEYS = {"mode", "posture", "links", "omega", "period", "periods", "mean_velocity", "diverged", "seconds"}


def run_json(capsys, *argv):
    rc = main(["simulate", "--json", *argv])
    out, err = capsys.readouterr()
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1  # one JSON object
    return json.loads(lines[0])


def test_enforced_json(capsys):
    d = run_json(capsys, "--periods", "2", "--omega", "40", "--amplitude", "0.2")
    assert COMMON_KEYS | {"periodic_mean_velocity"} <= set(d)
    assert d["mode"] == "enforced" and d["posture"] == "u" and d["links"] == 18
    assert d["omega"] == 40.0 and d["period"] == pytest.approx(2 * np.pi / 40) and d["periods"] == 2.0
    assert d["diverged"] is False
    assert len(d["mean_velocity"]) == 2 and len(d["periodic_mean_velocity"]) == 2
    # the CLI reports what the library computes for the same synthetic wave (see _synthetic)
    post = u_posture()
    th_hat = 0.2 * np.exp(-2j * np.pi * np.arange(18) / 17)
    ref = enforced_gait(Chain(post.body), post.eta, th_hat, 40.0, periods=2, v0=post.velocity)
    np.testing.assert_allclose(d["periodic_mean_velocity"], ref.periodic_mean_velocity, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(d["mean_velocity"], ref.mean_velocity, rtol=1e-12, atol=1e-18)


def test_torque_json(capsys):
    # 1e-7 N m per joint for one period of 2*pi/80 s ~ 0.08 s: stays finite
    d = run_json(capsys, "--mode", "torque", "--periods", "1", "--omega", "80", "--amplitude", "1e-7",
                 "--links", "18")
    assert COMMON_KEYS | {"diverged_at"} <= set(d)
    assert d["mode"] == "torque" and d["diverged"] is False and d["diverged_at"] is None
    assert len(d["mean_velocity"]) == 2 and all(np.isfinite(d["mean_velocity"]))
    assert d["mean_velocity"][0] < 0  # still moving left, decelerating from v_o = -0.1 m/s


def test_torque_json_divergence(capsys):
    # 0.3 N m per joint is ~1e4 times the gait's torques: flagged, not a crash
    d = run_json(capsys, "--mode", "torque", "--periods", "1", "--omega", "200", "--posture", "straight",
                 "--links", "6", "--amplitude", "0.3")
    assert d["diverged"] is True and d["mean_velocity"] is None
    assert 0 < d["diverged_at"] <= d["period"]


def test_text_output(capsys):
    assert main(["simulate", "--periods", "1", "--links", "18"]) == 0
    out = capsys.readouterr().out
    assert "mean velocity" in out and "mm/s" in out


@pytest.mark.parametrize("argv,needle", [
    (["--links", "1"], "--links"),
    (["--periods", "0.5"], "--periods"),
    (["--omega", "-3"], "--omega"),
    (["--speed", "0.1"], "negative"),  # the U posture cannot be held swimming to the right
    (["--gait", "/nonexistent/gait.json"], "gait.json"),
])
def test_bad_values_exit_2_with_one_line(capsys, argv, needle):
    rc = main(["simulate", "--json", *argv])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swimenv simulate: error:")
    assert needle in lines[0]


@pytest.mark.parametrize("argv", [["--mode", "sideways"], ["--links", "many"], ["--bogus"]])
def test_unparsable_options_exit_2(capsys, argv):
    # argparse's own errors: exit status 2 and a final "error:" line (after the usage line)
    with pytest.raises(SystemExit) as exc:
        main(["simulate", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith("swimenv") and ": error:" in last  # "swimenv: error:" for unknown options
