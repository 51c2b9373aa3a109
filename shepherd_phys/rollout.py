"""Running episodes and keeping what happened in them.

One implementation serves the CLI's ``simulate``, demonstration recording, evaluation and
teleoperation, so every episode everywhere is recorded the same way; :class:`Episode` is the one
episode type of the project (rollouts, demonstrations, evaluation, plots, Minari).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from shepherd_phys.config import ShepherdConfig
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.layout import ObservationLayout
from shepherd_phys.policies import Policy
from shepherd_phys.world import CONTACT_KINDS

CONTACT_NAMES = tuple(CONTACT_KINDS.values())
"""The contact kinds counted per episode: sheep_sheep, sheep_dog, sheep_wall, dog_wall."""


def reward_per_action(rewards: np.ndarray) -> float:
    """The paper's metric: an episode's total reward / its number of steps (0 for no steps)."""
    return float(np.asarray(rewards).sum(dtype=np.float64)) / max(len(rewards), 1)


@dataclass(frozen=True)
class Episode:
    """One episode: T actions and T + 1 observations (the one after reset included).

    A rollout fills every field from the env; an episode read from stored data
    (:meth:`from_observations`) derives the positions from its observations and has no contacts.
    """

    observations: np.ndarray
    """(T + 1, *observation shape) float32: (T + 1, 6) for one dog."""
    actions: np.ndarray
    """(T, *action shape) float32, as given to the env (before norm scaling): (T, 2) for one dog."""
    rewards: np.ndarray
    """(T,) float32."""
    seed: int
    success: bool
    terminated: bool
    truncated: bool
    dog_positions: np.ndarray
    """(T + 1, 2) float64: dog 0's position."""
    gcm_positions: np.ndarray
    """(T + 1, 2) float64: the sheep's global centre of mass."""
    contacts: dict[str, int] = field(default_factory=dict)
    """Per contact kind, the episode's sum over steps of the pairs in contact at that step
    (``info["contacts"]``); empty when the env reported none."""

    def __post_init__(self) -> None:
        t = len(self.actions)
        if len(self.observations) != t + 1 or self.rewards.shape != (t,):
            raise ValueError(
                f"episode needs T + 1 observations and T rewards for T actions; got "
                f"{self.observations.shape}, {self.actions.shape}, {self.rewards.shape}"
            )

    @classmethod
    def from_observations(
        cls,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        seed: int,
        success: bool,
        config: ShepherdConfig,
    ) -> Episode:
        """The episode of stored arrays recorded in ``config``: terminated on success (the env's only
        termination), truncated otherwise, positions derived from the observations, no contacts."""
        dog, gcm = positions_from_observations(observations, config)
        return cls(
            observations=observations,
            actions=actions,
            rewards=rewards,
            seed=int(seed),
            success=bool(success),
            terminated=bool(success),
            truncated=not success,
            dog_positions=dog,
            gcm_positions=gcm,
        )

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def total_reward(self) -> float:
        return float(self.rewards.sum(dtype=np.float64))

    @property
    def reward_per_action(self) -> float:
        """The paper's metric: total reward / number of steps."""
        return reward_per_action(self.rewards)


def positions_from_observations(observations: np.ndarray, config: ShepherdConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(dog 0, GCM)`` positions (n, 2) float64 of observations (n, *observation shape) in ``config``:
    GCM = target + ``gcm_to_target``, dog = GCM + ``dog_to_gcm`` (to float32 rounding)."""
    layout = ObservationLayout(config.dog.n_dogs)
    obs = np.asarray(observations, dtype=np.float64)
    if obs.shape[1:] != layout.shape:
        raise ValueError(f"observations must be (n, {', '.join(map(str, layout.shape))}), got {obs.shape}")

    def part(name: str) -> np.ndarray:
        index = layout.slice(name, 0)
        return obs[(slice(None), *(index if isinstance(index, tuple) else (index,)))]

    gcm = np.asarray(config.task.target, dtype=np.float64) + part("gcm_to_target")
    return gcm + part("dog_to_gcm"), gcm


class EpisodeRecorder:
    """Collects an episode step by step, for loops that drive the env themselves."""

    def __init__(self, env: ShepherdEnv, seed: int, first_obs: np.ndarray) -> None:
        self._env = env
        self._seed = seed
        self._obs = [np.asarray(first_obs, dtype=np.float32)]
        self._actions: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._dog = [env.dog_position.copy()]
        self._gcm = [env.gcm]
        self._contacts: dict[str, int] = {}
        self._terminated = self._truncated = False

    def add(
        self,
        action: np.ndarray,
        obs: np.ndarray,
        reward: float,
        terminated: bool,
        truncated: bool,
        contacts: Mapping[str, int] | None = None,
    ) -> None:
        """Record one step; ``contacts`` is the step's ``info["contacts"]``."""
        for kind, n in (contacts or {}).items():
            self._contacts[kind] = self._contacts.get(kind, 0) + int(n)
        self._actions.append(np.asarray(action, dtype=np.float32))
        self._obs.append(np.asarray(obs, dtype=np.float32))
        self._rewards.append(float(reward))
        self._dog.append(self._env.dog_position.copy())
        self._gcm.append(self._env.gcm)
        self._terminated, self._truncated = bool(terminated), bool(truncated)

    def finish(self) -> Episode:
        return Episode(
            observations=np.stack(self._obs),
            actions=np.stack(self._actions)
            if self._actions
            else np.zeros((0, *self._env.action_space.shape), np.float32),
            rewards=np.asarray(self._rewards, dtype=np.float32),
            seed=self._seed,
            success=self._terminated,
            terminated=self._terminated,
            truncated=self._truncated,
            dog_positions=np.stack(self._dog),
            gcm_positions=np.stack(self._gcm),
            contacts=dict(self._contacts),
        )


def run_episode(
    env: ShepherdEnv,
    policy: Policy,
    seed: int,
    frame_sink: Callable[[np.ndarray], None] | None = None,
) -> Episode:
    """Run one episode of ``policy`` from ``env.reset(seed=seed)``; frames go to ``frame_sink``."""
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    recorder = EpisodeRecorder(env, seed, obs)
    if frame_sink is not None:
        frame_sink(env.render())
    done = False
    while not done:
        action = policy.act(obs, env)
        obs, reward, terminated, truncated, info = env.step(action)
        recorder.add(action, obs, reward, terminated, truncated, info.get("contacts"))
        if frame_sink is not None:
            frame_sink(env.render())
        done = terminated or truncated
    return recorder.finish()


def run_episodes(
    env: ShepherdEnv,
    policy: Policy,
    n: int,
    seed: int,
    progress: bool = True,
    desc: str = "episodes",
    episode: Callable[[Any, Any, int], Episode] = run_episode,
) -> list[Episode]:
    """Run ``n`` episodes with seeds ``seed, seed + 1, ...``, with a progress bar; ``episode`` runs one
    (``run_episode``, or another env's runner such as ``parallel_rollout.run_parallel_episode``)."""
    if n < 1:
        raise ValueError(f"number of episodes must be >= 1, got {n}")
    episodes = []
    with tqdm(total=n, desc=desc, disable=not progress, leave=False) as bar:
        for k in range(n):
            episodes.append(episode(env, policy, seed + k))
            bar.set_postfix(success=f"{np.mean([e.success for e in episodes]):.0%}")
            bar.update()
    return episodes


def summarise(episodes: Sequence[Episode]) -> dict[str, Any]:
    """Table III's columns over ``episodes``: success rate, steps and reward per action (mean, std),
    plus ``contacts``, the mean per episode of each contact kind, when every episode counted them."""
    if not episodes:
        raise ValueError("no episodes to summarise")
    steps = np.array([e.steps for e in episodes], dtype=np.float64)
    rpa = np.array([e.reward_per_action for e in episodes])
    summary: dict[str, Any] = {
        "episodes": len(episodes),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "mean_steps": float(steps.mean()),
        "std_steps": float(steps.std()),
        "reward_per_action": float(rpa.mean()),
        "std_reward_per_action": float(rpa.std()),
    }
    counted = [e.contacts for e in episodes]
    if all(counted):
        kinds = [*CONTACT_NAMES, *sorted({kind for c in counted for kind in c} - set(CONTACT_NAMES))]  # + dog_dog
        summary["contacts"] = {kind: float(np.mean([c.get(kind, 0) for c in counted])) for kind in kinds}
    return summary
