"""DDPG's options beyond the paper: batched collection, TD3's three tricks, n-step returns, logging."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_ddpg import PointEnv, evaluate, make_agent, random_batch, toy_config

from agents.rl.ddpg import DDPG, PLAIN_DDPG, DDPGConfig
from agents.rl.replay import ReplayMemory
from agents.rl.rewards import EnvReward, LinearFeatureReward
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv

TD3 = dict(twin_critics=True, target_noise_std=0.2, target_noise_clip=0.5, policy_delay=2)
SMALL_PADDOCK = dict(n_sheep=3, max_steps=40, success_radius=140.0)  # some episodes succeed early


def paddock_agent(**overrides) -> DDPG:
    cfg = DDPGConfig(**{**PLAIN_DDPG, "learning_starts": 60, "buffer_size": 5_000, "epsilon_decay": 0.8, **overrides})
    return DDPG(make_config(**SMALL_PADDOCK), cfg)


# -- TD3 -------------------------------------------------------------------------------------
def constant_q(net, value: float) -> None:
    last = net.module.net[-1]
    last.weight.data.zero_()
    last.bias.data.fill_(value)


def test_twin_critic_target_is_the_min():
    agent = make_agent(twin_critics=True)
    constant_q(agent.critic_target, 5.0)
    constant_q(agent.critic2_target, 3.0)
    y = agent.td_target(torch.tensor([1.0, 1.0]), torch.zeros(2, 2), torch.tensor([0.0, 1.0]))
    assert torch.allclose(y.squeeze(1), torch.tensor([1.0 + 0.99 * 3.0, 1.0]))
    constant_q(agent.critic2_target, 7.0)
    y = agent.td_target(torch.tensor([0.0]), torch.zeros(1, 2), torch.tensor([0.0]))
    assert torch.allclose(y, torch.tensor([[0.99 * 5.0]]))


def test_target_smoothing_noise_is_clipped():
    agent = make_agent(target_noise_std=1.0, target_noise_clip=0.3)
    noise = agent.target_smoothing_noise(20_000)
    assert noise.shape == (20_000, 2) and float(noise.abs().max()) == pytest.approx(0.3)
    assert float((noise.abs() > 0.2999).float().mean()) > 0.7  # most draws of N(0, 1) are beyond 0.3
    assert float(make_agent(target_noise_std=0.1).target_smoothing_noise(20_000).std()) == pytest.approx(0.1, rel=0.05)
    # the smoothed target action stays in [-1, 1]: with a' = tanh(large) = 1 the noise only lowers it
    agent = make_agent(target_noise_std=1.0, target_noise_clip=0.5)
    last = agent.actor_target.module.net[-1]
    last.weight.data.zero_()
    last.bias.data.fill_(50.0)
    seen = []
    agent.critic_target.kernel.forward = lambda x: seen.append(x.clone()) or [torch.zeros(len(x), 1)]
    agent.td_target(torch.zeros(256), torch.zeros(256, 2), torch.zeros(256))
    actions = seen[0][:, 2:]
    assert actions.max() <= 1.0 and actions.min() >= 0.5 and actions.min() < 0.9


def test_actor_and_targets_update_only_every_policy_delay_critic_updates():
    agent = make_agent(twin_critics=True, policy_delay=3)
    changed = {name: [] for name in ("actor", "critic", "critic2", "actor_target", "critic_target", "critic2_target")}
    for step in range(6):
        batch = random_batch(step)
        agent.replay.sample = lambda reward_fn, b=batch: b
        before = {name: getattr(agent, name).params.clone() for name in changed}
        agent.update()
        for name in changed:
            changed[name].append(not torch.equal(before[name], getattr(agent, name).params))
    assert changed["critic"] == changed["critic2"] == [True] * 6
    for name in ("actor", "actor_target", "critic_target", "critic2_target"):
        assert changed[name] == [False, False, True, False, False, True], name
    assert agent.updates == 6


# -- n-step returns --------------------------------------------------------------------------
def nstep_memory(n: int = 3, gamma: float = 0.5) -> ReplayMemory:
    """Slots 0-3: an episode s0..s4 with rewards 1, 2, 4, 8, terminated at s4; slots 4-5: an
    episode t0..t2 with rewards 1, 1 cut by a time limit; slot 6: the first step of a third one."""
    memory = ReplayMemory(16, 1, 1, batch_size=7, rng=np.random.default_rng(0), n_step=n, gamma=gamma)
    for k, r in enumerate((1.0, 2.0, 4.0, 8.0)):
        memory.add(np.array([k]), np.array([0.0]), r, np.array([k + 1]), k == 3)
    for k in range(2):
        memory.add(np.array([10 + k]), np.array([0.0]), 1.0, np.array([11 + k]), False)
    memory.add(np.array([20]), np.array([0.0]), 3.0, np.array([21]), False)
    return memory


def test_n_step_return_against_hand_computed_values():
    memory = nstep_memory()
    obs, actions, rewards, next_obs, terminated, discount = memory.gather(np.arange(7), EnvReward())
    np.testing.assert_allclose(
        rewards.numpy(), [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4 + 0.25 * 8, 4 + 0.5 * 8, 8, 1.5, 1, 3]
    )
    np.testing.assert_array_equal(next_obs.numpy()[:, 0], [3, 4, 4, 4, 12, 12, 21])
    np.testing.assert_array_equal(terminated.numpy(), [0, 1, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(discount.numpy(), [0.125, 0.125, 0.25, 0.5, 0.25, 0.5, 0.5])
    np.testing.assert_array_equal(obs.numpy()[:, 0], [0, 1, 2, 3, 10, 11, 20])
    assert actions.shape == (7, 1)


def test_n_step_rewards_are_recomputed_from_stored_states():
    memory = nstep_memory()
    reward = LinearFeatureReward(lambda s: np.asarray(s), np.array([1.0]))  # R(s') = s'
    _, _, rewards, *_ = memory.gather(np.array([0, 4]), reward)
    np.testing.assert_allclose(rewards.numpy(), [1 + 0.5 * 2 + 0.25 * 3, 11 + 0.5 * 12])
    reward.theta = np.array([-1.0], np.float32)  # a new AL-IRL iteration
    _, _, rewards, *_ = memory.gather(np.array([0, 4]), reward)
    np.testing.assert_allclose(rewards.numpy(), [-2.75, -17.0])


def test_n_step_follows_each_paddock_in_interleaved_storage():
    memory = ReplayMemory(8, 1, 1, batch_size=2, rng=np.random.default_rng(0), n_step=2, gamma=0.5)
    for k in range(3):  # two paddocks stepped together: paddock i's successor is 2 slots later
        memory.add(np.array([k]), np.array([0.0]), 1.0, np.array([k + 1]), False, next_offset=2)
        memory.add(np.array([100 + k]), np.array([0.0]), 10.0, np.array([101 + k]), False, next_offset=2)
    _, _, rewards, next_obs, _, discount = memory.gather(np.array([0, 1, 4, 5]), EnvReward())
    np.testing.assert_allclose(rewards.numpy(), [1.5, 15, 1, 10])
    np.testing.assert_array_equal(next_obs.numpy()[:, 0], [2, 102, 3, 103])  # the newest steps have no successor yet
    np.testing.assert_allclose(discount.numpy(), [0.25, 0.25, 0.5, 0.5])


def test_n_step_td_target_uses_the_sample_discount():
    agent = make_agent(n_step=3)
    constant_q(agent.critic_target, 4.0)
    y = agent.td_target(
        torch.tensor([1.0, 1.0]), torch.zeros(2, 2), torch.tensor([0.0, 0.0]), torch.tensor([0.5, 0.25])
    )
    assert torch.allclose(y.squeeze(1), torch.tensor([3.0, 2.0]))


# -- batched collection ----------------------------------------------------------------------
def test_batched_collection_plays_the_reported_episodes():
    agent = paddock_agent(n_envs=4)
    agent.learn(400, progress=False)
    log, memory = agent.log, agent.replay
    assert agent.global_step == 400 and agent.updates == 400 - 60  # one update per env step
    assert sorted(log.episode_seeds) == list(range(len(log.episode_seeds)))  # seed + k, each k once
    assert agent.episodes_started == agent.episodes + 4
    env = ShepherdEnv(make_config(**SMALL_PADDOCK))
    for seed, length, ret, success in zip(
        log.episode_seeds, log.episode_lengths, log.episode_returns, log.episode_successes
    ):
        obs, _ = env.reset(seed=seed)
        (slot,) = np.flatnonzero((memory.obs[:400] == obs).all(axis=1))  # the episode's first transition
        total = 0.0
        for t in range(length):  # the stored actions replay the episode on a single env, stride 4
            obs, reward, terminated, truncated, info = env.step(memory.actions[slot + 4 * t])
            assert np.array_equal(obs, memory.next_obs[slot + 4 * t])
            total += reward
        assert terminated or truncated
        assert total == pytest.approx(ret) and bool(info["success"]) == success


def test_batched_collection_is_deterministic():
    a, b = paddock_agent(n_envs=3, seed=2), paddock_agent(n_envs=3, seed=2)
    for agent in (a, b):
        agent.learn(240, progress=False)
    assert torch.equal(a.actor.params, b.actor.params)
    assert a.log.to_dict() | {"wall_time": 0} == b.log.to_dict() | {"wall_time": 0}


# -- checkpoints -----------------------------------------------------------------------------
def assert_same_state(a: DDPG, b: DDPG) -> None:
    for name in a._network_names():
        assert torch.equal(getattr(a, name).params, getattr(b, name).params), name
    assert a.global_step == b.global_step and a.updates == b.updates and a.episodes == b.episodes
    assert a.log.episode_returns == b.log.episode_returns and a.log.episode_seeds == b.log.episode_seeds


def test_td3_n_step_agent_resumes_exactly(tmp_path):
    def env_fn():
        return PointEnv(max_steps=20, goal_radius=0.05)

    cfg = toy_config(n_step=3, **TD3)
    straight = DDPG(cfg=cfg, env_fn=env_fn)
    straight.learn(500, progress=False)
    first = DDPG(cfg=cfg, env_fn=env_fn)
    first.learn(250, progress=False, checkpoint_dir=tmp_path / "ck")
    resumed = DDPG.load(tmp_path / "ck", env_fn=env_fn)
    assert resumed.cfg == cfg and resumed.critic2 is not None
    resumed.learn(250, progress=False)
    assert_same_state(straight, resumed)


def test_batched_td3_agent_resumes_mid_episode_exactly(tmp_path):
    straight = paddock_agent(n_envs=3, **TD3)
    straight.learn(300, progress=False)
    first = paddock_agent(n_envs=3, **TD3)
    first.learn(150, progress=False, checkpoint_dir=tmp_path / "ck")
    assert len(set(first._episode_length.tolist())) > 1  # the paddocks stopped at different steps
    resumed = DDPG.load(tmp_path / "ck")
    assert np.array_equal(resumed._obs, first._obs) and np.array_equal(resumed._episode_seed, first._episode_seed)
    resumed.learn(150, progress=False)
    assert_same_state(straight, resumed)


# -- options and logging ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("n_envs", 0),
        ("policy_delay", 0),
        ("n_step", 0),
        ("n_step", 2.0),
        ("twin_critics", 1),
        ("target_noise_std", -0.1),
        ("target_noise_clip", math.nan),
    ],
)
def test_bad_option_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        DDPGConfig(**{field: value})


def test_batched_collection_needs_the_shepherd_env():
    with pytest.raises(ValueError, match="n_envs"):
        make_agent(n_envs=2)


class RecordingLogger:
    def __init__(self) -> None:
        self.scalars: dict[str, list[tuple[int, float]]] = {}

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.setdefault(tag, []).append((step, value))

    def info(self, text: str) -> None:
        raise AssertionError("DDPG reports scalars only")


def test_learn_logs_episodes_and_losses():
    agent, logger = make_agent(env=PointEnv(max_steps=30, goal_radius=0.0)), RecordingLogger()
    agent.learn(1_500, progress=False, logger=logger)  # 1,300 updates: one loss report
    s = logger.scalars
    assert [step for step, _ in s["ddpg/episode_length"]] == list(range(30, 1_501, 30))
    assert [v for _, v in s["ddpg/episode_return"]] == pytest.approx(agent.log.episode_returns)
    assert {v for _, v in s["ddpg/success"]} == {0.0}
    assert [step for step, _ in s["ddpg/critic_loss"]] == [1_200] and s["ddpg/critic_loss"][0][1] > 0
    assert s["ddpg/epsilon"] == [(1_200, pytest.approx(0.8**39))]


def test_td3_with_n_step_learns_point_task():
    agent = make_agent(n_step=3, **TD3)
    agent.learn(3_000, progress=False)
    assert evaluate(agent.policy()) >= 0.9
