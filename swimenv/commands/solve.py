"""``swimenv solve``: the globally optimal harmonic gait of the bilinear model (Theorem 1 with the Pareto
amplitude bound), or with ``--model nonlinear`` the least-cost K-harmonic periodic gait of the nonlinear
model (eq. 1) under the task's rules (:func:`swimenv.gait.ipopt_solver.solve_gait_ipopt`: IPOPT on the
collocation programme of :mod:`swimenv.gait.nonlinear`)."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

NAME = "solve"
HELP = ("Solve the optimal harmonic gait of the bilinear model (eq. 3) for a Table I cost at a nominal "
        "posture and speed (Lemma 2 + Theorem 1, amplitude bound by the Pareto weight of Sec. III-C), and "
        "simulate its enforced-gait velocity on the bilinear and the nonlinear model; with --model nonlinear, "
        "the least-cost K-harmonic periodic gait of the nonlinear model (eq. 1) at the target speed under the "
        "env's rules (joint limit, self-contact clearance).")

ENFORCED_STEPS = 500  # RK4 steps per period for the enforced-gait velocity (converged to ~1e-12 m/s)
# Size bounds (stated in --help): the bilinear solve at n = 100 takes ~8 s (n = 1000 did not end);
# K and the iterations bound the nonlinear programme's size and time.
MAX_LINKS = 100
MAX_HARMONICS = 8
MAX_ITER = 5000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--posture", choices=["u", "straight"], default="u", help="nominal posture eta")
    p.add_argument("--links", type=int, default=18, help=f"number of links n, 2..{MAX_LINKS}")
    p.add_argument("--speed", type=float, default=-0.1, help="nominal signed speed v_x in m/s, 1e-3 <= |v_x| <= 1")
    p.add_argument("--cost", default="power",
                   help="Table I cost: perturbation, joint_deflection, bending_rate, torque, torque_rate, power")
    p.add_argument("--amplitude-bound", default=None, metavar="A",
                   help="bound on ||theta_hat||^2 in rad^2 ('none' for no bound); default 10 for --model bilinear, "
                        "none for --model nonlinear")
    p.add_argument("--model", choices=["bilinear", "nonlinear"], default="bilinear",
                   help="bilinear: Theorem 1 on eq. (3) (default); nonlinear: the periodic-gait optimiser on eq. (1)")
    p.add_argument("--dynamics", choices=["nonlinear", "bilinear"], default="nonlinear",
                   help="with --model nonlinear: the dynamics the optimiser uses (eq. 1, or eq. 3 for the bilinear "
                        "env's yardstick)")
    p.add_argument("--harmonics", type=int, default=1, metavar="K",
                   help=f"with --model nonlinear: harmonics K, 1..{MAX_HARMONICS}")
    p.add_argument("--starts", default=None,
                   help="with --model nonlinear: comma-separated starts (frequency-scaled, large-slow, asymmetric, "
                        "amplitude; default: the solver's)")
    p.add_argument("--start-from", default=None, metavar="JSON",
                   help="with --model nonlinear: start from the gait of this file (a `swimenv solve --json` record, "
                        "or any JSON object with joint_phasors [[[re, im] per joint] per harmonic] and omega) instead "
                        "of the one-harmonic starts; fewer harmonics than K are padded with zeros (continuation in "
                        "K: solve K = 2 from K = 1's record, then K = 3 from K = 2's, ...)")
    p.add_argument("--max-iter", type=int, default=None,
                   help=f"with --model nonlinear: IPOPT iterations per start and exchange round, 1..{MAX_ITER} "
                        "(default 1500, the convergence study's); an end stopped by this limit is solved again "
                        "from itself, up to twice")
    p.add_argument("--mu-strategy", choices=["adaptive", "monotone"], default=None,
                   help="with --model nonlinear: IPOPT's barrier update (default adaptive); monotone, with a first "
                        "barrier of 1e-6, for a --start-from gait that is a KKT point of a nearby problem")
    p.add_argument("--aggregate-rho", default=None, metavar="RHO[,RHO...]",
                   help="with --model nonlinear: first rounds with every pair's clearance and every joint's limit "
                        "imposed at all instants as one smooth soft-minimum row each, one round per sharpness RHO "
                        "(e.g. 200,2000; conservative by at most log(256)/RHO), for a --start-from gait far from "
                        "the optimum, e.g. another cost's optimum")
    p.add_argument("--lean-rows", type=int, default=None, metavar="W",
                   help="with --model nonlinear: a pair near contact constrained at its deepest instants only, W grid "
                        "instants either side (e.g. 3; default: every instant near contact), 0..64")
    p.add_argument("--joint-limit", type=float, default=None, metavar="RAD",
                   help="with --model nonlinear: max |phi_j| in rad, in (0, pi] (default 0.9 pi, the env's)")
    p.add_argument("--contact-clearance", type=float, default=None, metavar="M",
                   help="with --model nonlinear: min distance of non-adjacent links in m, 0 disables (default "
                        "half a link length)")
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


def nonlinear_record(posture, cost: str, bound: float | None, symmetric: bool, *, harmonics: int = 1,
                     dynamics: str = "nonlinear", rules=None, starts=None, max_iter: int = 1500,
                     initial=None, mu_strategy: str | None = None,
                     aggregate_rho: tuple[float, ...] | None = None, lean_rows: int | None = None) -> dict:
    """Solve the nonlinear-model gait and return the JSON record of ``swimenv solve --model nonlinear``.

    Keys of the bilinear record that have no meaning here (lam, beta, one_minus_beta) are None;
    ``amplitude_sq`` is the amplitude 2 mean |vartheta - mean vartheta|^2, ``constraint_residual`` the
    relative speed error, ``torque_phasor`` / ``theta_phasor`` the first harmonics of u(t) and theta(t),
    ``v_nonlinear`` the periodic-mean velocity of the optimised gait on eq. (1) and ``v_bilinear`` that of
    the same joint angles on eq. (3) (each swapped when ``dynamics="bilinear"``). ``initial``: one start
    (name, phasors (K', l), omega) with K' <= K, solved alone (no perturbed copies), instead of ``starts``.
    ``mu_strategy``: ``"monotone"`` solves from a first barrier of 1e-6; ``aggregate_rho``: the first round on
    aggregated rules (:func:`~swimenv.gait.ipopt_solver.solve_gait_ipopt`).
    """
    from swimenv.gait.ipopt_solver import ONE_HARMONIC_STARTS, solve_gait_ipopt
    from swimenv.gait.periodic import PeriodicProblem
    from swimenv.gait.solver import _as_bilinear
    from swimenv.model import Chain

    bm = _as_bilinear(posture)
    # IPOPT on the collocation programme; K > 1 by continuation in K from the K = 1 optimum
    extra = {} if initial is None else {"initial": [initial], "perturbed_starts": 0}
    if mu_strategy == "monotone":
        extra.update(mu_strategy="monotone", mu_init=1e-6)
    if aggregate_rho is not None:
        extra["aggregate_rho"] = tuple(aggregate_rho)
    if lean_rows is not None:
        extra["lean_rows"] = int(lean_rows)
    sol = solve_gait_ipopt(posture, cost, harmonics=harmonics, dynamics=dynamics, rules=rules,
                           amplitude_bound=bound, symmetric=symmetric,
                           starts=ONE_HARMONIC_STARTS if starts is None else tuple(starts), max_iter=max_iter,
                           **extra)
    g = sol.gait
    other = "bilinear" if dynamics == "nonlinear" else "nonlinear"
    prob = PeriodicProblem(Chain(posture.body), posture.eta, cost, harmonics=g.harmonics, dynamics=other, bilinear=bm)
    pp = prob.join(g.joint_phasors, g.omega)
    x, _ = prob.solve(pp)
    v_other = prob.state(pp, x).v_mean
    M = g.tau.size
    u1 = 2.0 * np.fft.fft(g.u, axis=0)[1] / M
    t = g.tau / g.omega
    th1 = 2.0 * np.fft.fft(g.theta(t) - posture.eta, axis=0)[1] / M
    vs = {dynamics: g.v_mean, other: v_other}
    bound_active = bound is not None and g.amplitude >= bound * (1 - 1e-6)
    rec = {
        "model": "nonlinear",
        "dynamics": dynamics,
        "harmonics": int(g.harmonics),
        "cost": g.cost,
        "posture": posture.name,
        "links": int(posture.body.n_links),
        "speed": float(posture.speed),
        "actuated": [j + 1 for j in posture.body.actuated],
        "amplitude_bound": bound,
        "symmetric": bool(symmetric),
        "omega": g.omega,
        "period": g.period,
        "mean_cost": g.mean_cost,
        "lam": None,
        "beta": None,
        "one_minus_beta": None,
        "bound_active": bool(bound_active),
        "amplitude_sq": g.amplitude,
        "mirror_symmetric": bool(g.mirror_symmetric),
        "constraint_residual": float(abs(g.v_mean[0] - g.target_speed) / abs(g.target_speed)),
        "v_bilinear": float(vs["bilinear"][0]), "v_nonlinear": float(vs["nonlinear"][0]),
        "vy_bilinear": float(vs["bilinear"][1]), "vy_nonlinear": float(vs["nonlinear"][1]),
        "peak_joint_angle": g.peak_joint_angle,
        "min_clearance": g.min_clearance,
        "joint_limit": g.joint_limit,
        "contact_clearance": g.contact_clearance,
        "rho": g.rho,
        "kkt_residual": g.kkt_residual,
        "kkt_programme": sol.kkt_programme,
        "ipopt_status": sol.status,
        "ipopt_iterations": sol.iterations,
        "dual_infeasibility": sol.dual_infeasibility,
        "complementarity": sol.complementarity,
        "speed_multiplier": sol.speed_multiplier,
        "admissible_400": sol.admissible_400.admissible,
        "rule_margin": sol.rule_margin,
        "start": g.start,
        "torque_phasor": _pairs(u1),
        "theta_phasor": _pairs(th1),
        "joint_phasors": [_pairs(row) for row in g.joint_phasors],
        "solve_seconds": g.solve_seconds,
    }
    return rec


def run(args: argparse.Namespace) -> int:
    from swimenv.commands._checks import float_in, int_in
    from swimenv.costs import get_cost
    from swimenv.model import BodyParams, make_posture

    int_in("--links", args.links, 2, MAX_LINKS)
    if not (np.isfinite(args.speed) and 1e-3 <= abs(args.speed) <= 1.0):
        raise ValueError(f"--speed must be a finite number with 1e-3 <= |v_x| <= 1 m/s, got {args.speed}")
    cost = get_cost(args.cost).name  # unknown names list the valid ones
    nonlinear = args.model == "nonlinear"
    text = args.amplitude_bound if args.amplitude_bound is not None else ("none" if nonlinear else "10")
    bound = parse_bound(text)
    int_in("--harmonics", args.harmonics, 1, MAX_HARMONICS)
    if not nonlinear:
        given = [flag for flag, on in (("--harmonics", args.harmonics != 1), ("--dynamics", args.dynamics != "nonlinear"),
                                       ("--joint-limit", args.joint_limit is not None),
                                       ("--contact-clearance", args.contact_clearance is not None),
                                       ("--starts", args.starts is not None), ("--max-iter", args.max_iter is not None),
                                       ("--start-from", args.start_from is not None),
                                       ("--mu-strategy", args.mu_strategy is not None),
                                       ("--aggregate-rho", args.aggregate_rho is not None),
                                       ("--lean-rows", args.lean_rows is not None))
                 if on]
        if given:
            raise ValueError(f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} only with --model "
                             "nonlinear (Theorem 1's bilinear solve "
                             "has no starts, iterations, harmonics or rules)")
    max_iter = 1500 if args.max_iter is None else int_in("--max-iter", args.max_iter, 1, MAX_ITER)
    if args.lean_rows is not None:
        int_in("--lean-rows", args.lean_rows, 0, 64)
    rhos = None
    if args.aggregate_rho is not None:
        try:
            rhos = tuple(float(tok) for tok in str(args.aggregate_rho).split(","))
        except ValueError:
            raise ValueError(f"--aggregate-rho must be numbers > 0 separated by commas, got {args.aggregate_rho!r}") \
                from None
        for r in rhos:
            float_in("--aggregate-rho", r, 0.0, 1e6, lo_open=True)
    if args.joint_limit is not None:
        float_in("--joint-limit", args.joint_limit, 0.0, float(np.pi), lo_open=True, unit="rad")
    if args.contact_clearance is not None:
        float_in("--contact-clearance", args.contact_clearance, 0.0, 1.0, unit="m")
    starts = None  # the solver's default starts
    if args.starts is not None:
        starts = tuple(tok.strip() for tok in str(args.starts).split(",") if tok.strip())
        if not starts:
            raise ValueError(f"--starts must name at least one start, got {args.starts!r}")
    if args.start_from is not None and args.starts is not None:
        raise ValueError("--start-from and --starts exclude each other: the file's gait replaces the one-harmonic starts")
    initial = None if args.start_from is None else read_start(args.start_from, args.harmonics, args.links - 1)
    body = BodyParams(n_links=args.links, actuated=args.actuated)
    posture = make_posture(args.posture, body, args.speed)
    if nonlinear:
        from swimenv.model.contact import DEFAULT_JOINT_LIMIT, TaskRules

        jl = DEFAULT_JOINT_LIMIT if args.joint_limit is None else args.joint_limit
        rules = TaskRules(joint_limit=jl, contact_clearance=args.contact_clearance)
        rec = nonlinear_record(posture, cost, bound, args.symmetric, harmonics=args.harmonics,
                               dynamics=args.dynamics, rules=rules, starts=starts, max_iter=max_iter,
                               initial=initial, mu_strategy=args.mu_strategy, aggregate_rho=rhos,
                               lean_rows=args.lean_rows)
    else:
        rec = solve_record(posture, cost, bound, args.symmetric)
        rec = {"model": "bilinear", "harmonics": 1, **rec,
               "joint_phasors": [_pairs(np.asarray(rec_theta(rec)))], "kkt_residual": None}
    if args.json:
        print(json.dumps(rec))
        return 0
    unit = get_cost(cost).unit
    if nonlinear:
        print(f"least-cost {cost} gait of the {args.dynamics} model, K = {rec['harmonics']}, {args.posture} posture, "
              f"n = {rec['links']}, target v_x = {rec['speed']:g} m/s, joint limit {rec['joint_limit']:.4g} rad, "
              f"clearance {1e3 * rec['contact_clearance']:.3g} mm"
              f"{'' if bound is None else f', ||theta_hat||^2 <= {bound:g}'}{' (symmetric)' if args.symmetric else ''}")
        print(f"  omega = {rec['omega']:.6g} rad/s (period {rec['period']:.6g} s), mean cost = {rec['mean_cost']:.6g} "
              f"{unit}")
        print(f"  amplitude = {rec['amplitude_sq']:.6g} rad^2, peak joint angle {rec['peak_joint_angle']:.4g} rad, "
              f"min clearance {1e3 * rec['min_clearance']:.4g} mm, mirror symmetric: {rec['mirror_symmetric']}")
        print(f"  periodic mean v_x: nonlinear {1e3 * rec['v_nonlinear']:.2f} mm/s, bilinear "
              f"{1e3 * rec['v_bilinear']:.2f} mm/s (same joint angles); KKT residual {rec['kkt_residual']:.2g}")
        print(f"  IPOPT: {rec['ipopt_status']}, {rec['ipopt_iterations']} iterations, scaled dual infeasibility "
              f"{rec['dual_infeasibility']:.2g}, complementarity {rec['complementarity']:.2g}; admissible on 400 "
              f"instants: {rec['admissible_400']}; dC*/dv_target {rec['speed_multiplier']:.4g} {unit} per m/s")
        print(f"  solve time {rec['solve_seconds']:.2f} s (best start: {rec['start']})")
        return 0
    print(f"optimal {cost} gait, {args.posture} posture, n = {rec['links']}, v_x = {rec['speed']:g} m/s, "
          f"||theta_hat||^2 <= {bound if bound is not None else 'inf'}{' (symmetric)' if args.symmetric else ''}")
    print(f"  omega = {rec['omega']:.6g} rad/s (period {rec['period']:.6g} s), mean cost = {rec['mean_cost']:.6g} {unit}")
    print(f"  beta = 1 - {rec['one_minus_beta']:.6g}, ||theta_hat||^2 = {rec['amplitude_sq']:.6g} rad^2, "
          f"mirror symmetric: {rec['mirror_symmetric']}")
    print(f"  enforced-gait v_x: bilinear {1e3 * rec['v_bilinear']:.2f} mm/s, nonlinear {1e3 * rec['v_nonlinear']:.2f} mm/s")
    print(f"  solve time {1e3 * rec['solve_seconds']:.1f} ms")
    return 0


def read_start(path: str, harmonics: int, n_joints: int) -> tuple[str, np.ndarray, float]:
    """The start (name, joint phasors (K', n_joints) complex, omega) of ``--start-from``: a JSON object with
    ``joint_phasors`` (K' rows of n_joints [re, im] pairs, K' <= ``harmonics``) and ``omega`` (rad/s, > 0).

    :raises ValueError: a file that cannot be read, or whose gait does not fit the problem (one line, naming
        the file and what to fix).
    """
    from pathlib import Path

    try:
        rec = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"--start-from: cannot read a JSON object from {path!r} ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})") from None
    if not isinstance(rec, dict) or "joint_phasors" not in rec or "omega" not in rec:
        raise ValueError(f"--start-from: {path!r} has no joint_phasors and omega (write it with swimenv solve "
                         "--model nonlinear --json)")
    try:
        ph = np.array([[complex(float(a), float(b)) for a, b in row] for row in rec["joint_phasors"]])
        omega = float(rec["omega"])
    except (TypeError, ValueError):
        raise ValueError(f"--start-from: {path!r}: joint_phasors must be rows of [re, im] pairs and omega a "
                         "number") from None
    if ph.ndim != 2 or ph.shape[0] < 1 or not np.all(np.isfinite(ph)):
        raise ValueError(f"--start-from: {path!r}: joint_phasors must be 1 or more rows of finite [re, im] pairs")
    if ph.shape[1] != n_joints:
        raise ValueError(f"--start-from: {path!r} has {ph.shape[1]} joint phasors a harmonic; this body has {n_joints} joints "
                         f"(--links {n_joints + 1})")
    if ph.shape[0] > harmonics:
        raise ValueError(f"--start-from: {path!r} has {ph.shape[0]} harmonics, more than --harmonics {harmonics}")
    if not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"--start-from: {path!r}: omega must be a finite frequency > 0 rad/s, got {rec['omega']!r}")
    return f"{Path(path).name} (K={ph.shape[0]}, omega {omega:.4g})", ph, omega


def rec_theta(rec: dict) -> np.ndarray:
    """Joint phasors phi_hat = B^T theta_hat of a bilinear record's theta_phasor."""
    th = np.array([complex(a, b) for a, b in rec["theta_phasor"]])
    return th[:-1] - th[1:]
