"""swimenv demos (issue 12): the expert recorded as a Minari dataset that minari loads, whose
episodes the env reproduces from the recorded seeds and actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

minari = pytest.importorskip("minari")

from swimenv.cli import main  # noqa: E402
from swimenv.rl.demos import record_demos  # noqa: E402


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    res = record_demos("swimenv/Jellyfish-v0", 3, out, seed=5, env_kwargs={"episode_seconds": 0.2})
    return out, res


def test_dataset_loads_and_has_every_step(demos, monkeypatch):
    out, res = demos
    assert res.episodes == 3 and res.steps == 3 * 200 and res.terminated == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    ds = minari.load_dataset(res.dataset_id)
    assert ds.total_episodes == 3 and ds.total_steps == 600
    for ep in ds.iterate_episodes():
        assert ep.observations.shape == (201, 40) and ep.actions.shape == (200, 17)
        assert not ep.terminations.any() and ep.truncations[-1] and not ep.truncations[:-1].any()
        assert np.all(np.abs(ep.actions) <= 1.0)
        assert set(ep.infos) >= {"v_x", "power", "cost_rate", "self_contact"}
    env = ds.recover_environment()
    assert env.spec.id == "swimenv/Jellyfish-v0" and env.spec.kwargs["episode_seconds"] == 0.2


def test_replaying_the_actions_reproduces_the_episode(demos, monkeypatch):
    """The dataset is the env's: a single env seeded as recorded, fed the recorded actions, gives the
    recorded observations and rewards (float32 observations: to their rounding)."""
    out, res = demos
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    ds = minari.load_dataset(res.dataset_id)
    ep = next(iter(ds.iterate_episodes(episode_indices=[1])))
    (meta,) = list(ds.storage.get_episode_metadata([1]))
    assert int(meta["seed"]) == 6  # seed + i
    env = gym.make("swimenv/Jellyfish-v0", episode_seconds=0.2)
    obs, _ = env.reset(seed=int(meta["seed"]))
    np.testing.assert_array_equal(obs, ep.observations[0])
    for t in range(len(ep.actions)):
        obs, r, *_ = env.step(ep.actions[t])
        np.testing.assert_allclose(obs, ep.observations[t + 1], rtol=1e-6, atol=1e-7)
        assert r == pytest.approx(ep.rewards[t], rel=1e-9, abs=1e-12)


def test_existing_dataset_and_bad_input_are_refused(demos, capsys):
    out, res = demos
    with pytest.raises(ValueError, match="exists"):
        record_demos("swimenv/Jellyfish-v0", 3, out, seed=5, env_kwargs={"episode_seconds": 0.2})
    with pytest.raises(ValueError, match="episodes"):
        record_demos("swimenv/Jellyfish-v0", 0, out)
    with pytest.raises(ValueError, match="gait"):
        record_demos("swimenv/Jellyfish-v0", 1, out, gait="best")
    assert main(["demos", "--env", "CartPole-v1", "--episodes", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--env" in err[0] and "swimenv id" in err[0]
