"""DDPG (Lillicrap et al. 2016; the paper's Eq. 14-17) for ShepherdPhys, fast on one CPU core.

Reads top to bottom: ``DDPGConfig`` (every hyperparameter; the paper's values by default
except the critic learning rate, see its field; ``DDPGConfig.paper()`` has them all),
``FlatAdam``, ``TrainLog``, then ``DDPG`` (exploration, the update, ``learn``, save/load) and
``load_actor``. ``shepherd-phys train ddpg`` (``shepherd_cli``) runs it on the env's hand-designed reward.

Speed: each env step does one gradient update on a minibatch of 64, where torch's per-op
and autograd overheads dwarf the arithmetic of a 32-16 MLP. So the update runs without
autograd: ``agents.rl.networks.MLPKernel`` computes the chain rule explicitly, all parameters of
a network live in one flat tensor (Adam and the soft update are a few ops on it), the
replay memory gathers into preallocated buffers, and exploration calls a numpy forward
pass on views of the actor's weights. The maths is exactly DDPG as in SB3 / CleanRL:
critic step, then actor step through the updated critic, then Polyak averaging.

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
from agents.rl.networks import Actor, ActorPolicy, Critic, MLPKernel, NumpyActor, flatten_parameters
from agents.rl.replay import ReplayMemory
from agents.rl.rewards import EnvReward, RewardFunction


@dataclass
class DDPGConfig:
    """DDPG hyperparameters (paper Section V.D where it gives a value; SB3's otherwise)."""

    hidden: tuple[int, ...] = (32, 16)
    """Hidden layer widths of actor and critic (paper: 32 and 16)."""
    obs_scale: float = 1.0 / 150.0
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
    """Gradient updates per env step once learning has started."""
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
        check_hidden(self.hidden, "DDPGConfig")
        check_buffer_size(self.buffer_size, "DDPGConfig")
        ints = {
            "batch_size": 1,
            "total_steps": 1,
            "updates_per_step": 1,
            "torch_threads": 1,
            "learning_starts": 0,
            "seed": 0,
        }
        for name, low in ints.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"DDPGConfig: {name} must be an integer >= {low}, got {value!r}")
        ranges = {
            "obs_scale": (0, math.inf),
            "actor_lr": (0, 1),
            "critic_lr": (0, 1),
            "tau": (0, 1),
            "gamma": (0, 1),
            "noise_std": (0, 10),
            "epsilon_start": (0, 1),
            "epsilon_decay": (0, 1),
            "epsilon_min": (0, 1),
            "pre_activation_weight": (0, 100),
        }
        for name, (low, high) in ranges.items():
            value = getattr(self, name)
            positive = name in ("obs_scale", "actor_lr", "critic_lr", "tau")
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not math.isfinite(value)
                or not low <= value <= high
                or (positive and value == 0)
            ):
                raise ValueError(
                    f"DDPGConfig: {name} must be a number in {'(' if positive else '['}{low}, {high}], got {value!r}"
                )

    @classmethod
    def paper(cls, **overrides: Any) -> DDPGConfig:
        """The paper's exact values (Section V.D): learning rate 1e-4 for actor and critic."""
        return cls(**{"actor_lr": 1e-4, "critic_lr": 1e-4, **overrides})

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
        values = dict(data)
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
    """Per-episode statistics of training, measured with the env's own reward."""

    episode_returns: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)
    episode_successes: list[bool] = field(default_factory=list)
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
            self.steps - steps,
            self.wall_time - wall_time,
        )


class _Net:
    """One network with its flat parameters, gradients and autograd-free kernel."""

    def __init__(self, module: torch.nn.Module) -> None:
        self.module = module
        self.params, self.grads, views = flatten_parameters(module)
        self.kernel = MLPKernel(module.net, views)


class DDPG:
    """DDPG agent on ``ShepherdEnv(env_config)`` or any env from ``env_fn``.

    The env needs a Box observation (D,) and a Box(-1, 1, (A,)) action and the Gymnasium
    step API. Exploration per step: during ``learning_starts`` a uniform random action; then
    with probability epsilon a uniform random action (epsilon = max(epsilon_min,
    epsilon_start * epsilon_decay ** episodes): our reading of the paper's decaying
    epsilon-greedy), else the actor's action plus N(0, noise_std) noise, clipped to [-1, 1].
    Time-limit truncation bootstraps from the stored next state; termination does not.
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
            from shepherd_phys.env import ShepherdEnv

            env_config = env_config or make_config()
            self.env = ShepherdEnv(env_config)
        else:
            self.env = env_fn()
        self.env = flat_env(self.env)
        self.env_config = env_config
        obs_dim, act_dim = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        if not (np.all(self.env.action_space.low == -1) and np.all(self.env.action_space.high == 1)):
            raise ValueError("DDPG expects a Box(-1, 1) action space")
        torch.set_num_threads(cfg.torch_threads)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            actor = Actor(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
            critic = Critic(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
        if actor_init is not None:
            actor.load_state_dict(actor_init)
        actor_target = Actor(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
        critic_target = Critic(obs_dim, act_dim, cfg.hidden, cfg.obs_scale)
        actor_target.load_state_dict(actor.state_dict())
        critic_target.load_state_dict(critic.state_dict())
        self.actor, self.critic = _Net(actor), _Net(critic)
        self.actor_target, self.critic_target = _Net(actor_target), _Net(critic_target)
        self.actor_opt = FlatAdam(self.actor.params, self.actor.grads, cfg.actor_lr)
        self.critic_opt = FlatAdam(self.critic.params, self.critic.grads, cfg.critic_lr)
        self._explore_forward = NumpyActor(actor, copy=False)  # follows in-place updates

        explore_seed, replay_seed = np.random.SeedSequence(cfg.seed).spawn(2)
        self.rng = np.random.default_rng(explore_seed)
        replay_rng = np.random.default_rng(replay_seed)
        self.replay = ReplayMemory(cfg.buffer_size, obs_dim, act_dim, cfg.batch_size, replay_rng)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        # constant dL/dQ of the actor loss -mean(Q(s, pi(s)))
        self._actor_loss_grad = torch.full((cfg.batch_size, 1), -1.0 / cfg.batch_size)

        self.global_step = 0
        self.updates = 0
        self.episodes = 0
        self.log = TrainLog()
        self._obs: np.ndarray | None = None  # None: the next step starts a new episode
        self._episode_return = 0.0
        self._episode_length = 0
        self.epsilon = cfg.epsilon_start

    # -- acting -----------------------------------------------------------------------------
    def _start_episode(self) -> None:
        cfg = self.cfg
        self._obs, _ = self.env.reset(seed=cfg.seed + self.episodes)
        self._episode_return, self._episode_length = 0.0, 0
        self.epsilon = max(cfg.epsilon_min, cfg.epsilon_start * cfg.epsilon_decay**self.episodes)

    def _explore(self, obs: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        if self.global_step < cfg.learning_starts or self.rng.random() < self.epsilon:
            return self.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        action = self._explore_forward(obs) + self.rng.normal(0.0, cfg.noise_std, self.act_dim)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    # -- learning ---------------------------------------------------------------------------
    def td_target(self, rewards: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """Eq. 15: y = w + gamma (1 - terminated) Q'(s', pi'(s')), shape (B, 1).

        Only a true terminal state stops the bootstrap; a time-limit truncation is stored
        with ``terminated = 0`` and bootstraps from its real next state.
        """
        next_s = next_obs * self.cfg.obs_scale
        next_action = self.actor_target.kernel.forward(next_s)[-1].tanh_()
        next_q = self.critic_target.kernel.forward(torch.cat((next_s, next_action), 1))[-1]
        return torch.addcmul(rewards.unsqueeze(1), (1.0 - terminated).unsqueeze(1), next_q, value=self.cfg.gamma)

    def update(self) -> None:
        """One gradient step of critic (Eq. 14-16) and actor (Eq. 17), then the soft update."""
        cfg = self.cfg
        obs, actions, rewards, next_obs, terminated = self.replay.sample(self.reward_fn)
        obs_s = obs * cfg.obs_scale
        y = self.td_target(rewards, next_obs, terminated)

        # Eq. 14, 16: critic regression on (Q(s, a) - y)^2, mean over the batch
        acts = self.critic.kernel.forward(torch.cat((obs_s, actions), 1))
        self.critic.kernel.backward(acts, (acts[-1] - y).mul_(2.0 / cfg.batch_size), param_grads=True)
        self.critic_opt.step()

        # Eq. 17: actor ascends Q(s, pi(s)) of the updated critic; dQ/da flows through tanh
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
        self.critic_target.params.lerp_(self.critic.params, cfg.tau)
        self.updates += 1

    def learn(
        self,
        total_steps: int,
        progress: bool = True,
        checkpoint_dir: str | Path | None = None,
        checkpoint_every: int = 10_000,
    ) -> TrainLog:
        """Take ``total_steps`` more env steps (one ``update`` each once learning has started).

        Episodes continue across calls. With ``checkpoint_dir``, saves at the first episode end
        after every ``checkpoint_every`` steps (so resuming from it is exact) and at the end.
        Returns the log of this call; ``self.log`` accumulates over calls.
        """
        cfg = self.cfg
        start = (self.episodes, self.log.steps, self.log.wall_time)
        next_checkpoint = self.global_step + checkpoint_every
        t0 = time.perf_counter()
        with tqdm(total=total_steps, desc="ddpg", disable=not progress, leave=False, mininterval=0.5) as bar:
            for _ in range(total_steps):
                if self._obs is None:
                    self._start_episode()
                obs = self._obs
                action = self._explore(obs)
                next_obs, reward, terminated, truncated, info = self.env.step(action)
                self.replay.add(obs, action, reward, next_obs, terminated)
                self._episode_return += float(reward)
                self._episode_length += 1
                self.global_step += 1
                self.log.steps += 1
                if self.global_step > cfg.learning_starts:
                    for _ in range(cfg.updates_per_step):
                        self.update()
                bar.update(1)
                if not (terminated or truncated):
                    self._obs = next_obs
                    continue
                self._end_episode(bool(info.get("success", terminated)))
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

    def _end_episode(self, success: bool) -> None:
        self.log.episode_returns.append(self._episode_return)
        self.log.episode_lengths.append(self._episode_length)
        self.log.episode_successes.append(success)
        self.episodes += 1
        self._obs = None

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
    def save(self, directory: str | Path, include_replay: bool = True) -> Path:
        """Atomically write a ``kind="ddpg"`` checkpoint (replay memory too unless told not to).

        An episode in progress is saved as its length: ``load`` replays its stored actions from
        the episode's reset, so training resumes mid-episode exactly (with the replay memory).
        """
        env_config = self.env_config.to_dict() if hasattr(self.env_config, "to_dict") else None
        meta = {
            "env_config": env_config,
            "network": self.actor.module.network_spec(),
            "ddpg_config": self.cfg.to_dict(),
            "reward": type(self.reward_fn).__name__,
            "counters": {
                "global_step": self.global_step,
                "updates": self.updates,
                "episodes": self.episodes,
                "episode_in_progress": self._episode_length if self._obs is not None else 0,
            },
            "rng": {"explore": self.rng.bit_generator.state, "replay": self.replay.rng.bit_generator.state},
            "train_log": self.log.to_dict(),
        }
        clone = lambda sd: {k: v.clone() for k, v in sd.items()}  # noqa: E731 - views -> own storage
        tensors = {
            "actor": clone(self.actor.module.state_dict()),
            "critic": clone(self.critic.module.state_dict()),
            "actor_target": clone(self.actor_target.module.state_dict()),
            "critic_target": clone(self.critic_target.module.state_dict()),
            "actor_optimizer": self.actor_opt.state_dict(),
            "critic_optimizer": self.critic_opt.state_dict(),
        }
        arrays = {"replay": self.replay.state_arrays()} if include_replay else None
        return save_checkpoint(directory, "ddpg", meta, tensors, arrays)

    @classmethod
    def load(
        cls,
        directory: str | Path,
        reward_fn: RewardFunction | None = None,
        env_fn: Callable[[], Any] | None = None,
    ) -> DDPG:
        """Rebuild an agent from ``save`` output, ready to ``learn`` on (resume)."""
        ckpt = load_checkpoint(directory, expected_kind="ddpg")
        try:
            cfg = DDPGConfig.from_dict(ckpt.meta["ddpg_config"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{ckpt.header_path}: invalid ddpg_config ({exc})") from exc
        try:
            env_config = ckpt.env_config() if env_fn is None else None
            agent = cls(env_config, cfg, reward_fn, env_fn=env_fn)
            for name in ("actor", "critic", "actor_target", "critic_target"):
                getattr(agent, name).module.load_state_dict(ckpt.tensors[name])
            agent.actor_opt.load_state_dict(ckpt.tensors["actor_optimizer"])
            agent.critic_opt.load_state_dict(ckpt.tensors["critic_optimizer"])
            counters = ckpt.meta["counters"]
            agent.global_step, agent.updates = int(counters["global_step"]), int(counters["updates"])
            agent.episodes = int(counters["episodes"])
            agent.rng.bit_generator.state = ckpt.meta["rng"]["explore"]
            agent.replay.rng.bit_generator.state = ckpt.meta["rng"]["replay"]
            agent.log = TrainLog(**ckpt.meta["train_log"])
            if "replay" in ckpt.arrays:
                agent.replay.load_state_arrays(ckpt.arrays["replay"])
                try:
                    agent._restore_episode(int(counters.get("episode_in_progress", 0)))
                except ValueError as exc:
                    raise ValueError(f"{ckpt.header_path}: {exc}") from exc
        except (KeyError, TypeError, RuntimeError) as exc:
            header = Path(directory) / "checkpoint.json"
            raise ValueError(f"{header}: incomplete or inconsistent DDPG checkpoint ({exc!r})") from exc
        return agent

    def _restore_episode(self, length: int) -> None:
        """Bring the env back to step ``length`` of the unfinished episode by replaying its stored
        actions from the episode's reset (an episode is a function of its seed and actions)."""
        if not 0 < length <= len(self.replay):
            return
        self._start_episode()
        idx = (self.replay.pos - length + np.arange(length)) % self.replay.capacity
        for i in idx:
            obs, reward, terminated, truncated, _ = self.env.step(self.replay.actions[i])
            self._episode_return += float(reward)
            self._episode_length += 1
        if terminated or truncated or not np.array_equal(obs, self.replay.next_obs[idx[-1]]):
            raise ValueError(
                f"replaying the unfinished episode ({length} steps) does not reach its stored state: "
                "the env differs from the one that trained this checkpoint"
            )
        self._obs = obs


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
