"""The RL study's grid: its agents (:data:`SPECS`), settings (:class:`Config`), cells and stages,
budgets and seeds, the jobs a cell still needs, and the status of each (what is trained, evaluated).

Cells (each over ``seeds``, against the expert, the speed-matched expert and the expert-optimal):

* ``swimenv/Jellyfish-v0``, cost ``power``: the agents of ``agents`` (:data:`SPECS`) on ``bilinear`` and
  ``nonlinear`` dynamics; each has its own budget field and may have its own seeds; a quick run keeps
  the three PPO agents;
* ``bending_rate`` and ``torque_rate`` on Jellyfish, and ``power`` on ``swimenv/Leech-v0``: the best
  agent of the Jellyfish / power / nonlinear cell (:func:`choose_best`), nonlinear dynamics, plus
  ``stage2_agents`` (:func:`stage2_extra`).

Every training goes into ``runs/<env>/<cost>/<dynamics>/<agent>/seed<k>`` (CMA-ES searches into
``runs/gait-cmaes/...``, shared with ``experiments/gait_interface.py``). Paths inside records are
relative to the repository root (:func:`_rel`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
EXPERIMENTS = REPO / "experiments"
HERE = EXPERIMENTS  # the study's default folders: experiments/results and experiments/runs
JELLY, LEECH = "swimenv/Jellyfish-v0", "swimenv/Leech-v0"
AGENTS = ("torque", "servo", "residual")  # the PPO agents of every stage (the stage-2 agent is one of them)
# the reference rows of every cell: the paper's gait tracked, amplitude-matched, and the least-cost
# periodic gait of the cell's dynamics under the env's rules (issue 10)
EXPERTS = ("expert", "expert-matched", "expert-optimal", "expert-optimal-K")
"""the reference rows of every cell: the paper's gait tracked, amplitude-matched, the least-cost one-harmonic
gait of the cell's dynamics under the env's rules (the paper's class), and the best-K one (the yardstick:
the K of :func:`best_k_gait`, from ``experiments/results/convergence_in_k.json``)"""
CONVERGENCE = EXPERIMENTS / "results" / "convergence_in_k.json"
OPTIMAL_EXPERTS = ("expert-optimal", "expert-optimal-K")
"""the rows that track a least-cost gait of the env's rules: on the bilinear body under the paper's amplitude
bound (issue 17 item 4; eq. (3)'s cost has no minimiser at the target without it)"""
KKT_MAX = 1e-6  # a best-K optimum is used only when the solver certified it (issue 17)
TRACK_K_MAX = 3
"""the most harmonics of a tracked best-K gait (:func:`best_k_gait`): the expert's margin re-solve from the
bending-rate K = 5 optimum ran 30 + 25 min without returning (session 15), too long for a study job, or for the
quick run, which solves every expert afresh"""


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
    :param leech_budget: the Config field holding its budget on the Leech, if not ``stage2_timesteps``.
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
    leech_budget: str = ""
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
    family: str = "rl"
    """the headline's column: ``rl`` (gradient-based RL from scratch), ``search`` (black-box search from
    scratch) or ``expert-helped`` (the expert, its gait or its demonstrations in the loop)"""


SPECS = {s.name: s for s in (
    AgentSpec("torque", "ppo-torque", "torque"),
    # retrained on the corrected 0.25 ms servo step under the self-contact rule (issue 12); the agents of
    # the 1 ms step are kept in runs/.../servo-1ms (their rows in the git history)
    AgentSpec("servo", "ppo-servo", "servo", budget="servo_timesteps"),
    AgentSpec("residual", "ppo-residual", "residual", family="expert-helped"),
    # issue 12: the per-stroke gait interface (PPO, and CMA-ES on one constant gait action), an
    # off-policy agent with pink noise on joint torques, PPO bootstrapped by behaviour cloning
    AgentSpec("gait", "ppo-gait", "gait", budget="gait_timesteps", seeds=(0,)),  # screened: learns nothing
    # its actions relative to the paper's gait (gait_center="paper"): the initial policy is the
    # bilinear model's optimum, -70 mm/s on the nonlinear body, not that body's optimum
    AgentSpec("gait-paper", "ppo-gait (from paper)", "gait", budget="gait_timesteps", dynamics=("nonlinear",),
              env=(("gait_center", "paper"),), seeds=(0,), family="expert-helped"),  # screened: degrades the paper's gait
    # the searches of experiments/gait_interface.py (the same folders): from no stroke on 2 s episodes
    # (the env's default), and from the paper's gait on 6 s episodes (why 6 s: that script)
    AgentSpec("gait-cmaes", "cmaes-gait", "gait", algo="cmaes", kind="cmaes", budget="cmaes_generations",
              popsize=32, sigma0=0.2, seeds_bilinear=(0,), family="search"),  # 20-29 min per search; no yardstick on bilinear
    # stage 2 of a two-stage search: the 2 s search's best action refined on 6 s episodes
    AgentSpec("gait-cmaes-refined", "cmaes-gait (2 s, then 6 s)", "gait", algo="cmaes", kind="cmaes",
              budget="cmaes_refine_generations", dynamics=("nonlinear",), popsize=24, sigma0=0.01,
              env=(("episode_seconds", 6.0),), x0_from="gait-cmaes", family="search"),
    AgentSpec("gait-cmaes-paper", "cmaes-gait (from paper)", "gait", algo="cmaes", kind="cmaes",
              budget="cmaes_paper_generations", dynamics=("nonlinear",), popsize=24, sigma0=0.05, seeds=(0,),
              env=(("episode_seconds", 6.0), ("gait_center", "paper")), family="expert-helped"),  # 27 min: stays at 1.76x (one seed)
    # the best of SAC / TD3 / TQC with pink noise in a 150k-step screening (experiments/runs/screening)
    AgentSpec("torque-td3-pink", "td3-pink-torque", "torque", algo="td3", noise="pink", budget="offpolicy_timesteps"),
    # the entry's learning rate undoes the clone (action sd 0.007) within 16k steps: 5e-6 and a KL stop
    AgentSpec("torque-bc", "bc+ppo-torque", "torque", demos=True, budget="bc_timesteps", dynamics=("nonlinear",),
              hyper=(("learning_rate", 5e-6), ("target_kl", 0.02)), family="expert-helped"),
    # issue 20: the screening's best lever (benchmarks/rl_screening.py, lever a): servo set points every 20 ms,
    # gamma 0.96 (0.5 s), gae_lambda 0.8, 16 x 64 decisions a rollout
    AgentSpec("servo-20ms", "ppo-servo (20 ms)", "servo", budget="servo_timesteps", dynamics=("nonlinear",),
              env=(("control_dt", 0.02),), hyper=(("gamma", 0.96), ("gae_lambda", 0.8), ("n_steps", 64))),
    # issue 20 item 3: the screening's best from-scratch setting on both bodies (lever o-tau-sd3; on target in 2 of
    # 3 seeds on the Jellyfish at 1M steps and on the Leech at 3M): set points every 12.5 ms (the longest period
    # that carries the optimum), the horizons of servo-20ms in seconds (gamma 0.975, gae_lambda 0.877, 16 x 102
    # decisions), a 0.25 s speed average (inside the horizon), 6 s episodes, set-point noise sd 0.05 of the range,
    # the learning rate decaying linearly to 0 over the budget
    # its Leech budget is 3M: the screening's Leech curves (leech-o-tau-sd3-3m, 3 seeds) went from 1.68x the K = 1
    # optimum at 1M to 1.34x at 3M
    AgentSpec("servo-12ms", "ppo-servo (12.5 ms)", "servo", budget="servo_timesteps", dynamics=("nonlinear",),
              leech_budget="servo_leech_timesteps",
              env=(("control_dt", 0.0125), ("speed_tau", 0.25), ("episode_seconds", 6.0)),
              hyper=(("gamma", 0.975), ("gae_lambda", 0.877), ("n_steps", 102), ("learning_rate", "lin_3e-4"),
                     ("policy_kwargs", "dict(log_std_init=-3.0, activation_fn=nn.Tanh, "
                                       "net_arch=dict(pi=[128, 128], vf=[128, 128]))"))),
)}
NEW_AGENTS = ("gait", "gait-paper", "gait-cmaes", "gait-cmaes-refined", "gait-cmaes-paper", "torque-td3-pink",
              "torque-bc", "servo-20ms", "servo-12ms")
LABEL_TO_AGENT = {s.label: s.name for s in SPECS.values()}
FAMILIES = ("rl", "search", "expert-helped")
assert all(s.family in FAMILIES for s in SPECS.values())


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
    servo_leech_timesteps: int = 3_000_000
    """env steps per training of ppo-servo (12.5 ms) on the Leech (its screening's curves still fell to 3M)"""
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
    stage2_agents: tuple[str, ...] = ("gait-cmaes", "servo-20ms", "servo-12ms")
    """agents also run on the bending_rate / torque_rate / Leech cells (beside the best PPO agent): the
    search from scratch, and the screening's best RL settings (issue 20: the same agent on the Leech)"""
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
    Jellyfish / power, its ``leech_budget`` field (if any) on the Leech, else ``stage2_timesteps``;
    quick runs cap every budget."""
    if cell.env_id == JELLY and cell.cost == "power" or (cell.spec is not None and cell.spec.kind == "cmaes"):
        n = getattr(cfg, cell.spec.budget) if cell.spec is not None else cfg.timesteps
        return min(n, cfg.timesteps) if cfg.quick and cell.spec.kind == "train" else n
    if cell.env_id == LEECH and cell.spec is not None and cell.spec.leech_budget:
        n = getattr(cfg, cell.spec.leech_budget)
        return min(n, cfg.stage2_timesteps or cfg.timesteps) if cfg.quick else n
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




def expert_groups(cells: list[Cell]) -> list[tuple[str, str, str]]:
    seen = []
    for c in cells:
        if c.group not in seen:
            seen.append(c.group)
    return seen




def _rel(path) -> str:
    """A path as recorded: relative to the repository root (relative paths only in records)."""
    return os.path.relpath(Path(path).resolve(), REPO)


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


def best_k_gait(env_id: str, cost: str, dynamics: str, path: Path = CONVERGENCE) -> dict | None:
    """The least-cost certified optimum of a cell over K (``experiments/convergence_in_k.py``'s rows with a
    KKT residual <= 1e-6, admissible on 400 instants a period): ``{"harmonics": K, "mean_cost", "omega",
    "initial": [("best-K", phasors (K, l) complex, omega)]}``, or None when the cell has no such row.

    Rows imported from a ``swimenv solve`` record (``convergence_in_k.py --import``, key ``imported``) are the
    cell's best-known costs but not its tracked yardstick: the expert re-solves the gait under its 5 % rule
    margin from the row, and from the imported K = 3 power record (``experiments/results/
    power_k3_homotopy.json``) that solve was still in its first IPOPT run after 38 min of CPU (session 12), too long
    for a study job. The tracked yardstick stays the least-cost row the study solved itself, with at most
    :data:`TRACK_K_MAX` harmonics (the margin solve from K = 5 did not return either)."""
    raw = _load(Path(path)) or {}
    env = env_id.split("/")[-1].split("-v")[0]
    for name, cell in (raw.get("cells") or {}).items():
        parts = name.split("/")
        if parts[0] != env or parts[1] != cost or (parts[2] if len(parts) > 2 else "nonlinear") != dynamics:
            continue
        rows = [r for r in cell.get("rows", []) if r.get("kkt_residual") is not None and r["kkt_residual"] <= KKT_MAX
                and r.get("admissible_400") and r.get("joint_phasors") and not r.get("imported")
                and int(r.get("K", 0)) <= TRACK_K_MAX]
        if not rows:
            return None
        r = min(rows, key=lambda r: r["cost"])
        ph = np.asarray(r["joint_phasors"], dtype=float)
        return {"harmonics": int(r["K"]), "mean_cost": float(r["cost"]), "omega": float(r["omega"]),
                "initial": [("best-K", ph[..., 0] + 1j * ph[..., 1], float(r["omega"]))]}
    return None


def expert_env(dynamics: str, policy: str) -> dict:
    """Env kwargs of an expert row besides cost and dynamics: the paper's amplitude bound
    (``amplitude_bound="paper"``, 10 rad^2) for the optimal rows on the bilinear body."""
    return {"amplitude_bound": "paper"} if dynamics == "bilinear" and policy in OPTIMAL_EXPERTS else {}


def expert_current(path: Path, dynamics: str, policy: str) -> bool:
    """:func:`evaluation_current`, and measured under the env kwargs of :func:`expert_env`."""
    if not evaluation_current(path):
        return False
    want = expert_env(dynamics, policy)
    have = (_load(path) or {}).get("env_kwargs") or {}
    return all(have.get(k) == v for k, v in want.items())


def expert_done(cfg: Config, group) -> bool:
    d = Cell(*group, "expert").dir(Path(cfg.runs)).parent
    if not all(expert_current(d / f"{p}.json", group[2], p) for p in EXPERTS):
        return False
    best, ev = best_k_gait(*group), _load(d / "expert-optimal-K.json") or {}
    return "unavailable" in ev if best is None else ev.get("harmonics") == best["harmonics"]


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


def _load(p: Path):
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None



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
