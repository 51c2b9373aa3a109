"""The value a reward w . phi gives the demonstrations stopped early (agents.irl.stopping), by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agents.irl.feature_expectations import feature_expectations
from agents.irl.stopping import stopping_summary, stopping_values


def _identity(states: np.ndarray) -> np.ndarray:
    return np.asarray(states, dtype=np.float64)


def _episode(observations: list[list[float]], terminated: bool) -> SimpleNamespace:
    obs = np.array(observations, dtype=np.float64)
    return SimpleNamespace(observations=obs, steps=len(obs) - 1, terminated=terminated)


def test_stopping_values_hand_computed() -> None:
    gamma = 0.5
    # Two features; the episode visits (1, 0), then (0, 1), then reaches the goal in (0, 0).
    ep = _episode([[1, 0], [0, 1], [0, 0]], terminated=True)
    w = np.array([1.0, 4.0, 2.0])  # the last entry weighs the goal feature
    values = stopping_values(_identity, [ep], w, gamma, absorbing=True, goal_feature=True)
    # tau = 0: held in s_0 for ever: w1 / (1 - gamma) = 2
    # tau = 1: s_0, then held in s_1: w1 + gamma * w2 / (1 - gamma) = 1 + 4 = 5
    # whole (tau >= 2): w1 + gamma w2 + 0 + goal gamma^3 / (1 - gamma) * w_goal = 1 + 2 + 0.25 * 2 = 3.5
    np.testing.assert_allclose(values, [2.0, 5.0, 3.5])
    assert stopping_summary(values) == {"reward_demonstrator": 3.5, "stop_step": 1, "reward_stopped": 5.0}


def test_stopping_values_average_episodes_and_end_in_w_dot_mu_expert() -> None:
    rng = np.random.default_rng(0)
    episodes = [
        _episode(rng.random((4, 3)).tolist(), terminated=True),
        _episode(rng.random((6, 3)).tolist(), terminated=False),
    ]
    w = rng.normal(size=3)
    values = stopping_values(_identity, episodes, w, 0.9, absorbing=True, goal_feature=False)
    assert len(values) == 6  # tau = 0 .. the longest episode's 5 steps
    mu_expert = feature_expectations(_identity, episodes, 0.9, absorbing=True, goal_feature=False)
    assert values[-1] == pytest.approx(w @ mu_expert)
    # tau = 0: both held in their first state
    first = np.array([ep.observations[0] for ep in episodes])
    assert values[0] == pytest.approx(np.mean(first @ w) / (1 - 0.9))


def test_stopping_values_need_episodes() -> None:
    with pytest.raises(ValueError, match="at least one episode"):
        stopping_values(_identity, [], np.ones(2))
