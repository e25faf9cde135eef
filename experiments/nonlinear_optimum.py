"""The least-cost gait of the nonlinear body under the env's rules, against the paper's optimum.

For the three Table I costs on both bodies (Jellyfish: U posture; Leech: straight chain), 18 links,
target v_x = -0.1 m/s, every gait measured on the nonlinear model (eq. 1) with its rotation free
(the periodic solution of swimenv.gait.periodic):

* the paper's optimum (Theorem 1 on eq. 3, ||theta_hat||^2 <= 10), at the speed it swims on eq. (1);
* the paper's gait frequency-scaled to the target speed;
* the nonlinear optimum under the env's rules (joint limit 0.9 pi, non-adjacent links >= half a link
  length apart), K = 1 and K = 5 (the K = 5 search contains every K <= 5 and starts at the K = 1 optimum);
* the same under the paper's bound ||theta_hat||^2 <= 10 (rules kept).

Plus the checks that need more time than the unit tests: every start's end, mirror symmetry, the
bilinear model (Theorem 1's steady-velocity model and the full periodic eq. 3), the small-amplitude
limit, the collocation's convergence in M, and the optimum's dependence on the clearance.

    python experiments/nonlinear_optimum.py            # full run (~30 min on one core)
    python experiments/nonlinear_optimum.py --quick    # Jellyfish power only, K <= 2

Writes experiments/results/nonlinear_optimum.{md,json} and docs/figures/nonlinear_optimum_fig3.png.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, dataclass

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from swimenv.gait import solve_gait  # noqa: E402
from swimenv.gait.nonlinear import (  # noqa: E402
    DEFAULT_STARTS,
    _frequency_scaled,
    profile_similarity,
    solve_nonlinear_gait,
)
from swimenv.gait.periodic import PeriodicProblem  # noqa: E402
from swimenv.model import BodyParams, Chain, make_posture  # noqa: E402
from swimenv.model.contact import TaskRules, min_clearance  # noqa: E402


@dataclass(frozen=True)
class Config:
    bodies: tuple = (("Jellyfish", "u"), ("Leech", "straight"))
    costs: tuple = ("power", "bending_rate", "torque_rate")
    speed: float = -0.1
    k_high: int = 5
    max_iter_high: int = 400  # SLSQP iterations of the K = k_high search (its KKT residual is reported)
    clearances: tuple = (0.25, 0.5, 0.75, 1.0)  # link lengths, for the dependence study (Jellyfish power)
    out_md: str = "experiments/results/nonlinear_optimum.md"
    out_json: str = "experiments/results/nonlinear_optimum.json"
    figure: str = "docs/figures/nonlinear_optimum_fig3.png"
    quick: bool = False
    render: bool = False


def parse() -> Config:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="Jellyfish power only, K <= 2 (a few minutes)")
    ap.add_argument("--render", action="store_true", help="only rewrite the markdown from the JSON of a finished run")
    a = ap.parse_args()
    if a.render:
        return Config(quick=a.quick, render=True)
    if a.quick:
        return Config(bodies=(("Jellyfish", "u"),), costs=("power",), k_high=2, clearances=(0.5,), quick=True,
                      out_md="experiments/results/nonlinear_optimum_quick.md",
                      out_json="experiments/results/nonlinear_optimum_quick.json",
                      figure="docs/figures/nonlinear_optimum_fig3_quick.png")
    return Config()


cfg = parse()
t_start = time.perf_counter()
log = lambda *a: print(f"[{time.perf_counter() - t_start:7.1f} s]", *a, flush=True)  # noqa: E731


def measure(posture, cost, phasors, omega, paper_phi):
    """A gait's numbers on the nonlinear body (eq. 1) with the rotation free."""
    chain = Chain(posture.body)
    ph = np.atleast_2d(phasors)
    prob = PeriodicProblem(chain, posture.eta, cost, harmonics=ph.shape[0], points=12 * ph.shape[0] + 13)
    p = prob.join(ph, omega)
    x, lu = prob.solve(p)
    vals, _ = prob.functionals(p, x, lu, gradient=False)
    tf = np.linspace(0.0, 2 * np.pi, 2048, endpoint=False)
    k = np.arange(1, ph.shape[0] + 1)
    phi = prob.phi_eta + np.real(np.exp(1j * np.outer(tf, k)) @ ph)
    theta = posture.eta + (phi - prob.phi_eta) @ prob.P_phi.T
    return {"cost": vals["cost"], "omega": float(omega), "v_x": vals["vx"], "amplitude": vals["amplitude"],
            "peak_joint_angle": float(np.abs(phi).max()), "clearance_mm": 1e3 * float(min_clearance(chain, theta).min()),
            "similarity": profile_similarity(ph[0], paper_phi)}


def gait_row(name, g, paper_phi, posture):
    r = measure(posture, g.cost, g.joint_phasors, g.omega, paper_phi)
    r.update(row=name, K=g.harmonics, kkt=g.kkt_residual, seconds=g.solve_seconds, start=g.start,
             mirror_symmetric=g.mirror_symmetric)
    return r


def infeasible(e) -> str:
    v = float(e["violation"])
    return "" if v <= 1e-3 else f" (infeasible: constraint violation {v:.2g})"


def write_md():
    chk = results["checks"]
    seconds = results.get("seconds", time.perf_counter() - t_start)
    UNITS = {"power": ("mW", 1e3), "bending_rate": ("rad^2/s^2", 1.0), "torque_rate": ("nN^2 m^2/s^2", 1e18)}
    lines = ["# The least-cost gait of the nonlinear body under the env's rules", "",
             f"`python experiments/nonlinear_optimum.py{' --quick' if cfg.quick else ''}` "
             f"({seconds / 60:.1f} min). Every gait is measured on the nonlinear model (eq. 1) with its "
             "rotation free; target v_x = -100 mm/s; rules: |phi_j| <= 0.9 pi, non-adjacent links >= half a link "
             "length (2.98 mm) apart. similarity = |<phi_1, phi_paper>| / (|phi_1| |phi_paper|) of the first "
             "harmonics; KKT = relative projected-gradient residual.", ""]
    for key, rows in results["tables"].items():
        cost = key.split("/")[1]
        unit, sc = UNITS[cost]
        lines += [f"## {key}", "", f"| gait | K | cost ({unit}) | omega (rad/s) | v_x (mm/s) | amplitude (rad^2) | "
                  "peak joint (rad) | clearance (mm) | similarity | KKT |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if "error" in r:
                lines.append(f"| {r['row']} | {r['K']} | {r['error']} | | | | | | | |")
                continue
            kkt = f"{r['kkt']:.1e}" if "kkt" in r else ""
            lines.append(f"| {r['row']} | {r['K']} | {sc * r['cost']:.4g} | {r['omega']:.2f} | {1e3 * r['v_x']:.1f} | "
                         f"{r['amplitude']:.2f} | {r['peak_joint_angle']:.3f} | {r['clearance_mm']:.2f} | "
                         f"{r['similarity']:.3f} | {kkt} |")
        lines.append("")
    lines += ["## Starts (K = 1): where each ended", ""]
    for key, ends in results["starts"].items():
        lines.append(f"- {key}: " + "; ".join(
            f"{e['name']}: {e['mean_cost']:.5g} at omega {e['omega']:.2f}{' (mirror symmetric)' if e['mirror_symmetric'] else ''}"
            f"{infeasible(e)}" for e in ends))
    lines += ["", "## Checks", ""]
    for k, v in chk.items():
        lines.append(f"- {k}: {v}")
    with open(cfg.out_md, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    log("wrote", cfg.out_md)



results = {"config": asdict(cfg), "tables": {}, "starts": {}, "checks": {}}
if cfg.render:
    with open(cfg.out_json) as fh:
        results = json.load(fh)
    write_md()
    raise SystemExit(0)
phasors = {}
for body_name, posture_name in cfg.bodies:
    posture = make_posture(posture_name, BodyParams(), cfg.speed)
    for cost in cfg.costs:
        key = f"{body_name}/{cost}"
        log("==", key)
        paper = solve_gait(posture, cost)  # Theorem 1, bound 10
        phi0 = paper.joint_phasor
        rows = [dict(measure(posture, cost, phi0, paper.omega, phi0), row="paper optimum (Theorem 1, eq. 3)", K=1)]
        prob1 = PeriodicProblem(Chain(posture.body), posture.eta, cost, points=25)
        w_fs = _frequency_scaled(prob1, phi0[None], paper.omega, cfg.speed)
        rows.append(dict(measure(posture, cost, phi0, w_fs, phi0), row="paper gait, frequency-scaled", K=1))
        for label, bound in (("env's rules", None), ("paper's bound 10 + rules", 10.0)):
            try:
                g1 = solve_nonlinear_gait(posture, cost, amplitude_bound=bound, starts=DEFAULT_STARTS)
            except Exception as exc:  # an unreachable target is a result too
                log(key, label, "K=1 failed:", exc)
                rows.append({"row": f"nonlinear optimum, {label}", "K": 1, "error": str(exc)})
                continue
            log(key, label, "K=1", g1.mean_cost, g1.omega, f"{g1.solve_seconds:.1f} s")
            results["starts"][f"{key}/{label}"] = [asdict(s) for s in g1.starts]
            rows.append(gait_row(f"nonlinear optimum, {label}", g1, phi0, posture))
            phasors[(key, label, 1)] = g1
            try:
                gk = solve_nonlinear_gait(posture, cost, amplitude_bound=bound, harmonics=cfg.k_high, initial=g1,
                                          max_iter=cfg.max_iter_high)
                log(key, label, f"K={cfg.k_high}", gk.mean_cost, gk.omega, f"{gk.solve_seconds:.1f} s", gk.kkt_residual)
                rows.append(gait_row(f"nonlinear optimum, {label}", gk, phi0, posture))
                phasors[(key, label, cfg.k_high)] = gk
            except Exception as exc:
                log(key, label, f"K={cfg.k_high} failed:", exc)
        results["tables"][key] = rows
        # mirror symmetry (U posture only): the best mirror-symmetric K = 1 gait under the rules
        if posture_name == "u":
            try:
                gs = solve_nonlinear_gait(posture, cost, symmetric=True, starts=("frequency-scaled", "large-slow"))
                results["checks"][f"{key}/symmetric K=1 cost"] = gs.mean_cost
            except Exception as exc:
                results["checks"][f"{key}/symmetric K=1 cost"] = str(exc)
        with open(cfg.out_json, "w") as fh:
            json.dump(results, fh, indent=1, default=float)
        write_md()

# ---- checks on the Jellyfish power gait
posture = make_posture("u", BodyParams(), cfg.speed)
paper = solve_gait(posture, "power")
chk = results["checks"]
log("== checks")
g = solve_nonlinear_gait(posture, "power", dynamics="bilinear", steady_velocity=True, amplitude_bound=10.0,
                         starts=("frequency-scaled", "large-slow"))
chk["bilinear steady-velocity (Theorem 1's model), bound 10: cost / Theorem 1"] = g.mean_cost / paper.mean_cost
chk["bilinear steady-velocity, bound 10: omega / Theorem 1"] = g.omega / paper.omega
g = solve_nonlinear_gait(posture, "power", dynamics="bilinear", amplitude_bound=10.0, starts=("frequency-scaled",))
chk["bilinear periodic eq. (3), bound 10: cost / Theorem 1"] = g.mean_cost / paper.mean_cost
chk["bilinear periodic eq. (3), bound 10: omega / Theorem 1"] = g.omega / paper.omega
try:  # the bilinear env's yardstick under the same rules (no amplitude bound)
    g = solve_nonlinear_gait(posture, "power", dynamics="bilinear", starts=("frequency-scaled", "large-slow"))
    chk["bilinear periodic eq. (3), env's rules, K=1: cost (W), omega"] = [g.mean_cost, g.omega]
except Exception as exc:
    chk["bilinear periodic eq. (3), env's rules, K=1: cost (W), omega"] = str(exc)
for v, b in ((-0.02, 2.0), (-0.01, 1.0), (-0.005, 0.5)) if not cfg.quick else ((-0.01, 1.0),):
    p2 = make_posture("u", BodyParams(), v)
    s2 = solve_gait(p2, "power", amplitude_bound=b)
    g2 = solve_nonlinear_gait(p2, "power", amplitude_bound=b, starts=("frequency-scaled",))
    chk[f"small amplitude v={v}, bound {b}: nonlinear cost / Theorem 1"] = g2.mean_cost / s2.mean_cost
    chk[f"small amplitude v={v}, bound {b}: nonlinear omega / Theorem 1"] = g2.omega / s2.omega
    log("small", v, b, g2.mean_cost / s2.mean_cost)
gk = phasors.get(("Jellyfish/power", "env's rules", cfg.k_high))
if gk is not None:  # collocation convergence: the K-harmonic optimum re-measured with twice the points
    for M in (gk.tau.size, 2 * gk.tau.size + 1):
        prob = PeriodicProblem(Chain(posture.body), posture.eta, "power", harmonics=gk.harmonics, points=M)
        pp = prob.join(gk.joint_phasors, gk.omega)
        x, lu = prob.solve(pp)
        chk[f"K={gk.harmonics} power optimum, cost with M={prob.M} points (W)"] = prob.functionals(pp, x, lu, gradient=False)[0]["cost"]
lmean = float(np.mean(posture.body.half_lengths))
for c in cfg.clearances:
    try:
        g = solve_nonlinear_gait(posture, "power", rules=TaskRules(contact_clearance=2 * lmean * c),
                                 starts=("frequency-scaled",))
        chk[f"power K=1, clearance {c} link length: cost (W), omega, peak joint"] = [g.mean_cost, g.omega,
                                                                                     g.peak_joint_angle]
    except Exception as exc:
        chk[f"power K=1, clearance {c} link length: cost (W), omega, peak joint"] = str(exc)
    log("clearance", c, chk[f"power K=1, clearance {c} link length: cost (W), omega, peak joint"])
results["seconds"] = time.perf_counter() - t_start
with open(cfg.out_json, "w") as fh:
    json.dump(results, fh, indent=1, default=float)

write_md()

# ---- figure in the style of the paper's Fig. 3: the paper's optimum and the nonlinear optimum
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLORS = {"power": "C0", "bending_rate": "C1", "torque_rate": "C2"}
fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(6.8, 8.4))
for cost in cfg.costs:
    post = make_posture("u", BodyParams(), cfg.speed)
    pap = solve_gait(post, cost)
    g1 = phasors.get((f"Jellyfish/{cost}", "env's rules", 1))
    for phi, ls, lab in ((pap.joint_phasor, "--", f"paper {cost} (omega {pap.omega:.1f})"),
                         (None if g1 is None else g1.joint_phasor, "-",
                          None if g1 is None else f"nonlinear {cost}, K=1 (omega {g1.omega:.1f})")):
        if phi is None:
            continue
        j = np.arange(1, phi.size + 1)
        ref = phi[np.argmax(np.abs(phi))]
        ax1.plot(j, np.abs(phi), "o" + ls, ms=3, color=COLORS[cost], label=lab)
        ax2.plot(j, np.degrees(np.unwrap(np.angle(phi * np.conj(ref) / abs(ref)))), "o" + ls, ms=3, color=COLORS[cost])
ax1.set_ylabel("|phi_j| [rad]")
ax1.legend(fontsize=7)
ax2.set_ylabel("phase of phi_j [deg]\n(rel. to largest joint)")
ax2.set_xlabel("joint j")
ax1.set_title("Jellyfish at -100 mm/s: paper's optimum (dashed) and the nonlinear optimum under the rules")
for K in (1, cfg.k_high):
    g = phasors.get(("Jellyfish/power", "env's rules", K))
    if g is not None:
        t = np.linspace(0, g.period, 400)
        ax3.plot(t / g.period, g.joint_angles(t)[:, 8], label=f"power, K={K}: centre joint (omega {g.omega:.1f})")
        ax3.plot(t / g.period, g.joint_angles(t)[:, 0], "--", label=f"power, K={K}: joint 1")
ax3.set_xlabel("t / period")
ax3.set_ylabel("phi_j(t) [rad]")
ax3.legend(fontsize=7)
fig.tight_layout()
os.makedirs(os.path.dirname(cfg.figure), exist_ok=True)
fig.savefig(cfg.figure, dpi=110)
log("wrote", cfg.figure)
