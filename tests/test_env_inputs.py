"""Inputs the envs used to accept silently or answer with someone else's message (issue 19).

Each case here was accepted (or gave numpy's message) before: a complex action lost its imaginary
part, ``"0.5"`` strings and masked arrays were stepped, ``gait_amplitude=b'1'`` / ``np.True_`` became
1.0, ``gait_center=np.array(...)`` raised "truth value of an array is ambiguous", the vector env with
``autoreset_mode=DISABLED`` kept stepping an ended body, a gait-mode shape error named only the
shapes, and ``num_envs=10**8`` tried to allocate ~30 GB. Now each is a ``TypeError`` / ``ValueError``
(or ``RuntimeError`` for the episode order) whose message names the argument and what it allows.
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from swimenv.envs.config import SwimmerArgumentTypeError, SwimmerConfig
from swimenv.envs.swimmer import ActionTypeError, SwimmerEnv, validate_actions
from swimenv.envs.vector import MAX_NUM_ENVS, SwimmerVectorEnv

# no solver: these fix the reward scale, the frequency and the torque limits (fast to build)
NO_SOLVE = {"c_ref": 6.6e-4, "gait_omega": 40.0, "torque_limit": 1e-4, "backend": "numpy"}


@pytest.fixture(scope="module")
def env():
    e = SwimmerEnv(**NO_SOLVE)
    e.reset(seed=0)
    return e


# ---------------------------------------------------------------------------- actions
BAD_ACTIONS = {
    "complex": (np.zeros(17) + 0.5j, "complex"),
    "complex, zero imaginary part": (np.zeros(17, dtype=complex), "complex"),
    "numeric strings": (["0.5"] * 17, "strings"),
    "a string array": (np.array(["0"] * 17), "strings"),
    "bytes": (np.array([b"0"] * 17), "bytes"),
    "masked array": (np.ma.masked_array(np.zeros(17), mask=[True] + [False] * 16), "masked"),
    "booleans": (np.ones(17, dtype=bool), "booleans"),
    "objects": (np.array([object()] * 17), "objects"),
    "ragged": ([[0.0], [0.0, 1.0]], "action"),
}


@pytest.mark.parametrize("case", list(BAD_ACTIONS))
def test_non_real_actions_are_refused_naming_action(env, case):
    action, word = BAD_ACTIONS[case]
    y = env.unwrapped.state
    with pytest.raises(ActionTypeError, match=word) as info:
        env.step(action)
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)
    assert "action" in str(info.value)
    np.testing.assert_array_equal(env.unwrapped.state, y)  # nothing was stepped


def test_non_real_actions_are_refused_by_the_vector_env():
    venv = SwimmerVectorEnv(num_envs=2, **NO_SOLVE)
    venv.reset(seed=0)
    for action in (np.zeros((2, 17)) + 1j, np.ma.masked_array(np.zeros((2, 17))), np.full((2, 17), "0")):
        with pytest.raises(ActionTypeError, match="action"):
            venv.step(action)


def test_real_actions_of_any_real_dtype_give_the_same_step():
    """float32, float64, int arrays and lists of Python numbers: the same clipped float64 action."""
    ref = np.clip(np.array([0.5, -2.0, 1.0] + [0.0] * 14), -1, 1)
    for a in (ref.astype(np.float32), ref, [0.5, -2, 1] + [0] * 14, np.array([0, -3, 1] + [0] * 14)):
        out = validate_actions(a, (17,))
        assert out.dtype == np.float64 and out.shape == (17,)
        assert np.all(np.abs(out) <= 1.0)
    np.testing.assert_array_equal(validate_actions([0.5, -2.0, 1.0] + [0.0] * 14, (17,)), ref)
    a = np.array([3.0] * 17)
    validate_actions(a, (17,))
    assert a[0] == 3.0  # the caller's array is not clipped in place


def test_two_envs_step_alike_for_float32_and_list_actions():
    e1, e2 = SwimmerEnv(**NO_SOLVE), SwimmerEnv(**NO_SOLVE)
    e1.reset(seed=3)
    e2.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(-1, 1, 17).astype(np.float32)
        o1, r1, *_ = e1.step(a)
        o2, r2, *_ = e2.step([float(x) for x in a])
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_gait_mode_shape_error_names_the_mode_and_its_sizes():
    """evaluate ... --env-kwarg action_mode=gait with a torque policy: the message said only
    "action must have shape (1, 35), got (1, 17)"."""
    venv = SwimmerVectorEnv(num_envs=1, action_mode="gait", **NO_SOLVE)
    venv.reset(seed=0)
    with pytest.raises(ValueError) as info:
        venv.step(np.zeros((1, 17)))
    msg = str(info.value)
    assert "action must have shape (1, 35)" in msg and "got (1, 17)" in msg
    assert "action_mode='gait'" in msg and "gait_harmonics K = 1" in msg and "17 joints" in msg
    e = SwimmerEnv(action_mode="gait", gait_harmonics=2, **NO_SOLVE)
    e.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(69,\) for action_mode='gait' \(2 K l \+ 1 = 69"):
        e.step(np.zeros(17))
    t = SwimmerEnv(**NO_SOLVE)
    t.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(17,\) for action_mode='torque' \(one entry per actuated joint: 17\)"):
        t.step(np.zeros(35))


# ---------------------------------------------------------------------------- kwargs
WRONG_TYPES = [b"1", np.True_, True, 1j, np.complex128(1.0), "1", np.array([1.0, 2.0]), [1.0], object()]
REAL_KWARGS = {  # name: words of the allowed range the message must state
    "gait_amplitude": "(0, 2 pi]",
    "gait_omega_range": "(1, 100]",
    "w_cost": "[0, 1e+06]",
    "episode_seconds": "10000]",
    "control_dt": "0.1",
    "target_speed": "|v| <= 1",
    "speed_tau": "real number or None",
    "contact_clearance": "real number or None",
    "c_ref": "1e+30",
}


@pytest.mark.parametrize("name", list(REAL_KWARGS))
@pytest.mark.parametrize("value", WRONG_TYPES, ids=lambda v: type(v).__name__)
def test_wrongly_typed_real_kwargs_raise_type_error_naming_them(name, value):
    with pytest.raises(TypeError) as info:
        SwimmerConfig.from_kwargs(**{**NO_SOLVE, name: value})
    msg = str(info.value)
    assert isinstance(info.value, SwimmerArgumentTypeError) and isinstance(info.value, ValueError)
    assert msg.startswith(name) and REAL_KWARGS[name] in msg, msg
    assert "truth value" not in msg and "float() argument" not in msg, msg


@pytest.mark.parametrize("name,value", [("n_links", 18.0), ("n_links", np.True_), ("substeps", 1j),
                                        ("gait_harmonics", np.True_), ("gait_harmonics", 2.0),
                                        ("n_links", b"18"), ("cost", 3), ("dynamics", np.array(["bilinear"])),
                                        ("torque_limit", [1j] * 17), ("torque_limit", b"1"),
                                        ("backend", 1)])
def test_wrongly_typed_integer_and_choice_kwargs(name, value):
    with pytest.raises(TypeError, match=f"^{name} must be"):
        SwimmerConfig.from_kwargs(**{**NO_SOLVE, name: value})


def test_the_issue_examples_of_gait_amplitude():
    for value, shown in ((b"1", "b'1' (bytes)"), (np.True_, "(bool)"), (1j, "1j (complex)")):
        with pytest.raises(TypeError, match=r"gait_amplitude must be a real phasor bound in \(0, 2 pi\] rad") as e:
            SwimmerConfig.from_kwargs(**{**NO_SOLVE, "gait_amplitude": value})
        assert shown in str(e.value)
    # accepted: real numbers of any numeric type, 0-d arrays too
    for v in (1, 1.0, np.float32(1.0), np.int64(1), np.array(1.0)):
        assert SwimmerConfig.from_kwargs(**{**NO_SOLVE, "gait_amplitude": v}).gait_amplitude == 1.0


def test_gait_center_array_gets_a_clear_error():
    with pytest.raises(TypeError) as info:
        SwimmerConfig.from_kwargs(**{**NO_SOLVE, "gait_center": np.array([0.1, 0.2])})
    msg = str(info.value)
    assert "gait_center must be the string 'zero'" in msg and "'paper'" in msg and "array of shape (2,)" in msg
    assert "truth value" not in msg
    with pytest.raises(ValueError, match="gait_center must be the string 'zero'"):
        SwimmerConfig.from_kwargs(**{**NO_SOLVE, "gait_center": "bogus"})


# ---------------------------------------------------------------------------- sizes
def test_num_envs_is_bounded_before_anything_is_allocated():
    import time

    t0 = time.perf_counter()
    for bad in (10**8, MAX_NUM_ENVS + 1, 0, -1):
        with pytest.raises(ValueError, match=rf"num_envs must be an integer in \[1, {MAX_NUM_ENVS}\]"):
            SwimmerVectorEnv(num_envs=bad, **NO_SOLVE)
    for bad in (np.True_, 2.0, "8"):
        with pytest.raises(TypeError, match="num_envs must be an integer"):
            SwimmerVectorEnv(num_envs=bad, **NO_SOLVE)
    assert time.perf_counter() - t0 < 5.0  # refused at once, not after an allocation
    assert MAX_NUM_ENVS == 65536


def test_gym_make_vec_refuses_huge_num_envs():
    import gymnasium as gym

    import swimenv  # noqa: F401

    with pytest.raises(ValueError, match="num_envs must be an integer in"):
        gym.make_vec("swimenv/Jellyfish-v0", num_envs=10**8, vectorization_mode="vector_entry_point", **NO_SOLVE)


def test_bad_autoreset_mode_names_itself():
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        SwimmerVectorEnv(num_envs=2, autoreset_mode="bogus", **NO_SOLVE)


# ---------------------------------------------------------------------------- episode order
def test_disabled_autoreset_refuses_an_ended_body_like_the_single_env():
    kw = {**NO_SOLVE, "episode_seconds": 0.003}
    single = SwimmerEnv(**kw)
    single.reset(seed=0)
    venv = SwimmerVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.DISABLED, **kw)
    venv.reset(seed=0)
    a = np.zeros((2, 17))
    for k in range(3):
        _, _, _, tr_s, _ = single.step(a[0])
        _, _, _, tr_v, _ = venv.step(a)
        assert tr_s == (k == 2) and list(tr_v) == [k == 2, k == 2]
    with pytest.raises(RuntimeError, match="reset"):
        single.step(a[0])
    y = venv.unwrapped.core.y.copy()
    with pytest.raises(RuntimeError, match=r"sub-env\(s\) 0, 1 ended their episode .*reset_mask"):
        venv.step(a)
    np.testing.assert_array_equal(venv.unwrapped.core.y, y)  # not stepped
    # resetting one body is not enough; resetting both is
    venv.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(RuntimeError, match=r"sub-env\(s\) 1 ended"):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([False, True])})
    _, _, term, trunc, _ = venv.step(a)
    assert not term.any() and not trunc.any()


def test_disabled_autoreset_refuses_a_terminated_body():
    venv = SwimmerVectorEnv(num_envs=2, autoreset_mode="disabled", max_rate=1e-3, **NO_SOLVE)
    venv.reset(seed=0)
    ended = False
    for _ in range(20):
        _, r, term, trunc, info = venv.step(np.ones((2, 17)))
        if term.any():
            ended = True
            break
    assert ended and info["diverged"].any()
    with pytest.raises(RuntimeError, match="ended their episode"):
        venv.step(np.ones((2, 17)))
