"""What a learned reward R = w . phi pays for finishing the task against stopping short of it.

Each demonstrated episode, followed for tau steps and then held in s_tau for ever (the dog stands
still, the flock stays parked there), is a policy whose feature expectation is the episode's
discounted feature sum up to s_tau plus the tail ``gamma^(tau+1) / (1 - gamma) phi(s_tau)``
(``agents.irl.feature_expectations``' convention for a flock that stays in its last state; the
goal feature, if any, is 0: a parked flock is not at the goal). Past its last step an episode is
taken whole, so for large tau the mean value is ``w . mu_E``.

If some tau earns more than ``w . mu_E``, an exact RL step on w parks the flock rather than
finishing: the demonstrator itself would do better by stopping. ``benchmarks/alirl_reward_audit.py``
measures it for every iteration of an AL-IRL run (NOTES.md, "Where the pure variant's later
iterations earn their reward").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from agents.irl.feature_expectations import discounted_feature_sum

if TYPE_CHECKING:
    from shepherd_phys.rollout import Episode


def _identity(phi: np.ndarray) -> np.ndarray:
    return phi


def stopping_values(
    feature_map: Callable[[np.ndarray], np.ndarray],
    episodes: Sequence[Episode],
    w: np.ndarray,
    gamma: float = 0.99,
    absorbing: bool = True,
    goal_feature: bool = False,
) -> np.ndarray:
    """``values[tau]``: the mean over ``episodes`` of ``w . mu`` of each episode stopped after tau
    steps and held, for tau = 0 .. the longest episode's length (where every episode is whole).

    ``w`` has one entry per feature, plus the goal feature's with ``goal_feature``; ``absorbing``
    and ``goal_feature`` are the AL-IRL settings under which the whole episodes are counted.
    """
    if not episodes:
        raise ValueError("stopping values need at least one episode")
    w = np.asarray(w, dtype=np.float64)
    longest = max(ep.steps for ep in episodes)
    values = np.zeros(longest + 1)
    for ep in episodes:
        phi = np.asarray(feature_map(np.asarray(ep.observations)), dtype=np.float64)
        whole = w @ discounted_feature_sum(_identity, phi, gamma, bool(ep.terminated), absorbing, goal_feature)
        held = np.array(
            [discounted_feature_sum(_identity, phi[: tau + 1], gamma, terminated=True) for tau in range(ep.steps)]
        )
        values[: ep.steps] += held @ w[: phi.shape[1]]
        values[ep.steps :] += whole
    return values / len(episodes)


def stopping_summary(values: np.ndarray) -> dict[str, float | int]:
    """The whole demonstrations' value (``w . mu_E``) and the best stop: its step and value."""
    best = int(np.argmax(values))
    return {"reward_demonstrator": float(values[-1]), "stop_step": best, "reward_stopped": float(values[best])}
