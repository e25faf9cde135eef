"""Run the RL study's grid: submit every job a cell still needs to a Ray scheduler, stage by stage
(stage 2 waits for the best agent of stage 1; two-stage searches wait for their first stage), then
build the report and the headline from what is finished.

**Resumable cell by cell**: a cell with a current ``evaluation.json`` is skipped, an interrupted training
resumes from its last checkpoint (kill the study at any time and start it again), and an evaluation
measured with another integrator step than the env's current default is redone without retraining.
"""

from __future__ import annotations

import time
from pathlib import Path

from swimenv.study.grid import (HEARTBEAT_SECONDS, PROGRESS, REPO, Cell, Config, _label, choose_best, earlier_cells,
                                evaluate_job, evaluation_current, expert_done, expert_groups, expert_job, job_for,
                                seeds_of, stage1, stage2, stage2_extra, trained)

__all__ = ["run_grid", "study_cells"]


def study_cells(cfg: Config) -> list[Cell]:
    """Every cell of the report: stage 1, stage 2 of the best agent, earlier agents' stage-2 cells, extras."""
    best = choose_best(cfg) or "servo"
    return stage1(cfg.agents) + stage2(best) + earlier_cells(cfg, best) + stage2_extra(cfg)


def run_grid(cfg: Config, script: str) -> int:
    """Train and evaluate what the grid still needs; returns the number of failed jobs.

    :param cfg: the study's settings.
    :param script: the entry point that runs one job (``script --_job JSON``) in a process of its own.
    """
    from swimenv.rl.grid import RayScheduler

    runs = Path(cfg.runs)
    s1 = stage1(cfg.agents)
    sched = RayScheduler(str(script), cwd=str(REPO), address=cfg.address or None, num_cpus=cfg.parallel,
                         label=_label, heartbeat=HEARTBEAT_SECONDS, progress_prefix=PROGRESS)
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
    for c, s in deferred:
        if trained(cfg, Cell(*c.group, c.spec.x0_from), s):
            sched.submit(job_for(cfg, c, s))
        else:
            print(f"[{c.agent} seed {s}] its first stage ({c.spec.x0_from}) did not finish: skipped", flush=True)
    sched.wait()
    sched.shutdown()
    if sched.failed:
        print(f"{len(sched.failed)} job(s) failed; rerun to retry them", flush=True)
    return len(sched.failed)
