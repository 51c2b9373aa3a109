"""Training seeds: the one check every config's ``with_seed`` applies to the seed it is given."""

from __future__ import annotations

import numbers
from typing import Any

MAX_TRAINING_SEED = 1_000
"""Largest training seed (a bound on how far a config moves its seeds, so that they stay integers of
a sensible size for every generator they feed)."""


def check_training_seed(seed: Any) -> int:
    """``seed`` as an int if it is an integer (Python or numpy, not a bool) in [0, MAX_TRAINING_SEED];
    ``ValueError`` naming it otherwise."""
    if not isinstance(seed, numbers.Integral) or isinstance(seed, bool) or not 0 <= seed <= MAX_TRAINING_SEED:
        raise ValueError(f"training seed must be an integer in [0, {MAX_TRAINING_SEED}], got {seed!r}")
    return int(seed)
