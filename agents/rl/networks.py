"""Actor and critic MLPs shared by BC and DDPG, and a cheap deterministic policy wrapper.

The paper (Section V.D) uses two hidden layers of 32 and 16 units for every network.
Observations are raw paddock-unit offsets (up to ~150), so both networks multiply their
input by ``obs_scale`` (default ``OBS_SCALE``) before the first layer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

OBS_SCALE = 1.0 / 150.0
"""The default input scale of every network: 1 / the default paddock side, so offsets in paddock units
come to about [-1, 1]. A per-dimension standardisation measured no better (NOTES.md, session 7)."""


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
        obs_scale: float = OBS_SCALE,
    ) -> None:
        super().__init__()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.obs_scale = float(obs_scale)
        self.net = _mlp(self.obs_dim, self.hidden, self.act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs * self.obs_scale))

    def saturation(self, obs: torch.Tensor, threshold: float = 3.0) -> float:
        """The share of pre-tanh outputs beyond +-``threshold`` on observations ``obs`` (B, obs_dim):
        where tanh is flat (1 - tanh(3)^2 < 0.01), the actor's gradient vanishes and its actions sit
        at the corners of [-1, 1]^d."""
        with torch.no_grad():
            return float((self.net(obs * self.obs_scale).abs() > threshold).float().mean())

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
        obs_scale: float = OBS_SCALE,
    ) -> None:
        super().__init__()
        self.obs_scale = float(obs_scale)
        self.net = _mlp(int(obs_dim) + int(act_dim), hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat((obs * self.obs_scale, action), dim=1))


def flatten_parameters(module: nn.Module) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    """Move ``module``'s parameters into one flat buffer; returns (params, grads, grad views).

    Afterwards every parameter is a view of ``params``, so Adam and the soft target update are
    one or a few tensor ops each. ``grads`` is a zeroed buffer of the same size and the grad
    views (one per parameter, in ``module.parameters()`` order) are where ``MLPKernel``
    writes gradients. Parameters stop requiring autograd.
    """
    params = list(module.parameters())
    flat = torch.cat([p.detach().reshape(-1) for p in params])
    grads = torch.zeros_like(flat)
    grad_views, offset = [], 0
    for p in params:
        n = p.numel()
        p.requires_grad_(False)
        p.data = flat[offset : offset + n].view_as(p)
        grad_views.append(grads[offset : offset + n].view_as(p))
        offset += n
    return flat, grads, grad_views


class MLPKernel:
    """Forward pass and hand-written backward pass of a Linear/ReLU ``nn.Sequential``.

    DDPG's update on 64 x 8 inputs is dominated by per-op and autograd overhead, not
    arithmetic; computing the chain rule explicitly (z = x W^T + b, relu) with in-place torch
    ops makes it several times faster. ``tests/test_ddpg.py`` checks it against autograd.
    """

    def __init__(self, seq: nn.Sequential, grad_views: list[torch.Tensor] | None = None) -> None:
        linears = [m for m in seq if isinstance(m, nn.Linear)]
        self.weights = [m.weight for m in linears]
        self.biases = [m.bias for m in linears]
        views = grad_views or []
        self.weight_grads, self.bias_grads = views[0::2], views[1::2]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """All activations ``[x, h1, ..., out]``; hidden ones are post-ReLU, ``out`` is linear."""
        acts = [x]
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.addmm(b, x, w.t())
            if i < last:
                x.relu_()
            acts.append(x)
        return acts

    def backward(self, acts: list[torch.Tensor], grad_out: torch.Tensor, param_grads: bool) -> torch.Tensor:
        """Back-propagate dL/d(out); write parameter gradients if ``param_grads``.

        Returns dL/d(input) (needed to push the critic's action gradient into the actor).
        """
        g = grad_out
        for i in reversed(range(len(self.weights))):
            if param_grads:
                torch.mm(g.t(), acts[i], out=self.weight_grads[i])
                torch.sum(g, dim=0, out=self.bias_grads[i])
            g = torch.mm(g, self.weights[i])
            if i > 0:  # ReLU backward: pass the gradient where the unit was active
                g = torch.ops.aten.threshold_backward(g, acts[i], 0.0)
        return g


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
        """The action for one observation (obs_dim,), or for each row of a batch (B, obs_dim).

        A batch runs as B one-row products (``(B, 1, d) @ W``: numpy makes one BLAS gemv per
        row, the call one observation makes), so each row is the single observation's action
        to the bit; a (B, d) @ W gemm rounds differently.
        """
        x = np.asarray(obs, dtype=np.float32)
        rows = x.ndim == 2
        x = (x[:, None, :] if rows else x) * self._scale
        last = len(self._weights) - 1
        for i, (w, b) in enumerate(zip(self._weights, self._biases)):
            x = x @ w + b
            if i < last:
                np.maximum(x, 0.0, out=x)
        return np.tanh(x[:, 0] if rows else x)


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
        """The action for ``obs``, flattened in and, given the env, shaped like its action space out."""
        action = self._forward(np.reshape(obs, -1)).astype(np.float32, copy=False)
        return action if env is None else action.reshape(env.action_space.shape)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """The actions (B, act_dim) for observations (B, ...), each row exactly ``act`` of that row."""
        return self._forward(np.reshape(obs, (len(obs), -1))).astype(np.float32, copy=False)
