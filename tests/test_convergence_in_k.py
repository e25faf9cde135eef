"""experiments/convergence_in_k.py --import: a certified `swimenv solve --json` record becomes a cell's K row only
when it is the cell's problem, certified, admissible on 2048 instants and its cost and speed agree with the
periodic solution on twice the collocation points; the command line's errors (argparse: exit 2, nothing
written)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from conftest import REPO as ROOT, experiment_script


@pytest.fixture(scope="module")
def conv():
    return experiment_script("convergence_in_k")


K3 = ROOT / "experiments" / "results" / "power_k3_homotopy.json"  # the README's certified K = 3 power record


def _study(tmp_path, cells=("Jellyfish/power",)) -> Path:
    """A copy of the committed study, cut to its K = 1 and 2 rows."""
    rec = json.loads((ROOT / "experiments" / "results" / "convergence_in_k.json").read_text())
    rec["cells"] = {c: {**rec["cells"][c], "rows": [r for r in rec["cells"][c]["rows"] if r["K"] <= 2]} for c in cells}
    path = tmp_path / "conv.json"
    path.write_text(json.dumps(rec))
    return path


def test_import_adds_the_certified_k3_record_checked_on_twice_the_points(conv, tmp_path, monkeypatch):
    path = _study(tmp_path)
    monkeypatch.setattr(conv, "OUT_JSON", str(path))
    conv.import_record("Jellyfish/power", str(K3))
    rows = json.loads(path.read_text())["cells"]["Jellyfish/power"]["rows"]
    assert [r["K"] for r in rows] == [1, 2, 3]
    r, rec = rows[2], json.loads(K3.read_text())
    assert r["cost"] == rec["mean_cost"] and r["kkt_residual"] <= 1e-6 and r["admissible_2048"]
    # the collocation is converged: the cost on 99 points agrees with the solver's 49 to 1e-6
    assert r["imported"]["check_points"] >= 98
    assert r["imported"]["check_cost"] == pytest.approx(rec["mean_cost"], rel=1e-6)
    assert r["imported"]["check_v_x"] == pytest.approx(-0.1, rel=1e-6)
    assert 2.9806e-3 <= r["min_clearance"] < 2.99e-3  # on the clearance rule
    assert conv.best_row(rows)["K"] == 3


@pytest.mark.parametrize("change, says", [
    ({"mean_cost": 0.99 * 0.0004554945729338083}, "collocation points"),  # a cost the gait does not have
    ({"kkt_residual": 2e-6}, "not certified"),
    ({"admissible_400": False}, "not certified"),
    ({"cost": "bending_rate"}, "not the Jellyfish/power problem"),
    ({"speed": -0.09}, "not the Jellyfish/power problem"),
    ({"contact_clearance": 0.0}, "not the Jellyfish/power problem"),
])
def test_import_refuses_a_record_that_is_not_the_cells_certified_optimum(conv, tmp_path, monkeypatch, change, says):
    path = _study(tmp_path)
    before = path.read_text()
    monkeypatch.setattr(conv, "OUT_JSON", str(path))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**json.loads(K3.read_text()), **change}))
    with pytest.raises(ValueError, match=says):
        conv.import_record("Jellyfish/power", str(bad))
    assert path.read_text() == before  # nothing written


def test_import_needs_the_row_below(conv, tmp_path, monkeypatch):
    path = _study(tmp_path)
    rec = json.loads(path.read_text())
    rec["cells"]["Jellyfish/power"]["rows"] = rec["cells"]["Jellyfish/power"]["rows"][:1]
    path.write_text(json.dumps(rec))
    monkeypatch.setattr(conv, "OUT_JSON", str(path))
    with pytest.raises(ValueError, match="no K = 2 row"):
        conv.import_record("Jellyfish/power", str(K3))


@pytest.mark.parametrize("argv, says", [
    (["--import", "nowhere.json", "--cells", "Jellyfish/power"], "cannot read"),
    (["--import", str(K3)], "exactly one cell"),
    (["--import", str(K3), "--cells", "Leech/power"], "not the Leech/power problem"),
])
def test_import_command_line_errors(conv, argv, says, capsys, monkeypatch, tmp_path):
    path = _study(tmp_path, cells=("Jellyfish/power", "Leech/power"))
    before = path.read_text()
    monkeypatch.setattr(conv, "OUT_JSON", str(path))
    monkeypatch.setattr(sys, "argv", ["convergence_in_k.py", *argv])
    with pytest.raises(SystemExit) as e:
        conv.main()
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1] and err[-1].startswith("convergence_in_k.py: error:")
    assert sum("error:" in line for line in err) == 1  # argparse's usage, then one error line
    assert path.read_text() == before
