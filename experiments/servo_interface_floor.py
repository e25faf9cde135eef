"""Can the servo interface hold the optimum at a given decision period? (issue 20)

The screening's best from-scratch lever (``a``) decides servo set points every 20 ms. This script asks
whether that interface can carry the K = 1 optimum at all: it runs ``expert-optimal`` (the optimum's joint
angles plus the inverse-dynamics feedforward, turned into the servo's set point phi* + (u_ff + kd phi*')/kp at
the middle of each decision, held for the decision: :class:`swimenv.expert.policy`) through servo mode at
decision periods of 5 to 30 ms, on the nonlinear Jellyfish, power, with ``servo_margin=4`` (the set-point
range the optimum's stroke needs: README, "The servo mode needs a wider set-point range"). A period whose
held set points end the episodes (self-contact: the optimum sits on the clearance rule) is one where an
agent can at best reach a gait with a margin from the rule, i.e. not the optimum.

    python experiments/servo_interface_floor.py   # ~3 min on one core; experiments/results/servo_interface_floor.{json,md}
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _rel(p: Path) -> str:
    """``p`` relative to the repository when inside it (a committed record holds no absolute path)."""
    return str(p.relative_to(REPO)) if p.is_relative_to(REPO) else str(p)


@dataclass(frozen=True)
class Config:
    """The measurement.

    :param env_id: Gymnasium id. :param control_dts: decision periods (s).
    :param episodes: evaluation episodes per period. :param episode_seconds: episode length (s).
    :param out: results stem.
    """

    env_id: str = "swimenv/Jellyfish-v0"
    control_dts: tuple[float, ...] = (0.005, 0.01, 0.0125, 0.015, 0.02, 0.03)
    episodes: int = 2
    episode_seconds: float = 4.0
    out: Path = REPO / "experiments" / "results" / "servo_interface_floor"


def evaluate(cfg: Config, dt: float) -> dict:
    """``swimenv evaluate --policy expert-optimal`` in servo mode at decision period ``dt`` (its JSON)."""
    cmd = [sys.executable, "-m", "swimenv.cli", "evaluate", "--policy", "expert-optimal", "--env", cfg.env_id,
           "--mode", "servo", "--env-kwarg", "servo_margin=4", "--env-kwarg", f"control_dt={dt}",
           "--env-kwarg", f"episode_seconds={cfg.episode_seconds}", "--episodes", str(cfg.episodes), "--json"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=REPO)
    return json.loads(out.stdout)


def main(cfg: Config = Config()) -> list[dict]:
    rows = []
    for dt in cfg.control_dts:
        d = evaluate(cfg, dt)
        row = {"control_dt_ms": 1e3 * dt, "v_x_mm_s": None if d["v_x"] is None else 1e3 * d["v_x"],
               "cost_mW": None if d["mean_cost"] is None else 1e3 * d["mean_cost"],
               "terminated_rate": d["terminated_rate"], "self_contact_rate": d.get("self_contact_rate"),
               "diverged_rate": d["diverged_rate"]}
        rows.append(row)
        print(row, flush=True)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    res = {"config": {k: (_rel(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
           "rows": rows}
    cfg.out.with_suffix(".json").write_text(json.dumps(res, indent=1) + "\n")
    lines = ["# The K = 1 optimum through the servo interface (nonlinear Jellyfish power, `servo_margin=4`)", "",
             "`python experiments/servo_interface_floor.py`: `expert-optimal`'s set points held for one decision "
             f"period; {cfg.episodes} episodes of {cfg.episode_seconds:g} s, measured after the 0.5 s transient. "
             "The optimum: 0.6512 mW at -100 mm/s.", "",
             "| decision period (ms) | v_x (mm/s) | cost (mW) | ended early | by self-contact |", "|---|---|---|---|---|"]
    for r in rows:
        v = "–" if r["v_x_mm_s"] is None else f"{r['v_x_mm_s']:.2f}"
        c = "–" if r["cost_mW"] is None else f"{r['cost_mW']:.4f}"
        lines.append(f"| {r['control_dt_ms']:g} | {v} | {c} | {r['terminated_rate']:.2f} | "
                     f"{r['self_contact_rate'] if r['self_contact_rate'] is not None else '–'} |")
    cfg.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return rows


if __name__ == "__main__":
    main()
