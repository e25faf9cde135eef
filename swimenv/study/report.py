"""The RL study's report: the rows collected from the run folders (:func:`collect`), the full table
(``rl_vs_expert.json`` / ``.csv`` / ``.md``, :func:`write_tables`) and the figures (:func:`plot`:
learning curves, gaits along the body, speed traces).
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from swimenv.study.grid import (EXPERTS, LABEL_TO_AGENT, AgentSpec, Cell, Config, _load, _rel, expert_groups,
                                seeds_of)

def _ms(vals):
    a = np.array([v for v in vals if v is not None and np.isfinite(v)], dtype=float)
    if a.size == 0:
        return None, None
    return float(a.mean()), float(a.std())


def gait_shape(ev: dict) -> dict:
    """Wave along the body and symmetry of a joint-amplitude profile."""
    amp = np.asarray(ev.get("joint_amplitudes") or [], dtype=float)
    ph = np.asarray(ev.get("joint_phases") or [], dtype=float)
    if amp.size < 2 or not np.all(np.isfinite(amp)):
        return {"phase_lag_per_joint": None, "symmetry": None}
    lag = float(np.polyfit(np.arange(ph.size), ph, 1)[0]) if np.all(np.isfinite(ph)) else None
    sym = float(1 - np.linalg.norm(amp - amp[::-1]) / max(np.linalg.norm(amp), 1e-300))
    return {"phase_lag_per_joint": lag, "symmetry": sym}


def profile_similarity(a, b) -> float | None:
    """Cosine similarity of two complex joint-angle profiles (1 = same shape up to a scale and phase)."""
    if not a or not b or not all(x.get(k) for x in (a, b) for k in ("joint_amplitudes", "joint_phases")):
        return None
    za = np.asarray(a["joint_amplitudes"]) * np.exp(1j * np.asarray(a["joint_phases"]))
    zb = np.asarray(b["joint_amplitudes"]) * np.exp(1j * np.asarray(b["joint_phases"]))
    if not (np.all(np.isfinite(za)) and np.all(np.isfinite(zb))):
        return None
    den = np.linalg.norm(za) * np.linalg.norm(zb)
    return float(abs(np.vdot(za, zb)) / den) if den > 0 else None


def collect(cfg: Config, cells: list[Cell]) -> list[dict]:
    runs = Path(cfg.runs)
    rows = []
    for group in expert_groups(cells):
        env_id, cost, dyn = group
        ed = Cell(*group, "expert").dir(runs).parent
        experts = {p: _load(ed / f"{p}.json") for p in EXPERTS}
        experts = {p: (None if ev is not None and "unavailable" in ev else ev) for p, ev in experts.items()}
        for p, ev in experts.items():
            if ev is None:
                continue
            rows.append({"env": env_id, "cost": cost, "dynamics": dyn, "agent": p, "seeds": 0, "timesteps": 0,
                         "train_minutes": 0.0, "steps_per_second": None, "budget": "–",
                         "at_target": float(_on_target(ev)), "reach_optimum": None, **_metrics(ev), **gait_shape(ev),
                         "cost_ratio": 1.0 if p == "expert" else _ratio(ev, experts["expert"], "mean_cost"),
                         "speed_ratio": 1.0 if p == "expert" else _ratio(ev, experts["expert"], "v_x"),
                         "cost_ratio_matched": _ratio(ev, experts["expert-matched"], "mean_cost"),
                         "speed_ratio_matched": _ratio(ev, experts["expert-matched"], "v_x"),
                         "cost_ratio_optimal": _ratio(ev, experts["expert-optimal"], "mean_cost"),
                         "speed_ratio_optimal": _ratio(ev, experts["expert-optimal"], "v_x"),
                         "cost_ratio_optimal_K": _ratio(ev, experts["expert-optimal-K"], "mean_cost"),
                         "speed_ratio_optimal_K": _ratio(ev, experts["expert-optimal-K"], "v_x"),
                         "harmonics": ev.get("harmonics", 1 if p == "expert-optimal" else None),
                         "freq_ratio": _ratio(ev, experts["expert"], "gait_frequency"),
                         "profile_similarity": profile_similarity(ev, experts["expert"]),
                         "profile_similarity_optimal": profile_similarity(ev, experts["expert-optimal"]), "_evals": [ev]})
        for c in cells:
            if c.group != group:
                continue
            evs, results = [], []
            for s in seeds_of(cfg, c):
                d = c.dir(runs, s)
                ev, res = _load(d / "evaluation.json"), _load(d / "result.json")
                if ev is not None and res is not None:
                    evs.append(ev)
                    results.append(res)
            if not evs:
                continue
            spec = c.spec or AgentSpec(c.agent, f"ppo-{c.agent}", c.agent)
            if spec.kind == "cmaes":
                n = int(np.mean([r["evaluations"] for r in results]))
                row = {"timesteps": n, "train_minutes": float(np.mean([r["seconds"] for r in results]) / 60),
                       "steps_per_second": None,
                       "budget": f"{int(np.mean([r['generations'] for r in results]))} gen, {n:,} episodes"}
            else:
                n = int(np.mean([r["num_timesteps"] for r in results]))
                # a behaviour-cloned agent's minutes include the cloning (run.json's bc.seconds)
                bc = [((_load(c.dir(runs, s) / "run.json") or {}).get("bc") or {}).get("seconds", 0.0)
                      for s in seeds_of(cfg, c) if (c.dir(runs, s) / "result.json").exists()]
                row = {"timesteps": n,
                       "train_minutes": float(np.mean([r["total_seconds"] for r in results]) + np.mean(bc or [0.0])) / 60,
                       "steps_per_second": float(np.mean([r["num_timesteps"] / r["total_seconds"] for r in results])),
                       "budget": f"{n:,} {'strokes' if spec.mode == 'gait' else 'steps'}"}
            row = {"env": env_id, "cost": cost, "dynamics": dyn, "agent": spec.label, "seeds": len(evs), **row}
            on = [_on_target(e) for e in evs]
            row["at_target"] = float(np.mean(on))
            opt = experts["expert-optimal"]
            row["reach_optimum"] = (sum(bool(o) and (_ratio(e, opt, "mean_cost") or np.inf) <= REACH_COST
                                        for o, e in zip(on, evs)) if opt else None)
            for k in ("mean_cost", "v_x", "abs_v_y", "heading_drift", "cost_of_transport", "success_rate",
                      "gait_frequency", "positive_power", "net_power", "diverged_rate", "self_contact_rate"):
                row[k], row[f"{k}_sd"] = _ms([e.get(k) for e in evs])  # sd over seeds
            shapes = [gait_shape(e) for e in evs]
            for k in ("phase_lag_per_joint", "symmetry"):
                row[k] = _ms([s[k] for s in shapes])[0]
            for name, ref in (("", experts["expert"]), ("_matched", experts["expert-matched"]),
                              ("_optimal", experts["expert-optimal"]), ("_optimal_K", experts["expert-optimal-K"])):
                row[f"cost_ratio{name}"] = _ms([_ratio(e, ref, "mean_cost") for e in evs])[0]
                row[f"speed_ratio{name}"] = _ms([_ratio(e, ref, "v_x") for e in evs])[0]
            runs_info = [_load(c.dir(runs, s) / "run.json") or {} for s in seeds_of(cfg, c)]
            # trainings before the step was recorded all used 1 ms RK4 steps (the old default of every mode)
            row["train_rk4_step"] = max(r.get("rk4_step", 1e-3) for r in runs_info)
            row["eval_rk4_step"] = max(e.get("rk4_step") or float("nan") for e in evs)
            row["freq_ratio"] = _ms([_ratio(e, experts["expert"], "gait_frequency") for e in evs])[0]
            row["profile_similarity"] = _ms([profile_similarity(e, experts["expert"]) for e in evs])[0]
            row["profile_similarity_optimal"] = _ms([profile_similarity(e, experts["expert-optimal"]) for e in evs])[0]
            row["_evals"] = evs
            rows.append(row)
    return rows


REACH_COST = 1.10  # issue 12's bar: within 10% of the expert-optimal's cost ...
SPEED_TOLERANCE = 0.05  # ... at the target speed +-5%


def _on_target(ev: dict) -> bool:
    """Whether an evaluation's mean v_x is within 5% of the target speed."""
    v, t = ev.get("v_x"), ev.get("target_speed")
    return v is not None and t and abs(v / t - 1.0) <= SPEED_TOLERANCE


def _metrics(ev: dict) -> dict:
    out = {}
    for k in ("mean_cost", "v_x", "abs_v_y", "heading_drift", "cost_of_transport", "success_rate",
              "gait_frequency", "positive_power", "net_power", "diverged_rate", "self_contact_rate"):
        out[k], out[f"{k}_sd"] = ev.get(k), ev.get(f"{k}_sd")  # sd over episodes
    return out


def _ratio(ev, ref, key):
    if not ev or not ref or ev.get(key) is None or ref.get(key) in (None, 0):
        return None
    return float(ev[key] / ref[key])


CSV_COLS = ("env", "cost", "dynamics", "agent", "seeds", "timesteps", "budget", "train_minutes", "steps_per_second",
            "at_target", "reach_optimum",
            "mean_cost", "mean_cost_sd", "v_x", "v_x_sd", "abs_v_y", "heading_drift", "cost_of_transport",
            "success_rate", "gait_frequency", "positive_power", "net_power", "diverged_rate", "self_contact_rate",
            "cost_ratio",
            "speed_ratio", "cost_ratio_matched", "speed_ratio_matched", "cost_ratio_optimal", "speed_ratio_optimal",
            "cost_ratio_optimal_K", "speed_ratio_optimal_K", "harmonics",
            "freq_ratio", "profile_similarity", "profile_similarity_optimal",
            "phase_lag_per_joint", "symmetry", "train_rk4_step", "eval_rk4_step")


def _stale_mark(row: dict) -> str:
    """'†' when a policy was trained with another integrator step than it was evaluated with."""
    tr, ev = row.get("train_rk4_step"), row.get("eval_rk4_step")
    return "†" if tr is not None and ev is not None and np.isfinite(ev) and abs(tr - ev) > 1e-12 else ""


def _target_text(row: dict) -> str:
    """'yes' / 'NO' (an expert), or the seeds within 5% of the target speed ('2/3')."""
    if not row["seeds"]:
        return "yes" if row["at_target"] else "NO"
    return f"{round(row['at_target'] * row['seeds'])}/{row['seeds']}"


def _reach_text(row: dict) -> str:
    """Seeds at the target speed within 10% of the expert-optimal's cost ('2/3'); '–' without one."""
    return "–" if row.get("reach_optimum") is None else f"{row['reach_optimum']}/{row['seeds']}"


def _fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:{spec}}"


def write_tables(cfg: Config, rows: list[dict]) -> None:
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: v for k, v in r.items() if k != "_evals"} for r in rows]
    from swimenv.rl.evaluate import write_json_atomic

    conf = asdict(cfg)
    conf.update(out=_rel(cfg.out), runs=_rel(cfg.runs))  # records hold no machine's absolute paths
    write_json_atomic(out / "rl_vs_expert.json", {"config": conf, "rows": clean,
                                                  "generated": time.strftime("%Y-%m-%d %H:%M:%S")})
    with open(out / "rl_vs_expert.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLS, extrasaction="ignore")
        w.writeheader()
        for r in clean:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in CSV_COLS})
    unit = {"power": ("mW", 1e3), "bending_rate": ("rad²/s²", 1.0), "torque_rate": ("(µN·m)²/s²", 1e12)}
    lines = [f"# RL vs the optimal gait ({'quick' if cfg.quick else 'full'} run)", "",
             f"Seeds {list(cfg.seeds)} (an agent may have fewer: `seeds` in the CSV); PPO budget "
             f"{cfg.timesteps:,} env steps per training for Jellyfish / power, "
             f"{cfg.stage2_timesteps or cfg.timesteps:,} for the other cells (`budget` gives what each got); "
             f"{cfg.eval_episodes} evaluation "
             "episodes per policy; metrics after a 0.5 s start-up transient. Ratios are agent / expert (the "
             "paper's gait, tracked), agent / speed-matched expert, agent / expert-optimal (the least-cost one-harmonic "
             "periodic gait of that dynamics under the env's rules, tracked; `swimenv.gait.nonlinear`, '–' where the "
             "optimiser finds none) and agent / expert-optimal-K (`cost/opt-K`: the least-cost gait over K harmonics, "
             "the yardstick; its K in the CSV's `harmonics`); sd over seeds for the agents, over episodes for "
             "the experts. `±5%` = seeds (experts: the policy) within 5% of the target speed; a cost/optimal "
             "marked ‡ is of a row whose seeds mostly miss it (not a cost at the target speed); `≤1.1× opt` = "
             "seeds at the target speed within 10% of the expert-optimal's cost. `budget` = env steps (strokes "
             "on the gait interface; CMA-ES: generations and episodes). "
             "`sim` / `sim opt` = cosine similarity of the complex joint-angle profile to the expert's / the "
             "expert-optimal's; "
             "`lag` = phase lag per joint (rad, a travelling wave has a steady lag); `sym` = mirror symmetry "
             "of the amplitude profile (1 = symmetric).", "",
             "| env | cost | dynamics | agent | budget | min | mean cost | v_x (mm/s) | ±5% | success | diverged | contact | "
             "CoT | cost/expert | v/expert | cost/matched | v/matched | cost/optimal | v/optimal | cost/opt-K | ≤1.1× opt | "
             "ω (rad/s) | sim | sim opt | lag | sym | P+ (mW) |",
             "|" + "---|" * 27]
    for r in clean:
        u, s = unit.get(r["cost"], ("", 1.0))
        mc = f"{_fmt(r['mean_cost'] and r['mean_cost'] * s)} ± {_fmt(r['mean_cost_sd'] and r['mean_cost_sd'] * s, '.2g')} {u}"
        vx = f"{_fmt(r['v_x'] and 1e3 * r['v_x'], '.1f')} ± {_fmt(r['v_x_sd'] and 1e3 * r['v_x_sd'], '.1f')}"
        lines.append(
            f"| {r['env'].split('/')[-1]} | {r['cost']} | {r['dynamics']} | {r['agent']}{_stale_mark(r)} | "
            f"{r.get('budget') or '–'} | "
            f"{_fmt(r['train_minutes'], '.1f')} | {mc} | {vx} | {_target_text(r)} | {_fmt(r['success_rate'], '.2f')} | "
            f"{_fmt(r['diverged_rate'], '.2f')} | {_fmt(r.get('self_contact_rate'), '.2f')} | "
            f"{_fmt(r['cost_of_transport'])} | {_fmt(r['cost_ratio'], '.2f')} | {_fmt(r['speed_ratio'], '.2f')} | "
            f"{_fmt(r['cost_ratio_matched'], '.2f')} | {_fmt(r['speed_ratio_matched'], '.2f')} | "
            f"{_fmt(r.get('cost_ratio_optimal'), '.2f')}{'' if r['at_target'] >= 0.5 else '‡'} | "
            f"{_fmt(r.get('speed_ratio_optimal'), '.2f')} | "
            f"{_fmt(r.get('cost_ratio_optimal_K'), '.2f')} | "
            f"{_reach_text(r)} | "
            f"{_fmt(r['gait_frequency'], '.1f')} | {_fmt(r['profile_similarity'], '.2f')} | "
            f"{_fmt(r.get('profile_similarity_optimal'), '.2f')} | "
            f"{_fmt(r['phase_lag_per_joint'], '.2f')} | {_fmt(r['symmetry'], '.2f')} | "
            f"{_fmt(r['positive_power'] and 1e3 * r['positive_power'])} |")
    if any(_stale_mark(r) for r in clean):
        lines += ["", "† trained with 1 ms RK4 steps in servo mode, evaluated with 0.25 ms: the servo's fast loop "
                      "needs the shorter step (README, `benchmarks/servo_integration_study.py`); the metrics are the "
                      "policy's on the accurate dynamics, its training saw the inaccurate ones."]
    tp = [r["steps_per_second"] for r in clean if r.get("steps_per_second")]
    if tp:
        lines += ["", f"Training throughput: {np.mean(tp):.0f} env steps/s per training on average "
                      f"({cfg.parallel} trainings at once, one thread each, wall clock incl. evaluations)."]
    (out / "rl_vs_expert.md").write_text("\n".join(lines) + "\n")


def plot(cfg: Config, cells: list[Cell], rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, runs = Path(cfg.out), Path(cfg.runs)
    groups = expert_groups(cells)
    colors = {"torque": "C0", "servo": "C1", "residual": "C2", "expert": "k", "expert-matched": "0.5", "expert-optimal": "C3", "expert-optimal-K": "C7",
              "gait": "C4", "gait-paper": "C9", "gait-cmaes": "C5", "gait-cmaes-paper": "teal", "gait-cmaes-refined": "navy", "torque-td3-pink": "C6", "torque-bc": "C8",
              "servo-20ms": "tab:olive", "servo-12ms": "tab:cyan"}
    # learning curves: eval v_x, mean cost (display units) and episode reward vs env steps
    unit = {"power": (1e3, "mW"), "bending_rate": (1.0, "rad²/s²"), "torque_rate": (1e12, "(µN·m)²/s²")}
    fig, axes = plt.subplots(3, len(groups), figsize=(4.2 * len(groups), 9), squeeze=False)
    for j, g in enumerate(groups):
        ed = Cell(*g, "expert").dir(runs).parent
        cs, cu = unit.get(g[1], (1.0, ""))
        for i, (key, scale, lab) in enumerate((("v_x", 1e3, "eval v_x (mm/s)"),
                                               ("mean_cost", cs, f"eval mean {g[1]} ({cu})"),
                                               ("mean_reward", 1.0, "eval episode reward"))):
            ax = axes[i, j]
            for c in cells:
                if c.group != g:
                    continue
                for s in seeds_of(cfg, c):
                    p = c.dir(runs, s) / "eval.csv"
                    if not p.exists():
                        continue
                    with open(p) as fh:
                        rr = [r for r in csv.DictReader(fh) if r.get(key)]
                    if rr:
                        ax.plot([float(r["timesteps"]) for r in rr], [scale * float(r[key]) for r in rr], "o-",
                                ms=2, color=colors.get(c.agent, "C7"), alpha=0.8,
                                label=(c.spec.label if c.spec else c.agent) if s == seeds_of(cfg, c)[0] else None)
            for p, ls in (("expert", "--"), ("expert-matched", ":"), ("expert-optimal", "-."), ("expert-optimal-K", (0, (1, 1)))):
                ev = _load(ed / f"{p}.json")
                k = "episode_reward" if key == "mean_reward" else key
                if ev and ev.get(k) is not None:
                    ax.axhline(scale * ev[k], color=colors[p], ls=ls, label=p)
            if key == "v_x":
                ax.axhline(-100.0, color="r", lw=0.6, alpha=0.5, label="target")
            if key == "mean_reward":
                ax.set_yscale("symlog", linthresh=1e2)
            ax.set_xlabel("env steps")
            ax.set_ylabel(lab)
            ax.set_title(f"{g[0].split('/')[-1]} {g[1]} {g[2]}", fontsize=9)
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=110)
    plt.close(fig)
    # gaits: amplitude and phase along the body
    fig, axes = plt.subplots(2, len(groups), figsize=(4.2 * len(groups), 6), squeeze=False)
    for j, g in enumerate(groups):
        for r in rows:
            if (r["env"], r["cost"], r["dynamics"]) != g:
                continue
            agent = LABEL_TO_AGENT.get(r["agent"], r["agent"])
            ev = r["_evals"][0]
            if not ev.get("joint_amplitudes"):
                continue
            x = np.arange(1, len(ev["joint_amplitudes"]) + 1)
            axes[0, j].plot(x, ev["joint_amplitudes"], "o-", ms=3, color=colors.get(agent, "C3"), label=r["agent"])
            axes[1, j].plot(x, ev["joint_phases"], "o-", ms=3, color=colors.get(agent, "C3"), label=r["agent"])
        axes[0, j].set_title(f"{g[0].split('/')[-1]} {g[1]} {g[2]}", fontsize=9)
        axes[0, j].set_ylabel("joint-angle amplitude (rad)")
        axes[1, j].set_ylabel("phase (rad, rel. to largest)")
        axes[1, j].set_xlabel("joint (head to tail)")
        axes[0, j].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "gaits.png", dpi=110)
    plt.close(fig)
    # speed traces
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.4), squeeze=False)
    for j, g in enumerate(groups):
        ax = axes[0, j]
        for r in rows:
            if (r["env"], r["cost"], r["dynamics"]) != g:
                continue
            agent = LABEL_TO_AGENT.get(r["agent"], r["agent"])
            tr = r["_evals"][0].get("speed_trace")
            if tr:
                ax.plot(tr["t"], 1e3 * np.asarray(tr["vbar_x"]), color=colors.get(agent, "C3"), label=r["agent"],
                        ls="--" if agent.startswith("expert") else "-")
        ax.axhline(-100.0, color="r", lw=0.6, alpha=0.5)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("period-averaged v_x (mm/s)")
        ax.set_title(f"{g[0].split('/')[-1]} {g[1]} {g[2]}", fontsize=9)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "speed_traces.png", dpi=110)
    plt.close(fig)
    plot_rl_curves(cfg, cells)


def plot_rl_curves(cfg: Config, cells: list[Cell]) -> Path | None:
    """The from-scratch RL agents' learning curves (issue 20 item 3): speed and cost over the K = 1 optimum's
    against env steps, one line per seed, for every cell with such an agent; the optimum (K = 1 and best K)
    and the target as lines. Written to ``<out>/rl_learning_curves.png``; None when no curve exists."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, runs = Path(cfg.out), Path(cfg.runs)
    rl = [c for c in cells if c.spec is not None and c.spec.family == "rl" and c.spec.kind == "train"]
    groups = [g for g in expert_groups(rl) if g[2] == "nonlinear"]
    if not groups:
        return None
    fig, axes = plt.subplots(2, len(groups), figsize=(4.4 * len(groups), 6.4), squeeze=False)
    drew = False
    for j, g in enumerate(groups):
        ed = Cell(*g, "expert").dir(runs).parent
        opt = _load(ed / "expert-optimal.json") or {}
        optk = _load(ed / "expert-optimal-K.json") or {}
        c_ref = opt.get("mean_cost")
        ax_v, ax_c = axes[0, j], axes[1, j]
        for k, c in enumerate(x for x in rl if x.group == g):
            color = f"C{k % 10}"
            for s in seeds_of(cfg, c):
                p = c.dir(runs, s) / "eval.csv"
                if not p.exists():
                    continue
                with open(p) as fh:
                    rr = [r for r in csv.DictReader(fh) if r.get("v_x") and r.get("mean_cost")]
                if not rr:
                    continue
                steps = [float(r["timesteps"]) / 1e6 for r in rr]
                lab = c.spec.label if s == seeds_of(cfg, c)[0] else None
                ax_v.plot(steps, [1e3 * float(r["v_x"]) for r in rr], "-", lw=1, color=color, alpha=0.8, label=lab)
                if c_ref:
                    ax_c.plot(steps, [float(r["mean_cost"]) / c_ref for r in rr], "-", lw=1, color=color, alpha=0.8,
                              label=lab)
                drew = True
        ax_v.axhline(-100.0, color="r", lw=0.8, ls="--", label="target −100 mm/s")
        ax_v.axhspan(-105.0, -95.0, color="r", alpha=0.08)
        if c_ref:
            ax_c.axhline(1.0, color="k", lw=0.8, ls="-.", label="K = 1 optimum")
            ax_c.axhline(1.1, color="k", lw=0.6, ls=":", label="1.1 × (the goal)")
            if optk.get("mean_cost") and optk.get("harmonics", 1) > 1:
                ax_c.axhline(optk["mean_cost"] / c_ref, color="C7", lw=0.8, ls="--",
                             label=f"best-K optimum (K = {optk['harmonics']})")
            ax_c.set_yscale("log")
        ax_v.set_title(f"{g[0].split('/')[-1]} {g[1]} {g[2]}", fontsize=9)
        ax_v.set_ylabel("eval v_x (mm/s)")
        ax_c.set_ylabel("eval cost / K = 1 optimum")
        ax_c.set_xlabel("env steps (M)")
        for ax in (ax_v, ax_c):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    if not drew:
        plt.close(fig)
        return None
    fig.suptitle("RL from scratch: the training's own evaluations (deterministic, 4 episodes), one line per seed",
                 fontsize=9)
    fig.tight_layout()
    path = out / "rl_learning_curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
