"""``swimenv simulate``: run the nonlinear body under a prescribed torque or shape."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from swimenv.commands._checks import float_in, int_in
from swimenv.model import BodyParams, Chain, enforced_gait, make_posture, pack_state, simulate, state_derivative
from swimenv.model.integrate import DEFAULT_DT

NAME = "simulate"
HELP = ("Simulate the nonlinear chain (eq. 1) for a number of gait periods under a prescribed torque "
        "phasor u(t) = Re[q e^{jwt}] or a prescribed shape theta(t) = eta + Re[theta_hat e^{jwt}] "
        "(the paper's enforced gait: only the velocity equation is integrated), and print the "
        "steady-state mean velocity. Gaits outside the model's range (a joint bent past pi, a link "
        "turning faster than 500 rad/s, a mean speed above 1 m/s: the env's divergence limits) are refused.")

MAX_LINKS = 100
MAX_OMEGA = 1e4  # rad/s, the env's gait_omega bound
MAX_PERIODS = {"enforced": 1000, "torque": 1e4}  # enforced: ~0.1 s per period at n = 18..100
MAX_RK4_STEPS = 200_000  # --mode torque: ~2 min at n = 18, ~6 min at n = 100 on one core
MAX_TORQUE = 1.0  # N m per joint, the env's torque_limit bound
MAX_SPEED = 1.0  # m/s, the env's max_speed (ten times the paper's 0.1 m/s)
MAX_RATE = 500.0  # rad/s, the env's max_rate (the optimal gaits stay below ~130)
STEPS_PER_PERIOD_MIN = 20  # --mode torque: RK4 steps per gait period at least


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=["enforced", "torque"], default="enforced",
                   help="prescribe the shape (enforced gait) or the joint torques")
    p.add_argument("--posture", choices=["u", "straight"], default="u", help="nominal posture eta")
    p.add_argument("--links", type=int, default=18, help=f"number of links n, 2..{MAX_LINKS}")
    p.add_argument("--speed", type=float, default=-0.1,
                   help="nominal signed speed v_x in m/s, 1e-3 <= |v_x| <= 1 (sets the springs of the U posture "
                        "and the initial velocity)")
    p.add_argument("--gait", metavar="FILE.json", default=None,
                   help="take omega and the phasor from a `swimenv solve --json` output "
                   "(theta_phasor for --mode enforced, torque_phasor for --mode torque); excludes --omega, "
                   "--amplitude and --wavenumber")
    p.add_argument("--omega", type=float, default=None,
                   help=f"gait frequency of the synthetic wave in rad/s, in (0, {MAX_OMEGA:g}] (default 40)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="synthetic travelling wave: amplitude per link in rad (--mode enforced, default 0.3) "
                   f"or per joint in N m, at most {MAX_TORQUE:g} (--mode torque, default 2e-5, the scale of the "
                   "optimal gait's torques)")
    p.add_argument("--wavenumber", type=float, default=None,
                   help="synthetic wave: waves along the body, |k| <= n (default 1)")
    p.add_argument("--periods", type=float, default=20.0,
                   help=f"simulated gait periods, 1..{MAX_PERIODS['enforced']} for --mode enforced; for --mode "
                        f"torque at most {MAX_RK4_STEPS:g} RK4 steps in all")
    p.add_argument("--dt", type=float, default=None,
                   help=f"RK4 step for --mode torque in s (default {DEFAULT_DT:g}); at most a twentieth of the "
                        "gait period and 1/|lambda_max| of the body linearised at its posture (RK4's stable, "
                        "accurate range)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def _synthetic(n: int, amplitude: float, k: float) -> np.ndarray:
    return amplitude * np.exp(-2j * np.pi * k * np.arange(n) / max(n - 1, 1))


def _read_gait(path: str, key: str) -> tuple[float, np.ndarray]:
    """omega and the ``key`` phasor of a ``swimenv solve --json`` record, each checked (messages name the file)."""
    try:
        with open(path) as fh:
            g = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--gait {path}: not valid JSON ({exc})") from None
    except UnicodeDecodeError:
        raise ValueError(f"--gait {path}: not a text (JSON) file") from None
    missing = [k for k in ("omega", key) if not isinstance(g, dict) or k not in g]
    if missing:
        raise ValueError(f"--gait {path}: missing {', '.join(missing)} (expected the output of "
                         "`swimenv solve --json`)")
    w = g["omega"]
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not (np.isfinite(w) and 0 < w <= MAX_OMEGA):
        raise ValueError(f"--gait {path}: omega must be a finite number in (0, {MAX_OMEGA:g}] rad/s, got {w!r}")
    try:
        phasor = np.array([complex(float(re), float(im)) for re, im in g[key]])
    except (TypeError, ValueError):
        raise ValueError(f"--gait {path}: {key} must be a list of [re, im] pairs") from None
    if not np.all(np.isfinite(phasor)):
        raise ValueError(f"--gait {path}: {key} has non-finite entries")
    return float(w), phasor


def check_enforced_gait(eta: np.ndarray, theta_hat: np.ndarray, omega: float, source: str) -> None:
    """Refuse a prescribed shape outside the model's range (the env's divergence limits).

    The peak of |eta_i - eta_{i+1} + Re[(theta_hat_i - theta_hat_{i+1}) e^{jwt}]| over t is
    |eta_i - eta_{i+1}| + |theta_hat_i - theta_hat_{i+1}|: past pi the body folds through itself.
    The peak link rate is omega max_i |theta_hat_i|: past ``MAX_RATE`` the env counts the body as diverged.
    """
    peak_joint = float(np.max(np.abs(np.diff(eta)) + np.abs(np.diff(theta_hat)))) if eta.size > 1 else 0.0
    if peak_joint > np.pi * (1 + 1e-12):
        raise ValueError(f"{source}: the gait bends a joint to {peak_joint:.3g} rad, past pi (the body would fold "
                         "through itself); lower the amplitude")
    peak_rate = float(omega * np.max(np.abs(theta_hat)))
    if peak_rate > MAX_RATE * (1 + 1e-12):
        raise ValueError(f"{source}: the gait turns a link at {peak_rate:.3g} rad/s (omega x amplitude), above the "
                         f"model's {MAX_RATE:g} rad/s (the env's divergence limit); lower --omega or the amplitude")


def max_rk4_step(chain: Chain, y0: np.ndarray) -> tuple[float, float]:
    """1/|lambda_max| of the unforced body linearised about ``y0`` (finite differences of eq. 1), and |lambda_max|.

    RK4 is stable for |lambda h| below about 2.8; at 1 the step error stays small.
    """
    y0 = np.asarray(y0, dtype=float).reshape(-1)
    m = y0.size
    f0 = state_derivative(chain, y0[None], None)[0]
    eps = 1e-7
    Y = np.repeat(y0[None], m, axis=0) + eps * np.eye(m)
    J = ((state_derivative(chain, Y, None) - f0) / eps).T
    lam = float(np.max(np.abs(np.linalg.eigvals(J))))
    return 1.0 / lam, lam


def run(args: argparse.Namespace) -> int:
    int_in("--links", args.links, 2, MAX_LINKS)
    sp = args.speed
    if not (np.isfinite(sp) and 1e-3 <= abs(sp) <= MAX_SPEED):
        raise ValueError(f"--speed must be a finite number with 1e-3 <= |v_x| <= {MAX_SPEED:g} m/s, got {sp}")
    if args.gait is not None:
        given = [f"--{k}" for k in ("omega", "amplitude", "wavenumber") if getattr(args, k) is not None]
        if given:
            raise ValueError(f"--gait {args.gait} sets the frequency and the phasor; {', '.join(given)} would be "
                             "ignored: drop them or drop --gait")
    if args.mode == "enforced" and args.dt is not None:
        raise ValueError("--dt applies to --mode torque (the enforced gait integrates the velocity equation with "
                         "its own step, 2000 per period)")
    if args.omega is not None:
        float_in("--omega", args.omega, 0.0, MAX_OMEGA, lo_open=True, unit="rad/s")
    if args.wavenumber is not None:
        float_in("--wavenumber", args.wavenumber, -args.links, args.links)
    if args.amplitude is not None:
        hi = MAX_TORQUE if args.mode == "torque" else 1e3
        float_in("--amplitude", args.amplitude, 0.0, hi, unit="N m" if args.mode == "torque" else "rad")
    if not (np.isfinite(args.periods) and 1 <= args.periods <= MAX_PERIODS[args.mode]):
        raise ValueError(f"--periods must be in [1, {MAX_PERIODS[args.mode]:g}] for --mode {args.mode}, "
                         f"got {args.periods}")
    dt = DEFAULT_DT if args.dt is None else float_in("--dt", args.dt, 0.0, 1.0, lo_open=True, unit="s")
    body = BodyParams(n_links=args.links)
    posture = make_posture(args.posture, body, args.speed)
    chain = Chain(posture.body)
    n = chain.n
    n_in = n if args.mode == "enforced" else chain.B_act.shape[1]
    if args.gait:
        key = "theta_phasor" if args.mode == "enforced" else "torque_phasor"
        omega, phasor = _read_gait(args.gait, key)
        source = f"--gait {args.gait}"
        if phasor.shape != (n_in,):
            raise ValueError(f"--gait {args.gait}: {key} has {phasor.shape[0]} entries, --links {n} "
                             f"{args.posture} needs {n_in} (solve it with the same --links and --actuated)")
    else:
        omega = 40.0 if args.omega is None else float(args.omega)
        amp = args.amplitude if args.amplitude is not None else (0.3 if args.mode == "enforced" else 2e-5)
        k = 1.0 if args.wavenumber is None else args.wavenumber
        phasor = _synthetic(n_in, amp, k)
        source = "--omega/--amplitude"
    period = 2 * np.pi / omega
    t0 = time.perf_counter()
    out: dict = {"mode": args.mode, "posture": args.posture, "links": n, "omega": omega, "period": period,
                 "periods": args.periods}
    if args.mode == "enforced":
        check_enforced_gait(posture.eta, phasor, omega, source)
        res = enforced_gait(chain, posture.eta, phasor, omega, periods=args.periods, v0=posture.velocity)
        mv, pv = res.mean_velocity, res.periodic_mean_velocity
        top = max(float(np.max(np.abs(mv))), float(np.max(np.abs(pv))))
        if not np.isfinite(top) or top > MAX_SPEED:
            raise ValueError(f"{source}: the enforced gait reaches a mean speed of {top:.3g} m/s, above the model's "
                             f"{MAX_SPEED:g} m/s (the env's divergence limit): no steady state to report")
        out.update(mean_velocity=mv.tolist(), periodic_mean_velocity=pv.tolist(), diverged=False)
    else:
        y0 = pack_state(posture.eta, np.zeros(n), posture.velocity)
        h_max, lam = max_rk4_step(chain, y0)
        if dt > period / STEPS_PER_PERIOD_MIN:
            raise ValueError(f"--dt {dt:g} s is more than a twentieth of the gait period {period:.3g} s: RK4 does "
                             f"not resolve the gait; use --dt <= {period / STEPS_PER_PERIOD_MIN:.3g} s")
        if dt > h_max:
            raise ValueError(f"--dt {dt:g} s is above 1/|lambda_max| = {h_max:.3g} s of this body (|lambda_max| = "
                             f"{lam:.3g} 1/s, linearised at its posture): RK4 would diverge or be inaccurate; use "
                             f"--dt <= {h_max:.3g} s")
        steps = args.periods * period / dt
        if steps > MAX_RK4_STEPS:
            raise ValueError(f"{args.periods:g} periods of {period:.3g} s at --dt {dt:g} s are {steps:.3g} RK4 steps "
                             f"(at most {MAX_RK4_STEPS:g}): use fewer --periods or a larger --dt")

        def torque(t, y):
            return np.broadcast_to(np.real(phasor * np.exp(1j * omega * t)), (y.shape[0], phasor.shape[0]))

        tr = simulate(chain, y0, args.periods * period, dt, torque, save_every=4)
        div = bool(tr.diverged[0])
        out["dt"] = dt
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
            print(f"diverged at t = {out['diverged_at']:.4g} s with --dt {dt:g} s inside RK4's range (the open-loop "
                  "torque does not hold the gait; see README)")
        else:
            print(f"mean velocity over the last period: v_x = {1e3 * mv[0]:.3f} mm/s, v_y = {1e3 * mv[1]:.3f} mm/s")
        if "periodic_mean_velocity" in out:
            pv = out["periodic_mean_velocity"]
            print(f"periodic steady state:              v_x = {1e3 * pv[0]:.3f} mm/s, v_y = {1e3 * pv[1]:.3f} mm/s")
    return 0
