"""One learned policy shared by the dogs (``BCConfig(per_dog=True)``), and its test in the PettingZoo env.

A shared checkpoint's actor maps one dog's row (k,) to that dog's action (2,). As a policy it
acts on a row (each agent of ``shepherd_phys.parallel_env``) or, row by row, on the whole (D, k)
observation of the Gymnasium env; :func:`evaluate_parallel` plays it in the parallel env and
reports the same ``EvalResult`` as ``agents.evaluation.metrics.evaluate``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.evaluation.metrics import DEFAULT_TEST_EPISODES, DEFAULT_TEST_SEED, EvalResult
from agents.rl.networks import Actor, NumpyActor
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.parallel import ShepherdParallelEnv
from shepherd_phys.parallel_rollout import run_parallel_episode, run_parallel_episodes
from shepherd_phys.video import VideoRecorder

if TYPE_CHECKING:
    from shepherd_phys.config import ShepherdConfig
    from shepherd_phys.rollout import Episode


class SharedActorPolicy:
    """An ``Actor`` on one dog's row as the policy of every dog; deterministic, numpy in and out."""

    def __init__(self, actor: Actor, name: str = "bc") -> None:
        self.name = name
        self.actor = actor
        self._forward = NumpyActor(actor, copy=True)

    def reset(self, seed: int | None = None) -> None:
        """Deterministic policy: nothing to reset."""

    def act(self, obs: np.ndarray, env: Any = None) -> np.ndarray:
        """The action (2,) for one dog's row (k,), or the actions (D, 2) for the rows of (D, k), each
        row's action exactly the one that row alone gets (``env`` is ignored)."""
        return self._forward(np.asarray(obs, dtype=np.float32)).astype(np.float32, copy=False)


def evaluate_parallel(
    policy: SharedActorPolicy,
    env_config: ShepherdConfig,
    episodes: int = DEFAULT_TEST_EPISODES,
    seed: int = DEFAULT_TEST_SEED,
    progress: bool = True,
    video: str | Path | None = None,
) -> EvalResult:
    """``episodes`` test episodes on seeds ``seed, seed+1, ...`` in the PettingZoo parallel env, each
    dog acting with ``policy`` on its own observation; with ``video``, the first one rendered to that MP4."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    results: list[Episode] = []
    if video is not None:
        env = ShepherdParallelEnv(ShepherdEnv(env_config, render_mode="rgb_array"))
        try:
            with VideoRecorder(video, fps=env.metadata["render_fps"]) as recorder:
                results.append(run_parallel_episode(env, policy, seed, frame_sink=recorder.add))
        finally:
            env.close()
    if episodes > len(results):
        results += run_parallel_episodes(
            env_config, policy, episodes - len(results), seed + len(results), progress, f"evaluate {policy.name}"
        )
    return EvalResult(policy=policy.name, episodes=results)
