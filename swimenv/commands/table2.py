"""``swimenv table2``: reproduce the paper's Table II (U posture, v_x = -0.1 m/s, ||theta_hat||^2 <= 10)."""

from __future__ import annotations

import argparse
import json

NAME = "table2"
HELP = ("Reproduce Table II of the paper: optimal frequencies and enforced-gait velocities (nonlinear and "
        "bilinear velocity equations) of the power, bending-rate and torque-rate optimal gaits at the U "
        "posture, v_x = -0.1 m/s, ||theta_hat||^2 <= 10, beside the paper's values.")

# Paper, Table II: (omega rad/s, nonlinear v_x m/s, bilinear v_x m/s)
PAPER = {
    "power": (39.7, -69.8e-3, -100.7e-3),
    "bending_rate": (30.5, -82.8e-3, -107.9e-3),
    "torque_rate": (83.9, -67.4e-3, -100.3e-3),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list of rows (SI units)")
    p.add_argument("--symmetric", action="store_true", help="impose the symmetric reduction on every gait")


def table2_rows(symmetric: bool = False) -> list[dict]:
    """The three rows of Table II with ours and the paper's values (SI units)."""
    from swimenv.commands.solve import solve_record
    from swimenv.model import BodyParams, u_posture

    posture = u_posture(BodyParams(), -0.1)
    rows = []
    for cost, (w, vn, vb) in PAPER.items():
        rec = solve_record(posture, cost, 10.0, symmetric)
        rec.update(paper_omega=w, paper_v_nonlinear=vn, paper_v_bilinear=vb)
        rows.append(rec)
    return rows


def _rel(a: float, b: float) -> str:
    return f"{100 * (a - b) / abs(b):+.2f}%"


def run(args: argparse.Namespace) -> int:
    from swimenv.costs import get_cost

    rows = table2_rows(args.symmetric)
    if args.json:
        print(json.dumps(rows))
        return 0
    print("Table II: optimal frequencies [rad/s] and simulated velocities [mm/s], U posture, v_x = -0.1 m/s, "
          "||theta_hat||^2 <= 10")
    print(f"{'cost':<13} {'omega ours':>10} {'paper':>6} {'diff':>7} | {'nonlin v_x':>10} {'paper':>6} {'diff':>7} | "
          f"{'bilin v_x':>9} {'paper':>7} {'diff':>7}")
    for r in rows:
        print(f"{r['cost']:<13} {r['omega']:>10.2f} {r['paper_omega']:>6.1f} {_rel(r['omega'], r['paper_omega']):>7} | "
              f"{1e3 * r['v_nonlinear']:>10.1f} {1e3 * r['paper_v_nonlinear']:>6.1f} "
              f"{_rel(r['v_nonlinear'], r['paper_v_nonlinear']):>7} | {1e3 * r['v_bilinear']:>9.1f} "
              f"{1e3 * r['paper_v_bilinear']:>7.1f} {_rel(r['v_bilinear'], r['paper_v_bilinear']):>7}")
    print()
    print(f"{'cost':<13} {'mean cost':>24} {'1 - beta':>10} {'|theta|^2':>9} {'mirror sym':>10} {'solve ms':>8}")
    for r in rows:
        unit = get_cost(r["cost"]).unit
        print(f"{r['cost']:<13} {r['mean_cost']:>11.5g} {unit:<12} {r['one_minus_beta']:>10.3e} {r['amplitude_sq']:>9.4f} "
              f"{r['mirror_symmetric']!s:>10} {1e3 * r['solve_seconds']:>8.1f}")
    return 0
