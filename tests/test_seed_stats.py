"""Statistics over training seeds (rliable) against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from rliable import library, metrics

from agents.evaluation import seed_stats


@pytest.fixture(autouse=True)
def _fewer_bootstrap_draws(monkeypatch):
    monkeypatch.setattr(seed_stats, "BOOTSTRAP_REPS", 300)


def test_mean_and_iqm_with_intervals():
    # IQM of 8 runs: the mean of the middle 4 (3, 4, 5, 6) = 4.5; a 1000-step outlier does not move it
    stats = seed_stats.aggregate([1, 2, 3, 4, 5, 6, 7, 1000])
    assert stats["iqm"][0] == pytest.approx(4.5)
    assert stats["mean"][0] == pytest.approx(1028 / 8)
    for point, low, high in stats.values():
        assert low <= point <= high
    assert seed_stats.aggregate([225.0]) == {"mean": [225.0, 225.0, 225.0], "iqm": [225.0, 225.0, 225.0]}
    scores = [221.0, 230.5, 224.0, 250.0, 226.0]
    first = seed_stats.aggregate(scores)
    np.random.seed(123)  # whatever the global generator holds, the intervals are the same ...
    state = np.random.get_state()
    assert seed_stats.aggregate(scores) == first
    assert np.array_equal(np.random.get_state()[1], state[1])  # ... and it is left as it was


def test_probability_of_improvement_counts_pairs():
    # X beats Y in 3 of 4 pairs (2 > 1, 3 > 1, 3 > 2; 2 vs 2 ties: half) -> (3 + 0.5) / 4
    p, low, high = seed_stats.probability_of_improvement([2.0, 3.0], [1.0, 2.0])
    assert p == pytest.approx(3.5 / 4) and 0 <= low <= p <= high <= 1
    assert seed_stats.probability_of_improvement([5.0, 6.0], [1.0])[0] == 1.0  # against one deterministic run
    assert seed_stats.probability_of_improvement([1.0, 1.0], [1.0, 1.0])[0] == 0.5


def test_speed_is_the_demonstrator_normalised_score():
    np.testing.assert_allclose(seed_stats.speed([200.0, 400.0], 220.0), [1.1, 0.55])
    with pytest.raises(ValueError, match="positive"):
        seed_stats.speed([0.0], 220.0)


def test_performance_profile_is_the_fraction_of_runs_above_tau():
    profiles, cis = seed_stats.performance_profiles({"a": [0.5, 1.0, 1.5, 2.0]}, np.array([0.0, 0.75, 1.25, 3.0]))
    np.testing.assert_allclose(profiles["a"], [1.0, 0.75, 0.5, 0.0])
    assert cis["a"].shape == (2, 4)


@pytest.mark.parametrize("runs", [1, 2, 5, 17])
def test_fraction_above_is_rliables_score_distribution_to_the_bit(runs):
    """The vectorised profile against rliable's own, on scores that sit on some taus exactly."""
    rng = np.random.default_rng(runs)
    taus = np.linspace(0.0, 1.25, 126)
    scores = np.concatenate([rng.uniform(0.0, 1.4, runs - 1), taus[[40]]]).reshape(-1, 1)
    np.testing.assert_array_equal(seed_stats.fraction_above(scores, taus), library.score_distributions(scores, taus))


@pytest.mark.parametrize("runs", [1, 2, 3, 4, 5, 7, 17])
def test_iqm_is_rliables_to_the_bit(runs):
    """The bootstrap's IQM against rliable's, with ties, on (runs, 1) and flat layouts."""
    rng = np.random.default_rng(runs)
    scores = np.round(rng.normal(250.0, 30.0, runs), 1)
    scores[: runs // 3] = scores[-1]
    for layout in (scores.reshape(-1, 1), scores):
        assert seed_stats.iqm(layout) == metrics.aggregate_iqm(layout)
    assert seed_stats.iqm(np.array([1.0, 2.0, 3.0, 10.0])) == 2.5  # the middle two of four


@pytest.mark.parametrize(("nx", "ny"), [(1, 1), (1, 5), (5, 1), (2, 3), (5, 5), (17, 6)])
def test_improvement_probability_is_rliables_to_the_bit(nx, ny):
    """The bootstrap's probability of improvement against rliable's Mann-Whitney one, with ties
    within and across the rows, and for a row against itself (rliable's 0.5 branch)."""
    rng = np.random.default_rng(10 * nx + ny)
    x, y = rng.integers(0, 4, nx).astype(float).reshape(-1, 1), rng.integers(0, 4, ny).astype(float).reshape(-1, 1)
    for a, b in ((x, y), (y, x), (x, x)):
        assert seed_stats.improvement_probability(a, b) == metrics.probability_of_improvement(a, b)


@pytest.mark.parametrize("bad", [[], [float("nan")], [1.0, float("inf")]])
def test_scores_must_be_finite(bad):
    with pytest.raises(ValueError, match="finite"):
        seed_stats.aggregate(bad)


def test_row_statistics_and_format():
    runs = [{"mean_steps": s, "success_rate": 1.0, "reward_per_action": 0.14} for s in (210.0, 220.0, 230.0)]
    stats = seed_stats.row_statistics(runs)
    assert stats["mean_steps"]["per_seed"] == [210.0, 220.0, 230.0]
    assert stats["success_rate"]["iqm"] == [1.0, 1.0, 1.0]
    assert seed_stats.format_interval([0.5, 0.25, 0.75], 0, percent=True) == "50 [25, 75] %"
