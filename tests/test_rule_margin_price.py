"""``experiments/rule_margin_price.py``'s first measurement: how much closer the K = 1 optimum comes to itself
when its stroke grows (the margin an exploring policy needs; issue 20). Its IPOPT part (the price of a
margin) is not run here (~3 min); its record is checked instead."""

import json

import pytest

from conftest import REPO, experiment_script


@pytest.fixture(scope="module")
def script():
    return experiment_script("rule_margin_price")


def test_a_larger_stroke_comes_closer_to_itself(script, tmp_path):
    res = script.main(script.Config(margins=(), out=tmp_path / "m"))
    opt = res["optimum"]
    # the optimum sits on the rule: its closest links within 1 um of the clearance (IPOPT's dense-instant rows)
    assert opt["min_clearance_mm"] == pytest.approx(res["clearance_mm"], abs=1e-3)
    below = [r["below_rule_mm"] for r in res["scaled"]]
    assert all(b > 0 for b in below) and below == sorted(below)  # every larger stroke breaks the rule
    s = {r["scale"]: r["below_rule_mm"] for r in res["scaled"]}
    # measured: 0.385 mm at s = 0.03 and 1.336 mm at s = 0.1; the shortfall is close to linear in s at first
    # (the closest pair's distance is smooth in the stroke), so s = 0.03 gives 3.05x s = 0.01's (0.126 mm)
    assert s[0.03] == pytest.approx(0.385, rel=0.02) and s[0.1] == pytest.approx(1.336, rel=0.02)
    assert s[0.03] / s[0.01] == pytest.approx(3.0, rel=0.1)
    assert (tmp_path / "m.md").read_text().count("\n|") >= 5


def test_the_recorded_price_grows_with_the_margin():
    """The committed record: every point certified, the cost rising with the margin and convex in it (a
    constraint's price grows as the multiplier of a tighter rule grows), 2 mm under the issue's 10 %."""
    rec = json.loads((REPO / "experiments" / "results" / "rule_margin_price.json").read_text())
    pts = rec["priced"]
    assert all(p["certified"] and p["kkt"] <= 1e-6 for p in pts)
    m = [p["margin_mm"] for p in pts]
    r = [p["ratio"] for p in pts]
    assert m == sorted(m) and r == sorted(r) and r[0] > 1.0
    slopes = [(r[i + 1] - r[i]) / (m[i + 1] - m[i]) for i in range(len(m) - 1)]
    assert slopes == sorted(slopes)
    assert r[m.index(2.0)] < 1.10
