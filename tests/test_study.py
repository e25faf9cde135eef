"""The RL study's agents (experiments/rl_vs_expert.py, issue 12): cells, budgets, run folders, jobs,
and the table's target-speed marks, on a synthetic runs folder (no training)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest



def test_agents_cells_budgets_and_folders(study, tmp_path):
    cfg = study.Config(runs=str(tmp_path)).finalize()
    cells = study.stage1(cfg.agents)
    names = {(c.dynamics, c.agent) for c in cells}
    # every agent on nonlinear; the ones started from the paper's gait or the expert not on bilinear
    assert {a for d, a in names if d == "nonlinear"} == set(cfg.agents)
    assert ("bilinear", "gait-cmaes-paper") not in names and ("bilinear", "torque-bc") not in names
    assert ("bilinear", "gait-cmaes") in names
    assert study.seeds_of(cfg, study.Cell(study.JELLY, "power", "bilinear", "gait-cmaes")) == (0,)
    ref = study.Cell(study.JELLY, "power", "nonlinear", "gait-cmaes-refined")
    rj = study.train_job(cfg, ref, 1)
    assert ref.dir(tmp_path, 1).parent.name == "nonlinear-6s-refined"
    assert rj["x0_from"] == str(tmp_path / "gait-cmaes" / "Jellyfish-v0" / "power" / "nonlinear" / "seed1" / "result.json")
    cm = study.Cell(study.JELLY, "power", "nonlinear", "gait-cmaes")
    assert cm.dir(tmp_path, 1) == tmp_path / "gait-cmaes" / "Jellyfish-v0" / "power" / "nonlinear" / "seed1"
    assert study.budget(cfg, cm) == cfg.cmaes_generations
    cmp = study.Cell(study.JELLY, "power", "nonlinear", "gait-cmaes-paper")
    assert cmp.dir(tmp_path, 0).parent.name == "nonlinear-6s-paper"  # experiments/gait_interface.py's folder
    pj = study.train_job(cfg, cmp, 0)
    assert pj["env_kwargs"]["gait_center"] == "paper" and pj["env_kwargs"]["episode_seconds"] == 6.0
    assert (pj["popsize"], pj["sigma0"]) == (24, 0.05)
    off = study.Cell(study.JELLY, "power", "nonlinear", "torque-td3-pink")
    job = study.train_job(cfg, off, 0)
    assert (job["algo"], job["noise"], job["mode"], job["n_envs"], job["config"]) == ("td3", "pink", "torque", 0, "")
    assert job["timesteps"] == cfg.offpolicy_timesteps
    gait = study.train_job(cfg, study.Cell(study.JELLY, "power", "nonlinear", "gait-paper"), 0)
    assert gait["env_kwargs"] == {"gait_center": "paper"} and gait["eval_freq"] == cfg.eval_freq // 10
    cmj = study.train_job(cfg, cm, 2)
    assert cmj["kind"] == "cmaes" and cmj["popsize"] == 32 and "episode_seconds" not in cmj["env_kwargs"]
    bc = study.train_job(cfg, study.Cell(study.JELLY, "power", "nonlinear", "torque-bc"), 0)
    assert bc["demos"] == str(tmp_path / "demos") and bc["hyper"]["learning_rate"] == 5e-6
    # a quick run keeps the three PPO agents of the 10-minute smoke test
    assert study.Config(quick=True).finalize().agents == study.AGENTS
    assert study.stage2_extra(study.Config(quick=True).finalize()) == []
    # CMA-ES and the 20 ms servo agent also run on the other costs and the Leech, one seed; CMA-ES's budget
    # is its generations, the PPO agent's the stage-2 env steps
    extra = study.stage2_extra(cfg)
    assert {(c.env_id, c.cost, c.agent) for c in extra} == {
        (env, cost, a) for env, cost in ((study.JELLY, "bending_rate"), (study.JELLY, "torque_rate"), (study.LEECH, "power"))
        for a in ("gait-cmaes", "servo-20ms", "servo-12ms")}
    assert all(study.seeds_of(cfg, c) == (0,) for c in extra)
    # ... except ppo-servo (12.5 ms) on the Leech, whose budget is its own field (3M by default)
    def want(c):
        if c.agent == "gait-cmaes":
            return cfg.cmaes_generations
        return cfg.servo_leech_timesteps if (c.env_id, c.agent) == (study.LEECH, "servo-12ms") else cfg.stage2_timesteps
    assert all(study.budget(cfg, c) == want(c) for c in extra)
    assert cfg.servo_leech_timesteps == 3_000_000 != cfg.stage2_timesteps
    leech12 = study.Cell(study.LEECH, "power", "nonlinear", "servo-12ms")
    assert study.budget(study.Config(servo_leech_timesteps=2_500_000), leech12) == 2_500_000
    assert study.budget(study.Config(quick=True).finalize(), leech12) == 60_000  # a quick run caps it too
    assert study.train_job(cfg, leech12, 0)["timesteps"] == 3_000_000
    leech = next(c for c in extra if c.env_id == study.LEECH and c.agent == "gait-cmaes")
    assert leech.dir(tmp_path, 0) == tmp_path / "gait-cmaes" / "Leech-v0" / "power" / "nonlinear" / "seed0"
    sj = study.train_job(cfg, next(c for c in extra if c.env_id == study.LEECH and c.agent == "servo-20ms"), 0)
    assert sj["env_kwargs"] == {"control_dt": 0.02} and sj["hyper"] == {"gamma": 0.96, "gae_lambda": 0.8, "n_steps": 64}
    sj = study.train_job(cfg, next(c for c in extra if c.env_id == study.LEECH and c.agent == "servo-12ms"), 0)
    assert sj["env_kwargs"] == {"control_dt": 0.0125, "speed_tau": 0.25, "episode_seconds": 6.0}
    assert sj["hyper"]["n_steps"] == 102 and sj["hyper"]["learning_rate"] == "lin_3e-4"
    assert "log_std_init=-3.0" in sj["hyper"]["policy_kwargs"]


def _write(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def test_table_marks_seeds_off_the_target_speed_and_counts_those_near_the_optimum(study, tmp_path):
    """Three seeds: on target at 1.05x the optimum (counts), 10% slow at 1.0x (does not: off the
    target speed), on target at 1.2x (does not: above 1.1x). The row shows 2/3 seeds at the target
    speed and 1/3 reaching the optimum."""
    runs, out = tmp_path / "runs", tmp_path / "out"
    cfg = study.Config(runs=str(runs), out=str(out), agents=("torque-bc",)).finalize()
    base = runs / "Jellyfish-v0" / "power" / "nonlinear"
    ev = {"target_speed": -0.1, "rk4_step": 1e-3, "self_contact_rate": 0.0, "success_rate": 1.0}
    for p in study.EXPERTS:
        _write(base / f"{p}.json", {**ev, "policy": p, "mean_cost": 1e-3, "v_x": -0.1})
    for s, (v, c) in enumerate([(-0.1, 1.05e-3), (-0.09, 1.0e-3), (-0.1, 1.2e-3)]):
        d = base / "torque-bc" / f"seed{s}"
        _write(d / "evaluation.json", {**ev, "mean_cost": c, "v_x": v})
        _write(d / "result.json", {"num_timesteps": 1000, "total_seconds": 60.0})
    cells = [study.Cell(study.JELLY, "power", "nonlinear", "torque-bc")]
    rows = study.collect(cfg, cells)
    row = next(r for r in rows if r["agent"] == "bc+ppo-torque")
    assert row["at_target"] == pytest.approx(2 / 3)
    assert row["reach_optimum"] == 1
    assert row["budget"] == "1,000 steps"
    study.write_tables(cfg, rows)
    md = (out / "rl_vs_expert.md").read_text()
    line = next(x for x in md.splitlines() if "| bc+ppo-torque |" in x)
    cols = [c.strip() for c in line.split("|")]
    assert "2/3" in cols and "1/3" in cols


def test_bilinear_optimal_rows_carry_the_amplitude_bound(study, tmp_path):
    """Issue 17 item 4: the optimal rows of the bilinear body are measured under the paper's amplitude bound;
    an evaluation without it (e.g. the earlier 'unavailable' record) is stale and redone."""
    assert study.expert_env("bilinear", "expert-optimal") == {"amplitude_bound": "paper"}
    assert study.expert_env("bilinear", "expert-optimal-K") == {"amplitude_bound": "paper"}
    assert study.expert_env("bilinear", "expert") == {} and study.expert_env("nonlinear", "expert-optimal") == {}
    p = tmp_path / "expert-optimal.json"
    old = {"policy": "expert-optimal", "unavailable": "GaitError: no minimiser", "rk4_step": 1e-3,
           "env_kwargs": {"cost": "power", "dynamics": "bilinear"}}
    p.write_text(json.dumps(old))
    assert study.evaluation_current(p) and not study.expert_current(p, "bilinear", "expert-optimal")
    p.write_text(json.dumps({**old, "env_kwargs": {**old["env_kwargs"], "amplitude_bound": "paper"}}))
    assert study.expert_current(p, "bilinear", "expert-optimal")
    assert study.expert_current(p, "nonlinear", "expert-optimal")  # no extra kwargs asked there


def test_the_servo_12ms_agent_is_the_adopted_entry(study):
    """The study's servo-12ms agent (ppo.yml's servo entry + its overrides) trains with the hyperparameters and
    env kwargs of baselines/ppo-servo-12ms.yml's servo entries (issue 20 item 3: one setting, two places)."""
    from swimenv.rl.config import load_hyperparams
    from swimenv.rl.train import resolve_hyperparams

    spec = study.SPECS["servo-12ms"]
    for env_id in (study.JELLY, study.LEECH):
        mine = resolve_hyperparams(env_id, "servo", overrides=dict(spec.hyper), timesteps=1000)
        adopted = load_hyperparams(env_id, "servo", path=Path(__file__).resolve().parents[1] / "baselines" / "ppo-servo-12ms.yml")
        assert {**mine.env_kwargs, **dict(spec.env)} == adopted.env_kwargs
        assert mine.policy_kwargs == adopted.policy_kwargs and mine.n_envs == adopted.n_envs
        assert mine.normalize_kwargs == adopted.normalize_kwargs
        assert mine.algo_kwargs == adopted.algo_kwargs
