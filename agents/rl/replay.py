"""Preallocated ring-buffer replay memory that recomputes rewards at sample time."""

from __future__ import annotations

import numpy as np
import torch

from agents.rl.rewards import RewardFunction

MAX_ABS_REWARD = 1e6
"""Largest |env reward| a loaded replay memory may hold (ShepherdPhys pays at most 10.1 a step)."""
_KINDS = {"next_offset": "iu"}
"""numpy dtype kinds a saved array may have: integers for ``next_offset``, numbers for the rest."""


class ReplayMemory:
    """Fixed-capacity FIFO memory of (obs, action, env_reward, next_obs, terminated).

    Storage is numpy; a minibatch is gathered into preallocated numpy arrays that share memory
    with the torch tensors ``sample`` returns, so sampling allocates nothing per step. Those
    tensors are overwritten by the next ``sample`` call: use them before sampling again.
    The reward of a sample is ``reward_fn(obs, next_obs, env_reward)``, computed when sampled.

    With ``n_step`` > 1 a sample is an n-step transition (s_t, a_t, sum_k gamma^k r_t+k,
    s_t+m, terminated_t+m-1) with m <= n: the window stops at a terminal state, at a time
    limit and at the newest stored step. Each reward r_t+k is recomputed from its stored states
    as above, so a new reward function applies to n-step samples too. A transition's successor
    in its episode is stored ``next_offset`` slots later (1 for a single env, the number of
    paddocks for a batch of them); a successor whose obs is not the transition's next_obs
    (another episode, e.g. after a time limit) ends the window.
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        batch_size: int,
        rng: np.random.Generator,
        n_step: int = 1,
        gamma: float = 0.99,
    ) -> None:
        self.capacity, self.batch_size, self.rng = int(capacity), int(batch_size), rng
        self.n_step, self.gamma = int(n_step), float(gamma)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.actions = np.zeros((self.capacity, act_dim), np.float32)
        self.env_rewards = np.zeros(self.capacity, np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.terminated = np.zeros(self.capacity, np.float32)
        self.next_offset = np.ones(self.capacity, np.int64)
        self.pos = 0
        self.size = 0
        self._batch = {
            name: np.zeros((self.batch_size,) + array.shape[1:], np.float32) for name, array in self._fields().items()
        }
        self._batch["reward"] = np.zeros(self.batch_size, np.float32)
        self._tensors = {name: torch.from_numpy(array) for name, array in self._batch.items()}

    def _fields(self) -> dict[str, np.ndarray]:
        return {
            "obs": self.obs,
            "actions": self.actions,
            "env_rewards": self.env_rewards,
            "next_obs": self.next_obs,
            "terminated": self.terminated,
        }

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        env_reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        next_offset: int = 1,
    ) -> None:
        """Store one transition; ``terminated`` only for true terminal states, never time limits.
        ``next_offset``: how many slots later the episode's next transition will be stored."""
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.env_rewards[i] = env_reward
        self.next_obs[i] = next_obs
        self.terminated[i] = terminated
        self.next_offset[i] = next_offset
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, reward_fn: RewardFunction) -> tuple[torch.Tensor, ...]:
        """Uniform minibatch ``(obs, actions, rewards, next_obs, terminated)`` as float32 tensors;
        with ``n_step`` > 1 a sixth tensor, the bootstrap discount gamma^m of each sample."""
        return self.gather(self.rng.integers(0, self.size, size=self.batch_size), reward_fn)

    def gather(self, idx: np.ndarray, reward_fn: RewardFunction) -> tuple[torch.Tensor, ...]:
        """The minibatch ``sample`` returns, for the stored transitions ``idx`` (batch_size,)."""
        if self.n_step > 1:
            return self._gather_n_step(idx, reward_fn)
        b = self._batch
        for name, array in self._fields().items():
            np.take(array, idx, axis=0, out=b[name])
        b["reward"][:] = reward_fn(b["obs"], b["next_obs"], b["env_rewards"])
        t = self._tensors
        return t["obs"], t["actions"], t["reward"], t["next_obs"], t["terminated"]

    def _gather_n_step(self, idx: np.ndarray, reward_fn: RewardFunction) -> tuple[torch.Tensor, ...]:
        """n-step samples starting at ``idx``: follow each episode up to n - 1 successors."""
        n = self.n_step
        chain = np.empty((len(idx), n), np.int64)  # slot of step k of each window (repeated once it ends)
        valid = np.ones((len(idx), n), np.bool_)
        chain[:, 0] = idx
        for k in range(1, n):
            prev = chain[:, k - 1]
            offset = self.next_offset[prev]
            succ = (prev + offset) % self.capacity
            age = (self.pos - 1 - prev) % self.capacity  # 0: the newest slot
            valid[:, k] = (
                valid[:, k - 1]
                & (self.terminated[prev] == 0)
                & (age >= offset)  # the successor has been stored
                & (self.obs[succ] == self.next_obs[prev]).all(axis=1)  # and continues this episode
            )
            chain[:, k] = np.where(valid[:, k], succ, prev)
        flat = chain.reshape(-1)
        rewards = np.asarray(reward_fn(self.obs[flat], self.next_obs[flat], self.env_rewards[flat]), np.float32)
        discounts = self.gamma ** np.arange(n)
        returns = (rewards.reshape(len(idx), n) * valid * discounts).sum(axis=1)
        last = chain[:, -1]
        bootstrap_discount = self.gamma ** valid.sum(axis=1)
        return tuple(
            torch.from_numpy(np.asarray(array, np.float32))
            for array in (
                self.obs[idx],
                self.actions[idx],
                returns,
                self.next_obs[last],
                self.terminated[last],
                bootstrap_discount,
            )
        )

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The stored transitions and ring pointer, for a checkpoint's ``replay.npz``."""
        arrays = {name: array[: self.size] for name, array in self._fields().items()}
        arrays["next_offset"] = self.next_offset[: self.size]
        arrays["pointer"] = np.array([self.pos, self.size], np.int64)
        return arrays

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what ``state_arrays`` produced, once it is checked: its keys, the ring pointer
        (``pos`` = ``size`` until the ring is full), each array's dtype and shape, finite values, actions in
        [-1, 1], |env rewards| <= ``MAX_ABS_REWARD``, ``terminated`` 0 or 1, offsets in 1..capacity;
        ``ValueError`` naming the array otherwise, with the memory unchanged. A memory saved without
        ``next_offset`` (before n-step returns) gets offsets of 1."""
        fields = {**self._fields(), "next_offset": self.next_offset}
        missing = sorted({*fields, "pointer"} - {"next_offset"} - set(arrays))
        unexpected = sorted(set(arrays) - {*fields, "pointer"})
        if missing or unexpected:
            raise ValueError(f"replay arrays missing {missing}, unexpected {unexpected}")
        pointer = np.asarray(arrays["pointer"])
        if pointer.shape != (2,) or pointer.dtype.kind not in "iu":
            raise ValueError(
                f"replay array 'pointer' must be 2 integers (pos, size), got {pointer.dtype} {pointer.shape}"
            )
        pos, size = (int(v) for v in pointer)
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity and (pos == size or size == self.capacity)):
            raise ValueError(f"replay pointer {pos}/{size} does not fit capacity {self.capacity}")
        saved_arrays = {"next_offset": np.ones(size, np.int64), **arrays}
        staged = {}
        for name, array in fields.items():
            saved = np.asarray(saved_arrays[name])
            shape = (size,) + array.shape[1:]
            if saved.shape != shape or saved.dtype.kind not in _KINDS.get(name, "biuf"):
                raise ValueError(
                    f"replay array {name!r} is {saved.dtype} {saved.shape}, expected numbers of shape {shape}"
                )
            with np.errstate(over="ignore"):  # numbers past float32's range become inf, refused below
                values = saved.astype(array.dtype)
            problem = _problem(name, saved if name == "next_offset" else values, self.capacity)
            if problem:
                raise ValueError(f"replay array {name!r} {problem}")
            staged[name] = values
        for name, values in staged.items():
            fields[name][:size] = values
        self.pos, self.size = pos, size


def _problem(name: str, values: np.ndarray, capacity: int) -> str | None:
    """What is wrong with the values of the saved replay array ``name`` (None: nothing)."""
    if name == "next_offset":
        ok = ((values >= 1) & (values <= capacity)).all()
        return None if ok else f"must hold offsets in 1..{capacity}"
    if not np.isfinite(values).all():
        return "holds NaN or infinite values"
    if name == "actions" and (np.abs(values) > 1).any():
        return f"holds actions outside [-1, 1] (up to {float(np.abs(values).max()):g})"
    if name == "env_rewards" and (np.abs(values) > MAX_ABS_REWARD).any():
        return f"holds rewards beyond +-{MAX_ABS_REWARD:g} (up to {float(np.abs(values).max()):g})"
    if name == "terminated" and not np.isin(values, (0.0, 1.0)).all():
        return "must hold 0 or 1"
    return None
