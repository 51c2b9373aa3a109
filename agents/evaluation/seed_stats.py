"""Statistics over training seeds, from rliable (Agarwal et al., NeurIPS 2021, "Deep RL at the edge
of the statistical precipice"), for Table III as a distribution rather than one draw.

A learned row is trained once per training seed; each run's score on a metric is its mean over
the test episodes. Per row and metric this module gives the mean and the interquartile mean
(IQM: the mean of the middle 50 % of runs, robust to one bad seed yet more efficient than the
median), each with a 95 % stratified bootstrap confidence interval over runs; the probability
that a run of one row beats a run of another (a Mann-Whitney statistic); and performance
profiles (the fraction of runs whose score exceeds tau). Bootstraps draw from a fixed seed, so a
report is a pure function of its runs.

Steps are better when lower. Probabilities of improvement and profiles therefore use the
demonstrator-normalised speed ``demonstrator steps / run steps`` (1: as fast as the
demonstrator, higher: faster), the analogue of Atari's human-normalised score.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from rliable import library, metrics

METRICS = ("mean_steps", "reward_per_action", "success_rate")
"""The Table III columns summarised over seeds (each run's mean over its test episodes)."""
CONFIDENCE = 0.95
BOOTSTRAP_REPS = 2_000
"""Bootstrap replications per interval (as rliable's performance profiles; its interval estimates
default to 50,000, which takes seconds per row in arch's Python loop)."""
BOOTSTRAP_SEED = 0


def _scores(values: Sequence[float]) -> np.ndarray:
    """rliable's layout: (runs, tasks); Table III is one task."""
    scores = np.asarray(values, dtype=np.float64).reshape(-1, 1)
    if scores.size == 0 or not np.all(np.isfinite(scores)):
        raise ValueError(f"scores must be a non-empty list of finite numbers, got {list(values)!r}")
    return scores


def _bootstrap(scores: np.ndarray | list[np.ndarray], func: Any) -> tuple[np.ndarray, np.ndarray]:
    """(point, (2, n) interval) of ``func`` with a stratified bootstrap over runs, from a fixed seed.

    rliable's bootstrap draws its indices from numpy's global generator (``np.random.choice``),
    whatever ``random_state`` it is given; so the global state is seeded here and put back after,
    which makes every interval a function of the scores alone and leaves the caller's draws alone."""
    saved = np.random.get_state()
    np.random.seed(BOOTSTRAP_SEED)
    try:
        with warnings.catch_warnings():  # arch deprecates the RandomState that rliable hands it
            warnings.simplefilter("ignore", FutureWarning)
            points, intervals = library.get_interval_estimates(
                {"x": scores},
                func,
                reps=BOOTSTRAP_REPS,
                confidence_interval_size=CONFIDENCE,
                random_state=np.random.RandomState(BOOTSTRAP_SEED),
            )
    finally:
        np.random.set_state(saved)
    return np.asarray(points["x"], dtype=np.float64), np.asarray(intervals["x"], dtype=np.float64)


def aggregate(values: Sequence[float]) -> dict[str, list[float]]:
    """``{"mean": [point, low, high], "iqm": [point, low, high]}`` of per-run scores."""
    scores = _scores(values)
    point, ci = _bootstrap(scores, lambda s: np.array([metrics.aggregate_mean(s), iqm(s)]))
    return {name: [float(point[i]), float(ci[0, i]), float(ci[1, i])] for i, name in enumerate(("mean", "iqm"))}


def iqm(scores: np.ndarray) -> float:
    """The interquartile mean of all ``scores``: rliable's ``aggregate_iqm`` (scipy's 25 % ``trim_mean``
    over the flattened scores) without scipy's per-call argument handling, which inside a
    2,000-replication bootstrap was most of a report's time; the same partition and mean, so the
    same value to the bit, as the tests check."""
    flat = np.asarray(scores).ravel()
    low = int(0.25 * flat.size)
    high = flat.size - low
    return float(np.mean(np.partition(flat, (low, high - 1))[low:high]))


def row_statistics(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per metric of ``METRICS``: the per-seed values and their mean and IQM with 95 % CIs.

    ``runs``: one test summary per training seed (``EvalResult.summary()``), in seed order.
    """
    return {
        name: {"per_seed": [float(run[name]) for run in runs], **aggregate([run[name] for run in runs])}
        for name in METRICS
    }


def speed(steps: Sequence[float], demonstrator_steps: float) -> np.ndarray:
    """Demonstrator-normalised speed of each run: demonstrator steps / run steps (higher is better)."""
    steps = _scores(steps)[:, 0]
    if not (np.isfinite(demonstrator_steps) and demonstrator_steps > 0) or np.any(steps <= 0):
        raise ValueError("steps must be positive")
    return demonstrator_steps / steps


def improvement_probability(x: np.ndarray, y: np.ndarray) -> float:
    """P(a run of X scores higher than a run of Y), ties counting half, over every pair of runs: rliable's
    ``probability_of_improvement`` on one task (scipy's Mann-Whitney U / (runs_x · runs_y)) without
    scipy's per-call handling, which inside a 2,000-replication bootstrap was most of a report's time.
    The count of pairs is U itself, and every term is a multiple of 1/2, so the value is the same to the
    bit, as the tests check."""
    x, y = np.asarray(x).reshape(-1, 1), np.asarray(y).reshape(1, -1)
    return float(((x > y).sum() + 0.5 * (x == y).sum()) / (x.size * y.size))


def probability_of_improvement(x: Sequence[float], y: Sequence[float]) -> list[float]:
    """P(a run of X scores higher than a run of Y) (ties count half), with a 95 % bootstrap CI:
    ``[point, low, high]``. X and Y are per-run scores (higher is better); either may have one run
    (a deterministic row such as the demonstrator)."""
    point, ci = _bootstrap([_scores(x), _scores(y)], lambda a, b: np.array([improvement_probability(a, b)]))
    return [float(point[0]), float(ci[0, 0]), float(ci[1, 0])]


def fraction_above(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """The fraction of ``scores`` above each tau: rliable's ``score_distributions`` with one
    comparison over all taus at once. rliable's is ``np.vectorize`` over taus, one ``np.mean``
    each, which inside a 2,000-replication bootstrap was most of a report's time; the values are
    the same to the bit (a count over the same number of runs), as the tests check."""
    return (np.asarray(scores).reshape(-1, 1) > np.asarray(taus).reshape(1, -1)).mean(axis=0)


def performance_profiles(
    scores: Mapping[str, Sequence[float]], taus: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """For each row, the fraction of runs scoring above each tau, and its (2, len(taus)) 95 % CI."""
    profiles, cis = {}, {}
    for name, values in scores.items():
        point, ci = _bootstrap(_scores(values), lambda s: fraction_above(s, taus))
        profiles[name], cis[name] = point, ci
    return profiles, cis


def format_interval(stat: Sequence[float], digits: int = 1, percent: bool = False) -> str:
    """``point [low, high]`` (as percentages with ``percent``)."""
    scale, unit = (100.0, " %") if percent else (1.0, "")
    point, low, high = (scale * v for v in stat)
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]{unit}"
