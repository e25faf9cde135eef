"""Fuzzing the envs with bad inputs (hypothesis): > 1,000 generated kwargs, actions, seeds and
options. Each gives either a clear exception (ValueError / TypeError / RuntimeError whose message
names the parameter) or a valid result (observation inside the space, finite reward and infos).
Every case is bounded in time by the kwarg ranges that make() checks (swimenv.envs.core.KWARG_BOUNDS),
not by a timing assertion.

To keep the file fast, kwargs are varied one or two at a time, and envs are built with explicit
``c_ref`` / ``gait_omega`` / ``torque_limit`` (the gait solver is not called).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swimenv.envs.core import KWARG_BOUNDS, SwimmerConfig
from swimenv.envs.swimmer import SwimmerEnv
from swimenv.envs.vector import SwimmerVectorEnv

# no solver: these fix the reward scale, the frequency and the torque limits
NO_SOLVE = {"c_ref": 6.6e-4, "gait_omega": 40.0, "torque_limit": 1e-4}
if "backend" in SwimmerConfig.__dataclass_fields__:
    NO_SOLVE["backend"] = "numpy"  # the reference stepper (the compiled one is tested against it elsewhere)
def FUZZ(n: int):
    """Settings of one fuzz test: ``n`` generated cases, reproducible, no per-case deadline."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.function_scoped_fixture])
KWARGS = ["posture", "target_speed", "cost", "dynamics", "n_links", "actuated", "action_mode", "control_dt",
          "substeps", "episode_seconds", "torque_margin", "torque_limit", "w_cost", "w_speed", "reward_floor",
          "obs_noise", "phase_clock", "reset_noise", "servo_kp", "servo_kd", "servo_margin", "joint_limit",
          "max_rate", "max_speed", "c_ref", "gait_omega", "contact_clearance", "speed_tau", "backend"]
KWARGS = [k for k in KWARGS if k in SwimmerConfig.__dataclass_fields__]
# kwargs that change the derived model (posture, chain): an env with a new value costs a build
MODEL = {"posture", "target_speed", "n_links", "actuated", "dynamics", "cost", "torque_margin", "servo_kp",
         "servo_kd", "servo_margin"}

bad_numbers = st.one_of(
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, 1e308, math.inf, -math.inf, math.nan,
                     5e-324, 2**63, -(2**63), 10**7, 10**30, 1, 2, 3, 17, 100, 101, 1000, 1001]),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(min_value=-(10**20), max_value=10**20),
)
bad_other = st.one_of(
    st.text(max_size=8), st.sampled_from(["1e-3", "nan", "all", "odd", "gait", "power", "u", "", "torque"]),
    st.none(), st.booleans(),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.integers(-3, 40), max_size=5),
    st.builds(lambda n, v: np.full(n, v), st.integers(0, 4), st.floats(allow_nan=True, allow_infinity=True)),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.just(object()), st.just(b"bytes"), st.just(1 + 2j),
)
any_value = st.one_of(bad_numbers, bad_other)


def _assert_clear(exc: BaseException, *names: str) -> None:
    msg = str(exc)
    assert isinstance(exc, (ValueError, TypeError)), f"{type(exc).__name__}: {msg}"
    assert any(n in msg for n in names), f"message does not name {names}: {msg}"
    assert "truth value of an array" not in msg and "could not convert" not in msg, msg


def _check_valid_steps(env, steps: int = 3) -> None:
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
        assert isinstance(r, float) and math.isfinite(r), r
        for k, v in info.items():
            assert v is None or isinstance(v, (bool, str)) or math.isfinite(v), (k, v)
        if term or trunc:
            break


# ---------------------------------------------------------------------------- kwargs
@FUZZ(500)
@given(name=st.sampled_from(KWARGS), value=any_value)
def test_one_bad_kwarg_is_refused_by_name_or_accepted(name, value):
    try:
        cfg = SwimmerConfig.from_kwargs(**{**NO_SOLVE, name: value})
    except (ValueError, TypeError) as exc:
        _assert_clear(exc, name)
        return
    # accepted: within its range, so the env must step with finite results
    if name in MODEL and cfg.n_links > 30:
        return  # (the range check is what this case tests; a big body's model build is slow)
    try:
        env = SwimmerEnv(**{**NO_SOLVE, name: value})
    except ValueError as exc:  # a physical impossibility found while deriving the model (e.g. no springs)
        assert "posture" in str(exc) or "springs" in str(exc) or "stiffness" in str(exc) or name in str(exc), str(exc)
        return
    _check_valid_steps(env)


@FUZZ(150)
@given(a=st.sampled_from(["reward_floor", "torque_margin", "episode_seconds", "max_speed", "w_cost", "w_speed",
                          "control_dt", "gait_omega", "c_ref"]),
       b=st.sampled_from(["joint_limit", "max_rate", "substeps", "obs_noise", "reset_noise", "control_dt"]),
       va=st.sampled_from([1e-300, 1e-6, 1e-3, 0.5, 1.0, 100.0, 1e3, 1e6, 1e300, 1e308]),
       vb=st.sampled_from([1e-12, 1e-6, 1e-3, 0.1, 1.0, 3, 100, 1000]))
def test_extreme_pairs_give_finite_rewards_or_a_clear_error(a, b, va, vb):
    kw = {**NO_SOLVE, a: va, b: int(vb) if b == "substeps" else vb}
    if a == "c_ref" or a == "gait_omega":
        kw[a] = va
    try:
        env = SwimmerEnv(**kw)
    except (ValueError, TypeError) as exc:
        _assert_clear(exc, a, b)
        return
    _check_valid_steps(env, steps=4)


# ---------------------------------------------------------------------------- actions, seeds, options
@pytest.fixture(scope="module")
def env():
    e = SwimmerEnv(**NO_SOLVE)
    e.reset(seed=0)
    return e


@pytest.fixture(scope="module")
def venv():
    return SwimmerVectorEnv(num_envs=8, **NO_SOLVE)


actions = st.one_of(
    st.builds(lambda shape, v: np.full(shape, v), st.sampled_from([(17,), (16,), (18,), (1, 17), (17, 1), (0,), ()]),
              st.floats(allow_nan=True, allow_infinity=True)),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=20),
    bad_other,
)


@FUZZ(250)
@given(action=actions)
def test_bad_actions_are_refused_or_stepped_finitely(env, action):
    if env._needs_reset:
        env.reset(seed=1)
    try:
        obs, r, term, trunc, info = env.step(action)
    except ValueError as exc:
        assert "action" in str(exc), str(exc)
        return
    assert np.shape(action) == (17,) and np.all(np.isfinite(np.asarray(action, dtype=float)))
    assert env.observation_space.contains(obs) and math.isfinite(r)


@FUZZ(100)
@given(shape=st.sampled_from([(17, 8), (8, 17), (8,), (136,), (1, 17), (8, 16), (8, 17, 1), (4, 34)]),
       v=st.floats(-2, 2))
def test_vector_actions_of_the_wrong_shape_are_refused_not_reshaped(venv, shape, v):
    venv.reset(seed=0)
    a = np.full(shape, v)
    if shape == (8, 17):
        obs, r, *_ = venv.step(a)
        assert np.all(np.isfinite(r)) and venv.observation_space.contains(obs)
        return
    with pytest.raises(ValueError, match=r"action must have shape \(8, 17\)"):
        venv.step(a)


seeds = st.one_of(st.integers(-(10**30), 10**30), st.floats(allow_nan=True), st.text(max_size=4), st.booleans(),
                  st.lists(st.integers(-5, 5), max_size=9), st.just(np.int64(3)), st.just(object()), st.none())
options = st.one_of(st.none(), st.text(max_size=3), st.lists(st.integers(), max_size=2),
                    st.dictionaries(st.sampled_from(["from_rest", "reset_mask", "bogus", "seed"]), any_value, max_size=2),
                    st.builds(lambda v: {"from_rest": v}, any_value))


@FUZZ(200)
@given(seed=seeds, opts=options)
def test_reset_seed_and_options_are_checked(env, seed, opts):
    try:
        obs, info = env.reset(seed=seed, options=opts)
    except (TypeError, ValueError) as exc:
        _assert_clear(exc, "seed", "option", "from_rest")
        return
    assert seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0)
    assert opts is None or (isinstance(opts, dict) and isinstance(opts.get("from_rest", False), (bool, np.bool_)))
    assert env.observation_space.contains(obs)


@FUZZ(100)
@given(seed=seeds, opts=options)
def test_vector_reset_seed_and_options_are_checked(venv, seed, opts):
    try:
        obs, info = venv.reset(seed=seed, options=opts)
    except (TypeError, ValueError) as exc:
        _assert_clear(exc, "seed", "option", "from_rest", "reset_mask")
        return
    assert venv.observation_space.contains(obs)


# ---------------------------------------------------------------------------- episode order
def test_step_before_reset_and_after_the_end_raise():
    e = SwimmerEnv(**NO_SOLVE, episode_seconds=0.003)
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(17))
    e.reset(seed=0)
    ends = [e.step(np.zeros(17))[3] for _ in range(3)]
    assert ends == [False, False, True]  # truncated after 3 steps of 1 ms
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(17))
    e.reset(seed=0)
    e.step(np.zeros(17))  # a reset starts a new episode


def test_the_issues_examples():
    e = SwimmerEnv(**NO_SOLVE)
    with pytest.raises(TypeError, match="from_rest"):
        e.reset(options={"from_rest": "no"})
    for kw, name in [({"cost": np.array(["power"])}, "cost"), ({"control_dt": "1e-3"}, "control_dt"),
                     ({"control_dt": 1e-300}, "control_dt"), ({"gait_omega": 1e-300}, "gait_omega"),
                     ({"n_links": 10**6}, "n_links"), ({"substeps": 10**7}, "substeps"),
                     ({"episode_seconds": 1e300}, "episode_seconds"), ({"max_speed": 1e300}, "max_speed"),
                     ({"reward_floor": 1e308, "joint_limit": 1e-12}, "reward_floor"),
                     ({"torque_margin": 1e300}, "torque_margin")]:
        with pytest.raises(ValueError, match=name):
            SwimmerConfig.from_kwargs(**{**NO_SOLVE, **kw})
    assert KWARG_BOUNDS["n_links"] == (2, 100)
