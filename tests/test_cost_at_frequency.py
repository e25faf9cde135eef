"""experiments/cost_at_frequency.py: the command line, and the continuation path through the stored points (a new
frequency starts from its stored neighbour's gait, not from the free optimum's)."""

from __future__ import annotations

import json
import types

import numpy as np
import pytest

from conftest import experiment_script


@pytest.fixture(scope="module")
def caf():
    return experiment_script("cost_at_frequency")


def test_cli(caf):
    assert caf.parse_args(["--omegas", "80", "90"]).omegas == (80.0, 90.0)
    assert caf.parse_args([]).omegas == caf.Config().omegas
    for bad in (["--omegas", "-3"], ["--omegas", "0"], ["--omegas", "inf"]):
        with pytest.raises(SystemExit) as e:
            caf.parse_args(bad)
        assert e.value.code == 2


def test_a_new_frequency_continues_from_its_stored_neighbour(caf, tmp_path, monkeypatch):
    l = 3
    stored = {w: np.full(l, 0.1 * w) + 0j for w in (30.0, 40.0)}
    out = tmp_path / "caf.json"
    out.write_text(json.dumps({"points": [{"omega": w, "cost": 1.0, "ratio": 1.0, "joint_phasors":
                                           np.stack([ph.real, ph.imag], -1)[None].tolist()} for w, ph in stored.items()]}))
    calls = []

    def fake_solve(posture, cost, *, rules, starts=None, initial=None, omega_bounds=None, perturbed_starts=None):
        gait = types.SimpleNamespace(peak_joint_angle=1.0, min_clearance=0.004)
        if initial is None:  # the free optimum
            gait.joint_phasors = np.full((1, l), 1.0) + 0j
            return types.SimpleNamespace(omega=25.0, mean_cost=1.0, kkt_residual=0.0, gait=gait)
        calls.append((omega_bounds[0], initial[0][1].copy()))
        gait.joint_phasors = np.full((1, l), omega_bounds[0]) + 0j
        return types.SimpleNamespace(omega=omega_bounds[0], mean_cost=2.0, kkt_residual=0.0, gait=gait,
                                     admissible_2048=types.SimpleNamespace(admissible=True))

    monkeypatch.setattr(caf, "solve_gait_ipopt", fake_solve)
    monkeypatch.setattr(caf, "make_posture", lambda *a: None)
    caf.main(caf.Config(omegas=(50.0, 60.0), out=str(out)))
    assert [w for w, _ in calls] == [50.0, 60.0]  # the stored 30 and 40 are not solved again
    np.testing.assert_allclose(calls[0][1].ravel(), stored[40.0].ravel())  # 50 starts from the stored 40's gait
    np.testing.assert_allclose(calls[1][1].ravel(), 50.0)  # 60 from the new 50's
    pts = json.loads(out.read_text())["points"]
    assert [p["omega"] for p in pts] == [30.0, 40.0, 50.0, 60.0] and pts[-1]["ratio"] == 2.0
