"""Actor and critic MLPs shared by BC and DDPG, and a cheap deterministic policy wrapper.

The paper (Section V.D) uses two hidden layers of 32 and 16 units for every network.
Observations are raw paddock-unit offsets (up to ~150), so both networks multiply their
input by ``obs_scale`` (default 1/150) before the first layer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn


def _mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear-ReLU stack with a linear output layer."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy a = tanh(MLP(obs * obs_scale)), each action component in [-1, 1].

    Constructor is stable: BC and DDPG both build ``Actor(obs_dim, act_dim, hidden, obs_scale)``
    and exchange plain ``state_dict()``s (``obs_scale`` is a constructor argument, not a
    parameter, so it is stored in the checkpoint's JSON ``network`` block).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (32, 16),
        obs_scale: float = 1.0 / 150.0,
    ) -> None:
        super().__init__()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.obs_scale = float(obs_scale)
        self.net = _mlp(self.obs_dim, self.hidden, self.act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs * self.obs_scale))

    def network_spec(self) -> dict[str, Any]:
        """JSON-able constructor arguments (the checkpoint's ``network`` block)."""
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "hidden": list(self.hidden),
            "obs_scale": self.obs_scale,
        }


class Critic(nn.Module):
    """Action value Q(obs, a) = MLP([obs * obs_scale, a]) -> (B, 1)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (32, 16),
        obs_scale: float = 1.0 / 150.0,
    ) -> None:
        super().__init__()
        self.obs_scale = float(obs_scale)
        self.net = _mlp(int(obs_dim) + int(act_dim), hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat((obs * self.obs_scale, action), dim=1))


class NumpyActor:
    """The actor's forward pass for a single observation in numpy (float32).

    About 10x faster than a torch call for these tiny layers. With ``copy=False`` the arrays
    are views of the torch parameters, so they follow in-place optimiser updates (used by
    DDPG while it explores); with ``copy=True`` they are a frozen snapshot.
    """

    def __init__(self, actor: Actor, copy: bool = True) -> None:
        linears = [m for m in actor.net if isinstance(m, nn.Linear)]
        self._weights = [self._array(m.weight, copy).T for m in linears]
        self._biases = [self._array(m.bias, copy) for m in linears]
        self._scale = np.float32(actor.obs_scale)

    @staticmethod
    def _array(param: torch.Tensor, copy: bool) -> np.ndarray:
        array = param.detach().numpy()
        return array.copy() if copy else array

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32) * self._scale
        last = len(self._weights) - 1
        for i, (w, b) in enumerate(zip(self._weights, self._biases)):
            x = x @ w + b
            if i < last:
                np.maximum(x, 0.0, out=x)
        return np.tanh(x)


class ActorPolicy:
    """An ``Actor`` as a ``shepherd_phys.policies.Policy``: deterministic, numpy in and out.

    The weights are snapshotted at construction; ``act`` ignores ``env``.
    """

    def __init__(self, actor: Actor, name: str = "actor") -> None:
        self.name = name
        self.actor = actor
        self._forward = NumpyActor(actor, copy=True)

    def reset(self, seed: int | None = None) -> None:
        """Deterministic policy: nothing to reset."""

    def act(self, obs: np.ndarray, env: Any = None) -> np.ndarray:
        return self._forward(obs).astype(np.float32, copy=False)
