"""Episodes in the PettingZoo ``parallel_env``: one policy shared by the agents, each acting on its own row.

Every step, agent ``dog_k`` gets ``policy.act(observations["dog_k"])`` for its own (k,)
observation; the episode is recorded with ``rollout.EpisodeRecorder`` on the wrapped Gymnasium
env, from the centralised ``state()``, so its success (the env's termination: the GCM within
R_TS of the target), steps, rewards and contacts are the ones ``rollout.run_episode`` records.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from shepherd_phys.config import ShepherdConfig
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.parallel import ShepherdParallelEnv
from shepherd_phys.rollout import Episode, EpisodeRecorder, run_episodes


class AgentPolicy(Protocol):
    """A policy every agent follows on its own observation."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start an episode."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One agent's action (2,) for its observation (k,)."""


def run_parallel_episode(
    env: ShepherdParallelEnv,
    policy: AgentPolicy,
    seed: int,
    frame_sink: Callable[[np.ndarray], None] | None = None,
) -> Episode:
    """One episode of ``policy`` for every agent from ``env.reset(seed=seed)``; frames go to ``frame_sink``."""
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    recorder = EpisodeRecorder(env.env, seed, env.state())
    if frame_sink is not None:
        frame_sink(env.render())
    while env.agents:
        actions = {agent: policy.act(observations[agent]) for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        first = env.possible_agents[0]
        joint = np.stack([actions[agent] for agent in env.possible_agents]).reshape(env.env.action_space.shape)
        recorder.add(
            joint, env.state(), rewards[first], terminations[first], truncations[first], infos[first].get("contacts")
        )
        if frame_sink is not None:
            frame_sink(env.render())
    return recorder.finish()


def run_parallel_episodes(
    config: ShepherdConfig, policy: AgentPolicy, n: int, seed: int, progress: bool = True, desc: str = "episodes"
) -> list[Episode]:
    """``n`` episodes of ``policy`` in the parallel env of ``config``, seeds ``seed, seed + 1, ...``."""
    env = ShepherdParallelEnv(ShepherdEnv(config))
    try:
        return run_episodes(env, policy, n, seed, progress, desc, episode=run_parallel_episode)
    finally:
        env.close()
