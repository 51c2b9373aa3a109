"""Which policies AL-IRL keeps: the snapshot an RL step returns as pi_i, and the iteration it returns.

Abbeel and Ng leave the final pick among the candidate policies to the designer who examines them;
these are the two picks ``agents.irl.al_irl`` makes instead (``ALIRLConfig.snapshot_every`` and
``ALIRLConfig.selection_margin`` say why).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def chosen_iteration(stats: Sequence[Mapping[str, Any]], margin: float) -> int:
    """The iteration AL-IRL returns (>= 1; 0 before any): among the iterations whose ``distance``
    ||mu_E - mu|| lies within ``margin`` of the smallest, the highest Monte-Carlo ``success_rate``,
    then the fewest ``mean_steps``, then the smallest distance. ``stats[0]`` (the random pi_0) never counts.
    """
    distances = [float(s["distance"]) for s in stats]
    if len(distances) < 2:
        return 0
    closest = min(distances[1:])
    near = [i for i in range(1, len(stats)) if distances[i] <= closest + margin]
    return min(near, key=lambda i: (-stats[i]["success_rate"], stats[i]["mean_steps"], distances[i]))


class SnapshotSelection:
    """The RL step's pick among its snapshots, offered in order: the largest ``w . mu``, among the
    snapshots that succeed at least as often as the first (the starting actor) when ``success_guard``.

    The first snapshot is always kept, so an iteration never ends below where it began on its own
    objective; the success guard reads the env's own termination, which the reward cannot see.
    """

    def __init__(self, w: np.ndarray, success_guard: bool) -> None:
        self.w, self.success_guard = w, success_guard
        self.best_value: float | None = None
        self.start_success = 0.0
        self.last_kept = False  # whether the latest snapshot offered is the one kept (else go back to it)

    def offer(self, mu: np.ndarray, stats: Mapping[str, Any]) -> bool:
        """Consider the next snapshot (its Monte-Carlo ``mu`` and ``success_rate``); True if it is kept."""
        value = float(self.w @ mu)
        if self.best_value is None:
            self.start_success = stats["success_rate"]
        guard_ok = not self.success_guard or stats["success_rate"] >= self.start_success
        self.last_kept = self.best_value is None or (value > self.best_value and guard_ok)
        if self.last_kept:
            self.best_value = value
        return self.last_kept
