"""The v1 reward's maximiser is on target (issue 20 item 2).

Fixture ``tests/data/reward_v1_curve.json``: the K = 1 optimum of every cell re-solved at 0.9, 0.95, 1,
1.05 and 1.1 x the target (body fixed: the posture's springs stay those of the target speed). Regenerate
it with ``python tests/test_reward_v1.py --regenerate`` (every cell; name cells, e.g. ``Leech/power/nonlinear``,
to re-solve only those: 10 s to 4 min a solve, depending on the cell and the machine's load). The tables of
docs/reward.md: ``python tests/test_reward_v1.py --report``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).resolve().parent / "data" / "reward_v1_curve.json"
FACTORS = (0.9, 0.95, 1.0, 1.05, 1.1)
BODIES = (("Jellyfish", "u"), ("Leech", "straight"))
COSTS = ("power", "bending_rate", "torque_rate")
DYNAMICS = ("nonlinear", "bilinear")
TARGET = -0.1


def regenerate_fixture(path: Path = FIXTURE, only: list[str] | None = None) -> dict:
    """Solve the K = 1 optimum of every cell (or of the cells ``only``, "Body/cost/dynamics", merged into
    the existing file) at the five speeds and write the fixture (module docstring)."""
    from swimenv.envs.core import SwimmerConfig, build_model
    from swimenv.gait.nonlinear import UnreachableTargetError, solve_nonlinear_gait

    out = {"target_speed": TARGET, "factors": list(FACTORS), "cells": {},
           "how": "python tests/test_reward_v1.py --regenerate [Body/cost/dynamics ...]: solve_nonlinear_gait("
                  "posture, cost, target_speed=f * target, dynamics=..., harmonics=1, rules=the env's) at each "
                  "factor f (default starts)"}
    if only and path.exists():
        out["cells"] = json.loads(path.read_text())["cells"]
    for name, posture in BODIES:
        for cost in COSTS:
            for dyn in DYNAMICS:
                if only and f"{name}/{cost}/{dyn}" not in only:
                    continue
                cfg = SwimmerConfig(posture=posture, cost=cost, dynamics=dyn, target_speed=TARGET)
                model = build_model(cfg)
                cell = {"c_ref": model.c_ref, "gait_omega": model.gait_omega, "gaits": []}
                for f in FACTORS:
                    t0 = time.perf_counter()
                    try:
                        g = solve_nonlinear_gait(model.posture, cost, target_speed=f * TARGET, dynamics=dyn,
                                                 harmonics=1, rules=cfg.rules)
                    except UnreachableTargetError as exc:
                        cell["gaits"].append({"factor": f, "error": str(exc)})
                        print(name, cost, dyn, f, "unreachable", flush=True)
                        continue
                    ph = g.joint_phasors[0]
                    cell["gaits"].append({
                        "factor": f, "omega": g.omega, "mean_cost": g.mean_cost, "v_mean": list(g.v_mean),
                        "kkt": g.kkt_residual, "start": g.start, "phasor_re": list(ph.real), "phasor_im": list(ph.imag),
                        "v_series": np.asarray(g.v).tolist(), "peak_joint_angle": g.peak_joint_angle,
                        "min_clearance": g.min_clearance, "seconds": time.perf_counter() - t0})
                    print(name, cost, dyn, f, f"{g.mean_cost:.5g}", f"{g.omega:.4g}", f"kkt {g.kkt_residual:.1e}",
                          f"{time.perf_counter() - t0:.1f}s", flush=True)
                out["cells"][f"{name}/{cost}/{dyn}"] = cell
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(out, indent=1))
    return out



# ------------------------------------------------------------------------------------------ helpers
def _fixture() -> dict:
    return json.loads(FIXTURE.read_text())


def yardstick_cells(data: dict) -> list[str]:
    """The cells whose K = 1 optimum was found at all five speeds (a yardstick exists): every nonlinear
    cell; on the bilinear body the optimiser reaches no target-speed gait of the Jellyfish under the
    rules (as in the study's table), so only the Leech's bilinear cells have a curve."""
    return [k for k, c in data["cells"].items() if all("error" not in g for g in c["gaits"])]


def speed_multiplier(cell: dict, target: float = TARGET) -> float:
    """|v*| dC*/dv / c_ref at the target, dC*/dv by the central difference of the optimum at 0.95 and
    1.05 x the target: the speed constraint's Lagrange multiplier in the reward's units."""
    g = {x["factor"]: x for x in cell["gaits"]}
    dcdv = (g[1.05]["mean_cost"] - g[0.95]["mean_cost"]) / (0.1 * abs(target))
    return abs(target) * dcdv / cell["c_ref"]


def kkt_speed_multiplier(cell_name: str) -> tuple[float, float]:
    """(mu, KKT residual): the speed constraint's Lagrange multiplier at the fixture's optimum on target,
    from the optimiser's own KKT system (the least-squares multipliers of ``_Programme.kkt``: grad f =
    A^T lambda over the equality and the active shape constraints), in the reward's units: with
    f = C / c_scale and g_0 = (v_x - t) / |t|, dC*/dt = c_scale lambda_0 / |t|, so
    mu = |v*| dC*/d|v| / c_ref = -c_scale lambda_0 / c_ref. A second method beside the finite difference."""
    from scipy.optimize import lsq_linear

    from swimenv.envs.config import SwimmerConfig
    from swimenv.envs.model_cache import build_model
    from swimenv.gait.nonlinear import _Programme
    from swimenv.gait.periodic import PeriodicProblem
    from swimenv.gait.solver import _as_bilinear, solve_gait
    from swimenv.model.chain import Chain

    body, cost, dyn = cell_name.split("/")
    cell = _fixture()["cells"][cell_name]
    cfg = SwimmerConfig(posture=dict(BODIES)[body], cost=cost, dynamics=dyn, target_speed=TARGET)
    m = build_model(cfg)
    g = next(x for x in cell["gaits"] if x["factor"] == 1.0)
    ph = (np.array(g["phasor_re"]) + 1j * np.array(g["phasor_im"]))[None]
    bm = _as_bilinear(m.posture)
    prob = PeriodicProblem(Chain(m.posture.body), m.posture.eta, cost, harmonics=1, points=25, dynamics=dyn,
                           bilinear=bm)
    c_scale = abs(solve_gait(bm, cost, amplitude_bound=10.0).mean_cost)  # the optimiser's scaling
    prog = _Programme(prob, TARGET, cfg.rules, None, False, 128, omega_scale=g["omega"], cost_scale=c_scale)
    z = prog.z_of(prob.join(ph, g["omega"]))
    prog.drop_identities(z)
    gf, E, gi, Gi = prog.df(z), prog.deq(z), prog.ineq(z), prog.dineq(z)
    act = gi <= 1e-4
    A = np.vstack([E, Gi[act]]).T
    lb = np.concatenate([np.full(E.shape[0], -np.inf), np.zeros(int(act.sum()))])
    res = lsq_linear(A, gf, bounds=(lb, np.full(lb.shape, np.inf)), lsq_solver="exact")
    resid = float(np.linalg.norm(gf - A @ res.x) / np.linalg.norm(gf))
    return float(-c_scale * res.x[0] / cell["c_ref"]), resid


def steady_reward(gait: dict, c_ref: float, *, penalty: str, w_speed: float, tau: float, target: float = TARGET,
                  dt: float = 1e-3, seconds: float = 12.0) -> float:
    """The mean per-step reward of the env's reward on the optimiser's periodic orbit of ``gait``, at
    steady state: the orbit's velocity v(t) (its Fourier series) averaged per control period dt, passed
    through the env's speed average (swimenv.envs.core.speed_average_step, mean delay tau) for
    ``seconds``, and the penalty taken over the last whole periods (the ripple of v̄ included)."""
    from swimenv.envs.core import speed_average_step

    vs = np.asarray(gait["v_series"], dtype=float)  # (M, 2) on the phase grid of one period
    M = vs.shape[0]
    c = np.fft.fft(vs, axis=0) / M
    k = np.fft.fftfreq(M, 1.0 / M)
    w = gait["omega"]
    t = np.arange(int(round(seconds / dt))) * dt
    # the exact mean over each control period [t, t + dt] of the Fourier series
    kk = np.where(k == 0, 1.0, k)
    avg = np.where(k == 0, 1.0, (np.exp(1j * kk * w * dt) - 1.0) / (1j * kk * w * dt))
    v_step = np.real(np.exp(1j * np.outer(t, k * w)) @ (c * avg[:, None]))
    alpha = -math.expm1(-2.0 * dt / tau)
    vb = inner = v_step[0]
    vbar = np.empty_like(v_step)
    for i, v in enumerate(v_step):
        vb, inner = speed_average_step(vb, inner, v, alpha)
        vbar[i] = vb
    period = 2 * np.pi / w
    n_last = int(round(int((seconds / 3) / period) * period / dt))
    err = (vbar[-n_last:] - np.array([target, 0.0])) / abs(target)
    sq = (err * err).sum(axis=1)
    pen = np.sqrt(sq) if penalty == "exact" else sq
    return float(-gait["mean_cost"] / c_ref - w_speed * pen.mean())



def _v1_w(cell: str) -> float:
    """The v1 env's default w_speed for a cell "Body/cost/dynamics" (swimenv.envs.config.EXACT_W_SPEED)."""
    from swimenv.envs.config import SwimmerConfig
    from swimenv.envs.registration import ENV_IDS

    body, cost, dyn = cell.split("/")
    kw = ENV_IDS[f"swimenv/{body}-v1"]
    return SwimmerConfig(**kw, cost=cost, dynamics=dyn).w_speed


# ------------------------------------------------------------------------------------------ tests
import pytest  # noqa: E402

DATA = _fixture() if FIXTURE.exists() else {"cells": {}}
CELLS = yardstick_cells(DATA)


def test_the_fixture_covers_both_bodies_and_every_cost():
    """Every nonlinear cell has its curve (both bodies, every cost); no bilinear cell does (the optimiser
    reaches no target-speed K = 1 gait of eq. (3) under the rules at any of the five speeds)."""
    for name, _ in BODIES:
        for cost in COSTS:
            assert f"{name}/{cost}/nonlinear" in CELLS
    for name in DATA["cells"]:
        if name.endswith("/bilinear"):
            assert name not in CELLS


@pytest.mark.parametrize("cell", CELLS)
def test_the_exact_weight_exceeds_the_speed_multiplier(cell):
    """The v1 default w_speed of the exact penalty is 3 x the speed constraint's Lagrange multiplier
    mu = |v*| dC*/dv / c_ref of the cell (rounded up to 0.1): over a whole episode the speed term counts
    for (T - W) / T = 2/3 of the steps, so the return's weight w (T - W) / T is twice mu, and the
    constrained optimum maximises the return (per step after the warm-up, with a margin of 3). w also
    exceeds C*(v*) / c_ref: not swimming (-w per step) is worse than the optimum."""
    from swimenv.envs.registration import V1_REWARD

    c = DATA["cells"][cell]
    mu = speed_multiplier(c)
    w = _v1_w(cell)
    assert mu > 0.5  # the curve rises with speed: a real multiplier
    T, W = V1_REWARD["episode_seconds"], V1_REWARD["speed_warmup"]
    assert 2 * mu * T / (T - W) <= w <= 2 * mu * T / (T - W) + 0.1 + 1e-9, (w, mu)
    assert w * (T - W) / T >= 2 * mu
    g1 = next(g for g in c["gaits"] if g["factor"] == 1.0)
    assert w > g1["mean_cost"] / c["c_ref"]


@pytest.mark.parametrize("cell", CELLS)
def test_the_kkt_multiplier_agrees_with_the_finite_difference(cell):
    """Second method: the multiplier of the optimiser's KKT system at the optimum on target agrees with the
    central difference of C* (measured: to 0.1% on power and bending rate, 1.8% and 0.8% on torque rate,
    whose KKT residuals are the largest, 1.3e-2 on the Jellyfish)."""
    mu_kkt, resid = kkt_speed_multiplier(cell)
    assert resid < 0.02
    assert mu_kkt == pytest.approx(speed_multiplier(DATA["cells"][cell]), rel=0.03)


@pytest.mark.parametrize("cell", CELLS)
def test_steady_reward_peaks_on_target_along_the_optimal_curve(cell):
    """On the optimiser's periodic orbits of the K = 1 optimum at 0.9 ... 1.1 x the target, the v1
    reward (exact penalty, 1 s speed average, its ripple included) is highest on target, by a margin
    of at least 0.05 per step (docs/reward.md, section 4)."""
    c = DATA["cells"][cell]
    r = [steady_reward(g, c["c_ref"], penalty="exact", w_speed=_v1_w(cell), tau=1.0) for g in c["gaits"]]
    assert int(np.argmax(r)) == FACTORS.index(1.0), r
    assert r[2] - max(r[1], r[3]) > 0.05, r


def test_the_v0_quadratic_penalty_puts_the_maximiser_below_target():
    """The v0 reward (quadratic, w 50, the 6-period average) on the same orbits: its maximiser lies near
    (1 - mu / 100) v*, below the target; on the Leech's torque rate (mu = 12.7) the v0 reward of the
    0.9 x gait beats the target's (the reason for v1)."""
    c = DATA["cells"]["Leech/torque_rate/nonlinear"]
    tau = 6 * 2 * np.pi / c["gait_omega"]
    r = [steady_reward(g, c["c_ref"], penalty="quadratic", w_speed=50.0, tau=tau) for g in c["gaits"]]
    assert int(np.argmax(r)) == 0, r


def _episode_means(env_id: str, gaits, **kw) -> tuple[np.ndarray, np.ndarray]:
    """Mean reward per decision and mean speed along the target (after the warm-up) of each gait's v1
    episode, the gaits held through the oscillator interface, all in one vector env."""
    import gymnasium as gym

    import swimenv  # noqa: F401
    from swimenv.envs.oscillator import oscillator_action_of_gait

    envs = gym.make_vec(env_id, num_envs=len(gaits), vectorization_mode="vector_entry_point",
                        action_mode="oscillator", **kw)
    core = envs.unwrapped.core
    acts = np.stack([oscillator_action_of_gait(ph, w, core.spec) for ph, w in gaits]).astype(np.float32)
    envs.reset(seed=0)
    R = np.zeros(len(gaits))
    k = 0
    done = np.zeros(len(gaits), dtype=bool)
    d0 = None
    while not done.all():
        _, r, term, trunc, info = envs.step(acts)
        assert not term.any(), "a gait of the curve ended early"
        R += np.where(done, 0.0, r)
        k += 1
        if abs(info["time"][0] - core.cfg.speed_warmup) < 1e-9:
            d0 = info["distance"].copy()
        done |= term | trunc
    v = (info["distance"] - d0) / (info["time"] - core.cfg.speed_warmup)
    envs.close()
    return R / k, v


def _curve_gaits(cell: str):
    return [(np.array(g["phasor_re"]) + 1j * np.array(g["phasor_im"]), g["omega"]) for g in DATA["cells"][cell]["gaits"]]


@pytest.mark.parametrize("env_id,cell", [("swimenv/Jellyfish-v1", "Jellyfish/power/nonlinear"),
                                         ("swimenv/Leech-v1", "Leech/power/nonlinear")])
def test_v1_episode_return_peaks_on_target(env_id, cell):
    """The whole 6 s v1 episode (start-up included) of each gait of the curve, held through the oscillator
    interface: the mean reward is highest on target, and the gaits swim at their speeds (1%)."""
    R, v = _episode_means(env_id, _curve_gaits(cell))
    assert int(np.argmax(R)) == FACTORS.index(1.0), R
    assert R[2] - max(R[1], R[3]) > 0.02, R  # measured 0.065 (Jellyfish), 0.055 (Leech)
    np.testing.assert_allclose(v, 0.1 * np.array(FACTORS), rtol=0.01)


def test_v1_episode_return_peaks_on_target_on_the_bilinear_body():
    """The bilinear body (eq. 3) has no K = 1 yardstick under the rules without the amplitude bound, but its
    Theorem 1 optimum (the paper's gait, c_ref) scaled in amplitude by sqrt(f) swims at ~f x the target at
    ~f x c_ref (speed and cost are both quadratic in the stroke): along that family, too, the v1 return peaks
    on target. The family's f > 1 gaits exceed the v1 bilinear env's amplitude bound (||theta_hat||^2 = 10 f),
    so the bound is off here (``amplitude_bound=None``; tests/test_amplitude_rule.py tests the rule)."""
    import gymnasium as gym

    import swimenv  # noqa: F401

    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", amplitude_bound=None)
    g = env.unwrapped.core.model.gait
    ph = np.asarray(g.theta_phasor) @ env.unwrapped.core.B_a
    R, v = _episode_means("swimenv/Jellyfish-v1", [(math.sqrt(f) * ph, g.omega) for f in FACTORS], dynamics="bilinear",
                          amplitude_bound=None)
    assert int(np.argmax(R)) == FACTORS.index(1.0), R
    np.testing.assert_allclose(v, 0.1 * np.array(FACTORS), rtol=0.03)



def report() -> None:
    """Print the tables of docs/reward.md, sections 3 and 4 (``python tests/test_reward_v1.py --report``)."""
    import gymnasium as gym

    import swimenv  # noqa: F401
    from swimenv.envs.oscillator import oscillator_action_of_gait

    data = _fixture()
    print("| cell | C*(v*)/c_ref | mu (0.95/1.05) | mu (0.9/1.1) | mu (KKT) | v1 steady reward at 0.9, 0.95, 1, 1.05, 1.1 | "
          "v0 (quadratic 50, 6-period average) | quadratic maximiser |\n|---|---|---|---|---|---|---|---|")
    for name in yardstick_cells(data):
        cell = data["cells"][name]
        g = {x["factor"]: x for x in cell["gaits"]}
        mu = speed_multiplier(cell)
        mu2 = (g[1.1]["mean_cost"] - g[0.9]["mean_cost"]) / (0.2 * cell["c_ref"])
        ex = [steady_reward(x, cell["c_ref"], penalty="exact", w_speed=_v1_w(name), tau=1.0) for x in cell["gaits"]]
        q = [steady_reward(x, cell["c_ref"], penalty="quadratic", w_speed=50.0, tau=12 * np.pi / cell["gait_omega"])
             for x in cell["gaits"]]
        print(f"| {name} | {g[1.0]['mean_cost'] / cell['c_ref']:.3f} | {mu:.2f} | {mu2:.2f} | "
              f"{kkt_speed_multiplier(name)[0]:.2f} | "
              f"{', '.join('%.3f' % r for r in ex)} | {', '.join('%.3f' % r for r in q)} | {1 - mu / 100:.3f} v* |")
    print("\n| env, gaits | mean reward per decision at 0.9, 0.95, 1, 1.05, 1.1 | speed after the warm-up (mm/s) |"
          "\n|---|---|---|")
    for env_id, cell in (("swimenv/Jellyfish-v1", "Jellyfish/power/nonlinear"), ("swimenv/Leech-v1", "Leech/power/nonlinear")):
        R, v = _episode_means(env_id, _curve_gaits(cell))
        print(f"| {env_id}, K = 1 optima ({cell}) | {', '.join('%.3f' % r for r in R)} | "
              f"{', '.join('%.1f' % (x * 1e3) for x in v)} |")
    env = gym.make("swimenv/Jellyfish-v1", dynamics="bilinear", amplitude_bound=None)
    gp = env.unwrapped.core.model.gait
    ph = np.asarray(gp.theta_phasor) @ env.unwrapped.core.B_a
    R, v = _episode_means("swimenv/Jellyfish-v1", [(math.sqrt(f) * ph, gp.omega) for f in FACTORS], dynamics="bilinear",
                          amplitude_bound=None)
    print(f"| swimenv/Jellyfish-v1 bilinear, the paper's gait x sqrt(f) | {', '.join('%.3f' % r for r in R)} | "
          f"{', '.join('%.1f' % (x * 1e3) for x in v)} |")
    # section 3: the start-up's share of the speed term
    (ph1, w1), = [x for x, g in zip(_curve_gaits("Jellyfish/power/nonlinear"),
                                    data["cells"]["Jellyfish/power/nonlinear"]["gaits"]) if g["factor"] == 1.0]
    variants = [("quadratic, 6 periods (0.95 s), none", dict(speed_penalty="quadratic", w_speed=50.0, speed_tau=None,
                                                              speed_warmup=0.0)),
                ("exact, 6 periods, none", dict(speed_tau=None, speed_warmup=0.0)),
                ("exact, 2 periods (0.32 s), none", dict(speed_tau=None, speed_tau_periods=2.0, speed_warmup=0.0)),
                ("exact, 2 periods, 1 s", dict(speed_tau=None, speed_tau_periods=2.0, speed_warmup=1.0)),
                ("exact, 1 s, 2 s (v1)", dict())]
    print("\n| speed term, average, warm-up (w_speed) | whole episode | in second 1, 2, 3, 4, 5, 6 (%) | steady "
          "(last 1.5 s) |\n|---|---|---|---|")
    for label, kw in variants:
        env = gym.make("swimenv/Jellyfish-v1", action_mode="oscillator", **kw)
        core = env.unwrapped.core
        a = oscillator_action_of_gait(ph1, w1, core.spec)
        env.reset(seed=0)
        R, C = [], []
        while True:
            _, r, term, trunc, info = env.step(a)
            R.append(r)
            C.append(info["cost_rate"] / core.model.c_ref)
            if term or trunc:
                break
        R, C = np.array(R), np.array(C)
        S = -(R + C)
        t = np.arange(1, len(R) + 1) * core.dt
        secs = ", ".join("%.1f" % (100 * S[(t > k) & (t <= k + 1)].sum() / C[(t > k) & (t <= k + 1)].sum()) for k in range(6))
        print(f"| {label} ({core.cfg.w_speed:g}) | {S.sum() / C.sum():.1%} | {secs} | {S[t > 4.5].sum() / C[t > 4.5].sum():.1%} |")


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        regenerate_fixture(only=[a for a in sys.argv[1:] if a != "--regenerate"] or None)
    elif "--report" in sys.argv:
        report()
