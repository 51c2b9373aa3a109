"""One learned policy shared by the dogs (``BCConfig(per_dog=True)``), and its test in the PettingZoo env.

A shared checkpoint's actor maps one dog's row (k,) to that dog's action (2,). As a policy it
acts on a row (each agent of ``shepherd_phys.parallel_env``) or, row by row, on the whole (D, k)
observation of the Gymnasium env; ``agents.evaluation.metrics.evaluate(..., parallel=True)`` plays it in
the parallel env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.rl.networks import Actor, NumpyActor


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
