"""Many episodes of one policy in a batched env: the single env's ``run_episodes``, B at a time.

``run_batched_episodes`` plays the episodes of seeds ``seed .. seed + n - 1`` in a
:class:`~shepherd_phys.vector.ShepherdVectorEnv` of up to ``num_envs`` paddocks, starting the
next seed in a paddock as soon as its episode ends, and returns the same
:class:`~shepherd_phys.rollout.Episode` objects, in seed order, that ``rollout.run_episodes``
returns on the single env (each sub-env plays the single env's episode bit for bit, and the
policies below act as they do there).

Policies it can drive (:func:`batchable`):

- a policy with ``act_batch(obs) -> actions`` for a batch (B, 6) -> (B, 2), deterministic and
  without per-episode state (``agents.rl.networks.ActorPolicy``);
- the built-in policies of one dog (the planner, the team policy with one dog, the Strömbom
  heuristic and the random policy), one copy per paddock, each reset with its episode's seed
  and reading its paddock's state (sheep, dogs, target) as it reads the single env's.

Everything else (a policy that reads more of the env, several dogs) runs on the single env:
:func:`rollout_episodes` picks.
"""

from __future__ import annotations

import copy
from typing import Any, Protocol

import numpy as np
from tqdm.auto import tqdm

from shepherd_phys.config import ShepherdConfig
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import Policy, RandomPolicy, StrombomShepherd
from shepherd_phys.rollout import CONTACT_NAMES, Episode, run_episodes
from shepherd_phys.team import MultiShepherd
from shepherd_phys.vector import ShepherdVectorEnv

DEFAULT_NUM_ENVS = 64
"""Paddocks stepped at once (the batched env's fastest size at N = 10 on one core)."""
_PER_PADDOCK = (PlannerShepherd, MultiShepherd, StrombomShepherd, RandomPolicy)
"""Policies that read only their paddock's state (sheep, dogs, target, action space)."""


class BatchPolicy(Protocol):
    """A deterministic policy without per-episode state that acts on a batch of observations."""

    name: str

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions (B, 2) for observations (B, 6); row i is the single-env action for row i."""


def batchable(policy: Any, config: ShepherdConfig) -> bool:
    """Whether :func:`run_batched_episodes` can drive ``policy`` in ``config``."""
    one_dog = config.dog.n_dogs == 1
    return one_dog and (callable(getattr(policy, "act_batch", None)) or type(policy) in _PER_PADDOCK)


def rollout_episodes(
    config: ShepherdConfig | dict[str, Any],
    policy: Policy | BatchPolicy,
    n: int,
    seed: int,
    progress: bool = True,
    desc: str = "episodes",
    num_envs: int = DEFAULT_NUM_ENVS,
) -> list[Episode]:
    """``n`` episodes on seeds ``seed, seed + 1, ...``: batched when :func:`batchable`, else
    ``rollout.run_episodes`` on a single env; the same episodes either way. ``config`` may be
    given in its ``to_dict`` form."""
    if isinstance(config, dict):
        config = ShepherdConfig.from_dict(config)
    if batchable(policy, config):
        return run_batched_episodes(config, policy, n, seed, num_envs, progress, desc)
    env = ShepherdEnv(config)
    try:
        return run_episodes(env, policy, n, seed, progress=progress, desc=desc)  # type: ignore[arg-type]
    finally:
        env.close()


class _Paddock:
    """Sub-env ``i`` of a batched env seen as a per-paddock policy sees a single env."""

    def __init__(self, vec: ShepherdVectorEnv, i: int) -> None:
        self._vec, self._i = vec, i
        self.config, self.target = vec.config, vec.target
        self.action_space = vec.single_action_space

    @property
    def sheep_positions(self) -> np.ndarray:
        return self._vec._pos[self._i, : self._vec._n]

    @property
    def dog_position(self) -> np.ndarray:
        return self._vec._pos[self._i, self._vec._n]

    @property
    def dog_positions(self) -> np.ndarray:
        return self._vec._pos[self._i, self._vec._n :]


def run_batched_episodes(
    config: ShepherdConfig,
    policy: Policy | BatchPolicy,
    n: int,
    seed: int,
    num_envs: int = DEFAULT_NUM_ENVS,
    progress: bool = True,
    desc: str = "episodes",
) -> list[Episode]:
    """Run ``n`` episodes of ``policy`` with seeds ``seed, seed + 1, ...`` in one batched env of
    ``min(num_envs, n)`` paddocks; returns them in seed order."""
    if n < 1:
        raise ValueError(f"number of episodes must be >= 1, got {n}")
    if not batchable(policy, config):
        raise ValueError(f"policy {getattr(policy, 'name', policy)!r} cannot act in a batched env")
    b = min(num_envs, n)
    vec = ShepherdVectorEnv(b, config=config)
    per_paddock = [copy.deepcopy(policy) for _ in range(b)] if type(policy) in _PER_PADDOCK else None
    paddocks = [_Paddock(vec, i) for i in range(b)]
    seeds = np.arange(seed, seed + b)  # each paddock's current episode
    episodes: dict[int, Episode] = {}
    try:
        obs, _ = vec.reset(seed=seeds.tolist())
        traces = _Traces(vec)
        traces.start(np.arange(b), obs)
        if per_paddock is not None:
            for p, s in zip(per_paddock, seeds.tolist()):
                p.reset(s)
        running = np.ones(b, dtype=np.bool_)
        next_seed = seed + b
        with tqdm(total=n, desc=desc, disable=not progress, leave=False) as bar:
            while running.any():
                if per_paddock is None:
                    actions = np.asarray(policy.act_batch(obs), dtype=np.float32)  # type: ignore[union-attr]
                else:
                    actions = np.zeros((b, *vec.single_action_space.shape), dtype=np.float32)
                    for i in np.flatnonzero(running).tolist():
                        actions[i] = per_paddock[i].act(obs[i], paddocks[i])
                obs, rewards, terminated, truncated, info = vec.step(actions)
                traces.add(np.flatnonzero(running), actions, obs, rewards, info["contacts"])
                ended = (terminated | truncated) & running
                if not ended.any():
                    continue
                restart = np.zeros(b, dtype=np.bool_)
                for i in np.flatnonzero(ended).tolist():
                    episodes[int(seeds[i])] = traces.finish(i, int(seeds[i]), bool(terminated[i]), bool(truncated[i]))
                    bar.update()
                    if next_seed < seed + n:
                        seeds[i], restart[i] = next_seed, True
                        next_seed += 1
                    else:
                        running[i] = False
                vec.pause(~running)  # paddocks without a next seed stop stepping
                if restart.any():
                    obs, _ = vec.reset(seed=seeds.tolist(), options={"reset_mask": restart})
                    traces.start(np.flatnonzero(restart), obs)
                    if per_paddock is not None:
                        for i in np.flatnonzero(restart).tolist():
                            per_paddock[i].reset(int(seeds[i]))
    finally:
        vec.close()
    return [episodes[s] for s in range(seed, seed + n)]


class _Traces:
    """Every paddock's episode so far, one column per paddock (its row t: step t), recorded as
    ``rollout.EpisodeRecorder`` records one episode."""

    def __init__(self, vec: ShepherdVectorEnv) -> None:
        self._vec = vec
        t, b = vec.config.task.max_steps + 1, vec.num_envs  # an episode has at most max_steps steps
        self.observations = np.zeros((t, b, *vec.single_observation_space.shape), dtype=np.float32)
        self.actions = np.zeros((t - 1, b, *vec.single_action_space.shape), dtype=np.float32)
        self.rewards = np.zeros((t - 1, b))
        self.dogs = np.zeros((t, b, 2))
        self.gcms = np.zeros((t, b, 2))
        self.contacts = np.zeros((b, len(CONTACT_NAMES)), dtype=np.int64)
        self.steps = np.zeros(b, dtype=np.int64)

    def start(self, paddocks: np.ndarray, obs: np.ndarray) -> None:
        """New episodes in ``paddocks``, from their first observations."""
        self.steps[paddocks] = 0
        self.contacts[paddocks] = 0
        self._record(paddocks, np.zeros(len(paddocks), dtype=np.int64), obs)

    def add(
        self, paddocks: np.ndarray, actions: np.ndarray, obs: np.ndarray, rewards: np.ndarray, contacts: dict
    ) -> None:
        """One step of ``paddocks``: the actions they took and what ``step`` returned."""
        t = self.steps[paddocks]
        self.actions[t, paddocks] = actions[paddocks]
        self.rewards[t, paddocks] = rewards[paddocks]
        self.contacts[paddocks] += np.stack([contacts[kind][paddocks] for kind in CONTACT_NAMES], axis=1)
        self.steps[paddocks] = t + 1
        self._record(paddocks, t + 1, obs)

    def _record(self, paddocks: np.ndarray, t: np.ndarray, obs: np.ndarray) -> None:
        self.observations[t, paddocks] = obs[paddocks]
        self.dogs[t, paddocks] = self._vec.dog_positions[paddocks]
        self.gcms[t, paddocks] = self._vec.gcms[paddocks]

    def finish(self, i: int, seed: int, terminated: bool, truncated: bool) -> Episode:
        """Paddock ``i``'s episode, as ``rollout.Episode``."""
        t = int(self.steps[i])
        return Episode(
            observations=self.observations[: t + 1, i].copy(),
            actions=self.actions[:t, i].copy(),
            rewards=self.rewards[:t, i].astype(np.float32),
            seed=seed,
            success=terminated,
            terminated=terminated,
            truncated=truncated,
            dog_positions=self.dogs[: t + 1, i].copy(),
            gcm_positions=self.gcms[: t + 1, i].copy(),
            contacts={kind: int(c) for kind, c in zip(CONTACT_NAMES, self.contacts[i])},
        )
