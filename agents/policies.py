"""Policy specs: a built-in policy's name (``planner``, ``strombom``, ``multi``, ``random``) or
``KIND:DIR`` for a checkpoint of a kind of ``agents.registry`` (``bc:DIR``, ``ddpg:DIR``, ``al-irl:DIR``).

A checkpoint spec names the kind it expects, so ``bc:DIR`` on a DDPG checkpoint is refused
instead of silently evaluating the wrong model, and its network must fit the world's dogs: a
centralised actor the whole observation and action of its number of dogs, a shared one
(``BCConfig(per_dog=True)``, played as ``agents.multi_dog.SharedActorPolicy``) one dog's row.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.registry import KINDS, algorithm
from shepherd_phys.builtin import BUILTIN_POLICIES

if TYPE_CHECKING:
    from agents.checkpoint import Checkpoint
    from shepherd_phys.config import ShepherdConfig
    from shepherd_phys.layout import ObservationLayout
    from shepherd_phys.policies import Policy

SPEC_HELP = " | ".join([*BUILTIN_POLICIES, *(f"{kind}:DIR" for kind in KINDS)])


def parse_spec(spec: str) -> tuple[str, Path | None]:
    """Split a spec into (kind, checkpoint directory or None); ValueError for a malformed spec."""
    if spec in BUILTIN_POLICIES:
        return spec, None
    kind, sep, directory = spec.partition(":")
    if not sep or kind not in KINDS or not directory:
        raise ValueError(f"bad policy spec {spec!r}: expected {SPEC_HELP}")
    return kind, Path(directory)


def load_policy(spec: str, env_config: ShepherdConfig) -> Policy:
    """Build the policy a spec names; checkpoints must exist and be of the spec's kind."""
    kind, directory = parse_spec(spec)
    if directory is None:
        from shepherd_phys.builtin import builtin_policy

        return builtin_policy(kind, env_config)
    if not directory.is_dir():
        raise ValueError(f"{directory}: no such checkpoint directory")
    from agents.checkpoint import load_checkpoint
    from agents.multi_dog import SharedActorPolicy

    policy = algorithm(kind).policy(directory)  # refuses a malformed checkpoint first
    per_dog = check_dogs(spec, load_checkpoint(directory, expected_kind=kind), env_config)
    return SharedActorPolicy(policy.actor, name=kind) if per_dog else policy


def check_dogs(spec: str, checkpoint: Checkpoint, env_config: ShepherdConfig) -> bool:
    """Refuse, in one line naming both numbers of dogs, a checkpoint whose actor does not fit the dogs
    of ``env_config``; return whether the actor is a shared per-dog one."""
    from shepherd_phys.layout import ObservationLayout

    config = checkpoint.meta.get("config")
    bc = config.get("bc", config) if isinstance(config, dict) else config  # DAgger and AL-IRL nest their BC's
    per_dog = isinstance(bc, dict) and bc.get("per_dog") is True
    trained, world = (ObservationLayout(c.dog.n_dogs) for c in (checkpoint.env_config(), env_config))
    network: dict[str, Any] = checkpoint.meta["network"]
    if (network["obs_dim"], network["act_dim"]) != _network_sizes(world, per_dog):
        raise ValueError(
            f"{spec} was trained with {_dogs(trained, per_dog)} and cannot play in this world of "
            f"{_dogs(world, per_dog)}; play it with n_dogs={trained.n_dogs}"
        )
    return per_dog


def _network_sizes(layout: ObservationLayout, per_dog: bool) -> tuple[int, int]:
    """(input, output) sizes of an actor for ``layout``'s dogs: one dog's row and action with ``per_dog``."""
    if per_dog:
        return layout.width, 2
    return math.prod(layout.shape), math.prod(layout.action_shape)


def _dogs(layout: ObservationLayout, per_dog: bool) -> str:
    """``2 dogs (observation (2, 8), action (2, 2))``, or with ``per_dog`` each dog's row and action."""
    dogs = f"{layout.n_dogs} dog{'s' if layout.n_dogs > 1 else ''}"
    if per_dog:
        return f"{dogs} (each dog's row ({layout.width},), its action (2,))"
    return f"{dogs} (observation {layout.shape}, action {layout.action_shape})"


def policy_env_config(
    spec: str, preset: str | None = None, n_sheep: int | None = None, max_steps: int | None = None
) -> ShepherdConfig:
    """The world to evaluate a spec in.

    Base: the checkpoint's own env config for a checkpoint spec (unless ``preset`` is given),
    else ``make_config(preset or "open")``; then ``n_sheep`` / ``max_steps`` if given.
    """
    from shepherd_phys.config import make_config

    kind, directory = parse_spec(spec)
    if directory is None or preset is not None:
        config = make_config(preset or "open")
    else:
        from agents.checkpoint import load_checkpoint

        if not directory.is_dir():
            raise ValueError(f"{directory}: no such checkpoint directory")
        config = load_checkpoint(directory, expected_kind=kind).env_config()
    overrides = {k: v for k, v in (("n_sheep", n_sheep), ("max_steps", max_steps)) if v is not None}
    return config.replace(**overrides) if overrides else config
