"""``experiments/servo_interface_floor.py --mode torque`` (issue 20 item 4): ``expert-optimal``'s own torque law,
held for one decision, carries the K = 1 optimum at 1 ms decisions and diverges from 2 ms on. The servo mode's
measurement (~3 min) is not re-run here; both committed records are checked."""

import json
from dataclasses import replace

import pytest

from conftest import REPO, experiment_script

pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def script():
    return experiment_script("servo_interface_floor")


def test_held_torques_swim_at_1_ms_and_diverge_at_2_ms(script, tmp_path):
    cfg = replace(script.TORQUE, control_dts=(0.001, 0.002), episodes=1, episode_seconds=1.0, out=tmp_path / "t")
    rows = {r["control_dt_ms"]: r for r in script.main(cfg)}
    assert rows[1.0]["terminated_rate"] == 0.0
    # 0.5-1 s after a one-period (0.25 s) ramp: on its way to -100 mm/s (the 4 s record: -100.03)
    assert -110 < rows[1.0]["v_x_mm_s"] < -60
    assert rows[2.0]["terminated_rate"] == 1.0 and rows[2.0]["diverged_rate"] == 1.0
    md = (tmp_path / "t.md").read_text()
    assert "--mode torque" in md and md.count("\n|") == 4


@pytest.mark.parametrize("stem, swims", [("torque_interface_floor", {1.0}),
                                          ("servo_interface_floor", {5.0, 10.0, 12.5})])
def test_the_committed_records(stem, swims):
    rows = json.loads((REPO / "experiments" / "results" / f"{stem}.json").read_text())["rows"]
    for r in rows:
        if r["control_dt_ms"] in swims:  # the optimum: 0.6512 mW at -100 mm/s (tracked: 0.650-0.653 mW)
            assert r["terminated_rate"] == 0.0
            assert r["v_x_mm_s"] == pytest.approx(-100.0, abs=0.5) and r["cost_mW"] == pytest.approx(0.6512, rel=0.005)
        else:
            assert r["terminated_rate"] == 1.0
    assert {r["control_dt_ms"] for r in rows} > swims
