"""The least-cost one-harmonic gait at a fixed frequency (issue 20's diagnosis of the RL agents' cost).

At a fixed speed, a gait's power grows with its frequency once the shape rules stop binding: a learner
that strokes fast pays for it even with the best shape. This script measures how much, so that an agent's
cost can be split into what its frequency forces (C*(omega) / C*) and what its shape adds (its cost /
C*(omega)).

Nonlinear Jellyfish, power, -100 mm/s, the env's rules; IPOPT (swimenv.gait.ipopt_solver) with the
frequency bounded to one value (``omega_bounds=(w, w)``), by continuation from the free K = 1 optimum
outward. Every point is a certified KKT point (the frequency bound an active row).

    python experiments/cost_at_frequency.py                    # writes experiments/results/cost_at_frequency.json
    python experiments/cost_at_frequency.py --omegas 95 100   # only these frequencies (the others are kept)

Resumable (points in the JSON are kept, and a new frequency continues from its stored neighbour). One core, ~30-70 s a point.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from swimenv.gait.ipopt_solver import solve_gait_ipopt  # noqa: E402
from swimenv.model import BodyParams, make_posture  # noqa: E402
from swimenv.model.contact import TaskRules  # noqa: E402


@dataclass(frozen=True)
class Config:
    """:param omegas: the fixed frequencies, rad/s. :param speed: target v_x, m/s. :param out: the JSON."""

    # the frequencies of the committed JSON (100 rad/s did not return within 500 s on a loaded machine)
    omegas: tuple[float, ...] = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 75.0, 80.0, 85.0, 90.0)
    speed: float = -0.1
    out: str = "experiments/results/cost_at_frequency.json"


def main(cfg: Config = Config()) -> None:
    posture = make_posture("u", BodyParams(), cfg.speed)
    res = json.load(open(cfg.out)) if os.path.exists(cfg.out) else {}
    free = solve_gait_ipopt(posture, "power", starts=("frequency-scaled",), rules=TaskRules())
    res["free"] = {"omega": free.omega, "cost": free.mean_cost, "kkt_residual": free.kkt_residual}
    pts = {round(p["omega"], 6): p for p in res.get("points", [])}
    # the continuation path runs through the stored points too, so that a new frequency starts from its neighbour's
    path = set(cfg.omegas) | {p["omega"] for p in pts.values()}
    for side in (sorted(w for w in path if w >= free.omega), sorted((w for w in path if w < free.omega),
                                                                    reverse=True)):
        ph, w_prev = free.gait.joint_phasors, free.omega
        for w in side:
            if round(w, 6) in pts:
                a = np.asarray(pts[round(w, 6)]["joint_phasors"], dtype=float)
                ph = a[..., 0] + 1j * a[..., 1]
                continue
            t0 = time.perf_counter()
            sol = solve_gait_ipopt(posture, "power", rules=TaskRules(), initial=[(f"{w_prev:.1f} rad/s", ph, w)],
                                   omega_bounds=(w, w), perturbed_starts=0)
            ph, w_prev = sol.gait.joint_phasors, w
            pts[round(w, 6)] = {"omega": w, "cost": sol.mean_cost, "ratio": sol.mean_cost / free.mean_cost,
                                "kkt_residual": sol.kkt_residual, "admissible_2048": sol.admissible_2048.admissible,
                                "peak_joint_angle": sol.gait.peak_joint_angle, "min_clearance": sol.gait.min_clearance,
                                "joint_phasors": np.stack([ph.real, ph.imag], axis=-1).tolist(),
                                "seconds": time.perf_counter() - t0}
            print(f"omega {w:5.1f} rad/s: {1e3 * sol.mean_cost:.4f} mW = {sol.mean_cost / free.mean_cost:.3f} x C*, "
                  f"KKT {sol.kkt_residual:.1e}, {time.perf_counter() - t0:.0f} s", flush=True)
            res["points"] = sorted(pts.values(), key=lambda p: p["omega"])
            with open(cfg.out + ".tmp", "w") as fh:
                json.dump(res, fh, indent=1)
            os.replace(cfg.out + ".tmp", cfg.out)
    res["points"] = sorted(pts.values(), key=lambda p: p["omega"])
    with open(cfg.out, "w") as fh:
        json.dump(res, fh, indent=1)


def parse_args(argv: list[str] | None = None) -> Config:
    """The Config of the command line (``--omegas``); a bad frequency is one line and exit 2."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--omegas", type=float, nargs="+", help="the fixed frequencies, rad/s (default: Config's)")
    args = ap.parse_args(argv)
    if args.omegas and not all(0 < w < float("inf") for w in args.omegas):
        ap.error(f"--omegas must be positive finite frequencies in rad/s, got {args.omegas}")
    return Config(omegas=tuple(args.omegas)) if args.omegas else Config()


if __name__ == "__main__":
    main(parse_args())
