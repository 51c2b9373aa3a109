"""Behavioural cloning of the demonstrations' (state, action) pairs, in two variants.

Both fit the 32-16 ``Actor`` DDPG uses by minimising the mean squared error between its
action and the demonstrated one, over shuffled mini-batches.

- ``variant="paper"``: the paper's "DNN" baseline (Section V.D): SGD with momentum on every
  pair, observations multiplied by ``obs_scale`` (``agents.rl.networks.OBS_SCALE``, 1/150), the last epoch's weights.
- ``variant="library"`` (``BCConfig.library()``): BC as a well-kept imitation library trains
  it. Whole episodes are held out for validation (``val_fraction``); observations are
  standardised with the training pairs' mean and std; AdamW with weight decay; the weights of
  the epoch with the lowest validation loss are kept, and training stops after ``patience``
  epochs without improvement.

The standardisation is folded into the first layer when training ends (W' = W / (std *
obs_scale), b' = b - W (mean / std)), so every checkpoint holds a plain ``Actor`` with the
default ``obs_scale`` input: ``load_actor``, ``ActorPolicy`` and DDPG's BC initialisation
reproduce it unchanged. The mean and std are also recorded in the checkpoint
(``normalisation``), with the variant (``config.variant``).

With several dogs the network maps the centralised (D, k) observation, flattened, to the (D, 2)
action, flattened (as DDPG's ``flat_env`` does); with ``per_dog`` it is one policy shared by the
dogs instead, fitted on each dog's row -> that dog's action, every dog's pairs pooled (each agent
of the PettingZoo ``parallel_env`` acts on its own row; ``agents.multi_dog``). With one dog both
are the same network on the same pairs.

The per-epoch losses (the paper's Fig. 2) are stored in the checkpoint (``loss_curve.npz``:
``train_loss`` and, for the library variant, ``val_loss``; and in ``checkpoint.json``). Training
is deterministic under ``seed`` and raises ``ValueError`` if the loss or weights become
non-finite.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from agents.checkpoint import check_hidden
from agents.data.demonstrations import Demonstrations
from agents.logger import Logger, NullLogger
from agents.rl.networks import OBS_SCALE, Actor, ActorPolicy
from agents.seeding import check_training_seed
from shepherd_phys.config import check_dataclass_fields

MAX_LR = 1.0
"""Largest accepted learning rate: beyond it SGD and Adam diverge on this loss."""


@dataclass(frozen=True)
class BCConfig:
    """Hyperparameters of behavioural cloning; fields marked (library) only affect that variant."""

    variant: Literal["paper", "library"] = "paper"
    """"paper": SGD with momentum on all pairs; "library": see ``BCConfig.library``."""
    hidden: tuple[int, ...] = (32, 16)
    """Hidden layer widths (the paper: 32 and 16)."""
    obs_scale: float = OBS_SCALE
    """Observation scale applied inside the saved actor (paddock units to ~[-1, 1])."""
    epochs: int = 300
    """Passes over the training pairs (the library variant's maximum)."""
    batch_size: int = 64
    """Minibatch size."""
    lr: float = 0.05
    """Learning rate: SGD's (paper) or AdamW's (library)."""
    momentum: float = 0.9
    """SGD momentum (paper)."""
    weight_decay: float = 0.0
    """AdamW's decoupled weight decay (library)."""
    val_fraction: float = 0.0
    """Fraction of episodes held out for validation and weight selection (library; at least one
    episode when > 0; 0: no validation, keep the last epoch)."""
    patience: int = 0
    """Stop after this many epochs without a lower validation loss (library; 0: run all epochs)."""
    seed: int = 0
    """Seed of the validation split, network initialisation and minibatch shuffling."""
    torch_threads: int = 1
    """torch intra-op threads (the network is tiny; more threads only add contention)."""
    per_dog: bool = False
    """Fit one policy shared by every dog on (a dog's row, its action) pairs instead of the
    centralised (whole observation, whole action) map (module docstring)."""

    def __post_init__(self) -> None:
        if self.variant not in ("paper", "library"):
            raise ValueError(f"BCConfig.variant must be 'paper' or 'library', got {self.variant!r}")
        object.__setattr__(self, "hidden", check_hidden(self.hidden, "BCConfig"))
        check_dataclass_fields(
            self,
            "BCConfig",
            ints={"epochs": 1, "batch_size": 1, "torch_threads": 1, "patience": 0, "seed": 0},
            reals={
                "lr": (0.0, MAX_LR, True),
                "obs_scale": (0.0, None, True),
                "weight_decay": (0.0, 1.0, False),
                "momentum": (0.0, 1.0, False),
                "val_fraction": (0.0, 1.0, False),
            },
            checked_by_caller=("variant", "hidden"),
        )
        for name in ("momentum", "val_fraction"):  # in [0, 1)
            if getattr(self, name) == 1.0:
                raise ValueError(f"BCConfig.{name} must be in [0, 1), got 1.0")

    @classmethod
    def library(cls, **overrides: Any) -> BCConfig:
        """The library variant's defaults: AdamW at 1e-3 with weight decay 1e-2 (AdamW's own
        default) on minibatches of 32, 20 % of the episodes for validation, the best-validation
        weights, early stop after 50 epochs without improvement (at most 500)."""
        base = {
            "variant": "library",
            "lr": 1e-3,
            "weight_decay": 1e-2,
            "batch_size": 32,
            "val_fraction": 0.2,
            "epochs": 500,
            "patience": 50,
        }
        return cls(**{**base, **overrides})

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON-able values (as stored in a checkpoint)."""
        return {**asdict(self), "hidden": list(self.hidden)}

    def with_seed(self, seed: int) -> BCConfig:
        """This config for training seed ``seed``: its ``seed`` moved by ``seed`` (0: unchanged)."""
        return replace(self, seed=self.seed + check_training_seed(seed))


@dataclass
class BCResult:
    """A fitted actor, its per-epoch mean losses and the observation standardisation it folded in."""

    actor: nn.Module
    losses: np.ndarray
    """Mean training loss per epoch."""
    seconds: float
    val_losses: np.ndarray | None = None
    """Validation loss per epoch (library variant with held-out episodes)."""
    best_epoch: int = -1
    """Index of the epoch whose weights were kept (-1: the last)."""
    obs_mean: np.ndarray | None = None
    obs_std: np.ndarray | None = None

    def policy(self) -> ActorPolicy:
        """The fitted actor as a deterministic policy."""
        return ActorPolicy(self.actor, name="bc")


def split_episodes(demos: Demonstrations, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Episode indices (train, validation): ``round(val_fraction * m)`` episodes, at least one when
    ``val_fraction > 0``, drawn with ``numpy.random.default_rng(seed)``."""
    m = demos.n_episodes
    n_val = max(1, round(val_fraction * m)) if val_fraction > 0 else 0
    if n_val and n_val >= m:
        raise ValueError(f"a validation split needs at least 2 episodes, got {m} (or set val_fraction=0)")
    order = np.random.default_rng(seed).permutation(m)
    return sorted(order[n_val:].tolist()), sorted(order[:n_val].tolist())


def pair_sizes(demos: Demonstrations, per_dog: bool) -> tuple[int, int]:
    """(input, output) sizes of the network: a whole observation and action, or with ``per_dog``
    one dog's row of each (k, 2)."""
    return (demos.observations.shape[-1], demos.actions.shape[-1]) if per_dog else demos.sizes


def _pairs(demos: Demonstrations, indices: list[int], per_dog: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """The (state, action) pairs of the chosen episodes as flat float32 tensors (n, obs size), (n, action size):
    with ``per_dog``, (n D, k) and (n D, 2), dog after dog within each step."""
    episodes = demos.episodes()
    obs_dim, act_dim = pair_sizes(demos, per_dog)
    states = np.concatenate([episodes[i].observations[:-1] for i in indices]) if indices else np.empty((0, obs_dim))
    actions = np.concatenate([episodes[i].actions for i in indices]) if indices else np.empty((0, act_dim))
    return (
        torch.as_tensor(states.reshape(-1, obs_dim), dtype=torch.float32),
        torch.as_tensor(actions.reshape(-1, act_dim), dtype=torch.float32),
    )


def standardisation(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std (float64) of ``states``; a constant dimension gets std 1."""
    mean = states.mean(axis=0, dtype=np.float64)
    std = states.std(axis=0, dtype=np.float64)
    return mean, np.where(std > 1e-8, std, 1.0)


def fold_input_affine(actor: nn.Module, mean: np.ndarray, std: np.ndarray, obs_scale: float) -> nn.Module:
    """An ``Actor`` on ``obs * obs_scale`` equal to ``actor`` on ``(obs - mean) / std``."""
    folded = Actor(actor.obs_dim, actor.act_dim, actor.hidden, obs_scale)
    state = {k: v.detach().clone() for k, v in actor.state_dict().items()}
    w = state["net.0.weight"].double()
    b = state["net.0.bias"].double()
    mean_t, std_t = torch.as_tensor(mean, dtype=torch.float64), torch.as_tensor(std, dtype=torch.float64)
    state["net.0.weight"] = (w / (std_t * obs_scale)).float()
    state["net.0.bias"] = (b - w @ (mean_t / std_t)).float()
    folded.load_state_dict(state)
    return folded.eval()


def _check_finite(actor: nn.Module, loss: float, epoch: int) -> None:
    if not math.isfinite(loss) or not all(torch.isfinite(p).all() for p in actor.parameters()):
        raise ValueError(
            f"BC diverged at epoch {epoch}: loss {loss} or weights not finite "
            "(lower BCConfig.lr, or check the observations' scale)"
        )


def train_bc(
    demos: Demonstrations, cfg: BCConfig = BCConfig(), progress: bool = True, logger: Logger | None = None
) -> BCResult:
    """Fit an ``Actor`` to ``demos`` by minibatch MSE regression (``cfg.variant``; module docstring).

    ``logger`` receives ``bc/train_loss`` (and ``bc/val_loss``) per epoch."""
    torch.set_num_threads(cfg.torch_threads)
    library = cfg.variant == "library"
    train_idx, val_idx = split_episodes(demos, cfg.val_fraction if library else 0.0, cfg.seed)
    x, y = _pairs(demos, train_idx, cfg.per_dog)
    x_val, y_val = _pairs(demos, val_idx, cfg.per_dog)
    if library:
        mean, std = standardisation(x.numpy())
        shift, scale = torch.as_tensor(mean, dtype=torch.float32), torch.as_tensor(1.0 / std, dtype=torch.float32)
        x, x_val = (x - shift) * scale, (x_val - shift) * scale
    with torch.random.fork_rng(devices=[]):  # nn.Linear initialisation draws from the global generator
        torch.manual_seed(cfg.seed)
        actor = Actor(*pair_sizes(demos, cfg.per_dog), cfg.hidden, 1.0 if library else cfg.obs_scale)
    gen = torch.Generator().manual_seed(cfg.seed)
    if library:
        opt = torch.optim.AdamW(actor.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.SGD(actor.parameters(), lr=cfg.lr, momentum=cfg.momentum)
    logger = logger or NullLogger()
    losses, val_losses = [], []
    best_loss, best_epoch, best_state = math.inf, -1, None
    start = time.perf_counter()
    for epoch in tqdm(range(cfg.epochs), desc=f"bc ({cfg.variant})", disable=not progress):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for i in range(0, len(x), cfg.batch_size):
            idx = perm[i : i + cfg.batch_size]
            loss = nn.functional.mse_loss(actor(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(x))
        _check_finite(actor, losses[-1], epoch)
        logger.scalar("bc/train_loss", losses[-1], epoch)
        if len(x_val):
            with torch.no_grad():
                val_losses.append(nn.functional.mse_loss(actor(x_val), y_val).item())
            logger.scalar("bc/val_loss", val_losses[-1], epoch)
            if val_losses[-1] < best_loss:
                best_loss, best_epoch = val_losses[-1], epoch
                best_state = {k: v.clone() for k, v in actor.state_dict().items()}
            elif cfg.patience and epoch - best_epoch >= cfg.patience:
                break
    if best_state is not None:
        actor.load_state_dict(best_state)
    actor.eval()
    result = BCResult(
        actor=actor,
        losses=np.array(losses),
        seconds=time.perf_counter() - start,
        val_losses=np.array(val_losses) if val_losses else None,
        best_epoch=best_epoch,
    )
    if library:
        result.actor = fold_input_affine(actor, mean, std, cfg.obs_scale)
        result.obs_mean, result.obs_std = mean, std
        _check_finite(result.actor, losses[-1], len(losses) - 1)
    return result


def save_bc(directory: str | Path, result: BCResult, cfg: BCConfig, demos: Demonstrations) -> None:
    """Write a kind "bc" checkpoint: actor.pt, loss_curve.npz and the config (with its variant)."""
    from agents.checkpoint import save_checkpoint

    curves = {"train_loss": result.losses.astype(np.float64)}
    meta: dict[str, Any] = {
        "env_config": demos.metadata["env_config"],
        "network": result.actor.network_spec(),
        "config": cfg.to_dict(),
        "demonstrations": {"episodes": demos.n_episodes, "samples": demos.n_samples, "policy": demos.policy_name},
        "loss_curve": [float(v) for v in result.losses],
        "final_loss": float(result.losses[-1]),
        "seconds": result.seconds,
    }
    if result.val_losses is not None:
        curves["val_loss"] = result.val_losses.astype(np.float64)
        meta["val_loss_curve"] = [float(v) for v in result.val_losses]
        meta["best_epoch"] = result.best_epoch
        meta["best_val_loss"] = float(result.val_losses[result.best_epoch])
    if result.obs_mean is not None:
        meta["normalisation"] = {
            "mean": result.obs_mean.tolist(),
            "std": result.obs_std.tolist(),
            "folded_into": "net.0",
        }
    save_checkpoint(directory, "bc", meta, tensors={"actor": result.actor.state_dict()}, arrays={"loss_curve": curves})


def load_bc_actor_state(directory: str | Path) -> dict:
    """The actor state_dict of a "bc" checkpoint (to initialise DDPG)."""
    from agents.checkpoint import load_checkpoint

    return load_checkpoint(directory, expected_kind="bc").tensors["actor"]
