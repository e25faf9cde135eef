"""The study's headline (issue 18): one row per cell, the best agent of each family, ratios against the
best-K yardstick, ✗ off the target; the best-K optimum read from the solver's certified rows (issue 17);
the cost-speed figure drawn."""

from __future__ import annotations

import json

import pytest

from swimenv.study import grid
from swimenv.study.headline import COLUMNS, headline_markdown, headline_rows, load_curves, plot_cost_speed

CELL = {"env": "swimenv/Jellyfish-v0", "cost": "power", "dynamics": "nonlinear"}


def _row(agent, cost, v, on=1.0, seeds=3, **kw):
    return {**CELL, "agent": agent, "mean_cost": cost, "v_x": v, "at_target": on, "seeds": seeds,
            "mean_cost_sd": 0.0, "v_x_sd": 0.0, **kw}


ROWS = [
    _row("expert", 0.655e-3, -0.0699, on=0.0, seeds=0),
    _row("expert-optimal", 0.653e-3, -0.1000, seeds=0),
    _row("expert-optimal-K", 0.500e-3, -0.1000, seeds=0, harmonics=3),
    # RL from scratch: one off target but cheap, one nearer the target speed; neither on target
    _row("ppo-gait", 0.01e-3, 0.0001, on=0.0),
    _row("ppo-servo", 0.97e-3, -0.0276, on=0.0),
    # black-box search: on target beats off target whatever the cost
    _row("cmaes-gait", 0.715e-3, -0.1006),
    _row("cmaes-gait (2 s, then 6 s)", 0.722e-3, -0.0995),
    # expert-helped
    _row("bc+ppo-torque", 0.599e-3, -0.1008),
    _row("ppo-residual", 0.968e-3, -0.0992, on=1 / 3),
]


def test_one_row_per_cell_with_the_best_of_each_family_against_the_best_k_optimum():
    (h,) = headline_rows(ROWS, curves={})
    assert h.k1.cost == pytest.approx(0.653e-3) and h.k1.K == 1
    assert h.best.cost == pytest.approx(0.500e-3) and h.best.K == 3 and h.best.tracked
    e = h.entries
    assert e["paper's gait"].agent == "expert" and not e["paper's gait"].hit
    assert e["RL from scratch"].agent == "ppo-servo"  # off target: the speed nearest the target wins
    assert e["black-box search"].agent == "cmaes-gait"  # both on target: the lower cost
    assert e["expert-helped"].agent == "bc+ppo-torque"  # 3/3 on target beats 1/3
    md = headline_markdown([h])
    line = next(x for x in md.splitlines() if x.startswith("| Jellyfish-v0 power nonlinear"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert len(cells) == 1 + len(COLUMNS)
    assert cells[5] == "1.43× · -100.6 (cmaes-gait)"  # 0.715 / 0.500
    assert cells[4].endswith("✗ (ppo-servo)") and "1.94×" in cells[4]
    assert cells[2].startswith("0.5 mW · -100.0 (K=3)")


def test_without_a_tracked_best_k_row_the_optimiser_curve_gives_it_and_k1_is_the_floor():
    rows = [r for r in ROWS if r["agent"] != "expert-optimal-K"]
    curves = {(CELL["env"], "power", "nonlinear"): {"K1": [], "Kbest": [(-0.12, 0.7e-3), (-0.08, 0.3e-3)],
                                                     "K_best": 5}}
    (h,) = headline_rows(rows, curves=curves)
    assert h.best.cost == pytest.approx(0.5e-3) and h.best.K == 5 and not h.best.tracked
    (h,) = headline_rows(rows, curves={})  # nothing beyond K = 1: the yardstick is the K = 1 optimum
    assert h.best == h.k1


def test_load_curves_reads_the_solver_file_and_tolerates_its_absence(tmp_path):
    assert load_curves(tmp_path / "missing.json") == {}
    p = tmp_path / "c.json"
    p.write_text(json.dumps({"Jellyfish/power": {"K1": [[-100.0, 6.5e-4, 25.0, 1e-9, True], [-90.0, 5e-4, 24.0, 1e-2, True]],
                                                 "Kbest": [[-100.0, 5e-4]], "K_best": 2},
                             "Leech/power": {"K1": [[-100.0, 1.4e-4]], "Kbest": [[-100.0, 1.3e-4, 15.0, 0.1, True]],
                                             "K_best": 2}}))
    c = load_curves(p)[("swimenv/Jellyfish-v0", "power", "nonlinear")]
    assert c["K1"] == [(-0.1, 6.5e-4)] and c["K_best"] == 2  # the uncertified point (KKT 1e-2) is left out
    leech = load_curves(p)[("swimenv/Leech-v0", "power", "nonlinear")]
    assert leech["Kbest"] == [] and leech["K_best"] is None  # no certified best-K point: no best-K curve


def test_cost_speed_figure_is_drawn(tmp_path):
    plot_cost_speed(tmp_path / "cs.png", ROWS, curves={})
    assert (tmp_path / "cs.png").stat().st_size > 10_000


def test_best_k_gait_takes_only_certified_rows(tmp_path):
    ph = [[[0.1, 0.2]] * 17]
    rows = [{"K": 1, "cost": 6.5e-4, "omega": 25.0, "kkt_residual": 1e-9, "admissible_400": True, "joint_phasors": ph},
            {"K": 2, "cost": 5.6e-4, "omega": 24.0, "kkt_residual": 1e-2, "admissible_400": True,  # not a KKT point
             "joint_phasors": ph * 2},
            {"K": 3, "cost": 4.0e-4, "omega": 15.0, "kkt_residual": 1e-8, "admissible_400": False,  # inadmissible
             "joint_phasors": ph * 3}]
    p = tmp_path / "conv.json"
    p.write_text(json.dumps({"cells": {"Jellyfish/power": {"rows": rows}}}))
    b = grid.best_k_gait("swimenv/Jellyfish-v0", "power", "nonlinear", path=p)
    assert b["harmonics"] == 1 and b["mean_cost"] == 6.5e-4
    name, phasors, omega = b["initial"][0]
    assert phasors.shape == (1, 17) and phasors[0, 0] == 0.1 + 0.2j and omega == 25.0
    assert grid.best_k_gait("swimenv/Jellyfish-v0", "power", "bilinear", path=p) is None
    assert grid.best_k_gait("swimenv/Leech-v0", "power", "nonlinear", path=p) is None


def test_best_k_gait_leaves_out_imported_rows(tmp_path):
    """An imported `swimenv solve` record (convergence_in_k.py --import) is a best-known cost, not the tracked
    yardstick: the expert's margin solve from it is too slow for a study job (grid.best_k_gait)."""
    ph = [[[0.1, 0.2]] * 17]
    rows = [{"K": 1, "cost": 6.5e-4, "omega": 25.0, "kkt_residual": 1e-9, "admissible_400": True, "joint_phasors": ph},
            {"K": 2, "cost": 5.6e-4, "omega": 24.0, "kkt_residual": 1e-9, "admissible_400": True, "joint_phasors": ph * 2},
            {"K": 3, "cost": 4.6e-4, "omega": 15.7, "kkt_residual": 7.8e-7, "admissible_400": True,
             "joint_phasors": ph * 3, "imported": {"file": "experiments/results/power_k3_homotopy.json"}}]
    p = tmp_path / "conv.json"
    p.write_text(json.dumps({"cells": {"Jellyfish/power": {"rows": rows}}}))
    b = grid.best_k_gait("swimenv/Jellyfish-v0", "power", "nonlinear", path=p)
    assert b["harmonics"] == 2 and b["mean_cost"] == 5.6e-4
    rows[2].pop("imported")
    p.write_text(json.dumps({"cells": {"Jellyfish/power": {"rows": rows}}}))
    assert grid.best_k_gait("swimenv/Jellyfish-v0", "power", "nonlinear", path=p)["harmonics"] == 3


def test_best_k_gait_tracks_at_most_three_harmonics(tmp_path):
    """A certified row above grid.TRACK_K_MAX harmonics is a best-known cost, not the tracked yardstick: the
    expert's margin solve from the bending-rate K = 5 optimum did not return in 55 min."""
    ph = [[[0.1, 0.2]] * 17]
    rows = [{"K": k, "cost": c, "omega": 16.5, "kkt_residual": 1e-8, "admissible_400": True, "joint_phasors": ph * k}
            for k, c in ((1, 515.5), (2, 416.7), (3, 384.0), (4, 374.4), (5, 368.1))]
    p = tmp_path / "conv.json"
    p.write_text(json.dumps({"cells": {"Jellyfish/bending_rate": {"rows": rows}}}))
    b = grid.best_k_gait("swimenv/Jellyfish-v0", "bending_rate", "nonlinear", path=p)
    assert grid.TRACK_K_MAX == 3 and b["harmonics"] == 3 and b["mean_cost"] == 384.0
    assert b["initial"][0][1].shape == (3, 17)
