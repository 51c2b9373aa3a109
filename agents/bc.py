"""Behavioural cloning: the paper's "DNN" baseline (Section V.D).

The same 32-16 ``Actor`` DDPG uses, fitted to the demonstrations' (state, action) pairs by
stochastic gradient descent on the mean squared error. The per-epoch loss curve (the
paper's Fig. 2) is stored in the checkpoint (``loss_curve.npz``, key ``train_loss``, and
in ``checkpoint.json`` as ``loss_curve``). The fitted actor also initialises AL-IRL's DDPG.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from agents.demonstrations import Demonstrations


@dataclass(frozen=True)
class BCConfig:
    """Hyperparameters of behavioural cloning."""

    hidden: tuple[int, ...] = (32, 16)
    """Hidden layer widths (the paper: 32 and 16)."""
    obs_scale: float = 1.0 / 150.0
    """Observation scale applied inside the actor (paddock units to ~[-1, 1])."""
    epochs: int = 300
    """Passes over the demonstration pairs (~4,400 pairs: ~70 minibatches each)."""
    batch_size: int = 64
    """Minibatch size."""
    lr: float = 0.05
    """SGD learning rate (plain SGD at 1e-4 would need the paper's thousands of epochs)."""
    momentum: float = 0.9
    """SGD momentum."""
    seed: int = 0
    """Seed of the network initialisation and minibatch shuffling."""
    torch_threads: int = 1
    """torch intra-op threads (the network is tiny; more threads only add contention)."""

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"BC epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"BC learning rate must be > 0, got {self.lr}")


@dataclass
class BCResult:
    """A fitted actor and its per-epoch mean training loss."""

    actor: nn.Module
    losses: np.ndarray
    seconds: float


def train_bc(demos: Demonstrations, cfg: BCConfig = BCConfig(), progress: bool = True) -> BCResult:
    """Fit an ``Actor`` to ``demos`` by minibatch SGD on the MSE between predicted and demonstrated actions."""
    from agents.networks import Actor

    torch.set_num_threads(cfg.torch_threads)
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)  # nn.Linear initialisation draws from the global generator
    actor = Actor(6, 2, cfg.hidden, cfg.obs_scale)
    states, actions = demos.state_action_pairs()
    x, y = torch.as_tensor(states, dtype=torch.float32), torch.as_tensor(actions, dtype=torch.float32)
    opt = torch.optim.SGD(actor.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    losses = np.empty(cfg.epochs)
    start = time.perf_counter()
    for epoch in tqdm(range(cfg.epochs), desc="bc", disable=not progress):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for i in range(0, len(x), cfg.batch_size):
            idx = perm[i : i + cfg.batch_size]
            loss = nn.functional.mse_loss(actor(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses[epoch] = total / len(x)
    actor.eval()
    return BCResult(actor=actor, losses=losses, seconds=time.perf_counter() - start)


def save_bc(directory: str | Path, result: BCResult, cfg: BCConfig, demos: Demonstrations) -> None:
    """Write a kind "bc" checkpoint: actor.pt, loss_curve.npz and the config."""
    from agents.checkpoint import save_checkpoint

    meta = {
        "env_config": demos.metadata["env_config"],
        "network": result.actor.network_spec(),
        "config": asdict(cfg),
        "demonstrations": {"episodes": demos.n_episodes, "samples": demos.n_samples, "policy": demos.policy_name},
        "loss_curve": [float(v) for v in result.losses],
        "final_loss": float(result.losses[-1]),
        "seconds": result.seconds,
    }
    save_checkpoint(
        directory,
        "bc",
        meta,
        tensors={"actor": result.actor.state_dict()},
        arrays={"loss_curve": {"train_loss": result.losses.astype(np.float64)}},
    )


def load_bc_actor_state(directory: str | Path) -> dict:
    """The actor state_dict of a "bc" checkpoint (to initialise DDPG)."""
    from agents.checkpoint import load_checkpoint

    return load_checkpoint(directory, expected_kind="bc").tensors["actor"]


def cli_train(args: argparse.Namespace) -> int:
    """``shepherd-phys train bc --demos PATH.npz --out DIR [--epochs N] [--lr LR] [--seed S]``."""
    given = {name: getattr(args, name, None) for name in ("epochs", "lr", "seed")}
    cfg = BCConfig(**{name: value for name, value in given.items() if value is not None})
    demos = Demonstrations.load(args.demos)
    result = train_bc(demos, cfg, progress=not getattr(args, "no_progress", False))
    save_bc(args.out, result, cfg, demos)
    print(
        f"bc: {demos.n_samples} pairs, {cfg.epochs} epochs in {result.seconds:.1f}s, "
        f"loss {result.losses[0]:.4f} -> {result.losses[-1]:.4f}; saved to {args.out}"
    )
    return 0
