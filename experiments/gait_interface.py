"""Does a black-box search on the per-stroke gait interface find the optimum? (issue 12, item 2)

Single file, CleanRL style: one :class:`Config`, every setting a command-line flag.

    python experiments/gait_interface.py            # resumable; skips searches already done
    python experiments/gait_interface.py --report-only

For each cell (Jellyfish, power, nonlinear and bilinear dynamics) and seed, CMA-ES
(:func:`swimenv.rl.blackbox.cmaes_gait_search`) searches one constant action of
``action_mode="gait"``: an open-loop K = 1 gait that the env's tracking layer realises stroke after
stroke, starting from the zero action (no stroke), so nothing of the optimum is given. Its result
is measured on fresh episodes (steady strokes) and compared with the yardstick of that dynamics
under the env's rules: the least-cost periodic gait of :func:`swimenv.gait.nonlinear.solve_nonlinear_gait`
(the ``expert-optimal`` reference), and the paper's optimum (Theorem 1, c_ref). A result more than
5% off the target speed is marked and does not count as reaching the optimum.

Outputs: ``experiments/results/gait_interface.md`` / ``.json``; the searches' state, history and
result in ``experiments/runs/gait-cmaes/<env>/<cost>/<dynamics>/seed<k>``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

HERE = Path(__file__).resolve().parent
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


@dataclass
class Config:
    cells: tuple[str, ...] = ("swimenv/Jellyfish-v0:power:nonlinear", "swimenv/Jellyfish-v0:power:bilinear")
    """cells as env_id:cost:dynamics"""
    sigma0: float = 0.2
    eval_episodes: int = 4
    searches: tuple[str, ...] = ("2:600:32:0", "2:300:32:1,2", "6:60:24:0,1,2:refine:0.01", "6:100:24:0:paper:0.05")
    """searches as episode_seconds:generations:popsize:seeds[:paper[:sigma0]] (seeds comma-separated;
    ``paper``: actions relative to the paper's gait, gait_center="paper", so the search starts there
    instead of at no stroke; sigma0 then defaults to 0.05: with 0.2 (0.57 rad per phasor component)
    no candidate of the first 13 generations swam faster than 6 mm/s; ``refine``: start at the 2 s
    search's best action of the same seed, a two-stage search). A 2 s episode's return (the
    env's default length) weights the start-up's speed penalty ~15%, enough to rank a gait of 13% more
    power level with the optimum; 6 s episodes rank them apart"""
    runs: str = str(HERE / "runs" / "gait-cmaes")
    out: str = str(HERE / "results")
    report_only: bool = False


def parse_args(argv=None) -> Config:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Config):
        name = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(name, action="store_true")
        elif "tuple" in str(f.type):
            typ = int if "int" in str(f.type) else float if "float" in str(f.type) else str
            p.add_argument(name, nargs="+", type=typ, default=list(f.default))
        else:
            typ = {"int": int, "float": float}.get(str(f.type), str)
            p.add_argument(name, type=typ, default=f.default)
    a = p.parse_args(argv)
    return Config(**{f.name: (tuple(getattr(a, f.name)) if "tuple" in str(f.type) else getattr(a, f.name))
                     for f in fields(Config)})


START_TEXT = {"zero": "no stroke", "paper": "paper gait", "refine": "2 s search's best"}


def yardstick(env_id: str, cost: str, dynamics: str) -> dict:
    """The optimum of that dynamics under the env's rules, and the paper's c_ref."""
    import gymnasium as gym

    import swimenv  # noqa: F401
    from swimenv.expert import optimal_gait_of

    env = gym.make(env_id, cost=cost, dynamics=dynamics)
    core = env.unwrapped.core
    out = {"optimum_cost": float("nan"), "optimum_omega": float("nan"), "optimum_note": "",
           "c_ref": float(core.model.c_ref), "target_speed": float(core.cfg.target_speed)}
    try:
        g = optimal_gait_of(core)
        out.update(optimum_cost=float(g.mean_cost), optimum_omega=float(g.omega))
    except ValueError as exc:  # GaitError / UnreachableTargetError: reported, the search still runs
        out["optimum_note"] = f"{type(exc).__name__}: {exc}"
        print(f"[{env_id}:{cost}:{dynamics}] no yardstick: {out['optimum_note']}", flush=True)
    return out


def main(argv=None) -> int:
    cfg = parse_args(argv)
    from swimenv.rl.blackbox import cmaes_gait_search

    t0 = time.time()
    rows = []
    for cell in cfg.cells:
        env_id, cost, dyn = cell.split(":")
        ref = yardstick(env_id, cost, dyn)
        for spec in cfg.searches:
            eps_s, gens, pop, seeds, *rest = spec.split(":")
            eps, gens, pop = float(eps_s), int(gens), int(pop)
            center = rest[0] if rest else "zero"
            sigma0 = float(rest[1]) if len(rest) > 1 else (cfg.sigma0 if center == "zero" else 0.05)
            refine = center == "refine"  # start at the 2 s search's best action (same seed)
            if refine:
                center = "zero"
            for seed in [int(x) for x in seeds.split(",")]:
                # 2 s episodes (the env's default) in <dynamics>/, others in <dynamics>-<T>s/
                sub = (dyn if eps == 2.0 else f"{dyn}-{eps:g}s") + ("" if center == "zero" else f"-{center}")
                sub += "-refined" if refine else ""
                x0 = None
                if refine:
                    src = Path(cfg.runs) / env_id.split("/")[-1] / cost / dyn / f"seed{seed}" / "result.json"
                    if not src.exists():
                        print(f"[{cell} seed {seed}] refine: no 2 s search at {src} yet; skipped", flush=True)
                        continue
                    x0 = json.loads(src.read_text())["best_action"]
                d = Path(cfg.runs) / env_id.split("/")[-1] / cost / sub / f"seed{seed}"
                kw = {"cost": cost, "dynamics": dyn} if eps == 2.0 else {"cost": cost, "dynamics": dyn, "episode_seconds": eps}
                if center != "zero":
                    kw["gait_center"] = center
                done = (d / "result.json").exists() and json.loads((d / "result.json").read_text())["generations"] >= gens
                if cfg.report_only or done:
                    if not (d / "result.json").exists():
                        continue
                    res = json.loads((d / "result.json").read_text())
                else:
                    print(f"[{cell} seed {seed}, {eps:g} s episodes] CMA-ES, {gens} generations of {pop}", flush=True)
                    res = asdict(cmaes_gait_search(env_id, env_kwargs=kw,
                                                   generations=gens, popsize=pop, sigma0=sigma0,
                                                   seed=seed, out=d, eval_episodes=cfg.eval_episodes, x0=x0,
                                                   log=lambda s, c=cell: print(f"[{c}] {s}", flush=True)))
                on_target = abs(res["v_x"] - ref["target_speed"]) <= 0.05 * abs(ref["target_speed"])
                rows.append({"cell": cell, "seed": seed, "episode_seconds": eps, "start": "refine" if refine else center, "popsize": res["evaluations"] // max(1, res["generations"]),
                             "generations": res["generations"], "episodes": res["evaluations"],
                             "minutes": res["seconds"] / 60, "v_x": res["v_x"], "on_target": on_target,
                             "mean_cost": res["mean_cost"], "cost_vs_optimum": res["mean_cost"] / ref["optimum_cost"],
                             "cost_vs_paper": res["mean_cost"] / ref["c_ref"], "omega": res["omega"],
                             "peak_phasor": res["peak_phasor"], "terminated": res["terminated"], **ref})
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "gait_interface.json").write_text(json.dumps(rows, indent=1))
    lines = ["| cell | start | episode (s) | seed | generations x pop | episodes | min | v_x (mm/s) | ±5% | "
             "mean cost (mW) | / optimum | / paper c_ref | ω (rad/s) | optimum ω | peak phasor (rad) |", "|" + "---|" * 15]
    for r in rows:
        lines.append(f"| {r['cell']} | {START_TEXT[r['start']]} | {r['episode_seconds']:g} | "
                     f"{r['seed']} | {r['generations']} x {r['popsize']} | "
                     f"{r['episodes']:,} | {r['minutes']:.0f} | "
                     f"{1e3 * r['v_x']:.1f} | {'yes' if r['on_target'] else 'NO'} | {1e3 * r['mean_cost']:.3f} | "
                     f"{r['cost_vs_optimum']:.3f} | {r['cost_vs_paper']:.3f} | {r['omega']:.1f} | "
                     f"{r['optimum_omega']:.1f} | {r['peak_phasor']:.2f} |")
    table = "\n".join(lines)
    (out / "gait_interface.md").write_text(table + "\n")
    print(table)
    print(f"done in {(time.time() - t0) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
