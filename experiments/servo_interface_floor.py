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
    python experiments/servo_interface_floor.py --mode torque   # the same for torque mode (issue 20 item 4):
                                                 # experiments/results/torque_interface_floor.{json,md}

``--mode torque`` holds ``expert-optimal``'s torque (feedforward + joint PD, computed from the state at the
start of each decision) for one decision at 1 to 20 ms: whether a torque agent deciding less often than
every 1 ms can carry the optimum at all, i.e. whether the servo's "decisions too fine" lever has a torque twin.
"""

from __future__ import annotations

import argparse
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

    :param env_id: Gymnasium id. :param mode: ``"servo"`` (set points held) or ``"torque"`` (torques held).
    :param control_dts: decision periods (s). :param episodes: evaluation episodes per period.
    :param episode_seconds: episode length (s). :param out: results stem.
    """

    env_id: str = "swimenv/Jellyfish-v0"
    mode: str = "servo"
    control_dts: tuple[float, ...] = (0.005, 0.01, 0.0125, 0.015, 0.02, 0.03)
    episodes: int = 2
    episode_seconds: float = 4.0
    out: Path = REPO / "experiments" / "results" / "servo_interface_floor"


TORQUE = Config(mode="torque", control_dts=(0.001, 0.002, 0.005, 0.0125, 0.02),
                out=REPO / "experiments" / "results" / "torque_interface_floor")


def evaluate(cfg: Config, dt: float) -> dict:
    """``swimenv evaluate --policy expert-optimal`` in ``cfg.mode`` at decision period ``dt`` (its JSON)."""
    margin = ["--env-kwarg", "servo_margin=4"] if cfg.mode == "servo" else []
    cmd = [sys.executable, "-m", "swimenv.cli", "evaluate", "--policy", "expert-optimal", "--env", cfg.env_id,
           "--mode", cfg.mode, *margin, "--env-kwarg", f"control_dt={dt}",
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
    what = "set points" if cfg.mode == "servo" else "torques (feedforward + PD from the decision's start state)"
    title = ("the servo interface (nonlinear Jellyfish power, `servo_margin=4`)" if cfg.mode == "servo"
             else "the torque interface (nonlinear Jellyfish power)")
    flag = "" if cfg.mode == "servo" else " --mode torque"
    lines = [f"# The K = 1 optimum through {title}", "",
             f"`python experiments/servo_interface_floor.py{flag}`: `expert-optimal`'s {what} held for one decision "
             f"period; {cfg.episodes} episodes of {cfg.episode_seconds:g} s, measured after the 0.5 s transient. "
             "The optimum: 0.6512 mW at -100 mm/s.", "",
             "| decision period (ms) | v_x (mm/s) | cost (mW) | ended early | by self-contact | diverged |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        v = "–" if r["v_x_mm_s"] is None else f"{r['v_x_mm_s']:.2f}"
        c = "–" if r["cost_mW"] is None else f"{r['cost_mW']:.4f}"
        lines.append(f"| {r['control_dt_ms']:g} | {v} | {c} | {r['terminated_rate']:.2f} | "
                     f"{r['self_contact_rate'] if r['self_contact_rate'] is not None else '–'} | "
                     f"{r['diverged_rate']:.2f} |")
    cfg.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("servo", "torque"), default="servo", help="the interface (default servo)")
    main(TORQUE if ap.parse_args().mode == "torque" else Config())
