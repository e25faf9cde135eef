"""The study's answer at a glance (issue 18): one row per cell (env, cost, dynamics), and the cost
against mean speed, one panel per cell.

Columns of the headline: the optimum (K = 1, the paper's class, and the best K, the yardstick), the
paper's gait, the best gradient-based RL agent trained from scratch, the best black-box search, and
the best expert-helped agent (:attr:`swimenv.study.grid.AgentSpec.family`). Each gives its cost over
the best-K optimum's and its mean speed; ✗ marks a row whose seeds mostly miss the target speed (±5%).

"Best" within a family: the agent with most seeds on target, then the lowest cost (among agents off the
target: the mean speed nearest it).

The optimum's cost–speed curve C*(v) is read from ``experiments/results/cost_speed_curve.json``
(``experiments/convergence_in_k.py``); a cell without it has no curve.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from swimenv.study.grid import EXPERIMENTS, LABEL_TO_AGENT, SPECS

__all__ = ["Yardstick", "Entry", "HeadlineRow", "headline_rows", "headline_markdown", "plot_cost_speed",
           "load_curves", "CURVES_PATH", "COLUMNS"]

CURVES_PATH = EXPERIMENTS / "results" / "cost_speed_curve.json"
CONVERGENCE_PATH = EXPERIMENTS / "results" / "convergence_in_k.json"
SPEED_TOLERANCE = 0.05
KKT_MAX = 1e-6  # an optimum is drawn / used only when the solver certified it (issue 17)
COLUMNS = ("optimum K=1", "optimum best K", "paper's gait", "RL from scratch", "black-box search", "expert-helped")
UNITS = {"power": ("mW", 1e3), "bending_rate": ("rad²/s²", 1.0), "torque_rate": ("(µN·m)²/s²", 1e12)}
Key = tuple[str, str, str]  # (env id, cost, dynamics)


@dataclass(frozen=True)
class Yardstick:
    """A cell's optimum: the mean cost (SI) and speed (m/s) of the gait, and its number of harmonics K.

    :param tracked: measured in the env (an expert row) rather than predicted by the optimiser.
    """

    cost: float
    v_x: float | None
    K: int
    tracked: bool


@dataclass(frozen=True)
class Entry:
    """One headline entry: who, its mean cost (SI) and speed (m/s) over seeds, and its seeds on target."""

    agent: str
    cost: float | None
    v_x: float | None
    seeds: int
    on_target: float

    @property
    def hit(self) -> bool:
        """Most seeds (an expert: the policy) within 5% of the target speed."""
        return self.on_target >= 0.5


@dataclass(frozen=True)
class HeadlineRow:
    """One cell of the headline: its yardsticks and its best entry per column."""

    key: Key
    k1: Yardstick | None
    best: Yardstick | None
    entries: dict  # column name -> Entry | None


def _family(label: str) -> str | None:
    name = LABEL_TO_AGENT.get(label)
    if name is None:
        return None
    return SPECS[name].family


def _entry(r: dict) -> Entry:
    return Entry(r["agent"], r.get("mean_cost"), r.get("v_x"), int(r.get("seeds") or 0), float(r.get("at_target") or 0))


def _better(a: Entry, b: Entry | None, target: float = -0.1) -> bool:
    """Whether ``a`` beats ``b``: more seeds on target first; then, both on target, the lower cost; both off
    it, the mean speed nearer the target (a missing cost or speed is worst)."""
    if b is None:
        return True
    if round(a.on_target, 6) != round(b.on_target, 6):
        return a.on_target > b.on_target

    def cost(e):
        return e.cost if e.cost is not None and math.isfinite(e.cost) else math.inf

    def miss(e):
        return abs(e.v_x / target - 1.0) if e.v_x is not None and math.isfinite(e.v_x) else math.inf

    return (cost(a), miss(a)) < (cost(b), miss(b)) if a.hit else (miss(a), cost(a)) < (miss(b), cost(b))


def load_curves(path: Path = CURVES_PATH) -> dict:
    """The optimum's cost–speed curves and K, by cell: ``{(env, cost, dyn): {"K1": [(v, c)...], "Kbest": [...],
    "K_best": k}}`` (v in m/s, c in SI), from ``cost_speed_curve.json``; {} when it is absent or unreadable."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    out = {}
    for name, d in (raw.get("cells", raw) if isinstance(raw, dict) else {}).items():
        if not isinstance(d, dict):
            continue
        env = d.get("env") or ("swimenv/Leech-v0" if "leech" in name.lower() else "swimenv/Jellyfish-v0")
        cost = d.get("cost") or next((c for c in UNITS if c in name), "power")
        dyn = d.get("dynamics") or ("bilinear" if "bilinear" in name else "nonlinear")
        if "-v" not in env:
            env = f"swimenv/{env}-v0"

        def pts(v):
            """(v m/s, cost) of the certified points: rows [v mm/s, cost, (omega, KKT residual, admissible)]."""
            out = []
            for p in v if isinstance(v, list) else []:
                kkt = p[3] if len(p) > 3 else 0.0
                ok = bool(p[4]) if len(p) > 4 else True
                if kkt is not None and kkt <= KKT_MAX and ok and p[1] is not None:
                    out.append((float(p[0]) * 1e-3, float(p[1])))
            return out

        kb = pts(d.get("Kbest"))
        out[(env, cost, dyn)] = {"K1": pts(d.get("K1")), "Kbest": kb, "K_best": d.get("K_best") if kb else None}
    return out


def _cell_keys(rows: list[dict]) -> list[Key]:
    """The cells of the study's rows, in their order of appearance."""
    return list(dict.fromkeys((r["env"], r["cost"], r["dynamics"]) for r in rows))


def headline_rows(rows: list[dict], curves: dict | None = None) -> list[HeadlineRow]:
    """One :class:`HeadlineRow` per cell of the study's rows (:func:`swimenv.study.report.collect`).

    The best-K yardstick is the ``expert-optimal-K`` row (the best-K gait tracked in the env) when the cell
    has it, else the optimiser's best-K cost at the target speed from ``curves`` (interpolated on C*(v)).
    """
    curves = load_curves() if curves is None else curves
    keys = _cell_keys(rows)
    out = []
    for key in keys:
        cell = [r for r in rows if (r["env"], r["cost"], r["dynamics"]) == key]
        by_agent = {r["agent"]: r for r in cell}
        k1 = best = None
        if (r := by_agent.get("expert-optimal")) and r.get("mean_cost"):
            k1 = Yardstick(r["mean_cost"], r.get("v_x"), 1, True)
        if (r := by_agent.get("expert-optimal-K")) and r.get("mean_cost"):
            best = Yardstick(r["mean_cost"], r.get("v_x"), int(r.get("harmonics") or 0), True)
        elif (c := curves.get(key)) and c.get("Kbest") and c.get("K_best"):
            cost = _at_speed(c["Kbest"], -0.1)
            if cost is not None:
                best = Yardstick(cost, -0.1, int(c["K_best"]), False)
        if best is None or (k1 is not None and k1.cost < best.cost):
            best = k1
        entries: dict = {col: None for col in COLUMNS[2:]}
        if (r := by_agent.get("expert")) is not None:
            entries["paper's gait"] = _entry(r)
        col_of = {"rl": "RL from scratch", "search": "black-box search", "expert-helped": "expert-helped"}
        for r in cell:
            fam = _family(r["agent"])
            if fam is None:
                continue
            e = _entry(r)
            if _better(e, entries[col_of[fam]]):
                entries[col_of[fam]] = e
        out.append(HeadlineRow(key, k1, best, entries))
    return out


def _at_speed(points: list, v: float) -> float | None:
    """Linear interpolation of a cost–speed curve at speed ``v`` (None outside it)."""
    pts = sorted(points)
    for (v0, c0), (v1, c1) in zip(pts, pts[1:]):
        if v0 <= v <= v1 and v1 > v0:
            return c0 + (c1 - c0) * (v - v0) / (v1 - v0)
        if abs(v - v0) < 1e-12:
            return c0
    return pts[-1][1] if pts and abs(pts[-1][0] - v) < 1e-12 else None


def _cell_name(key: Key) -> str:
    return f"{key[0].split('/')[-1]} {key[1]} {key[2]}"


def _fmt_entry(e: Entry | None, ref: Yardstick | None) -> str:
    if e is None:
        return "–"
    if e.cost is None or e.v_x is None or not math.isfinite(e.cost):
        return f"– ✗ ({e.agent})"
    ratio = f"{e.cost / ref.cost:.2f}×" if ref is not None else "–"
    return f"{ratio} · {1e3 * e.v_x:.1f}{'' if e.hit else ' ✗'} ({e.agent})"


def _fmt_opt(y: Yardstick | None, cost: str) -> str:
    if y is None:
        return "–"
    u, s = UNITS.get(cost, ("", 1.0))
    v = "" if y.v_x is None else f" · {1e3 * y.v_x:.1f}"
    return f"{y.cost * s:.4g} {u}{v} (K={y.K}{'' if y.tracked else ', predicted'})"


def headline_markdown(hrows: list[HeadlineRow], *, title: str = "The answer at a glance") -> str:
    """The headline table as markdown: cost over the best-K optimum · mean speed (mm/s), ✗ = off target."""
    lines = [f"## {title}", "",
             "Each entry: cost / the best-K optimum's cost · mean v_x in mm/s (target −100), the agent in brackets; "
             "✗ = most seeds miss the target speed by more than 5%. The optimum columns give the optimum's own "
             "cost · speed and its number of harmonics K.", "",
             "| cell | " + " | ".join(COLUMNS) + " |", "|" + "---|" * (len(COLUMNS) + 1)]
    for h in hrows:
        cells = [_fmt_opt(h.k1, h.key[1]), _fmt_opt(h.best, h.key[1])]
        cells += [_fmt_entry(h.entries[c], h.best) for c in COLUMNS[2:]]
        lines.append(f"| {_cell_name(h.key)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_cost_speed(path: Path, rows: list[dict], curves: dict | None = None) -> None:
    """Cost against mean speed, one panel per cell: the optimum's C*(v) (K = 1 and the best K) as lines,
    the paper's gait and every agent as points (seed means, with their spread), the target speed marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = load_curves() if curves is None else curves
    keys = _cell_keys(rows)
    ncol = min(3, max(1, len(keys)))
    nrow = math.ceil(len(keys) / ncol) if keys else 1
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.8 * nrow), squeeze=False)
    markers = {"rl": "o", "search": "s", "expert-helped": "^"}
    for ax, key in zip(axes.flat, keys):
        u, s = UNITS.get(key[1], ("", 1.0))
        c = curves.get(key, {})
        for name, style in (("K1", "C3-"), ("Kbest", "k-")):
            if name == "Kbest" and (c.get("K_best") or 1) <= 1:
                continue  # the best K is K = 1: one curve
            pts = sorted(c.get(name) or [])
            if pts:
                lab = "optimum C*(v), K=1" if name == "K1" else f"optimum C*(v), K={c.get('K_best')}"
                ax.plot([1e3 * v for v, _ in pts], [s * y for _, y in pts], style, lw=1.2, label=lab)
        for r in rows:
            if (r["env"], r["cost"], r["dynamics"]) != key or r.get("v_x") is None or r.get("mean_cost") is None:
                continue
            fam = _family(r["agent"])
            if r["agent"].startswith("expert"):
                mk, col = {"expert-optimal": ("*", "C3"), "expert-optimal-K": ("P", "k"),
                           "expert-matched": ("d", "0.5")}.get(r["agent"], ("D", "k"))
                ax.plot(1e3 * r["v_x"], s * r["mean_cost"], mk, color=col, ms=8, label=r["agent"])
                continue
            if fam is None:
                continue
            ax.errorbar(1e3 * r["v_x"], s * r["mean_cost"], xerr=1e3 * (r.get("v_x_sd") or 0.0),
                        yerr=s * (r.get("mean_cost_sd") or 0.0), fmt=markers[fam], ms=5, capsize=2, label=r["agent"])
        ax.axvline(-100.0, color="r", lw=0.7, alpha=0.6, ls="--", label="target")
        ys = [s * r["mean_cost"] for r in rows if (r["env"], r["cost"], r["dynamics"]) == key
              and r.get("mean_cost") and r.get("v_x") is not None]
        if key[1] != "power" and ys and min(ys) > 0 and max(ys) / min(ys) > 30:
            ax.set_yscale("log")  # a rate cost over decades (the expert's feedback jitter): every point visible
        ax.set_xlabel("mean v_x (mm/s)")
        ax.set_ylabel(f"mean {key[1]} ({u})")
        ax.set_title(_cell_name(key), fontsize=9)
        ax.legend(fontsize=5.5, ncol=2)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
