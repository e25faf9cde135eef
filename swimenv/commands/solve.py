"""``swimenv solve``: the globally optimal harmonic gait (Theorem 1 with the Pareto amplitude bound)."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

NAME = "solve"
HELP = ("Solve the optimal harmonic gait of the bilinear model (eq. 3) for a Table I cost at a nominal "
        "posture and speed (Lemma 2 + Theorem 1, amplitude bound by the Pareto weight of Sec. III-C), and "
        "simulate its enforced-gait velocity on the bilinear and the nonlinear model.")

ENFORCED_STEPS = 500  # RK4 steps per period for the enforced-gait velocity (converged to ~1e-12 m/s)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--posture", choices=["u", "straight"], default="u", help="nominal posture eta")
    p.add_argument("--links", type=int, default=18, help="number of links n (>= 2)")
    p.add_argument("--speed", type=float, default=-0.1, help="nominal signed speed v_x in m/s")
    p.add_argument("--cost", default="power",
                   help="Table I cost: perturbation, joint_deflection, bending_rate, torque, torque_rate, power")
    p.add_argument("--amplitude-bound", default="10", metavar="A",
                   help="bound on ||theta_hat||^2 in rad^2 ('none' for no bound)")
    p.add_argument("--actuated", default="all", help="actuated joints: all, odd, even or 1-based i,j,k")
    p.add_argument("--symmetric", action="store_true", help="restrict to gaits mirror symmetric about the x axis")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def parse_bound(text: str) -> float | None:
    """'none' -> None, else a positive float."""
    if str(text).strip().lower() in ("none", "inf", "off"):
        return None
    try:
        val = float(text)
    except ValueError:
        raise ValueError(f"--amplitude-bound must be a number > 0 (rad^2) or 'none', got {text!r}") from None
    if not (np.isfinite(val) and val > 0):
        raise ValueError(f"--amplitude-bound must be a number > 0 (rad^2) or 'none', got {text!r}")
    return val


def _pairs(z: np.ndarray) -> list:
    return [[float(np.real(c)), float(np.imag(c))] for c in z]


def solve_record(posture, cost: str, bound: float | None, symmetric: bool, *, velocities: bool = True) -> dict:
    """Solve one gait and return the JSON record of ``swimenv solve`` (SI units).

    :param posture: a :class:`~swimenv.model.posture.NominalPosture`.
    :param cost: Table I cost name.
    :param bound: amplitude bound ||theta_hat||^2 (rad^2) or None.
    :param symmetric: impose the symmetric reduction.
    :param velocities: also simulate the enforced gait (bilinear and nonlinear velocity equations).
    """
    from swimenv.gait.solver import _as_bilinear, solve_gait
    from swimenv.model import enforced_gait

    bm = _as_bilinear(posture)  # bilinearisation (cached), not part of solve_seconds
    t0 = time.perf_counter()
    sol = solve_gait(bm, cost, amplitude_bound=bound, symmetric=symmetric, use_cache=False)
    solve_seconds = time.perf_counter() - t0
    rec = {
        "cost": sol.cost,
        "posture": posture.name,
        "links": int(bm.n),
        "speed": float(posture.speed),
        "actuated": [j + 1 for j in sol.actuated],
        "amplitude_bound": bound,
        "symmetric": bool(symmetric),
        "omega": sol.omega,
        "period": sol.period,
        "mean_cost": sol.mean_cost,
        "lam": sol.lam,
        "beta": sol.beta,
        "one_minus_beta": sol.one_minus_beta,
        "bound_active": bool(sol.bound_active),
        "amplitude_sq": sol.amplitude_sq,
        "mirror_symmetric": bool(sol.mirror_symmetric),
        "constraint_residual": sol.constraint_residual,
    }
    if velocities:
        kw = {"periods": 1, "steps_per_period": ENFORCED_STEPS, "v0": posture.velocity}
        vb = enforced_gait(bm.chain, bm.eta, sol.theta_phasor, sol.omega, terms=bm.velocity_terms, **kw)
        vn = enforced_gait(bm.chain, bm.eta, sol.theta_phasor, sol.omega, **kw)
        rec.update(v_bilinear=float(vb.periodic_mean_velocity[0]), v_nonlinear=float(vn.periodic_mean_velocity[0]),
                   vy_bilinear=float(vb.periodic_mean_velocity[1]), vy_nonlinear=float(vn.periodic_mean_velocity[1]))
    rec.update(torque_phasor=_pairs(sol.torque_phasor), theta_phasor=_pairs(sol.theta_phasor),
               solve_seconds=solve_seconds)
    return rec


def run(args: argparse.Namespace) -> int:
    from swimenv.costs import get_cost
    from swimenv.model import BodyParams, make_posture

    if args.links < 2:
        raise ValueError(f"--links must be >= 2, got {args.links}")
    cost = get_cost(args.cost).name  # unknown names list the valid ones
    bound = parse_bound(args.amplitude_bound)
    body = BodyParams(n_links=args.links, actuated=args.actuated)
    posture = make_posture(args.posture, body, args.speed)
    rec = solve_record(posture, cost, bound, args.symmetric)
    if args.json:
        print(json.dumps(rec))
        return 0
    unit = get_cost(cost).unit
    print(f"optimal {cost} gait, {args.posture} posture, n = {rec['links']}, v_x = {rec['speed']:g} m/s, "
          f"||theta_hat||^2 <= {bound if bound is not None else 'inf'}{' (symmetric)' if args.symmetric else ''}")
    print(f"  omega = {rec['omega']:.6g} rad/s (period {rec['period']:.6g} s), mean cost = {rec['mean_cost']:.6g} {unit}")
    print(f"  beta = 1 - {rec['one_minus_beta']:.6g}, ||theta_hat||^2 = {rec['amplitude_sq']:.6g} rad^2, "
          f"mirror symmetric: {rec['mirror_symmetric']}")
    print(f"  enforced-gait v_x: bilinear {1e3 * rec['v_bilinear']:.2f} mm/s, nonlinear {1e3 * rec['v_nonlinear']:.2f} mm/s")
    print(f"  solve time {1e3 * rec['solve_seconds']:.1f} ms")
    return 0
