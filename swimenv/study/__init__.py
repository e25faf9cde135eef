"""The RL study: how close does RL get to the optimal gait? (``experiments/rl_vs_expert.py`` is its entry point.)

Rooms:

* :mod:`swimenv.study.grid`: the agents (specs), the settings, the cells and stages, budgets, seeds, and the
  jobs a cell still needs;
* :mod:`swimenv.study.jobs`: one job, run in a process of its own (a training, a search, an evaluation);
* :mod:`swimenv.study.run`: the grid run on a Ray scheduler, stage by stage, resumable;
* :mod:`swimenv.study.report`: the rows collected from the run folders, the full table and its figures;
* :mod:`swimenv.study.headline`: one row per cell, and the cost–speed figure.

This package imports :mod:`swimenv.rl` (and so torch) only inside the functions that train or evaluate.
"""

from swimenv.study.grid import (AGENTS, EXPERTS, FAMILIES, HEARTBEAT_SECONDS, JELLY, LABEL_TO_AGENT, LEECH, NEW_AGENTS,
                                PROGRESS, SPECS, AgentSpec, Cell, Config, budget, cell_done, choose_best, demos_dir,
                                earlier_cells, evaluate_job, evaluation_current, expert_current, expert_done, expert_env,
                                expert_groups, expert_job, job_for, seeds_of, stage1, stage2, stage2_extra, train_job, trained)
from swimenv.study.headline import headline_markdown, headline_rows, plot_cost_speed
from swimenv.study.jobs import bc_env_kwargs, ensure_demos, evaluate_to, run_job
from swimenv.study.report import (CSV_COLS, REACH_COST, SPEED_TOLERANCE, collect, gait_shape, plot,
                                  profile_similarity, write_tables)
from swimenv.study.run import run_grid, study_cells

__all__ = ["AGENTS", "EXPERTS", "FAMILIES", "HEARTBEAT_SECONDS", "JELLY", "LABEL_TO_AGENT", "LEECH", "NEW_AGENTS",
           "PROGRESS", "SPECS", "AgentSpec", "Cell", "Config", "budget", "cell_done", "choose_best", "demos_dir",
           "earlier_cells", "evaluate_job", "evaluation_current", "expert_current", "expert_done", "expert_env", "expert_groups", "expert_job",
           "job_for", "seeds_of", "stage1", "stage2", "stage2_extra", "train_job", "trained", "headline_markdown",
           "headline_rows", "plot_cost_speed", "bc_env_kwargs", "ensure_demos", "evaluate_to", "run_job", "CSV_COLS",
           "REACH_COST", "SPEED_TOLERANCE", "collect", "gait_shape", "plot", "profile_similarity", "write_tables",
           "run_grid", "study_cells"]
