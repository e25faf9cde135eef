"""The least-cost gait converged in K (issue 17): IPOPT optima for K = 1, 2, ... per cell, the optimal
cost-speed curve C*(v) and the speed constraint's multiplier.

Cells (18 links, target v_x = -0.1 m/s, the env's rules: |phi_j| <= 0.9 pi, non-adjacent links >= half
a link length apart): nonlinear Jellyfish (U posture) power, bending rate, torque rate; nonlinear Leech
(straight chain) power; and the bilinear Jellyfish (eq. 3) power under the paper's bound ||theta_hat||^2 <= 10
as well (:data:`CELL_BODY`). For each cell, K = 1 (one-harmonic starts) and then continuation in K (the
K - 1 optimum as the start, plus perturbed starts where asked), up to K = 8 or until the gain K -> K + 1
falls below 1 %. Every optimum: IPOPT's final scaled dual infeasibility, the complementarity, the KKT
residual (relative projected gradient) and the admissibility on 400 and 2048 instants a period.

    python experiments/convergence_in_k.py                 # the study (resumable: cells in the JSON are kept)
    python experiments/convergence_in_k.py --curve         # then the cost-speed curve (also resumable)
    python experiments/convergence_in_k.py --render        # markdown + figure from the JSON
    python experiments/convergence_in_k.py --cells Jellyfish/power --omega-path 3:22,19,16.5
                                                           # K = 3 by continuation in the frequency
    python experiments/convergence_in_k.py --cells Jellyfish/power --import experiments/results/power_k3_homotopy.json
                                                           # a certified `swimenv solve --json` record as a row

Writes experiments/results/convergence_in_k.{json,md}, experiments/results/cost_speed_curve.json and
docs/figures/convergence_in_k.png. One core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from swimenv.gait.ipopt_solver import KKT_TARGET, solve_gait_ipopt  # noqa: E402
from swimenv.model import BodyParams, make_posture  # noqa: E402
from swimenv.model.contact import TaskRules  # noqa: E402

OUT_JSON = "experiments/results/convergence_in_k.json"
OUT_MD = "experiments/results/convergence_in_k.md"
CURVE_JSON = "experiments/results/cost_speed_curve.json"
FIGURE = "docs/figures/convergence_in_k.png"
CELLS = {  # cell: (posture, cost, one-harmonic starts, perturbed starts per K > 1)
    "Jellyfish/power": ("u", "power", ("frequency-scaled",), 1),
    "Jellyfish/bending_rate": ("u", "bending_rate", ("frequency-scaled", "large-slow", "asymmetric", "amplitude"), 1),
    "Jellyfish/torque_rate": ("u", "torque_rate", ("frequency-scaled", "large-slow", "asymmetric"), 1),
    "Leech/power": ("straight", "power", ("frequency-scaled",), 0),
    "Jellyfish/power/bilinear": ("u", "power", ("frequency-scaled",), 0),
}
# cells on another body than the nonlinear one, or under other rules than TaskRules(): (dynamics, amplitude
# bound in rad^2). The bilinear body's task is the paper's (issue 17 item 4): the env's rules plus
# ||theta_hat||^2 <= 10 (the -v1 envs' amplitude_bound="paper"), without which eq. (3)'s cost has no minimiser.
CELL_BODY = {"Jellyfish/power/bilinear": ("bilinear", 10.0)}


def dynamics_of(cell: str) -> str:
    return CELL_BODY.get(cell, ("nonlinear", None))[0]


def rules_of(cell: str) -> TaskRules:
    return TaskRules(amplitude_bound=CELL_BODY.get(cell, ("nonlinear", None))[1])
# K = 1 starts beyond the one-harmonic ones: the best gait of the study's CMA-ES search of the cell (issue 17
# item 3: the reported optimum is the best of all starts, CMA-ES's gait among them)
# the rate costs: IPOPT from the one-harmonic starts ran 15 min (bending rate) and 21 min (torque rate) on one
# core without a K = 1 result (session 7), so their K = 1 solve starts from SLSQP's optimum (and CMA-ES's gait)
CMAES_SOLVE = {"max_iter": 400, "max_cpu_time": 60.0}  # the CMA-ES start: from it IPOPT ran > 10 min (session 7)
SLSQP_FIRST = ("Jellyfish/bending_rate", "Jellyfish/torque_rate")
CMAES_STARTS = {"Jellyfish/torque_rate": "experiments/runs/gait-cmaes/Jellyfish-v0/torque_rate/nonlinear/seed0"}
UNITS = {"power": ("mW", 1e3, "W"), "bending_rate": ("rad^2/s^2", 1.0, "rad^2/s^2"),
         "torque_rate": ("nN^2 m^2/s^2", 1e18, "N^2 m^2/s^2")}
SPEED = -0.1
K_MAX = 8
GAIN_STOP = 0.01
CURVE_SPEEDS = (-0.04, -0.055, -0.07, -0.085, -0.1, -0.115, -0.13, -0.14)
SOLVE = {"max_iter": 1500, "max_cpu_time": 600.0}
SLOWED = 0.7  # for K > 1 also start from the K - 1 optimum at this fraction of its frequency
CELL_BUDGET = 60 * 60.0  # s of solving per cell: no K above once it is spent (one core, shared machine)

t_start = time.perf_counter()


def log(*a) -> None:
    print(f"[{time.perf_counter() - t_start:7.1f} s]", *a, flush=True)


def load(path: str) -> dict:
    if os.path.exists(path):
        with open(path) as fh:
            return json.load(fh)
    return {}


def save(path: str, obj: dict) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1, default=float)
    os.replace(tmp, path)


def record(sol) -> dict:
    """The JSON record of one IPOPT optimum (SI units)."""
    g = sol.gait
    return {"K": g.harmonics, "cost": g.mean_cost, "omega": g.omega, "v_x": float(g.v_mean[0]),
            "peak_joint_angle": g.peak_joint_angle, "min_clearance": g.min_clearance, "amplitude": g.amplitude,
            "kkt_residual": sol.kkt_residual, "kkt_programme": sol.kkt_programme,
            "dual_infeasibility": sol.dual_infeasibility, "complementarity": sol.complementarity,
            "primal_infeasibility": sol.primal_infeasibility, "status": sol.status, "iterations": sol.iterations,
            "rounds": sol.rounds, "n_constraints": sol.n_constraints, "rule_margin": sol.rule_margin,
            "admissible_400": sol.admissible_400.admissible, "admissible_2048": sol.admissible_2048.admissible,
            "clearance_400": sol.admissible_400.min_clearance, "speed_multiplier": sol.speed_multiplier,
            "start": sol.start, "starts": [[s.name, s.mean_cost, s.omega, bool(s.success)] for s in sol.starts],
            "seconds": sol.solve_seconds, "mirror_symmetric": g.mirror_symmetric,
            "joint_phasors": [[[float(c.real), float(c.imag)] for c in row] for row in g.joint_phasors]}


def phasors_of(rec: dict) -> np.ndarray:
    return np.array([[complex(a, b) for a, b in row] for row in rec["joint_phasors"]])


def cmaes_start(folder: str) -> tuple[str, np.ndarray, float]:
    """(name, joint phasors (1, l), omega) of a CMA-ES gait search's best action, decoded by the gait
    interface of the env it searched in (swimenv.envs.gait_mode.gait_from_action)."""
    import gymnasium as gym

    import swimenv  # noqa: F401 - registers the envs

    with open(os.path.join(folder, "result.json")) as fh:
        res = json.load(fh)
    env = gym.make(res["env_id"], **res["env_kwargs"])
    try:
        ph, w = env.unwrapped.core.gait_of(np.asarray(res["best_action"], dtype=float)[None, :])
    finally:
        env.close()
    return f"CMA-ES gait ({folder})", ph[0], float(w[0])


def _slsqp_start(posture, cost: str, cell: str) -> tuple[str, np.ndarray, float]:
    """(name, phasors, omega) of SLSQP's K = 1 optimum (swimenv.gait.nonlinear.solve_nonlinear_gait, the
    expert's starts): a start near a KKT point for the cells whose one-harmonic starts IPOPT finds slow."""
    from swimenv.expert.policy import EXPERT_OPTIMAL_STARTS
    from swimenv.gait.nonlinear import solve_nonlinear_gait

    g = solve_nonlinear_gait(posture, cost, dynamics=dynamics_of(cell), rules=rules_of(cell),
                             starts=EXPERT_OPTIMAL_STARTS)
    return f"SLSQP optimum (KKT {g.kkt_residual:.1e})", g.joint_phasors, g.omega


def _solve_k1(posture, cost: str, starts: tuple, cell: str):
    """The K = 1 optimum: the best admissible KKT point over the one-harmonic starts (none for the cells of
    :data:`SLSQP_FIRST`, which start from SLSQP's optimum instead) and the cell's CMA-ES gait (every start's
    end kept in ``starts``)."""
    if cell in SLSQP_FIRST:
        sols = [solve_gait_ipopt(posture, cost, harmonics=1, rules=rules_of(cell), dynamics=dynamics_of(cell),
                                 initial=[_slsqp_start(posture, cost, cell)], **SOLVE)]
    else:
        sols = [solve_gait_ipopt(posture, cost, harmonics=1, rules=rules_of(cell), dynamics=dynamics_of(cell),
                                 starts=starts, **SOLVE)]
    if cell in CMAES_STARTS:
        try:
            sols.append(solve_gait_ipopt(posture, cost, harmonics=1, rules=rules_of(cell), dynamics=dynamics_of(cell),
                                         initial=[cmaes_start(CMAES_STARTS[cell])], **CMAES_SOLVE))
        except Exception as exc:  # noqa: BLE001 - a start that finds nothing is recorded by the others
            log(cell, "CMA-ES start failed:", exc)
    ok = [x for x in sols if x.converged] or sols
    best = min(ok, key=lambda x: x.mean_cost)
    from dataclasses import replace

    return replace(best, starts=tuple(e for x in sols for e in x.starts))


def study(cells: list[str], k_max: int) -> None:
    res = load(OUT_JSON)
    res.setdefault("cells", {})
    res["config"] = {"speed": SPEED, "k_max": k_max, "gain_stop": GAIN_STOP, "solve": SOLVE,
                     "rules": "TaskRules(): joint limit 0.9 pi, clearance half a link length"}
    for cell in cells:
        posture_name, cost, starts, n_pert = CELLS[cell]
        posture = make_posture(posture_name, BodyParams(), SPEED)
        rows = res["cells"].setdefault(cell, {"rows": [], "done": False})
        if rows["done"]:
            log(cell, "done already")
            continue
        while True:
            have = rows["rows"]
            k = len(have) + 1
            if k > k_max:
                break
            spent = sum(r.get("seconds", 0.0) for r in have)
            if spent > CELL_BUDGET:
                log(cell, f"budget spent ({spent:.0f} s): stop at K = {k - 1}")
                rows["stopped"] = f"time budget {CELL_BUDGET:.0f} s spent at K = {k - 1}"
                break
            if have and "cost" in have[-1] and have[-1]["kkt_residual"] > KKT_TARGET:
                # an uncertified row (an iteration limit): solve again from its own end, a small barrier
                prev = have.pop()
                k = prev["K"]
                kw = {"initial": [(f"K={k} end ({prev['start']})", phasors_of(prev), prev["omega"])],
                      "perturbed_starts": 0, "mu_init": 1e-6}
                log(cell, f"K = {k} again from its uncertified end (KKT {prev['kkt_residual']:.2g})")
            elif have:
                prev = have[-1]
                init = [(f"K={prev['K']} optimum", phasors_of(prev), prev["omega"]),
                        (f"K={prev['K']} optimum slowed x{SLOWED}", phasors_of(prev), SLOWED * prev["omega"])]
                kw = {"initial": init, "perturbed_starts": n_pert}
            else:
                kw = {"starts": starts}
            log(cell, "K =", k)
            t_k = time.perf_counter()
            try:
                if "starts" in kw:
                    sol = _solve_k1(posture, cost, kw["starts"], cell)
                else:
                    sol = solve_gait_ipopt(posture, cost, harmonics=k, rules=rules_of(cell),
                                           dynamics=dynamics_of(cell), **kw, **SOLVE)
            except Exception as exc:  # noqa: BLE001 - a failed solve is a result too
                log(cell, k, "failed:", exc)
                have.append({"K": k, "error": str(exc), "seconds": time.perf_counter() - t_k})
                break
            r = record(sol)
            log(cell, k, f"cost {r['cost']:.6g} omega {r['omega']:.4g} KKT {r['kkt_residual']:.2g} "
                f"(programme {r['kkt_programme']:.2g}) dual {r['dual_infeasibility']:.2g} admissible "
                f"{r['admissible_2048']} {r['seconds']:.0f} s start {r['start']}")
            have.append(r)
            save(OUT_JSON, res)
            if len(have) > 1 and "cost" in have[-2]:
                gain = (have[-2]["cost"] - r["cost"]) / abs(have[-2]["cost"])
                if gain < GAIN_STOP:
                    log(cell, f"gain {gain:.3g} < {GAIN_STOP}: stop")
                    break
        rows["done"] = True
        save(OUT_JSON, res)


OMEGA_PATH_SOLVE = {"max_iter": 1500, "max_cpu_time": 300.0}  # a fixed-frequency solve of the path


def omega_path(cell: str, k: int, omegas: tuple[float, ...]) -> None:
    """K harmonics by continuation in the frequency: the K - 1 optimum (its K-th harmonic zero, plus one
    start with a random K-th harmonic of 5 % of the stroke), solved at the fixed frequencies ``omegas`` in
    turn (``omega_bounds=(w, w)``, each from the previous one's end), then with the frequency free from the
    cheapest of them. Why: the issue's K = 3 optimum sits at 15.7 rad/s, K = 2's at 24.3, and the direct
    starts (the K - 1 optimum as it is, or slowed x0.7) found no point (session 7). Every solve of the path
    is kept in the cell's ``omega_path`` record; a certified free end becomes the cell's K row."""
    posture_name, cost, _, _ = CELLS[cell]
    posture = make_posture(posture_name, BodyParams(), SPEED)
    res = load(OUT_JSON)
    entry = res["cells"][cell]
    prev = next((r for r in entry["rows"] if r.get("K") == k - 1 and "cost" in r), None)
    if prev is None:
        raise SystemExit(f"{cell} has no K = {k - 1} row to start from: solve it first")
    path = entry.setdefault("omega_path", {}).setdefault(f"K{k}", [])
    start = [(f"K={k - 1} optimum", phasors_of(prev), prev["omega"])]
    n_pert = 1
    ends = []
    for w in omegas:
        log(cell, f"K = {k} at omega {w:g}")
        try:
            sol = solve_gait_ipopt(posture, cost, harmonics=k, rules=rules_of(cell), dynamics=dynamics_of(cell),
                                   initial=start, perturbed_starts=n_pert, omega_bounds=(w, w), **OMEGA_PATH_SOLVE)
        except Exception as exc:  # noqa: BLE001 - the path's failure is a result
            log(cell, k, w, "failed:", exc)
            path.append({"omega_fixed": w, "error": str(exc)})
            save(OUT_JSON, res)
            continue
        r = record(sol)
        r["omega_fixed"] = w
        log(cell, k, f"omega {w:g}: cost {r['cost']:.6g} KKT {r['kkt_residual']:.2g} admissible "
            f"{r['admissible_2048']} {r['seconds']:.0f} s")
        path.append(r)
        save(OUT_JSON, res)
        start = [(f"K={k} at omega {w:g}", sol.gait.joint_phasors, w)]
        n_pert = 0
        if r["admissible_2048"]:
            ends.append(r)
    if not ends:
        log(cell, k, "no admissible point on the path")
        return
    best = min(ends, key=lambda r: r["cost"])
    init = [(f"K={k} at omega {best['omega_fixed']:g} (frequency path)", phasors_of(best), best["omega"])]
    # the library re-solves an uncertified end from itself (solve_gait_ipopt's restarts)
    sol = solve_gait_ipopt(posture, cost, harmonics=k, rules=rules_of(cell), dynamics=dynamics_of(cell),
                           initial=init, perturbed_starts=0, mu_init=1e-6, **SOLVE)
    r = record(sol)
    r["omega_fixed"] = None
    path.append(r)
    save(OUT_JSON, res)
    log(cell, k, f"free: cost {r['cost']:.6g} omega {r['omega']:.4g} KKT {r['kkt_residual']:.2g} "
        f"admissible {r['admissible_2048']} {r['seconds']:.0f} s")
    if r["kkt_residual"] <= KKT_TARGET and r["admissible_2048"]:
        rows = entry["rows"]
        while rows and (rows[-1].get("K", 0) >= k):
            rows.pop()
        if rows and rows[-1].get("K") == k - 1:
            rows.append(r)
        save(OUT_JSON, res)


IMPORT_RTOL = 1e-4  # an imported record's cost and speed, re-solved on twice the collocation points


def import_record(cell: str, path: str) -> None:
    """A certified ``swimenv solve --model nonlinear --json`` record (e.g. the README's K = 3 power homotopy,
    ``experiments/results/power_k3_homotopy.json``) as the cell's K row: the slow paths (a homotopy in the
    cost, aggregated rules) run through the command line, and the study keeps their certified ends beside its
    own rows. Refused with a ValueError (one line, nothing written) unless the record is the cell's problem (cost, posture,
    links, speed, dynamics, rules), certified (KKT residual <= 1e-6, admissible on 400 instants) and still
    admissible on 2048 instants, and unless its cost and speed agree within :data:`IMPORT_RTOL` with the
    periodic solution of eq. (1) (eq. 3 on the bilinear cell) on twice the solver's collocation points. The
    row replaces the cell's K row and drops the rows above K (they were solved from another K row); the cell
    must have its K - 1 row."""
    from swimenv.gait.ipopt_solver import admissibility
    from swimenv.gait.periodic import PeriodicProblem
    from swimenv.gait.solver import _as_bilinear
    from swimenv.model import Chain

    posture_name, cost, _, _ = CELLS[cell]
    try:
        with open(path) as fh:
            rec = json.load(fh)
        k, ph, w = int(rec["harmonics"]), phasors_of(rec), float(rec["omega"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--import: cannot read a swimenv solve --json record from {path!r} ({exc})") from None
    posture = make_posture(posture_name, BodyParams(), SPEED)
    rules = rules_of(cell)
    want = {"model": "nonlinear", "cost": cost, "posture": posture_name, "links": BodyParams().n_links,
            "speed": SPEED, "dynamics": dynamics_of(cell), "symmetric": False,
            "amplitude_bound": rules.amplitude_bound}
    bad = [f"{key} {rec.get(key)!r} (the cell's: {val!r})" for key, val in want.items() if rec.get(key) != val]
    for key, val in (("joint_limit", rules.joint_limit), ("contact_clearance", rules.clearance_for(posture.body))):
        if not (isinstance(rec.get(key), (int, float)) and math.isclose(rec[key], val, rel_tol=1e-9)):
            bad.append(f"{key} {rec.get(key)!r} (the cell's: {val!r})")
    if bad:
        raise ValueError(f"--import: {path} is not the {cell} problem: {'; '.join(bad)}")
    if not (rec.get("kkt_residual") is not None and rec["kkt_residual"] <= KKT_TARGET and rec.get("admissible_400")):
        raise ValueError(f"--import: {path} is not certified (KKT {rec.get('kkt_residual')}, admissible on 400 "
                         f"instants {rec.get('admissible_400')}): only certified records are imported")
    a400, a2048 = admissibility(posture, ph, rules, 400), admissibility(posture, ph, rules, 2048)
    if not a2048.admissible:
        raise ValueError(f"--import: {path} breaks the rules on 2048 instants (closest links "
                         f"{1e3 * a2048.min_clearance:.4f} mm, peak joint {a2048.peak_joint_angle:.4f} rad)")
    body = Chain(posture.body)
    prob = PeriodicProblem(body, posture.eta, cost, harmonics=k, points=2 * (12 * k + 13),
                           dynamics=dynamics_of(cell), bilinear=_as_bilinear(posture))
    pp = prob.join(ph, w)
    x, lu = prob.solve(pp)
    vals = prob.functionals(pp, x, lu, gradient=False)[0]
    vx = float(prob.state(pp, x).v_mean[0])
    for name, got, have in (("cost", float(vals["cost"]), float(rec["mean_cost"])), ("v_x", vx, SPEED)):
        if not math.isclose(got, have, rel_tol=IMPORT_RTOL):
            raise ValueError(f"--import: {path}'s {name} {have:.7g} is {got:.7g} on {prob.M} collocation points "
                             f"(more than {IMPORT_RTOL:g} apart)")
    res = load(OUT_JSON)
    rows = res.setdefault("cells", {}).setdefault(cell, {"rows": [], "done": False})["rows"]
    if not any(r.get("K") == k - 1 and "cost" in r for r in rows):
        raise ValueError(f"--import: {cell} has no K = {k - 1} row: solve it first")
    r = {"K": k, "cost": float(rec["mean_cost"]), "omega": w, "v_x": float(rec["v_" + dynamics_of(cell)]),
         "peak_joint_angle": float(rec["peak_joint_angle"]), "min_clearance": a2048.min_clearance,
         "amplitude": float(rec["amplitude_sq"]), "kkt_residual": float(rec["kkt_residual"]),
         "kkt_programme": float(rec["kkt_programme"]), "dual_infeasibility": float(rec["dual_infeasibility"]),
         "complementarity": float(rec["complementarity"]), "primal_infeasibility": None,
         "status": rec.get("ipopt_status"), "iterations": rec.get("ipopt_iterations"), "rounds": None,
         "n_constraints": None, "rule_margin": float(rec["rule_margin"]), "admissible_400": bool(a400.admissible),
         "admissible_2048": True, "clearance_400": a400.min_clearance,
         "speed_multiplier": float(rec["speed_multiplier"]), "start": f"{rec.get('start')} (swimenv solve)",
         "starts": [], "seconds": float(rec["solve_seconds"]), "mirror_symmetric": bool(rec["mirror_symmetric"]),
         "joint_phasors": rec["joint_phasors"],
         "imported": {"file": os.path.relpath(path), "check_points": prob.M, "check_cost": float(vals["cost"]), "check_v_x": vx}}
    while rows and rows[-1].get("K", 0) >= k:
        rows.pop()
    rows.append(r)
    save(OUT_JSON, res)
    log(cell, f"K = {k} imported from {path}: cost {r['cost']:.7g} (on {prob.M} points {vals['cost']:.7g}), "
        f"v_x {vx:.7g}, KKT {r['kkt_residual']:.2g}, closest links {1e3 * a2048.min_clearance:.4f} mm on 2048 "
        "instants")


def best_row(rows: list[dict]) -> dict:
    ok = [r for r in rows if "cost" in r and r["admissible_2048"]]
    return min(ok, key=lambda r: r["cost"])


def curve(cells: list[str], labels: tuple[str, ...] = ("K1", "Kbest")) -> None:
    """C*(v) at CURVE_SPEEDS, K = 1 and the cell's best K, by continuation in speed from -0.1 m/s."""
    res = load(OUT_JSON)
    out = load(CURVE_JSON)
    for cell in cells:
        if cell not in res.get("cells", {}):
            continue
        posture_name, cost, _, _ = CELLS[cell]
        rows = res["cells"][cell]["rows"]
        best = best_row(rows)
        k1 = rows[0]
        unit = UNITS[cost][2]
        entry = out.setdefault(cell, {"units": {"v": "mm/s (signed v_x)", "cost": unit}, "K_best": best["K"]})
        entry["K_best"] = best["K"]
        entry["speed_multiplier"] = {
            "K1": k1["speed_multiplier"], "Kbest": best["speed_multiplier"],
            "units": f"{unit} per m/s",
            "convention": "dC*/dv_target at v_target = -0.1 m/s (signed v_x; C* the optimal period-mean cost): "
                          "negative, swimming faster in -x costs more; the multiplier of |v_x - v_target| is its "
                          "absolute value (an exact penalty needs a weight above it)"}
        for label, start in (("K1", k1), ("Kbest", best)):
            if label not in labels:
                continue
            pts = entry.setdefault(label, [])
            done = {round(p[0], 3) for p in pts}
            # continuation outward from -0.1 m/s, each speed from its neighbour's optimum, omega scaled by speed
            order = sorted(CURVE_SPEEDS, key=lambda v: abs(v - SPEED))
            seeds = {SPEED: (phasors_of(start), start["omega"])}
            for v in order:
                if round(1e3 * v, 3) in done:
                    continue
                if abs(v - SPEED) < 1e-12:
                    pts.append([1e3 * v, start["cost"]])
                    continue
                near = min(seeds, key=lambda u: abs(u - v))
                ph, w = seeds[near]
                posture = make_posture(posture_name, BodyParams(), v)
                try:
                    sol = solve_gait_ipopt(posture, cost, harmonics=start["K"], rules=rules_of(cell),
                                           dynamics=dynamics_of(cell), target_speed=v,
                                           initial=[(f"{1e3 * near:.0f} mm/s optimum", ph, w * v / near)],
                                           perturbed_starts=0, mu_init=1e-6, **SOLVE)
                except Exception as exc:  # noqa: BLE001
                    log(cell, label, v, "failed:", exc)
                    continue
                seeds[v] = (sol.gait.joint_phasors, sol.omega)
                pts.append([1e3 * v, sol.mean_cost, sol.omega, sol.kkt_residual, bool(sol.converged)])
                log(cell, label, f"v {1e3 * v:.0f} mm/s cost {sol.mean_cost:.5g} omega {sol.omega:.4g} "
                    f"KKT {sol.kkt_residual:.2g} {sol.solve_seconds:.0f} s")
                pts.sort(key=lambda p: p[0])
                save(CURVE_JSON, out)
        save(CURVE_JSON, out)


def render() -> None:
    res = load(OUT_JSON)
    lines = ["# The least-cost gait converged in K (IPOPT)", "",
             "`python experiments/convergence_in_k.py` (resumable; each solve bounded by IPOPT's max_iter "
             f"{SOLVE['max_iter']} and max_cpu_time {SOLVE['max_cpu_time']:.0f} s a round). 18 links, target "
             "v_x = -100 mm/s, the env's rules (|phi_j| <= 0.9 pi, non-adjacent links >= 2.98 mm apart), nonlinear "
             "dynamics (eq. 1, rotation free; the bilinear cell: eq. 3 under the paper's ||theta_hat||^2 <= 10). KKT = relative projected-gradient residual on the solved "
             "constraints; dual inf = IPOPT's final scaled dual infeasibility; compl = max lambda_i g_i; "
             "admissible = rules kept on 400 and 2048 instants a period; gain = (C_{K-1} - C_K) / C_{K-1}. A row "
             "whose KKT residual is above 1e-6 stopped at IPOPT's max_iter / max_cpu_time: an admissible gait at the "
             "target speed (an upper bound on the K-harmonic optimum), not a certified KKT point.", ""]
    lines += ["## Summary (certified rows: KKT <= 1e-6, admissible on 400 and 2048 instants)", "",
              "| cell | K | cost | gain over K - 1 | omega (rad/s) | peak joint (rad) | clearance (mm) | KKT | solve (s) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for cell, data in res.get("cells", {}).items():
        unit, sc, _ = UNITS[CELLS[cell][1]]
        prev = None
        for r in data["rows"]:
            if "cost" not in r or r["kkt_residual"] > KKT_TARGET or not r["admissible_2048"]:
                continue
            gain = "" if prev is None else f"{100 * (prev - r['cost']) / abs(prev):.1f} %"
            lines.append(f"| {cell} | {r['K']} | {sc * r['cost']:.6g} {unit} | {gain} | {r['omega']:.2f} | "
                         f"{r['peak_joint_angle']:.3f} | {1e3 * r['min_clearance']:.3f} | {r['kkt_residual']:.1e} | "
                         f"{r['seconds']:.0f} |")
            prev = r["cost"]
    lines.append("")
    for cell, data in res.get("cells", {}).items():
        cost = CELLS[cell][1]
        unit, sc, _ = UNITS[cost]
        lines += [f"## {cell}", "", f"| K | cost ({unit}) | gain | omega (rad/s) | peak joint (rad) | clearance (mm) | "
                  "KKT | KKT (programme) | dual inf | compl | admissible 400/2048 | rule margin | solve (s) | start |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        prev = None
        for r in data["rows"]:
            if "error" in r:
                lines.append(f"| {r['K']} | failed: {r['error']} | | | | | | | | | | | | |")
                continue
            gain = "" if prev is None else f"{100 * (prev - r['cost']) / abs(prev):.1f} %"
            lines.append(f"| {r['K']} | {sc * r['cost']:.5g} | {gain} | {r['omega']:.2f} | {r['peak_joint_angle']:.3f} | "
                         f"{1e3 * r['min_clearance']:.4f} | {r['kkt_residual']:.1e} | {r['kkt_programme']:.1e} | "
                         f"{r['dual_infeasibility']:.1e} | {r['complementarity']:.1e} | "
                         f"{r['admissible_400']}/{r['admissible_2048']} | {r['rule_margin']:.1e} | {r['seconds']:.0f} | "
                         f"{r['start']} |")
            prev = r["cost"]
        if data.get("stopped"):
            lines.append(f"Stopped: {data['stopped']}.")
        lines.append("")
        ok = [r for r in data["rows"] if "cost" in r]
        if ok:
            b = best_row(ok)
            lines.append(f"Best known: {sc * b['cost']:.5g} {unit} at K = {b['K']} (omega {b['omega']:.2f} rad/s); "
                         f"{sc * ok[0]['cost'] / (sc * b['cost']):.3f} x below the K = 1 optimum.")
            lines.append("")
    t1 = {c: d["rows"][0] for c, d in res.get("cells", {}).items() if d["rows"] and "seconds" in d["rows"][0]}
    t5 = {c: d["rows"][4] for c, d in res.get("cells", {}).items() if len(d["rows"]) > 4 and "seconds" in d["rows"][4]}
    if t5:
        lines += ["## Solve time, K = 5 against K = 1", ""]
        for c in t5:
            # a row reached by continuation in the frequency took its path's solves too (omega_path's records)
            path = [r for r in res["cells"][c].get("omega_path", {}).get("K5", []) if "seconds" in r]
            on_path = "(frequency path)" in t5[c].get("start", "") and path
            sec = sum(r["seconds"] for r in path) if on_path else t5[c]["seconds"]
            how = (f"its frequency path's {len(path)} solves from K = 4's optimum" if on_path
                   else f"{t5[c]['iterations']} iterations, from K = 4")
            lines.append(f"- {c}: K = 1 {t1[c]['seconds']:.0f} s ({t1[c]['iterations']} IPOPT iterations), K = 5 "
                         f"{sec:.0f} s ({how}): ratio {sec / t1[c]['seconds']:.0f}")
        lines.append("")
    os.makedirs(os.path.dirname(OUT_MD), exist_ok=True)
    with open(OUT_MD, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    log("wrote", OUT_MD)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for cell, data in res.get("cells", {}).items():
        ok = [r for r in data["rows"] if "cost" in r]
        if not ok:
            continue
        ks = [r["K"] for r in ok]
        rel = [r["cost"] / ok[0]["cost"] for r in ok]
        ax.plot(ks, rel, "o-", label=cell)
    ax.set_xlabel("harmonics K")
    ax.set_ylabel("optimal cost C*_K / C*_1")
    ax.set_title("Least-cost gait under the env's rules, -100 mm/s (IPOPT)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(FIGURE), exist_ok=True)
    fig.savefig(FIGURE, dpi=110)
    log("wrote", FIGURE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default=",".join(CELLS), help="comma-separated cells")
    ap.add_argument("--k-max", type=int, default=K_MAX)
    ap.add_argument("--curve", action="store_true", help="the cost-speed curve (after the study)")
    ap.add_argument("--curve-labels", default="K1,Kbest", help="with --curve: K1, Kbest or both")
    ap.add_argument("--render", action="store_true", help="only the markdown and the figure")
    ap.add_argument("--omega-path", metavar="K:W1,W2,...", default=None,
                    help="K harmonics of the (one) cell by continuation in the frequency through W1, W2, ... rad/s")
    ap.add_argument("--import", dest="import_json", metavar="JSON", default=None,
                    help="add a certified `swimenv solve --model nonlinear --json` record as the (one) cell's K row")
    a = ap.parse_args()
    cells = [c.strip() for c in a.cells.split(",") if c.strip()]
    unknown = [c for c in cells if c not in CELLS]
    if unknown:
        raise SystemExit(f"unknown cells {unknown}; choose from {list(CELLS)}")
    if a.import_json:
        if len(cells) != 1:
            ap.error("--import needs exactly one cell (--cells)")
        try:
            import_record(cells[0], a.import_json)
        except ValueError as exc:
            ap.error(str(exc))
    elif a.omega_path:
        try:
            k_txt, ws = a.omega_path.split(":")
            k, omegas = int(k_txt), tuple(float(w) for w in ws.split(","))
        except ValueError:
            ap.error(f"--omega-path must be K:W1,W2,... (K >= 2, W in rad/s > 0), got {a.omega_path!r}")
        if k < 2 or not all(w > 0 for w in omegas):
            ap.error(f"--omega-path must be K:W1,W2,... (K >= 2, W in rad/s > 0), got {a.omega_path!r}")
        if len(cells) != 1:
            ap.error("--omega-path needs exactly one cell (--cells)")
        omega_path(cells[0], k, omegas)
    elif not a.render:
        if a.curve:
            curve(cells, tuple(t.strip() for t in a.curve_labels.split(",")))
        else:
            study(cells, a.k_max)
    render()


if __name__ == "__main__":
    main()
