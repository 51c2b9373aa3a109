"""DDPG: the hand-written update against autograd, targets, replay, learning, resume, determinism."""

from __future__ import annotations

from argparse import Namespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from gymnasium import spaces

from agents.checkpoint import save_checkpoint
from agents.rl.ddpg import DDPG, PLAIN_DDPG, DDPGConfig, FlatAdam, load_actor
from agents.rl.networks import Actor, ActorPolicy, Critic, MLPKernel, flatten_parameters
from agents.rl.replay import ReplayMemory
from agents.rl.rewards import EnvReward, LinearFeatureReward
from shepherd_cli.commands import train_ddpg as cli_train


class PointEnv:
    """A 2-D point that must reach the origin: a tiny continuous task DDPG solves in seconds.

    Start uniform in [-1, 1]^2; action = velocity (0.2 per step at |a| = 1); reward = -distance,
    +1 and termination within 0.1 of the origin; truncation after ``max_steps``. With
    ``goal_radius=0`` it never terminates (every episode ends by truncation).
    """

    observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self, max_steps: int = 30, goal_radius: float = 0.1) -> None:
        self.max_steps, self.goal_radius = max_steps, goal_radius

    def reset(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)
        self.pos = self.rng.uniform(-1.0, 1.0, 2)
        self.t = 0
        return self.pos.astype(np.float32), {}

    def step(self, action):
        self.pos = np.clip(self.pos + 0.2 * np.clip(action, -1.0, 1.0), -2.0, 2.0)
        self.t += 1
        distance = float(np.linalg.norm(self.pos))
        terminated = distance < self.goal_radius
        reward = -distance + (1.0 if terminated else 0.0)
        truncated = self.t >= self.max_steps and not terminated
        return self.pos.astype(np.float32), reward, terminated, truncated, {"success": terminated}


def toy_config(**overrides) -> DDPGConfig:
    base = dict(
        obs_scale=1.0,
        actor_lr=1e-3,
        critic_lr=1e-3,
        learning_starts=200,
        buffer_size=10_000,
        epsilon_decay=0.8,
        noise_std=0.2,
        seed=0,
        **PLAIN_DDPG,  # the toy env is not ShepherdPhys: one env, and the plain update these tests check
    )
    return DDPGConfig(**{**base, **overrides})


def make_agent(env=None, **overrides) -> DDPG:
    return DDPG(cfg=toy_config(**overrides), env_fn=lambda: env or PointEnv())


def random_batch(seed: int = 0, batch: int = 64):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(batch, 2, generator=g)
    actions = torch.rand(batch, 2, generator=g) * 2 - 1
    rewards = torch.randn(batch, generator=g)
    next_obs = torch.randn(batch, 2, generator=g)
    terminated = (torch.rand(batch, generator=g) < 0.3).float()
    return obs, actions, rewards, next_obs, terminated


# -- networks ------------------------------------------------------------------------------
def test_kernel_gradients_match_autograd():
    torch.manual_seed(0)
    critic = Critic(6, 2, (32, 16), obs_scale=1.0)
    x = torch.randn(64, 8)
    grad_out = torch.randn(64, 1)
    x_ref = x.clone().requires_grad_()
    (critic.net(x_ref) * grad_out).sum().backward()
    ref = [p.grad.clone() for p in critic.parameters()]

    _flat, _grads, views = flatten_parameters(critic)
    kernel = MLPKernel(critic.net, views)
    acts = kernel.forward(x)
    dx = kernel.backward(acts, grad_out, param_grads=True)
    assert torch.allclose(acts[-1], critic.net(x))
    assert torch.allclose(dx, x_ref.grad, atol=1e-6)
    for mine, theirs in zip(views, ref):
        assert torch.allclose(mine, theirs, atol=1e-5)


def test_actor_policy_matches_torch_forward():
    torch.manual_seed(1)
    actor = Actor(6, 2)
    policy = ActorPolicy(actor, "test")
    obs = np.random.default_rng(0).normal(0, 60, (10, 6)).astype(np.float32)
    with torch.no_grad():
        expected = actor(torch.from_numpy(obs)).numpy()
    for row, want in zip(obs, expected):
        action = policy.act(row, None)
        assert action.shape == (2,) and action.dtype == np.float32
        np.testing.assert_allclose(action, want, atol=1e-5)
    assert policy.name == "test" and np.all(np.abs(expected) <= 1)


def test_actor_saturation_counts_pre_tanh_outputs_beyond_the_threshold():
    actor = Actor(2, 2, (4,), obs_scale=1.0)
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()
        actor.net[-1].bias.copy_(torch.tensor([5.0, -2.0]))  # one output beyond +-3, one within
    obs = torch.randn(7, 2)
    assert actor.saturation(obs) == 0.5
    assert actor.saturation(obs, threshold=1.0) == 1.0
    assert actor.saturation(obs, threshold=6.0) == 0.0


def test_flat_adam_matches_torch_adam():
    torch.manual_seed(0)
    ref = torch.randn(50, requires_grad=True)
    mine = ref.detach().clone()
    grads = torch.zeros(50)
    ours, theirs = FlatAdam(mine, grads, lr=1e-2), torch.optim.Adam([ref], lr=1e-2)
    for _ in range(5):
        g = torch.randn(50)
        grads.copy_(g)
        ours.step()
        ref.grad = g.clone()
        theirs.step()
    assert torch.allclose(mine, ref.detach(), atol=1e-6)


# -- the update ----------------------------------------------------------------------------
@pytest.mark.parametrize("pre_activation_weight", [0.0, 0.5])
def test_update_matches_autograd_reference(pre_activation_weight):
    """Critic step, actor step through the updated critic (plus rlkit's pre-activation penalty
    lambda * mean ||u||^2 when lambda > 0), Polyak update (as SB3 / CleanRL)."""
    agent = make_agent(tau=0.1, pre_activation_weight=pre_activation_weight)
    cfg = agent.cfg
    nets = {}
    for name in ("actor", "critic", "actor_target", "critic_target"):
        module = getattr(agent, name).module
        copy = (Actor if "actor" in name else Critic)(2, 2, cfg.hidden, 1.0)
        copy.load_state_dict(module.state_dict())
        nets[name] = copy
    a_opt = torch.optim.Adam(nets["actor"].parameters(), lr=cfg.actor_lr)
    c_opt = torch.optim.Adam(nets["critic"].parameters(), lr=cfg.critic_lr)
    for step in range(3):
        batch = random_batch(step)
        agent.replay.sample = lambda reward_fn, b=batch: b
        agent.update()
        obs, actions, rewards, next_obs, terminated = batch
        with torch.no_grad():
            y = rewards[:, None] + cfg.gamma * (1 - terminated[:, None]) * nets["critic_target"](
                next_obs, nets["actor_target"](next_obs)
            )
        c_opt.zero_grad()
        F.mse_loss(nets["critic"](obs, actions), y).backward()
        c_opt.step()
        a_opt.zero_grad()
        pre_tanh = nets["actor"].net(obs * nets["actor"].obs_scale)
        penalty = pre_activation_weight * pre_tanh.pow(2).sum(dim=1).mean()
        (-nets["critic"](obs, nets["actor"](obs)).mean() + penalty).backward()
        a_opt.step()
        with torch.no_grad():
            for online, target in (("actor", "actor_target"), ("critic", "critic_target")):
                for p, pt in zip(nets[online].parameters(), nets[target].parameters()):
                    pt.lerp_(p, cfg.tau)
    for name, ref in nets.items():
        for key, value in ref.state_dict().items():
            assert torch.allclose(getattr(agent, name).module.state_dict()[key], value, atol=1e-5), (name, key)


def test_soft_update_math():
    agent = make_agent(tau=0.25)
    agent.replay.sample = lambda reward_fn: random_batch(3)
    before = agent.actor_target.params.clone()
    agent.update()
    expected = 0.75 * before + 0.25 * agent.actor.params
    assert torch.allclose(agent.actor_target.params, expected, atol=1e-7)
    assert not torch.allclose(agent.actor_target.params, before)


def test_td_target_truncation_bootstraps_termination_does_not():
    agent = make_agent()
    last = agent.critic_target.module.net[-1]
    last.weight.data.zero_()  # Q'(s', a') = 5 everywhere
    last.bias.data.fill_(5.0)
    rewards = torch.tensor([1.0, 1.0])
    next_obs = torch.zeros(2, 2)
    terminated = torch.tensor([1.0, 0.0])  # a success; a time-limit truncation
    y = agent.td_target(rewards, next_obs, terminated)
    assert torch.allclose(y.squeeze(1), torch.tensor([1.0, 1.0 + 0.99 * 5.0]))


def test_replay_flags_only_true_terminations():
    agent = make_agent(env=PointEnv(max_steps=10, goal_radius=0.0))  # truncation only
    agent.learn(50, progress=False)
    assert len(agent.log.episode_lengths) == 5 and not agent.replay.terminated[:50].any()

    class EndsAtThree(PointEnv):
        def step(self, action):
            obs, reward, _, _, info = super().step(action)
            return obs, reward, self.t == 3, False, info

    agent = make_agent(env=EndsAtThree())
    agent.learn(9, progress=False)
    np.testing.assert_array_equal(agent.replay.terminated[:9], [0, 0, 1] * 3)


def test_replay_recomputes_rewards_with_new_theta():
    memory = ReplayMemory(100, 2, 2, batch_size=32, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(50):
        memory.add(rng.normal(size=2), rng.uniform(-1, 1, 2), 7.0, rng.normal(size=2), False)
    reward = LinearFeatureReward(lambda s: np.asarray(s) ** 2, np.array([1.0, 0.0]))
    _, _, rewards, next_obs, _ = memory.sample(reward)
    np.testing.assert_allclose(rewards.numpy(), next_obs.numpy()[:, 0] ** 2, rtol=1e-6)
    reward.theta = np.array([0.0, -2.0], np.float32)  # a new AL-IRL iteration
    _, _, rewards, next_obs, _ = memory.sample(reward)
    np.testing.assert_allclose(rewards.numpy(), -2.0 * next_obs.numpy()[:, 1] ** 2, rtol=1e-6)
    _, _, rewards, _, _ = memory.sample(EnvReward())
    assert np.all(rewards.numpy() == 7.0)


def test_replay_ring_buffer_wraps():
    memory = ReplayMemory(4, 1, 1, batch_size=8, rng=np.random.default_rng(0))
    for i in range(6):
        memory.add(np.array([i]), np.array([0.0]), float(i), np.array([i + 1]), False)
    assert len(memory) == 4
    assert sorted(memory.env_rewards.tolist()) == [2.0, 3.0, 4.0, 5.0]


# -- learning ------------------------------------------------------------------------------
def evaluate(policy, episodes: int = 20, seed: int = 10_000) -> float:
    env, successes = PointEnv(), 0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        for _ in range(env.max_steps):
            obs, _, terminated, truncated, _ = env.step(policy.act(obs, env))
            if terminated or truncated:
                break
        successes += terminated
    return successes / episodes


def test_ddpg_learns_point_task():
    agent = make_agent()
    assert evaluate(agent.policy()) < 0.5  # an untrained actor rarely reaches the goal
    log = agent.learn(3_000, progress=False)
    assert log.steps == 3_000 and len(log.episode_returns) == len(log.episode_successes) > 0
    assert evaluate(agent.policy()) >= 0.9


def test_determinism_under_seed():
    a, b, c = make_agent(), make_agent(), make_agent(seed=1)
    for agent in (a, b, c):
        agent.learn(400, progress=False)
    assert torch.equal(a.actor.params, b.actor.params) and torch.equal(a.critic.params, b.critic.params)
    assert a.log.episode_returns == b.log.episode_returns
    assert not torch.equal(a.actor.params, c.actor.params)


def test_actor_init_is_used():
    source = Actor(2, 2, (32, 16), 1.0)
    torch.nn.init.constant_(source.net[-1].bias, 0.3)
    agent = DDPG(cfg=toy_config(), actor_init=source.state_dict(), env_fn=PointEnv)
    assert torch.equal(agent.actor.module.net[-1].bias, source.net[-1].bias)
    assert torch.equal(agent.actor_target.module.net[-1].bias, source.net[-1].bias)


# -- checkpoints ---------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path):
    agent = make_agent()
    agent.learn(300, progress=False)
    agent.save(tmp_path / "ck")
    loaded = DDPG.load(tmp_path / "ck", env_fn=PointEnv)
    for name in ("actor", "critic", "actor_target", "critic_target"):
        assert torch.equal(getattr(agent, name).params, getattr(loaded, name).params)
    assert loaded.global_step == 300 and loaded.updates == agent.updates
    assert loaded.log.episode_returns == agent.log.episode_returns
    assert len(loaded.replay) == 300
    obs = np.array([0.3, -0.4], np.float32)
    np.testing.assert_array_equal(loaded.policy().act(obs, None), agent.policy().act(obs, None))
    assert torch.equal(load_actor(tmp_path / "ck", "ddpg").net[0].weight, agent.actor.module.net[0].weight)


def test_resume_continues_exactly(tmp_path):
    def env_fn():
        return PointEnv(max_steps=20, goal_radius=0.0)  # fixed-length episodes: saves at boundaries

    straight = DDPG(cfg=toy_config(), env_fn=env_fn)
    straight.learn(400, progress=False)
    first = DDPG(cfg=toy_config(), env_fn=env_fn)
    first.learn(200, progress=False, checkpoint_dir=tmp_path / "ck", checkpoint_every=100)
    resumed = DDPG.load(tmp_path / "ck", env_fn=env_fn)
    resumed.learn(200, progress=False, checkpoint_dir=tmp_path / "ck")
    assert resumed.global_step == 400 and resumed.episodes == straight.episodes == 20
    assert torch.equal(resumed.actor.params, straight.actor.params)
    assert torch.equal(resumed.critic_target.params, straight.critic_target.params)
    assert DDPG.load(tmp_path / "ck", env_fn=env_fn).global_step == 400


def test_load_refuses_other_kinds_and_pickles(tmp_path):
    agent = make_agent()
    agent.save(tmp_path / "ck", include_replay=False)
    torch.save({"weight": torch.zeros(1), "obj": ActorPolicy}, tmp_path / "ck" / "critic.pt")
    with pytest.raises(ValueError, match="critic.pt"):
        DDPG.load(tmp_path / "ck", env_fn=PointEnv)
    save_checkpoint(tmp_path / "bc", "bc", {}, {"actor": agent.actor.module.state_dict()})
    with pytest.raises(ValueError, match="expected 'ddpg'"):
        DDPG.load(tmp_path / "bc", env_fn=PointEnv)


def test_cli_train_writes_checkpoint_and_resumes(tmp_path, capsys):
    args = Namespace(out=str(tmp_path / "ddpg"), steps=160, seed=0, resume=False, sheep=3, preset="open", max_steps=10)
    assert cli_train(args) == 0  # 20 steps of 8 paddocks: 2 episodes each
    assert DDPG.load(tmp_path / "ddpg").global_step == 160
    with pytest.raises(ValueError, match="--resume"):
        cli_train(args)
    args.resume, args.steps = True, 256
    assert cli_train(args) == 0
    resumed = DDPG.load(tmp_path / "ddpg")
    assert resumed.global_step == 256 and resumed.episodes == 24
    assert "ddpg: 256 env steps (24 episodes" in capsys.readouterr().out
