"""How close does model-free RL (PPO) get to the globally optimal gait? (issue 5, item 4)

Single file, CleanRL style: one :class:`Config`, every setting a command-line flag.

    python experiments/rl_vs_expert.py --quick       # < 10 min on 2 cores (README / CI smoke),
                                                     # a status line at least every 8 s
    python experiments/rl_vs_expert.py               # the full run (resumable; see below)
    python experiments/rl_vs_expert.py --report-only # tables and plots from what is finished

Cells (each over ``seeds``, against the expert, the speed-matched expert and the expert-optimal):

* ``swimenv/Jellyfish-v0``, cost ``power``: the agents of ``agents`` (:data:`SPECS`) on
  ``bilinear`` and ``nonlinear`` dynamics: the three PPO agents (``torque``, ``servo``,
  ``residual``) and issue 12's: PPO on the per-stroke gait interface (from no stroke, and from
  the paper's gait), CMA-ES on it (from no stroke on 2 s episodes; that search refined on 6 s
  episodes; from the paper's gait), TD3 with pink noise on joint torques, and PPO fine-tuning a
  behaviour clone of the expert-optimal (nonlinear only). Each has its own budget field and may
  have its own seeds; a quick run keeps the three PPO agents;
* ``bending_rate`` and ``torque_rate`` on Jellyfish, and ``power`` on ``swimenv/Leech-v0``: the best
  agent of the Jellyfish / power / nonlinear cell (highest success rate, then lowest mean cost;
  ``--best-agent`` fixes it instead), nonlinear dynamics. Cells of another agent that an earlier
  sitting trained there stay in the table as extra rows (with the steps they got).

Every training is ``swimenv.rl.train.train`` into ``runs/<env>/<cost>/<dynamics>/<mode>/seed<k>``
followed by an evaluation (``evaluation.json``); experts are evaluated once per
(env, cost, dynamics). Every job is a Ray task with ``num_cpus=1`` (:class:`swimenv.rl.grid.RayScheduler`)
running this script's ``--_job`` mode in a process of its own with one thread: by default on an
embedded local Ray instance with ``parallel`` CPUs (at most that many jobs at once); with
``--address auto`` (a cluster started with ``ray start``) or ``--address ray://HOST:PORT`` on a Ray
cluster, whose nodes must see this checkout and the ``runs`` / ``out`` folders at the same paths (a
shared file system): the jobs write their run folders there and the table is rebuilt from them.
**Resumable cell by cell**: a cell with its ``evaluation.json`` is skipped, an interrupted
training resumes from its last checkpoint (kill the script at any time and start it again). An
evaluation measured with another integrator step than the env's current default (``rk4_step``)
is redone, without retraining.

Outputs in ``out`` (``experiments/results``, or for ``--quick`` the untracked
``experiments/results/quick-latest``, so that a quick run overwrites no committed file; the
committed ``experiments/results/quick`` is an example of its output, made with
``--quick --out experiments/results/quick``):
``rl_vs_expert.json`` / ``.csv`` / ``.md`` (the table), ``learning_curves.png`` (eval v_x and mean
cost vs steps, the experts' levels as lines), ``gaits.png`` (amplitude and phase of the joint
angles along the body, learned vs expert, like the paper's Fig. 3), ``speed_traces.png``
(period-averaged v_x(t) of one evaluation episode).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
JELLY, LEECH = "swimenv/Jellyfish-v0", "swimenv/Leech-v0"
AGENTS = ("torque", "servo", "residual")  # the PPO agents of every stage (the stage-2 agent is one of them)
# the reference rows of every cell: the paper's gait tracked, amplitude-matched, and the least-cost
# periodic gait of the cell's dynamics under the env's rules (issue 10)
EXPERTS = ("expert", "expert-matched", "expert-optimal")


@dataclass(frozen=True)
class AgentSpec:
    """One kind of agent of the study: its run folder name, how it is trained, and where.

    :param name: the run folder (``runs/<env>/<cost>/<dynamics>/<name>/seed<k>``).
    :param label: the table's row name.
    :param mode: the training mode (``swimenv train --mode``).
    :param algo, noise: ``--algo`` / ``--noise``.
    :param demos: bootstrapped from the expert-optimal's demonstrations (``--init-from-demos``).
    :param kind: ``train`` (an RL training) or ``cmaes`` (a black-box gait search, no gradient).
    :param budget: the Config field holding its budget (env steps; generations for ``cmaes``).
    :param dynamics: the dynamics it is trained on.
    """

    name: str
    label: str
    mode: str
    algo: str = "ppo"
    noise: str = "white"
    demos: bool = False
    kind: str = "train"
    budget: str = "timesteps"
    dynamics: tuple[str, ...] = ("bilinear", "nonlinear")
    env: tuple = ()
    """extra env kwargs as (name, value) pairs"""
    popsize: int = 24
    sigma0: float = 0.2
    """CMA-ES's population and initial step size (``cmaes`` only)"""
    seeds: tuple[int, ...] | None = None
    """its seeds (None: the Config's)"""
    seeds_bilinear: tuple[int, ...] | None = None
    """its seeds on the bilinear body (None: ``seeds``)"""
    hyper: tuple = ()
    """hyperparameter overrides as (name, value) pairs (``swimenv train --hyper``)"""
    x0_from: str = ""
    """``cmaes``: start at the best action of this agent's search of the same seed (a two-stage search)"""


SPECS = {s.name: s for s in (
    AgentSpec("torque", "ppo-torque", "torque"),
    # retrained on the corrected 0.25 ms servo step under the self-contact rule (issue 12); the agents of
    # the 1 ms step are kept in runs/.../servo-1ms (their rows in the git history)
    AgentSpec("servo", "ppo-servo", "servo", budget="servo_timesteps"),
    AgentSpec("residual", "ppo-residual", "residual"),
    # issue 12: the per-stroke gait interface (PPO, and CMA-ES on one constant gait action), an
    # off-policy agent with pink noise on joint torques, PPO bootstrapped by behaviour cloning
    AgentSpec("gait", "ppo-gait", "gait", budget="gait_timesteps", seeds=(0,)),  # screened: learns nothing
    # its actions relative to the paper's gait (gait_center="paper"): the initial policy is the
    # bilinear model's optimum, -70 mm/s on the nonlinear body, not that body's optimum
    AgentSpec("gait-paper", "ppo-gait (from paper)", "gait", budget="gait_timesteps", dynamics=("nonlinear",),
              env=(("gait_center", "paper"),), seeds=(0,)),  # screened: degrades the paper's gait
    # the searches of experiments/gait_interface.py (the same folders): from no stroke on 2 s episodes
    # (the env's default), and from the paper's gait on 6 s episodes (why 6 s: that script)
    AgentSpec("gait-cmaes", "cmaes-gait", "gait", algo="cmaes", kind="cmaes", budget="cmaes_generations",
              popsize=32, sigma0=0.2, seeds_bilinear=(0,)),  # 20-29 min per search; no yardstick on bilinear
    # stage 2 of a two-stage search: the 2 s search's best action refined on 6 s episodes
    AgentSpec("gait-cmaes-refined", "cmaes-gait (2 s, then 6 s)", "gait", algo="cmaes", kind="cmaes",
              budget="cmaes_refine_generations", dynamics=("nonlinear",), popsize=24, sigma0=0.01,
              env=(("episode_seconds", 6.0),), x0_from="gait-cmaes"),
    AgentSpec("gait-cmaes-paper", "cmaes-gait (from paper)", "gait", algo="cmaes", kind="cmaes",
              budget="cmaes_paper_generations", dynamics=("nonlinear",), popsize=24, sigma0=0.05, seeds=(0,),
              env=(("episode_seconds", 6.0), ("gait_center", "paper"))),  # 27 min: stays at 1.76x (one seed)
    # the best of SAC / TD3 / TQC with pink noise in a 150k-step screening (experiments/runs/screening)
    AgentSpec("torque-td3-pink", "td3-pink-torque", "torque", algo="td3", noise="pink", budget="offpolicy_timesteps"),
    # the entry's learning rate undoes the clone (action sd 0.007) within 16k steps: 5e-6 and a KL stop
    AgentSpec("torque-bc", "bc+ppo-torque", "torque", demos=True, budget="bc_timesteps", dynamics=("nonlinear",),
              hyper=(("learning_rate", 5e-6), ("target_kl", 0.02))),
)}
NEW_AGENTS = ("gait", "gait-paper", "gait-cmaes", "gait-cmaes-refined", "gait-cmaes-paper", "torque-td3-pink",
              "torque-bc")
LABEL_TO_AGENT = {s.label: s.name for s in SPECS.values()}


@dataclass
class Config:
    """All settings of the experiment (each is a ``--flag``)."""

    quick: bool = False
    """small budget, one seed: a < 10 min smoke run into results/quick-latest (untracked)"""
    seeds: tuple[int, ...] = (0, 1, 2)
    timesteps: int = 2_000_000
    """env steps per training of the Jellyfish / power cells (the three agents)"""
    servo_timesteps: int = 1_000_000
    """env steps per training of the servo agents of Jellyfish / power (retrained on the 0.25 ms step)"""
    stage2_timesteps: int = 1_000_000
    """env steps per training of the bending_rate / torque_rate / Leech cells (0: ``timesteps``)"""
    eval_freq: int = 50_000
    """learning-curve evaluation every N steps"""
    eval_episodes_curve: int = 4
    save_freq: int = 50_000
    eval_episodes: int = 8
    """final evaluation episodes per agent / expert (seeds 1000..)"""
    n_envs: int = 0
    """bodies per training batch (0: the baselines/ppo.yml entry's)"""
    parallel: int = 2
    """CPUs of the embedded local Ray instance: jobs at once (one thread each)"""
    address: str = ""
    """Ray cluster to run the jobs on: empty (an embedded local instance), auto, or ray://HOST:PORT"""
    best_agent: str = "auto"
    """agent for the bending_rate / torque_rate / Leech cells: auto | torque | servo | residual"""
    out: str = str(HERE / "results")
    runs: str = str(HERE / "runs")
    report_only: bool = False
    """only build the table and plots from finished cells"""
    config: str = ""
    """hyperparameter YAML (default baselines/<algo>.yml)"""
    agents: tuple[str, ...] = AGENTS + NEW_AGENTS
    """agents of the Jellyfish / power cells (names of SPECS)"""
    gait_timesteps: int = 30_000
    """decisions (strokes) per training of the gait-interface PPO agents (~5 min each)"""
    cmaes_generations: int = 300
    """generations of 32 episodes of 2 s per CMA-ES gait search from no stroke (seed 0 got 600 earlier)"""
    cmaes_refine_generations: int = 60
    """generations of 24 episodes of 6 s refining it (sigma0 0.01)"""
    cmaes_paper_generations: int = 100
    """generations of 24 episodes of 6 s per CMA-ES search from the paper's gait (gait_center="paper")"""
    offpolicy_timesteps: int = 150_000
    """env steps per training of the off-policy torque agent"""
    bc_timesteps: int = 300_000
    """env steps of PPO fine-tuning after behaviour cloning"""
    stage2_agents: tuple[str, ...] = ("gait-cmaes",)
    """agents also run on the bending_rate / torque_rate / Leech cells (beside the best PPO agent)"""
    stage2_seeds: tuple[int, ...] = (0,)
    """their seeds there"""
    demos_episodes: int = 32
    """expert-optimal episodes recorded for behaviour cloning"""

    def finalize(self) -> Config:
        if self.quick:
            self.agents = tuple(a for a in self.agents if a in AGENTS)  # the new agents' budgets do not fit 10 min
            self.seeds = (0,)
            self.timesteps = min(self.timesteps, 60_000)
            self.stage2_timesteps = min(self.stage2_timesteps or self.timesteps, 60_000)
            self.eval_freq = min(self.eval_freq, 20_000)
            self.save_freq = min(self.save_freq, 20_000)
            self.eval_episodes = min(self.eval_episodes, 4)
            self.eval_episodes_curve = min(self.eval_episodes_curve, 2)
            if self.out == str(HERE / "results"):  # untracked: the committed results/quick/ stays as the example
                self.out = str(HERE / "results" / "quick-latest")
            if self.runs == str(HERE / "runs"):
                self.runs = str(HERE / "runs" / "quick")
        return self


def parse_args(argv=None) -> Config:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Config):
        name = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(name, action="store_true")
        elif "tuple" in str(f.type):
            p.add_argument(name, type=int if "int" in str(f.type) else str, nargs="+", default=list(f.default))
        else:
            typ = int if f.type in ("int", int) else str
            p.add_argument(name, type=typ, default=f.default)
    p.add_argument("--_job", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a._job:
        run_job(json.loads(a._job))
        sys.exit(0)
    cfg = Config(**{f.name: (tuple(getattr(a, f.name)) if "tuple" in str(f.type) else getattr(a, f.name))
                    for f in fields(Config)})
    bad = [x for x in cfg.agents + cfg.stage2_agents if x not in SPECS]
    if bad:
        p.error(f"--agents: unknown {', '.join(bad)} (known: {', '.join(SPECS)})")
    return cfg.finalize()


# ---------------------------------------------------------------------------- cells and jobs
@dataclass(frozen=True)
class Cell:
    env_id: str
    cost: str
    dynamics: str
    agent: str  # a name of SPECS | expert | expert-matched | expert-optimal

    @property
    def group(self) -> tuple[str, str, str]:
        return (self.env_id, self.cost, self.dynamics)

    @property
    def spec(self) -> AgentSpec | None:
        return SPECS.get(self.agent)

    def dir(self, runs: Path, seed: int | None = None) -> Path:
        env = self.env_id.split("/")[-1]
        if self.spec is not None and self.spec.kind == "cmaes":  # shared with experiments/gait_interface.py
            kw = dict(self.spec.env)
            eps, center = float(kw.get("episode_seconds", 2.0)), kw.get("gait_center", "zero")
            sub = (self.dynamics if eps == 2.0 else f"{self.dynamics}-{eps:g}s") + ("" if center == "zero" else f"-{center}")
            d = runs / "gait-cmaes" / env / self.cost / (sub + ("-refined" if self.spec.x0_from else ""))
        else:
            d = runs / env / self.cost / self.dynamics / self.agent
        return d / f"seed{seed}" if seed is not None else d


def stage1(agents=AGENTS) -> list[Cell]:
    return [Cell(JELLY, "power", dyn, a) for dyn in ("bilinear", "nonlinear") for a in agents
            if dyn in SPECS[a].dynamics]


def stage2(best: str) -> list[Cell]:
    return [Cell(JELLY, "bending_rate", "nonlinear", best), Cell(JELLY, "torque_rate", "nonlinear", best),
            Cell(LEECH, "power", "nonlinear", best)]


def stage2_extra(cfg: Config) -> list[Cell]:
    """The other costs and the Leech for ``stage2_agents`` (the agent that reached the optimum without
    the expert on Jellyfish power: CMA-ES on the gait interface), on ``stage2_seeds``."""
    if cfg.quick:
        return []
    return [Cell(c.env_id, c.cost, c.dynamics, a) for a in cfg.stage2_agents for c in stage2(a)]


def budget(cfg: Config, cell: Cell) -> int:
    """The budget of ``cell``: its agent's Config field (``timesteps`` for the PPO agents) on
    Jellyfish / power, else ``stage2_timesteps``; quick runs cap every budget."""
    if cell.env_id == JELLY and cell.cost == "power" or (cell.spec is not None and cell.spec.kind == "cmaes"):
        n = getattr(cfg, cell.spec.budget) if cell.spec is not None else cfg.timesteps
        return min(n, cfg.timesteps) if cfg.quick and cell.spec.kind == "train" else n
    return cfg.stage2_timesteps or cfg.timesteps


def seeds_of(cfg: Config, cell: Cell) -> tuple[int, ...]:
    """The seeds of a cell: the Config's, or those of its agent's spec among them."""
    sp = cell.spec
    if sp is not None and not (cell.env_id == JELLY and cell.cost == "power") and cell.agent not in AGENTS:
        return tuple(s for s in cfg.stage2_seeds if s in cfg.seeds)  # stage2_extra
    own = None if sp is None else (sp.seeds_bilinear if cell.dynamics == "bilinear" and sp.seeds_bilinear is not None
                                   else sp.seeds)
    return tuple(cfg.seeds) if own is None else tuple(s for s in own if s in cfg.seeds)


def demos_dir(cfg: Config, cell: Cell) -> Path:
    """The Minari datasets folder of the expert demonstrations (one dataset id per cell)."""
    return Path(cfg.runs) / "demos"


def bc_env_kwargs(job: dict) -> dict:
    """The env kwargs a behaviour-cloned agent records and trains with: a phase clock at the optimal
    expert's gait frequency (its torque law depends on the stroke's phase; swimenv.rl.bc)."""
    from swimenv.rl.bc import expert_clock

    return {"phase_clock": expert_clock(job["env_id"], cost=job["cost"], dynamics=job["dynamics"])}


def ensure_demos(job: dict) -> dict:
    """The ``train`` kwargs of a behaviour-cloned agent: its demonstrations (recorded here, once,
    when the folder lacks them: ``demos_episodes`` expert-optimal episodes) and their dataset id."""
    from swimenv.rl.demos import default_dataset_id, record_demos

    d = Path(job["demos"])
    did = default_dataset_id(job["env_id"], job["cost"], job["dynamics"], "torque", "optimal")
    if not (d / did).is_dir():
        print(f"{_label(job)} recording {job['demos_episodes']} expert-optimal episodes into {_rel(d)}", flush=True)
        record_demos(job["env_id"], job["demos_episodes"], d, gait="optimal", seed=0, dataset_id=did,
                     env_kwargs={"cost": job["cost"], "dynamics": job["dynamics"], "action_mode": "torque",
                                 **job["env_kwargs"]})
    return {"init_from_demos": str(d), "demos_dataset": did}


def expert_groups(cells: list[Cell]) -> list[tuple[str, str, str]]:
    seen = []
    for c in cells:
        if c.group not in seen:
            seen.append(c.group)
    return seen


def _trace_summary(tr: dict, dt: float, period: float, points: int = 400) -> dict:
    """Period-averaged v_x(t) of one episode, downsampled (for the speed-trace plot); a gait-mode
    trace is already one mean per stroke."""
    v = np.asarray(tr["v_x"], dtype=float)
    if tr.get("steps") is not None:
        t = np.cumsum(np.asarray(tr["steps"], dtype=float)) * dt
        return {"t": t.tolist(), "vbar_x": v.tolist()}
    w = max(1, int(round(period / dt)))
    if len(v) >= w:
        c = np.cumsum(np.concatenate([[0.0], v]))
        vbar = (c[w:] - c[:-w]) / w
        t = (np.arange(len(vbar)) + w) * dt
    else:
        vbar, t = v, (np.arange(len(v)) + 1) * dt
    idx = np.unique(np.linspace(0, len(vbar) - 1, min(points, len(vbar))).astype(int)) if len(vbar) else []
    return {"t": [float(t[i]) for i in idx], "vbar_x": [float(vbar[i]) for i in idx]}


def _rel(path) -> str:
    """A path as recorded: relative to the repository root (relative paths only in records)."""
    return os.path.relpath(Path(path).resolve(), REPO)


def evaluate_to(path: Path, policy: str, env_id: str, env_overrides: dict, episodes: int) -> dict:
    from swimenv.rl.evaluate import evaluate_policy_spec, write_json_atomic

    res = evaluate_policy_spec(policy, env_id, episodes=episodes, seed=1000, env_overrides=env_overrides,
                               return_traces=True)
    traces = res.pop("traces")
    res["policy"] = _rel(policy) if policy not in EXPERTS else policy
    period = 2 * math.pi / res["expert_reference"]["gait_omega"]
    res["speed_trace"] = _trace_summary(traces[0], res["control_dt"], period)
    write_json_atomic(path, res)
    return res


def run_job(job: dict) -> None:
    """One subprocess: a training followed by its evaluation, or an expert evaluation."""
    import torch

    torch.set_num_threads(1)
    kind = job["kind"]
    if kind == "expert":
        from swimenv.gait.lemma import GaitError

        d = Path(job["dir"])
        failed = False
        for pol in EXPERTS:
            p = d / f"{pol}.json"
            if not evaluation_current(p):
                t0 = time.perf_counter()
                try:
                    evaluate_to(p, pol, job["env_id"], {"cost": job["cost"], "dynamics": job["dynamics"]},
                                job["episodes"])
                except GaitError as exc:  # no optimum under the env's rules (e.g. bilinear): recorded, not retried
                    from swimenv.envs.core import SwimmerConfig
                    from swimenv.rl.evaluate import write_json_atomic

                    kw = {"cost": job["cost"], "dynamics": job["dynamics"]}
                    write_json_atomic(p, {"policy": pol, "unavailable": f"{type(exc).__name__}: {exc}",
                                          "env_kwargs": kw, "rk4_step": SwimmerConfig.rk4_step_of(kw)})
                    print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol}: no such gait "
                          f"({type(exc).__name__}: {exc})", flush=True)
                    continue
                except Exception as exc:  # noqa: BLE001 - report, keep the other expert, retry on rerun
                    failed = True
                    print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol} failed: "
                          f"{type(exc).__name__}: {exc}", flush=True)
                    continue
                print(f"[{job['env_id']} {job['cost']} {job['dynamics']}] {pol} evaluated in "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
        if failed:
            sys.exit(1)
        return
    d = Path(job["dir"])
    if kind == "evaluate":
        t0 = time.perf_counter()
        evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])
        print(f"{_label(job)} re-evaluated "
              f"in {time.perf_counter() - t0:.0f} s", flush=True)
        return
    if kind == "cmaes":  # a black-box gait search (resumable through its es.pkl), then its evaluation
        from swimenv.rl.blackbox import cmaes_gait_search

        x0 = json.loads(Path(job["x0_from"]).read_text())["best_action"] if job.get("x0_from") else None
        res = cmaes_gait_search(job["env_id"], env_kwargs=job["env_kwargs"], generations=job["timesteps"],
                                popsize=job["popsize"], sigma0=job["sigma0"], seed=job["seed"], out=d, x0=x0,
                                eval_episodes=job["eval_episodes_curve"],
                                log=lambda m: print(f"{PROGRESS} {m.split()[1].split('/')[0]} {job['timesteps']}"
                                                    if m.startswith("generation") else f"{_label(job)} {m}", flush=True))
        print(f"{_label(job)} searched {res.generations} generations in {res.seconds / 60:.1f} min", flush=True)
        evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])
        return
    from swimenv.rl.train import TrainingInterrupted, train

    def progress(steps: int, total: int) -> None:  # read by the scheduler's heartbeat
        print(f"{PROGRESS} {steps} {total}", flush=True)

    extra = {}  # the new agents' options (only when set: the PPO agents' calls are as before)
    if job.get("algo", "ppo") != "ppo":
        extra["algo"] = job["algo"]
    if job.get("noise", "white") != "white":
        extra["noise"] = job["noise"]
    if job.get("demos"):
        job["env_kwargs"] = {**job.get("env_kwargs", {}), **bc_env_kwargs(job)}
        extra.update(ensure_demos(job))
    try:
        res = train(job["env_id"], mode=job["mode"], cost=job["cost"], dynamics=job["dynamics"],
                    timesteps=job["timesteps"], seed=job["seed"], out=d, resume=True,
                    n_envs=job["n_envs"] or None, config=job["config"] or None, eval_freq=job["eval_freq"],
                    save_freq=job["save_freq"], n_eval_episodes=job["eval_episodes_curve"], progress_bar=False,
                    progress=progress, env_overrides=job.get("env_kwargs") or None,
                    hyper_overrides=job.get("hyper") or None, **extra)
    except TrainingInterrupted as exc:  # Ctrl-C / SIGTERM: checkpointed at the end of the rollout
        print(f"{_label(job)} {exc}", flush=True)
        sys.exit(128 + exc.signum)
    print(f"{_label(job)} trained "
          f"{res.num_timesteps} steps in {res.total_seconds / 60:.1f} min ({res.steps_per_second:.0f} steps/s "
          f"this session)", flush=True)
    evaluate_to(d / "evaluation.json", str(d), None, {}, job["episodes"])


def evaluation_current(path: Path) -> bool:
    """Whether the evaluation in ``path`` exists, was measured with the integrator step the env
    uses today for its action mode (the servo's default RK4 step went from 1 ms to 0.25 ms; older
    evaluations carry no ``rk4_step``), and under today's rules (evaluations from before the
    self-contact rule carry no ``self_contact_rate``). Stale ones are redone, without retraining."""
    from swimenv.envs.core import SwimmerConfig

    ev = _load(path)
    if not ev or ev.get("rk4_step") is None:
        return False
    if "unavailable" not in ev and "self_contact_rate" not in ev:
        return False
    h = SwimmerConfig.rk4_step_of(ev.get("env_kwargs") or {})
    return abs(ev["rk4_step"] - h) <= 1e-9 * h


def trained(cfg: Config, cell: Cell, seed: int) -> bool:
    res = _load(cell.dir(Path(cfg.runs), seed) / "result.json")
    if res is None:
        return False
    done = res.get("generations") if cell.spec is not None and cell.spec.kind == "cmaes" else res.get("num_timesteps")
    return done is not None and done >= budget(cfg, cell)


def cell_done(cfg: Config, cell: Cell, seed: int) -> bool:
    return trained(cfg, cell, seed) and evaluation_current(cell.dir(Path(cfg.runs), seed) / "evaluation.json")


def expert_done(cfg: Config, group) -> bool:
    d = Cell(*group, "expert").dir(Path(cfg.runs)).parent
    return all(evaluation_current(d / f"{p}.json") for p in EXPERTS)


def evaluate_job(cfg: Config, cell: Cell, seed: int) -> dict:
    """Re-evaluate a trained policy (its evaluation is missing or stale), no training."""
    return {"kind": "evaluate", "dir": str(cell.dir(Path(cfg.runs), seed)), "env_id": cell.env_id,
            "cost": cell.cost, "dynamics": cell.dynamics, "mode": cell.agent, "seed": seed,
            "episodes": cfg.eval_episodes}


def job_for(cfg: Config, cell: Cell, seed: int) -> dict | None:
    """What a (cell, seed) still needs: None, an evaluation only, or a training (then an evaluation)."""
    if cell_done(cfg, cell, seed):
        return None
    return evaluate_job(cfg, cell, seed) if trained(cfg, cell, seed) else train_job(cfg, cell, seed)


def train_job(cfg: Config, cell: Cell, seed: int) -> dict:
    spec = cell.spec
    # a gait-interface step is a stroke (~0.2 s, 200 torque steps): its curve is sampled 10x as often
    every = 10 if spec.mode == "gait" else 1
    job = {"kind": spec.kind, "dir": str(cell.dir(Path(cfg.runs), seed)), "env_id": cell.env_id, "cost": cell.cost,
           "dynamics": cell.dynamics, "mode": spec.mode, "agent": spec.name, "algo": spec.algo, "noise": spec.noise,
           "seed": seed, "timesteps": budget(cfg, cell), "n_envs": cfg.n_envs if spec.algo == "ppo" else 0,
           "config": cfg.config if spec.algo == "ppo" else "", "eval_freq": max(1, cfg.eval_freq // every),
           "save_freq": max(1, cfg.save_freq // every), "eval_episodes_curve": cfg.eval_episodes_curve,
           "episodes": cfg.eval_episodes, "demos": str(demos_dir(cfg, cell)) if spec.demos else "",
           "demos_episodes": cfg.demos_episodes, "env_kwargs": dict(spec.env), "hyper": dict(spec.hyper)}
    if spec.kind == "cmaes":
        # the same kwargs as experiments/gait_interface.py's 6 s searches (they share the folders)
        job.update(env_kwargs={"cost": cell.cost, "dynamics": cell.dynamics, **dict(spec.env)}, popsize=spec.popsize,
                   sigma0=spec.sigma0, x0_from=str(Cell(cell.env_id, cell.cost, cell.dynamics, spec.x0_from).dir(
                       Path(cfg.runs), seed) / "result.json") if spec.x0_from else "")
    return job


def expert_job(cfg: Config, group) -> dict:
    env_id, cost, dyn = group
    return {"kind": "expert", "dir": str(Cell(*group, "expert").dir(Path(cfg.runs)).parent), "env_id": env_id,
            "cost": cost, "dynamics": dyn, "episodes": cfg.eval_episodes}


PROGRESS = "@progress"  # a training job's progress lines on its stdout: "@progress <steps> <total>"
HEARTBEAT_SECONDS = 8.0  # a status line at least this often while jobs run


def _label(job: dict) -> str:
    parts = [job["env_id"].split("/")[-1], job["cost"], job["dynamics"]]
    if job["kind"] != "expert":
        parts += [job.get("agent", job["mode"]), f"seed {job['seed']}"]
    return "[" + " ".join(parts) + "]"


# ---------------------------------------------------------------------------- results
def _load(p: Path):
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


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
                              ("_optimal", experts["expert-optimal"])):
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
             "paper's gait, tracked), agent / speed-matched expert and agent / expert-optimal (the least-cost periodic "
             "gait of that dynamics under the env's rules, tracked; `swimenv.gait.nonlinear`, '–' where the "
             "optimiser finds none); sd over seeds for the agents, over episodes for "
             "the experts. `±5%` = seeds (experts: the policy) within 5% of the target speed; a cost/optimal "
             "marked ‡ is of a row whose seeds mostly miss it (not a cost at the target speed); `≤1.1× opt` = "
             "seeds at the target speed within 10% of the expert-optimal's cost. `budget` = env steps (strokes "
             "on the gait interface; CMA-ES: generations and episodes). "
             "`sim` / `sim opt` = cosine similarity of the complex joint-angle profile to the expert's / the "
             "expert-optimal's; "
             "`lag` = phase lag per joint (rad, a travelling wave has a steady lag); `sym` = mirror symmetry "
             "of the amplitude profile (1 = symmetric).", "",
             "| env | cost | dynamics | agent | budget | min | mean cost | v_x (mm/s) | ±5% | success | diverged | contact | "
             "CoT | cost/expert | v/expert | cost/matched | v/matched | cost/optimal | v/optimal | ≤1.1× opt | ω (rad/s) | "
             "sim | sim opt | lag | sym | P+ (mW) |",
             "|" + "---|" * 26]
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
    colors = {"torque": "C0", "servo": "C1", "residual": "C2", "expert": "k", "expert-matched": "0.5", "expert-optimal": "C3",
              "gait": "C4", "gait-paper": "C9", "gait-cmaes": "C5", "gait-cmaes-paper": "teal", "gait-cmaes-refined": "navy", "torque-td3-pink": "C6", "torque-bc": "C8"}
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
            for p, ls in (("expert", "--"), ("expert-matched", ":"), ("expert-optimal", "-.")):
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


def choose_best(cfg: Config) -> str | None:
    """The best agent of Jellyfish / power / nonlinear (None until all its seeds are done)."""
    if cfg.best_agent != "auto":
        return cfg.best_agent
    runs = Path(cfg.runs)
    scores = {}
    for a in AGENTS:
        c = Cell(JELLY, "power", "nonlinear", a)
        if not all(cell_done(cfg, c, s) for s in seeds_of(cfg, c)):
            return None
        evs = [_load(c.dir(runs, s) / "evaluation.json") for s in seeds_of(cfg, c)]
        succ = np.mean([e.get("success_rate") or 0.0 for e in evs])
        speed_err = np.mean([abs((e.get("v_x") or 0.0) / e.get("target_speed", -0.1) - 1) for e in evs])
        cost = np.mean([e.get("mean_cost") if e.get("mean_cost") is not None else np.inf for e in evs])
        scores[a] = (-succ, round(speed_err, 2), cost)
    return min(scores, key=scores.get)


def earlier_cells(cfg: Config, best: str) -> list[Cell]:
    """Stage-2 cells of agents other than ``best`` that an earlier sitting trained (kept as extra
    table rows, with the steps they got, so that a change of the best agent loses no result)."""
    runs = Path(cfg.runs)
    return [Cell(c.env_id, c.cost, c.dynamics, a) for c in stage2(best) for a in AGENTS
            if a != best and any((Cell(c.env_id, c.cost, c.dynamics, a).dir(runs, s) / "evaluation.json").exists()
                                 for s in seeds_of(cfg, c))]


def main(argv=None) -> int:
    cfg = parse_args(argv)
    runs, out = Path(cfg.runs), Path(cfg.out)
    runs.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    s1 = stage1(cfg.agents)
    if not cfg.report_only:
        from swimenv.rl.grid import RayScheduler

        sched = RayScheduler(str(Path(__file__).resolve()), cwd=str(REPO), address=cfg.address or None,
                             num_cpus=cfg.parallel, label=_label, heartbeat=HEARTBEAT_SECONDS, progress_prefix=PROGRESS)
        for g in expert_groups(s1 + stage2("servo")):  # (stage2_extra shares these groups)
            if not expert_done(cfg, g):
                sched.submit(expert_job(cfg, g))
        deferred = []  # two-stage searches wait for their first stage
        for c in s1:
            for s in seeds_of(cfg, c):
                if (job := job_for(cfg, c, s)) is not None:
                    if c.spec.x0_from and not trained(cfg, Cell(*c.group, c.spec.x0_from), s):
                        deferred.append((c, s))
                    else:
                        sched.submit(job)
        # stage 2 needs the best agent of the Jellyfish/power/nonlinear cells
        best = choose_best(cfg)
        while best is None:
            sched.poll()
            if not sched.running:
                best = choose_best(cfg) or "servo"
                break
            time.sleep(1.0)
            best = choose_best(cfg)
        print(f"best agent for the other costs / Leech: ppo-{best}", flush=True)
        for c in stage2(best) + stage2_extra(cfg):
            for s in seeds_of(cfg, c):
                if (job := job_for(cfg, c, s)) is not None:
                    sched.submit(job)
        for c in earlier_cells(cfg, best):  # kept as they are; only their evaluation is refreshed
            for s in seeds_of(cfg, c):
                d = c.dir(runs, s)
                if (d / "result.json").exists() and not evaluation_current(d / "evaluation.json"):
                    sched.submit(evaluate_job(cfg, c, s))
        sched.wait()
        if deferred:
            for c, s in deferred:
                if trained(cfg, Cell(*c.group, c.spec.x0_from), s):
                    sched.submit(job_for(cfg, c, s))
                else:
                    print(f"[{c.agent} seed {s}] its first stage ({c.spec.x0_from}) did not finish: skipped", flush=True)
            sched.wait()
        sched.shutdown()
        if sched.failed:
            print(f"{len(sched.failed)} job(s) failed; rerun to retry them", flush=True)
    best = choose_best(cfg) or "servo"
    cells = s1 + stage2(best) + earlier_cells(cfg, best) + stage2_extra(cfg)
    rows = collect(cfg, cells)
    write_tables(cfg, rows)
    plot(cfg, cells, rows)
    print((out / "rl_vs_expert.md").read_text())
    print(f"done in {(time.time() - t0) / 60:.1f} min; outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
