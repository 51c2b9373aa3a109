"""Discounted feature expectations mu = (1/m) sum_i sum_t gamma^t phi(s_t^(i)) (the paper's Eq. 22).

An episode that ends in the goal (``terminated``) is treated as entering an absorbing
state: Eq. 21 sums to infinity, and after success the flock stays at the target, so the
last state keeps contributing ``gamma^t phi(s_T)`` for every ``t > T``; that tail is
``gamma^(T+1) / (1 - gamma) phi(s_T)`` in closed form. ``absorbing=False`` gives the plain
finite sum over the recorded observations (s_0 .. s_T). The same convention is used for the
DDPG reward (``agents.al_irl.AbsorbingGoalReward``), so theta . mu is the value DDPG maximises.
Truncated episodes (time limit) get no tail.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

FeatureMap = Callable[[np.ndarray], np.ndarray]


class EpisodeLike(Protocol):
    """What feature expectations need from an episode: its states and whether it reached the goal."""

    observations: np.ndarray
    terminated: bool


def discounted_feature_sum(
    feature_map: FeatureMap,
    observations: np.ndarray,
    gamma: float = 0.99,
    terminated: bool = False,
    absorbing: bool = True,
) -> np.ndarray:
    """sum_{t=0}^{T} gamma^t phi(s_t) for one episode's (T+1, d) observations, plus the absorbing tail."""
    phi = np.asarray(feature_map(np.asarray(observations)), dtype=np.float64)
    discounts = gamma ** np.arange(len(phi), dtype=np.float64)
    total = discounts @ phi
    if absorbing and terminated:
        total = total + gamma ** len(phi) / (1.0 - gamma) * phi[-1]
    return total


def feature_expectations(
    feature_map: FeatureMap,
    episodes: Sequence[EpisodeLike],
    gamma: float = 0.99,
    absorbing: bool = True,
) -> np.ndarray:
    """Eq. 22: the mean over ``episodes`` of their discounted feature sums, shape (K,)."""
    if not episodes:
        raise ValueError("feature expectations need at least one episode")
    sums = [
        discounted_feature_sum(feature_map, ep.observations, gamma, bool(ep.terminated), absorbing)
        for ep in episodes
    ]
    return np.mean(sums, axis=0)


def policy_feature_expectations(
    env_config,
    policy,
    feature_map: FeatureMap,
    n_episodes: int,
    seed: int,
    gamma: float = 0.99,
    absorbing: bool = True,
    progress: bool = True,
) -> tuple[np.ndarray, list]:
    """Monte-Carlo estimate of mu(policy) from ``n_episodes`` rollouts on seeds ``seed, seed+1, ...``.

    The seeds should be disjoint from the demonstration and test seeds. Returns ``(mu, episodes)``.
    """
    from shepherd_phys.env import ShepherdEnv
    from shepherd_phys.rollout import run_episodes

    env = ShepherdEnv(env_config)
    try:
        episodes = run_episodes(env, policy, n_episodes, seed, progress=progress, desc=f"mu({policy.name})")
    finally:
        env.close()
    return feature_expectations(feature_map, episodes, gamma, absorbing), episodes
