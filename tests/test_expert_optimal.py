"""ExpertPolicy(gait="optimal"): the least-cost periodic gait of the env's dynamics under the env's rules,
swum through the env's own interface. Short episodes; the optimum is cached per process."""

import gymnasium as gym
import numpy as np
import pytest

import swimenv  # noqa: F401  (registers the ids)
from swimenv.expert import ExpertPolicy
from swimenv.gait.nonlinear import solve_nonlinear_gait


def _swim(env_id, seconds=2.0, **kw):
    env = gym.make(env_id, episode_seconds=seconds, **kw)
    ex = ExpertPolicy.from_env(env, gait="optimal")
    g = ex.optimal
    obs, _ = env.reset(seed=0)
    ts, vx, cr = [], [], []
    while True:
        obs, _r, term, trunc, info = env.step(ex.predict(obs)[0])
        assert not info["diverged"] and not info.get("self_contact", False)
        ts.append(info["time"])
        vx.append(info["v_x"])
        cr.append(info["cost_rate"])
        if term or trunc:
            break
    ts, vx, cr = map(np.asarray, (ts, vx, cr))
    T = g.period
    # whole periods after the ramp (1 period) and one period of settling
    k = int((ts[-1] - 2 * T) // T)
    assert k >= 2
    sel = ts > ts[-1] - k * T + 1e-9
    env.close()
    return ex, float(vx[sel].mean()), float(cr[sel].mean())


# 2 % on the speed and 3 % on the cost are the tolerances; measured on these episodes the
# errors are below 0.5 % (torque rate: the heading loop is still settling at 2 s) and 0.3 %.
@pytest.mark.parametrize("cost, seconds, kw", [
    ("power", 1.6, {}),
    ("power", 1.6, {"action_mode": "servo", "servo_margin": 4.0}),  # the default servo range clips the optimum
    ("bending_rate", 1.6, {}),
    ("torque_rate", 2.5, {}),
])
def test_optimal_expert_on_jellyfish(cost, seconds, kw):
    ex, v, c = _swim("swimenv/Jellyfish-v0", seconds, cost=cost, **kw)
    g = ex.optimal
    assert v == pytest.approx(-0.1, rel=0.02)
    assert c == pytest.approx(g.mean_cost, rel=0.03)
    if cost == "power":
        # the expert's gait keeps a 5 % margin on the rules; against the optimum under the env's exact
        # rules its cost is still within the 3 %
        exact = solve_nonlinear_gait(ex.core.model.posture, "power", starts=("frequency-scaled",))
        assert c == pytest.approx(exact.mean_cost, rel=0.03)
        assert exact.mean_cost <= g.mean_cost <= exact.mean_cost * 1.01


def test_optimal_expert_on_leech_power():
    ex, v, c = _swim("swimenv/Leech-v0", 1.6, cost="power")
    assert v == pytest.approx(-0.1, rel=0.02)
    assert c == pytest.approx(ex.optimal.mean_cost, rel=0.03)


def test_optimal_expert_rejects_matched():
    env = gym.make("swimenv/Jellyfish-v0")
    with pytest.raises(ValueError, match="optimal"):
        ExpertPolicy.from_env(env, gait="optimal", matched=True)
    with pytest.raises(ValueError, match="gait must be"):
        ExpertPolicy.from_env(env, gait="best")
