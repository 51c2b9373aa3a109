"""Episodes run in the batched env against the same episodes run on the single env: bit for bit."""

import numpy as np
import pytest
import torch

from agents.data.demonstrations import Demonstrations, record_demonstrations
from agents.evaluation.metrics import evaluate
from agents.irl.feature_expectations import feature_expectations, policy_feature_expectations
from agents.rl.networks import Actor, ActorPolicy, NumpyActor
from shepherd_phys.batch_rollout import batchable, rollout_episodes, run_batched_episodes
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import RandomPolicy, StrombomShepherd
from shepherd_phys.rollout import run_episodes
from shepherd_phys.team import MultiShepherd

# A near target and a short time limit: episodes end by success and by truncation, at
# different steps, so paddocks start new seeds while others still run.
CONFIG = make_config(n_sheep=10, target=(110.0, 110.0), success_radius=10.0, max_steps=120)


def single_env_episodes(config, policy, n, seed):
    env = ShepherdEnv(config)
    try:
        return run_episodes(env, policy, n, seed, progress=False)
    finally:
        env.close()


def assert_same_episodes(batched, single):
    assert [e.seed for e in batched] == [e.seed for e in single]
    for a, b in zip(batched, single):
        for name in ("observations", "actions", "rewards", "dog_positions", "gcm_positions"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.shape == y.shape, (a.seed, name)
            np.testing.assert_array_equal(x, y, err_msg=f"seed {a.seed}: {name}")
        assert (a.success, a.terminated, a.truncated) == (b.success, b.terminated, b.truncated), a.seed
        assert a.contacts == b.contacts and list(a.contacts) == list(b.contacts), a.seed


def actor_policy(seed=0):
    torch.manual_seed(seed)
    actor = Actor(6, 2)
    with torch.no_grad():  # a steeper actor than the initial one, so that episodes differ
        for p in actor.parameters():
            p.mul_(4.0)
    return ActorPolicy(actor, name="actor")


def test_numpy_actor_batch_rows_are_the_single_observation_actions():
    forward = NumpyActor(actor_policy().actor)
    obs = np.random.default_rng(0).normal(0.0, 60.0, (3000, 6)).astype(np.float32)
    rows = np.stack([forward(o) for o in obs])
    for b in (1, 2, 7, 64, 3000):
        np.testing.assert_array_equal(forward(obs[:b]), rows[:b])


@pytest.mark.parametrize("num_envs", [1, 3, 64])
def test_actor_episodes_match_the_single_env(num_envs):
    policy = actor_policy()
    batched = run_batched_episodes(CONFIG, policy, 7, seed=40, num_envs=num_envs, progress=False)
    single = single_env_episodes(CONFIG, policy, 7, seed=40)
    assert_same_episodes(batched, single)
    assert {e.terminated for e in single} == {True, False}  # both endings occur


@pytest.mark.parametrize("policy_class", [PlannerShepherd, MultiShepherd, StrombomShepherd, RandomPolicy])
def test_per_paddock_policies_match_the_single_env(policy_class):
    def make():
        return RandomPolicy() if policy_class is RandomPolicy else policy_class(CONFIG)

    assert batchable(make(), CONFIG)
    batched = rollout_episodes(CONFIG, make(), 6, seed=3, progress=False, num_envs=4)
    single = single_env_episodes(CONFIG, make(), 6, seed=3)
    assert_same_episodes(batched, single)


def test_demonstrations_are_the_single_env_episodes():
    config = CONFIG.replace(max_steps=30)
    demos = record_demonstrations(config, n_episodes=5, seed=7, progress=False)
    single = single_env_episodes(config, PlannerShepherd(config), 5, seed=7)
    assert_same_episodes(demos.episodes(), Demonstrations.from_episodes(single, config, "planner").episodes())
    assert {e.terminated for e in single} == {True, False}  # both endings occur


def test_evaluate_and_feature_expectations_run_batched_and_match_the_single_env():
    policy = actor_policy(1)
    assert batchable(policy, CONFIG)
    result = evaluate(policy, CONFIG, episodes=5, seed=5000, progress=False)
    single = single_env_episodes(CONFIG, policy, 5, seed=5000)
    assert_same_episodes(result.episodes, single)

    def phi(obs):
        return np.asarray(obs, dtype=np.float64)[:, :3]

    mu, episodes = policy_feature_expectations(CONFIG, policy, phi, 5, seed=5000, progress=False)
    assert_same_episodes(episodes, single)
    np.testing.assert_array_equal(mu, feature_expectations(phi, single))


class EnvReader:
    """A policy that reads more of the env than a paddock shows (its step count)."""

    name = "env-reader"

    def reset(self, seed=None):
        pass

    def act(self, obs, env):
        return np.array([np.cos(env.step_count), np.sin(env.step_count)], dtype=np.float32)


def test_other_and_multi_dog_policies_stay_on_the_single_env():
    two_dogs = CONFIG.replace(n_dogs=2)
    assert not batchable(EnvReader(), CONFIG)
    assert not batchable(actor_policy(), two_dogs)
    assert not batchable(MultiShepherd(two_dogs), two_dogs)
    with pytest.raises(ValueError, match="batched"):
        run_batched_episodes(CONFIG, EnvReader(), 2, seed=0)
    short = CONFIG.replace(max_steps=15)
    episodes = rollout_episodes(short, EnvReader(), 2, seed=0, progress=False)
    assert_same_episodes(episodes, single_env_episodes(short, EnvReader(), 2, seed=0))
    team = rollout_episodes(two_dogs.replace(max_steps=15), MultiShepherd(two_dogs), 2, seed=0, progress=False)
    assert [e.actions.shape[1:] for e in team] == [(2, 2)] * 2  # one action per dog
