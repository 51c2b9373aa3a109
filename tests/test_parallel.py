"""The PettingZoo parallel env: API test, per-agent observations, shared reward."""

from __future__ import annotations

import numpy as np
import pytest

import shepherd_phys
from shepherd_phys.env import ShepherdEnv

pettingzoo_test = pytest.importorskip("pettingzoo.test")


@pytest.mark.parametrize("n_dogs", [1, 3])
def test_parallel_api(n_dogs):
    pettingzoo_test.parallel_api_test(shepherd_phys.parallel_env(n_dogs=n_dogs), num_cycles=300)


def test_agents_observe_their_row_and_share_the_reward():
    env = shepherd_phys.parallel_env(n_dogs=3, n_sheep=20)
    assert env.possible_agents == ["dog_0", "dog_1", "dog_2"]
    obs, _ = env.reset(seed=4)
    assert all(o.shape == (10,) for o in obs.values())
    np.testing.assert_array_equal(np.stack([obs[a] for a in env.possible_agents]), env.state())
    actions = {a: np.array([0.0, -1.0], np.float32) for a in env.agents}
    obs, rewards, *_ = env.step(actions)
    inner = env.env
    np.testing.assert_allclose(obs["dog_1"][:2], inner.dog_positions[1] - inner.gcm, atol=1e-4)
    np.testing.assert_allclose(obs["dog_1"][6:8], inner.dog_positions[0] - inner.dog_positions[1], atol=1e-4)
    assert len(set(rewards.values())) == 1 and rewards["dog_0"] == inner.last_reward
    with pytest.raises(ValueError, match="lack agents"):
        env.step({"dog_0": np.zeros(2, np.float32)})


def test_one_dog_parallel_env_replays_the_gymnasium_env():
    par, single = shepherd_phys.parallel_env(n_sheep=10), ShepherdEnv(n_sheep=10)
    obs, _ = par.reset(seed=9)
    ref, _ = single.reset(seed=9)
    rng = np.random.default_rng(0)
    for _ in range(50):
        np.testing.assert_array_equal(obs["dog_0"], ref)
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, rewards, *_ = par.step({"dog_0": action})
        ref, reward, *_ = single.step(action)
        assert rewards["dog_0"] == reward
