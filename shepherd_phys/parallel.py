"""``ShepherdPhys-v0`` as a PettingZoo ``ParallelEnv``: one agent per dog, a shared reward.

Agent ``dog_k`` observes row k of the centralised observation (``shepherd_phys.layout``):
the paper's Table II vector for itself, then each other dog minus itself, shape
(6 + 2 (D - 1),); it acts with ``Box(-1, 1, (2,))``, its velocity as a fraction of top
speed. Every agent receives the env's reward (Algorithm 2), and all agents end together.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from shepherd_phys.env import ShepherdEnv, check_action


class ShepherdParallelEnv(ParallelEnv):
    """D dogs herding one flock, stepped together; wraps a :class:`~shepherd_phys.env.ShepherdEnv`.

    ``infos[agent]`` is the env's ``info``; ``state()`` is the centralised observation. Each
    agent's action is checked as the single env checks its own (``check_action``), with the
    same message naming the agent.
    """

    metadata = {"name": "shepherd_phys_v0", **ShepherdEnv.metadata}

    def __init__(self, env: ShepherdEnv) -> None:
        self.env = env
        self.render_mode = env.render_mode
        self.possible_agents = [f"dog_{k}" for k in range(env.n_dogs)]
        self.agents: list[str] = []
        size = env.config.task.paddock_size
        self._observation_space = spaces.Box(-size, size, (env.layout.width,), np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state_space = env.observation_space
        self._state = np.zeros(env.observation_space.shape, np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._split(obs), {agent: dict(info) for agent in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("Cannot call step() before reset() or after the episode ended; call reset()")
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict of agent name -> action, got {type(actions).__name__}")
        missing = sorted(set(self.agents) - set(actions))
        if missing:
            raise ValueError(f"actions lack agents {missing}")
        unknown = sorted(map(repr, set(actions) - set(self.agents)))
        if unknown:
            raise ValueError(f"actions name agents that are not acting: {unknown}; agents: {self.agents}")
        joint = np.stack([check_action(actions[agent], (2,), f"actions[{agent!r}]") for agent in self.agents])
        obs, reward, terminated, truncated, info = self.env.step(joint.reshape(self.env.action_space.shape))
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (
            self._split(obs),
            {agent: float(reward) for agent in agents},
            {agent: bool(terminated) for agent in agents},
            {agent: bool(truncated) for agent in agents},
            {agent: dict(info) for agent in agents},
        )

    def state(self) -> np.ndarray:
        """The centralised observation (the Gymnasium env's) of the current step."""
        return self._state.copy()

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        self._state = obs
        return {agent: self.env.layout.row(obs, k).copy() for k, agent in enumerate(self.possible_agents)}


def parallel_env(n_dogs: int = 1, render_mode: str | None = None, **overrides: Any) -> ShepherdParallelEnv:
    """The PettingZoo parallel env for ``n_dogs`` dogs and any config overrides (``n_sheep=50``, ``preset="gate"``)."""
    return ShepherdParallelEnv(ShepherdEnv(render_mode=render_mode, n_dogs=n_dogs, **overrides))
