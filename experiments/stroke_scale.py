"""Why an open-loop clock agent stops short of the target (issue 20): its stroke scaled, and played faster.

The screening's open-loop levers (``v-open-20``: :class:`swimenv.rl.clock_policy.ClockStrokePolicy` with
``feedback=False``, so the action mean is ``b + B [s_1, s_2]``, a one-harmonic set-point stroke at the clock's
20 rad/s) stroke at the right frequency but stall at about -59 mm/s. With a mean speed quadratic in the stroke
(v ~ B^H Q B) a stroke 1.3x as large would reach the target, and the reward's speed term pushes hard that way
(50 (1 - 0.59)^2 = 8.4 a step, against a cost term of ~1). This script asks why the agent does not take that
step. For each trained run it plays the policy deterministically with its clock path ``B`` scaled by ``s``
(the constant ``b`` kept):

* **without a start ramp**, as the agent meets it: the set points jump to the stroke at t = 0;
* **with a start ramp**: the whole action (the set point's offset from the rest posture) raised over
  ``ramp`` seconds by the C^1 smoothstep 3x^2 - 2x^3, x = t / ramp, which separates the start-up from the
  steady stroke;

and measures the speed, the cost and the closest non-adjacent links after the ``transient`` (the env's
self-contact rule: 2.98 mm), and, where an episode ends early, when and why. It then plays the unscaled stroke
with the clock at other frequencies (``phase_clock``: the set-point stroke kept, the period changed; the joints'
stroke then changes too, through the servo's response), beside the least-cost one-harmonic gait's cost at that
frequency (``experiments/results/cost_at_frequency.json``).

    python experiments/stroke_scale.py     # ~1.5 min on one core: the screening's v-open-20 runs (seeds 0-2) and
                                           # v-open-20-3m; writes experiments/results/stroke_scale.{json,md} and
                                           # docs/figures/stroke_scale.png

The runs must exist: ``python benchmarks/rl_screening.py --lever v-open-20 --seed S --timesteps 1000000`` (S = 0,
1, 2) and ``--lever v-open-20-3m --seed 0 --timesteps 3000000``. At ``s = 1`` without a ramp the script's loop
reproduces the run's own evaluation (``tests/test_stroke_scale.py`` checks it against
:func:`swimenv.rl.evaluate.evaluate_policy_spec`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RUNS = "experiments/runs/screening-v2"


@dataclass(frozen=True)
class Config:
    """All settings of the probe.

    :param runs: the trained run folders (``ClockStrokePolicy``, ``feedback=False``), relative to the repository.
    :param scales: the factors ``s`` on the clock path ``B``.
    :param omegas: the clock frequencies (rad/s) at which the unscaled stroke is played (with the start ramp).
    :param ramp: the start ramp's length (s).
    :param transient: metrics after this time (s), as the screening's evaluation (0.5 s).
    :param episodes: deterministic episodes a point (episode seeds 1000, 1001, ...: the evaluation's).
    :param out: the results' stem (``.json`` and ``.md`` are written).
    :param figure: the figure's path.
    """

    runs: tuple[str, ...] = (f"{RUNS}/v-open-20/seed0", f"{RUNS}/v-open-20/seed1", f"{RUNS}/v-open-20/seed2",
                             f"{RUNS}/v-open-20-3m/seed0")
    scales: tuple[float, ...] = (0.6, 0.8, 0.9, 1.0, 1.05, 1.1, 1.2, 1.3)
    omegas: tuple[float, ...] = (20.0, 25.0, 30.0, 35.0, 40.0)
    ramp: float = 0.5
    transient: float = 0.5
    episodes: int = 2
    out: str = "experiments/results/stroke_scale"
    figure: str = "docs/figures/stroke_scale.png"


@dataclass(frozen=True)
class Point:
    """One scaled (or re-timed) stroke: means over the episodes' windows after the transient.

    :ivar scale: the factor on ``B``. :ivar omega: the clock's frequency (rad/s). :ivar ramp: the start ramp (s).
    :ivar v_x: mean forward speed (m/s) of the episodes that ran to their time limit, NaN if none did.
    :ivar cost: mean cost (W), the same way. :ivar closest: the closest non-adjacent links over the windows (m), NaN if no episode reached its window.
    :ivar ended_at: the earliest early end (s), None if every episode ran to its time limit.
    :ivar ended_by: what ended it (``self-contact``, ``diverged``, ``joint limit``), None if none did.
    :ivar n_ended: how many of the episodes ended early.
    """

    scale: float
    omega: float
    ramp: float
    v_x: float
    cost: float
    closest: float
    ended_at: float | None
    ended_by: str | None
    n_ended: int = 0


class _Probe:
    """``model.predict`` with the start ramp on its action, recording the closest links of the state it acts on.

    run_episodes calls ``predict`` before every step with the state the previous step left, and
    ``episode_start`` true where an episode has just ended (the env reset it): a body's record stops there.
    """

    def __init__(self, model, core, ramp: float, transient: float) -> None:
        from swimenv.model.contact import min_clearance

        self.model, self.core, self.ramp, self.transient = model, core, float(ramp), float(transient)
        self._clear = min_clearance
        self.t = 0
        self.closest = np.full(core.num_envs, np.inf)
        self.ended = np.zeros(core.num_envs, dtype=bool)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.t > 0 and episode_start is not None:
            self.ended |= np.asarray(episode_start, dtype=bool)
        time_s = self.t * self.core.dt
        if time_s > self.transient:
            d = self._clear(self.core.chain, self.core.y[:, : self.core.n])
            live = ~self.ended
            self.closest[live] = np.minimum(self.closest[live], d[live])
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        if self.ramp > 0:
            x = min(1.0, time_s / self.ramp)
            action = action * (x * x * (3.0 - 2.0 * x))  # C^1 smoothstep
        self.t += 1
        return action, state


def load_open_loop(run: str | Path):
    """``(model, run_info, vecnormalize path)`` of a trained open-loop clock run.

    :raises ValueError: the run's policy is not a ``ClockStrokePolicy`` with ``feedback=False`` (the scale acts on
        its clock path; with feedback the state's path would shape the stroke too).
    """
    from swimenv.rl import evaluate as ev
    from swimenv.rl.clock_policy import ClockStrokePolicy

    model_path, stats, run_dir = ev.resolve_model_path(str(run))
    info = ev.load_run_info(run_dir)
    model = ev.load_sb3_model(model_path, info.get("algo", "ppo"))
    pol = model.policy
    if not isinstance(pol, ClockStrokePolicy) or pol.feedback:
        raise ValueError(f"{run}: its policy is {type(pol).__name__}"
                         f"{'' if not isinstance(pol, ClockStrokePolicy) else ' with feedback=True'}; the stroke "
                         "scale needs ClockStrokePolicy(feedback=False), e.g. the screening's lever v-open-20")
    return model, info, stats


def play(model, info: dict, stats, *, scale: float = 1.0, omega: float | None = None, ramp: float = 0.0,
         transient: float = 0.5, episodes: int = 2, seed: int = 1000) -> Point:
    """Play ``model`` (its clock path scaled by ``scale``; the clock at ``omega`` rad/s, None: the run's) for
    ``episodes`` deterministic episodes, as :func:`swimenv.rl.evaluate.evaluate_policy_spec` does, with a start
    ramp of ``ramp`` s. The model's weights are restored afterwards.

    :raises ValueError: ``scale`` < 0, ``omega`` <= 0, ``ramp`` < 0 or ``episodes`` < 1.
    """
    import torch as th

    from swimenv.rl import evaluate as ev

    if not (np.isfinite(scale) and scale >= 0):
        raise ValueError(f"scale must be a finite number >= 0, got {scale!r}")
    if omega is not None and not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"omega must be a frequency > 0 rad/s, got {omega!r}")
    if not (np.isfinite(ramp) and ramp >= 0):
        raise ValueError(f"ramp must be >= 0 s, got {ramp!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    kw = dict(info.get("env_kwargs") or {})
    if omega is not None:
        kw["phase_clock"] = float(omega)
    venv = ev.make_venv(info["env_id"], episodes, seed, kw)
    venv = ev.wrap_mode(venv, info.get("mode", "servo"), info.get("hyperparams", {}).get("vec_env_wrapper", []))
    raw_fn = None
    if stats is not None:
        venv = ev.load_vecnormalize(stats, venv)
        raw_fn = venv.get_original_obs
    core = ev._core(venv)
    w = model.policy.clock_net.weight
    w0 = w.detach().clone()
    try:
        with th.no_grad():
            w.mul_(float(scale))
        probe = _Probe(model, core, ramp, transient)
        traces = ev.run_episodes(probe, venv, raw_obs_fn=raw_fn, deterministic=True)
    finally:
        with th.no_grad():
            w.copy_(w0)
        venv.close()
    dt = float(core.dt)
    eps = [ev.episode_metrics(tr, dt, float(core.cfg.target_speed), transient) for tr in traces]
    ends = [(e.length, "self-contact" if e.self_contact else "diverged" if e.diverged else
             "joint limit" if e.amplitude_exceeded else "other") for e in eps
            if e.length < core.max_steps * dt - 1e-9 and (e.self_contact or e.diverged or e.amplitude_exceeded)]
    full = [e for e in eps if e.length >= core.max_steps * dt - 1e-9]  # the episodes that ran to the time limit
    vx = [e.v_x for e in full if np.isfinite(e.v_x)]
    cost = [e.mean_cost for e in full if np.isfinite(e.mean_cost)]
    first = min(ends) if ends else None
    return Point(float(scale), float(kw.get("phase_clock", np.nan)), float(ramp),
                 float(np.mean(vx)) if vx else float("nan"), float(np.mean(cost)) if cost else float("nan"),
                 float(np.min(probe.closest)) if np.isfinite(probe.closest).any() else float("nan"), None if first is None else float(first[0]),
                 None if first is None else first[1], len(ends))


def _cost_at_frequency() -> dict[float, float]:
    """The least-cost one-harmonic gait's power (W) at fixed frequencies, at -100 mm/s (cost_at_frequency.py)."""
    p = REPO / "experiments/results/cost_at_frequency.json"
    if not p.exists():
        return {}
    d = json.loads(p.read_text())
    pts = {round(float(x["omega"]), 6): float(x["cost"]) for x in d.get("points", [])}
    if "free" in d:
        pts[round(float(d["free"]["omega"]), 2)] = float(d["free"]["cost"])
    return pts


def _fmt(x: float, k: float = 1e3, nd: int = 1) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{k * x:.{nd}f}"


def _end(p: dict, episodes: int) -> str:
    if p["ended_at"] is None:
        return "–"
    return f"{p['n_ended']} of {episodes}, first by {p['ended_by']} at {p['ended_at']:.3f} s"


def render(cfg: Config, res: dict) -> str:
    cstar = _cost_at_frequency()
    lines = ["# An open-loop clock agent's stroke, scaled and re-timed (issue 20)", "",
             f"`python experiments/stroke_scale.py`: the trained runs' clock path B scaled by s (their constant kept), "
             f"played deterministically ({cfg.episodes} episodes of the run's env, seeds 1000-), metrics after "
             f"{cfg.transient:g} s; with a start ramp of {cfg.ramp:g} s (the action raised by a smoothstep) and without. "
             "Closest = the closest non-adjacent links (the self-contact rule: 2.98 mm). Speeds in mm/s, costs in mW.",
             ""]
    for run, r in res["runs"].items():
        lines += [f"## {run}", "", "| s | v_x, no ramp | cost | closest (mm) | ended | v_x, ramp | cost | closest (mm) | ended |",
                  "|---|---|---|---|---|---|---|---|---|"]
        by = {(p["scale"], p["ramp"]): p for p in r["scale"]}
        for s in cfg.scales:
            row = [f"{s:g}"]
            for rp in (0.0, cfg.ramp):
                p = by.get((s, rp))
                if p is None:
                    row += ["–"] * 4
                    continue
                end = _end(p, cfg.episodes)
                row += [_fmt(p["v_x"]), _fmt(p["cost"], nd=3), _fmt(p["closest"], nd=3), end]
            lines.append("| " + " | ".join(row) + " |")
        lines += ["", "The unscaled stroke with the clock at other frequencies (with the ramp); C*(omega) = the least-cost "
                  "one-harmonic gait at that frequency at -100 mm/s:", "",
                  "| omega (rad/s) | v_x | cost | closest (mm) | ended | C*(omega) at -100 mm/s |", "|---|---|---|---|---|---|"]
        for p in r["omega"]:
            end = _end(p, cfg.episodes)
            c = cstar.get(round(p["omega"], 6))
            lines.append(f"| {p['omega']:g} | {_fmt(p['v_x'])} | {_fmt(p['cost'], nd=3)} | {_fmt(p['closest'], nd=3)} | "
                         f"{end} | {_fmt(c, nd=3) if c is not None else '–'} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def draw(cfg: Config, res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    for i, (run, r) in enumerate(res["runs"].items()):
        col = f"C{i}"
        name = "/".join(Path(run).parts[-2:])
        for rp, ls, mk in ((0.0, ":", "x"), (cfg.ramp, "-", "o")):
            pts = sorted((p for p in r["scale"] if p["ramp"] == rp), key=lambda p: p["scale"])
            ax.plot([p["scale"] for p in pts], [-1e3 * p["v_x"] for p in pts], ls, marker=mk, color=col,
                    label=f"{name}{' (no ramp)' if rp == 0 else ''}")
        pts = sorted(r["omega"], key=lambda p: p["omega"])
        bx.plot([p["omega"] for p in pts], [-1e3 * p["v_x"] for p in pts], "-o", color=col, label=name)
    ax.axhline(100, color="k", lw=0.8)
    ax.set(xlabel="stroke scale s (clock path B x s)", ylabel="-v_x (mm/s); gaps: every episode ended early",
           title="the learned stroke scaled (20 rad/s)")
    ax.legend(fontsize=7)
    bx.axhline(100, color="k", lw=0.8)
    bx.set(xlabel="clock frequency (rad/s)", ylabel="-v_x (mm/s)", title="the learned stroke re-timed (s = 1)")
    fig.tight_layout()
    path = REPO / cfg.figure
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(cfg: Config) -> None:
    from swimenv.rl.records import write_json_atomic

    res = {"config": asdict(cfg), "runs": {}}
    for run in cfg.runs:
        model, info, stats = load_open_loop(REPO / run)
        r = {"scale": [], "omega": []}
        for rp in (0.0, cfg.ramp):
            for s in cfg.scales:
                p = play(model, info, stats, scale=s, ramp=rp, transient=cfg.transient, episodes=cfg.episodes)
                r["scale"].append(asdict(p))
                print(f"{run} s {s:g} ramp {rp:g}: v_x {_fmt(p.v_x)} mm/s cost {_fmt(p.cost, nd=3)} mW closest "
                      f"{_fmt(p.closest, nd=3)} mm ended {p.ended_by} {p.ended_at}", flush=True)
        for w in cfg.omegas:
            p = play(model, info, stats, omega=w, ramp=cfg.ramp, transient=cfg.transient, episodes=cfg.episodes)
            r["omega"].append(asdict(p))
            print(f"{run} omega {w:g}: v_x {_fmt(p.v_x)} mm/s cost {_fmt(p.cost, nd=3)} mW", flush=True)
        res["runs"][run] = r
    out = REPO / cfg.out
    write_json_atomic(out.with_suffix(".json"), res)
    out.with_suffix(".md").write_text(render(cfg, res))
    draw(cfg, res)
    print(f"wrote {cfg.out}.json, {cfg.out}.md and {cfg.figure}")


def parse_args(argv: list[str] | None = None) -> Config:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", default=None, help="trained open-loop run folders (default: the screening's)")
    ap.add_argument("--scales", type=float, nargs="+", default=None)
    ap.add_argument("--omegas", type=float, nargs="+", default=None)
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--out", default=None, help="results' stem (default experiments/results/stroke_scale)")
    ap.add_argument("--figure", default=None)
    a = ap.parse_args(argv)
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in vars(a).items() if v is not None}
    if kw.get("episodes", 1) < 1:
        ap.error(f"--episodes must be >= 1, got {kw['episodes']}")
    if any(s < 0 for s in kw.get("scales", ())):
        ap.error("--scales must be >= 0")
    if any(w <= 0 for w in kw.get("omegas", ())):
        ap.error("--omegas must be > 0 rad/s")
    for r in kw.get("runs", ()):
        if not (REPO / r).is_dir():
            ap.error(f"--runs: no run folder {r} (train it with benchmarks/rl_screening.py)")
    return Config(**kw)


if __name__ == "__main__":
    cfg = parse_args()
    try:
        main(cfg)
    except (ValueError, FileNotFoundError) as exc:
        print(f"stroke_scale: {exc}", file=sys.stderr)
        sys.exit(2)
