"""How close does RL get to the globally optimal gait? The RL study's entry point.

    python experiments/rl_vs_expert.py --quick       # < 10 min on 2 cores (README / CI smoke),
                                                     # a status line at least every 8 s
    python experiments/rl_vs_expert.py               # the full run (resumable: kill it, start it again)
    python experiments/rl_vs_expert.py --report-only # the tables and figures from what is finished

Reads top to bottom: the settings are one dataclass (:class:`swimenv.study.grid.Config`, every field a
``--flag``); the grid of cells, agents and jobs is :mod:`swimenv.study.grid`; each job runs as a Ray task
(``num_cpus=1``) in a process of its own, through this script's hidden ``--_job`` mode
(:func:`swimenv.study.jobs.run_job`), on an embedded local Ray instance with ``parallel`` CPUs, or on a
cluster with ``--address auto`` / ``ray://HOST:PORT`` (its nodes must see this checkout and the ``runs`` /
``out`` folders at the same paths).

Outputs in ``out`` (``experiments/results``; for ``--quick`` the untracked ``experiments/results/quick-latest``,
so that a quick run overwrites no committed file):

* ``summary.md``: **the headline**, one row per cell (env, cost, dynamics): the optimum (K = 1 and the
  best K), the paper's gait, the best RL agent from scratch, the best black-box search and the best
  expert-helped agent, each as cost / optimum and speed, ✗ where it misses the target
  (:mod:`swimenv.study.headline`); printed at the end of every run;
* ``cost_speed.png``: cost against mean speed, one panel per cell, the optimum's C*(v) as lines;
* ``rl_vs_expert.json`` / ``.csv`` / ``.md``: the full table (every agent, 26 columns);
* ``learning_curves.png``, ``gaits.png``, ``speed_traces.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import fields
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from swimenv.study.grid import SPECS, Config  # noqa: E402 - after the thread setting


def parse_args(argv=None) -> Config:
    """The study's settings from the command line: one ``--flag`` per :class:`Config` field."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Config):
        name = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(name, action="store_true")
        elif "tuple" in str(f.type):
            p.add_argument(name, type=int if "int" in str(f.type) else str, nargs="+", default=list(f.default))
        else:
            p.add_argument(name, type=int if f.type in ("int", int) else str, default=f.default)
    p.add_argument("--_job", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a._job:  # one job, in a process of its own (a Ray task)
        from swimenv.study.jobs import run_job

        run_job(json.loads(a._job))
        sys.exit(0)
    cfg = Config(**{f.name: (tuple(getattr(a, f.name)) if "tuple" in str(f.type) else getattr(a, f.name))
                    for f in fields(Config)})
    bad = [x for x in cfg.agents + cfg.stage2_agents if x not in SPECS]
    if bad:
        p.error(f"--agents: unknown {', '.join(bad)} (known: {', '.join(SPECS)})")
    if cfg.parallel < 1:
        p.error(f"--parallel must be >= 1, got {cfg.parallel}")
    return cfg.finalize()


def main(argv=None) -> int:
    from swimenv.study.headline import headline_markdown, headline_rows, plot_cost_speed
    from swimenv.study.report import collect, plot, write_tables
    from swimenv.study.run import run_grid, study_cells

    cfg = parse_args(argv)
    out = Path(cfg.out)
    Path(cfg.runs).mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    if not cfg.report_only:
        run_grid(cfg, str(Path(__file__).resolve()))
    # the report: the full table and its figures, then the headline and the cost-speed figure
    cells = study_cells(cfg)
    rows = collect(cfg, cells)
    write_tables(cfg, rows)
    plot(cfg, cells, rows)
    head = headline_markdown(headline_rows(rows), title=f"RL against the optimum ({'quick' if cfg.quick else 'full'} run)")
    (out / "summary.md").write_text(head + "\nThe full table: [rl_vs_expert.md](rl_vs_expert.md) "
                                           "([CSV](rl_vs_expert.csv)); the figure: [cost_speed.png](cost_speed.png).\n")
    plot_cost_speed(out / "cost_speed.png", rows)
    print(head)
    print(f"done in {(time.time() - t0) / 60:.1f} min; the headline in {out / 'summary.md'}, "
          f"the full table in {out / 'rl_vs_expert.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
