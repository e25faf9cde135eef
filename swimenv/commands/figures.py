"""``swimenv figures``: the paper's Figs. 3-5, the lambda(omega) curves and the Pareto curve as PNGs."""

from __future__ import annotations

import argparse
import os

import numpy as np

NAME = "figures"
HELP = ("Write PNG figures of the optimal gaits (U posture, v_x = -0.1 m/s, ||theta_hat||^2 <= 10): Fig. 3 "
        "(amplitude and phase of phi = B^T theta_hat), Fig. 4 (snapshots of the swimming body), Fig. 5 "
        "(centre-of-mass velocity), the lambda(omega) curves and the cost-versus-amplitude Pareto curves.")

COSTS = ("power", "bending_rate", "torque_rate")
COLORS = {"power": "tab:blue", "bending_rate": "tab:green", "torque_rate": "tab:red"}
LABELS = {"power": "power", "bending_rate": "bending rate", "torque_rate": "torque rate"}
FILES = ("fig3_gaits.png", "fig4_snapshots.png", "fig5_velocity.png", "lambda_omega.png", "pareto.png")
MAX_PARETO_POINTS = 100  # one Theorem 1 solve per point and cost (~0.2 s each)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=None,
                   help="output directory (default: a new folder ./figures, ./figures-2, ... that does not exist "
                        "yet); a folder that already holds these figures is refused unless --force")
    p.add_argument("--force", action="store_true",
                   help="overwrite the figures in --out (e.g. to regenerate docs/figures)")
    p.add_argument("--pareto-points", type=int, default=14,
                   help=f"amplitude bounds on each Pareto curve, 2..{MAX_PARETO_POINTS}")


def write_figures(out: str, pareto_points: int = 14) -> list[str]:
    """Solve the three Table II gaits and write the figures; returns the file paths.

    :param out: output directory (created if missing).
    :param pareto_points: number of amplitude bounds per Pareto curve.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swimenv.costs import get_cost
    from swimenv.gait import pareto_curve, solve_gait
    from swimenv.gait.solver import _as_bilinear
    from swimenv.model import BodyParams, enforced_gait, u_posture

    os.makedirs(out, exist_ok=True)
    posture = u_posture(BodyParams(), -0.1)
    bm = _as_bilinear(posture)
    chain = bm.chain
    sols = {c: solve_gait(bm, c) for c in COSTS}
    paths = []

    def save(fig, name):
        path = os.path.join(out, name)
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)

    # Fig. 3: amplitude and phase of phi = B^T theta_hat along the body
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    j = np.arange(1, chain.n)
    for c, s in sols.items():
        phi = s.joint_phasor
        ref = phi[np.argmax(np.abs(phi))]
        phase = np.unwrap(np.angle(phi * np.conj(ref) / abs(ref)))
        ax1.plot(j, np.abs(phi), "o-", color=COLORS[c], label=f"{LABELS[c]} (omega = {s.omega:.1f} rad/s)")
        ax2.plot(j, np.degrees(phase), "o-", color=COLORS[c])
    ax1.set_ylabel("|phi_j| [rad]")
    ax1.legend(fontsize=8)
    ax2.set_ylabel("phase of phi_j [deg]\n(rel. to largest joint)")
    ax2.set_xlabel("joint j")
    ax1.set_title("Fig. 3: optimal gaits, joint-angle phasors phi = B^T theta_hat")
    save(fig, "fig3_gaits.png")

    # Enforced-gait simulations (nonlinear and bilinear velocity equations)
    sims = {}
    for c, s in sols.items():
        kw = {"periods": 6, "steps_per_period": 400, "v0": posture.velocity}
        sims[c] = (enforced_gait(chain, bm.eta, s.theta_phasor, s.omega, **kw),
                   enforced_gait(chain, bm.eta, s.theta_phasor, s.omega, terms=bm.velocity_terms, **kw))

    # Fig. 4: five snapshots 1.2 periods apart, on the nonlinear centre-of-mass path
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5))
    for ax, (c, s) in zip(axes, sols.items()):
        nl = sims[c][0]
        com = np.concatenate([np.zeros((1, 2)),
                              np.cumsum(0.5 * (nl.v[1:] + nl.v[:-1]) * np.diff(nl.t)[:, None], axis=0)])
        for k in range(5):
            tk = 1.2 * k * s.period
            ck = np.array([np.interp(tk, nl.t, com[:, 0]), np.interp(tk, nl.t, com[:, 1])])
            xs, ys = chain.joint_positions(s.theta(tk), ck[None])
            ax.plot(1e3 * xs[0], 1e3 * ys[0], "-", color=COLORS[c], alpha=0.35 + 0.13 * k, lw=1.5)
            ax.plot(1e3 * ck[0], 1e3 * ck[1], "k.", ms=3)
        ax.set_aspect("equal")
        ax.set_ylabel("y [mm]")
        ax.set_title(f"{LABELS[c]}: snapshots every 1.2 periods (T = {1e3 * s.period:.0f} ms)", fontsize=9)
    axes[-1].set_xlabel("x [mm] (swimming to the left)")
    fig.suptitle("Fig. 4: optimal locomotion (enforced gait, nonlinear velocity equation)")
    fig.tight_layout()
    save(fig, "fig4_snapshots.png")

    # Fig. 5: centre-of-mass velocity over two periods of the periodic steady state
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    for c, s in sols.items():
        for res, style, tag in ((sims[c][1], "-", "bilinear"), (sims[c][0], "--", "nonlinear")):
            t = np.concatenate([res.periodic_t, res.periodic_t[1:] + s.period]) / s.period
            v = np.concatenate([res.periodic_v, res.periodic_v[1:]])
            ax1.plot(t, 1e3 * v[:, 0], style, color=COLORS[c], label=f"{LABELS[c]}, {tag}")
            ax2.plot(t, 1e3 * v[:, 1], style, color=COLORS[c])
    ax1.set_ylabel("v_x [mm/s]")
    ax2.set_ylabel("v_y [mm/s]")
    ax2.set_xlabel("t / T")
    ax1.legend(fontsize=7, ncol=2)
    ax1.set_title("Fig. 5: centre-of-mass velocity, periodic steady state of the enforced gait")
    save(fig, "fig5_velocity.png")

    # lambda(omega) of the final scalarised problems
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for c, s in sols.items():
        lam = s.lam_curve / s.lam  # normalised so that the optimum is 1
        ax.loglog(s.lam_curve_omega, lam, color=COLORS[c], label=f"{LABELS[c]} (1 - beta = {s.one_minus_beta:.2e})")
        ax.plot([s.omega], [1.0], "o", color=COLORS[c])
    ax.set_xlabel("omega [rad/s]")
    ax.set_ylabel("lambda(omega) / lambda_o")
    ax.set_title("Theorem 1: lambda(omega) of Pi = (1 - beta) Pi_amp + beta Pi_o at the Pareto beta", fontsize=9)
    ax.legend(fontsize=8)
    save(fig, "lambda_omega.png")

    # Pareto curves: mean cost versus the amplitude bound
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    bounds = np.geomspace(1.0, 20.0, int(pareto_points))  # beyond ~20 the optima jump to omega -> 0 branches
    for ax, c in zip(axes, COSTS):
        pc = pareto_curve(bm, c, bounds)
        ax.loglog(pc["amplitude_sq"], pc["mean_cost"], "o-", color=COLORS[c], ms=3)
        ax.plot([sols[c].amplitude_sq], [sols[c].mean_cost], "k*", ms=10, label="Table II gait")
        ax.set_xlabel("||theta_hat||^2 [rad^2]")
        ax.set_ylabel(f"mean {LABELS[c]} [{get_cost(c).unit}]")
        ax.set_title(LABELS[c])
        ax.legend(fontsize=8)
    fig.suptitle("Pareto curves (Sec. III-C): optimal mean cost versus amplitude, v_x = -0.1 m/s")
    fig.tight_layout()
    save(fig, "pareto.png")
    return paths


def fresh_folder(base: str = "figures") -> str:
    """``base``, or ``base-2``, ``base-3`` ... : the first that does not exist."""
    k, name = 1, base
    while os.path.exists(name):
        k += 1
        name = f"{base}-{k}"
    return name


def run(args: argparse.Namespace) -> int:
    from swimenv.commands._checks import int_in, writable_dir

    int_in("--pareto-points", args.pareto_points, 2, MAX_PARETO_POINTS)
    if args.out is None:
        if args.force:
            raise ValueError("--force needs --out (the default folder is always a new one)")
        out = fresh_folder()
    else:
        out = args.out
        there = [f for f in FILES if os.path.exists(os.path.join(out, f))]
        if there and not args.force:
            raise ValueError(f"--out {out} already holds {', '.join(there)}: pass --force to overwrite them, or "
                             "another --out")
    writable_dir(out, "--out")
    for path in write_figures(out, args.pareto_points):
        print(path)
    return 0
