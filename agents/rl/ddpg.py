"""DDPG (Lillicrap et al. 2016; the paper's Eq. 14-17) for ShepherdPhys, fast on one CPU core.

Reads top to bottom: ``DDPGConfig`` (every hyperparameter; the paper's values by default
except the critic learning rate, see its field; ``DDPGConfig.paper()`` has them all),
``FlatAdam``, ``TrainLog``, then ``DDPG`` (exploration, the update, ``learn``, save/load) and
``load_actor``. ``shepherd-phys train ddpg`` (``shepherd_cli``) runs it on the env's hand-designed reward.

Options beyond the paper's DDPG, each off by default (``DDPGConfig`` documents them):
collection from ``n_envs`` paddocks stepped together (``shepherd_phys.vector.ShepherdVectorEnv``);
TD3's three tricks (Fujimoto et al. 2018): ``twin_critics`` (clipped double Q),
``target_noise_std`` / ``target_noise_clip`` (target-policy smoothing) and ``policy_delay``;
and ``n_step`` returns.

Speed: each env step does one gradient update on a minibatch of 64, where torch's per-op
and autograd overheads dwarf the arithmetic of a 32-16 MLP. So the update runs without
autograd: ``agents.rl.networks.MLPKernel`` computes the chain rule explicitly, all parameters of
a network live in one flat tensor (Adam and the soft update are a few ops on it), the
replay memory gathers into preallocated buffers, and exploration calls a numpy forward
pass on views of the actor's weights. The maths is exactly DDPG as in SB3 / CleanRL:
critic step, then actor step through the updated critic, then Polyak averaging (with the TD3
options: both critics, then every ``policy_delay``-th update the actor and all targets).

Used by AL-IRL: ``DDPG(env_config, cfg, reward_fn=LinearFeatureReward(phi, theta),
actor_init=bc_actor.state_dict())`` then ``.learn(steps)`` and ``.policy()``; assigning
``agent.reward_fn`` between ``learn`` calls is safe because rewards are recomputed from
stored states each time a minibatch is sampled. With ``actor_init`` (a BC actor, or the
previous iteration's ``agent.actor.module.state_dict()``) lower ``epsilon_start`` and
``learning_starts``, otherwise the first episodes are uniformly random anyway.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.checkpoint import check_buffer_size, check_hidden, load_checkpoint, save_checkpoint
from agents.logger import Logger, NullLogger
from agents.rl.networks import OBS_SCALE, Actor, ActorPolicy, Critic, MLPKernel, NumpyActor, flatten_parameters
from agents.rl.replay import ReplayMemory
from agents.rl.rewards import EnvReward, RewardFunction
from agents.seeding import check_training_seed
from shepherd_phys.config import check_dataclass_fields, check_int, check_real
from shepherd_phys.vector import MAX_ENVS, ShepherdVectorEnv

PLAIN_DDPG: dict[str, Any] = {
    "n_envs": 1,
    "twin_critics": False,
    "target_noise_std": 0.0,
    "policy_delay": 1,
    "n_step": 1,
}
"""The paper's DDPG (one env, one critic, no target smoothing, no delay, one-step returns): what the
stabilisers that default on since session 6 (NOTES.md, "DDPG that learns every time") switch off."""


@dataclass
class DDPGConfig:
    """DDPG hyperparameters (paper Section V.D where it gives a value; SB3's otherwise)."""

    hidden: tuple[int, ...] = (32, 16)
    """Hidden layer widths of actor and critic (paper: 32 and 16)."""
    obs_scale: float = OBS_SCALE
    """Networks multiply observations by this (1 / paddock side for ShepherdPhys)."""
    buffer_size: int = 100_000
    """Replay memory capacity in transitions (paper: 100,000)."""
    batch_size: int = 64
    """Minibatch size per gradient update (paper: 64)."""
    gamma: float = 0.99
    """Discount factor (paper: 0.99)."""
    actor_lr: float = 1e-4
    """Actor Adam learning rate alpha_tau of Eq. 17 (paper: 1e-4)."""
    critic_lr: float = 1e-3
    """Critic Adam learning rate alpha_Q of Eq. 16. The paper uses 1e-4 (``DDPGConfig.paper()``);
    1e-3 learns this task within our step budgets (NOTES.md, "DDPG")."""
    tau: float = 0.005
    """Polyak factor of the soft target update theta' <- tau theta + (1 - tau) theta' (SB3's)."""
    total_steps: int = 100_000
    """Default number of env steps for ``shepherd-phys train ddpg`` when ``--steps`` is not given."""
    learning_starts: int = 1_000
    """Env steps of uniform random actions before the first update (as SB3's learning_starts)."""
    noise_std: float = 0.1
    """Std of the Gaussian noise added to the actor's action (action units, range [-1, 1])."""
    epsilon_start: float = 1.0
    """Initial probability of a uniform random action (paper: epsilon starts at 1)."""
    epsilon_decay: float = 0.995
    """Epsilon is multiplied by this once per episode (paper: 0.995 per episode)."""
    epsilon_min: float = 0.0
    """Floor of epsilon (paper: decreased towards 0)."""
    updates_per_step: int = 1
    """Gradient updates per env step once learning has started. Counted in env steps, not batch
    steps: with ``n_envs`` paddocks each batch step (``n_envs`` env steps) does ``n_envs *
    updates_per_step`` updates, so updates per collected transition do not depend on ``n_envs``."""
    n_envs: int = 8
    """Paddocks collected from at once (default 8; the paper: 1): > 1 steps a ``ShepherdVectorEnv`` of that many (one actor
    forward pass and one physics call per batch step; ShepherdPhys only, not ``env_fn``). Episode k
    (k-th started, counted over all paddocks in paddock order) still resets with seed + k."""
    twin_critics: bool = True
    """TD3's clipped double Q (default on; the paper: off): two critics, each regressed on y = r + gamma min(Q1', Q2')(s', a');
    the actor ascends Q1."""
    target_noise_std: float = 0.2
    """TD3's target-policy smoothing: std of Gaussian noise added to pi'(s') in the TD target
    (TD3 and the default: 0.2; 0: none, the paper)."""
    target_noise_clip: float = 0.5
    """The smoothing noise is clipped to +-this before a' is clipped to [-1, 1] (TD3: 0.5)."""
    policy_delay: int = 2
    """Actor and target networks are updated once per this many critic updates (TD3 and the
    default: 2; the paper: 1)."""
    n_step: int = 1
    """Steps of the return in the TD target: y = sum_k<m gamma^k r_t+k + gamma^m Q'(s_t+m, .), with
    m = n_step or fewer at an episode's end (``ReplayMemory``; rewards are still recomputed)."""
    pre_activation_weight: float = 0.0
    """Weight lambda of a penalty lambda * mean ||u||^2 on the actor's pre-tanh outputs u, added to
    the actor loss -Q(s, pi(s)) (rlkit's DDPG ``policy_pre_activation_weight``). 0: the paper's
    plain loss. A positive weight keeps u off tanh's flat tails, where the actor's gradient
    vanishes and its actions stick to the corners of [-1, 1]^2 (four diagonal headings)."""
    seed: int = 0
    """Seeds network init, exploration and replay sampling; episode k resets the env with seed + k."""
    torch_threads: int = 1
    """``torch.set_num_threads`` value (1: tiny networks gain nothing from more)."""

    def __post_init__(self) -> None:
        self.hidden = check_hidden(self.hidden, "DDPGConfig")
        self.buffer_size = check_buffer_size(self.buffer_size, "DDPGConfig")
        positive, unit, up_to_10 = (0.0, 1.0, True), (0.0, 1.0, False), (0.0, 10.0, False)
        check_dataclass_fields(
            self,
            "DDPGConfig",
            ints={
                "batch_size": 1,
                "total_steps": 1,
                "updates_per_step": 1,
                "n_envs": (1, MAX_ENVS),
                "policy_delay": 1,
                "n_step": 1,
                "torch_threads": 1,
                "learning_starts": 0,
                "seed": 0,
            },
            reals={
                "obs_scale": (0.0, None, True),
                "actor_lr": positive,
                "critic_lr": positive,
                "tau": positive,
                "gamma": unit,
                "noise_std": up_to_10,
                "epsilon_start": unit,
                "epsilon_decay": unit,
                "epsilon_min": unit,
                "pre_activation_weight": (0.0, 100.0, False),
                "target_noise_std": up_to_10,
                "target_noise_clip": up_to_10,
            },
            checked_by_caller=("hidden", "buffer_size"),
        )

    @classmethod
    def paper(cls, **overrides: Any) -> DDPGConfig:
        """The paper's exact values (Section V.D): plain DDPG on one env (``PLAIN_DDPG``), learning
        rate 1e-4 for actor and critic."""
        return cls(**{"actor_lr": 1e-4, "critic_lr": 1e-4, **PLAIN_DDPG, **overrides})

    def with_seed(self, seed: int) -> DDPGConfig:
        """This config for training seed ``seed``: its ``seed`` moved by ``seed`` (0: unchanged)."""
        return dataclasses.replace(self, seed=self.seed + check_training_seed(seed))

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DDPGConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown DDPGConfig fields {unknown}")
        values = {**PLAIN_DDPG, **data}  # a config saved before these fields existed was plain DDPG
        if "hidden" in values:
            values["hidden"] = tuple(values["hidden"])
        return cls(**values)


class FlatAdam:
    """Adam (exactly torch.optim.Adam's update, no weight decay) on one flat parameter tensor."""

    def __init__(
        self,
        params: torch.Tensor,
        grads: torch.Tensor,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.params, self.grads, self.lr, self.betas, self.eps = params, grads, lr, betas, eps
        self.exp_avg = torch.zeros_like(params)
        self.exp_avg_sq = torch.zeros_like(params)
        self.steps = 0

    def step(self) -> None:
        beta1, beta2 = self.betas
        self.steps += 1
        self.exp_avg.lerp_(self.grads, 1.0 - beta1)
        self.exp_avg_sq.mul_(beta2).addcmul_(self.grads, self.grads, value=1.0 - beta2)
        step_size = self.lr / (1.0 - beta1**self.steps)
        denom = (self.exp_avg_sq.sqrt() / math.sqrt(1.0 - beta2**self.steps)).add_(self.eps)
        self.params.addcdiv_(self.exp_avg, denom, value=-step_size)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            "exp_avg": self.exp_avg.clone(),
            "exp_avg_sq": self.exp_avg_sq.clone(),
            "steps": torch.tensor(self.steps, dtype=torch.int64),
        }

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.exp_avg.copy_(state["exp_avg"])
        self.exp_avg_sq.copy_(state["exp_avg_sq"])
        self.steps = int(state["steps"])


@dataclass
class TrainLog:
    """Per-episode statistics of training, measured with the env's own reward, in the order episodes end."""

    episode_returns: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)
    episode_successes: list[bool] = field(default_factory=list)
    episode_seeds: list[int] = field(default_factory=list)
    """Each episode's reset seed (with several paddocks episodes end out of seed order; empty in
    checkpoints written before it was recorded)."""
    steps: int = 0
    """Env steps taken."""
    wall_time: float = 0.0
    """Seconds spent in ``learn``."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def since(self, episode: int, steps: int, wall_time: float) -> TrainLog:
        """The part of this log after ``episode`` episodes, ``steps`` steps and ``wall_time``."""
        return TrainLog(
            self.episode_returns[episode:],
            self.episode_lengths[episode:],
            self.episode_successes[episode:],
            self.episode_seeds[episode:],
            self.steps - steps,
            self.wall_time - wall_time,
        )


LOG_EVERY_UPDATES = 1_000
"""``learn`` reports ``ddpg/critic_loss`` and ``ddpg/epsilon`` once per this many updates."""


class _Net:
    """One network with its flat parameters, gradients and autograd-free kernel."""

    def __init__(self, module: torch.nn.Module) -> None:
        self.module = module
        self.params, self.grads, views = flatten_parameters(module)
        self.kernel = MLPKernel(module.net, views)


class _OneEnv:
    """A single Gymnasium env behind the batch interface ``learn`` steps: a batch of one."""

    num_envs = 1

    def __init__(self, env: Any) -> None:
        self.env = env

    def reset(self, envs: np.ndarray, seeds: list[int]) -> np.ndarray:
        obs, _ = self.env.reset(seed=seeds[0])
        return np.array(obs, np.float32, ndmin=2)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(obs, rewards, terminated, truncated, success), one row each."""
        obs, reward, terminated, truncated, info = self.env.step(actions[0])
        success = bool(info.get("success", terminated))
        return (
            np.array(obs, np.float32, ndmin=2),
            np.array([float(reward)]),
            np.array([terminated], np.bool_),
            np.array([truncated], np.bool_),
            np.array([success], np.bool_),
        )


class _Paddocks:
    """A ``ShepherdVectorEnv`` behind the same interface. ``learn`` resets each ended paddock with
    its next seed (``reset_mask``) right after the step that ended it, so the env's own NEXT_STEP
    autoreset (unseeded) never happens."""

    def __init__(self, env: Any) -> None:
        self.env, self.num_envs = env, env.num_envs

    def reset(self, envs: np.ndarray, seeds: list[int]) -> np.ndarray:
        mask = np.zeros(self.num_envs, np.bool_)
        mask[envs] = True
        seed_list: list[int | None] = [None] * self.num_envs
        for i, seed in zip(envs, seeds):
            seed_list[i] = seed
        obs, _ = self.env.reset(seed=seed_list, options={"reset_mask": mask})
        return np.array(obs[envs], np.float32)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        return np.array(obs, np.float32), rewards, terminated, truncated, info["success"]


class DDPG:
    """DDPG agent on ``ShepherdEnv(env_config)`` (or ``cfg.n_envs`` of them batched) or any env from ``env_fn``.

    The env needs a Box observation (D,) and a Box(-1, 1, (A,)) action and the Gymnasium
    step API. Exploration per step: during ``learning_starts`` a uniform random action; then
    with probability epsilon a uniform random action (epsilon = max(epsilon_min,
    epsilon_start * epsilon_decay ** k) for the k-th episode: our reading of the paper's decaying
    epsilon-greedy), else the actor's action plus N(0, noise_std) noise, clipped to [-1, 1].
    With several paddocks the draws are made paddock by paddock in order, each with its
    episode's epsilon. Time-limit truncation bootstraps from the stored next state; termination
    does not.
    """

    def __init__(
        self,
        env_config: Any = None,
        cfg: DDPGConfig | None = None,
        reward_fn: RewardFunction | None = None,
        actor_init: dict[str, torch.Tensor] | None = None,
        env_fn: Callable[[], Any] | None = None,
    ) -> None:
        self.cfg = cfg = cfg or DDPGConfig()
        self.reward_fn: RewardFunction = reward_fn or EnvReward()
        if env_fn is None:
            from shepherd_phys.config import make_config

            env_config = env_config or make_config()
        if cfg.n_envs > 1:
            if env_fn is not None:
                raise ValueError("DDPGConfig: n_envs > 1 collects from ShepherdVectorEnv(env_config), not from env_fn")
            self.env = ShepherdVectorEnv(cfg.n_envs, config=env_config)
            self._batch_env: _OneEnv | _Paddocks = _Paddocks(self.env)
            obs_space, action_space = self.env.single_observation_space, self.env.single_action_space
        else:
            if env_fn is None:
                from shepherd_phys.env import ShepherdEnv

                self.env = flat_env(ShepherdEnv(env_config))
            else:
                self.env = flat_env(env_fn())
            self._batch_env = _OneEnv(self.env)
            obs_space, action_space = self.env.observation_space, self.env.action_space
        self.env_config = env_config
        obs_dim, act_dim = obs_space.shape[0], action_space.shape[0]
        if not (np.all(action_space.low == -1) and np.all(action_space.high == 1)):
            raise ValueError("DDPG expects a Box(-1, 1) action space")
        torch.set_num_threads(cfg.torch_threads)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            actor = Actor(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
            critic = Critic(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
            critic2 = Critic(obs_dim, act_dim, cfg.hidden, cfg.obs_scale) if cfg.twin_critics else None
        if actor_init is not None:
            actor.load_state_dict(actor_init)

        def target_of(online: Actor | Critic) -> _Net:
            target = type(online)(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
            target.load_state_dict(online.state_dict())
            return _Net(target)

        self.actor, self.actor_target = _Net(actor), target_of(actor)
        self.critic, self.critic_target = _Net(critic), target_of(critic)
        self.actor_opt = FlatAdam(self.actor.params, self.actor.grads, cfg.actor_lr)
        self.critic_opt = FlatAdam(self.critic.params, self.critic.grads, cfg.critic_lr)
        self.critic2: _Net | None = None
        self.critic2_target: _Net | None = None
        self.critic2_opt: FlatAdam | None = None
        self._critics = [(self.critic, self.critic_target, self.critic_opt)]
        if critic2 is not None:
            self.critic2, self.critic2_target = _Net(critic2), target_of(critic2)
            self.critic2_opt = FlatAdam(self.critic2.params, self.critic2.grads, cfg.critic_lr)
            self._critics.append((self.critic2, self.critic2_target, self.critic2_opt))
        self._explore_forward = NumpyActor(actor, copy=False)  # follows in-place updates

        explore_seed, replay_seed, noise_seed = np.random.SeedSequence(cfg.seed).spawn(3)
        self.rng = np.random.default_rng(explore_seed)
        self.noise_rng = np.random.default_rng(noise_seed)  # target-policy smoothing
        replay_rng = np.random.default_rng(replay_seed)
        self.replay = ReplayMemory(
            cfg.buffer_size, obs_dim, act_dim, cfg.batch_size, replay_rng, n_step=cfg.n_step, gamma=cfg.gamma
        )
        self.obs_dim, self.act_dim = obs_dim, act_dim
        # constant dL/dQ of the actor loss -mean(Q(s, pi(s)))
        self._actor_loss_grad = torch.full((cfg.batch_size, 1), -1.0 / cfg.batch_size)

        self.global_step = 0
        self.updates = 0
        self.episodes = 0
        """Episodes finished."""
        self.episodes_started = 0
        """Episodes begun: the next one resets with seed ``cfg.seed + episodes_started``."""
        self.log = TrainLog()
        n = cfg.n_envs
        self._obs: np.ndarray | None = None  # (n_envs, D); None: the next step begins an episode in every paddock
        self._episode_seed = np.zeros(n, np.int64)
        self._episode_return = np.zeros(n)
        self._episode_length = np.zeros(n, np.int64)
        self._epsilon = np.full(n, cfg.epsilon_start)
        self._td_errors: list[torch.Tensor] = []

    @property
    def epsilon(self) -> float:
        """The exploration epsilon of the current episode (the mean over paddocks)."""
        return float(self._epsilon.mean())

    # -- acting -----------------------------------------------------------------------------
    def _episode_epsilon(self, k: int) -> float:
        cfg = self.cfg
        return max(cfg.epsilon_min, cfg.epsilon_start * cfg.epsilon_decay**k)

    def _start_episodes(self, envs: np.ndarray) -> None:
        """Reset paddocks ``envs`` (in order) for the next episodes: the k-th gets seed + k."""
        ks = [self.episodes_started + j for j in range(len(envs))]
        self.episodes_started += len(envs)
        seeds = [self.cfg.seed + k for k in ks]
        self._episode_seed[envs] = seeds
        self._episode_return[envs] = 0.0
        self._episode_length[envs] = 0
        self._epsilon[envs] = [self._episode_epsilon(k) for k in ks]
        self._obs[envs] = self._batch_env.reset(envs, seeds)

    def _explore(self, obs: np.ndarray) -> np.ndarray:
        """Exploring actions (n_envs, A) for observations (n_envs, D), drawn paddock by paddock."""
        cfg = self.cfg
        actions = np.empty((len(obs), self.act_dim), np.float32)
        noise = np.zeros((len(obs), self.act_dim))
        greedy = []
        for i in range(len(obs)):
            if self.global_step + i < cfg.learning_starts or self.rng.random() < self._epsilon[i]:
                actions[i] = self.rng.uniform(-1.0, 1.0, self.act_dim)
            else:
                greedy.append(i)
                noise[i] = self.rng.normal(0.0, cfg.noise_std, self.act_dim)
        if greedy:  # NumpyActor: each row exactly the single observation's action
            actions[greedy] = np.clip(self._explore_forward(obs[greedy]) + noise[greedy], -1.0, 1.0)
        return actions

    # -- learning ---------------------------------------------------------------------------
    def target_smoothing_noise(self, batch: int) -> torch.Tensor:
        """TD3's target-policy smoothing noise clip(N(0, target_noise_std), +-target_noise_clip), (batch, A)."""
        cfg = self.cfg
        noise = self.noise_rng.normal(0.0, cfg.target_noise_std, (batch, self.act_dim))
        return torch.from_numpy(noise.clip(-cfg.target_noise_clip, cfg.target_noise_clip).astype(np.float32))

    def td_target(
        self,
        rewards: torch.Tensor,
        next_obs: torch.Tensor,
        terminated: torch.Tensor,
        discount: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Eq. 15: y = w + gamma (1 - terminated) Q'(s', pi'(s')), shape (B, 1).

        Only a true terminal state stops the bootstrap; a time-limit truncation is stored
        with ``terminated = 0`` and bootstraps from its real next state. ``discount`` (B,) replaces
        gamma for n-step samples (gamma^m). TD3 options: Q' = min(Q1', Q2') with twin critics, and
        a' = clip(pi'(s') + clipped noise, -1, 1) with ``target_noise_std`` > 0.
        """
        cfg = self.cfg
        next_s = next_obs * cfg.obs_scale
        next_action = self.actor_target.kernel.forward(next_s)[-1].tanh_()
        if cfg.target_noise_std > 0.0:
            next_action.add_(self.target_smoothing_noise(len(next_s))).clamp_(-1.0, 1.0)
        next_input = torch.cat((next_s, next_action), 1)
        next_q = self.critic_target.kernel.forward(next_input)[-1]
        if self.critic2_target is not None:
            next_q = torch.minimum(next_q, self.critic2_target.kernel.forward(next_input)[-1])
        not_done = (1.0 - terminated).unsqueeze(1)
        if discount is None:
            return torch.addcmul(rewards.unsqueeze(1), not_done, next_q, value=cfg.gamma)
        return torch.addcmul(rewards.unsqueeze(1), not_done * discount.unsqueeze(1), next_q)

    def update(self) -> None:
        """One gradient step of each critic (Eq. 14-16); every ``policy_delay``-th update also one of
        the actor (Eq. 17) and the soft update of every target network."""
        cfg = self.cfg
        obs, actions, rewards, next_obs, terminated, *discount = self.replay.sample(self.reward_fn)
        obs_s = obs * cfg.obs_scale
        y = self.td_target(rewards, next_obs, terminated, *discount)

        # Eq. 14, 16: each critic regresses on (Q(s, a) - y)^2, mean over the batch
        critic_input = torch.cat((obs_s, actions), 1)
        self._td_errors = []
        for critic, _, optimizer in self._critics:
            acts = critic.kernel.forward(critic_input)
            td_error = acts[-1] - y
            critic.kernel.backward(acts, td_error * (2.0 / cfg.batch_size), param_grads=True)
            optimizer.step()
            self._td_errors.append(td_error)
        self.updates += 1
        if self.updates % cfg.policy_delay:
            return

        # Eq. 17: actor ascends Q(s, pi(s)) of the updated (first) critic; dQ/da flows through tanh
        actor_acts = self.actor.kernel.forward(obs_s)
        pi = actor_acts[-1].tanh()
        critic_acts = self.critic.kernel.forward(torch.cat((obs_s, pi), 1))
        dq_dinput = self.critic.kernel.backward(critic_acts, self._actor_loss_grad, param_grads=False)
        grad_pre_tanh = dq_dinput[:, self.obs_dim :] * (1.0 - pi * pi)
        if cfg.pre_activation_weight > 0.0:  # d/du of lambda * mean_batch ||u||^2
            grad_pre_tanh.add_(actor_acts[-1], alpha=2.0 * cfg.pre_activation_weight / cfg.batch_size)
        self.actor.kernel.backward(actor_acts, grad_pre_tanh, param_grads=True)
        self.actor_opt.step()

        # soft target update: theta' <- tau theta + (1 - tau) theta'
        self.actor_target.params.lerp_(self.actor.params, cfg.tau)
        for critic, target, _ in self._critics:
            target.params.lerp_(critic.params, cfg.tau)

    def critic_loss(self) -> float:
        """Mean squared TD error of the last update (averaged over the critics); NaN before any."""
        if not self._td_errors:
            return math.nan
        return float(sum(float(td.square().mean()) for td in self._td_errors) / len(self._td_errors))

    def learn(
        self,
        total_steps: int,
        progress: bool = True,
        checkpoint_dir: str | Path | None = None,
        checkpoint_every: int = 10_000,
        logger: Logger | None = None,
    ) -> TrainLog:
        """Take ``total_steps`` more env steps (rounded up to a multiple of ``n_envs``), with
        ``updates_per_step`` updates per env step once learning has started.

        Episodes continue across calls. With ``checkpoint_dir``, saves at the first episode end
        after every ``checkpoint_every`` steps and at the end (``load`` resumes unfinished episodes
        exactly). ``logger`` receives ``ddpg/episode_return``, ``ddpg/episode_length`` and
        ``ddpg/success`` at each episode end and ``ddpg/critic_loss`` and ``ddpg/epsilon`` every
        ``LOG_EVERY_UPDATES`` updates, at the global env step (None: no logging).
        Returns the log of this call; ``self.log`` accumulates over calls.
        """
        cfg, n = self.cfg, self.cfg.n_envs
        logger = logger or NullLogger()
        start = (self.episodes, self.log.steps, self.log.wall_time)
        end = self.global_step + total_steps
        next_checkpoint = self.global_step + checkpoint_every
        t0 = time.perf_counter()
        with tqdm(total=total_steps, desc="ddpg", disable=not progress, leave=False, mininterval=0.5) as bar:
            while self.global_step < end:
                if self._obs is None:
                    self._obs = np.zeros((n, self.obs_dim), np.float32)
                    self._start_episodes(np.arange(n))
                obs = self._obs
                actions = self._explore(obs)
                next_obs, rewards, terminated, truncated, success = self._batch_env.step(actions)
                for i in range(n):
                    self.replay.add(obs[i], actions[i], rewards[i], next_obs[i], terminated[i], next_offset=n)
                self._episode_return += rewards
                self._episode_length += 1
                learning = min(n, max(0, self.global_step + n - cfg.learning_starts))  # env steps past the start
                self.global_step += n
                self.log.steps += n
                updates_before = self.updates
                for _ in range(cfg.updates_per_step * learning):
                    self.update()
                if self.updates // LOG_EVERY_UPDATES > updates_before // LOG_EVERY_UPDATES:
                    logger.scalar("ddpg/critic_loss", self.critic_loss(), self.global_step)
                    logger.scalar("ddpg/epsilon", self.epsilon, self.global_step)
                bar.update(n)
                self._obs = next_obs
                ended = np.flatnonzero(terminated | truncated)
                if len(ended) == 0:
                    continue
                for i in ended:
                    self._end_episode(int(i), bool(success[i]), logger)
                self._start_episodes(ended)
                bar.set_postfix(
                    ep=self.episodes,
                    ret=f"{self.log.episode_returns[-1]:.1f}",
                    eps=f"{self.epsilon:.2f}",
                    refresh=False,
                )
                if checkpoint_dir is not None and self.global_step >= next_checkpoint:
                    self.log.wall_time += time.perf_counter() - t0
                    t0 = time.perf_counter()
                    self.save(checkpoint_dir)
                    next_checkpoint = self.global_step + checkpoint_every
        self.log.wall_time += time.perf_counter() - t0
        if checkpoint_dir is not None:
            self.save(checkpoint_dir)
        return self.log.since(*start)

    def _end_episode(self, env: int, success: bool, logger: Logger) -> None:
        episode_return, length = float(self._episode_return[env]), int(self._episode_length[env])
        self.log.episode_returns.append(episode_return)
        self.log.episode_lengths.append(length)
        self.log.episode_successes.append(success)
        self.log.episode_seeds.append(int(self._episode_seed[env]))
        self.episodes += 1
        logger.scalar("ddpg/episode_return", episode_return, self.global_step)
        logger.scalar("ddpg/episode_length", length, self.global_step)
        logger.scalar("ddpg/success", float(success), self.global_step)

    def policy(self, name: str = "ddpg") -> ActorPolicy:
        """A frozen deterministic snapshot of the current actor (no exploration noise)."""
        return ActorPolicy(self.actor_snapshot(), name)

    def actor_snapshot(self) -> Actor:
        """A standalone copy of the current actor network."""
        m = self.actor.module
        actor = Actor(m.obs_dim, m.act_dim, m.hidden, m.obs_scale)
        actor.load_state_dict(m.state_dict())
        return actor

    # -- checkpoints ------------------------------------------------------------------------
    def _network_names(self) -> list[str]:
        names = ["actor", "critic", "actor_target", "critic_target"]
        return names + (["critic2", "critic2_target"] if self.critic2 is not None else [])

    def save(self, directory: str | Path, include_replay: bool = True) -> Path:
        """Atomically write a ``kind="ddpg"`` checkpoint (replay memory too unless told not to).

        Unfinished episodes are saved as their seeds and lengths: ``load`` replays their stored
        actions from their resets, so training resumes mid-episode exactly (with the replay memory).
        """
        env_config = self.env_config.to_dict() if hasattr(self.env_config, "to_dict") else None
        started = self._obs is not None
        meta = {
            "env_config": env_config,
            "network": self.actor.module.network_spec(),
            "ddpg_config": self.cfg.to_dict(),
            "reward": type(self.reward_fn).__name__,
            "counters": {
                "global_step": self.global_step,
                "updates": self.updates,
                "episodes": self.episodes,
                "episodes_started": self.episodes_started,
                "episode_seeds": self._episode_seed.tolist() if started else [],
                "episode_lengths": self._episode_length.tolist() if started else [],
            },
            "rng": {
                "explore": self.rng.bit_generator.state,
                "replay": self.replay.rng.bit_generator.state,
                "target_noise": self.noise_rng.bit_generator.state,
            },
            "train_log": self.log.to_dict(),
        }
        clone = lambda sd: {k: v.clone() for k, v in sd.items()}  # noqa: E731 - views -> own storage
        tensors = {name: clone(getattr(self, name).module.state_dict()) for name in self._network_names()}
        tensors["actor_optimizer"] = self.actor_opt.state_dict()
        tensors["critic_optimizer"] = self.critic_opt.state_dict()
        if self.critic2_opt is not None:
            tensors["critic2_optimizer"] = self.critic2_opt.state_dict()
        arrays = {"replay": self.replay.state_arrays()} if include_replay else None
        return save_checkpoint(directory, "ddpg", meta, tensors, arrays)

    @classmethod
    def load(
        cls,
        directory: str | Path,
        reward_fn: RewardFunction | None = None,
        env_fn: Callable[[], Any] | None = None,
    ) -> DDPG:
        """Rebuild an agent from ``save`` output, ready to ``learn`` on (resume). Every part is checked
        first (config, counters, generator states, log, optimizer states, replay memory): ``ValueError``
        naming the file at fault."""
        ckpt = load_checkpoint(directory, expected_kind="ddpg")
        header = ckpt.header_path
        try:
            cfg = DDPGConfig.from_dict(ckpt.meta["ddpg_config"])
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{header}: invalid ddpg_config ({exc})") from exc
        counters = _saved_counters(ckpt.meta.get("counters"), cfg, header)
        train_log = _saved_train_log(ckpt.meta.get("train_log"), header)
        try:
            env_config = ckpt.env_config() if env_fn is None else None
            agent = cls(env_config, cfg, reward_fn, env_fn=env_fn)
            ckpt.check_sizes(agent.obs_dim, agent.act_dim, "its env")
            for name in agent._network_names():
                getattr(agent, name).module.load_state_dict(ckpt.tensors[name])
            optimizers = {"actor_optimizer": agent.actor_opt, "critic_optimizer": agent.critic_opt}
            if agent.critic2_opt is not None:
                optimizers["critic2_optimizer"] = agent.critic2_opt
            for name, optimizer in optimizers.items():
                _load_adam(optimizer, ckpt.tensors[name], header.parent / f"{name}.pt")
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ValueError(f"{header}: incomplete or inconsistent DDPG checkpoint ({exc!r})") from exc
        agent.global_step, agent.updates = counters["global_step"], counters["updates"]
        agent.episodes, agent.episodes_started = counters["episodes"], counters["episodes_started"]
        rng = ckpt.meta.get("rng")
        generators = {"explore": agent.rng, "replay": agent.replay.rng, "target_noise": agent.noise_rng}
        for key, generator in generators.items():
            if key == "target_noise" and isinstance(rng, dict) and key not in rng:
                continue  # written before target-policy smoothing
            try:
                generator.bit_generator.state = rng[key]
            except (KeyError, TypeError, ValueError, OverflowError) as exc:
                raise ValueError(f"{header}: rng.{key} is not a saved generator state ({exc!r})") from None
        agent.log = train_log
        if "replay" in ckpt.arrays:
            try:
                agent.replay.load_state_arrays(ckpt.arrays["replay"])
            except ValueError as exc:
                raise ValueError(f"{header.parent / 'replay.npz'}: {exc}") from None
            if counters["seeds"]:
                try:
                    agent._restore_episodes(counters["seeds"], counters["lengths"])
                except ValueError as exc:
                    raise ValueError(f"{header}: {exc}") from exc
        return agent

    def _restore_episodes(self, seeds: list[int], lengths: list[int]) -> None:
        """Bring every paddock back to step ``lengths[i]`` of its unfinished episode by replaying the
        episode's stored actions from its reset with ``seeds[i]`` (an episode is a function of its
        seed and actions). Paddocks step together, so each is reset when as many steps remain as
        its episode has: all reach their stored states at the last step."""
        n = self.cfg.n_envs
        if len(seeds) != n or len(lengths) != n:
            raise ValueError(f"{len(seeds)} unfinished episodes saved, expected one per paddock ({n})")
        longest = max(lengths)
        if min(lengths) < 0 or n * longest > len(self.replay):
            raise ValueError(f"unfinished episodes of lengths {lengths} are not all in the replay memory")
        self._obs = np.zeros((n, self.obs_dim), np.float32)
        self._episode_seed[:] = seeds
        self._episode_return[:], self._episode_length[:] = 0.0, 0
        self._epsilon[:] = [self._episode_epsilon(seed - self.cfg.seed) for seed in seeds]
        remaining = np.asarray(lengths)
        failed = False
        for steps_left in range(longest, -1, -1):
            starting = np.flatnonzero(remaining == steps_left)
            if len(starting):
                self._obs[starting] = self._batch_env.reset(starting, [seeds[i] for i in starting])
            if steps_left == 0:
                break
            # this step's transitions: steps_left batch steps before the newest, paddock i at offset i
            idx = (self.replay.pos - n * steps_left + np.arange(n)) % self.replay.capacity
            obs, rewards, terminated, truncated, _ = self._batch_env.step(self.replay.actions[idx])
            live = remaining >= steps_left  # paddocks not yet reset step with whatever action: reset later
            self._obs[live] = obs[live]
            self._episode_return[live] += rewards[live]
            self._episode_length[live] += 1
            failed |= bool((terminated | truncated)[live].any())
        last = (self.replay.pos - n + np.arange(n)) % self.replay.capacity
        played = remaining > 0
        if failed or not np.array_equal(self._obs[played], self.replay.next_obs[last][played]):
            raise ValueError(
                f"replaying the unfinished episodes ({lengths} steps) does not reach their stored states: "
                "the env differs from the one that trained this checkpoint"
            )


def flat_env(env: Any) -> Any:
    """``env`` with its observations and actions as flat vectors (a centralised multi-dog task:
    (D, k) observations, (D, 2) actions); an env whose spaces are vectors already is returned as is."""
    if len(env.observation_space.shape) == 1 and len(env.action_space.shape) == 1:
        return env
    from gymnasium import spaces
    from gymnasium.wrappers import FlattenObservation, TransformAction

    shape = env.action_space.shape
    flat = spaces.Box(-1.0, 1.0, (int(np.prod(shape)),), np.float32)
    return TransformAction(FlattenObservation(env), lambda action: np.reshape(action, shape), flat)


def load_actor(directory: str | Path, expected_kind: str | None = None, tensor: str = "actor") -> Actor:
    """The actor network of any checkpoint (bc, ddpg or al-irl) from its ``network`` block; ``tensor``
    names another stored actor of the same network (an AL-IRL run's ``actor_I`` of iteration I)."""
    ckpt = load_checkpoint(directory, expected_kind)
    spec = ckpt.meta.get("network")
    if not isinstance(spec, dict) or tensor not in ckpt.tensors:
        raise ValueError(f"{Path(directory) / 'checkpoint.json'}: no 'network' block or {tensor}.pt")
    actor = Actor(spec["obs_dim"], spec["act_dim"], spec["hidden"], spec["obs_scale"])
    try:
        actor.load_state_dict(ckpt.tensors[tensor])
    except RuntimeError as exc:
        raise ValueError(f"{Path(directory) / f'{tensor}.pt'}: does not match the network block ({exc})") from exc
    return actor


# -- checks of a saved agent (``DDPG.load``) --------------------------------------------------------


def _saved_counters(counters: Any, cfg: DDPGConfig, header: Path) -> dict[str, Any]:
    """The ``counters`` block of a DDPG checkpoint as ints (``seeds`` and ``lengths``: the unfinished
    episodes); ``ValueError`` naming ``header`` unless each is a non-negative integer."""
    if not isinstance(counters, dict):
        raise ValueError(f"{header}: counters must be a JSON object, got {type(counters).__name__}")

    def count(key: str, default: Any = None) -> int:
        return check_int(f"{header}: counters.{key}", counters.get(key, default), 0)

    def counts(key: str) -> list[int]:
        values = counters.get(key)
        if not isinstance(values, list) or len(values) > cfg.n_envs:
            raise ValueError(f"{header}: counters.{key} must be a list of at most {cfg.n_envs} integers")
        return [check_int(f"{header}: counters.{key}", v, 0) for v in values]

    out = {key: count(key) for key in ("global_step", "updates", "episodes")}
    if "episode_seeds" in counters:
        out["episodes_started"] = count("episodes_started")
        out["seeds"], out["lengths"] = counts("episode_seeds"), counts("episode_lengths")
    else:  # written before n_envs: one env and the length of its unfinished episode
        length = count("episode_in_progress", 0)
        out["episodes_started"] = out["episodes"] + (length > 0)
        out["seeds"], out["lengths"] = ([cfg.seed + out["episodes"]], [length]) if length else ([], [])
    if out["episodes"] > out["episodes_started"]:
        raise ValueError(f"{header}: counters.episodes ({out['episodes']}) exceeds episodes_started")
    return out


def _saved_train_log(data: Any, header: Path) -> TrainLog:
    """The ``train_log`` block of a DDPG checkpoint; ``ValueError`` naming ``header`` unless its lists
    hold one finite number (bool for successes) per finished episode, and ``steps`` and ``wall_time``
    are non-negative."""
    fields = {f.name for f in dataclasses.fields(TrainLog)}
    if not isinstance(data, dict) or not set(data) <= fields:
        raise ValueError(f"{header}: train_log must be a JSON object with keys among {sorted(fields)}")
    where = f"{header}: train_log"
    returns = [check_real(f"{where}.episode_returns", v) for v in _list(data, "episode_returns", where)]
    lengths = [check_int(f"{where}.episode_lengths", v, 0) for v in _list(data, "episode_lengths", where)]
    seeds = [check_int(f"{where}.episode_seeds", v, 0) for v in _list(data, "episode_seeds", where)]
    successes = _list(data, "episode_successes", where)
    if not all(isinstance(v, bool) for v in successes):
        raise ValueError(f"{where}.episode_successes must hold true or false")
    if not len(returns) == len(lengths) == len(successes) or len(seeds) not in (0, len(returns)):
        raise ValueError(f"{where}: its episode lists differ in length")
    steps = check_int(f"{where}.steps", data.get("steps", 0), 0)
    wall_time = check_real(f"{where}.wall_time", data.get("wall_time", 0.0), lower=0.0)
    return TrainLog(returns, lengths, successes, seeds, steps, wall_time)


def _list(data: dict[str, Any], key: str, where: str) -> list[Any]:
    values = data.get(key, [])
    if not isinstance(values, list):
        raise ValueError(f"{where}.{key} must be a list, got {type(values).__name__}")
    return values


def _load_adam(optimizer: FlatAdam, state: dict[str, Any], path: Path) -> None:
    """Restore a ``FlatAdam`` state; ``ValueError`` naming ``path`` unless its moments have the optimizer's
    shape and its step count is a non-negative integer."""
    for key in ("exp_avg", "exp_avg_sq"):
        value = state.get(key)
        expected = getattr(optimizer, key).shape
        if not torch.is_tensor(value) or value.shape != expected:
            got = tuple(value.shape) if torch.is_tensor(value) else type(value).__name__
            raise ValueError(f"{path}: {key} must be a tensor of shape {tuple(expected)}, got {got}")
    steps = state.get("steps")
    if not torch.is_tensor(steps) or steps.numel() != 1 or steps.is_floating_point() or int(steps) < 0:
        raise ValueError(f"{path}: steps must be one non-negative integer, got {steps!r}")
    optimizer.load_state_dict(state)
