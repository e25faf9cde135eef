"""The price of a margin from the self-contact rule (issue 20): how much the least-cost gait costs when it
must keep a distance delta above the rule's clearance, and how much margin an exploring policy needs.

The K = 1 optimum on nonlinear Jellyfish power (0.6513 mW at -100 mm/s) touches the self-contact rule (its
closest non-adjacent links 2.981 mm apart, the clearance half a link length) and keeps 0.21 rad from the
joint limit. ``experiments/saddle_probe.py`` found that an action noise of 0.01 (x1.03 in amplitude) ends
half of its episodes by self-contact, so a stochastic policy (PPO's objective) cannot sit on the optimum:
its best mean keeps a margin. This script measures

* **the margin a perturbation needs**: the smallest link distance of the optimum with its phasors scaled by
  1 + s (the same shape, a larger stroke), against the clearance;
* **the price of a margin**: the K = 1 optimum under the rule raised by delta (IPOPT, continuation in delta
  from the optimum, each point certified: KKT <= 1e-6 and admissible on 2048 instants), as cost / C*.

So an agent whose policy mean keeps the margin its noise needs can be within the issue's 10 % only if the
price of that margin is below 10 %.

    python experiments/rule_margin_price.py     # ~5 min on one core; experiments/results/rule_margin_price.{json,md}
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from swimenv.gait.ipopt_solver import KKT_TARGET, admissibility, solve_gait_ipopt  # noqa: E402
from swimenv.model import BodyParams, make_posture  # noqa: E402
from swimenv.model.contact import TaskRules  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _rel(p: Path) -> str:
    """``p`` relative to the repository when inside it (a committed record holds no absolute path)."""
    return str(p.relative_to(REPO)) if p.is_relative_to(REPO) else str(p)


@dataclass(frozen=True)
class Config:
    """The measurement.

    :param scales: stroke scalings s: the optimum's phasors times 1 + s.
    :param margins: clearance margins delta above the rule (m), in increasing order (continuation).
    :param check_points: instants a period of the admissibility checks.
    :param source: the certified K = 1 optimum (``experiments/convergence_in_k.py``'s record).
    :param out: results stem.
    """

    scales: tuple[float, ...] = (0.003, 0.01, 0.03, 0.1)
    margins: tuple[float, ...] = (1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3)
    check_points: int = 2048
    source: Path = REPO / "experiments" / "results" / "convergence_in_k.json"
    out: Path = REPO / "experiments" / "results" / "rule_margin_price"


def optimum(cfg: Config) -> tuple[np.ndarray, float, float]:
    """(joint phasors (1, l), omega, cost in W) of the certified K = 1 Jellyfish power optimum."""
    row = next(r for r in json.loads(cfg.source.read_text())["cells"]["Jellyfish/power"]["rows"] if r["K"] == 1)
    ph = np.array([[complex(a, b) for a, b in r] for r in row["joint_phasors"]])
    return ph, float(row["omega"]), float(row["cost"])


def main(cfg: Config = Config()) -> dict:
    posture = make_posture("u", BodyParams(), -0.1)
    rules = TaskRules()
    c0 = rules.clearance_for(posture.body)
    ph, w, cost = optimum(cfg)
    base = admissibility(posture, ph, rules, cfg.check_points)
    scaled = []
    for s in cfg.scales:
        a = admissibility(posture, (1 + s) * ph, rules, cfg.check_points)
        scaled.append({"scale": s, "min_clearance_mm": 1e3 * a.min_clearance,
                       "below_rule_mm": 1e3 * (c0 - a.min_clearance), "admissible": bool(a.admissible)})
    priced, start = [], [("K=1 optimum", ph, w)]
    for d in cfg.margins:
        t = time.perf_counter()
        sol = solve_gait_ipopt(posture, "power", harmonics=1, rules=TaskRules(contact_clearance=c0 + d),
                               initial=start)
        g = sol.gait
        priced.append({"margin_mm": 1e3 * d, "cost_mW": 1e3 * sol.mean_cost, "ratio": sol.mean_cost / cost,
                       "omega": sol.omega, "peak_joint": g.peak_joint_angle, "min_clearance_mm": 1e3 * g.min_clearance,
                       "kkt": sol.kkt_residual, "certified": bool(sol.kkt_residual <= KKT_TARGET
                                                                  and sol.admissible_2048.admissible),
                       "seconds": time.perf_counter() - t})
        start = [(f"margin {1e3 * d:g} mm optimum", g.joint_phasors, g.omega)]
        print(f"margin {1e3 * d:g} mm: {1e3 * sol.mean_cost:.5f} mW ({sol.mean_cost / cost:.4f} x), "
              f"omega {sol.omega:.3f}, KKT {sol.kkt_residual:.1e}", flush=True)
    res = {"config": {k: (_rel(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
           "clearance_mm": 1e3 * c0, "optimum": {"cost_mW": 1e3 * cost, "omega": w,
                                                 "min_clearance_mm": 1e3 * base.min_clearance},
           "scaled": scaled, "priced": priced}
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.with_suffix(".json").write_text(json.dumps(res, indent=1) + "\n")
    lines = ["# The price of a margin from the self-contact rule (nonlinear Jellyfish power, K = 1, -100 mm/s)", "",
             f"`python experiments/rule_margin_price.py`. Rule: clearance {1e3 * c0:.4f} mm; the optimum: "
             f"{1e3 * cost:.4f} mW at omega {w:.2f} rad/s, closest links {1e3 * base.min_clearance:.4f} mm.", "",
             "The optimum's stroke scaled by 1 + s:", "", "| s | closest links (mm) | below the rule (mm) |",
             "|---|---|---|"]
    lines += [f"| {r['scale']:g} | {r['min_clearance_mm']:.4f} | {r['below_rule_mm']:.4f} |" for r in scaled]
    lines += ["", "The least-cost K = 1 gait with the rule raised by a margin (IPOPT, each certified):", "",
              "| margin (mm) | cost (mW) | / C* | omega (rad/s) | peak joint (rad) | KKT |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['margin_mm']:g} | {r['cost_mW']:.5f} | {r['ratio']:.4f} | {r['omega']:.2f} | "
              f"{r['peak_joint']:.3f} | {r['kkt']:.1e}{'' if r['certified'] else ' (not certified)'} |" for r in priced]
    cfg.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return res


if __name__ == "__main__":
    main()
