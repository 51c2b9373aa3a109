"""Test-time evaluation of a shepherding policy: the columns of the paper's Table III.

Per episode we keep the number of steps, the reward per action (total reward / steps) and
success; per setup we report mean ± std over episodes of the first two and the success
rate. The std is the population std (``ddof=0``), so a single episode gives 0, not NaN;
failed episodes count with the steps they ran (up to ``max_steps``), as in the paper's
DNN row. Test seeds (default 5000, 5001, ...) are disjoint from the demonstration seeds
(0, 1, ...) and from the Monte-Carlo seeds that AL-IRL uses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from shepherd_phys.config import ShepherdConfig
    from shepherd_phys.policies import Policy
    from shepherd_phys.rollout import Episode

DEFAULT_TEST_EPISODES = 50
DEFAULT_TEST_SEED = 5000


@dataclass(frozen=True)
class EvalResult:
    """Evaluation of one setup: the episodes themselves (trajectories for Fig. 4) and their metrics."""

    policy: str
    """Name of the evaluated policy."""
    episodes: Sequence[Episode]
    """The test episodes in seed order (``rollout.Episode``: trajectories are kept for plots)."""

    def __post_init__(self) -> None:
        if not self.episodes:
            raise ValueError("EvalResult needs at least one episode")

    @property
    def seeds(self) -> np.ndarray:
        return np.array([ep.seed for ep in self.episodes], dtype=np.int64)

    @property
    def steps(self) -> np.ndarray:
        return np.array([ep.steps for ep in self.episodes], dtype=np.int64)

    @property
    def reward_per_action(self) -> np.ndarray:
        return np.array([ep.reward_per_action for ep in self.episodes], dtype=np.float64)

    @property
    def successes(self) -> np.ndarray:
        return np.array([bool(ep.success) for ep in self.episodes], dtype=bool)

    @property
    def success_rate(self) -> float:
        """Fraction of successful episodes, in [0, 1]."""
        return float(self.successes.mean())

    def summary(self) -> dict[str, Any]:
        """The Table III numbers and mean contacts per episode (``shepherd_phys.rollout.summarise``)
        plus per-episode values, JSON-able."""
        from shepherd_phys.rollout import summarise

        return {
            "policy": self.policy,
            "first_seed": int(self.seeds[0]),
            **summarise(list(self.episodes)),
            "per_episode": {
                "seeds": self.seeds.tolist(),
                "steps": self.steps.tolist(),
                "reward_per_action": self.reward_per_action.tolist(),
                "success": self.successes.tolist(),
                **(
                    {"contacts": [dict(ep.contacts) for ep in self.episodes]}
                    if all(getattr(ep, "contacts", None) for ep in self.episodes)
                    else {}
                ),
            },
        }

    def table_row(self, label: str | None = None) -> str:
        """One Markdown row of Table III for this setup."""
        return format_row(label or self.policy, self.summary())


TABLE_HEADER = "| setup | reward per action | steps | success |\n|---|---|---|---|"


def format_row(label: str, summary: dict[str, Any]) -> str:
    """Markdown row ``label | rpa mean ± std | steps mean ± std | success %`` from a summary dict."""
    return (
        f"| {label} | {summary['reward_per_action']:.3f} ± {summary['std_reward_per_action']:.3f} "
        f"| {summary['mean_steps']:.1f} ± {summary['std_steps']:.1f} | {100 * summary['success_rate']:.0f} % |"
    )


def evaluate(
    policy: Policy,
    env_config: ShepherdConfig,
    episodes: int = DEFAULT_TEST_EPISODES,
    seed: int = DEFAULT_TEST_SEED,
    progress: bool = True,
    video: str | Path | None = None,
    parallel: bool = False,
) -> EvalResult:
    """Run ``episodes`` test episodes on seeds ``seed, seed+1, ...`` and collect the metrics.

    The episodes run in a batched env when the policy can act there
    (``shepherd_phys.batch_rollout.batchable``), else one after another on a single env; the
    episodes are the same either way. With ``parallel``, they run in the PettingZoo
    ``parallel_env`` instead, every dog acting with ``policy`` on its own row (a policy shared by
    the dogs, ``agents.multi_dog``). With ``video``, the first episode is run on a single env and
    rendered to that MP4 file.
    """
    from shepherd_phys.batch_rollout import rollout_episodes
    from shepherd_phys.env import ShepherdEnv
    from shepherd_phys.rollout import run_episode

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if parallel:  # PettingZoo is the optional extra "multi": imported only when asked for
        from shepherd_phys.parallel import ShepherdParallelEnv
        from shepherd_phys.parallel_rollout import run_parallel_episode, run_parallel_episodes
    results: list[Episode] = []
    if video is not None:
        from shepherd_phys.video import VideoRecorder

        env: Any = ShepherdEnv(env_config, render_mode="rgb_array")
        env, run_one = (ShepherdParallelEnv(env), run_parallel_episode) if parallel else (env, run_episode)
        try:
            with VideoRecorder(video, fps=env.metadata["render_fps"]) as recorder:
                results.append(run_one(env, policy, seed, frame_sink=recorder.add))
        finally:
            env.close()
    if episodes > len(results):
        first, n, desc = seed + len(results), episodes - len(results), f"evaluate {policy.name}"
        if parallel:
            results += run_parallel_episodes(env_config, policy, n, first, progress, desc)
        else:
            results += rollout_episodes(env_config, policy, n, first, progress=progress, desc=desc)
    return EvalResult(policy=policy.name, episodes=results)
