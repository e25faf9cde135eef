"""``swimenv simulate``: run the nonlinear body under a prescribed torque or shape."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from swimenv.model import BodyParams, Chain, enforced_gait, make_posture, pack_state, simulate
from swimenv.model.integrate import DEFAULT_DT

NAME = "simulate"
HELP = ("Simulate the nonlinear chain (eq. 1) for a number of gait periods under a prescribed torque "
        "phasor u(t) = Re[q e^{jwt}] or a prescribed shape theta(t) = eta + Re[theta_hat e^{jwt}] "
        "(the paper's enforced gait: only the velocity equation is integrated), and print the "
        "steady-state mean velocity.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=["enforced", "torque"], default="enforced",
                   help="prescribe the shape (enforced gait) or the joint torques")
    p.add_argument("--posture", choices=["u", "straight"], default="u", help="nominal posture eta")
    p.add_argument("--links", type=int, default=18, help="number of links n (>= 2)")
    p.add_argument("--speed", type=float, default=-0.1, help="nominal signed speed v_x in m/s (sets the springs "
                   "of the U posture and the initial velocity)")
    p.add_argument("--gait", metavar="FILE.json", default=None,
                   help="take omega and the phasor from a `swimenv solve --json` output "
                   "(theta_phasor for --mode enforced, torque_phasor for --mode torque)")
    p.add_argument("--omega", type=float, default=40.0, help="gait frequency in rad/s (synthetic wave)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="synthetic travelling wave: amplitude per link in rad (--mode enforced, default 0.3) "
                   "or per joint in N m (--mode torque, default 2e-5, the scale of the optimal gait's torques)")
    p.add_argument("--wavenumber", type=float, default=1.0, help="synthetic wave: waves along the body")
    p.add_argument("--periods", type=float, default=20.0, help="simulated gait periods (>= 1)")
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help="RK4 step for --mode torque (s)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def _synthetic(n: int, amplitude: float, k: float) -> np.ndarray:
    return amplitude * np.exp(-2j * np.pi * k * np.arange(n) / max(n - 1, 1))


def run(args: argparse.Namespace) -> int:
    if args.links < 2:
        raise ValueError(f"--links must be >= 2, got {args.links}")
    for name in ("speed", "omega", "amplitude", "wavenumber", "periods", "dt"):
        v = getattr(args, name)
        if v is not None and not np.isfinite(v):
            raise ValueError(f"--{name} must be a finite number, got {v}")
    if not args.dt > 0:
        raise ValueError(f"--dt must be > 0 s, got {args.dt}")
    if args.links > 100:
        raise ValueError(f"--links must be <= 100, got {args.links}")
    if not 1 <= args.periods <= 1e4:
        raise ValueError(f"--periods must be in [1, 1e4], got {args.periods}")
    body = BodyParams(n_links=args.links)
    posture = make_posture(args.posture, body, args.speed)
    chain = Chain(posture.body)
    n = chain.n
    if args.gait:
        key = "theta_phasor" if args.mode == "enforced" else "torque_phasor"
        try:
            with open(args.gait) as fh:
                g = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--gait {args.gait}: not valid JSON ({exc})") from None
        missing = [k for k in ("omega", key) if not isinstance(g, dict) or k not in g]
        if missing:
            raise ValueError(f"--gait {args.gait}: missing {', '.join(missing)} (expected the output of "
                             "`swimenv solve --json`)")
        try:
            omega = float(g["omega"])
            phasor = np.array([complex(float(re), float(im)) for re, im in g[key]])
        except (TypeError, ValueError):
            raise ValueError(f"--gait {args.gait}: {key} must be a list of [re, im] pairs and omega a number") from None
        if not np.all(np.isfinite(phasor)):
            raise ValueError(f"--gait {args.gait}: {key} has non-finite entries")
    else:
        omega = float(args.omega)
        amp = args.amplitude if args.amplitude is not None else (0.3 if args.mode == "enforced" else 2e-5)
        phasor = _synthetic(n if args.mode == "enforced" else chain.B_act.shape[1], amp, args.wavenumber)
    if not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"--omega must be > 0 rad/s, got {omega}")
    period = 2 * np.pi / omega
    if args.mode == "torque" and args.periods * period / args.dt > 1e7:
        raise ValueError(f"{args.periods:g} periods of {period:.3g} s at --dt {args.dt:g} s are "
                         f"{args.periods * period / args.dt:.3g} RK4 steps (at most 1e7): use fewer periods or a larger --dt")
    t0 = time.perf_counter()
    out: dict = {"mode": args.mode, "posture": args.posture, "links": n, "omega": omega, "period": period,
                 "periods": args.periods}
    if args.mode == "enforced":
        if phasor.shape != (n,):
            raise ValueError(f"theta phasor must have {n} entries, got {phasor.shape[0]}")
        res = enforced_gait(chain, posture.eta, phasor, omega, periods=args.periods, v0=posture.velocity)
        out.update(mean_velocity=res.mean_velocity.tolist(), periodic_mean_velocity=res.periodic_mean_velocity.tolist(),
                   diverged=False)
    else:
        if phasor.shape != (chain.B_act.shape[1],):
            raise ValueError(f"torque phasor must have {chain.B_act.shape[1]} entries, got {phasor.shape[0]}")
        y0 = pack_state(posture.eta, np.zeros(n), posture.velocity)

        def torque(t, y):
            return np.broadcast_to(np.real(phasor * np.exp(1j * omega * t)), (y.shape[0], phasor.shape[0]))

        tr = simulate(chain, y0, args.periods * period, args.dt, torque, save_every=4)
        div = bool(tr.diverged[0])
        out["diverged"] = div
        out["diverged_at"] = None if not div else float(tr.diverged_at[0])
        if div:
            out["mean_velocity"] = None
        else:
            out["mean_velocity"] = tr.mean_velocity(n, tr.t[-1] - period)[0].tolist()
    out["seconds"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(out))
    else:
        mv = out["mean_velocity"]
        print(f"{args.mode} gait, {args.posture} posture, n = {n}, omega = {omega:.4g} rad/s, {args.periods:g} periods")
        if mv is None:
            print(f"diverged at t = {out['diverged_at']:.4g} s (open-loop torque does not hold the gait; see README)")
        else:
            print(f"mean velocity over the last period: v_x = {1e3 * mv[0]:.3f} mm/s, v_y = {1e3 * mv[1]:.3f} mm/s")
        if "periodic_mean_velocity" in out:
            pv = out["periodic_mean_velocity"]
            print(f"periodic steady state:              v_x = {1e3 * pv[0]:.3f} mm/s, v_y = {1e3 * pv[1]:.3f} mm/s")
    return 0
